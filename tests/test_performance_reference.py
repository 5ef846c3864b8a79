"""Speed-ups must not change the answers: every series column and summary key of nine runs,
against a reference written by the code before issue 15's optimisations (docs/performance.md),
its ``mu_required`` and the summary keys made from it rewritten once when the μ* programs became
exact (they had been biased by up to 2e-6, docs/physics.md "The friction a step needs").
Columns and keys added since (the electrical energy) are not in the reference; every one that is
must be there, in the same order, with the same values.

Numbers agree to ``|a − b| ≤ atol + rtol·|b|``, text, flags and ``None`` exactly: to 1e-9 and
1e-9 (:data:`STRICT`) on the platform that wrote the reference (same CPU features, BLAS core and
library versions, :func:`platform_key`), where an unchanged chain of floating-point operations
gives the same bits; the :data:`SOLVER_LIMITED` cases and every case on another platform to
:data:`PORTABLE`, the solvers' own tolerances (with numpy's AVX-512 kernels off and OpenBLAS on
its Haswell core the unchanged code moves the softened stage's forces by 1e-7 N and the exact
cone's, Clarabel's interior point, by 5e-5 N). The reference,
tests/data/performance_reference.npz, is regenerated (only when a change of the answers is
intended, and then in a commit that says why) with

    .venv/bin/python tests/test_performance_reference.py
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hexlab import presets
from hexlab.results import Result
from hexlab.simulate import simulate

REFERENCE = Path(__file__).parent / "data" / "performance_reference.npz"
STRICT = (1e-9, 1e-9)
"""(atol, rtol) on the platform that wrote the reference."""
PORTABLE = (1e-4, 1e-5)
"""(atol, rtol) elsewhere: the solvers' tolerances (N, N·m, μ)."""
TEXT_ROWS_FLIPPED = 0.02
"""Elsewhere, the share of a text column's rows that may differ: a row of ``binding`` names a
constraint whose dual lies within the solver's tolerance of :data:`DUAL_TOLERANCE
<hexlab.distribution.DUAL_TOLERANCE>` on one platform and not on the other."""
SOLVER_LIMITED = frozenset({"book-3.3.1", "book-3.3.2", "tripod-flat-cone-impact"})
"""Cases whose answers a solver defines only to its tolerance, compared to :data:`PORTABLE`
everywhere: the exact cone (Clarabel, interior point), the softened stage of every step of
case 3.3.2, and the μ* of case 3.3.1's tipping steps (their normal forces near zero). Formulas
upstream that are as exact as before but round differently in the last bit (the joint rates'
closed-form solve in place of an LU solve; the foot maps from the joints' Jacobians at the origin
in place of each foot frame's) move them by up to 7e-6 N, 1.5e-7 N and 3.2e-7."""
NUMBER = re.compile(r"\d+(?:\.\d+)?(?:e[-+]?\d+)?")
CASES: dict[str, tuple[str, dict[str, Any], bool]] = {
    # name: (preset, overrides, kinematics only)
    "tripod-flat": ("tripod-flat", {}, False),
    "tripod-flat-kinematics": ("tripod-flat", {}, True),
    "bank-crab": ("bank-crab", {}, False),  # DF 3/4 crab on a bank
    "book-3.3.1": ("book-3.3.1", {}, False),  # tipping steps
    "book-3.3.2": ("book-3.3.2", {}, False),  # every step beyond μ: soft stage, μ* from the constraints alone
    "tripod-flat-cone-impact": (
        "tripod-flat",
        {"dynamics.friction_model": "cone", "dynamics.impact": "superpose"},
        False,
    ),
    "slope-up-pyramid8": ("slope-up", {"dynamics.friction_model": "pyramid8"}, False),
    "rough-ground": ("rough-ground", {}, False),  # Method II footholds, uneven normals
    "stairs-down-kinematics": ("stairs-down", {}, True),  # a swing that lifts before it moves
}


def _run(case: str) -> Result:
    preset, overrides, kinematics_only = CASES[case]
    scenario = presets.load(preset)
    if overrides:
        scenario = scenario.with_overrides(overrides)
    return simulate(scenario, kinematics_only=kinematics_only)


def platform_key() -> str:
    """What decides the bits of a run here: CPU, numpy's enabled SIMD features, the OpenBLAS core
    asked for, and the numerical libraries' versions (JSON text)."""
    import os
    import platform
    from importlib.metadata import version

    from numpy._core._multiarray_umath import __cpu_features__

    cpu = Path("/proc/cpuinfo")
    model = [line for line in cpu.read_text().splitlines() if line.startswith("model name")][:1] if cpu.exists() else []
    return json.dumps(
        {
            "machine": platform.machine(),
            "cpu": model,
            "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"),
            "simd": sorted(name for name, on in __cpu_features__.items() if on),
            "versions": {name: version(name) for name in ("numpy", "scipy", "pin", "daqp", "clarabel")},
        },
        sort_keys=True,
    )


def write_reference() -> None:
    """Run every case and store its series (float64, text as unicode) and summary (JSON)."""
    arrays: dict[str, np.ndarray] = {"platform": np.array(platform_key())}
    for case in CASES:
        result = _run(case)
        arrays[f"{case}/summary"] = np.array(json.dumps(result.summary, sort_keys=True))
        arrays[f"{case}/columns"] = np.array(list(result.series), dtype=str)
        for name, values in result.series.items():
            values = np.asarray(values)
            arrays[f"{case}/{name}"] = values if values.dtype.kind in "U" else values.astype(np.float64)
    REFERENCE.parent.mkdir(exist_ok=True)
    np.savez_compressed(REFERENCE, **arrays)


