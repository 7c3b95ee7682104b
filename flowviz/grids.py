"""Where flows are evaluated: planar grids, point sets, the lab and co-moving frames.

A grid is an xarray Dataset of coordinates only (no data), made by
``plane_grid``: two 1-D coordinates spanning a plane (default the plane of the
beat, z = 0) and the third as a scalar coordinate, with the attribute
``frame``, "lab" or "body". In the lab frame grid coordinates are lab
positions. In the co-moving ("body") frame (docs/model.md §11.3) they are
positions relative to an origin that translates with the cell's mean velocity
U, in axes rotated about e_z so that e_x is the mean swimming direction:

    x_lab(t) = X(t) + R(theta) x_frame,   X(t) = X_mean + U (t - t_mean),

with U the mean velocity of the head centre over whole beats after transients
(``beat_window``), X_mean the mean head centre over them and theta the
direction of U. A cell that does not swim (a tethered filament, |U| tiny) has
theta the mean direction from the tip to the base, where it would swim.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import xarray as xr

from flowviz.runfile import checks
from flowviz.runfile.contract import quantity, rotation_z
from flowviz.sources import instant

__all__ = [
    "PLANES",
    "BeatWindow",
    "ComovingFrame",
    "beat_window",
    "comoving_frame",
    "grid_points",
    "movie_grid",
    "plane_grid",
    "run_extent",
    "snapshot_extent",
    "swept_extent",
    "swimmer_geometry",
    "window_weights",
]

#: plane name -> (first axis, second axis, normal axis) as component indices
PLANES = {"xy": (0, 1, 2), "xz": (0, 2, 1), "yz": (1, 2, 0)}
_AXIS = "xyz"
#: margin around the cell of the default snapshot extent, units of L
SNAPSHOT_MARGIN = 0.4
#: grid points along the longer side of the default movie grid
MOVIE_RESOLUTION = 160
#: extents sampled over the selected instants for the default movie grid
_EXTENT_SAMPLES = 40


def plane_grid(
    extent: tuple[float, float, float, float],
    resolution: int | tuple[int, int] = 200,
    plane: str = "xy",
    offset: float = 0.0,
    frame: str = "lab",
) -> xr.Dataset:
    """A uniform planar grid of targets, as xarray coordinates.

    Parameters
    ----------
    extent : (4,) float sequence
        (min1, max1, min2, max2) of the two in-plane axes (units of L), e.g.
        (xmin, xmax, ymin, ymax) for plane "xy"; min < max.
    resolution : int or (2,) int sequence, optional
        Points along each axis, one int for both or (n1, n2), each >= 2.
    plane : {"xy", "xz", "yz"}, optional
        "xy" (the plane of the beat, default), "xz" or "yz".
    offset : float, optional
        The value of the third coordinate (z for "xy").
    frame : {"lab", "body"}, optional
        "lab" or "body" (co-moving, see the module docstring).

    Returns
    -------
    xarray.Dataset
        Coordinates only: the two in-plane axes, (n1,) and (n2,), named by the plane
        (dims ordered (second, first), e.g. ("y", "x")), the normal axis as a scalar
        coordinate, and the attributes ``frame`` and ``plane``.

    Examples
    --------
    >>> import flowviz
    >>> grid = flowviz.plane_grid((-1.0, 1.0, -0.5, 0.5), (5, 3))
    >>> dict(grid.sizes), grid.attrs["plane"], float(grid.z)
    ({'y': 3, 'x': 5}, 'xy', 0.0)
    """
    checks.choice("plane", plane, PLANES)
    checks.frame(frame)
    ext = np.asarray(extent, dtype=float)
    if ext.shape != (4,) or not np.all(np.isfinite(ext)):
        raise ValueError(
            f"extent must be 4 finite numbers (min1, max1, min2, max2), got {extent!r}"
        )
    if not (ext[0] < ext[1] and ext[2] < ext[3]):
        raise ValueError(f"extent must have min < max on both axes, got {extent!r}")
    n = (resolution, resolution) if np.isscalar(resolution) else tuple(resolution)
    if len(n) != 2 or any(int(k) != k or k < 2 for k in n):
        raise ValueError(f"resolution must be an int >= 2 or two of them, got {resolution!r}")
    if not math.isfinite(offset):
        raise ValueError(f"offset must be finite, got {offset!r}")
    a, b, c = PLANES[plane]
    first = np.linspace(ext[0], ext[1], int(n[0]))
    second = np.linspace(ext[2], ext[3], int(n[1]))
    coords = {
        _AXIS[b]: (_AXIS[b], second, quantity(f"{_AXIS[b]} ({frame} frame)", "L")),
        _AXIS[a]: (_AXIS[a], first, quantity(f"{_AXIS[a]} ({frame} frame)", "L")),
        _AXIS[c]: ((), float(offset), quantity(f"{_AXIS[c]} ({frame} frame)", "L")),
    }
    return xr.Dataset(coords=coords, attrs={"frame": frame, "plane": plane})


def grid_points(grid: xr.Dataset) -> tuple[np.ndarray, tuple[str, str]]:
    """The (M, 3) target points of a ``plane_grid`` (C order over its dims) and its dims."""
    plane = grid.attrs.get("plane")
    if plane not in PLANES:
        raise ValueError("grid must be made by flowviz.plane_grid (attribute 'plane' missing)")
    a, b, c = PLANES[plane]
    first = grid[_AXIS[a]].values
    second = grid[_AXIS[b]].values
    pts = np.empty((second.size, first.size, 3))
    pts[..., a] = first[None, :]
    pts[..., b] = second[:, None]
    pts[..., c] = float(grid[_AXIS[c]])
    return pts.reshape(-1, 3), (_AXIS[b], _AXIS[a])


def window_weights(times: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Weights w with sum_k w_k g(t_k) = int_t0^t1 g dt for g linear between saved times.

    The exact integral of the piecewise-linear interpolant of samples at the
    increasing ``times`` over [t0, t1] (trapezoidal rule, with the end
    intervals cut at t0 and t1); second order in the sampling interval.
    """
    t = np.asarray(times, dtype=float)
    if not (t[0] <= t0 < t1 <= t[-1]):
        raise ValueError(
            f"window [{t0!r}, {t1!r}] must lie within the saved times [{t[0]!r}, {t[-1]!r}]"
        )
    w = np.zeros(t.size)
    for k in range(t.size - 1):
        lo, hi = max(t[k], t0), min(t[k + 1], t1)
        if hi <= lo:
            continue
        dt = t[k + 1] - t[k]
        # int_lo^hi of the hat functions of nodes k and k+1 on [t_k, t_k+1]
        ma, mb = (lo - t[k]) / dt, (hi - t[k]) / dt
        w[k + 1] += dt * 0.5 * (mb * mb - ma * ma)
        w[k] += (hi - lo) - dt * 0.5 * (mb * mb - ma * ma)
    return w


