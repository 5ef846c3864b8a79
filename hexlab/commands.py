"""Scenario-level CLI commands: ``presets``, ``simulate``, ``sweep``, ``vp`` and ``serve`` (see :mod:`hexlab.cli`)."""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from pydantic import ValidationError

from hexlab import presets
from hexlab.cli_common import EXIT_IMPOSSIBLE, CliError, command
from hexlab.scenario import Scenario, describe_errors, parse_value
from hexlab.tables import flatten_summary

if TYPE_CHECKING:
    from hexlab.sweep import SweepRow


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the scenario commands (presets, schema, columns, simulate, sweep, vp, serve) to the
    ``hexlab`` parser.

    Args:
        sub: the subparsers of the ``hexlab`` parser.
    """
    pre = command(
        sub,
        "presets",
        "list the preset scenarios with a line each, or print one",
        "hexlab presets --show book-3.3.1 > mine.json",
    )
    pre.add_argument("--show", metavar="NAME", help="print this preset's scenario JSON")
    pre.set_defaults(run=_cmd_presets)

    schema = command(
        sub,
        "schema",
        "print the scenario's fields with their defaults, ranges and units",
        "hexlab schema | grep gait.",
        "Every field of a scenario by its dotted path (the paths "
        "of --set); --json prints the JSON Schema that the REST API validates against.",
    )
    schema.add_argument("--json", action="store_true", help="the JSON Schema instead of the table")
    schema.set_defaults(run=_cmd_schema)

    cols = command(
        sub,
        "columns",
        "print every result column and summary key with its unit, frame and meaning",
        "hexlab columns > docs/columns.md",
        "The reference page of a run's series and summary, as markdown.",
    )
    cols.set_defaults(run=_cmd_columns)

    sim = command(
        sub,
        "simulate",
        "run one scenario and print its summary",
        "hexlab simulate --preset tripod-flat --set gait.duty_factor=0.75 --out run.parquet",
        "The summary is printed as JSON rounded for reading; --summary and --out keep full precision.",
    )
    _scenario_options(sim)
    sim.add_argument("--out", type=Path, help="write the series (.csv, .parquet or .json)")
    sim.add_argument("--summary", type=Path, help="also write the summary JSON (full precision) to this file")
    sim.set_defaults(run=_cmd_simulate)

    sweep = command(
        sub,
        "sweep",
        "run a scenario over a grid of values; one row per point",
        "hexlab sweep --preset tripod-flat --grid motion.speed=0.05,0.1 --grid gait.duty_factor=0.5,0.75",
    )
    _scenario_options(sweep)
    sweep.add_argument(
        "--grid",
        action="append",
        required=True,
        metavar="PATH=V1,V2,...",
        help="values of one field, e.g. motion.speed=0.05,0.1; several --grid make a product",
    )
    add_engine_options(sweep)
    sweep.add_argument("--out", type=Path, help="write the table (.csv, .parquet or .json)")
    sweep.set_defaults(run=_cmd_sweep)

    vp = command(
        sub,
        "vp",
        "drive a scenario's plan in MuJoCo (the virtual prototype) and print how well it agrees",
        "hexlab vp --preset tripod-flat --out vp.csv --report vp.json",
        "The report (JSON on stdout) compares MuJoCo's foot forces, contacts, joint angles and base pose "
        "with hexlab's; a one-line verdict (agrees / drifts / tips at t = ...) goes to stderr.",
    )
    _scenario_options(vp, kinematics=False)
    vp.add_argument(
        "--out",
        type=Path,
        help="write hexlab's series with MuJoCo's beside it (vp_f1_z, vp_base_x, …): .csv, .parquet or .json",
    )
    vp.add_argument("--report", type=Path, help="also write the report JSON to this file")
    defaults = _vp_defaults()
    for name, text in (
        ("kp", "servo stiffness (N·m/rad)"),
        ("kv", "servo damping (N·m·s/rad)"),
        ("armature", "rotor inertia at each joint (kg·m²)"),
        ("timestep", "MuJoCo step (s)"),
    ):
        vp.add_argument(
            f"--{name}", type=float, default=defaults[name], metavar="X", help=f"{text}, default {defaults[name]:g}"
        )
    vp.set_defaults(run=_cmd_vp)

    serve = command(
        sub, "serve", "run the REST API and the live lab (its own process)", "hexlab serve --port 8000 --lab-port 8080"
    )
    serve.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    serve.add_argument("--port", type=int, default=8000, help="REST port (default 8000)")
    serve.add_argument("--lab-port", type=int, default=8080, help="live lab port (default 8080)")
    serve.add_argument(
        "--data-dir", type=Path, default=None, help="job store and results (default $HEXLAB_DATA_DIR or ./data)"
    )
    serve.add_argument(
        "--allowed-host",
        dest="allowed_hosts",
        action="append",
        default=None,
        metavar="NAME",
        help="a host name clients reach the REST API by (repeatable; '*.example.org' for subdomains, "
        "'*' for any); default $HEXLAB_ALLOWED_HOSTS (comma separated), else loopback names "
        "and the --host address",
    )
    where = serve.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=int, default=None, metavar="N", help="local worker processes that run job items (default 2)"
    )
    where.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="run job items on this Dask cluster instead (default $HEXLAB_DASK_SCHEDULER when "
        "--workers is not given; the cluster extra)",
    )
    serve.add_argument(
        "--max-queue",
        type=int,
        default=None,
        metavar="N",
        help="jobs that may be queued or running at once; one more is answered 429 (default 8)",
    )
    serve.set_defaults(run=_cmd_serve)


def _scenario_options(parser: argparse.ArgumentParser, kinematics: bool = True) -> None:
    """The scenario source (a preset or a JSON file), ``--set`` overrides and (with ``kinematics``)
    ``--kinematics-only``."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--preset", metavar="NAME", help="a preset scenario")
    source.add_argument("scenario", nargs="?", type=Path, help="a scenario JSON file")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="PATH=VALUE",
        help="override a field by its dotted path, e.g. gait.duty_factor=0.75",
    )
    if kinematics:
        parser.add_argument("--kinematics-only", action="store_true", help="skip dynamics, QP and energy")


