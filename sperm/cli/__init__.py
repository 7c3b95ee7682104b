"""The ``sperm`` command: one module per sub-command in this package.

Each sub-command module defines ``add_parser(subparsers)`` (see
flowviz.cli.frame); bad parameters print one line and exit with status 2.
"""

from __future__ import annotations

import sys

from flowviz.cli.frame import run_program

#: sub-command modules, in the order shown by ``sperm --help``
COMMANDS = ["run", "resume", "sweep", "hysteresis", "stability", "analyze", "sync", "fit", "demo"]


def main(argv: list[str] | None = None) -> int:
    from sperm import __version__

    return run_program(
        "sperm",
        "Simulate and analyse the chemomechanical sperm swimmer "
        "(Li, Chakrabarti, Castilla, Mahajan & Saintillan).",
        __version__,
        "sperm.cli",
        COMMANDS,
        argv,
    )


if __name__ == "__main__":
    sys.exit(main())
