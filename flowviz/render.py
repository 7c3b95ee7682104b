"""Off-screen movies and ParaView export of a run with pyvista/VTK (docs/model.md §13.2-13.3).

``render_movie`` draws, frame by frame, a scalar field on a plane (the
out-of-plane vorticity or the speed |u|, from flowviz.fields.iter_frames), the
flagellum as a tube and the head as its surface mesh, with a scalar bar whose
limits are the same in every frame and a time label; it renders without a
display (pyvista Plotter(off_screen=True)) and encodes mp4 (imageio's ffmpeg
plugin, libx264) or gif. Only one frame's field is held at a time.

The fixed colour limits come from a cheap first pass (``color_limits``): the
field at up to LIMIT_FRAMES saved instants spread over the movie, on the
movie's grid thinned by LIMIT_STRIDE along each axis, and the
ROBUST_PERCENTILE-th percentile of |value| over all of them (flowviz.plot.
robust_limit): -m..m for the vorticity, 0..m for the speed. The percentile,
not the maximum, because both fields are singular at the flagellum.

``export_vtk`` writes a ParaView time series: per saved instant a polyline of
the flagellum (point data: f_flagellum, tension, normal_force, curvature, phi,
s), a surface of the head (cell data: f_head, head_area) and, if asked, the
flow on a plane grid (point data: velocity, vorticity, speed), each listed with
its time in a .pvd collection (flagellum.pvd, head.pvd, field.pvd) that
ParaView opens with its time slider.
"""

from __future__ import annotations

import contextlib
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from flowviz import checks
from flowviz.fields import Targets, iter_frames, select_times
from flowviz.grids import PLANES, comoving_frame, plane_grid
from flowviz.io import open_run
from flowviz.plot import ROBUST_PERCENTILE, robust_limit, swept_extent, swimmer_geometry

__all__ = [
    "LIMIT_FRAMES",
    "LIMIT_STRIDE",
    "MOVIE_QUANTITIES",
    "Movie",
    "color_limits",
    "export_vtk",
    "frame_scalar",
    "movie_grid",
    "render_movie",
]

#: scalar fields of a movie -> (label, units of the scalar bar, needs the vorticity)
MOVIE_QUANTITIES = {
    "vorticity": ("vorticity omega (normal to the plane)", "1/tau0", True),
    "speed": ("speed |u|", "L/tau0", False),
}
#: saved instants of the first pass of color_limits
LIMIT_FRAMES = 12
#: thinning of the grid along each axis in the first pass of color_limits
LIMIT_STRIDE = 4
#: grid points along the longer side of the default movie grid
MOVIE_RESOLUTION = 160
#: radius of the flagellum tube, units of L (drawing only)
TUBE_RADIUS = 0.006
_MOVIE_SUFFIXES = (".mp4", ".gif")
#: fraction of the movie's width kept for the scalar bar
_BAR_SPACE = 0.16
#: extents sampled over the selected instants for the default movie grid
_EXTENT_SAMPLES = 40


def frame_scalar(values: dict[str, np.ndarray], quantity: str, plane: str) -> np.ndarray:
    """The movie's scalar from one frame of flowviz.fields.iter_frames: the vorticity
    component normal to the plane (omega_z in the plane of the beat), or |u|."""
    if quantity == "vorticity":
        return values["vorticity"][:, PLANES[plane][2]]
    return np.linalg.norm(values["velocity"], axis=1)


def _field_name(quantity: str) -> str:
    if quantity not in MOVIE_QUANTITIES:
        raise ValueError(f"quantity must be one of {tuple(MOVIE_QUANTITIES)}, got {quantity!r}")
    return "vorticity" if MOVIE_QUANTITIES[quantity][2] else "velocity"


