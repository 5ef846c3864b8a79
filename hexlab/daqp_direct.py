"""daqp's C solver ``daqp_quadprog`` called directly, for the many small QPs of a run.

``daqp.solve`` spends more time on its Python side (memoryviews, new output arrays, the
``info`` dict) than on a force-distribution QP itself: about 6 µs of a 13 µs call. The same C
function is exported by the ``daqp`` extension module; here it is called through :mod:`ctypes`
with the problem's arrays given by address, so a batch of problems of one shape (the steps of a
run with the same stance) is solved with no conversion and no allocation per problem. The
library is opened as a :class:`ctypes.PyDLL`, which keeps the GIL during the call: releasing it
for a few microseconds gains nothing, and where another thread holds the interpreter (the lab's
event loop beside a full run) every release queues the solver thread for a switch interval
(5 ms) before it may go on.

The answers are those of ``daqp.solve`` bit for bit: the same C function on the same arrays with
the same settings (``daqp_default_settings``, and the proximal weight and tolerance where
given). Only the layout of daqp's problem and result structs is assumed (unchanged from 0.9 to
0.11); for any other daqp version, or where the library cannot be opened, :class:`Batch` calls
``daqp.solve`` instead, with the same results.

Problem, in daqp's convention: ``min ½xᵀHx + fᵀx`` s.t. ``lower ≤ A·x ≤ upper``, each row an
inequality (sense 0) or an equality (sense 5); no simple bounds.
"""

from __future__ import annotations

import ctypes
from importlib.metadata import version

import daqp
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

LAYOUT_VERSIONS = ("0.9.", "0.10.", "0.11.")
"""daqp releases whose ``DAQPProblem`` and ``DAQPResult`` structs are the ones declared here (read
from the sources of 0.9.1 and 0.11.0, where they are the same, as are the offsets of ``eps_prox``
and ``eta_prox``;
``DAQPSettings`` grew at its end between them, which the settings buffer's size allows for)."""
_SETTINGS_BYTES = 512
"""Room for daqp's ``DAQPSettings`` (136 bytes in 0.11), filled by ``daqp_default_settings``."""
_EPS_PROX_OFFSET = 56
"""Byte offset of ``eps_prox`` in ``DAQPSettings``: five doubles, two ints, one double before it;
``eta_prox``, the double after it, follows at 64."""
_ETA_PROX_OFFSET = 64


class _Problem(ctypes.Structure):
    _fields_ = [
        ("n", ctypes.c_int),
        ("m", ctypes.c_int),
        ("ms", ctypes.c_int),
        ("H", ctypes.c_void_p),
        ("f", ctypes.c_void_p),
        ("A", ctypes.c_void_p),
        ("bupper", ctypes.c_void_p),
        ("blower", ctypes.c_void_p),
        ("sense", ctypes.c_void_p),
        ("break_points", ctypes.c_void_p),
        ("nh", ctypes.c_int),
        ("problem_type", ctypes.c_int),
    ]


class _Result(ctypes.Structure):
    _fields_ = [
        ("x", ctypes.c_void_p),
        ("lam", ctypes.c_void_p),
        ("fval", ctypes.c_double),
        ("soft_slack", ctypes.c_double),
        ("exitflag", ctypes.c_int),
        ("iter", ctypes.c_int),
        ("nodes", ctypes.c_int),
        ("solve_time", ctypes.c_double),
        ("setup_time", ctypes.c_double),
    ]


_PROBLEM_BYTES, _RESULT_BYTES = ctypes.sizeof(_Problem), ctypes.sizeof(_Result)
_PROBLEM_DTYPE, _RESULT_DTYPE = np.dtype(_Problem), np.dtype(_Result)


def _library() -> ctypes.CDLL | None:
    """The daqp extension module opened as a C library, or None where its structs may differ."""
    if not version("daqp").startswith(LAYOUT_VERSIONS) or daqp.__file__ is None:
        return None
    try:
        lib = ctypes.PyDLL(daqp.__file__)  # holds the GIL: a few-µs call must not queue for it again
        lib.daqp_quadprog.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        lib.daqp_quadprog.restype = None
        lib.daqp_default_settings.argtypes = [ctypes.c_void_p]
        lib.daqp_default_settings.restype = None
    except (OSError, AttributeError):
        return None
    return lib


_LIB = _library()
DIRECT = _LIB is not None
"""Whether :class:`Batch` calls daqp's C function directly (else through ``daqp.solve``)."""


def _settings(eps_prox: float | None, eta_prox: float | None) -> ctypes.Array[ctypes.c_char]:
    """daqp's default settings, with the proximal weight ``eps_prox`` and the proximal
    iterations' tolerance ``eta_prox`` where given."""
    assert _LIB is not None
    settings = ctypes.create_string_buffer(_SETTINGS_BYTES)
    _LIB.daqp_default_settings(settings)
    for value, offset in ((eps_prox, _EPS_PROX_OFFSET), (eta_prox, _ETA_PROX_OFFSET)):
        if value is not None:
            ctypes.c_double.from_buffer(settings, offset).value = value
    return settings