def _cmd_presets(args: argparse.Namespace) -> int:
    if args.show:
        try:
            scenario = presets.load(args.show)
        except KeyError as err:
            raise CliError(str(err.args[0])) from None
        print(scenario.model_dump_json(indent=2, exclude_defaults=False))
    else:
        width = max(len(name) for name in presets.names())
        for name in presets.names():
            print(f"{name:<{width}}  {presets.describe(name)}")
    return 0


def _cmd_columns(args: argparse.Namespace) -> int:
    from hexlab.columns import markdown

    print(markdown(), end="")
    return 0


def _cmd_schema(args: argparse.Namespace) -> int:
    from hexlab.scenario import schema_rows

    if args.json:
        print(json.dumps(Scenario.model_json_schema(), indent=2))
        return 0
    rows = [("field", "default", "range", "meaning (unit)")] + schema_rows()
    widths = [max(len(row[c]) for row in rows) for c in range(3)]
    for row in rows:
        print("  ".join(cell.ljust(w) for cell, w in zip(row[:3], widths)) + "  " + row[3])
    return 0


def load_scenario(preset: str | None, path: Path | None, overrides: list[str]) -> Scenario:
    """The scenario of a preset or a file, with ``PATH=VALUE`` overrides.

    Args:
        preset: a preset's name (wins over ``path``), or None.
        path: a scenario JSON file, used when ``preset`` is None.
        overrides: ``--set`` items, ``dotted.path=VALUE`` (VALUE JSON, else a string).

    Returns:
        The validated scenario.

    Raises:
        hexlab.cli_common.CliError: an unknown preset or field, a missing or malformed file, an
            item without ``=``, or a value out of its range (one line naming the field).
    """
    try:
        if preset:
            scenario = presets.load(preset)
        else:
            assert path is not None
            if not path.is_file():
                raise CliError(f"scenario file {path} does not exist")
            scenario = Scenario.from_file(path)
        pairs = {}
        for item in overrides:
            if "=" not in item:
                raise CliError(f"--set {item!r}: expected PATH=VALUE, e.g. gait.duty_factor=0.75")
            key, value = item.split("=", 1)
            pairs[key.strip()] = parse_value(value.strip())
        return scenario.with_overrides(pairs) if pairs else scenario
    except KeyError as err:
        raise CliError(str(err.args[0])) from None
    except ValidationError as err:
        raise CliError("; ".join(describe_errors(err))) from None
    except json.JSONDecodeError as err:
        raise CliError(f"scenario file {path}: not valid JSON ({err.msg} at line {err.lineno})") from None