def movie_grid(ds: xr.Dataset, indices, frame: str = "lab", plane: str = "xy",
               resolution: int = MOVIE_RESOLUTION, comoving=None,
               offset: float = 0.0) -> xr.Dataset:
    """A plane grid holding the swimmer at every instant of ``indices`` (flowviz.plot.
    swept_extent), ``resolution`` points along its longer side, square cells, the
    normal coordinate at ``offset``."""
    resolution = checks.integer("resolution", resolution, 8)
    if frame == "body" and comoving is None:
        comoving = comoving_frame(ds)
    picks = np.asarray(indices)
    if picks.size > _EXTENT_SAMPLES:
        picks = picks[np.linspace(0, picks.size - 1, _EXTENT_SAMPLES).round().astype(int)]
    extent = swept_extent(ds, picks, comoving if frame == "body" else None, plane)
    w, h = extent[1] - extent[0], extent[3] - extent[2]
    n1 = resolution if w >= h else max(8, round(resolution * w / h))
    n2 = resolution if h > w else max(8, round(resolution * h / w))
    return plane_grid(extent, (n1, n2), plane=plane, offset=offset, frame=frame)


def color_limits(ds: xr.Dataset, grid: xr.Dataset, indices, quantity: str = "vorticity", *,
                 comoving=None, n_frames: int = LIMIT_FRAMES, stride: int = LIMIT_STRIDE,
                 percentile: float = ROBUST_PERCENTILE) -> tuple[float, float]:
    """Fixed colour limits of a movie over all its frames (module docstring).

    Parameters
    ----------
    ds : contract Dataset; grid : the movie's flowviz.plane_grid
    indices : the saved indices of the movie's frames
    quantity : "vorticity" (limits -m..m) or "speed" (0..m)
    n_frames : instants sampled, evenly spread over ``indices``
    stride : every stride-th grid point along each axis is sampled
    percentile : of |value| over the samples (flowviz.plot.robust_limit)
    """
    field = _field_name(quantity)
    stride = checks.integer("stride", stride, 1)
    n_frames = checks.integer("n_frames", n_frames, 1)
    coarse = grid.isel({d: slice(None, None, stride) for d in grid.dims})
    idx = np.asarray(indices)
    if idx.size > n_frames:
        idx = idx[np.linspace(0, idx.size - 1, n_frames).round().astype(int)]
    targets = Targets(ds, coarse, comoving)
    samples = [frame_scalar(v, quantity, grid.attrs["plane"])
               for _, v in iter_frames(ds, targets, idx, (field,))]
    m = robust_limit(np.concatenate(samples), percentile)
    return (-m, m) if quantity == "vorticity" else (0.0, m)


@contextlib.contextmanager
def _quiet_vtk():
    """Silence VTK's warnings (e.g. "bad X server connection" off-screen) while rendering."""
    from vtkmodules.vtkCommonCore import vtkLogger

    old = vtkLogger.GetCurrentVerbosityCutoff()
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)
    try:
        yield
    finally:
        vtkLogger.SetStderrVerbosity(old)


def _plane_mesh(grid: xr.Dataset):
    """pyvista StructuredGrid of a plane_grid's points (the first axis varies fastest)."""
    import pyvista as pv

    from flowviz.grids import grid_points

    points, dims = grid_points(grid)
    mesh = pv.StructuredGrid()
    mesh.points = points
    mesh.dimensions = (grid.sizes[dims[1]], grid.sizes[dims[0]], 1)
    return mesh


def _head_mesh(vertices: np.ndarray, triangles: np.ndarray):
    import pyvista as pv

    faces = np.hstack([np.full((triangles.shape[0], 1), 3), triangles]).astype(np.int64)
    return pv.PolyData(np.asarray(vertices, dtype=float), faces.ravel())


def _polyline(x: np.ndarray):
    """pyvista PolyData of one polyline through the points x (N, 3)."""
    import pyvista as pv

    n = x.shape[0]
    return pv.PolyData(np.asarray(x, dtype=float), lines=np.concatenate([[n], np.arange(n)]))


def _tube(x: np.ndarray, radius: float):
    return _polyline(x).tube(radius=radius, n_sides=12)


