"""Off-screen movies of a run with pyvista/VTK (docs/model.md §13.2).

``render_movie`` draws, frame by frame, a scalar field on a plane (the
out-of-plane vorticity or the speed |u|, from flowviz.fields.iter_frames), the
flagellum as a tube and the head as its surface mesh, with a scalar bar whose
limits are the same in every frame and a time label; it renders without a
display (pyvista Plotter(off_screen=True)) and encodes mp4 (imageio's ffmpeg
plugin, libx264) or gif. Only one frame's field is held at a time.

The fixed colour limits come from a cheap first pass (``color_limits``): the
field at up to LIMIT_FRAMES saved instants spread over the movie, on the
movie's grid thinned by LIMIT_STRIDE along each axis, and the
ROBUST_PERCENTILE-th percentile of |value| over all of them (flowviz.fields.
robust_limit): -m..m for the vorticity, 0..m for the speed. The percentile,
not the maximum, because both fields are singular at the flagellum.

The ParaView export is flowviz.export (``export_vtk``); the default grid is
flowviz.grids.movie_grid.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from flowviz.export import head_mesh, plane_mesh, polyline
from flowviz.fields import ROBUST_PERCENTILE, Targets, iter_frames, robust_limit, select_times
from flowviz.grids import (
    MOVIE_RESOLUTION,
    PLANES,
    comoving_frame,
    grid_points,
    movie_grid,
    swimmer_geometry,
)
from flowviz.map_geometry import fill_hidden
from flowviz.runfile import checks
from flowviz.runfile.reader import open_run

__all__ = [
    "LIMIT_FRAMES",
    "LIMIT_STRIDE",
    "MOVIE_QUANTITIES",
    "Movie",
    "color_limits",
    "frame_scalar",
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
#: radius of the flagellum tube, units of L (drawing only)
TUBE_RADIUS = 0.006
_MOVIE_SUFFIXES = (".mp4", ".gif")
#: fraction of the movie's width kept for the scalar bar
_BAR_SPACE = 0.16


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
    percentile : of |value| over the samples (flowviz.fields.robust_limit)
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


def _tube(x: np.ndarray, radius: float):
    return polyline(x).tube(radius=radius, n_sides=12)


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
    canvas = plane_mesh(grid)
    shape = tuple(grid.sizes[d] for d in grid_points(grid)[1])
    canvas["value"] = np.zeros(canvas.n_points)
    ranges = []
    count = 0
    with _quiet_vtk():
        plotter = pv.Plotter(off_screen=True, window_size=list(size))
        try:
            plotter.set_background("white")
            actor = plotter.add_mesh(
                canvas, scalars="value", clim=clim, cmap=cmap, nan_color="lightgray",
                scalar_bar_args={"title": MOVIE_QUANTITIES[quantity][1], "color": "black",
                                 "vertical": True, "position_x": 0.86, "position_y": 0.1,
                                 "height": 0.75, "width": 0.06, "fmt": "%.3g"},
                show_scalar_bar=True, lighting=False,
            )
            tube = head = None
            _camera(plotter, grid, size)
            for k, (t, values) in zip(indices, frames, strict=True):
                scalar = frame_scalar(values, quantity, plane)
                # inside the head: the harmonic continuation of the field, under the head's
                # surface (flowviz.map_geometry.fill_hidden), not NaN cells around it
                grid_values = scalar.reshape(shape)
                canvas["value"] = fill_hidden(grid_values, np.isfinite(grid_values)).ravel()
                x, verts, tri = swimmer_geometry(ds, int(k), comoving)
                if tube is None:
                    tube = _tube(x, TUBE_RADIUS)
                    plotter.add_mesh(tube, color="black", smooth_shading=True)
                    if tri.shape[0]:
                        head = head_mesh(verts, tri)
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
