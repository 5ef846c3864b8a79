"""What every ``hexlab`` subcommand shares: the exit codes, the one-line error and the way a
subcommand is declared. :mod:`hexlab.cli` (the parser and ``main``) and :mod:`hexlab.commands`
(the scenario-level commands) both import it; neither imports the other's internals.
"""

from __future__ import annotations

import argparse

EXIT_BAD_INPUT = 2
EXIT_IMPOSSIBLE = 3


class CliError(Exception):
    """A user-facing failure: printed as one line, exits with ``code``."""

    def __init__(self, message: str, code: int = EXIT_BAD_INPUT) -> None:
        super().__init__(message)
        self.code = code


def command(sub: argparse._SubParsersAction[argparse.ArgumentParser], name: str, summary: str, example: str,
            details: str = "") -> argparse.ArgumentParser:
    """A subcommand with a one-line ``summary`` (the list in ``hexlab --help``), a description
    and an ``example`` in its own ``--help``."""
    return sub.add_parser(name, help=summary, description=f"{summary}. {details}".strip(),
                          epilog=f"example:\n  {example}", formatter_class=argparse.RawDescriptionHelpFormatter)