def _check_out(path: Path | None) -> None:
    """``--out`` must name a .csv, .parquet or .json file (the formats of series and tables)."""
    from hexlab.results import FORMATS

    if path is not None and path.suffix.lower().lstrip(".") not in FORMATS:
        raise CliError(f"--out {path}: the extension must be .csv, .parquet or .json")


def _cmd_simulate(args: argparse.Namespace) -> int:
    from hexlab.kinematics import UnreachableFootError
    from hexlab.simulate import simulate

    _check_out(args.out)
    scenario = load_scenario(args.preset, args.scenario, args.overrides)
    try:
        result = simulate(scenario, kinematics_only=args.kinematics_only)
    except UnreachableFootError as err:
        raise CliError(str(err), code=EXIT_IMPOSSIBLE) from None
    if args.out:
        result.write(args.out)
    if args.summary:
        args.summary.write_text(json.dumps(result.summary, indent=2) + "\n")
    print(json.dumps(rounded(result.summary), indent=2, ensure_ascii=False))
    return 0


def rounded(value: object, *, digits: int = 4) -> object:
    """``value`` with every float rounded to ``digits`` significant digits, for people to read.

    Args:
        value: a number, or dicts and lists of them (a summary), nested.
        digits: significant digits.

    Returns:
        The same structure, floats rounded (other values unchanged).
    """
    if isinstance(value, float):
        return float(f"{value:.{digits}g}")
    if isinstance(value, dict):
        return {k: rounded(v, digits=digits) for k, v in value.items()}
    if isinstance(value, list):
        return [rounded(v, digits=digits) for v in value]
    return value


SWEEP_COLUMNS = ("feasible", "P_av_W", "E_s", "nesm_min_m", "dgsm_min", "tau_max_Nm")
SWEEP_COLUMNS_KINEMATICS = ("duration_s", "distance_m", "ssm_min_m", "nesm_min_m")


