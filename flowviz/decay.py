"""Far-field decay of a run's flow along rays from the flagellum tip (docs/model.md §11.5).

The paper's figure of the time-averaged flow shows |u| against the distance r
from the flagellum tip along the axial and the transverse direction: ~ 1/r^2
for a free swimmer (force dipole), ~ 1/r for a tethered filament (net force).
Here the rays start at the tip x(s=1) and point along

- axial: -e_x of the co-moving frame (flowviz.grids.comoving_frame), i.e. from
  the tip away from the cell, opposite to the mean swimming direction (for a
  cell that does not swim, along the mean direction from base to tip);
- transverse: +e_y of that frame (in the plane of the beat).

By default |u| is that of the beat average in the co-moving frame
(flowviz.average.time_average), the tip being its mean position in that frame;
for an instant (``time=``) it is the instantaneous field in the lab frame with
the tip at that instant. The exponent p of |u| ~ C r^p is the least-squares
slope of log|u| against log r at n_r points spaced geometrically over
[r_min, r_max] (the far field, in units of the flagellum length L), with its
standard error from the residuals.

The far field's amplitude is checked against the tractions' force dipole
(flowviz.multipoles, the article's Eq. 40): along each ray, ``amplitude`` is
the median of r^2 |u| over the fitted points and ``predicted_amplitude`` the
same median for the point-force-dipole field (xi_perp/Sp^4) [3 x (x.D^S.x)/r^5
+ 2 D^A.x/r^3] (flowviz.moments.dipole_velocity) of the beat-mean dipole
(body frame) at x measured from the beat-mean centre of volume in the
co-moving frame, or, for an instant, of that instant's dipole at x - x_c(t)
(lab frame); r stays the distance from the tip. A force-free swimmer's ratio
tends to 1 as r grows (the quadrupole's relative part falls as L / r); a net
force (a tethered filament) makes it grow like r. Runs without the attribute
``epsilon`` (the flagellum radius of the centre of volume; not a required
attribute of the contract) get no prediction (None).
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from flowviz.average import time_average
from flowviz.fields import velocity
from flowviz.grids import beat_window, comoving_frame, window_weights
from flowviz.moments import dipole_velocity, lab_moments, multipoles
from flowviz.runfile import checks
from flowviz.runfile.contract import quantity, rotation_z
from flowviz.runfile.reader import FLOW_VARIABLES, PERIOD_VARIABLES, open_run

__all__ = ["DIRECTIONS", "decay_fit", "decay_profile", "fit_power_law", "predicted_speed",
           "ray_amplitudes"]

DIRECTIONS = ("axial", "transverse")
#: the default far-field range of the fits, units of L (finite-size terms bend the
#: slope of a real swimmer closer in: -1.98 over [20, 500] for a dipole of cell size)
FAR_FIELD = (50.0, 1000.0)


def fit_power_law(r: np.ndarray, magnitude: np.ndarray) -> dict[str, float]:
    """Least-squares fit log|u| = log C + p log r: exponent p, its stderr, C, r range.

    Parameters
    ----------
    r : (n,) float array
        Distances, > 0, n >= 3.
    magnitude : (n,) float array
        |u| at them, > 0 and finite.

    Returns
    -------
    dict
        exponent, stderr, prefactor, r_min, r_max, n_points and rms_residual
        (root-mean-square residual of log|u|, a fit quality).
    """
    r = np.asarray(r, dtype=float)
    m = np.asarray(magnitude, dtype=float)
    if r.ndim != 1 or r.shape != m.shape or r.size < 3:
        raise ValueError(f"r and magnitude must be 1-D of the same length >= 3, got {r.shape}")
    if not (np.all(r > 0) and np.all(m > 0) and np.all(np.isfinite(m))):
        raise ValueError("r and |u| must be positive and finite along the whole ray")
    lx, ly = np.log(r), np.log(m)
    xm = lx - lx.mean()
    slope = float(xm @ (ly - ly.mean()) / (xm @ xm))
    intercept = float(ly.mean() - slope * lx.mean())
    res = ly - (intercept + slope * lx)
    dof = r.size - 2
    stderr = math.sqrt(float(res @ res) / dof / float(xm @ xm))
    return {
        "exponent": slope,
        "stderr": stderr,
        "prefactor": math.exp(intercept),
        "r_min": float(r.min()),
        "r_max": float(r.max()),
        "n_points": int(r.size),
        "rms_residual": math.sqrt(float(res @ res) / r.size),
    }


def _check_range(r_min: float, r_max: float, n_r: int) -> np.ndarray:
    if not (math.isfinite(r_min) and math.isfinite(r_max) and 0 < r_min < r_max):
        raise ValueError(
            f"need 0 < r_min < r_max (units of L), got r_min={r_min!r}, r_max={r_max!r}"
        )
    n_r = checks.integer("n_r", n_r, 3)
    return np.geomspace(r_min, r_max, n_r)


def decay_profile(
    ds,
    r_min: float = FAR_FIELD[0],
    r_max: float = FAR_FIELD[1],
    n_r: int = 40,
    *,
    time: float | None = None,
    period: float | None = None,
    n_periods: int | None = None,
    transient: float | None = None,
) -> xr.DataArray:
    """|u| along the axial and transverse rays from the tip (module docstring).

    Parameters
    ----------
    ds, r_min, r_max, n_r, time, period, n_periods, transient
        As for :func:`decay_fit`.

    Returns
    -------
    xarray.DataArray
        (2, n_r) over (direction, r), with the ray origin and directions (lab frame
        for an instant, co-moving frame for the beat average) as attributes, and,
        for a run with the attribute epsilon, the coordinate ``predicted_speed``
        (direction, r): |u| of the tractions' point force dipole.
    """
    r = _check_range(r_min, r_max, n_r)
    need = FLOW_VARIABLES + (PERIOD_VARIABLES if time is None and period is None else ())
    ds = open_run(ds, need=need)
    t = np.asarray(ds["time"].values, dtype=float)
    tip = np.asarray(ds["x"].isel(s=-1).values, dtype=float)
    if time is None:
        window = beat_window(ds, period=period, n_periods=n_periods, transient=transient)
        frame = comoving_frame(ds, window)
        w = window_weights(t, window.t_start, window.t_end)
        w /= w.sum()
        origin = sum(w[k] * frame.to_frame(tip[k : k + 1], t[k])[0] for k in np.nonzero(w)[0])
        axes = np.eye(3)
    else:
        frame = comoving_frame(ds)
        k = int(np.abs(t - float(time)).argmin())
        origin = tip[k]
        axes = rotation_z(frame.angle).T
    directions = np.stack([-axes[0], axes[1]])
    points = (origin[None, None, :] + r[None, :, None] * directions[:, None, :]).reshape(-1, 3)
    if time is None:
        u = time_average(ds, points, frame=frame, period=window.period,
                         n_periods=window.n_periods, transient=None).values
    else:
        u = velocity(ds, points, time=float(time)).values
    mag = np.linalg.norm(u, axis=-1).reshape(2, r.size)
    coords = {"direction": list(DIRECTIONS),
              "r": ("r", r, quantity("distance from the flagellum tip", "L"))}
    if "epsilon" in ds.attrs:
        when = window if time is None else k
        pred = predicted_speed(ds, points, when, frame).reshape(2, r.size)
        coords["predicted_speed"] = (("direction", "r"), pred, quantity(
            "|u| of the point force dipole of the tractions (flowviz.multipoles)", "L tau0-1"))
    return xr.DataArray(
        mag,
        dims=("direction", "r"),
        coords=coords,
        name="speed",
        attrs={
            **quantity("magnitude of the fluid velocity along rays from the flagellum tip",
                       "L tau0-1"),
            "origin": origin,
            "axial_direction": directions[0],
            "transverse_direction": directions[1],
            "average": "beat average" if time is None else f"instant t = {t[k]!r}",
        },
    )


def predicted_speed(ds: xr.Dataset, points: np.ndarray, when, frame) -> np.ndarray:
    """|u| of the point force dipole of the tractions at ``points`` (module docstring).

    Parameters
    ----------
    ds : run Dataset (checked by flowviz.runfile.reader.open_run, with the attribute epsilon)
    points : (M, 3) targets: co-moving frame coordinates for a beat average, lab
        positions for an instant
    when : a flowviz.grids.BeatWindow (the beat-mean dipole in the co-moving
        ``frame`` of that window) or a saved-instant index (that instant's dipole)
    frame : the flowviz.grids.ComovingFrame of the window (unused for an instant)

    Returns
    -------
    (M,) speeds in L / tau0.
    """
    prefactor = float(ds.attrs["xi_perp"]) / float(ds.attrs["Sp"]) ** 4
    if isinstance(when, int | np.integer):
        m = lab_moments(ds, [int(when)])
        return np.linalg.norm(dipole_velocity(m["D"][0], points - m["x_c"][0], prefactor), axis=1)
    m = multipoles(ds, period=when.period, n_periods=when.n_periods)
    t, w, xc = m["time"].values, m["beat_weight"].values, m["x_c"].values
    centre = sum(w[k] * frame.to_frame(xc[k : k + 1], t[k])[0] for k in np.nonzero(w)[0])
    return np.linalg.norm(dipole_velocity(m["D_body_mean"].values, points - centre, prefactor),
                          axis=1)


def ray_amplitudes(profile: xr.DataArray, direction: str, far: np.ndarray) -> dict:
    """amplitude (median r^2 |u| over the points ``far`` (bool (n_r,)) of a decay_profile's
    ray ``direction``), predicted_amplitude (the same for its predicted_speed, or None)
    and amplitude_ratio (their ratio, or None)."""
    r = profile["r"].values[far]
    amplitude = float(np.median(r**2 * profile.sel(direction=direction).values[far]))
    if "predicted_speed" not in profile.coords:
        return {"amplitude": amplitude, "predicted_amplitude": None, "amplitude_ratio": None}
    pred = float(np.median(r**2 * profile["predicted_speed"].sel(direction=direction).values[far]))
    return {"amplitude": amplitude, "predicted_amplitude": pred,
            "amplitude_ratio": amplitude / pred}


def decay_fit(
    ds,
    r_min: float = FAR_FIELD[0],
    r_max: float = FAR_FIELD[1],
    n_r: int = 40,
    *,
    time: float | None = None,
    period: float | None = None,
    n_periods: int | None = None,
    transient: float | None = None,
) -> dict[str, dict[str, float]]:
    """Far-field decay exponents of |u| along the axial and transverse rays.

    Parameters
    ----------
    ds : str, path-like or xarray.Dataset
        A run file or a contract Dataset.
    r_min, r_max : float, optional
        The far-field range of the fit, distances from the tip in units of L.
    n_r : int, optional
        Points along each ray (geometric spacing), >= 3.
    time : float or None, optional
        None (the beat average, default) or a saved time (that instant).
    period, n_periods, transient : optional
        The beat window (flowviz.grids.beat_window).

    Returns
    -------
    dict
        {"axial": fit, "transverse": fit}, each fit a dict of :func:`fit_power_law`
        (exponent, stderr, prefactor, r_min, r_max, n_points, rms_residual) and
        amplitude (median of r^2 |u| over the fitted points, L^3 / tau0),
        predicted_amplitude (the same for the tractions' point force dipole, module
        docstring; None for a run without the attribute epsilon) and
        amplitude_ratio (amplitude / predicted_amplitude, or None).
    """
    profile = decay_profile(ds, r_min, r_max, n_r, time=time, period=period,
                            n_periods=n_periods, transient=transient)
    r = profile["r"].values
    every = np.ones(r.size, dtype=bool)
    return {d: fit_power_law(r, profile.sel(direction=d).values)
            | ray_amplitudes(profile, d, every) for d in DIRECTIONS}
