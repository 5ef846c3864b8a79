"""The cubic STEP profile of ADAMS (book Eqs. 3.41–3.43) and its derivatives.

Every trunk rate, swing coordinate, slip speed, contact-damping ramp and friction transition of
the book is built from this one function. It is vectorised: ``x`` may be any array.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def step(x: ArrayLike, x0: float, h0: float, x1: float, h1: float) -> NDArray[np.float64]:
    """Cubic Heaviside from ``h0`` at ``x0`` to ``h1`` at ``x1``: ``h0 + (h1-h0)·Δ²(3-2Δ)``.

    Held at ``h0`` on the ``x0`` side and at ``h1`` on the ``x1`` side; ``x0 > x1`` is allowed
    (the formula is symmetric under swapping the two ends).
    """
    delta = _unit(x, x0, x1)
    return h0 + (h1 - h0) * delta * delta * (3.0 - 2.0 * delta)


def step_rate(x: ArrayLike, x0: float, h0: float, x1: float, h1: float) -> NDArray[np.float64]:
    """First derivative d/dx of :func:`step`: ``6(h1-h0)Δ(1-Δ)/(x1-x0)``, zero outside."""
    delta = _unit(x, x0, x1)
    return 6.0 * (h1 - h0) * delta * (1.0 - delta) / (x1 - x0)


def step_accel(x: ArrayLike, x0: float, h0: float, x1: float, h1: float) -> NDArray[np.float64]:
    """Second derivative of :func:`step`: ``6(h1-h0)(1-2Δ)/(x1-x0)²`` inside, zero outside.

    It jumps at both ends: this is the "abrupt" acceleration the book reports.
    """
    x = np.asarray(x, dtype=float)
    delta = _unit(x, x0, x1)
    inside = (x - x0) * (x - x1) < 0.0
    return np.where(inside, 6.0 * (h1 - h0) * (1.0 - 2.0 * delta) / (x1 - x0) ** 2, 0.0)


def _unit(x: ArrayLike, x0: float, x1: float) -> NDArray[np.float64]:
    if x1 == x0:
        raise ValueError(f"step: the two ends coincide (x0 = x1 = {x0})")
    return np.clip((np.asarray(x, dtype=float) - x0) / (x1 - x0), 0.0, 1.0)
