"""``flowviz field RUN -o FIELD.nc``: velocity and vorticity of a run on a planar grid.

The fields (docs/model.md §11) are computed one saved instant at a time and
appended to a netCDF-4 file, one time per chunk, so a long run never sits in
memory and the output opens lazily with xarray/dask.
"""

from __future__ import annotations

import argparse
import os
import sys
from datetime import UTC, datetime

import numpy as np

from flowviz import __version__
from flowviz.cli._args import add_selection_options, refuse_existing, run_command, time_window
from flowviz.runfile.contract import CONVENTIONS, TIME_ATTRS, quantity, write_labels

QUANTITY_CHOICES = ("velocity", "vorticity")


def add_parser(subparsers) -> None:
    p = run_command(subparsers, "field", __doc__,
                    "velocity and vorticity of a run on a planar grid, written as netCDF")
    p.add_argument("-o", "--output", required=True, help="output netCDF file")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    p.add_argument("--extent", type=float, nargs=4, metavar=("MIN1", "MAX1", "MIN2", "MAX2"),
                   help="in-plane box in units of L (default: the cell at every selected "
                        "time plus 0.25 L)")
    p.add_argument("--resolution", type=int, nargs="+", default=[200], metavar="N",
                   help="grid points along each in-plane axis: N or N1 N2 (default 200)")
    add_selection_options(p)
    p.add_argument("--precision", choices=("single", "double"), default="single",
                   help="kernel arithmetic and stored type (default single)")
    p.add_argument("--quantities", nargs="+", choices=QUANTITY_CHOICES,
                   default=list(QUANTITY_CHOICES), help="fields to write (default both)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _grid(ds, args, comoving):
    from flowviz.grids import plane_grid, run_extent

    res = args.resolution
    if len(res) not in (1, 2):
        raise ValueError(f"--resolution takes 1 or 2 integers, got {len(res)}")
    extent = args.extent or run_extent(ds, frame=args.frame, plane=args.plane,
                                       comoving=comoving)
    return plane_grid(extent, res[0] if len(res) == 1 else tuple(res), plane=args.plane,
                      offset=args.offset, frame=args.frame)


def _create(path: str, grid, targets, quantities, precision: str, run: str):
    """Create the output file: coordinates, attributes, and empty (time, ...) variables."""
    import netCDF4

    from flowviz.fields import COMPONENTS, QUANTITIES

    dims = targets.dims
    nc = netCDF4.Dataset(path, "w", format="NETCDF4")
    nc.setncatts({
        "title": "flow field of a swimmer run (flowviz field)",
        "Conventions": CONVENTIONS,
        "source_run": os.path.abspath(run),
        "history": f"{datetime.now(UTC).isoformat(timespec='seconds')}: flowviz field "
                   + " ".join(sys.argv[1:]),
        "flowviz_version": __version__,
        "precision": precision,
        "plane": grid.attrs["plane"],
        **targets.attrs(),
    })
    nc.createDimension("time", None)
    for d, n in zip(dims, targets.shape, strict=True):
        nc.createDimension(d, n)
    nc.createDimension("component", 3)
    tv = nc.createVariable("time", "f8", ("time",))
    tv.setncatts({**TIME_ATTRS, "long_name": "saved instant of the run"})
    for name in grid.coords:
        coord = grid[name]
        var = nc.createVariable(name, "f8", coord.dims)
        var[...] = coord.values
        var.setncatts(dict(coord.attrs))
    write_labels(nc, "component", COMPONENTS, "vector component")
    dtype = "f4" if precision == "single" else "f8"
    out = {}
    for q in quantities:
        var = nc.createVariable(q, dtype, ("time", *dims, "component"), zlib=True, complevel=4,
                                shuffle=True, chunksizes=(1, *targets.shape, 3))
        var.setncatts({**quantity(*QUANTITIES[q]), "coordinates": " ".join(
            c for c in grid.coords if c not in dims)})
        out[q] = var
    return nc, tv, out


def run(args: argparse.Namespace) -> int:
    from flowviz.fields import Targets, iter_frames, select_times
    from flowviz.grids import comoving_frame
    from flowviz.runfile.reader import open_run

    out_path = args.output
    refuse_existing(out_path, args.overwrite)
    ds = open_run(args.run)
    idx = select_times(ds, time_window(args), stride=args.stride)
    frame = comoving_frame(ds) if args.frame == "body" else args.frame
    grid = _grid(ds.isel(time=idx), args, frame if args.frame == "body" else None)
    targets = Targets(ds, grid, frame)
    partial = out_path + ".part"
    nc, time_var, variables = _create(partial, grid, targets, args.quantities, args.precision,
                                      args.run)
    try:
        frames = iter_frames(ds, targets, idx, tuple(args.quantities), args.precision)
        if not args.no_progress:
            from tqdm.auto import tqdm

            frames = tqdm(frames, total=idx.size, desc="flowviz field", unit="frame")
        for n, (t, values) in enumerate(frames):
            time_var[n] = t
            for q, var in variables.items():
                var[n] = np.asarray(values[q]).reshape(*targets.shape, 3)
    except BaseException:
        nc.close()
        os.remove(partial)
        raise
    nc.close()
    os.replace(partial, out_path)
    print(f"wrote {out_path}: {', '.join(args.quantities)} at {idx.size} instants on a "
          f"{' x '.join(str(n) for n in targets.shape[::-1])} {grid.attrs['plane']} grid "
          f"({args.frame} frame)")
    return 0