def _cmd_sweep(args: argparse.Namespace) -> int:
    from hexlab.sweep import sweep_scenarios, sweep_table
    from hexlab.tables import write_table

    _check_out(args.out)
    base = load_scenario(args.preset, args.scenario, args.overrides)
    grid: dict[str, list[object]] = {}
    for item in args.grid:
        if "=" not in item or not item.split("=", 1)[1].strip():
            raise CliError(f"--grid {item!r}: expected PATH=V1,V2,..., e.g. motion.speed=0.05,0.1")
        key, values = item.split("=", 1)
        grid[key.strip()] = [parse_value(v.strip()) for v in values.split(",")]
    try:
        points = sweep_scenarios(base, grid)  # every point is valid before any runs
    except KeyError as err:
        raise CliError(str(err.args[0])) from None
    except ValidationError as err:
        raise CliError("; ".join(describe_errors(err))) from None
    results = SWEEP_COLUMNS_KINEMATICS if args.kinematics_only else SWEEP_COLUMNS

    def line(point: dict[str, object], summary: dict[str, object] | None, error: str | None) -> str:
        cells = " ".join(_cell(point[c]) for c in grid)
        if error:
            return f"{cells}   error: {error}"
        flat = flatten_summary(summary or {})
        return " ".join([cells, *(_cell(flat.get(c)) for c in results)])

    header = " ".join(f"{c:>16}" for c in [*grid, *results])
    rows, interrupted = run_many(
        points, args, desc="sweep", kinematics_only=args.kinematics_only, header=header, line=line
    )
    columns, table = sweep_table(rows, list(grid))
    if args.out:
        write_table(args.out, columns, table)
    if interrupted:
        done = sum(row.error != NOT_RUN for row in rows)
        kept = f"; they are in {args.out}, the others marked '{NOT_RUN}'" if args.out else ""
        raise CliError(f"interrupted after {done} of {len(rows)} points{kept}", code=EXIT_INTERRUPTED)
    print(header)
    for row in rows:
        print(line(row.point, row.summary, row.error))
    return EXIT_IMPOSSIBLE if all(row.error for row in rows) else 0


NOT_RUN = "not run: interrupted"
EXIT_INTERRUPTED = 130