@dataclass(frozen=True)
class Movie:
    """What render_movie wrote: the file, frames, pixel size (width, height), the fixed
    colour limits and the scalar range of the plane's mapper read back at every frame."""

    path: Path
    frames: int
    size: tuple[int, int]
    clim: tuple[float, float]
    scalar_ranges: tuple[tuple[float, float], ...]


def _check_movie_options(path: Path, fps, window_size) -> tuple[int, int]:
    if path.suffix.lower() not in _MOVIE_SUFFIXES:
        raise ValueError(f"movie file must end in one of {_MOVIE_SUFFIXES}, got {path.name!r}")
    checks.number("fps", fps, 0.0, 120.0, lo_open=True)
    size = tuple(window_size)
    if len(size) != 2 or any(not checks.is_integer(k) or k < 64 or k % 2 for k in size):
        raise ValueError(
            f"window_size must be two even integers >= 64 (pixels), got {window_size!r}"
        )
    return int(size[0]), int(size[1])


def _camera(plotter, grid: xr.Dataset, size: tuple[int, int]) -> None:
    """Look along the plane's normal at the whole grid, parallel projection."""
    a, b, c = PLANES[grid.attrs["plane"]]
    axes = "xyz"
    first, second = grid[axes[a]].values, grid[axes[b]].values
    center = np.zeros(3)
    center[a], center[b], center[c] = (first[0] + first[-1]) / 2, (second[0] + second[-1]) / 2, \
        float(grid[axes[c]])
    eye = center.copy()
    eye[c] += 10.0 * max(first[-1] - first[0], second[-1] - second[0])
    up = np.zeros(3)
    up[b] = 1.0
    # the grid fills the left (1 - _BAR_SPACE) of the window, the scalar bar the rest
    half_h = (second[-1] - second[0]) / 2
    half_w = (first[-1] - first[0]) / 2
    aspect = size[0] / size[1]
    scale = 1.05 * max(half_h, half_w / ((1 - _BAR_SPACE) * aspect))
    shift = np.zeros(3)
    shift[a] = _BAR_SPACE * scale * aspect
    plotter.camera_position = [tuple(eye + shift), tuple(center + shift), tuple(up)]
    plotter.enable_parallel_projection()
    plotter.camera.parallel_scale = scale


