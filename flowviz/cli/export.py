"""``flowviz export RUN DIR``: a ParaView time series of a run.

Per saved instant the flagellum (polyline with tractions, tension, normal
force, curvature), the head (surface with tractions) and, with ``--field``,
the flow on a plane grid (velocity, vorticity, speed), listed in .pvd files
that ParaView opens with its time slider (flowviz.export.export_vtk,
docs/model.md §13.3).
"""

from __future__ import annotations

import argparse

from flowviz.cli._args import run_command, time_window
from flowviz.cli.movie import add_grid_options, selection


def add_parser(subparsers) -> None:
    p = run_command(subparsers, "export", __doc__,
                    "ParaView (.pvd) time series of the flagellum, the head and optionally "
                    "the flow")
    p.add_argument("directory", help="output directory (created if needed)")
    p.add_argument("--field", action="store_true",
                   help="also export the flow on a plane grid (grid options below)")
    add_grid_options(p, "field")
    p.add_argument("--overwrite", action="store_true", help="replace existing .pvd files")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from flowviz.export import export_vtk
    from flowviz.fields import select_times
    from flowviz.runfile.reader import open_run

    ds = open_run(args.run)
    grid = selection(ds, args)[2] if args.field else None
    written = export_vtk(ds, args.directory, field=args.field, grid=grid, frame=args.frame,
                         time=time_window(args), stride=args.stride,
                         progress=not args.no_progress, overwrite=args.overwrite)
    n = select_times(ds, time_window(args), args.stride).size
    print(f"wrote {', '.join(str(p) for p in written.values())}: {n} instants "
          f"({args.frame} frame); open them in ParaView")
    return 0
