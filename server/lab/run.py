"""The lab's runs, without any web code: background recomputation and per-frame display arrays.

:class:`RunController` holds one tab's scenario (a preset plus the control values), recomputes it
in the background when a control changes and hands the result to callbacks:

1. a *preview* (the motion plan alone, tens of milliseconds) so the new motion shows at once, then
2. the *full* run of :func:`hexlab.simulate.simulate` on that same plan (with dynamics unless
   the lab was started with ``dynamics=False``) for the summary, plots and forces. It starts as
   soon as the plan is made, while the preview is being delivered, and is delivered after it. A full run
   that takes longer than :data:`PROGRESS_DELAY_S` reports how far it is (``on_progress``, a
   :class:`RunProgress` at most every :data:`PROGRESS_INTERVAL_S`), from the pipeline's per-step
   callback.

Each stage runs on its own thread per tab and always takes the newest request; a result whose
request is no longer the newest is dropped. The preview stage is debounced on the leading edge:
the first change starts at once, changes that follow within ``debounce`` seconds are coalesced
into one more run.

:class:`RunView` turns a plan (and a result) into the arrays the scene poses every frame: base and
link poses in one vectorised pass, so a playback frame is only indexing.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import ValidationError

from hexlab.errors import (
    ClusterError,
    HexlabError,
    InfeasibleRunError,
    InputError,
    JobQueueFullError,
    MissingExtraError,
    ScenarioError,
    StoreUnavailableError,
    UnreachableFootError,
    VpError,
)
from hexlab.kinematics import LegChain, link_quaternions
from hexlab.planner import MotionPlan, plan
from hexlab.results import Result
from hexlab.robot import JOINT_NAMES, LEG_NAMES
from hexlab.scenario import Scenario, describe_errors
from hexlab.simulate import simulate
from hexlab.stability import support_polygon
from server.lab.schema import control_values

log = logging.getLogger("hexlab.lab")

FloatArray = NDArray[np.float64]

LEG_COLORS: NDArray[np.uint8] = np.array(
    [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (23, 190, 207)],
    dtype=np.uint8,
)
"""One colour per leg 1..6, shared by footpads, force arrows, trajectories and plots."""

LEG_CSS = tuple(f"rgb({r},{g},{b})" for r, g, b in LEG_COLORS.tolist())
PROGRESS_DELAY_S = 0.3
"""A full run reports progress only once it has taken this long (s): quick runs just appear."""
PROGRESS_INTERVAL_S = 0.2
"""Least time between two progress reports of one run (s): a few updates a second."""
LINK_PARTS = ("coxa", "femur", "tibia", "footpad")
"""The four posed parts of every leg; the footpad uses the tibia's axes at the tip P_i3."""