def render_movie(ds, path, *, quantity: str = "vorticity", fps: float = 30, frame: str = "lab",
                 grid: xr.Dataset | None = None, resolution: int = MOVIE_RESOLUTION,
                 time=None, stride: int = 1, window_size=(1024, 576), clim=None,
                 cmap: str | None = None, progress: bool = True, overwrite: bool = False) -> Movie:
    """Render a movie of the flow of a run, off-screen (module docstring).

    Parameters
    ----------
    ds : run file path or contract Dataset
    path : output file, .mp4 (H.264) or .gif
    quantity : "vorticity" (the component normal to the plane) or "speed" |u|
    fps : frames per second of the movie
    frame : "lab" or "body" (co-moving; flowviz.grids.comoving_frame), for the default grid
    grid : a flowviz.plane_grid (default ``movie_grid``: the box swept by the
        cell over the movie, ``resolution`` points along its longer side)
    time, stride : the saved instants shown (flowviz.fields.select_times; default all)
    window_size : (width, height) in pixels, even integers
    clim : fixed colour limits (default ``color_limits``)
    cmap : colour map (default "RdBu_r" for the vorticity, "viridis" for the speed)
    overwrite : replace an existing file

    Returns
    -------
    Movie (path, frames, size, clim, scalar_ranges).
    """
    import imageio.v2 as imageio
    import pyvista as pv

    path = Path(path)
    size = _check_movie_options(path, fps, window_size)
    field = _field_name(quantity)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True (--overwrite) to replace it")
    ds = open_run(ds)
    indices = select_times(ds, time, stride)
    frame_name = frame if grid is None else grid.attrs.get("frame", "lab")
    comoving = comoving_frame(ds) if frame_name == "body" else None
    if grid is None:
        grid = movie_grid(ds, indices, frame_name, resolution=resolution, comoving=comoving)
    plane = grid.attrs["plane"]
    if clim is None:
        clim = color_limits(ds, grid, indices, quantity, comoving=comoving)
    clim = (float(clim[0]), float(clim[1]))
    if not (math.isfinite(clim[0]) and math.isfinite(clim[1]) and clim[0] < clim[1]):
        raise ValueError(f"clim must be two finite numbers lo < hi, got {clim!r}")
    cmap = cmap or ("RdBu_r" if quantity == "vorticity" else "viridis")
    label = MOVIE_QUANTITIES[quantity][0]
    targets = Targets(ds, grid, comoving)
    frames = iter_frames(ds, targets, indices, (field,))
    if progress:
        from tqdm.auto import tqdm

        frames = tqdm(frames, total=indices.size, desc=f"movie of the {quantity}", unit="frame")
    if path.suffix.lower() == ".mp4":
        writer = imageio.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                    quality=7, macro_block_size=2)
    else:
        writer = imageio.get_writer(path, mode="I", duration=1000.0 / fps, loop=0)
    plane_mesh = _plane_mesh(grid)
    plane_mesh["value"] = np.zeros(plane_mesh.n_points)
    ranges = []
    count = 0
    with _quiet_vtk():
        plotter = pv.Plotter(off_screen=True, window_size=list(size))
        try:
            plotter.set_background("white")
            actor = plotter.add_mesh(
                plane_mesh, scalars="value", clim=clim, cmap=cmap, nan_color="lightgray",
                scalar_bar_args={"title": MOVIE_QUANTITIES[quantity][1], "color": "black",
                                 "vertical": True, "position_x": 0.86, "position_y": 0.1,
                                 "height": 0.75, "width": 0.06, "fmt": "%.3g"},
                show_scalar_bar=True, lighting=False,
            )
            tube = head = None
            _camera(plotter, grid, size)
            for k, (t, values) in zip(indices, frames, strict=True):
                scalar = frame_scalar(values, quantity, plane)
                plane_mesh["value"] = scalar
                x, verts, tri = swimmer_geometry(ds, int(k), comoving)
                if tube is None:
                    tube = _tube(x, TUBE_RADIUS)
                    plotter.add_mesh(tube, color="black", smooth_shading=True)
                    if tri.shape[0]:
                        head = _head_mesh(verts, tri)
                        plotter.add_mesh(head, color="tan", smooth_shading=True)
                else:
                    tube.copy_from(_tube(x, TUBE_RADIUS))
                    if head is not None:
                        head.points = verts
                plotter.add_text(f"{label}    t = {t:.3f} tau0", position="upper_left",
                                 font_size=10, color="black", name="time")
                plotter.render()
                ranges.append(tuple(float(v) for v in actor.mapper.scalar_range))
                writer.append_data(plotter.screenshot(return_img=True))
                count += 1
        finally:
            plotter.close()
            writer.close()
    return Movie(path, count, size, clim, tuple(ranges))


# -- ParaView export ----------------------------------------------------------------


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
        mesh = _plane_mesh(grid)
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
        line = _polyline(x)
        phi = np.asarray(rec["phi"].values, dtype=float)
        line.point_data["f_flagellum"] = rotate(np.asarray(rec["f_flagellum"].values, dtype=float))
        line.point_data["tension"] = np.asarray(rec["tension"].values, dtype=float)
        line.point_data["normal_force"] = np.asarray(rec["normal_force"].values, dtype=float)
        line.point_data["curvature"] = _curvature(phi, s)
        line.point_data["phi"] = phi
        line.point_data["s"] = s
        _save(line, directory, "flagellum", n, "vtp", t, entries)
        if has_head:
            head = _head_mesh(verts, tri)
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
