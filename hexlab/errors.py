"""hexlab's errors: one hierarchy under :class:`HexlabError`, each carrying the data it names.

Every error is a ``ValueError`` (a request the engine cannot honour, not a bug), so code that
catches ``ValueError`` keeps working. The command line maps them to exit codes, the REST API to
status codes and the lab to notifications, each in one place:

=========================  =========================================  ====  =====
error                      raised when                                exit  HTTP
=========================  =========================================  ====  =====
:class:`ScenarioError`     a scenario field, preset or file is wrong  2     422
:class:`InputError`        a library function gets an argument it     2     422
                           cannot use (a shape, a range)
:class:`UnreachableFootError`  a planned foothold is out of a leg's   3     422
                           reach
:class:`InfeasibleRunError`  a run has infeasible or tipping steps     3     422
                           and the caller asked for a feasible one
:class:`MissingExtraError`  an optional part is not installed         2     501
:class:`VpError`           the virtual prototype cannot simulate a    2     422
                           run (no dynamics, a diverging simulation)
:class:`ClusterError`      the Dask scheduler does not answer, or a    2     503
                           point failed on the cluster
:class:`JobQueueFullError`  the job queue is full                     —     429
:class:`StoreUnavailableError`  the job store cannot be written       —     507
=========================  =========================================  ====  =====

The REST API's table is ``server.rest.errors.STATUS_BY_ERROR``, the lab's
``server.lab.run.NOTICE_BY_ERROR``; a test checks that both name every class here.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike


class HexlabError(ValueError):
    """The base of every error hexlab raises on purpose."""


class ScenarioError(HexlabError, KeyError):
    """A scenario that cannot be built: an unknown preset or field path, a value out of range, a
    file that is not a scenario.

    It is also a ``KeyError``, as the unknown-path errors of earlier versions were.

    Args:
        message: the one-line explanation.
        field: the dotted path (or ``"preset"``, ``"file"``), where known.
        value: what was given.
        limit: what is allowed (text).
        errors: one line per problem when there are several (default: ``[message]``).
    """

    def __init__(
        self,
        message: str,
        *,
        field: str | None = None,
        value: Any = None,
        limit: str | None = None,
        errors: list[str] | None = None,
    ) -> None:
        super().__init__(message)
        self.field, self.value, self.limit = field, value, limit
        self.errors = errors or [message]

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class InputError(HexlabError):
    """An argument a library function cannot use.

    Args:
        message: the one-line explanation.
        argument: the argument's name.
        value: what was given (or its shape).
        expected: what would do.
    """

    def __init__(
        self, message: str, *, argument: str | None = None, value: Any = None, expected: str | None = None
    ) -> None:
        super().__init__(message)
        self.argument, self.value, self.expected = argument, value, expected


class UnreachableFootError(HexlabError):
    """A foot target the leg cannot reach; names the leg, the time, the target and the limit.

    Args:
        leg: the leg, 1..6 (1 front-left … 6 rear-right).
        time: the step's time (s), or None outside a run.
        target: the foot from the hip in the body frame L0, shape ``(3,)`` (m).
        kind: which constraint fails: ``"coxa offset"`` (the target lies within the leg-plane
            offset of the coxa axis), ``"beyond reach"`` (not nearer to the femur joint, in the
            leg plane, than l2 + l3: at exactly l2 + l3 the knee is straight and the leg Jacobian
            singular) or ``"knee folded"`` (not farther than |l2 − l3|, folded flat).
        distance: the distance that condition compares (m).
        limit: the limit it is compared with (m).
        condition: the failing condition in words, for the message.
        hint: which inputs would bring the foot back (appended to the message).
    """

    def __init__(
        self,
        leg: int,
        time: float | None,
        target: ArrayLike,
        kind: str,
        distance: float,
        limit: float,
        condition: str,
        *,
        hint: str = "",
    ) -> None:
        self.leg, self.time, self.target = leg, time, np.asarray(target)
        self.kind, self.distance, self.limit, self.condition, self.hint = kind, distance, limit, condition, hint
        from hexlab.robot import LEG_NAMES  # robot.py raises InputError: import it here, not at the top

        when = f" at t = {time:.3f} s" if time is not None else ""
        x, y, z = self.target
        super().__init__(
            f"leg {leg} ({LEG_NAMES[leg - 1]}) cannot reach its foot target{when} "
            f"({x:.4f}, {y:.4f}, {z:.4f}) m from the hip (body frame): {condition}" + (f"; {hint}" if hint else "")
        )

    def with_hint(self, hint: str) -> UnreachableFootError:
        """The same error with a hint appended.

        Args:
            hint: which inputs would bring the foot back.

        Returns:
            A new :class:`UnreachableFootError` with the same data and ``hint``.
        """
        return UnreachableFootError(
            self.leg, self.time, self.target, self.kind, self.distance, self.limit, self.condition, hint=hint
        )


class InfeasibleRunError(HexlabError):
    """A run with steps that break a limit, where the caller wanted a feasible one
    (:meth:`hexlab.results.Result.check_feasible`).

    Args:
        message: the one-line explanation.
        steps: the number of infeasible steps.
        first_s: the time of the first (s), or None.
        tipping_steps: how many of them tip.
        warnings: the run's warnings.
    """

    def __init__(
        self, message: str, *, steps: int, first_s: float | None, tipping_steps: int, warnings: list[str]
    ) -> None:
        super().__init__(message)
        self.steps, self.first_s, self.tipping_steps, self.warnings = steps, first_s, tipping_steps, warnings


class MissingExtraError(HexlabError, ImportError):
    """An optional part of hexlab is not installed.

    Args:
        feature: what needs it, in words (``"Parquet tables"``).
        extra: the extra that installs it (``pip install 'hexlab[EXTRA]'``).
    """

    def __init__(self, feature: str, extra: str) -> None:
        super().__init__(f"{feature} needs hexlab's '{extra}' extra: pip install 'hexlab[{extra}]'")
        self.feature, self.extra = feature, extra


class VpError(HexlabError):
    """A run the virtual prototype (:mod:`hexlab.vp`) cannot simulate: no dynamics, a MuJoCo step
    longer than the plan's, a diverging simulation.

    Args:
        message: the one-line explanation.
    """


class ClusterError(HexlabError):
    """A sweep's Dask cluster cannot be used: the scheduler does not answer (or the address is
    malformed), or a point failed there with an error of its own (a worker without hexlab, a
    different version).

    Args:
        message: the one-line explanation.
        address: the scheduler's address, where known.
    """

    def __init__(self, message: str, *, address: str | None = None) -> None:
        super().__init__(message)
        self.address = address


class JobQueueFullError(HexlabError):
    """The REST API's job queue is full.

    Args:
        limit: the most jobs that may be queued or running at once.
        active: how many are, where known.
    """

    def __init__(self, limit: int, active: int | None = None) -> None:
        held = f"{active} jobs are queued or running" if active is not None else "the job queue is full"
        super().__init__(f"{held}, the limit of this server is {limit}; retry when a job has finished")
        self.limit, self.active = limit, active


class StoreUnavailableError(HexlabError):
    """The job store cannot be written.

    Args:
        path: the store's folder or file.
        reason: why (a full disk, a read-only folder).
    """

    def __init__(self, path: str, reason: str) -> None:
        super().__init__(f"the job store {path} cannot be written: {reason}")
        self.path, self.reason = path, reason


def require(module: str, feature: str, extra: str) -> Any:
    """Import an optional module, or say which extra installs it.

    Args:
        module: the module's import name (``"pyarrow.parquet"``).
        feature: what needs it, in words, for the message.
        extra: hexlab's extra that installs it.

    Returns:
        The imported module.

    Raises:
        hexlab.errors.MissingExtraError: the module cannot be imported.
    """
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise MissingExtraError(feature, extra) from err


__all__ = [
    "ClusterError",
    "HexlabError",
    "InfeasibleRunError",
    "InputError",
    "JobQueueFullError",
    "MissingExtraError",
    "ScenarioError",
    "StoreUnavailableError",
    "UnreachableFootError",
    "VpError",
    "require",
]
