"""Options shared by the sub-commands that evaluate a run's flow on a plane grid.

``flowviz field``, ``flowviz movie`` and ``flowviz export`` choose the grid's
plane, its frame and the saved times the same way; each adds its own
``--extent`` and ``--resolution`` (their defaults and meaning differ).
"""

from __future__ import annotations

import argparse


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


def time_window(args: argparse.Namespace):
    """The ``time`` argument of flowviz.fields.select_times from --time."""
    return None if args.time is None else slice(*args.time)
