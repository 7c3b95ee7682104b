"""The frame both command-line programs (``sperm`` and ``flowviz``) share.

A program is a package of sub-command modules; each module defines
``add_parser(subparsers)``, which registers its parser and sets ``func`` to a
callable taking the parsed arguments and returning an exit status. Errors of
the user's making (bad parameters, missing or existing files) print one line
and exit with status 2; nothing else is caught.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence


def run_program(
    prog: str,
    description: str,
    version: str,
    package: str,
    commands: Sequence[str],
    argv: Sequence[str] | None,
    user_errors: tuple[type[BaseException], ...] = (ValueError, FileExistsError, FileNotFoundError),
) -> int:
    """Parse ``argv`` for the sub-commands ``package.<name>`` and run the chosen one."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--version", action="version", version=f"{prog} {version}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in commands:
        importlib.import_module(f"{package}.{name}").add_parser(sub)
    args = parser.parse_args(None if argv is None else list(argv))
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except user_errors as err:
        print(f"{prog} {args.command}: error: {err}", file=sys.stderr)
        return 2