# ---- per-frame arrays --------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class RunView:
    """Everything the scene shows of one run, as arrays over the ``n`` time steps (world G0).

    ``link_pos``/``link_wxyz`` (n, 24, ·) are the poses of coxa, femur, tibia and footpad of legs
    1..6 (leg-major) in the body frame L0 from P0, ready for frames under the floating-base frame.
    ``forces`` (n, 6, 3), ``edges`` (n, 2; legs 1..6 at the least-stable support edge, 0 = none),
    ``zmp`` (n, 2), ``tipping`` (n,) and ``binding`` (n,) come from the full result and are ``None``
    when it lacks them.
    """

    scenario: Scenario
    plan: MotionPlan
    result: Result | None
    t: FloatArray
    base_pos: FloatArray
    base_wxyz: FloatArray
    link_pos: FloatArray
    link_wxyz: FloatArray
    feet: FloatArray
    contact: NDArray[np.bool_]
    com: FloatArray
    normals: FloatArray
    bounds: tuple[float, float, float, float]
    forces: FloatArray | None = None
    edges: NDArray[np.int64] | None = None
    zmp: FloatArray | None = None
    tipping: NDArray[np.bool_] | None = None
    binding: NDArray[np.str_] | None = None
    dynamics: bool = False
    note: str = ""
    created: float = field(default_factory=time.perf_counter)

    @property
    def n(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def complete(self) -> bool:
        """Whether the full result (summary, stability, plots) is in."""
        return self.result is not None

    def frame_at(self, time_s: float) -> int:
        """Index of the step at (or just before) ``time_s``."""
        k = int(np.searchsorted(self.t, time_s + 1e-9, side="right")) - 1
        return min(max(k, 0), self.n - 1)

    def support(self, k: int) -> NDArray[np.intp]:
        """Stance legs (0-based) of step ``k`` in counter-clockwise hull order."""
        legs = np.flatnonzero(self.contact[k])
        if len(legs) == 0:
            return legs
        return legs[support_polygon(self.feet[k, legs])]

    def ground_z(self, k: int, xy: FloatArray) -> float:
        """Height of the plane through the stance feet of step ``k`` below the point ``xy``."""
        legs = np.flatnonzero(self.contact[k])
        feet = self.feet[k, legs] if len(legs) else self.feet[k]
        if len(feet) >= 3:
            a = np.column_stack([feet[:, 0], feet[:, 1], np.ones(len(feet))])
            coef, *_ = np.linalg.lstsq(a, feet[:, 2], rcond=None)
            if np.all(np.isfinite(coef)):
                return float(coef[0] * xy[0] + coef[1] * xy[1] + coef[2])
        return float(np.mean(feet[:, 2]))

    def with_result(self, result: Result, dynamics: bool, note: str = "") -> RunView:
        """This view with the result's forces, stability edge and ZMP added."""
        s = result.series
        forces = None
        if all(f"f{i}_z" in s for i in range(1, 7)):
            forces = np.stack(
                [np.column_stack([s[f"f{i}_x"], s[f"f{i}_y"], s[f"f{i}_z"]]) for i in range(1, 7)], axis=1
            ).astype(float)
        edges = None
        if "nesm_edge_a" in s and "nesm_edge_b" in s:
            edges = np.column_stack([s["nesm_edge_a"], s["nesm_edge_b"]]).astype(np.int64)
        zmp = np.column_stack([s["zmp_x"], s["zmp_y"]]).astype(float) if "zmp_x" in s and "zmp_y" in s else None
        tipping = np.asarray(s["tipping"], dtype=bool) if "tipping" in s else None
        binding = np.asarray(s["binding"], dtype=str) if "binding" in s else None
        return replace(
            self,
            result=result,
            forces=forces,
            edges=edges,
            zmp=zmp,
            tipping=tipping,
            binding=binding,
            dynamics=dynamics,
            note=note,
            created=time.perf_counter(),
        )


def part_poses(chain: LegChain, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Positions (n, 24, 3) and orientations (n, 24, 4, wxyz) in L0 of the :data:`LINK_PARTS` of
    legs 1..6 (leg-major) over a run: coxa, femur, tibia and footpad at S_i, P_i1, P_i2 and P_i3,
    the footpad with the tibia's axes; ``chain`` is the legs' forward kinematics at joint angles
    ``q`` (n, 6, 3)."""
    n = len(q)
    return chain.points.reshape(n, 24, 3), link_quaternions(q)[:, :, [0, 1, 2, 2]].reshape(n, 24, 4)


def build_view(scenario: Scenario, motion: MotionPlan) -> RunView:
    """Per-frame arrays of a plan: base pose, link poses in L0, feet, contacts, COM, normals."""
    link_pos, link_wxyz = part_poses(motion.legs, motion.q)
    terrain = motion.terrain
    if scenario.dynamics.friction_frame == "G0":
        normals = np.broadcast_to(np.array([0.0, 0.0, 1.0]), motion.feet.shape).copy()
    else:
        g = terrain.to_terrain(motion.feet)
        normals = terrain.normal_world(g[..., 0], g[..., 1])
    return RunView(
        scenario=scenario,
        plan=motion,
        result=None,
        t=np.asarray(motion.t, dtype=float),
        base_pos=np.asarray(motion.base_position, dtype=float),
        base_wxyz=motion.base_quaternion,
        link_pos=link_pos,
        link_wxyz=link_wxyz,
        feet=np.asarray(motion.feet, dtype=float),
        contact=np.asarray(motion.contact, dtype=bool),
        com=np.asarray(motion.com, dtype=float),
        normals=np.asarray(normals, dtype=float),
        bounds=footprint(motion),
    )


def footprint(motion: MotionPlan, margin: float = 0.4, snap: float = 0.25) -> tuple[float, float, float, float]:
    """A rectangle in the terrain frame G around the feet and the base path (x0, x1, y0, y1, m).

    Snapped outward to ``snap`` so small changes of the run keep the same terrain mesh.
    """
    pts = motion.terrain.to_terrain(np.concatenate([motion.feet.reshape(-1, 3), motion.base_position]))
    lo, hi = pts[:, :2].min(axis=0) - margin, pts[:, :2].max(axis=0) + margin
    lo, hi = np.floor(lo / snap) * snap, np.ceil(hi / snap) * snap
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


# ---- background recomputation ------------------------------------------------------------------
class LatestWorker:
    """A thread that runs ``fn`` on the newest submitted item, dropping the ones it skipped.

    With ``interval > 0`` two runs start at least ``interval`` seconds apart; the first item after
    a quiet spell starts at once (leading-edge debounce).
    """

    def __init__(self, fn: Callable[[Any], None], interval: float = 0.0, name: str = "lab-worker") -> None:
        self._fn = fn
        self._interval = interval
        self._cond = threading.Condition()
        self._pending: Any = None
        self._has_pending = False
        self._stopped = False
        self._running = False
        self._last_start = -math.inf
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, item: Any) -> None:
        with self._cond:
            self._pending, self._has_pending = item, True
            self._cond.notify_all()

    @property
    def idle(self) -> bool:
        with self._cond:
            return not self._has_pending and not self._running

    def close(self, timeout: float = 5.0) -> None:
        with self._cond:
            self._stopped = True
            self._cond.notify_all()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def _loop(self) -> None:
        while True:
            with self._cond:
                while not self._has_pending and not self._stopped:
                    self._cond.wait()
                while not self._stopped and (now := time.monotonic()) < self._last_start + self._interval:
                    self._cond.wait(self._last_start + self._interval - now)
                if self._stopped:
                    return
                item, self._pending, self._has_pending = self._pending, None, False
                self._last_start = time.monotonic()
                self._running = True
            try:
                self._fn(item)
            except Exception:  # a bug in a stage must not kill the tab's worker
                log.exception("lab worker %s failed", self._thread.name)
            finally:
                with self._cond:
                    self._running = False
                    self._cond.notify_all()


class ResultCache:
    """A small thread-safe LRU of full results keyed by scenario JSON and the dynamics flag."""

    def __init__(self, size: int = 24) -> None:
        self._size = size
        self._items: OrderedDict[tuple[str, bool], Result] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, scenario: Scenario, dynamics: bool) -> Result | None:
        key = (scenario.model_dump_json(), dynamics)
        with self._lock:
            result = self._items.get(key)
            if result is not None:
                self._items.move_to_end(key)
            return result

    def put(self, scenario: Scenario, dynamics: bool, result: Result) -> None:
        key = (scenario.model_dump_json(), dynamics)
        with self._lock:
            self._items[key] = result
            self._items.move_to_end(key)
            while len(self._items) > self._size:
                self._items.popitem(last=False)


@dataclass(frozen=True)
class LabError:
    """A request the lab could not run, in words for a notification (never a traceback)."""

    title: str
    body: str
    kind: str  # "invalid" | "unreachable" | "failed"
    leg: int | None = None
    time: float | None = None


NoteColor = Literal["green", "yellow", "red"]
"""The colours of the lab's notifications (viser's names): done, warning, failure."""

NOTICE_BY_ERROR: dict[type[HexlabError], tuple[str, str]] = {
    HexlabError: ("Cannot run this scenario", "invalid"),
    ScenarioError: ("Invalid scenario", "invalid"),
    InputError: ("Cannot run this scenario", "invalid"),
    UnreachableFootError: ("Leg {leg} ({leg_name}) cannot reach its foothold{when}", "unreachable"),
    InfeasibleRunError: ("Infeasible run", "invalid"),
    VpError: ("The virtual prototype cannot run", "failed"),
    MissingExtraError: ("Not installed on this server", "failed"),
    ClusterError: ("The cluster does not answer", "failed"),
    JobQueueFullError: ("The job queue is full", "failed"),
    StoreUnavailableError: ("The job store cannot be written", "failed"),
}
"""The one place hexlab's errors become the lab's notifications: every
:class:`~hexlab.errors.HexlabError` class → (title, :attr:`LabError.kind`); the message is the body.
A class missing here takes its nearest listed base's row; a test checks that every class is listed."""


def explain(err: Exception) -> LabError:
    """A notification-ready description of why a request failed."""
    if isinstance(err, ValidationError):
        lines = describe_errors(err)
        return LabError("Invalid scenario", "; ".join(lines), "invalid")
    if isinstance(err, HexlabError):
        title, kind = next(NOTICE_BY_ERROR[c] for c in type(err).__mro__ if c in NOTICE_BY_ERROR)
        if isinstance(err, UnreachableFootError):
            when = f" at t = {err.time:.2f} s" if err.time is not None else " in its neutral stance"
            title = title.format(leg=err.leg, leg_name=LEG_NAMES[err.leg - 1], when=when)
            return LabError(title, str(err), kind, leg=err.leg, time=err.time)
        return LabError(title, str(err), kind)
    if isinstance(err, (ValueError, KeyError)):
        return LabError("Cannot run this scenario", str(err).strip("'\""), "invalid")
    return LabError("The run failed", f"{type(err).__name__}: {err}", "failed")


def run_full(
    scenario: Scenario,
    dynamics: bool | None = None,
    motion: MotionPlan | None = None,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[Result, bool, str]:
    """``simulate(scenario)``, with dynamics unless ``dynamics`` is False; reuses ``motion`` (the
    preview's plan) when given; ``progress(done, total)`` per time step of the dynamics.
    Returns (result, dynamics?, note)."""
    if dynamics is False:
        return (
            simulate(scenario, kinematics_only=True, motion=motion),
            False,
            "kinematics only (dynamics not requested)",
        )
    return simulate(scenario, motion=motion, progress=progress), True, ""


@dataclass(frozen=True)
class RunProgress:
    """How far the full run of request ``generation`` is: ``done`` of ``total`` time steps solved,
    after ``elapsed_s`` seconds."""

    generation: int
    done: int
    total: int
    elapsed_s: float

    def text(self, width: int = 20) -> str:
        """``computing dynamics… 120/266 steps ████████░░░░ 45 %`` (a bar of ``width`` cells)."""
        share = self.done / self.total if self.total else 1.0
        filled = round(share * width)
        return (
            f"computing dynamics… {self.done}/{self.total} steps {'█' * filled}{'░' * (width - filled)} "
            f"{share * 100:.0f} %"
        )


class _ProgressReporter:
    """The pipeline's per-step callback for one full run: two comparisons per step, and a
    :class:`RunProgress` to ``report`` after :data:`PROGRESS_DELAY_S`, at most every
    :data:`PROGRESS_INTERVAL_S`, while the run's request is still the newest."""

    def __init__(self, generation: int, current: Callable[[int], bool], report: Callable[[RunProgress], None]) -> None:
        self.generation, self._current, self._report = generation, current, report
        self._start = time.perf_counter()
        self._next = self._start + PROGRESS_DELAY_S

    def __call__(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if now < self._next or done >= total:
            return
        self._next = now + PROGRESS_INTERVAL_S
        if self._current(self.generation):
            self._report(RunProgress(self.generation, done, total, now - self._start))


class RunController:
    """The scenario of one lab tab and its background recomputation (no web code).

    ``values`` maps control paths to values on top of the ``base`` scenario (a preset). Callbacks
    run on the worker threads: ``on_preview(view)`` with the plan only, ``on_result(view)`` with
    the full result, ``on_error(LabError)`` when the newest request cannot run. ``current`` is the
    last good view delivered. ``on_progress(RunProgress)`` tells how far a long full run is (on
    its worker thread, before its ``on_result``).
    """

    def __init__(
        self,
        base: Scenario,
        *,
        on_preview: Callable[[RunView], None] | None = None,
        on_result: Callable[[RunView], None] | None = None,
        on_error: Callable[[LabError], None] | None = None,
        on_progress: Callable[[RunProgress], None] | None = None,
        cache: ResultCache | None = None,
        debounce: float = 0.1,
        dynamics: bool | None = None,
        name: str = "lab",
    ) -> None:
        self.base = base
        self.values: dict[str, Any] = control_values(base)
        self.on_preview = on_preview or (lambda view: None)
        self.on_result = on_result or (lambda view: None)
        self.on_error = on_error or (lambda err: None)
        self.on_progress = on_progress
        self.cache = cache if cache is not None else ResultCache()
        self.dynamics = dynamics
        self.current: RunView | None = None
        self.last_error: LabError | None = None
        self.generation = 0
        self.requested_at: dict[int, float] = {}
        self._lock = threading.Lock()
        self._delivered = threading.Condition(self._lock)
        self._done_generation = -1
        self._preview = LatestWorker(self._run_preview, debounce, f"{name}-preview")
        self._full = LatestWorker(self._run_full, 0.0, f"{name}-full")

    # -- requests --------------------------------------------------------------------------------
    def scenario(self) -> Scenario:
        """The scenario the controls describe (raises ``ValidationError`` if they don't fit)."""
        return self.base.with_overrides(self.values)

    def set_value(self, path: str, value: Any) -> int | None:
        """Change one control and recompute; returns the request's generation (None if invalid)."""
        self.values[path] = value
        return self.request()

    def load(self, base: Scenario) -> int | None:
        """Start from another scenario (a preset): every control takes its value."""
        self.base = base
        self.values = control_values(base)
        return self.request()

    def request(self) -> int | None:
        """Recompute the scenario of the current values in the background."""
        try:
            scenario = self.scenario()
        except (ValidationError, ValueError, KeyError) as err:
            self._fail(None, explain(err))
            return None
        with self._lock:
            self.generation += 1
            gen = self.generation
            self.requested_at[gen] = time.perf_counter()
            for old in [g for g in self.requested_at if g < gen - 8]:
                del self.requested_at[old]
        self._preview.submit((gen, scenario))
        return gen

    def wait(self, generation: int, timeout: float = 30.0, complete: bool = True) -> bool:
        """Block until ``generation`` (or a newer one) was delivered; ``complete``: the full run."""
        deadline = time.monotonic() + timeout
        with self._delivered:
            while True:
                cur = self.current
                done = self._done_generation >= generation
                if done and (not complete or (cur is not None and cur.complete) or self.last_error is not None):
                    return True
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._delivered.wait(remaining)

    @property
    def idle(self) -> bool:
        """No request waiting or running."""
        return self._preview.idle and self._full.idle

    def close(self) -> None:
        self._preview.close()
        self._full.close()

    # -- stages ----------------------------------------------------------------------------------
    def _is_current(self, gen: int) -> bool:
        with self._lock:
            return gen == self.generation

    def _run_preview(self, item: tuple[int, Scenario]) -> None:
        gen, scenario = item
        if not self._is_current(gen):
            return
        dyn = self.dynamics is not False
        cached = self.cache.get(scenario, dyn)
        try:
            if cached is not None:
                motion = cached.extras["plan"]
                view = build_view(scenario, motion).with_result(cached, dyn, cached.extras.get("lab_note", ""))
                self._deliver(gen, view, self.on_result)
                return
            view = build_view(scenario, plan(scenario))
        except Exception as err:  # noqa: BLE001 - every failure becomes a notification
            if not isinstance(err, (ValueError, KeyError)):
                log.exception("planning failed")
            self._fail(gen, explain(err))
            return
        if self._is_current(gen):
            self._full.submit((gen, scenario, view))  # the dynamics start while the preview is shown
            self._deliver(gen, view, self.on_preview)

    def _run_full(self, item: tuple[int, Scenario, RunView]) -> None:
        gen, scenario, view = item
        if not self._is_current(gen):
            return
        reporter = None if self.on_progress is None else _ProgressReporter(gen, self._is_current, self.on_progress)
        try:
            result, dyn, note = run_full(scenario, self.dynamics, view.plan, progress=reporter)
        except Exception as err:  # noqa: BLE001
            if not isinstance(err, (ValueError, KeyError)):
                log.exception("simulation failed")
            self._fail(gen, explain(err))
            return
        result.extras["lab_note"] = note
        self.cache.put(scenario, dyn, result)
        with self._delivered:  # the full view follows its preview, never the other way round
            while self._done_generation < gen and gen == self.generation:
                self._delivered.wait(0.1)
        self._deliver(gen, view.with_result(result, dyn, note), self.on_result)

    def _deliver(self, gen: int, view: RunView, callback: Callable[[RunView], None]) -> bool:
        with self._lock:
            if gen != self.generation:
                return False
            self.current = view
            self.last_error = None
        try:
            callback(view)
        finally:
            with self._delivered:
                self._done_generation = max(self._done_generation, gen)
                self._delivered.notify_all()
        return True

    def _fail(self, gen: int | None, err: LabError) -> None:
        with self._lock:
            if gen is not None and gen != self.generation:
                return
            self.last_error = err
        try:
            self.on_error(err)
        finally:
            with self._delivered:
                if gen is not None:
                    self._done_generation = max(self._done_generation, gen)
                self._delivered.notify_all()


# ---- readouts ----------------------------------------------------------------------------------
def _fmt(value: Any, unit: str = "", digits: int = 3, scale: float = 1.0) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{float(value) * scale:.{digits}g} {unit}".strip()


def scenario_header(scenario: Scenario) -> str:
    """One line that states the whole scenario: preset (or "custom, from" it), DF and cycles, the
    motion with its speed and angle or radius, and the ground with its parameters."""
    from hexlab import presets

    name = scenario.name
    if name in presets.names() and presets.load(name) != scenario:
        name = f"custom (from {name})"
    m, t = scenario.motion, scenario.terrain
    motion = f"{m.kind} at {m.speed:.3g} m/s"
    if m.kind == "crab":
        motion += f", {m.crab_direction_deg:.3g}° from +Y"
    elif m.kind == "turning":
        motion = f"turning {m.turn_direction} at {m.speed:.3g} m/s on a {m.turn_radius:.3g} m radius"
    ground = {
        "flat": "flat ground",
        "stairs": f"{t.stair_count} stairs {t.stair_direction} ({t.stair_rise * 100:.3g} cm "
        f"rise, {t.stair_tread * 100:.3g} cm tread, from {t.stair_start:.3g} m)",
        "rough": f"rough ground (±{t.rough_amplitude * 100:.3g} cm, {t.rough_wavelength:.3g} m wavelength)",
        "heightmap": "a height map",
    }[t.kind]
    if t.kind == "flat" and t.landing_heights is not None:
        ground = "footholds given per leg and cycle (Method I)"
    tilt = [f"{label} {value:.3g}°" for label, value in (("slope", t.slope_deg), ("bank", t.bank_deg)) if value]
    ground += (", " + ", ".join(tilt) if tilt else "") + f", μ {t.mu:.3g}"
    return f"**{name}** · DF {scenario.gait.duty_factor:.3g} · {scenario.gait.cycles} cycles · {motion} · {ground}"


def summary_markdown(view: RunView | None, error: LabError | None = None) -> str:
    """The summary panel: the scenario, energy, margins, torque, friction and feasibility of a run
    (its warnings go to their own folded list, :func:`warnings_markdown`)."""
    if view is None:
        text = "*computing the first run…*"
        return text + (f"\n\n**Not run: {error.title}**" if error else "")
    sc = view.scenario
    lines = [scenario_header(sc)]
    if not view.complete:
        lines.append("\n*computing dynamics and stability…*")
    else:
        s = view.result.summary if view.result else {}
        feasible = s.get("feasible", True)
        rows = [
            ("duration · distance", f"{_fmt(s.get('duration_s'), 's')} · {_fmt(s.get('distance_m'), 'm')}"),
            ("P_av", f"{_fmt(s.get('P_av_W'), 'W')} (electrical {_fmt(s.get('P_el_av_W'), 'W')})"),
            ("E_s", f"{_fmt(s.get('E_s'))} (electrical {_fmt(s.get('E_s_el'))})"),
            ("min NESM", _fmt(s.get("nesm_min_m"), "mm", scale=1e3)),
            ("min DGSM", _fmt(s.get("dgsm_min"), "kg·m²/s")),
            ("max torque", _fmt(s.get("tau_max_Nm"), "N·m")),
            ("μ needed · ground", f"{mu_needed_text(s)} · {sc.terrain.mu:g}"),
            ("feasible", "yes" if feasible else "**NO**"),
        ]
        if s.get("tipping_steps"):
            rows.insert(-1, ("tips", f"**{tipping_text(s)}**"))
        lines.append("\n| | |\n|---|---|")
        lines += [f"| {k} | {v} |" for k, v in rows]
        if view.note:
            lines.append(f"\n*{view.note}*")
    if error is not None:
        lines.append(f"\n**Not run: {error.title}.** Showing the last good run.")
    return "\n".join(lines)


def warnings_markdown(view: RunView | None) -> tuple[int, str]:
    """The run's warnings as a markdown list, and how many there are."""
    warnings = list(view.result.summary.get("warnings", [])) if view is not None and view.result else []
    return len(warnings), "\n".join(f"- {w}" for w in warnings)


def mu_needed_text(summary: dict[str, Any]) -> str:
    """The μ the run needs in its friction model, or why no μ helps."""
    need = summary.get("mu_required_max")
    if need is None:
        return "none helps" if "mu_required_max" in summary else "—"
    return f"{need:.3f}"


def tipping_text(summary: dict[str, Any]) -> str:
    """``would tip at t = 2.25 s over legs 2 – 3`` from the run's first tipping edge."""
    edges = sorted(summary.get("tipping_edges") or [], key=lambda e: e["first_s"])
    if not edges:
        return ""
    first = edges[0]
    legs = " – ".join(str(leg) for leg in first["legs"]) or "none"
    return f"would tip at t = {first['first_s']:.2f} s over legs {legs}"


def suggested_mu(summary: dict[str, Any], ground_mu: float) -> float | None:
    """The ground μ to offer when the run needs more (or much less) friction than it has: the
    needed μ rounded up to 0.001, so the run is feasible there; None when no μ helps."""
    need = summary.get("mu_required_max")
    if need is None:
        return None
    offer = math.ceil(need * 1000.0 + 1e-3) / 1000.0
    return offer if offer != ground_mu else None


def joint_table(view: RunView | None, k: int) -> str:
    """Markdown table of the 18 joint angles (deg) and torques (N·m) at step ``k``."""
    if view is None:
        return ""
    q = np.degrees(view.plan.q[k])
    series = view.result.series if view.result is not None else {}
    has_tau = all(f"tau1_{j}" in series for j in JOINT_NAMES)
    head = "| leg | θ1 | β2 | β3 |" + (" τ1 | τ2 | τ3 |" if has_tau else "") + " F_z |"
    sep = "|---" * (5 + (3 if has_tau else 0)) + "|"
    rows = [f"*t = {view.t[k]:.2f} s (step {k + 1}/{view.n})* · angles in °, torques in N·m, F_z in N", "", head, sep]
    for i in range(6):
        stance = "●" if view.contact[k, i] else "○"
        cells = [f"{stance} {i + 1}"] + [f"{q[i, j]:.1f}" for j in range(3)]
        if has_tau:
            cells += [f"{series[f'tau{i + 1}_{j}'][k]:.2f}" for j in JOINT_NAMES]
        cells.append(f"{view.forces[k, i, 2]:.1f}" if view.forces is not None else "–")
        rows.append("| " + " | ".join(cells) + " |")
    rows.append("\n● stance ○ swing")
    return "\n".join(rows)


@dataclass(frozen=True)
class PlotSpec:
    """One live plot: x (time), y series with labels/colours, and the range of its cursor line."""

    key: str
    title: str
    x: FloatArray
    ys: tuple[FloatArray, ...]
    labels: tuple[str, ...]
    colors: tuple[str, ...]
    scales: tuple[str, ...]
    lo: float
    hi: float
    y_label: str = ""
    dashed: tuple[bool, ...] = ()
    """Which series are drawn dashed (none when empty)."""

    def data(self, t_now: float | None) -> tuple[FloatArray, ...]:
        """uPlot data with a vertical cursor line at ``t_now`` (two extra samples; NaN elsewhere)."""
        x, ys = self.x, self.ys
        if t_now is None or not len(x):
            return (x, *ys, np.full(len(x), np.nan))
        t_now = float(np.clip(t_now, x[0], x[-1]))
        i = int(np.searchsorted(x, t_now))
        xx = np.insert(x, i, [t_now, t_now])
        out = [xx]
        for y in ys:
            yi = float(np.interp(t_now, x, y)) if np.all(np.isfinite(y)) else np.nan
            out.append(np.insert(y, i, [yi, yi]))
        cursor = np.full(len(xx), np.nan)
        cursor[i], cursor[i + 1] = self.lo, self.hi
        out.append(cursor)
        return tuple(out)


def _decimate(view: RunView, limit: int = 400) -> NDArray[np.intp]:
    step = max(1, math.ceil(view.n / limit))
    idx = np.arange(0, view.n, step)
    return idx if idx[-1] == view.n - 1 else np.append(idx, view.n - 1)


def plot_specs(view: RunView, leg: int) -> dict[str, PlotSpec]:
    """The live plots of a complete run: foot normal forces, leg torques, power, stability."""
    if view.result is None:
        return {}
    s = view.result.series
    idx = _decimate(view)
    x = view.t[idx]

    def spec(key: str, title: str, cols: list[tuple[str, str, str, float, str]], y_label: str) -> PlotSpec | None:
        present = [c for c in cols if c[0] in s]
        if not present:
            return None
        ys = tuple(np.asarray(s[c[0]], dtype=float)[idx] * c[3] for c in present)
        left = [y for y, c in zip(ys, present) if c[4] == "y" and np.any(np.isfinite(y))]
        lo = float(min(np.nanmin(y) for y in left)) if left else 0.0
        hi = float(max(np.nanmax(y) for y in left)) if left else 1.0
        if hi - lo < 1e-9:
            lo, hi = lo - 1.0, hi + 1.0
        return PlotSpec(
            key,
            title,
            x,
            ys,
            tuple(c[1] for c in present),
            tuple(c[2] for c in present),
            tuple(c[4] for c in present),
            lo,
            hi,
            y_label,
        )

    joint_css = ("#1b9e77", "#d95f02", "#7570b3")
    out = {
        "forces": spec(
            "forces",
            "Foot normal forces f_z (N)",
            [(f"f{i}_z", f"leg {i}", LEG_CSS[i - 1], 1.0, "y") for i in range(1, 7)],
            "force (N)",
        ),
        "torques": spec(
            "torques",
            f"Joint torques of leg {leg} (N·m)",
            [(f"tau{leg}_{j}", j, joint_css[n], 1.0, "y") for n, j in enumerate(JOINT_NAMES)],
            "torque (N·m)",
        ),
        "power": spec(
            "power",
            "Total power: the book's joint power and the servos' electrical power (W)",
            [("power_W", "mechanical", "#e6550d", 1.0, "y"), ("power_el_W", "electrical", "#756bb1", 1.0, "y")],
            "power (W)",
        ),
        "stability": spec(
            "stability",
            "Stability: NESM, SSM (mm) · DGSM",
            [
                ("nesm_m", "NESM mm", "#3182bd", 1e3, "y"),
                ("ssm_m", "SSM mm", "#9ecae1", 1e3, "y"),
                ("dgsm", "DGSM", "#31a354", 1.0, "dgsm"),
            ],
            "margin (mm)",
        ),
    }
    return {k: v for k, v in out.items() if v is not None}
