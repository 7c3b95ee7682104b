"""``flowviz plot RUN --kind KIND -o fig.png``: a flow figure of a run.

Kinds (flowviz.plot, docs/model.md §13.1): ``instantaneous`` (streamlines over
|u| at one saved time), ``vorticity`` (the out-of-plane vorticity at one saved
time, diverging colour map symmetric about zero), ``mean`` (the beat-averaged
flow normalised by its maximum, co-moving frame) and ``decay`` (|<u>| along
the axial and transverse rays from the flagellum tip, log-log, with r^-1 and
r^-2 guides, fitted exponents and the point force dipole of the tractions) and
``multipoles`` (the stresslet D^S and the quadrupole parts K^S, K^A over the
last two beats with their beat means, body frame; the published article's
Fig. 10).
"""

from __future__ import annotations

import argparse

from flowviz.cli._args import refuse_existing, run_command
from flowviz.plot import KINDS


def add_parser(subparsers) -> None:
    p = run_command(subparsers, "plot", __doc__,
                    "flow figure of a run: instantaneous, vorticity, mean, decay or multipoles")
    p.add_argument("--kind", choices=KINDS, default="instantaneous",
                   help="figure (default instantaneous)")
    p.add_argument("-o", "--output", required=True,
                   help="image file (.png, .pdf, .svg: any format matplotlib writes)")
    p.add_argument("--time", type=float,
                   help="saved time of an instantaneous or vorticity map, or of an "
                        "instantaneous decay profile (default: the last; decay: the beat average)")
    p.add_argument("--frame", choices=("lab", "body"), default="lab",
                   help="frame of the instantaneous and vorticity maps (default lab; the mean "
                        "flow is in the co-moving frame)")
    p.add_argument("--resolution", type=int, default=120, metavar="N",
                   help="grid points along each axis of a map (default 120)")
    p.add_argument("--dpi", type=int, default=150, help="resolution of raster images (default 150)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing image file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from flowviz.plot import plot_flow

    refuse_existing(args.output, args.overwrite)
    if args.resolution < 2:
        raise ValueError(f"--resolution must be >= 2, got {args.resolution}")
    if args.dpi < 10:
        raise ValueError(f"--dpi must be >= 10, got {args.dpi}")
    options = {}
    if args.kind in ("instantaneous", "vorticity"):
        options = {"time": args.time, "frame": args.frame, "resolution": args.resolution}
    elif args.kind in ("mean", "multipoles"):
        if args.time is not None:
            raise ValueError(f"--time does not apply to --kind {args.kind} (over the beats)")
        options = {"resolution": args.resolution} if args.kind == "mean" else {}
    else:
        options = {"time": args.time}
    fig = plot_flow(args.run, args.kind, **options)
    fig.savefig(args.output, dpi=args.dpi)
    print(f"wrote {args.output}: {args.kind} flow of {args.run}")
    return 0