def _addresses(array: FloatArray, ndim: int, count: int) -> NDArray[np.uint64]:
    """Address of each problem's block of ``array`` (the same block for all if it is shared)."""
    if not array.flags.c_contiguous or array.dtype != np.float64:
        raise TypeError("daqp_direct: arrays must be C-contiguous float64")
    if array.ndim == ndim + 1 and len(array) != count:
        raise TypeError(f"daqp_direct: {len(array)} problems where {count} are given")
    stride = array.strides[0] if array.ndim == ndim + 1 else 0
    return np.uint64(array.ctypes.data) + np.arange(count, dtype=np.uint64) * np.uint64(stride)


class Batch:
    """``count`` QPs of one shape, each solved on demand into :attr:`x` and :attr:`lam`.

    Args:
        H: the Hessians (count, n, n), or one (n, n) for all.
        f: the linear terms (count, n), or one (n,) for all.
        A: the constraint rows (count, r, n).
        upper: the upper bounds (count, r).
        lower: the lower bounds (count, r) (−1e30 where none; equal to upper on equalities).
        sense: the kind of each row (r,) int32: 0 inequality, 5 equality.
        eps_prox: daqp's proximal weight (positive for an LP), else daqp's default.
        eta_prox: daqp's tolerance on the progress of its proximal iterations, else its default.

    The arrays are read at each :meth:`solve`, not copied: rows written between solves are
    those solved. daqp's problem and result structs of all ``count`` problems are made once, in
    two numpy arrays, so a solve is one foreign call.

    Raises:
        TypeError: an array is not C-contiguous float64 (sense int32, one per row), or a
            per-problem array does not hold ``count`` problems.

    Attributes:
        x: (count, n) the primal solution of each problem solved.
        lam: (count, r) the multipliers of its rows.
    """

    def __init__(
        self,
        H: FloatArray,
        f: FloatArray,
        A: FloatArray,
        upper: FloatArray,
        lower: FloatArray,
        sense: NDArray[np.int32],
        eps_prox: float | None = None,
        eta_prox: float | None = None,
    ) -> None:
        count, rows, n = A.shape
        self.x = np.empty((count, n))
        self.lam = np.empty((count, rows))
        self._arrays = (H, f, A, upper, lower, sense)
        self._prox = {name: v for name, v in {"eps_prox": eps_prox, "eta_prox": eta_prox}.items() if v is not None}
        if _LIB is None:
            return
        if sense.dtype != np.int32 or not sense.flags.c_contiguous or sense.shape != (rows,):
            raise TypeError("daqp_direct: sense must be C-contiguous int32, one per row")
        problems = np.zeros(count, dtype=_PROBLEM_DTYPE)
        problems["n"], problems["m"], problems["sense"] = n, rows, sense.ctypes.data
        for name, array, ndim in (("H", H, 2), ("f", f, 1), ("A", A, 2), ("bupper", upper, 1), ("blower", lower, 1)):
            problems[name] = _addresses(array, ndim, count)
        results = np.zeros(count, dtype=_RESULT_DTYPE)
        results["x"], results["lam"] = _addresses(self.x, 1, count), _addresses(self.lam, 1, count)
        self._problems, self._results, self._exitflags = problems, results, results["exitflag"]
        self._settings = _settings(eps_prox, eta_prox)
        result0, problem0 = results.ctypes.data, problems.ctypes.data
        self._pairs = [(result0 + _RESULT_BYTES * i, problem0 + _PROBLEM_BYTES * i) for i in range(count)]
        self._quadprog = _LIB.daqp_quadprog

    def solve(self, i: int) -> int:
        """Solve problem ``i``; its answer is in ``x[i]`` and ``lam[i]``.

        Args:
            i: the problem's index, 0 ≤ i < count.

        Returns:
            daqp's exit flag: 1 (or 2) solved, −1 infeasible, other values below 1 failures.
        """
        if _LIB is None:
            H, f, A, upper, lower, sense = self._arrays
            x, _, exitflag, info = daqp.solve(
                H[i] if H.ndim == 3 else H, f[i] if f.ndim == 2 else f, A[i], upper[i], lower[i], sense, **self._prox
            )
            self.x[i], self.lam[i] = x, info["lam"]
            return int(exitflag)
        self._quadprog(*self._pairs[i], self._settings)
        return int(self._exitflags[i])

    def solve_many(self, indices: list[int]) -> NDArray[np.intp]:
        """:meth:`solve` of problems ``indices``, in order, in one loop of foreign calls.

        Args:
            indices: the problems' indices.

        Returns:
            Their exit flags, as :meth:`solve` gives them.
        """
        if _LIB is None:
            return np.array([self.solve(i) for i in indices], dtype=np.intp)
        quadprog, settings, pairs = self._quadprog, self._settings, self._pairs
        for i in indices:
            quadprog(*pairs[i], settings)
        return self._exitflags[indices].astype(np.intp)
