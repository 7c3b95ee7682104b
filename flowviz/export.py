"""ParaView export of a run with pyvista/VTK (docs/model.md §13.3).

``export_vtk`` writes a ParaView time series: per saved instant a polyline of
the flagellum (point data: f_flagellum, tension, normal_force, curvature, phi,
s), a surface of the head (cell data: f_head, head_area) and, if asked, the
flow on a plane grid (point data: velocity, vorticity, speed), each listed with
its time in a .pvd collection (flagellum.pvd, head.pvd, field.pvd) that
ParaView opens with its time slider. The pyvista objects of a plane grid, of the
head and of the flagellum (``plane_mesh``, ``head_mesh``, ``polyline``) are also
those of the movies (flowviz.render). pyvista is imported inside the functions.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import xarray as xr

from flowviz.fields import Targets, iter_frames, select_times
from flowviz.grids import (
    MOVIE_RESOLUTION,
    comoving_frame,
    grid_points,
    movie_grid,
    swimmer_geometry,
)
from flowviz.runfile import checks
from flowviz.runfile.reader import open_run

__all__ = ["export_vtk", "head_mesh", "plane_mesh", "polyline"]


def plane_mesh(grid: xr.Dataset):
    """pyvista StructuredGrid of a plane_grid's points (the first axis varies fastest)."""
    import pyvista as pv

    points, dims = grid_points(grid)
    mesh = pv.StructuredGrid()
    mesh.points = points
    mesh.dimensions = (grid.sizes[dims[1]], grid.sizes[dims[0]], 1)
    return mesh


def head_mesh(vertices: np.ndarray, triangles: np.ndarray):
    """pyvista PolyData of the head's triangles (Nh, 3) over its vertices (Nv, 3)."""
    import pyvista as pv

    faces = np.hstack([np.full((triangles.shape[0], 1), 3), triangles]).astype(np.int64)
    return pv.PolyData(np.asarray(vertices, dtype=float), faces.ravel())


def polyline(x: np.ndarray):
    """pyvista PolyData of one polyline through the points x (N, 3)."""
    import pyvista as pv

    n = x.shape[0]
    return pv.PolyData(np.asarray(x, dtype=float), lines=np.concatenate([[n], np.arange(n)]))



def _write_pvd(path: Path, entries: list[tuple[float, str]]) -> None:
    """A ParaView collection file listing (time, relative file name) pairs."""
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    lines += [f'    <DataSet timestep="{t!r}" group="" part="0" file="{name}"/>'
              for t, name in entries]
    lines += ["  </Collection>", "</VTKFile>", ""]
    path.write_text("\n".join(lines))


def _curvature(phi: np.ndarray, s: np.ndarray) -> np.ndarray:
    """kappa = dphi/ds by second-order finite differences (one-sided at the ends)."""
    return np.gradient(phi, s, edge_order=2)


def export_vtk(ds, directory, *, field: bool = False, grid: xr.Dataset | None = None,
               frame: str = "lab", resolution: int = MOVIE_RESOLUTION, time=None,
               stride: int = 1, progress: bool = True, overwrite: bool = False) -> dict[str, Path]:
    """Write a ParaView time series of a run into ``directory`` (module docstring).

    Parameters
    ----------
    ds : run file path or contract Dataset
    directory : created if needed; holds flagellum.pvd, head.pvd (if the run
        has a head), field.pvd (if ``field``) and their per-instant files in
        sub-directories of the same names
    field : also export the flow (velocity, vorticity, speed) on a plane grid
    grid : the plane_grid of the field (default ``movie_grid`` of the instants)
    frame : "lab" (lab positions and components) or "body" (the co-moving
        frame's coordinates and components, flowviz.grids.comoving_frame): the
        frame of every exported object
    time, stride : the saved instants exported (flowviz.fields.select_times)
    overwrite : replace existing .pvd files

    Returns
    -------
    {"flagellum": path, "head": path, "field": path} of the .pvd files written.
    """
    directory = Path(directory)
    ds = open_run(ds, need=("x", "f_flagellum", "f_head", "head_center", "head_angle", "s_weight",
                            "head_vertices", "head_triangles", "tension", "normal_force", "phi",
                            "head_area"))
    checks.frame(frame)
    indices = select_times(ds, time, stride)
    has_head = ds.sizes.get("element", 0) > 0
    names = ["flagellum"] + (["head"] if has_head else []) + (["field"] if field else [])
    outputs = {name: directory / f"{name}.pvd" for name in names}
    existing = [str(p) for p in outputs.values() if p.exists()]
    if existing and not overwrite:
        raise FileExistsError(f"{', '.join(existing)} exist(s); pass overwrite=True (--overwrite)")
    for name in names:
        (directory / name).mkdir(parents=True, exist_ok=True)
    comoving = comoving_frame(ds) if frame == "body" else None
    if field:
        if grid is None:
            grid = movie_grid(ds, indices, frame, resolution=resolution, comoving=comoving)
        elif grid.attrs.get("frame", "lab") != frame:
            raise ValueError(f"the grid's frame {grid.attrs.get('frame')!r} is not frame={frame!r}")
    entries = {name: [] for name in names}
    s = np.asarray(ds["s"].values, dtype=float)
    area = np.asarray(ds["head_area"].values, dtype=float)
    if field:
        targets = Targets(ds, grid, comoving)
        flows = (v for _, v in iter_frames(ds, targets, indices, ("velocity", "vorticity")))
        mesh = plane_mesh(grid)
    else:
        flows = iter([None] * indices.size)
    steps = zip(indices, flows, strict=True)
    if progress:
        from tqdm.auto import tqdm

        steps = tqdm(steps, total=indices.size, desc="ParaView export", unit="instant")
    rotate = (lambda v: v) if comoving is None else comoving.components
    for n, (k, flow) in enumerate(steps):
        rec = ds.isel(time=int(k))
        t = float(rec["time"])
        x, verts, tri = swimmer_geometry(ds, int(k), comoving)
        line = polyline(x)
        phi = np.asarray(rec["phi"].values, dtype=float)
        line.point_data["f_flagellum"] = rotate(np.asarray(rec["f_flagellum"].values, dtype=float))
        line.point_data["tension"] = np.asarray(rec["tension"].values, dtype=float)
        line.point_data["normal_force"] = np.asarray(rec["normal_force"].values, dtype=float)
        line.point_data["curvature"] = _curvature(phi, s)
        line.point_data["phi"] = phi
        line.point_data["s"] = s
        _save(line, directory, "flagellum", n, "vtp", t, entries)
        if has_head:
            head = head_mesh(verts, tri)
            head.cell_data["f_head"] = rotate(np.asarray(rec["f_head"].values, dtype=float))
            head.cell_data["head_area"] = area
            _save(head, directory, "head", n, "vtp", t, entries)
        if flow is not None:
            mesh.point_data["velocity"] = flow["velocity"]
            mesh.point_data["vorticity"] = flow["vorticity"]
            mesh.point_data["speed"] = np.linalg.norm(flow["velocity"], axis=1)
            _save(mesh, directory, "field", n, "vts", t, entries)
    for name in names:
        _write_pvd(outputs[name], entries[name])
    return outputs


def _save(mesh, directory: Path, name: str, n: int, ext: str, t: float, entries) -> None:
    rel = f"{name}/{name}_{n:06d}.{ext}"
    mesh.field_data["time"] = np.array([t])
    mesh.save(os.fspath(directory / rel))
    entries[name].append((t, rel))
