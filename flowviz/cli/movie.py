"""``flowviz movie RUN -o vorticity.mp4``: an off-screen movie of a run's flow.

The vorticity normal to the plane (or the speed |u|) on a plane grid, the
flagellum as a tube and the head as its surface, a scalar bar with limits
fixed over all frames and a time label (flowviz.render.render_movie,
docs/model.md §13.2); mp4 or gif by the file's suffix; no display needed.
"""

from __future__ import annotations

import argparse

from flowviz.cli._args import add_selection_options, refuse_existing, run_command, time_window


def add_grid_options(p: argparse.ArgumentParser, what: str) -> None:
    """The grid and time-selection options shared by ``flowviz movie`` and ``flowviz export``."""
    p.add_argument("--extent", type=float, nargs=4, metavar=("MIN1", "MAX1", "MIN2", "MAX2"),
                   help=f"in-plane box of the {what} in units of L (default: the box swept by "
                        "the cell over the selected times plus 0.4 L)")
    p.add_argument("--resolution", type=int, default=160, metavar="N",
                   help="grid points along the longer side of the box (default 160)")
    add_selection_options(p)


def selection(ds, args):
    """(saved indices, ComovingFrame or None, plane grid) chosen by the grid options."""
    from flowviz.fields import select_times
    from flowviz.grids import comoving_frame, movie_grid, plane_grid

    indices = select_times(ds, time_window(args), args.stride)
    comoving = comoving_frame(ds) if args.frame == "body" else None
    if args.extent is not None:
        w, h = args.extent[1] - args.extent[0], args.extent[3] - args.extent[2]
        if not (w > 0 and h > 0):
            raise ValueError(f"--extent must have MIN < MAX on both axes, got {args.extent}")
        if args.resolution < 8:
            raise ValueError(f"--resolution must be >= 8, got {args.resolution}")
        n = (args.resolution, max(8, round(args.resolution * h / w))) if w >= h else (
            max(8, round(args.resolution * w / h)), args.resolution)
        grid = plane_grid(tuple(args.extent), n, plane=args.plane, offset=args.offset,
                          frame=args.frame)
    else:
        grid = movie_grid(ds, indices, args.frame, args.plane, args.resolution, comoving,
                          offset=args.offset)
    return indices, comoving, grid


def add_parser(subparsers) -> None:
    p = run_command(subparsers, "movie", __doc__,
                    "off-screen movie (mp4 or gif) of the vorticity or speed of a run's flow")
    p.add_argument("-o", "--output", required=True, help="movie file, .mp4 or .gif")
    p.add_argument("--quantity", choices=("vorticity", "speed"), default="vorticity",
                   help="field shown (default vorticity)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second (default 30)")
    p.add_argument("--size", type=int, nargs=2, default=[1024, 576], metavar=("W", "H"),
                   help="movie size in pixels, even numbers (default 1024 576)")
    p.add_argument("--clim", type=float, nargs=2, metavar=("LO", "HI"),
                   help="fixed colour limits (default: from a first pass over the frames)")
    add_grid_options(p, "movie")
    p.add_argument("--overwrite", action="store_true", help="replace an existing movie file")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:

    from flowviz.render import render_movie
    from flowviz.runfile.reader import open_run

    refuse_existing(args.output, args.overwrite)
    ds = open_run(args.run)
    _, _, grid = selection(ds, args)
    movie = render_movie(
        ds, args.output, quantity=args.quantity, fps=args.fps, grid=grid,
        time=time_window(args), stride=args.stride, window_size=tuple(args.size), clim=args.clim,
        progress=not args.no_progress, overwrite=args.overwrite,
    )
    print(f"wrote {movie.path}: {movie.frames} frames of the {args.quantity} at "
          f"{movie.size[0]} x {movie.size[1]} px, colour limits {movie.clim[0]:.4g} .. "
          f"{movie.clim[1]:.4g} ({args.frame} frame)")
    return 0
