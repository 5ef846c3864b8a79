"""The live lab without a browser: start/stop, HTTP, the run controller, per-frame arrays, readouts."""

from __future__ import annotations

import re
import socket
import threading
import time
import urllib.request

import numpy as np
import pytest

import server.lab.run as run_module
from hexlab import presets
from hexlab.frames import quaternion_to_matrix
from hexlab.planner import plan
from server.lab.app import start_lab
from server.lab.run import (
    LEG_COLORS,
    LINK_PARTS,
    PROGRESS_DELAY_S,
    PROGRESS_INTERVAL_S,
    LabError,
    LatestWorker,
    RunController,
    RunProgress,
    RunView,
    build_view,
    joint_table,
    plot_specs,
    summary_markdown,
)
from server.lab.schema import CONTROLS, control_values, field_spec


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        try:
            sock.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


def _wait(predicate, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


# ---- server lifecycle ----------------------------------------------------------------------------
def test_lab_starts_serves_and_stops_cleanly() -> None:
    before = {t.ident for t in threading.enumerate()}
    handle = start_lab(host="127.0.0.1", port=0)
    port = int(handle.url.rsplit(":", 1)[1])
    try:
        assert handle.url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(handle.url, timeout=10) as response:
            assert response.status == 200
            assert b"<html" in response.read(2000).lower()
        assert not _port_free(port)
    finally:
        handle.stop()
    assert _wait(lambda: _port_free(port)), "the lab's port is still taken after stop()"
    assert _wait(lambda: {t.ident for t in threading.enumerate() if t.is_alive()} <= before), (
        f"threads left running: {[t.name for t in threading.enumerate() if t.ident not in before]}"
    )
    handle.stop()  # idempotent


# ---- a tab over the websocket (viser's protocol, no browser) --------------------------------------
NEW_NODE_TYPES = {
    "MeshMessage",
    "FrameMessage",
    "GlbMessage",
    "LineSegmentsMessage",
    "ArrowMessage",
    "IcosphereMessage",
    "GridMessage",
    "PointCloudMessage",
}


@pytest.fixture(scope="module")
def lab():
    handle = start_lab(host="127.0.0.1", port=0)
    yield handle
    handle.stop()


def _probe(lab, count: int):
    from server.lab.probe import LabProbe

    known = {s.client.client_id for s in lab.lab.session_list()}
    probe = LabProbe(lab.url)
    # the new tab's session, and none left of an earlier test's closed tabs (their disconnect may lag)
    assert _wait(
        lambda: (
            any(s.client.client_id not in known for s in lab.lab.session_list())
            and len(lab.lab.session_list()) == count
        ),
        timeout=30,
    ), "the new tab got no session"
    sessions = lab.lab.wait_for_sessions(count, timeout=30)
    assert probe.wait_for(lambda m: "P_av" in str(m.get("updates", m.get("props", ""))), timeout=20)
    return probe, sessions


def test_a_tab_gets_meshes_once_and_pose_updates_per_frame(lab) -> None:
    probe, _ = _probe(lab, 1)
    try:
        time.sleep(0.8)
        initial = [m["type"] for m in probe.messages()]
        assert initial.count("MeshMessage") >= 3  # trunk, payload, terrain
        batches = {m["name"] for m in probe.messages() if m["type"] == "BatchedMeshesMessage"}
        assert batches == {f"/robot/base/{side}_{part}" for side in ("left", "right") for part in LINK_PARTS}
        mark = len(probe.windows)
        time.sleep(1.0)
        playback = probe.messages(mark)
        windows = len(probe.windows) - mark
        types = {m["type"] for m in playback}
        assert not types & NEW_NODE_TYPES, f"playback sent new nodes: {types & NEW_NODE_TYPES}"
        assert {"SetPositionMessage", "SceneNodeUpdateMessage"} <= types
        assert windows >= 15, f"only {windows} update windows in 1 s of playback"
        moved = {m.get("name") for m in playback if m["type"] == "SetPositionMessage"}
        turned = {m.get("name") for m in playback if "batched_wxyzs" in m.get("updates", {})}
        assert "/robot/base" in moved  # the floating base walks (its attitude is constant here)
        assert {"/robot/base/left_femur", "/robot/base/right_tibia"} <= turned  # the legs' batches turn
    finally:
        probe.close()


def test_the_leg_batches_put_each_footpad_in_its_legs_colour_on_its_planned_foot(lab) -> None:
    """The eight batched meshes hold the 24 parts in some order of their own: the footpad of each
    colour (which names its leg) must be where the plan puts that leg's foot, in the world."""
    probe, sessions = _probe(lab, 1)
    session = sessions[0]
    try:
        session.set_playing(False)
        time.sleep(0.2)
        view, k = session.controller.current, max(session.frame, 1)
        assert view is not None
        lab.lab.call(lambda: session.scene.show(k, force=True))
        rot, base = quaternion_to_matrix(view.base_wxyz[k]), view.base_pos[k]
        colours = [tuple(int(c) for c in rgb) for rgb in LEG_COLORS]
        seen = []
        for side in ("left", "right"):
            pads = session.scene.legs.batches[f"/robot/base/{side}_footpad"]
            for position, colour in zip(pads.batched_positions, pads.batched_colors):
                leg = colours.index(tuple(int(c) for c in colour))
                np.testing.assert_allclose(base + rot @ position, view.feet[k, leg], atol=2e-6)  # float32
                seen.append(leg)
        assert sorted(seen) == list(range(6))
    finally:
        probe.close()


def test_a_control_change_from_the_tab_produces_a_new_run(lab) -> None:
    probe, sessions = _probe(lab, 1)
    try:
        uuid = probe.gui_uuid("Duty factor")
        mark = len(probe.windows)
        probe.set_gui(uuid, 0.75)
        new_motion = probe.wait_for(
            lambda m: m.get("type") == "LineSegmentsMessage" and m.get("name") == "/overlay/trajectories",
            timeout=20,
            since=mark,
        )
        assert new_motion is not None
        summary = probe.wait_for(
            lambda m: "DF 0.75" in str(m.get("updates", "")) and "P_av" in str(m.get("updates", "")),
            timeout=20,
            since=mark,
        )
        assert summary is not None
        uuid = probe.gui_uuid("Body height (m)")
        mark = len(probe.windows)
        probe.set_gui(uuid, 0.2)
        note = probe.wait_for(lambda m: m.get("type") == "NotificationShowMessage", timeout=20, since=mark)
        assert note is not None and re.search(r"Leg \d \(", note[1]["props"]["title"])
        assert "Traceback" not in note[1]["props"]["body"]
    finally:
        probe.close()


@pytest.fixture()
def slow_dynamics(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every step's force distribution 2 ms longer: a long run, however fast the code and machine."""
    import hexlab.distribution

    made = hexlab.distribution.Distribution

    def slow_distribution(*args, **kwargs):  # each step's result is made once, on either path
        time.sleep(0.002)
        return made(*args, **kwargs)

    monkeypatch.setattr(hexlab.distribution, "Distribution", slow_distribution)


def test_a_long_recompute_shows_its_progress_and_clears_it(lab, slow_dynamics) -> None:
    probe, sessions = _probe(lab, 1)
    try:
        uuid = probe.gui_uuid("Cycles")
        mark = len(probe.windows)
        probe.set_gui(uuid, 6)  # about 800 steps: over 1.6 s of dynamics
        shown = []
        done = probe.wait_for(lambda m: _progress_or_result(m, shown), timeout=60, since=mark)
        assert done is not None
        steps = [int(m.group(1)) for text in shown if (m := re.search(r"computing dynamics… (\d+)/(\d+) steps", text))]
        assert len(steps) >= 2 and steps == sorted(steps), shown  # updated as it goes
        total = int(re.search(r"/(\d+) steps", shown[0]).group(1))
        assert total == sessions[0].controller.current.n and steps[-1] < total
        assert "computing dynamics" not in str(done[1]["updates"])  # cleared by the result
    finally:
        probe.close()


def _progress_or_result(message: dict, shown: list[str]) -> bool:
    """Collect the summary's progress lines; True at the summary of the finished 6-cycle run."""
    text = str(message.get("updates", {}).get("_markdown", "")) if message.get("type") == "GuiUpdateMessage" else ""
    if "computing dynamics…" in text:
        shown.append(text)
    return "6 cycles" in text and "P_av" in text


def test_method_one_footholds_are_shown_as_pads(lab) -> None:
    """Book case 3.3.1 gives its ground only at the footholds: the scene shows them as pads."""
    probe, sessions = _probe(lab, 1)
    try:
        mark = len(probe.windows)
        sessions[-1].load_preset("book-3.3.1")
        pads = probe.wait_for(
            lambda m: m.get("type") == "MeshMessage" and m.get("name") == "/terrain/footholds", timeout=20, since=mark
        )
        assert pads is not None
        mark = len(probe.windows)
        sessions[-1].load_preset("tripod-flat")  # a height-field terrain: the pads go again
        gone = probe.wait_for(
            lambda m: m.get("type") == "RemoveSceneNodeMessage" and m.get("name") == "/terrain/footholds",
            timeout=20,
            since=mark,
        )
        assert gone is not None
    finally:
        probe.close()


def _complete(session, name: str, timeout: float = 30.0) -> RunView:
    ok = _wait(
        lambda: (
            session.controller.current is not None
            and session.controller.current.complete
            and session.controller.current.scenario.name == name
            and session.summary.content.startswith(f"**{name}**")
            and "P_av" in session.summary.content
        ),
        timeout,
    )
    assert ok, f"no complete run of {name} within {timeout} s"
    return session.controller.current


def test_a_tipping_run_is_named_and_its_support_drawn_red(lab) -> None:
    probe, sessions = _probe(lab, 1)
    session = sessions[-1]
    try:
        mark = len(probe.windows)
        session.load_preset("book-3.3.1")
        view = _complete(session, "book-3.3.1")
        first = view.result.summary["tipping_first_s"]
        assert f"would tip at t = {first:.2f} s over legs" in session.summary.content
        note = probe.wait_for(
            lambda m: m.get("type") == "NotificationShowMessage" and "would tip at t = " in m["props"]["title"],
            timeout=20,
            since=mark,
        )
        assert note is not None and "outside the support polygon" in note[1]["props"]["body"]
        k = int(np.argmax(view.tipping))
        with session.lock:
            session.scene.show(k, force=True)
            assert session.scene.tip_polygon.visible and not session.scene.polygon.visible
            zmp = view.zmp[k]
            legs = np.flatnonzero(view.contact[k])
            from hexlab.stability import polygon_margin

            assert polygon_margin(zmp, view.feet[k, legs]).value < 0.0  # the marker stands outside
            session.scene.show(0, force=True)
            assert session.scene.polygon.visible and not session.scene.tip_polygon.visible
    finally:
        probe.close()


def test_use_the_mu_needed_in_one_click(lab) -> None:
    probe, sessions = _probe(lab, 1)
    session = sessions[-1]
    try:
        session.load_preset("book-3.3.2")
        view = _complete(session, "book-3.3.2")
        need = view.result.summary["mu_required_max"]
        assert view.result.summary["feasible"] is False
        assert f"{need:.3f} · 0.3" in session.summary.content
        assert session.use_mu.visible and f"{np.ceil(need * 1000) / 1000:.3f}" in session.use_mu.label
        count = len(session.swaps)
        assert session.apply_suggested_mu() is not None
        assert _wait(
            lambda: (
                len(session.swaps) > count
                and session.controller.current.complete
                and session.controller.current.scenario.terrain.mu > 0.3
                and session.swaps[-1][1]
            ),
            30,
        )
        after = session.controller.current
        assert after.scenario.terrain.mu == pytest.approx(np.ceil(need * 1000) / 1000)
        assert after.result.summary["feasible"] is True
        assert session.controls["terrain.mu"].value == pytest.approx(after.scenario.terrain.mu)
    finally:
        probe.close()


def test_two_tabs_hold_their_own_scenarios(lab) -> None:
    first, _ = _probe(lab, 1)
    second, _ = _probe(lab, 2)
    try:
        mark = len(second.windows)
        first.set_gui(first.gui_uuid("Speed (m/s)"), 0.15)
        assert first.wait_for(lambda m: "at 0.15 m/s" in str(m.get("updates", "")), timeout=20)
        time.sleep(0.5)
        assert not any("0.15 m/s" in str(m) for m in second.messages(mark))
        speeds = sorted(s.controller.current.scenario.motion.speed for s in lab.lab.session_list())
        assert speeds == [pytest.approx(0.1), pytest.approx(0.15)]
    finally:
        first.close()
        second.close()
    assert _wait(lambda: len(lab.lab.session_list()) == 0), "sessions of closed tabs were not dropped"


def test_tabs_coming_and_going_during_playback_meet_no_race(capfd) -> None:
    """viser's message buffer set its asyncio.Event from the lab's playback and worker threads,
    racing the event loop ("deque mutated during iteration"), and a tab that closed between the
    ticker's check and its update drew "Queued a … on a closed connection". With every update on
    viser's loop, 10 tabs at a time opening and closing while one plays and recomputes meet neither."""
    import logging
    import random
    import warnings

    from server.lab.probe import LabProbe

    records: list[logging.LogRecord] = []
    handler = logging.Handler(logging.WARNING)
    handler.emit = records.append  # type: ignore[method-assign]
    logging.getLogger().addHandler(handler)
    handle = start_lab(host="127.0.0.1", port=0)
    rng = random.Random(1)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            steady = LabProbe(handle.url)
            (session,) = handle.lab.wait_for_sessions(1, timeout=30)

            def visit() -> None:
                probe = LabProbe(handle.url)
                time.sleep(rng.uniform(0.0, 0.6))  # some leave while their tab is still being built
                probe.close()

            for rounds in range(3):  # 30 visits, 10 at a time
                visitors = [threading.Thread(target=visit) for _ in range(10)]
                for t in visitors:
                    t.start()
                session.set_value("motion.speed", 0.1 if rounds % 2 else 0.12)  # runs arrive meanwhile
                for t in visitors:
                    t.join(30)
            mark = len(steady.windows)
            assert steady.wait_for(lambda m: m.get("name") == "/robot/base", timeout=15, since=mark), "playback stopped"
            steady.close()
            dropped = _wait(lambda: len(handle.lab.session_list()) == 0, timeout=20)
        out, err = capfd.readouterr()
        raced = [str(w.message) for w in caught if "closed connection" in str(w.message)]
        assert not raced, raced
        errors = [
            r.getMessage() + (f" {r.exc_info[1]!r}" if r.exc_info else "")
            for r in records
            if r.levelno >= logging.ERROR
        ]
        assert not errors, errors
        for text in ("deque mutated", "Traceback", "closed connection"):
            assert text not in out + err, (out + err)[-3000:]
        assert dropped, f"{len(handle.lab.session_list())} sessions of closed tabs were kept"
    finally:
        logging.getLogger().removeHandler(handler)
        handle.stop()


# ---- the run controller (core session logic) -----------------------------------------------------
class _Recorder:
    def __init__(self) -> None:
        self.previews: list[RunView] = []
        self.results: list[RunView] = []
        self.errors: list[LabError] = []

    def controller(self, **options) -> RunController:
        return RunController(
            presets.load(presets.DEFAULT),
            on_preview=self.previews.append,
            on_result=self.results.append,
            on_error=self.errors.append,
            **options,
        )


@pytest.fixture()
def recorder():
    rec = _Recorder()
    yield rec


def test_controller_change_produces_a_new_run(recorder: _Recorder) -> None:
    ctl = recorder.controller()
    try:
        gen = ctl.request()
        assert gen is not None and ctl.wait(gen)
        first = ctl.current
        assert first is not None and first.complete
        assert first.scenario.gait.duty_factor == 0.5

        gen = ctl.set_value("gait.duty_factor", 0.75)
        assert gen is not None and ctl.wait(gen)
        new = ctl.current
        assert new is not None and new.complete and new is not first
        assert new.scenario.gait.duty_factor == 0.75
        assert new.n != first.n  # a slower cycle: another number of steps
        assert summary_markdown(new) != summary_markdown(first)
        assert "DF 0.75" in summary_markdown(new)
        # the motion preview came before the full result of the same request
        assert any(v.scenario.gait.duty_factor == 0.75 and not v.complete for v in recorder.previews)
        assert not recorder.errors
    finally:
        ctl.close()


def test_the_dynamics_run_while_the_preview_is_shown_and_the_full_view_follows_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    events: list[str] = []
    computing = threading.Event()

    def slow_preview(view: RunView) -> None:  # a tab that takes long to show the new motion
        events.append("preview shown")
        assert computing.wait(10.0), "the dynamics did not start while the preview was shown"
        time.sleep(0.2)
        events.append("preview done")

    monkeypatch.setattr(run_module, "PROGRESS_DELAY_S", 0.0)  # report from the first step
    ctl = RunController(
        presets.load(presets.DEFAULT),
        on_preview=slow_preview,
        on_result=lambda view: events.append("result"),
        on_progress=lambda p: computing.set(),
    )
    try:
        gen = ctl.request()
        assert gen is not None and ctl.wait(gen, timeout=60)
    finally:
        ctl.close()
    assert events == ["preview shown", "preview done", "result"]
    assert ctl.current is not None and ctl.current.complete


def test_a_long_full_run_reports_progress_a_few_times_a_second(slow_dynamics) -> None:
    reports: list[tuple[float, RunProgress]] = []
    results: list[tuple[float, RunView]] = []
    ctl = RunController(
        presets.load(presets.DEFAULT).with_overrides({"gait.cycles": 4}),  # over a second
        on_result=lambda view: results.append((time.perf_counter(), view)),
        on_progress=lambda p: reports.append((time.perf_counter(), p)),
    )
    try:
        gen = ctl.request()
        assert gen is not None and ctl.wait(gen, timeout=60)
    finally:
        ctl.close()
    ((arrived, view),) = results
    assert reports, "no progress from a run of several seconds"
    progress = [p for _, p in reports]
    assert all(p.generation == gen and p.total == view.n for p in progress)
    assert [p.done for p in progress] == sorted({p.done for p in progress}) and progress[-1].done < view.n
    assert progress[0].elapsed_s >= PROGRESS_DELAY_S
    assert all(b.elapsed_s - a.elapsed_s >= PROGRESS_INTERVAL_S for a, b in zip(progress, progress[1:]))
    assert reports[-1][0] < arrived  # all before the result
    assert RunProgress(1, 120, 266, 1.0).text(10) == "computing dynamics… 120/266 steps █████░░░░░ 45 %"


def test_unreachable_request_names_the_leg_and_keeps_the_last_good_run(recorder: _Recorder) -> None:
    ctl = recorder.controller()
    try:
        assert ctl.wait(ctl.request())
        good = ctl.current
        gen = ctl.set_value("stance.body_height", 0.2)
        assert gen is not None and ctl.wait(gen)
        assert recorder.errors, "no error reported"
        err = recorder.errors[-1]
        assert err.kind == "unreachable" and err.leg is not None
        assert f"Leg {err.leg}" in err.title and "t = " in err.title
        assert "Traceback" not in err.body
        assert ctl.current is good
        # back to a good value: runs again
        gen = ctl.set_value("stance.body_height", 0.12)
        assert ctl.wait(gen) and ctl.current is not good and ctl.current.scenario.stance.body_height == 0.12
    finally:
        ctl.close()


def _settled(recorder: _Recorder, changes: dict[str, object]):
    """A kinematics-only controller on the default preset after each change has run in turn."""
    ctl = recorder.controller(dynamics=False)
    assert ctl.wait(ctl.request())
    for path, value in changes.items():
        gen = ctl.set_value(path, value)
        assert gen is not None and ctl.wait(gen)
    return ctl


def test_a_derived_robot_from_the_robot_controls(recorder: _Recorder) -> None:
    ctl = _settled(recorder, {"robot.femur_length": 0.15})
    try:
        assert ctl.current.scenario.robot.femur_length == 0.15 and not recorder.errors
        assert ctl.current.plan.robot.femur.length == 0.15  # the run's robot, not only the scenario
    finally:
        ctl.close()


def test_stairs_down_with_the_body_tilted_from_the_terrain_controls(recorder: _Recorder) -> None:
    ctl = _settled(recorder, {"terrain.kind": "stairs", "terrain.stair_direction": "down"})
    try:
        assert ctl.current.scenario.motion.tilt_to_ground  # the default preset tilts on uneven ground
        terrain = ctl.current.scenario.terrain
        assert (terrain.kind, terrain.stair_direction) == ("stairs", "down") and not recorder.errors
        gen = ctl.set_value("motion.tilt_to_ground", False)  # level, the front legs miss the lower steps
        assert gen is not None and ctl.wait(gen)
        assert recorder.errors and recorder.errors[-1].kind == "unreachable"
    finally:
        ctl.close()


def test_foot_slip_from_the_terrain_controls(recorder: _Recorder) -> None:
    ctl = _settled(recorder, {"slip.speed": 0.004, "slip.angle_deg": 30.0})
    try:
        slip = ctl.current.scenario.slip
        assert (slip.speed, slip.angle_deg) == (0.004, 30.0) and not recorder.errors
    finally:
        ctl.close()


def test_invalid_values_are_explained_not_raised(recorder: _Recorder) -> None:
    ctl = recorder.controller(dynamics=False)
    try:
        assert ctl.wait(ctl.request())
        ctl.values["motion.speed"] = 0.4
        ctl.values["gait.stroke"] = 0.005
        assert ctl.request() is None  # the ramps no longer fit: a validation error
        err = recorder.errors[-1]
        assert err.kind == "invalid" and "ramp_time" in err.body
        assert ctl.current is not None and ctl.current.scenario.motion.speed == 0.1
    finally:
        ctl.close()


def test_stale_requests_are_dropped(recorder: _Recorder) -> None:
    ctl = recorder.controller(dynamics=False)
    try:
        speeds = [0.05 + 0.005 * i for i in range(12)]
        last = None
        for v in speeds:
            last = ctl.set_value("motion.speed", v)
            time.sleep(0.005)
        assert last is not None and ctl.wait(last)
        assert _wait(lambda: ctl.idle)
        assert ctl.current.scenario.motion.speed == pytest.approx(speeds[-1])
        delivered = recorder.previews + recorder.results
        assert len(delivered) < 2 * len(speeds)  # most requests were coalesced or dropped
        assert recorder.results[-1].scenario.motion.speed == pytest.approx(speeds[-1])
    finally:
        ctl.close()


def test_preset_load_sets_every_control(recorder: _Recorder) -> None:
    ctl = recorder.controller(dynamics=False)
    try:
        gen = ctl.load(presets.load("book-3.3.2"))
        assert ctl.wait(gen)
        assert ctl.values == control_values(presets.load("book-3.3.2"))
        assert ctl.current.scenario.motion.kind == "crab"
    finally:
        ctl.close()


def test_latest_worker_debounces_on_the_leading_edge() -> None:
    seen: list[tuple[int, float]] = []
    worker = LatestWorker(lambda item: seen.append((item, time.monotonic())), interval=0.1)
    try:
        t0 = time.monotonic()
        worker.submit(1)
        assert _wait(lambda: len(seen) == 1, 2.0)
        assert seen[0][1] - t0 < 0.05  # the first change starts at once
        for i in range(2, 8):
            worker.submit(i)
        assert _wait(lambda: worker.idle, 2.0)
        assert [s[0] for s in seen] == [1, 7]  # the burst became one more run, with the newest value
        assert seen[1][1] - seen[0][1] >= 0.095
    finally:
        worker.close()


# ---- per-frame arrays and readouts ---------------------------------------------------------------
DERIVED_ROBOT = {"robot.femur_length": 0.15, "robot.tibia_length": 0.12, "robot.middle_hip_shift": 0.05}


@pytest.fixture(scope="module", params=[{}, DERIVED_ROBOT], ids=["book-robot", "derived-robot"])
def view(request: pytest.FixtureRequest) -> RunView:
    scenario = presets.load(presets.DEFAULT).with_overrides(request.param)
    return build_view(scenario, plan(scenario))


def test_posed_links_put_the_footpads_on_the_planned_feet(view: RunView) -> None:
    rot = quaternion_to_matrix(view.base_wxyz)  # (n, 3, 3)
    pads = view.link_pos.reshape(view.n, 6, 4, 3)[:, :, 3]  # footpad frames in L0
    world = view.base_pos[:, None, :] + np.einsum("nij,nlj->nli", rot, pads)
    np.testing.assert_allclose(world, view.feet, atol=1e-9)
    norms = np.linalg.norm(view.link_wxyz, axis=-1)
    np.testing.assert_allclose(norms, 1.0, atol=1e-12)


def test_support_polygon_and_ground_projection(view: RunView) -> None:
    k = view.n // 2
    hull = view.support(k)
    assert set(hull.tolist()) <= set(np.flatnonzero(view.contact[k]).tolist())
    assert len(hull) >= 3
    assert abs(view.ground_z(k, view.com[k, :2])) < 1e-6  # flat ground at z = 0


def test_readouts_of_a_full_run() -> None:
    ctl = RunController(presets.load(presets.DEFAULT))
    try:
        assert ctl.wait(ctl.request())
        full = ctl.current
    finally:
        ctl.close()
    text = summary_markdown(full)
    for word in ("P_av", "E_s", "min NESM", "min DGSM", "max torque", "feasible"):
        assert word in text
    table = joint_table(full, 10)
    assert table.count("\n| ") >= 6 and "θ1" in table
    specs = plot_specs(full, leg=2)
    assert "stability" in specs
    if full.dynamics:
        assert {"forces", "torques", "power"} <= set(specs)
        assert specs["torques"].labels == ("coxa", "femur", "tibia")
        assert specs["power"].labels == ("mechanical", "electrical")
        assert f"(electrical {full.result.summary['P_el_av_W']:.3g} W)" in text
        mechanical, electrical = specs["power"].ys
        assert np.all(electrical > mechanical)  # the servos' idle power alone is 21.6 W
    spec = specs["stability"]
    data = spec.data(1.0)
    assert len(data) == len(spec.ys) + 2 and len(data[0]) == len(spec.x) + 2
    cursor = data[-1]
    assert np.count_nonzero(np.isfinite(cursor)) == 2
    i = int(np.flatnonzero(np.isfinite(cursor))[0])
    assert data[0][i] == data[0][i + 1] == pytest.approx(1.0)
    assert np.all(np.diff(data[0]) >= 0)


def test_control_ranges_come_from_the_schema() -> None:
    for control in CONTROLS:
        spec = field_spec(control.path)
        if control.kind in ("slider", "int"):
            assert spec.lo is not None and spec.hi is not None and spec.lo < spec.hi, control.path
        if control.kind == "dropdown":
            assert spec.choices, control.path
    assert field_spec("gait.duty_factor").lo == 0.5 and field_spec("gait.duty_factor").hi == 0.9


def test_the_header_states_the_whole_scenario() -> None:
    from server.lab.run import scenario_header

    book = presets.load("book-3.3.2")
    assert scenario_header(book).startswith("**book-3.3.2** · DF 0.75 · 3 cycles · crab at ")
    assert "70° from +Y" in scenario_header(book) and "bank 30°" in scenario_header(book)
    stairs = presets.load("tripod-flat").with_overrides({"terrain.kind": "stairs"})
    text = scenario_header(stairs)
    assert text.startswith("**custom (from tripod-flat)**") and "4 stairs up (5 cm rise, 25 cm tread" in text
    turning = scenario_header(presets.load("turning-left"))
    assert "turning left at 0.1 m/s on a 1.5 m radius" in turning and "flat ground" in turning


def test_warnings_fold_into_a_counted_list_and_plots_label_their_axes(lab) -> None:
    probe, sessions = _probe(lab, 1)
    session = sessions[-1]
    try:
        session.load_preset("book-3.3.2")
        view = _complete(session, "book-3.3.2")
        count = len(view.result.summary["warnings"])
        assert count >= 2
        assert _wait(lambda: session.warnings_folder.label == f"Warnings ({count})" and session.warnings_folder.visible)
        assert session.warnings.content.count("\n- ") == count - 1 and "Warnings" not in session.summary.content
        from server.lab.app import _uplot_axes

        for spec in session._specs.values():
            axes = _uplot_axes(spec)
            assert axes[0]["label"] == "time t (s)" and "(" in axes[1]["label"], spec.key
        assert session.legend_folder.visible
        session._on_display("legend", False)
        assert not session.legend_folder.visible
        assert session.time_slider.max == round(view.duration, 2)
    finally:
        probe.close()


_SYMBOL = re.compile(r"_|[a-z]\.[a-z]|[α-ωΑ-Ω]|[A-Za-z]\d|[=≥≤]")
"""A token that is a symbol, not a word: s_0, gait.stroke, β_G, s0, P_av_W."""


def test_every_hint_reads_words_first_and_the_symbol_after(lab) -> None:
    probe, _ = _probe(lab, 1)
    try:
        assert probe.wait_for(lambda m: (m.get("props") or {}).get("label") == "Load the best gait", timeout=20)
        hints = {
            m["props"]["label"]: m["props"]["hint"]
            for m in probe.messages()
            if m.get("type", "").startswith("Gui") and isinstance(m.get("props"), dict) and m["props"].get("hint")
        }
    finally:
        probe.close()
    assert {"Stroke (m)", "Bank (°)", "Preset", "Minimise", "Least NESM (mm)", "Vary body stroke (m)"} <= set(hints)
    for label, hint in hints.items():
        first_words = re.split(r"[\s,;:()]+", hint)[:3]
        assert hint[0].islower() and not any(_SYMBOL.search(w) for w in first_words), (label, hint)
    assert hints["Bank (°)"].endswith("(deg), β_G")
    assert hints["Vary body stroke (m)"] == "search the body stroke from 0.02 to 0.15 m, gait.stroke"
    assert hints["Vary duty factor"] == "search the duty factor from 0.5 to 0.9, gait.duty_factor"


def test_the_hint_style_is_in_the_panel_once(lab) -> None:
    from server.lab.hints import HINT_CSS

    probe, _ = _probe(lab, 1)
    try:
        styles = [
            m for m in probe.messages() if m.get("type") == "GuiHtmlMessage" and "<style>" in m["props"]["content"]
        ]
    finally:
        probe.close()
    assert len(styles) == 1 and HINT_CSS in styles[0]["props"]["content"]
    assert HINT_CSS.count("{") == HINT_CSS.count("}")
