"""The lab's "Virtual prototype" control over viser's websocket (no browser): background run,
ghost robot, MuJoCo's forces in the force plot, the headline, and staleness after a change."""

from __future__ import annotations

import time

import numpy as np
import pytest

from server.lab.app import start_lab
from server.lab.vp import GHOST_BESIDE_M


@pytest.fixture(scope="module")
def lab():
    handle = start_lab(host="127.0.0.1", port=0)
    yield handle
    handle.stop()


def _probe(lab):
    from server.lab.probe import LabProbe

    known = {s.client.client_id for s in lab.lab.session_list()}
    probe = LabProbe(lab.url)
    deadline = time.monotonic() + 30
    while True:
        new = [s for s in lab.lab.session_list() if s.client.client_id not in known]
        if new and new[0].controller.current is not None and new[0].controller.current.complete:
            return probe, new[0]
        assert time.monotonic() < deadline, "no new tab with a complete run"
        time.sleep(0.05)


def _updates(probe, since: int, words: str) -> list[dict]:
    return [m for m in probe.messages(since) if words in str(m.get("updates", m.get("props", "")))]


def test_the_vp_button_runs_mujoco_in_the_background_and_plays_a_ghost(lab) -> None:
    probe, session = _probe(lab)
    try:
        mark = len(probe.windows)
        start = time.perf_counter()
        probe.set_gui(probe.gui_uuid("Run in MuJoCo"), True)  # the browser's click
        assert session.vp.wait(30) and session.vp.runs == 1
        done = time.perf_counter()
        assert probe.wait_for(
            lambda m: m.get("type") == "NotificationShowMessage" and "Virtual prototype" in m["props"]["title"],
            timeout=10,
            since=mark,
        )
        messages = probe.messages(mark)
        ghost = {m["name"] for m in messages if m["type"] == "MeshMessage" and str(m.get("name")).startswith("/vp/")}
        assert ghost == {"/vp/base/trunk", "/vp/base/payload"}
        legs = {m["name"] for m in messages if m["type"] == "BatchedMeshesMessage" and m["name"].startswith("/vp/")}
        assert len(legs) == 8  # left and right coxa, femur, tibia and footpad, three legs each
        assert _updates(probe, mark, "Agrees") or _updates(probe, mark, "agrees:")
        assert any(
            m["type"] == "NotificationShowMessage" and "Virtual prototype: agrees" in m["props"]["title"]
            for m in messages
        )
        plots = [m for m in messages if m["type"] == "GuiUplotMessage"]
        labels = {s.get("label") for m in plots for s in m["props"]["series"]}
        assert {"VP leg 1", "VP leg 6", "ΣF_z", "VP ΣF_z", "leg 1"} <= labels
        # playback went on while MuJoCo ran, and now poses the ghost beside the plan
        during = [
            w.received
            for w in probe.windows[mark:]
            if start <= w.received <= done and any(m.get("name") == "/robot/base" for m in w.messages)
        ]
        assert len(during) >= 2 and np.max(np.diff([start, *during, done])) < 0.5
        moved = probe.wait_for(
            lambda m: m.get("type") == "SetPositionMessage" and m.get("name") == "/vp/base", timeout=5, since=mark
        )
        assert moved is not None
        k = session.frame
        view, g = session.controller.current, session.vp.ghost
        assert g is not None and g.matches(view)
        with session.lock:
            session.vp.show(k)
            shown = np.asarray(session.vp._base.position)
            k = session.vp._frame
        offset = view.plan.terrain.orientation[:, 0] * GHOST_BESIDE_M
        np.testing.assert_allclose(shown, g.base_pos[k] + offset, atol=1e-6)
        assert np.linalg.norm(g.base_pos[k] - view.base_pos[k]) < 0.01  # MuJoCo's robot walks where the plan does

        # another scenario: the ghost hides and the panel asks for a new run
        mark = len(probe.windows)
        gen = session.set_value("motion.speed", 0.12)
        assert gen is not None and session.controller.wait(gen)
        assert session.vp.ghost is None and not session.vp._base.visible
        assert _updates(probe, mark, "run the virtual prototype again")
    finally:
        probe.close()


def test_the_vp_of_a_plan_that_tips_says_when(lab) -> None:
    probe, session = _probe(lab)
    try:
        gen = session.load_preset("book-3.3.1")
        assert gen is not None and session.controller.wait(gen)
        mark = len(probe.windows)
        assert session.vp.start() and session.vp.wait(30)
        assert session.vp.ghost is not None and session.vp.ghost.run.report["tipped"]
        assert probe.wait_for(
            lambda m: m.get("type") == "NotificationShowMessage" and m["props"]["title"] == "Virtual prototype: tips",
            timeout=10,
            since=mark,
        )
        assert _updates(probe, mark, "tips at t = ")
    finally:
        probe.close()
