"""Velocity and vorticity of a run's flow, instant by instant, as xarray DataArrays.

``velocity(ds, where, time=...)`` and ``vorticity(ds, where, time=...)`` take
a run (path or Dataset following the contract, docs/dataset.md), a grid of
flowviz.grids.plane_grid or an (M, 3) array of points, and saved times; they
return the lab-frame fluid velocity u of docs/model.md §11.1 (paper section
"Flow fields") and the vorticity omega = curl u from the analytic Stokeslet
gradient (flowviz.stokes.sums.stokeslet_gradient_sum), never finite differences.
In the co-moving frame (grid attribute frame="body", docs/model.md §11.3) the
targets move with the frame and vector components are along its axes; the
velocity is still the fluid's (lab) velocity, not the velocity relative to
the cell. Targets inside the head are NaN. Instants are computed one at a
time (``iter_frames``), so a long series never sits in memory twice.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict

import numpy as np
import xarray as xr

from flowviz.grids import ComovingFrame, comoving_frame, grid_points
from flowviz.runfile import checks
from flowviz.runfile.contract import TIME_ATTRS
from flowviz.runfile.contract import quantity as quantity_attrs
from flowviz.runfile.reader import open_run
from flowviz.sources import InstantFlow, instant

__all__ = [
    "QUANTITIES",
    "ROBUST_PERCENTILE",
    "Targets",
    "iter_frames",
    "robust_limit",
    "select_times",
    "velocity",
    "vorticity",
]

#: quantity -> (long_name, the scale it is measured in: flowviz.runfile.contract.quantity)
QUANTITIES = {
    "velocity": ("fluid velocity (disturbance of the swimmer)", "L tau0-1"),
    "vorticity": ("vorticity, curl of the fluid velocity", "tau0-1"),
}
COMPONENTS = ["x", "y", "z"]
#: percentile of |value| at which colour maps of singular fields saturate
ROBUST_PERCENTILE = 99.0


def select_times(ds: xr.Dataset, time=None, stride: int = 1) -> np.ndarray:
    """Indices of the saved times selected by ``time`` (then every ``stride``-th of them).

    time: None (all), a number (the nearest saved time), a sequence of numbers
    (the nearest to each), or a slice of times (label based, inclusive).
    """
    stride = checks.integer("stride", stride, 1)
    t = np.asarray(ds["time"].values, dtype=float)
    if t.size == 0:
        raise ValueError("the run holds no saved times")
    if time is None:
        idx = np.arange(t.size)
    elif isinstance(time, slice):
        if time.step is not None:
            raise ValueError("a time slice takes no step; use stride")
        lo = -np.inf if time.start is None else float(time.start)
        hi = np.inf if time.stop is None else float(time.stop)
        idx = np.nonzero((t >= lo) & (t <= hi))[0]
        if idx.size == 0:
            raise ValueError(f"no saved time in [{lo!r}, {hi!r}] (run spans [{t[0]!r}, {t[-1]!r}])")
    else:
        req = np.atleast_1d(np.asarray(time, dtype=float))
        if req.ndim != 1 or not np.all(np.isfinite(req)):
            raise ValueError(f"time must be finite numbers, got {time!r}")
        span = t[-1] - t[0]
        step = np.min(np.diff(t)) if t.size > 1 else 0.0
        if np.any(req < t[0] - step - 1e-12 * span) or np.any(req > t[-1] + step + 1e-12 * span):
            raise ValueError(
                f"time {time!r} is outside the run's saved times [{t[0]!r}, {t[-1]!r}]"
            )
        idx = np.abs(t[None, :] - req[:, None]).argmin(axis=1)
    return idx[::stride]


class Targets:
    """Where a flow is evaluated: a plane_grid or an (M, 3) array, in a frame.

    For a grid the frame is its attribute; for points it is ``frame`` ("lab",
    default, or "body"). A ComovingFrame may be given to fix the co-moving
    frame (time_average uses the one of its beat window); otherwise it is
    flowviz.grids.comoving_frame(ds).
    """

    def __init__(self, ds: xr.Dataset, where, frame: str | ComovingFrame | None = None):
        if isinstance(where, xr.Dataset):
            self.points, self.dims = grid_points(where)
            self.shape = tuple(where.sizes[d] for d in self.dims)
            self.coords = {d: where[d] for d in self.dims}
            normal = [c for c in where.coords if c not in self.dims]
            self.coords.update({c: where[c] for c in normal})
            name = where.attrs["frame"]
            given = "body" if isinstance(frame, ComovingFrame) else frame
            if given is not None and given != name:
                raise ValueError(f"frame={given!r} contradicts the grid's frame {name!r}")
        else:
            arr = np.asarray(where, dtype=float)
            if arr.ndim != 2 or arr.shape[1] != 3 or not np.all(np.isfinite(arr)):
                raise ValueError(
                    "where must be a plane_grid or a finite (M, 3) array of points, "
                    f"got shape {arr.shape}"
                )
            self.points, self.dims, self.shape = arr, ("point",), (arr.shape[0],)
            self.coords = {"position": (("point", "component"), arr)}
            name = "body" if isinstance(frame, ComovingFrame) else (frame or "lab")
        self.frame_name = checks.frame(name)
        self.frame = None
        if name == "body":
            self.frame = frame if isinstance(frame, ComovingFrame) else comoving_frame(ds)

    def at(self, t: float) -> np.ndarray:
        """Lab positions of the targets at time t."""
        return self.points if self.frame is None else self.frame.to_lab(self.points, t)

    def attrs(self) -> dict:
        out = {"frame": self.frame_name}
        if self.frame is not None:
            for key, value in asdict(self.frame).items():
                out[f"frame_{key}"] = np.asarray(value, dtype=float)
        return out


def _quantity(flow: InstantFlow, x: np.ndarray, quantity: str, precision: str) -> np.ndarray:
    if quantity == "velocity":
        return flow.velocity(x, precision=precision)
    g = flow.gradient(x, precision=precision)
    return np.stack(
        [g[:, 2, 1] - g[:, 1, 2], g[:, 0, 2] - g[:, 2, 0], g[:, 1, 0] - g[:, 0, 1]], axis=1
    )


def iter_frames(
    ds: xr.Dataset,
    targets: Targets,
    indices,
    quantities=("velocity",),
    precision: str = "double",
) -> Iterator[tuple[float, dict[str, np.ndarray]]]:
    """Yield (time, {quantity: (M, 3) array}) for each saved index, one instant at a time.

    Components are lab components in the lab frame and along the frame's axes
    in the co-moving frame.
    """
    for q in quantities:
        if q not in QUANTITIES:
            raise ValueError(f"quantity must be one of {tuple(QUANTITIES)}, got {q!r}")
    checks.precision(precision)
    for k in indices:
        inst = instant(ds, int(k))
        flow = InstantFlow(inst)
        x = targets.at(inst.time)
        out = {}
        for q in quantities:
            values = _quantity(flow, x, q, precision)
            out[q] = values if targets.frame is None else targets.frame.components(values)
        yield inst.time, out


def _field(ds, where, time, quantity, frame, precision, progress) -> xr.DataArray:
    ds = open_run(ds)
    targets = Targets(ds, where, frame)
    idx = select_times(ds, time)
    data = np.empty((idx.size, *targets.shape, 3))
    times = np.empty(idx.size)
    frames = iter_frames(ds, targets, idx, (quantity,), precision)
    if progress:
        from tqdm.auto import tqdm

        frames = tqdm(frames, total=idx.size, desc=quantity, unit="frame")
    for n, (t, values) in enumerate(frames):
        times[n] = t
        data[n] = values[quantity].reshape(*targets.shape, 3)
    da = xr.DataArray(
        data,
        dims=("time", *targets.dims, "component"),
        coords={"time": ("time", times, TIME_ATTRS), "component": COMPONENTS,
                **targets.coords},
        name=quantity,
        attrs={**quantity_attrs(*QUANTITIES[quantity]), "precision": precision,
               **targets.attrs()},
    )
    scalar = time is not None and not isinstance(time, slice) and np.ndim(time) == 0
    return da.isel(time=0) if scalar else da


def velocity(ds, where, time=None, *, frame=None, precision: str = "double",
             progress: bool = False) -> xr.DataArray:
    """Fluid velocity u (docs/model.md §11.1) of a run at ``where`` and saved ``time``.

    u(x) = xi_perp / Sp^4 [int G(x - x_f) f_f ds + int G(x - x_h) f_h dS], the single
    layers of the stored tractions (paper Eq. (39)), with the near-field corrections of
    flowviz.sources.

    Parameters
    ----------
    ds : str, path-like or xarray.Dataset
        A run file, or a Dataset following the contract (docs/dataset.md).
    where : xarray.Dataset or (M, 3) float array
        A grid of :func:`flowviz.plane_grid` (its frame is used), or M points.
    time : None, float, sequence of floats or slice, optional
        None (all saved times, default), a time (the nearest saved one; the time
        dimension is dropped), a sequence of times, or a slice of times.
    frame : {"lab", "body"} or flowviz.grids.ComovingFrame, optional
        For points: "lab" (default) or "body" (co-moving); a ComovingFrame fixes
        the co-moving frame.
    precision : {"double", "single"}, optional
        The kernels' arithmetic.
    progress : bool, optional
        Show a tqdm progress bar over instants.

    Returns
    -------
    xarray.DataArray
        (T, n2, n1, 3) over (time, <grid dims>, component) for a grid, (T, M, 3) over
        (time, point, component) for points, without time for one time; units
        L/tau0, NaN inside the head.

    Examples
    --------
    The flow of a short run, on a 9 x 9 grid around the cell at its last instant:

    >>> import sperm, flowviz
    >>> ds = sperm.simulate(sperm.Params(Sp=5, mu_a=8000, Nf=21, Nh=80, save_every=10),
    ...                     t_end=0.05, progress=False)
    >>> grid = flowviz.plane_grid((-0.5, 1.5, -0.5, 0.5), 9)
    >>> u = flowviz.velocity(ds, grid, time=0.05)
    >>> u.dims, u.shape
    (('y', 'x', 'component'), (9, 9, 3))
    >>> float(abs(u.sel(component="z")).max()) < 1e-12  # a planar beat: flow in its plane
    True
    """
    return _field(ds, where, time, "velocity", frame, precision, progress)


def vorticity(ds, where, time=None, *, frame=None, precision: str = "double",
              progress: bool = False) -> xr.DataArray:
    """Vorticity omega = curl u of a run's flow, from the analytic Stokeslet gradient.

    Parameters
    ----------
    ds : str, path-like or xarray.Dataset
    where : xarray.Dataset or (M, 3) float array
    time : None, float, sequence of floats or slice, optional
    frame : {"lab", "body"} or flowviz.grids.ComovingFrame, optional
    precision : {"double", "single"}, optional
    progress : bool, optional
        As for :func:`velocity`.

    Returns
    -------
    xarray.DataArray
        The layout of :func:`velocity`, units 1/tau0. In the plane of a planar beat
        only the z component is non-zero.
    """
    return _field(ds, where, time, "vorticity", frame, precision, progress)


def robust_limit(values, percentile: float = ROBUST_PERCENTILE) -> float:
    """The ``percentile``-th percentile of |values| over the finite entries (> 0).

    Colour limits of fields that are singular at the flagellum (vorticity,
    speed close to the centreline) saturate there instead of washing out the
    rest of the map.

    Parameters
    ----------
    values : float array, any shape
        The field's values (NaN and inf are left out).
    percentile : float, optional
        In (0, 100]; 100 gives the maximum.

    Returns
    -------
    float
        The limit, > 0; 1 for a field that is zero or NaN everywhere.
    """
    if not (0 < percentile <= 100):
        raise ValueError(f"percentile must be in (0, 100], got {percentile!r}")
    v = np.abs(np.asarray(values, dtype=float))
    v = v[np.isfinite(v)]
    if v.size == 0:
        return 1.0
    limit = float(np.percentile(v, percentile))
    return limit if limit > 0 else 1.0
