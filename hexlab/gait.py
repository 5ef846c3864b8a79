"""Periodic wave gaits of six legs for any duty factor in [1/2, 1), and the cycle clock.

Phase (book Fig. 3.7, Table A.2, §3.2.6): a cycle is split into equal-time divisions; leg i
lifts off at the cycle phase ``φ_i`` and swings for ``1 − DF`` of the cycle. The book's tables for DF = 1/2, 2/3
and 3/4 are all reproduced by one rule: ``φ_1, φ_3, φ_5 = frac(DF), frac(2·DF), frac(3·DF)`` for
the left legs front to rear, and each right leg half a cycle after its left partner. A swing
window that would start before the run or end after it is dropped (the leg stays in support).
"""

from __future__ import annotations

import math
from bisect import bisect_left
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexlab.errors import InputError

FloatArray = NDArray[np.float64]


def wave_phases(duty_factor: float) -> FloatArray:
    """Lift-off phases of the book's wave gait.

    Args:
        duty_factor: the duty factor β, in [0.5, 1).

    Returns:
        φ_1..φ_6 in [0, 1), shape ``(6,)``.
    """
    left = np.mod(np.array([1.0, 2.0, 3.0]) * duty_factor, 1.0)
    phases = np.empty(6)
    phases[0::2] = left
    phases[1::2] = np.mod(left + 0.5, 1.0)
    return np.where(np.isclose(phases, 1.0), 0.0, phases)


@dataclass(frozen=True)
class CycleClock:
    """Cycle end times of a run: cycle k spans ``[ends[k-1], ends[k]]`` with ``ends[-1]`` = 0."""

    ends: FloatArray

    @cached_property
    def starts(self) -> FloatArray:
        """Start time of each cycle (s)."""
        return np.concatenate([[0.0], self.ends[:-1]])

    @cached_property
    def _bounds(self) -> tuple[list[float], list[float]]:
        """Starts and ends as Python floats, for the scalar paths of :meth:`phase` and :meth:`time`."""
        return self.starts.tolist(), self.ends.tolist()

    @property
    def cycles(self) -> int:
        """Number of cycles n."""
        return len(self.ends)

    def phase(self, t: ArrayLike) -> FloatArray:
        """Global gait phase Φ(t) = (k − 1) + (t − T_{k−1})/(T_k − T_{k−1}).

        Args:
            t: times (s), any shape.

        Returns:
            Φ in [0, n], the shape of ``t``.
        """
        if isinstance(t, float):  # the planner's many single times: same arithmetic, no array
            starts, ends = self._bounds
            k = min(bisect_left(ends, t), len(ends) - 1)
            return np.float64(k + (t - starts[k]) / (ends[k] - starts[k]))
        t = np.asarray(t, dtype=float)
        k = np.clip(np.searchsorted(self.ends, t, side="left"), 0, self.cycles - 1)
        start = self.starts[k]
        return k + (t - start) / (self.ends[k] - start)

    def time(self, phase: ArrayLike) -> FloatArray:
        """Inverse of :meth:`phase`: the time at a global phase.

        Args:
            phase: Φ in [0, n], any shape.

        Returns:
            The times (s), the shape of ``phase``.
        """
        if isinstance(phase, float):
            starts, ends = self._bounds
            k = min(max(math.floor(phase), 0), len(ends) - 1)
            return np.float64(starts[k] + (phase - k) * (ends[k] - starts[k]))
        phase = np.asarray(phase, dtype=float)
        k = np.clip(np.floor(phase).astype(int), 0, self.cycles - 1)
        return self.starts[k] + (phase - k) * (self.ends[k] - self.starts[k])


@dataclass(frozen=True)
class Gait:
    """A regular gait: duty factor, per-leg lift-off phases, and a run of ``clock.cycles`` cycles."""

    duty_factor: float
    phases: FloatArray
    clock: CycleClock

    @classmethod
    def wave(
        cls, duty_factor: float, clock: CycleClock, *, phases: ArrayLike | None = None, first_swing: int | None = None
    ) -> Gait:
        """The book's wave gait, or user-given lift-off phases.

        Args:
            duty_factor: the duty factor β, in [0.5, 1).
            clock: the run's cycles.
            phases: lift-off phases of legs 1..6 in [0, 1) instead of the wave gait's.
            first_swing: a leg 1..6: the phases are shifted so that leg lifts at phase 0.

        Returns:
            The :class:`Gait`.

        Raises:
            hexlab.errors.InputError: a duty factor out of [0.5, 1), or phases that are not 6 values.
        """
        if not 0.5 <= duty_factor < 1.0:
            raise InputError(
                f"duty_factor = {duty_factor} is out of range [0.5, 1)",
                argument="duty_factor",
                value=duty_factor,
                expected="[0.5, 1)",
            )
        ph = wave_phases(duty_factor) if phases is None else np.mod(np.asarray(phases, dtype=float), 1.0)
        if first_swing is not None:
            ph = np.mod(ph - ph[first_swing - 1], 1.0)
        if ph.shape != (6,):
            raise InputError(
                f"phases must hold 6 values (legs 1..6), got {ph.shape}",
                argument="phases",
                value=ph.shape,
                expected="6 values",
            )
        return cls(duty_factor=duty_factor, phases=ph, clock=clock)

    @property
    def swing_fraction(self) -> float:
        """1 − DF: the part of each cycle a leg spends in the air."""
        return 1.0 - self.duty_factor

    def swing_windows(self, leg: int) -> list[tuple[float, float]]:
        """Swing intervals of one leg, in time order.

        Args:
            leg: the leg, 0-based (0..5).

        Returns:
            ``(t_lift-off, t_touchdown)`` pairs (s), clipped to the run.
        """
        return list(self._windows[leg])

    @cached_property
    def _windows(self) -> tuple[tuple[tuple[float, float], ...], ...]:
        """The swing intervals of legs 1..6 (the gait is immutable: made once)."""
        n, time = self.clock.cycles, self.clock.time
        out = []
        for phase in self.phases.tolist():
            windows = []
            for k in range(-1, n + 1):
                start = phase + k
                end = start + self.swing_fraction
                if start >= -1e-12 and end <= n + 1e-12:
                    windows.append((float(time(max(start, 0.0))), float(time(min(end, float(n))))))
            out.append(tuple(windows))
        return tuple(out)

    def in_support(self, t: ArrayLike) -> NDArray[np.bool_]:
        """Contact flags: True where the leg is on the ground.

        Args:
            t: times (s), any shape.

        Returns:
            Flags of shape ``t.shape + (6,)``.
        """
        t = np.asarray(t, dtype=float)
        support = np.ones(t.shape + (6,), dtype=bool)
        for leg in range(6):
            for start, end in self.swing_windows(leg):
                support[..., leg] &= ~((t > start + 1e-12) & (t < end - 1e-12))
        return support