@dataclass(frozen=True)
class BeatWindow:
    """Whole beats after transients: [t_start, t_end] = n_periods * period."""

    t_start: float
    t_end: float
    period: float
    n_periods: int


def beat_window(
    ds: xr.Dataset,
    period: float | None = None,
    n_periods: int | None = None,
    transient: float | None = None,
) -> BeatWindow:
    """The last ``n_periods`` whole beats of a run, after the transient.

    Without ``period``, flowviz.runfile.periodic.periodicity (the package's one period
    detection, docs/model.md §10.1) finds the period of the tangent angle
    phi(time, s) and the transient (automatic unless ``transient`` is given),
    and a run that does not oscillate raises ValueError. With ``period`` given,
    the transient defaults to 0. ``n_periods`` defaults to every whole period
    after the transient. The window ends at the last saved time.
    """
    t = np.asarray(ds["time"].values, dtype=float)
    if t.size < 2:
        raise ValueError(f"a beat window needs at least 2 saved times, the run has {t.size}")
    if transient is not None and not (
        math.isfinite(transient) and 0 <= transient < t[-1] - t[0]
    ):
        raise ValueError(
            f"transient must be in [0, {t[-1] - t[0]!r}) (the run's duration), got {transient!r}"
        )
    if period is None:
        from flowviz.runfile.periodic import periodicity

        beat = periodicity(t, np.asarray(ds["phi"].values, dtype=float), transient=transient)
        if not beat.oscillating:
            raise ValueError(
                f"the run does not oscillate after the transient ({beat.reason}); "
                "give period= or evaluate instants"
            )
        period, fit = beat.period, beat.n_beats
    else:
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be a positive number, got {period!r}")
        skip = 0.0 if transient is None else float(transient)
        fit = math.floor((t[-1] - t[0] - skip) / period * (1 + 1e-12))
    if n_periods is None:
        n_periods = fit
    if not 1 <= n_periods <= fit:
        raise ValueError(
            f"n_periods must be in [1, {fit}] (whole periods of {period:.6g} after the "
            f"transient), got {n_periods!r}"
        )
    t_start = max(t[-1] - n_periods * period, t[0])
    return BeatWindow(float(t_start), float(t[-1]), float(period), int(n_periods))


