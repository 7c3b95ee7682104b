"""What the flowviz sub-commands share: the parser of a command on one run file, the
refusal to replace an output, the grid selection options and the beat window.

``flowviz field``, ``flowviz movie`` and ``flowviz export`` choose the grid's
plane, its frame and the saved times the same way; each adds its own
``--extent`` and ``--resolution`` (their defaults and meaning differ).
"""

from __future__ import annotations

import argparse
import os


def run_command(subparsers, name: str, doc: str, help: str) -> argparse.ArgumentParser:
    """The sub-parser of command ``name`` with its positional run file; its description is
    the first line of the command module's docstring ``doc`` after its first ': '."""
    p = subparsers.add_parser(name, help=help, description=doc.splitlines()[0].split(": ", 1)[1])
    p.add_argument("run", help="run file (netCDF, docs/dataset.md)")
    return p


def refuse_existing(path, overwrite: bool) -> None:
    """FileExistsError if ``path`` exists and --overwrite was not given."""
    if os.path.exists(path) and not overwrite:
        raise FileExistsError(f"{path} exists; pass --overwrite to replace it")


def add_selection_options(p: argparse.ArgumentParser) -> None:
    """--plane, --offset, --frame, --time T0 T1 and --stride."""
    p.add_argument("--plane", choices=("xy", "xz", "yz"), default="xy",
                   help="grid plane (default xy, the plane of the beat)")
    p.add_argument("--offset", type=float, default=0.0,
                   help="value of the coordinate normal to the plane (default 0)")
    p.add_argument("--frame", choices=("lab", "body"), default="lab",
                   help="lab frame or the cell's co-moving frame (default lab)")
    p.add_argument("--time", type=float, nargs=2, metavar=("T0", "T1"),
                   help="saved times in [T0, T1] only (units of tau0; default all)")
    p.add_argument("--stride", type=int, default=1, help="every STRIDE-th selected time")


def add_beat_window_options(p: argparse.ArgumentParser) -> None:
    """--period, --n-periods and --transient: the whole beats a beat average uses
    (flowviz.runfile.periodic; ``flowviz decay`` and ``flowviz multipoles``)."""
    p.add_argument("--period", type=float, default=None,
                   help="beat period in tau0 (default: detected from phi)")
    p.add_argument("--n-periods", type=int, default=None,
                   help="whole beats averaged (default: all after the transient)")
    p.add_argument("--transient", type=float, default=None,
                   help="initial time discarded in tau0 (default: automatic)")


def time_window(args: argparse.Namespace):
    """The ``time`` argument of flowviz.fields.select_times from --time."""
    return None if args.time is None else slice(*args.time)
