"""Wave-gait schedules: the book's tables, duty factors, support counts."""

from __future__ import annotations

import numpy as np
import pytest

from hexlab.gait import CycleClock, Gait, wave_phases

CLOCK = CycleClock(ends=np.array([2.4, 4.4, 6.8]))


def test_book_tables_of_lift_off_divisions() -> None:
    # Table A.2: m2 in sixths of a cycle, legs 1..6 (DF 2/3 leg 4: −1 ≡ 5)
    np.testing.assert_allclose(wave_phases(0.5) * 6, [3, 0, 0, 3, 3, 0])
    np.testing.assert_allclose(wave_phases(2 / 3) * 6, [4, 1, 2, 5, 0, 3])
    np.testing.assert_allclose(wave_phases(0.75) * 6, [4.5, 1.5, 3, 0, 1.5, 4.5])


def test_tripods_alternate() -> None:
    gait = Gait.wave(0.5, CLOCK)
    t = np.linspace(0, 6.8, 6801)
    support = gait.in_support(t)
    first_half = (t > 0.05) & (t < 1.15)
    second_half = (t > 1.25) & (t < 2.35)
    assert np.all(support[first_half][:, [0, 3, 4]]) and not np.any(support[first_half][:, [1, 2, 5]])
    assert np.all(support[second_half][:, [1, 2, 5]]) and not np.any(support[second_half][:, [0, 3, 4]])


def test_book_support_sets_for_three_quarters() -> None:
    """Book §4.2.1.2 (DF 3/4): within a cycle the supports are 1-2-3-5-6, 1-3-4-6, 1-2-4-5-6, 2-3-4-5."""
    gait = Gait.wave(0.75, CLOCK)
    mids = CLOCK.time(np.array([0.75, 2.25, 3.75, 5.25]) / 6.0 + 1.0)  # middle of each quarter, cycle 2
    sets = [tuple(np.flatnonzero(s) + 1) for s in gait.in_support(mids)]
    assert sets == [(1, 2, 3, 5, 6), (1, 3, 4, 6), (1, 2, 4, 5, 6), (2, 3, 4, 5)]


@pytest.mark.parametrize("duty", [0.5, 0.55, 0.6, 2 / 3, 0.7, 0.75, 0.8, 0.85, 0.9])
def test_each_leg_supports_df_of_every_cycle_and_three_feet_stay_down(duty: float) -> None:
    gait = Gait.wave(duty, CLOCK)
    t = np.linspace(0, 6.8, 68001)
    support = gait.in_support(t)
    assert support.sum(axis=1).min() >= 3
    phase = CLOCK.phase(t)
    middle = (phase >= 1) & (phase < 2)  # a full cycle with no dropped windows
    fraction = support[middle].mean(axis=0)
    np.testing.assert_allclose(fraction, duty, atol=2e-3)


def test_user_phases_and_clock_inverse() -> None:
    gait = Gait.wave(0.5, CLOCK, phases=[0.1, 0.6, 0.6, 0.1, 0.1, 0.6])
    assert gait.swing_windows(0)[0][0] == pytest.approx(CLOCK.time(0.1))
    np.testing.assert_allclose(CLOCK.time(CLOCK.phase(np.array([0.3, 3.0, 6.7]))), [0.3, 3.0, 6.7])
    with pytest.raises(ValueError, match="duty_factor"):
        Gait.wave(0.4, CLOCK)