def add_engine_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--workers``, ``--scheduler`` and ``--quiet``: where many runs execute and whether to
    show them.

    Args:
        parser: the subcommand's parser (sweep, study, optimise).
    """
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="local worker processes (default 1: the points run one after the other here)",
    )
    where.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="run the points on this Dask cluster (dask scheduler / dask worker; the cluster extra)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar and no rows on stderr as points finish")


def run_many(
    points: list[tuple[dict[str, object], Scenario]],
    args: argparse.Namespace,
    *,
    desc: str,
    kinematics_only: bool = False,
    header: str | None = None,
    line: Callable[[dict[str, object], dict[str, object] | None, str | None], str] | None = None,
) -> tuple[list[SweepRow], bool]:
    """Run ``points`` on the engine of ``args`` (``--workers``, ``--scheduler``) with a progress bar
    on stderr (unless ``--quiet``) and each finished row written above it by ``line``.

    Args:
        points: ``(point, scenario)`` pairs, the point the row's grid values.
        args: the parsed options of :func:`add_engine_options` (``workers``, ``scheduler``,
            ``quiet``).
        desc: the progress bar's label.
        kinematics_only: skip the inverse dynamics, the QP and the energy.
        header: a line printed above the rows (with ``line``).
        line: ``(point, summary, error) → text`` of a finished row; None prints no rows.

    Returns:
        The rows in grid order and whether Ctrl-C stopped the run (the points not run then carry
        the error :data:`NOT_RUN`).

    Raises:
        hexlab.cli_common.CliError: ``--workers`` outside [1, 64], a malformed or unanswering
            scheduler, or a missing ``cluster`` extra.
    """
    from hexlab.errors import ClusterError, MissingExtraError
    from hexlab.progress import Progress
    from hexlab.sweep import SweepRow, run_sweep

    if not 1 <= args.workers <= 64:
        raise CliError(f"--workers = {args.workers}: must lie in [1, 64]")
    if args.scheduler is not None:
        from hexlab.engine import check_address

        try:
            check_address(args.scheduler)
        except ClusterError as err:
            raise CliError(f"--scheduler {args.scheduler}: {err}") from None
    finished: dict[int, SweepRow] = {}
    interrupted = False
    with Progress(len(points), desc=desc, quiet=args.quiet) as progress:
        if header and line:
            progress.note(header)

        def on_row(index: int, row: SweepRow) -> None:
            finished[index] = row
            progress.advance(line(row.point, row.summary, row.error) if line else None)

        try:
            run_sweep(
                points, kinematics_only=kinematics_only, workers=args.workers, scheduler=args.scheduler, on_row=on_row
            )
        except (ClusterError, MissingExtraError) as err:
            message = f"--scheduler {args.scheduler}: {err}" if isinstance(err, ClusterError) else str(err)
            raise CliError(message) from None
        except KeyboardInterrupt:
            interrupted = True
    return [finished.get(i) or SweepRow(point, None, NOT_RUN) for i, (point, _) in enumerate(points)], interrupted


def _cell(value: object) -> str:
    """One 16-wide cell of the printed sweep table."""
    return f"{value:>16.5g}" if isinstance(value, float) else f"{value!s:>16}"


def _vp_defaults() -> dict[str, float]:
    from dataclasses import asdict

    from hexlab.mjcf import VpSettings

    return asdict(VpSettings())


def _cmd_vp(args: argparse.Namespace) -> int:
    import sys

    from hexlab.kinematics import UnreachableFootError
    from hexlab.mjcf import VpSettings

    _check_out(args.out)
    scenario = load_scenario(args.preset, args.scenario, args.overrides)
    try:
        settings = VpSettings(kp=args.kp, kv=args.kv, armature=args.armature, timestep=args.timestep)
    except ValueError as err:
        raise CliError(f"--kp/--kv/--armature/--timestep: {err}") from None
    try:
        from hexlab.vp import VpError, headline, run_vp
    except ImportError as err:  # the optional extra is missing
        raise CliError(f"the virtual prototype needs MuJoCo ({err}): pip install 'hexlab[vp]'") from None
    try:
        run = run_vp(scenario, settings=settings)
    except UnreachableFootError as err:
        raise CliError(str(err), code=EXIT_IMPOSSIBLE) from None
    except VpError as err:
        raise CliError(str(err), code=EXIT_IMPOSSIBLE) from None
    if args.out:
        run.combined().write(args.out)
    if args.report:
        args.report.write_text(json.dumps(run.report, indent=2) + "\n")
    print(json.dumps(rounded(run.report), indent=2, ensure_ascii=False))
    print(f"virtual prototype: {headline(run.report)}", file=sys.stderr)
    return 0


def _cmd_serve(args: argparse.Namespace) -> int:
    from hexlab.errors import require

    for module in ("fastapi", "uvicorn", "viser", "pyarrow"):
        require(module, "hexlab serve (the REST API and the live lab)", "server")
    from server.app import serve

    data_dir = args.data_dir or Path(os.environ.get("HEXLAB_DATA_DIR", "data"))
    allowed = args.allowed_hosts or [h for h in os.environ.get("HEXLAB_ALLOWED_HOSTS", "").split(",") if h.strip()]
    engine: dict[str, object] = {}  # what runs the jobs, and how many may wait
    if args.workers is not None:
        if not 1 <= args.workers <= 64:
            raise CliError(f"--workers = {args.workers}: must lie in [1, 64]")
        engine["workers"] = args.workers
    if args.max_queue is not None:
        if not 1 <= args.max_queue <= 1000:
            raise CliError(f"--max-queue = {args.max_queue}: must lie in [1, 1000]")
        engine["max_queue"] = args.max_queue
    from_env = args.scheduler is None and args.workers is None and bool(os.environ.get("HEXLAB_DASK_SCHEDULER"))
    scheduler = os.environ["HEXLAB_DASK_SCHEDULER"].strip() if from_env else args.scheduler
    given = f"HEXLAB_DASK_SCHEDULER={scheduler}" if from_env else f"--scheduler {scheduler}"
    from hexlab.errors import ClusterError

    try:
        if scheduler is not None:
            from hexlab.engine import check_address

            engine["scheduler"] = check_address(scheduler)
        serve(
            host=args.host, port=args.port, lab_port=args.lab_port, data_dir=data_dir, allowed_hosts=allowed, **engine
        )
    except ClusterError as err:
        raise CliError(f"{given}: {err}") from None
    return 0
