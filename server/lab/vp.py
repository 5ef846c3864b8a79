"""The lab's virtual prototype: MuJoCo for the tab's run, in the background, shown beside the plan.

:class:`VpPanel` is the "Virtual prototype" folder of one tab. Its button runs
:func:`hexlab.vp.run_vp` on the run on screen (its plan and inverse dynamics) in a worker thread,
with a progress bar, while playback and the controls stay live. When it is done the panel

* plays the simulated robot as a translucent ghost (:class:`Ghost`), beside the planned one or on
  top of it, posed at the same time step as the plan;
* adds MuJoCo's normal force per leg and its ΣF_z (dashed) beside hexlab's to the force plot
  (:func:`with_vp_forces`);
* shows the report's headline (agrees, or tips at t = …) and a notification.

A run whose scenario no longer matches the one on screen is set aside: the ghost hides and the
headline asks for a new run. No web code is needed to compute anything here; the scene and GUI
handles are viser's.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser
from numpy.typing import NDArray

from hexlab.kinematics import leg_chain
from hexlab.meshes import body_meshes, leg_meshes
from hexlab.results import joint_columns
from hexlab.robot import book_robot
from server.lab.legs import LegParts
from server.lab.run import LEG_CSS, LatestWorker, NoteColor, PlotSpec, RunView, explain, part_poses

log = logging.getLogger("hexlab.lab")

FloatArray = NDArray[np.float64]

GHOST_COLOR = (46, 170, 120)
GHOST_OPACITY = 0.35
GHOST_BESIDE_M = 0.55
"""How far the ghost walks to the right of the plan (along the ground's x axis) when shown beside it (m)."""


@dataclass(frozen=True, eq=False)
class Ghost:
    """The simulated robot of one VP run as per-frame poses over the plan's rows (world G0).

    ``base_pos`` (n, 3) and ``base_wxyz`` (n, 4) are MuJoCo's trunk pose; ``link_pos`` and
    ``link_wxyz`` (n, 24, ·) the coxa, femur, tibia and footpad poses from MuJoCo's joint angles,
    in L0 from P0 as :class:`~server.lab.run.RunView` has them.
    """

    view: RunView
    run: Any  # hexlab.vp.VpRun (MuJoCo is imported only when a tab runs the prototype)
    base_pos: FloatArray
    base_wxyz: FloatArray
    link_pos: FloatArray
    link_wxyz: FloatArray

    @classmethod
    def of(cls, view: RunView, run: Any) -> Ghost:
        s = run.series
        n = view.n
        q = np.stack([s[c] for c in joint_columns("vp_q")], axis=1).reshape(n, 6, 3)
        link_pos, link_wxyz = part_poses(leg_chain(view.plan.robot, q), q)
        return cls(
            view=view,
            run=run,
            base_pos=np.column_stack([s["vp_base_x"], s["vp_base_y"], s["vp_base_z"]]),
            base_wxyz=np.column_stack([s["vp_base_qw"], s["vp_base_qx"], s["vp_base_qy"], s["vp_base_qz"]]),
            link_pos=link_pos,
            link_wxyz=link_wxyz,
        )

    def matches(self, view: RunView | None) -> bool:
        """Whether this ghost belongs to the run ``view`` shows (same scenario, same plan)."""
        return view is not None and view.scenario == self.view.scenario and view.plan is self.view.plan


def with_vp_forces(spec: PlotSpec, ghost: Ghost) -> PlotSpec:
    """The force plot ``spec`` with MuJoCo's per-leg F_z and both ΣF_z added (dashed: MuJoCo)."""
    view, s = ghost.view, ghost.run.series
    idx = np.searchsorted(view.t, spec.x - 1e-9)
    hexlab = view.result.series if view.result is not None else {}
    fz = np.stack([np.asarray(hexlab[f"f{i}_z"], dtype=float) for i in range(1, 7)], axis=1)[idx]
    fz_vp = np.stack([np.asarray(s[f"vp_f{i}_z"], dtype=float) for i in range(1, 7)], axis=1)[idx]
    ys = (*spec.ys, *fz_vp.T, fz.sum(axis=1), fz_vp.sum(axis=1))
    labels = (*spec.labels, *(f"VP leg {i}" for i in range(1, 7)), "ΣF_z", "VP ΣF_z")
    colors = (*spec.colors, *LEG_CSS, "#222222", "#222222")
    dashed = (*(spec.dashed or (False,) * len(spec.ys)), *(True,) * 6, False, True)
    finite = [y for y in ys if np.any(np.isfinite(y))]
    lo = float(min(np.nanmin(y) for y in finite))
    hi = float(max(np.nanmax(y) for y in finite))
    return PlotSpec(
        spec.key,
        "Foot normal forces f_z and ΣF_z (N) · dashed: MuJoCo",
        spec.x,
        ys,
        labels,
        colors,
        ("y",) * len(ys),
        lo,
        hi,
        y_label=spec.y_label,
        dashed=dashed,
    )


@dataclass(frozen=True)
class GhostMeshes:
    """The ghost's meshes of one robot geometry (``key``): body parts by name, leg links by side and part."""

    key: str
    body: dict[str, Any]
    legs: dict[str, dict[str, Any]]


class VpPanel:
    """The "Virtual prototype" folder of one lab tab, its background run and its ghost.

    ``current()`` gives the run on screen; ``lock`` is the tab's lock (held while the scene or
    the GUI changes); ``refresh()`` redraws the tab's plots (called, under the lock, when a VP
    run arrives). Every scene change happens under ``lock`` inside ``client.atomic()``, and on
    viser's event loop: ``call(fn, *args)`` runs ``fn`` there (:meth:`server.lab.app.Lab.call`;
    by default, in the calling thread).
    """

    def __init__(
        self,
        client: viser.ClientHandle,
        lock: threading.RLock,
        current: Callable[[], RunView | None],
        refresh: Callable[[], None],
        name: str = "lab-vp",
        call: Callable[..., Any] = lambda fn, *args: fn(*args),
    ) -> None:
        self.client = client
        self.lock = lock
        self.call = call
        self.current = current
        self.refresh = refresh
        self.ghost: Ghost | None = None
        self.beside = True
        self.runs = 0
        """VP runs finished in this tab (for tests)."""
        self._frame = -1
        self._step = -1
        self._robot_key: str | None = None
        self._base: viser.FrameHandle | None = None
        self._legs: LegParts | None = None
        self._payload: viser.MeshHandle | None = None
        self._done = threading.Event()
        self._worker = LatestWorker(self._work, 0.0, name)
        gui = client.gui
        with gui.add_folder("Virtual prototype"):
            self.button = gui.add_button(
                "Run in MuJoCo",
                icon=viser.Icon.PLAYER_PLAY,
                hint="drive this plan in a MuJoCo forward simulation (free body, compliant ground) and compare",
            )
            self.button.on_click(self._async(lambda _: self.start()))
            self.progress = gui.add_progress_bar(0.0, visible=False, animated=True)
            self.beside_box = gui.add_checkbox(
                "Ghost beside the plan",
                True,
                hint=f"draw MuJoCo's robot {GHOST_BESIDE_M:g} m to the right (off: on top of the planned one)",
            )
            self.beside_box.on_update(self._async(lambda e: self.set_beside(bool(e.target.value))))
            self.headline = gui.add_markdown(
                "*Runs the plan on screen in MuJoCo: the trunk free, the feet on "
                "compliant ground, the joints driven along the plan.*"
            )

    @staticmethod
    def _async(fn: Callable[[Any], Any]) -> Callable[[Any], Any]:
        async def callback(event: Any) -> None:  # viser awaits it on its event loop
            if event.client_id is not None:  # a change made in the tab, not by the lab
                fn(event)

        return callback

    # -- running -----------------------------------------------------------------------------------
    def start(self) -> bool:
        """Run the prototype for the run on screen in the background; False if it cannot start."""
        return bool(self.call(self._start))

    def _start(self) -> bool:
        view = self.current()
        if view is None or not view.complete or not view.dynamics:
            self._note("Wait for the run", "The virtual prototype needs the complete run with its dynamics.", "yellow")
            return False
        if not self.button.disabled:
            with self.lock:
                self.button.disabled = True
                self.progress.value = 0.0  # type: ignore[misc]  # viser: see [tool.mypy]
                self.progress.visible = True
                self.headline.content = "*running MuJoCo…*"
            self._done.clear()
            self._worker.submit(view)
        return True

    def wait(self, timeout: float = 60.0) -> bool:
        """Block until the run started last has finished (for tests and the bench)."""
        return self._done.wait(timeout)

    def _work(self, view: RunView) -> None:
        try:
            from hexlab.vp import run_vp

            run = run_vp(view.scenario, result=view.result, progress=self._progress)
            ghost = Ghost.of(view, run)
            meshes = self._meshes(view)  # here, not on the event loop, which keeps playing the tabs
        except Exception as err:  # noqa: BLE001 - every failure becomes a message
            if not isinstance(err, (ValueError, ImportError)):
                log.exception("the virtual prototype failed")
            problem = explain(err) if isinstance(err, ValueError) else None
            text = problem.body if problem is not None else f"{type(err).__name__}: {err}"
            self.call(self._failed, text)
            self._done.set()
            return
        self.call(self._arrived, view, run, ghost, meshes)
        self._done.set()

    def _failed(self, text: str) -> None:
        with self.lock, self.client.atomic():
            self.headline.content = f"**Virtual prototype not run:** {text}"
            self._idle()
        self._note("Virtual prototype not run", text, "red")

    def _arrived(self, view: RunView, run: Any, ghost: Ghost, meshes: GhostMeshes | None) -> None:
        from hexlab.vp import headline, verdict

        line = headline(run.report)
        with self.lock, self.client.atomic():
            self.ghost = ghost
            self.runs += 1
            self._idle()
            if ghost.matches(self.current()):
                first = self._base is None
                self._build(view, meshes)
                self._frame = -1
                self.show(self._step)
                if first and self.beside:
                    self._look_between(view)
                self.headline.content = _headline_markdown(run.report, verdict(run.report), line)
                self.refresh()
            else:
                self.headline.content = "*The scenario changed while MuJoCo ran: run it again.*"
        self.client.flush()
        word = verdict(run.report)
        color: dict[str, NoteColor] = {"agrees": "green", "drifts": "yellow"}
        self._note(f"Virtual prototype: {word}", line, color.get(word, "red"))

    def _progress(self, fraction: float) -> None:
        value = round(100.0 * fraction)
        if value != round(self.progress.value):
            self.call(setattr, self.progress, "value", float(value))

    def _idle(self) -> None:
        self.button.disabled = False
        self.progress.visible = False

    def _note(self, title: str, body: str, color: NoteColor) -> None:
        self.client.add_notification(title, body, color=color, auto_close_seconds=8.0)

    # -- showing -----------------------------------------------------------------------------------
    def on_view(self, view: RunView) -> None:
        """A new run is on screen (called under the tab's lock): keep the ghost only if it is its run."""
        if self.ghost is not None and not self.ghost.matches(view):
            self.ghost = None
            self._show_ghost(False)
            self.headline.content = "*The scenario changed: run the virtual prototype again.*"

    def extend_plots(self, view: RunView, specs: dict[str, PlotSpec]) -> dict[str, PlotSpec]:
        """``specs`` with MuJoCo's forces in the force plot when the ghost belongs to ``view``."""
        if self.ghost is not None and self.ghost.matches(view) and "forces" in specs:
            return {**specs, "forces": with_vp_forces(specs["forces"], self.ghost)}
        return specs

    def set_beside(self, beside: bool) -> None:
        """Draw the ghost beside the plan (True) or on top of it."""
        self.call(self._set_beside, beside)

    def _set_beside(self, beside: bool) -> None:
        with self.lock:
            self.beside = beside
            self._frame = -1
            self.show(self._step)

    def show(self, k: int) -> None:
        """Pose the ghost at step ``k`` of the run on screen (property updates only)."""
        self._step = k
        ghost = self.ghost
        if ghost is None or self._base is None or k < 0 or k == self._frame:
            return
        self._frame = k
        offset = ghost.view.plan.terrain.orientation[:, 0] * GHOST_BESIDE_M if self.beside else np.zeros(3)
        self._base.position = ghost.base_pos[k] + offset
        self._base.wxyz = ghost.base_wxyz[k]
        if self._legs is not None:
            self._legs.pose(ghost.link_pos[k], ghost.link_wxyz[k])
        self._show_ghost(True)

    def _look_between(self, view: RunView) -> None:
        """Aim the camera between the robot and the ghost, backed off a third, so that both are in view."""
        cam = self.client.camera
        if cam.update_timestamp == 0.0:  # the browser has not reported its camera yet
            return
        look = np.asarray(cam.look_at) + view.plan.terrain.orientation[:, 0] * GHOST_BESIDE_M / 2.0
        position = look + 1.35 * (np.asarray(cam.position) - np.asarray(cam.look_at))
        cam.look_at = look
        cam.position = position

    def _show_ghost(self, visible: bool) -> None:
        if self._base is not None and self._base.visible != visible:
            self._base.visible = visible

    def _meshes(self, view: RunView) -> GhostMeshes | None:
        """The ghost's meshes for the robot of ``view`` (its body, each side's legs), or None when the
        ghost on screen already has this robot's geometry."""
        robot = view.plan.robot
        key = robot.model_dump_json(include={"trunk", "coxa", "femur", "tibia", "pad_diameter"})
        if key == self._robot_key:
            return None
        shown = robot if robot.payload is not None else robot.model_copy(update={"payload": book_robot().payload})
        return GhostMeshes(key, body_meshes(shown), {side: leg_meshes(robot, side) for side in ("left", "right")})

    def _build(self, view: RunView, meshes: GhostMeshes | None) -> None:
        """Add the ghost's meshes once (again only if the robot's geometry changes)."""
        if meshes is not None and meshes.key != self._robot_key:
            self._robot_key = meshes.key
            scene = self.client.scene
            self._base = scene.add_frame("/vp/base", show_axes=False, visible=False)
            for name, mesh in meshes.body.items():
                handle = _ghost_mesh(scene, f"/vp/base/{name}", mesh)
                if name == "payload":
                    self._payload = handle
            self._legs = LegParts(
                scene, "/vp/base", meshes.legs, lambda leg, part: GHOST_COLOR, opacity=GHOST_OPACITY, shadows=False
            )
        if self._payload is not None:
            self._payload.visible = view.scenario.robot.payload

    def close(self) -> None:
        self._worker.close()


def _ghost_mesh(scene: viser.SceneApi, name: str, mesh: Any) -> viser.MeshHandle:
    return scene.add_mesh_simple(
        name,
        np.asarray(mesh.vertices, np.float32),
        np.asarray(mesh.faces, np.uint32),
        color=GHOST_COLOR,
        opacity=GHOST_OPACITY,
        flat_shading=False,
        material="standard",
        cast_shadow=False,
        receive_shadow=False,
    )


def _headline_markdown(report: dict[str, Any], word: str, line: str) -> str:
    """The panel's verdict and the report's main numbers."""
    dfz = [d for d in report["stance_dfz_mean_N"] if d is not None]
    rows = [
        (
            "ΣF_z − m·g",
            f"{100 * report['sum_fz_mean_rel']:+.2f} % (5–95 %: {100 * report['sum_fz_p05_rel']:+.1f} … "
            f"{100 * report['sum_fz_p95_rel']:+.1f} %)",
        ),
        ("stance \\|ΔF_z\\| per leg", f"{min(dfz):.2f} – {max(dfz):.2f} N" if dfz else "–"),
        (
            "contact agrees",
            f"{100 * min(report['contact_agreement']):.1f} – {100 * max(report['contact_agreement']):.1f} %",
        ),
        ("joint tracking", f"{report['tracking_max_deg']:.2f}°"),
        ("drift at the end", f"{1000 * float(np.linalg.norm(report['drift_m'])):.1f} mm"),
        ("largest tilt", f"{report['tilt_max_deg']:.2f}°"),
    ]
    return "\n".join([f"**{line}**", "", "| | |", "|---|---|", *(f"| {k} | {v} |" for k, v in rows)])
