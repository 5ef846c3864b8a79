"""The cubic STEP profile of ADAMS (book Eqs. 3.41–3.43) and its derivatives.

Every trunk rate, swing coordinate, slip speed, contact-damping ramp and friction transition of
the book is built from this one function. It is vectorised: ``x`` may be any array, and the ends and
levels arrays that broadcast with it (a step per sample).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexlab.errors import InputError

Level = float | NDArray[np.float64]
"""An end or a level of a step: a number, or an array broadcasting with ``x`` (one per sample)."""


def step(x: ArrayLike, x0: Level, h0: Level, x1: Level, h1: Level) -> NDArray[np.float64]:
    """Cubic Heaviside from ``h0`` at ``x0`` to ``h1`` at ``x1``: ``h0 + (h1-h0)·Δ²(3-2Δ)``.

    Held at ``h0`` on the ``x0`` side and at ``h1`` on the ``x1`` side; ``x0 > x1`` is allowed
    (the formula is symmetric under swapping the two ends).

    Args:
        x: where to evaluate (any shape; in the unit of the ends, e.g. s or m).
        x0: the start of the step, broadcasting with ``x``.
        h0: the level at and before ``x0``.
        x1: the end of the step (≠ ``x0``), broadcasting with ``x``.
        h1: the level at and after ``x1``.

    Returns:
        The profile, shape of ``x`` broadcast with the ends and levels, in the unit of the levels.

    Raises:
        hexlab.errors.InputError: ``x0`` equals ``x1`` (anywhere, for arrays).
    """
    delta = _unit(x, x0, x1)
    return h0 + (h1 - h0) * delta * delta * (3.0 - 2.0 * delta)


def step_rate(x: ArrayLike, x0: Level, h0: Level, x1: Level, h1: Level) -> NDArray[np.float64]:
    """First derivative d/dx of :func:`step`: ``6(h1-h0)Δ(1-Δ)/(x1-x0)``, zero outside.

    Args:
        x: where to evaluate (any shape; in the unit of the ends, e.g. s or m).
        x0: the start of the step, broadcasting with ``x``.
        h0: the level at and before ``x0``.
        x1: the end of the step (≠ ``x0``), broadcasting with ``x``.
        h1: the level at and after ``x1``.

    Returns:
        The rate, shape as :func:`step`, in level units per unit of ``x``.

    Raises:
        hexlab.errors.InputError: ``x0`` equals ``x1``.
    """
    delta = _unit(x, x0, x1)
    return 6.0 * (h1 - h0) * delta * (1.0 - delta) / (x1 - x0)


def step_accel(x: ArrayLike, x0: Level, h0: Level, x1: Level, h1: Level) -> NDArray[np.float64]:
    """Second derivative of :func:`step`: ``6(h1-h0)(1-2Δ)/(x1-x0)²`` inside, zero outside.

    It jumps at both ends: this is the "abrupt" acceleration the book reports.

    Args:
        x: where to evaluate (any shape; in the unit of the ends, e.g. s or m).
        x0: the start of the step, broadcasting with ``x``.
        h0: the level at and before ``x0``.
        x1: the end of the step (≠ ``x0``), broadcasting with ``x``.
        h1: the level at and after ``x1``.

    Returns:
        The second derivative, shape as :func:`step`, in level units per unit of ``x`` squared.

    Raises:
        hexlab.errors.InputError: ``x0`` equals ``x1``.
    """
    x = np.asarray(x, dtype=float)
    delta = _unit(x, x0, x1)
    inside = (x - x0) * (x - x1) < 0.0
    return np.where(inside, 6.0 * (h1 - h0) * (1.0 - 2.0 * delta) / (x1 - x0) ** 2, 0.0)


def _unit(x: ArrayLike, x0: Level, x1: Level) -> NDArray[np.float64]:
    same = np.asarray(x1) == np.asarray(x0)
    if np.any(same):
        raise InputError(f"step: the two ends coincide (x0 = x1 = {np.broadcast_to(x0, same.shape)[same].flat[0]})")
    return np.clip((np.asarray(x, dtype=float) - x0) / (x1 - x0), 0.0, 1.0)


class StepSum:
    """A sum of cubic steps ``f(t) = f0 + Σ_k step(t, a_k, 0, b_k, c_k)``, with exact calculus.

    Every rate profile of the book is one: a ramp–plateau–ramp is a step up and a step down, a
    per-cycle pulse a step up to the peak and back. ``integral`` is ∫_{t_ref}^{t} f (closed form),
    so positions follow from rates without numerical integration. Vectorised over ``t``.

    Args:
        starts: start time ``a_k`` of each step (s), shape ``(k,)``.
        ends: end time ``b_k`` of each step (s), shape ``(k,)``, each after its start.
        changes: change ``c_k`` of each step (in the profile's unit, e.g. m/s), shape ``(k,)``.
        offset: the constant ``f0`` (the profile's unit).
        t_ref: the time ``t_ref`` (s) from which :meth:`integral` integrates.

    Raises:
        hexlab.errors.InputError: the three arrays differ in length, or a step ends at or before
            its start.
    """

    def __init__(
        self,
        starts: ArrayLike = (),
        ends: ArrayLike = (),
        changes: ArrayLike = (),
        *,
        offset: float = 0.0,
        t_ref: float = 0.0,
    ) -> None:
        self.a = np.asarray(starts, dtype=float).reshape(-1)
        self.b = np.asarray(ends, dtype=float).reshape(-1)
        self.c = np.asarray(changes, dtype=float).reshape(-1)
        if not (self.a.shape == self.b.shape == self.c.shape) or np.any(self.b <= self.a):
            raise InputError("StepSum: each step needs start < end and one change")
        self.offset, self.t_ref = float(offset), float(t_ref)

    def add(self, start: float, end: float, change: float) -> None:
        """Add one step of ``change`` from ``start`` to ``end`` (ignored when ``change`` is 0).

        Args:
            start: the step's start time (s).
            end: its end time (s), after ``start``.
            change: the change of the profile over the step (the profile's unit).

        Raises:
            hexlab.errors.InputError: ``end`` is not after ``start`` (for a nonzero ``change``).
        """
        if change == 0.0:
            return
        if end <= start:
            raise InputError(f"StepSum.add: start {start} must be before end {end}")
        self.a, self.b, self.c = np.append(self.a, start), np.append(self.b, end), np.append(self.c, change)

    def _delta(self, t: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        t = np.asarray(t, dtype=float)[..., None]
        return t, np.clip((t - self.a) / (self.b - self.a), 0.0, 1.0)

    def value(self, t: ArrayLike) -> NDArray[np.float64]:
        """The profile f(t).

        Args:
            t: times (s), any shape.

        Returns:
            The profile at ``t``, shape of ``t`` (the profile's unit).
        """
        if not len(self.a):  # no steps: the constant (a sum over none is +0.0)
            return self.offset + np.zeros(np.shape(t))
        _, d = self._delta(t)
        return self.offset + (self.c * d * d * (3.0 - 2.0 * d)).sum(-1)

    def rate(self, t: ArrayLike) -> NDArray[np.float64]:
        """The rate df/dt.

        Args:
            t: times (s), any shape.

        Returns:
            df/dt, shape of ``t`` (the profile's unit per s).
        """
        if not len(self.a):
            return np.zeros(np.shape(t))
        _, d = self._delta(t)
        return (6.0 * self.c * d * (1.0 - d) / (self.b - self.a)).sum(-1)

    def accel(self, t: ArrayLike) -> NDArray[np.float64]:
        """The acceleration d²f/dt² (zero outside each step; it jumps at the step ends).

        Args:
            t: times (s), any shape.

        Returns:
            d²f/dt², shape of ``t`` (the profile's unit per s²).
        """
        tt, d = self._delta(t)
        inside = (tt > self.a) & (tt < self.b)
        return np.where(inside, 6.0 * self.c * (1.0 - 2.0 * d) / (self.b - self.a) ** 2, 0.0).sum(-1)

    def integral(self, t: ArrayLike) -> NDArray[np.float64]:
        """∫ f from ``t_ref`` to t, exactly (closed form).

        Args:
            t: times (s), any shape.

        Returns:
            ∫ f dt from ``t_ref`` to ``t``, shape of ``t`` (the profile's unit times s).
        """
        return self._antiderivative(t) - self._antiderivative(self.t_ref)

    def _antiderivative(self, t: ArrayLike) -> NDArray[np.float64]:
        if not len(self.a):
            return self.offset * np.asarray(t, dtype=float) + 0.0
        tt, d = self._delta(t)
        width = self.b - self.a
        inside = self.c * width * (d**3 - 0.5 * d**4)
        after = np.maximum(tt - self.b, 0.0) * self.c
        return self.offset * tt[..., 0] + (inside + after).sum(-1)