@dataclass(frozen=True)
class ComovingFrame:
    """Frame translating with U and rotated by ``angle`` about e_z (module docstring).

    ``origin`` is the frame's origin at ``t_ref``; x_lab = origin + U (t - t_ref)
    + R(angle) x_frame.
    """

    t_ref: float
    origin: np.ndarray
    velocity: np.ndarray
    angle: float

    def to_lab(self, points: np.ndarray, t: float) -> np.ndarray:
        """Lab positions at time t of frame coordinates ``points`` (M, 3)."""
        x0 = self.origin + self.velocity * (t - self.t_ref)
        return x0 + points @ rotation_z(self.angle).T

    def to_frame(self, points: np.ndarray, t: float) -> np.ndarray:
        """Frame coordinates at time t of lab positions ``points`` (M, 3)."""
        x0 = self.origin + self.velocity * (t - self.t_ref)
        return (points - x0) @ rotation_z(self.angle)

    def components(self, vectors: np.ndarray) -> np.ndarray:
        """Components along the frame's axes of lab vectors (..., 3)."""
        return vectors @ rotation_z(self.angle)

    def tensor_components(self, tensors: np.ndarray) -> np.ndarray:
        """Components R^T T R in the frame's axes of lab tensors (..., 3, 3)."""
        r = rotation_z(self.angle)
        return r.T @ tensors @ r


def comoving_frame(ds: xr.Dataset, window: BeatWindow | tuple[float, float] | None = None):
    """The co-moving frame of a run over ``window`` (default: ``beat_window(ds)``).

    U = (X_h(t_end) - X_h(t_start)) / (t_end - t_start), the head centre X_h
    interpolated linearly in time (the exact mean velocity over whole beats);
    the origin is the time average of X_h over the window (``window_weights``)
    at the window's mid time; the angle is that of U, or, if the head moves
    less than 1e-9 L over the window, that of the mean of x(s=0) - x(s=1).
    A run that does not oscillate (no period) uses its whole span.
    """
    t = np.asarray(ds["time"].values, dtype=float)
    if window is None:
        if "phi" in ds.variables and t.size >= 2:
            try:
                window = beat_window(ds)
            except ValueError:
                window = (t[0], t[-1])
        else:
            window = (t[0], t[-1])
    t0, t1 = (window.t_start, window.t_end) if isinstance(window, BeatWindow) else window
    xh = np.asarray(ds["head_center"].values, dtype=float)
    axis = np.asarray(ds["x"].isel(s=0).values - ds["x"].isel(s=-1).values, dtype=float)
    if t1 > t0:
        w = window_weights(t, t0, t1)
        w /= w.sum()
        ends = np.array([[np.interp(tt, t, xh[:, k]) for k in range(3)] for tt in (t0, t1)])
        u = (ends[1] - ends[0]) / (t1 - t0)
        moved = np.linalg.norm(ends[1] - ends[0])
        origin = w @ xh
        mean_axis = w @ axis
    else:
        k = int(np.argmin(np.abs(t - t0)))
        u, moved, origin, mean_axis = np.zeros(3), 0.0, xh[k], axis[k]
    u[2] = 0.0
    direction = u if moved > 1e-9 else mean_axis
    angle = math.atan2(direction[1], direction[0])
    return ComovingFrame(0.5 * (t0 + t1), origin, u, angle)