def _mismatches(got: Any, want: Any, where: str, tolerance: tuple[float, float] = STRICT) -> list[str]:
    """Where ``got`` differs from ``want`` (numbers beyond ``tolerance`` (atol, rtol), anything
    else unequal)."""
    if isinstance(want, dict):
        if not isinstance(got, dict) or set(got) != set(want):
            return [f"{where}: keys {sorted(got) if isinstance(got, dict) else got!r} != {sorted(want)}"]
        return [m for key in want for m in _mismatches(got[key], want[key], f"{where}.{key}", tolerance)]
    if isinstance(want, list):
        if not isinstance(got, list) or len(got) != len(want):
            return [f"{where}: {got!r} != {want!r}"]
        return [m for i, (g, w) in enumerate(zip(got, want)) for m in _mismatches(g, w, f"{where}[{i}]", tolerance)]
    if isinstance(want, float) and not isinstance(got, bool) and isinstance(got, (int, float)):
        atol, rtol = tolerance
        if math.isnan(want) and math.isnan(got) or abs(got - want) <= atol + rtol * abs(want):
            return []
        return [f"{where}: {got!r} != {want!r}"]
    if isinstance(want, str) and isinstance(got, str) and tolerance != STRICT:
        return [] if _same_text(got, want) else [f"{where}: {got!r} != {want!r}"]
    return [] if got == want and type(got) is type(want) else [f"{where}: {got!r} != {want!r}"]


def _same_text(got: str, want: str) -> bool:
    """Equal words and integers (legs, counts), and decimals within 1 % or one unit of their last
    printed digit (a message prints a figure the solvers' tolerance may move across a rounding
    boundary)."""
    if NUMBER.sub("#", got) != NUMBER.sub("#", want):
        return False
    for g, w in zip(NUMBER.findall(got), NUMBER.findall(want)):
        if "." not in w:
            if g != w:
                return False
            continue
        last_digit = 10.0 ** -len(w.split(".")[1].split("e")[0])
        if abs(float(g) - float(w)) > max(0.01 * abs(float(w)), last_digit):
            return False
    return True


@pytest.fixture(scope="module")
def reference() -> Any:
    return np.load(REFERENCE)


@pytest.mark.parametrize("case", list(CASES))
def test_series_and_summary_match_the_reference(case: str, reference: Any) -> None:
    same_platform = str(reference["platform"]) == platform_key()
    atol, rtol = STRICT if same_platform and case not in SOLVER_LIMITED else PORTABLE
    result = _run(case)
    columns = reference[f"{case}/columns"].tolist()
    assert [c for c in result.series if c in columns] == columns, "a reference column is gone or moved"
    for name in columns:
        want = reference[f"{case}/{name}"]
        got = np.asarray(result.series[name])
        if want.dtype.kind == "U" and (atol, rtol) == STRICT:
            assert got.tolist() == want.tolist(), name
        elif want.dtype.kind == "U":
            flipped = sum(not _same_text(g, w) for g, w in zip(got.tolist(), want.tolist()))
            assert len(got) == len(want) and flipped <= TEXT_ROWS_FLIPPED * len(want), (name, flipped)
        else:
            np.testing.assert_allclose(got.astype(np.float64), want, rtol=rtol, atol=atol, equal_nan=True, err_msg=name)
    want_summary = json.loads(str(reference[f"{case}/summary"]))
    summary = json.loads(json.dumps({key: result.summary[key] for key in want_summary if key in result.summary}))
    assert _mismatches(summary, want_summary, "summary", (atol, rtol)) == []


def test_the_block_diagonal_of_the_distribution_is_scipys() -> None:
    from scipy.linalg import block_diag

    from hexlab.distribution import _block_diag

    rng = np.random.default_rng(3)
    for shape in [(1, 3, 3), (3, 3, 3), (4, 1, 3), (6, 3, 3), (5, 2, 3)]:
        blocks = rng.normal(size=shape)
        assert np.array_equal(_block_diag(blocks), block_diag(*blocks))


def test_the_comparison_can_fail() -> None:
    assert _mismatches({"a": 1.0, "b": ["x", None]}, {"a": 1.0 + 1e-12, "b": ["x", None]}, "s") == []
    assert _mismatches({"a": 1.0 + 1e-6}, {"a": 1.0}, "s") == ["s.a: 1.000001 != 1.0"]
    assert _mismatches({"a": None}, {"a": 0.0}, "s") and _mismatches({"a": True}, {"a": 1.0}, "s")
    assert _mismatches({"w": ["one"]}, {"w": ["one", "two"]}, "s")
    assert _mismatches({"a": 1.0 + 1e-6}, {"a": 1.0}, "s", PORTABLE) == []
    assert _mismatches({"w": ["needs μ ≥ 0.846 at 2.25 s"]}, {"w": ["needs μ ≥ 0.847 at 2.25 s"]}, "s", PORTABLE) == []
    assert _mismatches({"w": ["needs μ ≥ 0.9 at 2.25 s"]}, {"w": ["needs μ ≥ 0.846 at 2.25 s"]}, "s", PORTABLE)
    assert _mismatches({"w": ["legs 2-3"]}, {"w": ["legs 2-4"]}, "s", PORTABLE)
    assert _mismatches({"w": ["L1 friction"]}, {"w": ["L1 femur torque"]}, "s", PORTABLE)


if __name__ == "__main__":
    write_reference()
    print(f"wrote {REFERENCE} ({REFERENCE.stat().st_size / 1e6:.2f} MB)")
