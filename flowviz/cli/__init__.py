"""The ``flowviz`` command: one module per sub-command in this package.

Each sub-command module defines ``add_parser(subparsers)`` (see
flowviz.cli.frame); bad input prints one line and exits with status 2.
"""

from __future__ import annotations

import sys

from flowviz.cli.frame import run_program

#: sub-command modules, in the order shown by ``flowviz --help``
COMMANDS = ["field", "decay", "multipoles", "plot", "movie", "export"]


def main(argv: list[str] | None = None) -> int:
    from flowviz import __version__

    return run_program(
        "flowviz",
        "Flow fields, plots and movies of a swimmer from its run file.",
        __version__,
        "flowviz.cli",
        COMMANDS,
        argv,
    )


if __name__ == "__main__":
    sys.exit(main())
