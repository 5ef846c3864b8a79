"""Scenario-level CLI commands: ``presets``, ``simulate``, ``sweep`` and ``serve`` (see :mod:`hexlab.cli`)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from pydantic import ValidationError

from hexlab import presets
from hexlab.cli import EXIT_IMPOSSIBLE, CliError
from hexlab.scenario import Scenario, describe_errors, parse_value


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the scenario commands to the ``hexlab`` parser."""
    pre = sub.add_parser("presets", help="list preset scenarios, or print one")
    pre.add_argument("--show", metavar="NAME", help="print this preset's scenario JSON")
    pre.set_defaults(run=_cmd_presets)

    sim = sub.add_parser("simulate", help="run one scenario and print its summary as JSON")
    _scenario_options(sim)
    sim.add_argument("--out", type=Path, help="write the series (.csv, .parquet or .json)")
    sim.add_argument("--summary", type=Path, help="also write the summary JSON to this file")
    sim.set_defaults(run=_cmd_simulate)

    sweep = sub.add_parser("sweep", help="run a scenario over a grid of values; one row per point")
    _scenario_options(sweep)
    sweep.add_argument("--grid", action="append", required=True, metavar="PATH=V1,V2,...",
                       help="values of one field, e.g. motion.speed=0.05,0.1; several --grid make a product")
    sweep.add_argument("--workers", type=int, default=1, metavar="N", help="worker processes (default 1)")
    sweep.add_argument("--out", type=Path, help="write the table (.csv, .parquet or .json)")
    sweep.set_defaults(run=_cmd_sweep)

    serve = sub.add_parser("serve", help="run the REST API and the live lab in one process")
    serve.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    serve.add_argument("--port", type=int, default=8000, help="REST port (default 8000)")
    serve.add_argument("--lab-port", type=int, default=8080, help="live lab port (default 8080)")
    serve.add_argument("--data-dir", type=Path, default=None,
                       help="job store and results (default $HEXLAB_DATA_DIR or ./data)")
    serve.add_argument("--allowed-host", dest="allowed_hosts", action="append", default=None, metavar="NAME",
                       help="a host name clients reach the REST API by (repeatable; '*.example.org' for subdomains, "
                            "'*' for any); default $HEXLAB_ALLOWED_HOSTS (comma separated), else loopback names "
                            "and the --host address")
    serve.set_defaults(run=_cmd_serve)


def _scenario_options(parser: argparse.ArgumentParser) -> None:
    """The scenario source (a preset or a JSON file), ``--set`` overrides and ``--kinematics-only``."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--preset", metavar="NAME", help="a preset scenario")
    source.add_argument("scenario", nargs="?", type=Path, help="a scenario JSON file")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                        help="override a field by its dotted path, e.g. gait.duty_factor=0.75")
    parser.add_argument("--kinematics-only", action="store_true", help="skip dynamics, QP and energy")


def _cmd_presets(args: argparse.Namespace) -> int:
    if args.show:
        try:
            scenario = presets.load(args.show)
        except KeyError as err:
            raise CliError(str(err.args[0])) from None
        print(scenario.model_dump_json(indent=2, exclude_defaults=False))
    else:
        print("\n".join(presets.names()))
    return 0


def load_scenario(preset: str | None, path: Path | None, overrides: list[str]) -> Scenario:
    """The scenario of a preset or a file, with ``PATH=VALUE`` overrides; CliError on bad input."""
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
        raise CliError(str(err), EXIT_IMPOSSIBLE) from None
    if args.out:
        result.write(args.out)
    text = json.dumps(result.summary, indent=2)
    if args.summary:
        args.summary.write_text(text + "\n")
    print(text)
    return 0


SWEEP_COLUMNS = ("feasible", "P_av_W", "E_s", "nesm_min_m", "dgsm_min", "tau_max_Nm")
SWEEP_COLUMNS_KINEMATICS = ("duration_s", "distance_m", "ssm_min_m", "nesm_min_m")


def _cmd_sweep(args: argparse.Namespace) -> int:
    from hexlab.sweep import run_sweep, sweep_scenarios, sweep_table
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
    if not 1 <= args.workers <= 64:
        raise CliError(f"--workers = {args.workers}: must lie in [1, 64]")
    rows = run_sweep(points, kinematics_only=args.kinematics_only, workers=args.workers)
    columns, table = sweep_table(rows, list(grid))
    if args.out:
        write_table(args.out, columns, table)
    results = SWEEP_COLUMNS_KINEMATICS if args.kinematics_only else SWEEP_COLUMNS
    print(" ".join(f"{c:>16}" for c in [*grid, *results]))
    for row, values in zip(rows, table):
        cells = " ".join(_cell(values[c]) for c in grid)
        print(f"{cells}   error: {row.error}" if row.error else " ".join([cells, *(_cell(values[c]) for c in results)]))
    return EXIT_IMPOSSIBLE if all(row.error for row in rows) else 0


def _cell(value: object) -> str:
    """One 16-wide cell of the printed sweep table."""
    return f"{value:>16.5g}" if isinstance(value, float) else f"{value!s:>16}"


def _cmd_serve(args: argparse.Namespace) -> int:
    from server.app import serve

    data_dir = args.data_dir or Path(os.environ.get("HEXLAB_DATA_DIR", "data"))
    allowed = args.allowed_hosts or [h for h in os.environ.get("HEXLAB_ALLOWED_HOSTS", "").split(",") if h.strip()]
    serve(host=args.host, port=args.port, lab_port=args.lab_port, data_dir=data_dir, allowed_hosts=allowed)
    return 0