def run_extent(
    ds: xr.Dataset,
    frame: str = "lab",
    plane: str = "xy",
    margin: float = 0.25,
    comoving: ComovingFrame | None = None,
) -> tuple[float, float, float, float]:
    """The in-plane box holding the cell (flagellum and head) at every saved time, plus margin.

    Parameters
    ----------
    ds : xarray.Dataset
        A contract Dataset (x, head_center, head_vertices over its saved times).
    frame : {"lab", "body"}, optional
        The frame of the box.
    plane : {"xy", "xz", "yz"}, optional
    margin : float, optional
        Added on every side, units of L.
    comoving : ComovingFrame or None, optional
        The frame for frame="body" (default ``comoving_frame(ds)``).

    Returns
    -------
    (min1, max1, min2, max2) : tuple of 4 floats
        A default extent for :func:`plane_grid`.
    """
    checks.frame(frame)
    checks.choice("plane", plane, PLANES)
    t = np.asarray(ds["time"].values, dtype=float)
    x = np.asarray(ds["x"].values, dtype=float)
    xh = np.asarray(ds["head_center"].values, dtype=float)
    verts = np.asarray(ds["head_vertices"].values, dtype=float)
    radius = float(np.max(np.linalg.norm(verts, axis=1))) if verts.size else 0.0
    if frame == "body":
        fr = comoving_frame(ds) if comoving is None else comoving
        x = np.stack([fr.to_frame(x[k], t[k]) for k in range(t.size)])
        xh = np.stack([fr.to_frame(xh[k : k + 1], t[k])[0] for k in range(t.size)])
    a, b, _ = PLANES[plane]
    lo1 = min(x[..., a].min(), xh[:, a].min() - radius) - margin
    hi1 = max(x[..., a].max(), xh[:, a].max() + radius) + margin
    lo2 = min(x[..., b].min(), xh[:, b].min() - radius) - margin
    hi2 = max(x[..., b].max(), xh[:, b].max() + radius) + margin
    return (float(lo1), float(hi1), float(lo2), float(hi2))


# -- the swimmer's geometry and the boxes it sweeps ---------------------------------------


def swimmer_geometry(ds: xr.Dataset, index: int, frame: ComovingFrame | None = None):
    """The swimmer of saved instant ``index``: (centreline (Nf, 3), head vertices (Nv, 3),
    head triangles (Nh, 3)).

    Positions are lab positions (flowviz.sources.instant: head_center +
    R(head_angle) head_vertices), or coordinates of the co-moving ``frame``
    (flowviz.grids.ComovingFrame.to_frame) when one is given.
    """
    inst = instant(ds, index)
    x, verts = inst.x, inst.head_vertices
    if frame is not None:
        x = frame.to_frame(x, inst.time)
        verts = frame.to_frame(verts, inst.time) if verts.size else verts
    return x, verts, inst.head_triangles


def snapshot_extent(
    ds: xr.Dataset,
    index: int,
    frame: ComovingFrame | None = None,
    plane: str = "xy",
    margin: float = SNAPSHOT_MARGIN,
) -> tuple[float, float, float, float]:
    """The in-plane box of the swimmer at instant ``index`` plus ``margin`` (units of L),
    a default extent for flowviz.plane_grid."""
    if not (math.isfinite(margin) and margin > 0):
        raise ValueError(f"margin must be a positive number (units of L), got {margin!r}")
    x, verts, _ = swimmer_geometry(ds, index, frame)
    pts = np.vstack([x, verts]) if verts.size else x
    a, b, _ = PLANES[plane]
    return (
        float(pts[:, a].min() - margin),
        float(pts[:, a].max() + margin),
        float(pts[:, b].min() - margin),
        float(pts[:, b].max() + margin),
    )


def swept_extent(
    ds: xr.Dataset,
    indices,
    frame: ComovingFrame | None = None,
    plane: str = "xy",
    margin: float = SNAPSHOT_MARGIN,
) -> tuple[float, float, float, float]:
    """The in-plane box holding the swimmer at every saved index of ``indices`` plus margin."""
    boxes = np.array([snapshot_extent(ds, int(k), frame, plane, margin) for k in indices])
    if boxes.size == 0:
        raise ValueError("swept_extent needs at least one saved index")
    return (float(boxes[:, 0].min()), float(boxes[:, 1].max()), float(boxes[:, 2].min()),
            float(boxes[:, 3].max()))


def movie_grid(ds: xr.Dataset, indices, frame: str = "lab", plane: str = "xy",
               resolution: int = MOVIE_RESOLUTION, comoving=None,
               offset: float = 0.0) -> xr.Dataset:
    """A plane grid holding the swimmer at every instant of ``indices`` (swept_extent):
    the default grid of movies and of the ParaView export.

    Parameters
    ----------
    ds : xarray.Dataset
        A contract Dataset.
    indices : (k,) int array
        The saved instants (at most 40 of them, evenly spread, are sampled).
    frame : {"lab", "body"}, optional
    plane : {"xy", "xz", "yz"}, optional
    resolution : int, optional
        Points along the longer side, >= 8; square cells.
    comoving : ComovingFrame or None, optional
        The frame for frame="body" (default ``comoving_frame(ds)``).
    offset : float, optional
        The normal coordinate.

    Returns
    -------
    xarray.Dataset
        A grid of :func:`plane_grid`.
    """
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
