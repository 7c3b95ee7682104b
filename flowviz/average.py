"""Beat averages of a run's flow over whole periods after transients (docs/model.md §11.4).

The average of a field q (velocity or vorticity) over the window [t_s, t_e]
of ``flowviz.grids.beat_window`` (n whole periods T ending at the last saved
time, T from flowviz.runfile.periodic, the package's one period detection),

    <q>(x) = 1/(t_e - t_s) int_{t_s}^{t_e} q(x, t) dt,

is integrated exactly for q linear in t between saved instants
(``flowviz.grids.window_weights``: the trapezoidal rule with the window's ends
cut between samples), second order in the saving interval. In the lab frame x
is fixed; in the co-moving frame (frame="body") x moves with the frame
defined over the same window (flowviz.grids.comoving_frame). A point that the
head covers at any instant of the window is NaN.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np
import xarray as xr

from flowviz.fields import COMPONENTS, QUANTITIES, Targets, iter_frames
from flowviz.grids import BeatWindow, beat_window, comoving_frame, window_weights
from flowviz.runfile.contract import quantity as quantity_attrs
from flowviz.runfile.reader import FLOW_VARIABLES, PERIOD_VARIABLES, open_run

__all__ = ["time_average"]


def _frame_for(ds, where, frame, window: BeatWindow):
    """The frame argument of Targets: the co-moving frame of ``window`` where one is needed."""
    name = where.attrs.get("frame") if isinstance(where, xr.Dataset) else (frame or "lab")
    if name == "body" and not hasattr(frame, "to_lab"):
        return comoving_frame(ds, window)
    return frame


def time_average(
    ds,
    where,
    *,
    quantity: str = "velocity",
    frame=None,
    period: float | None = None,
    n_periods: int | None = None,
    transient: float | None = None,
    precision: str = "double",
    progress: bool = False,
) -> xr.DataArray:
    """Beat average of the velocity (or vorticity) of a run at ``where`` (module docstring).

    Parameters
    ----------
    ds : str, path-like or xarray.Dataset
        A run file or a contract Dataset.
    where : xarray.Dataset or (M, 3) float array
        A grid of flowviz.plane_grid (its frame is used) or M points.
    quantity : {"velocity", "vorticity"}, optional
    frame : {"lab", "body"}, optional
        For points: "lab" (default) or "body".
    period, n_periods, transient : optional
        Passed to flowviz.grids.beat_window (default: the detected period, every
        whole period after the automatic transient).
    precision : {"double", "single"}, optional
    progress : bool, optional
        tqdm progress bar over the instants of the window.

    Returns
    -------
    xarray.DataArray
        (n2, n1, 3) over (<grid dims>, component) or (M, 3) over (point, component),
        with attributes t_start, t_end, period, n_periods and frames (instants
        averaged).
    """
    if quantity not in QUANTITIES:
        raise ValueError(f"quantity must be one of {tuple(QUANTITIES)}, got {quantity!r}")
    need = FLOW_VARIABLES + (PERIOD_VARIABLES if period is None else ())
    ds = open_run(ds, need=need)
    window = beat_window(ds, period=period, n_periods=n_periods, transient=transient)
    targets = Targets(ds, where, _frame_for(ds, where, frame, window))
    t = np.asarray(ds["time"].values, dtype=float)
    weights = window_weights(t, window.t_start, window.t_end) / (window.t_end - window.t_start)
    idx = np.nonzero(weights > 0)[0]
    frames = iter_frames(ds, targets, idx, (quantity,), precision)
    if progress:
        from tqdm.auto import tqdm

        frames = tqdm(frames, total=idx.size, desc=f"beat average of {quantity}", unit="frame")
    total = np.zeros((targets.points.shape[0], 3))
    for k, (_, values) in zip(idx, frames, strict=True):
        total += weights[k] * values[quantity]
    long_name, scale = QUANTITIES[quantity]
    return xr.DataArray(
        total.reshape(*targets.shape, 3),
        dims=(*targets.dims, "component"),
        coords={"component": COMPONENTS, **targets.coords},
        name=quantity,
        attrs={
            **quantity_attrs(f"beat average of the {long_name}", scale),
            "precision": precision,
            "frames": int(idx.size),
            **asdict(window),
            **targets.attrs(),
        },
    )
