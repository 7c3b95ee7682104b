"""Flow pictures of a run with matplotlib (docs/model.md §13.1).

The paper's flow figures (section "Flow fields"), each a function returning a
matplotlib Figure:

- ``plot_instantaneous``: streamlines of the instantaneous velocity in the
  plane of the beat over a map of its magnitude |u| (Fig. velinst a);
- ``plot_vorticity``: the out-of-plane vorticity omega_z with a diverging colour
  map symmetric about zero (Fig. velinst b);
- ``plot_mean``: streamlines of the beat-averaged velocity (flowviz.time_average)
  over |<u>| normalised by its maximum (Fig. velav a);
- ``plot_decay``: |<u>| along the axial and transverse rays from the flagellum
  tip, log-log, with r^-1 and r^-2 guides and the fitted exponents
  (flowviz.decay_fit, Fig. velav b), and the far field of the tractions' point
  force dipole (flowviz.multipoles) where the run has one;
- ``plot_multipoles``: the stresslet D^S and the quadrupole parts K^S and K^A
  (flowviz.multipoles, the published article's Fig. 10) over the last beats,
  body frame, with their beat means;

and ``plot_flow(ds, kind=...)`` choosing one of them by name. The swimmer
(flagellum centreline and the outline of the head, from flowviz.sources.instant)
is drawn on top of every map; maps are Gouraud-shaded and masked by the head's
outline, not by grid cells (flowviz.map_geometry). Lengths are in units of
L, velocities in L/tau0 and vorticity in 1/tau0 (docs/model.md §1).

matplotlib is imported inside the functions, so that importing this module
(e.g. for ``KINDS``) costs nothing.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from flowviz.decay import FAR_FIELD
from flowviz.fields import ROBUST_PERCENTILE, robust_limit
from flowviz.grids import (
    PLANES,
    comoving_frame,
    plane_grid,
    snapshot_extent,
    swept_extent,
    swimmer_geometry,
)
from flowviz.map_geometry import (
    band_points,
    draw_region,
    draw_swimmer,
    fill_hidden,
    head_rings,
    shown_points,
)
from flowviz.runfile import checks
from flowviz.runfile.reader import FLOW_VARIABLES, PERIOD_VARIABLES, open_run

__all__ = [
    "KINDS",
    "plot_decay",
    "plot_flow",
    "plot_instantaneous",
    "plot_mean",
    "plot_multipoles",
    "plot_vorticity",
]

#: the kinds of ``plot_flow`` (and of ``flowviz plot --kind``)
KINDS = ("instantaneous", "vorticity", "mean", "decay", "multipoles")
_AXIS = "xyz"
#: default grid points per axis of the flow maps
MAP_RESOLUTION = 120


# -- maps --------------------------------------------------------------------------


def _grid_axes(field: xr.DataArray, plane: str):
    a, b, _ = PLANES[plane]
    first, second = field[_AXIS[a]].values, field[_AXIS[b]].values
    return a, b, first, second


def _map_size(first, second) -> tuple[float, float]:
    """Figure size (inches) of a map of the box first x second with its colour bar."""
    aspect = (second[-1] - second[0]) / (first[-1] - first[0])
    # 7 in wide: about 5.4 in for the axes, the rest for the colour bar; 0.9 in of titles
    return 7.0, float(np.clip(5.4 * aspect + 0.9, 2.8, 8.0))


def _new_axes(ax, figsize=(6.4, 4.8)):
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=figsize, layout="constrained")
    else:
        fig = ax.figure
    return fig, ax


def _finish_map(ax, plane: str, frame_name: str, first, second, title: str) -> None:
    """Axis labels in units of L, equal aspect, limits of the grid and the title of a map."""
    a, b, _ = PLANES[plane]
    suffix = " (co-moving frame)" if frame_name == "body" else ""
    ax.set_xlabel(f"{_AXIS[a]} / L{suffix}")
    ax.set_ylabel(f"{_AXIS[b]} / L")
    ax.set_aspect("equal")
    ax.set_xlim(first[0], first[-1])
    ax.set_ylim(second[0], second[-1])
    ax.set_title(title)


def _streamlines(ax, first, second, ua, ub, density: float) -> None:
    """Streamlines of the in-plane field (ua, ub) (NaN inside the head: no flow drawn)."""
    inside = ~(np.isfinite(ua) & np.isfinite(ub))
    ua = np.ma.array(np.where(inside, 0.0, ua), mask=inside)
    ub = np.ma.array(np.where(inside, 0.0, ub), mask=inside)
    ax.streamplot(first, second, ua, ub, density=density, color="w", linewidth=0.6,
                  arrowsize=0.7, broken_streamlines=True, zorder=3)


def _shade(ax, first, second, values, shown, band=None, band_values=None, **style):
    """Gouraud-shaded map of ``values`` on the grid (first, second) and of ``band_values``
    at the ``band`` points (band_points): the colour is interpolated linearly over the
    Delaunay triangles of all the points (matplotlib tripcolor). Hidden grid points are
    filled by ``fill_hidden``, hidden band points by bilinear interpolation of that
    filled grid (both drawn over by the head or its region)."""
    from matplotlib.tri import Triangulation
    from scipy.interpolate import RegularGridInterpolator

    filled = fill_hidden(values, shown)
    g1, g2 = np.meshgrid(first, second)
    x, y, c = g1.ravel(), g2.ravel(), filled.ravel()
    if band is not None and band.shape[0]:
        extra = np.asarray(band_values, dtype=float)
        hidden = ~(shown_band := np.isfinite(extra))
        if hidden.any():
            smooth = RegularGridInterpolator((second, first), filled)
            extra = np.where(shown_band, extra, smooth(band[:, ::-1]))
        x, y = np.concatenate([x, band[:, 0]]), np.concatenate([y, band[:, 1]])
        c = np.concatenate([c, extra])
    return ax.tripcolor(Triangulation(x, y), c, shading="gouraud", zorder=1, **style)


def _snapshot_field(ds, quantity, time, grid, frame, plane, resolution):
    """(field over (y, x, component), the field at the band_points of the flagellum
    ((M, 2) points, (M, 3) values), saved index, ComovingFrame or None, plane) of one
    instant."""
    from flowviz.fields import select_times, velocity, vorticity

    if time is not None and np.ndim(time) != 0:
        raise ValueError(f"time must be one number (a saved time), got {time!r}")
    index = int(select_times(ds, time)[-1]) if time is not None else ds.sizes["time"] - 1
    frame_name = frame if grid is None else grid.attrs.get("frame", "lab")
    checks.frame(frame_name)
    comoving = comoving_frame(ds) if frame_name == "body" else None
    if grid is None:
        extent = snapshot_extent(ds, index, comoving, plane)
        grid = plane_grid(extent, resolution, plane=plane, frame=frame_name)
    plane = grid.attrs["plane"]
    compute = velocity if quantity == "velocity" else vorticity
    t = float(ds["time"].values[index])
    field = compute(ds, grid, time=t, frame=comoving)
    a, b, c = PLANES[plane]
    x, _, _ = swimmer_geometry(ds, index, comoving)
    band = band_points(grid[_AXIS[a]].values, grid[_AXIS[b]].values, x[:, [a, b]])
    points = np.full((band.shape[0], 3), float(grid[_AXIS[c]]))
    points[:, a], points[:, b] = band[:, 0], band[:, 1]
    values = compute(ds, points, time=t, frame=comoving or "lab").values
    return field, (band, values), index, comoving, plane


def plot_instantaneous(ds, time: float | None = None, *, grid: xr.Dataset | None = None,
                       frame: str = "lab", plane: str = "xy", resolution=MAP_RESOLUTION,
                       density: float = 1.4, cmap: str = "viridis", ax=None):
    """Streamlines of the instantaneous velocity over |u| at saved ``time`` (Fig. velinst a).

    Parameters
    ----------
    ds : run file path or contract Dataset
    time : a saved time (the nearest one is used; default the last)
    grid : a flowviz.plane_grid (default: the box around the cell at that time
        plus SNAPSHOT_MARGIN, ``resolution`` points per axis, in ``frame``)
    frame : "lab" or "body" (co-moving), for the default grid
    density : streamline density (matplotlib streamplot)
    ax : matplotlib Axes to draw into (default: a new Figure)

    The colour bar is |u| in L/tau0, saturating at the ROBUST_PERCENTILE-th
    percentile of the grid points shown (|u| peaks on the flagellum). The map is
    Gouraud-shaded over the grid and the band_points near the flagellum (``_shade``);
    the head is drawn over it by its outline (``head_points``), not by grid cells.
    """
    ds = open_run(ds)
    field, (band, band_u), index, fr, plane = _snapshot_field(ds, "velocity", time, grid,
                                                              frame, plane, resolution)
    a, b, first, second = _grid_axes(field, plane)
    u = field.values
    speed = np.linalg.norm(u, axis=-1)
    shown = shown_points(first, second, head_rings(ds, [index], fr, plane))
    fig, ax = _new_axes(ax, _map_size(first, second))
    mesh = _shade(ax, first, second, speed, shown, band, np.linalg.norm(band_u, axis=-1),
                  cmap=cmap, vmin=0.0, vmax=robust_limit(speed[shown]))
    _streamlines(ax, first, second, u[..., a], u[..., b], density)
    draw_swimmer(ax, ds, index, fr, plane)
    fig.colorbar(mesh, ax=ax, label=r"$|\mathbf{u}|$ / (L/$\tau_0$)", extend="max")
    _finish_map(ax, plane, "body" if fr is not None else "lab", first, second,
                f"instantaneous flow, t = {field['time'].item():.3f} $\\tau_0$")
    return fig


def plot_vorticity(ds, time: float | None = None, *, grid: xr.Dataset | None = None,
                   frame: str = "lab", plane: str = "xy", resolution=MAP_RESOLUTION,
                   cmap: str = "RdBu_r", percentile: float = ROBUST_PERCENTILE, ax=None):
    """The out-of-plane vorticity at saved ``time`` (Fig. velinst b).

    omega along the plane's normal (omega_z in the plane of the beat) from the
    analytic Stokeslet gradient (flowviz.vorticity), on a diverging colour map
    with limits -m..m symmetric about zero, m = ``robust_limit(omega, percentile)``.
    Other arguments as ``plot_instantaneous``.
    """
    ds = open_run(ds)
    field, (band, band_omega), index, fr, plane = _snapshot_field(
        ds, "vorticity", time, grid, frame, plane, resolution)
    a, b, first, second = _grid_axes(field, plane)
    normal = 3 - a - b
    omega = field.values[..., normal]
    shown = shown_points(first, second, head_rings(ds, [index], fr, plane))
    m = robust_limit(omega[shown], percentile)
    fig, ax = _new_axes(ax, _map_size(first, second))
    mesh = _shade(ax, first, second, omega, shown, band, band_omega[:, normal], cmap=cmap,
                  vmin=-m, vmax=m)
    draw_swimmer(ax, ds, index, fr, plane)
    fig.colorbar(mesh, ax=ax, label=rf"$\omega_{_AXIS[normal]}$ / (1/$\tau_0$)", extend="both")
    _finish_map(ax, plane, "body" if fr is not None else "lab", first, second,
                f"vorticity, t = {field['time'].item():.3f} $\\tau_0$")
    return fig


def _window_indices(ds: xr.Dataset, t_start: float, t_end: float, count: int) -> np.ndarray:
    """Up to ``count`` saved indices evenly spread over [t_start, t_end]."""
    t = np.asarray(ds["time"].values, dtype=float)
    idx = np.nonzero((t >= t_start - 1e-12) & (t <= t_end + 1e-12))[0]
    if idx.size > count:
        idx = idx[np.linspace(0, idx.size - 1, count).round().astype(int)]
    return idx


def plot_mean(ds, *, grid: xr.Dataset | None = None, average: xr.DataArray | None = None,
              profile: xr.DataArray | None = None, plane: str = "xy",
              resolution=MAP_RESOLUTION, density: float = 1.4, cmap: str = "viridis",
              period: float | None = None, n_periods: int | None = None,
              transient: float | None = None, progress: bool = False, ax=None):
    """Streamlines of the beat-averaged velocity over |<u>| / max |<u>| (Fig. velav a).

    Parameters
    ----------
    ds : run file path or contract Dataset
    grid : a flowviz.plane_grid (default: co-moving frame, the box holding the
        cell over the beat window plus SNAPSHOT_MARGIN, ``resolution`` points)
    average : the beat average on that grid if already computed
        (flowviz.time_average(ds, grid)); computed here otherwise
    profile : a flowviz.decay.decay_profile of the same run; its rays are drawn
        dotted (the lines of Fig. velav b)
    period, n_periods, transient : the beat window (flowviz.grids.beat_window)
    progress : a tqdm progress bar over the averaged instants

    The cell is drawn at the last instant of the window, with faint centrelines
    at instants spread over one beat. The region the head sweeps over the averaged
    instants (the union of its outlines, ``head_rings``; the average is NaN where the
    head passes) is drawn grey over the map; the colour is |<u>| / max |<u>|, the
    maximum over the grid points outside that region (stated in the title), from 0 to 1.
    """
    from flowviz.average import time_average
    from flowviz.grids import beat_window, window_weights

    ds = open_run(ds, need=FLOW_VARIABLES + PERIOD_VARIABLES)
    window = beat_window(ds, period=period, n_periods=n_periods, transient=transient)
    frame_name = "body" if grid is None else grid.attrs.get("frame", "lab")
    comoving = comoving_frame(ds, window) if frame_name == "body" else None
    beat = _window_indices(ds, window.t_end - window.period, window.t_end, 9)
    if grid is None:
        extent = swept_extent(ds, beat, comoving, plane)
        grid = plane_grid(extent, resolution, plane=plane, frame=frame_name)
    plane = grid.attrs["plane"]
    if average is None:
        average = time_average(ds, grid, frame=comoving, period=window.period,
                               n_periods=window.n_periods, transient=None, progress=progress)
    a, b, first, second = _grid_axes(average, plane)
    u = average.values
    speed = np.linalg.norm(u, axis=-1)
    t = np.asarray(ds["time"].values, dtype=float)
    averaged = np.nonzero(window_weights(t, window.t_start, window.t_end) > 0)[0]
    swept = head_rings(ds, averaged, comoving, plane)
    shown = shown_points(first, second, swept) & np.isfinite(speed)
    peak = float(speed[shown].max()) if shown.any() else 1.0
    fig, ax = _new_axes(ax, _map_size(first, second))
    mesh = _shade(ax, first, second, speed / peak, shown, cmap=cmap, vmin=0.0, vmax=1.0)
    _streamlines(ax, first, second, u[..., a], u[..., b], density)
    draw_region(ax, swept)
    for k in beat[:-1]:
        x, _, _ = swimmer_geometry(ds, int(k), comoving)
        ax.plot(x[:, a], x[:, b], color="0.6", lw=0.8, zorder=3.5)
    draw_swimmer(ax, ds, int(beat[-1]), comoving, plane)
    if profile is not None:
        origin = np.asarray(profile.attrs["origin"], dtype=float)
        reach = max(first[-1] - first[0], second[-1] - second[0])
        for key in ("axial_direction", "transverse_direction"):
            d = np.asarray(profile.attrs[key], dtype=float)
            ax.plot([origin[a], origin[a] + reach * d[a]], [origin[b], origin[b] + reach * d[b]],
                    ls=":", color="w", lw=1.5, zorder=6)
    fig.colorbar(mesh, ax=ax, label=r"$|\langle\mathbf{u}\rangle| / \max|\langle\mathbf{u}\rangle|$"
                 " (dimensionless)")
    _finish_map(ax, plane, frame_name, first, second,
                f"beat-averaged flow over {window.n_periods} beat(s)\n"
                rf"max $|\langle\mathbf{{u}}\rangle|$ = {peak:.3g} L/$\tau_0$ outside the "
                "region the head sweeps (grey)")
    return fig


#: distances (units of L) of the decay profile drawn by plot_decay
DECAY_PROFILE_RANGE = (0.02, 1000.0)
#: the far-field range of the fitted exponents, units of L (flowviz.decay_fit's default)
DECAY_FIT_RANGE = FAR_FIELD


def plot_decay(ds=None, *, profile: xr.DataArray | None = None,
               fit_range: tuple[float, float] = DECAY_FIT_RANGE, n_r: int = 60,
               time: float | None = None, period: float | None = None,
               n_periods: int | None = None, transient: float | None = None, ax=None):
    """|<u>| against the distance r from the flagellum tip, axial and transverse (Fig. velav b).

    Log-log, with guides ~ r^-1 and r^-2 through the far-field data and the
    exponents fitted over ``fit_range`` (flowviz.decay.fit_power_law, the fit of
    flowviz.decay_fit) in the legend. A profile with the coordinate
    ``predicted_speed`` (flowviz.decay.decay_profile of a run with the attribute
    epsilon) also gets the point force dipole of the tractions (thin black dash-dot,
    on top of its ray) from a tenth of the fit range's start outwards, and the ratio of the
    median r^2 |u| of the two over the fit range in the legend.

    Parameters
    ----------
    ds : run file path or contract Dataset (not needed if ``profile`` is given)
    profile : a flowviz.decay.decay_profile (direction, r); default: computed
        over DECAY_PROFILE_RANGE with ``n_r`` points, beat average (or ``time``)
    fit_range : (r_min, r_max) of the fit, within the profile's range
    """
    from flowviz.decay import DIRECTIONS, decay_profile, fit_power_law, ray_amplitudes

    if profile is None:
        if ds is None:
            raise ValueError("plot_decay needs a run (ds) or a decay profile (profile=)")
        profile = decay_profile(ds, *DECAY_PROFILE_RANGE, n_r, time=time, period=period,
                                n_periods=n_periods, transient=transient)
    r = profile["r"].values
    lo, hi = fit_range
    far = (r >= lo * (1 - 1e-9)) & (r <= hi * (1 + 1e-9))
    if far.sum() < 3:
        raise ValueError(
            f"fit_range {fit_range!r} holds fewer than 3 profile points (r in "
            f"[{r.min():.3g}, {r.max():.3g}])"
        )
    fig, ax = _new_axes(ax, figsize=(5.6, 4.4))
    colors = {"axial": "C0", "transverse": "C3"}
    ref = None
    predicted = "predicted_speed" in profile.coords
    outer = r >= lo / 10
    for d in DIRECTIONS:
        mag = profile.sel(direction=d).values
        fit = fit_power_law(r[far], mag[far])
        ax.loglog(r, mag, color=colors[d], lw=1.8,
                  label=f"{d}: exponent {fit['exponent']:.3f} ± {fit['stderr']:.1g}")
        ref = mag[far][0] if ref is None else max(ref, mag[far][0])
        if predicted:
            amp = ray_amplitudes(profile, d, far)
            ax.loglog(r[outer], profile["predicted_speed"].sel(direction=d).values[outer],
                      color="k", ls="-.", lw=1.0, zorder=3,
                      label=f"{d}: point dipole of the tractions "
                            f"(amplitude ratio {amp['amplitude_ratio']:.3f})")
    r0 = r[far][0]
    guide = r[r >= r0 / 30]
    for p, style in ((-1, "--"), (-2, ":")):
        ax.loglog(guide, 3 * ref * (guide / r0) ** p, color="0.3", ls=style, lw=1.0,
                  label=f"$r^{{{p}}}$")
    ax.axvspan(lo, hi, color="0.92", zorder=0, label="fit range")
    ax.set_xlabel("distance from the flagellum tip r / L")
    ax.set_ylabel(r"$|\mathbf{u}|$ / (L/$\tau_0$)")
    ax.set_title(f"far-field decay ({profile.attrs.get('average', 'beat average')})")
    ax.legend(fontsize="small")
    return fig


#: (label, tensor variable, index) of the curves of plot_multipoles, per panel (in-plane
#: components of a planar beat; K^S_ijk = K^S_jik and K^A_ijk = -K^A_jik)
MULTIPOLE_CURVES = (
    ("$D^S$", "D_S_body", ((0, 0), (0, 1), (1, 1))),
    ("$K^S$", "K_S_body", ((0, 0, 0), (0, 0, 1), (0, 1, 0), (0, 1, 1), (1, 1, 0), (1, 1, 1))),
    ("$K^A$", "K_A_body", ((0, 1, 0), (0, 1, 1))),
)


def plot_multipoles(ds=None, *, multipoles: xr.Dataset | None = None, n_beats: float = 2.0,
                    period: float | None = None, n_periods: int | None = None,
                    transient: float | None = None):
    """The stresslet D^S and the quadrupole parts K^S, K^A over the last beats (Fig. 10).

    Three panels against t / T over the last ``n_beats`` periods of the run, body
    frame (x along the mean swimming direction), in-plane components
    (MULTIPOLE_CURVES), each with its beat mean (flowviz.multipoles) as a dashed line
    of the same colour; D^S_11 > 0 is a pusher.

    Parameters
    ----------
    ds : run file path or contract Dataset (not needed if ``multipoles`` is given)
    multipoles : a flowviz.moments.multipoles Dataset; default: computed from ds
    n_beats : periods shown (> 0; at most the saved run)
    period, n_periods, transient : the beat window of the means (flowviz.grids.beat_window)
    """
    from flowviz.moments import multipoles as compute

    if multipoles is None:
        if ds is None:
            raise ValueError("plot_multipoles needs a run (ds) or multipoles (multipoles=)")
        multipoles = compute(ds, period=period, n_periods=n_periods, transient=transient)
    m = multipoles
    T = float(m.attrs["period"])
    t = m["time"].values
    if not (math.isfinite(n_beats) and 0 < n_beats <= (t[-1] - t[0]) / T):
        raise ValueError(f"n_beats must be in (0, {(t[-1] - t[0]) / T:.3g}] (periods of "
                         f"{T:.4g} in the run), got {n_beats!r}")
    shown = t >= t[-1] - n_beats * T
    phase = (t[shown] - t[-1]) / T + n_beats
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(6.4, 8.0), sharex=True, layout="constrained")
    for ax, (name, var, indices) in zip(axes, MULTIPOLE_CURVES, strict=True):
        series, mean = m[var].values, m[f"{var}_mean"].values
        for n, index in enumerate(indices):
            color = f"C{n}"
            label = f"{name}$_{{{''.join(str(i + 1) for i in index)}}}$"
            ax.plot(phase, series[(shown, *index)], color=color, lw=1.5, label=label)
            ax.axhline(mean[index], color=color, ls="--", lw=0.9)
        ax.axhline(0.0, color="0.6", lw=0.6, zorder=0)
        ax.set_ylabel(name)
        ax.legend(fontsize="small", ncol=3)
    axes[-1].set_xlabel(f"t / T (T = {T:.4g} $\\tau_0$; the last {n_beats:g} beats)")
    pusher = 100 * float(m.attrs["pusher_fraction"])
    d11 = float(m["D_S_body_mean"].values[0, 0])
    axes[0].set_title(f"force multipoles, body frame (dashed: beat means)\nmean $D^S_{{11}}$ = "
                      f"{d11:.3g} ({'pusher' if d11 > 0 else 'puller'}), "
                      f"$D^S_{{11}} > 0$ {pusher:.0f} % of the beat", fontsize="medium")
    return fig


def plot_flow(ds, kind: str = "instantaneous", **options):
    """The figure of ``kind`` for run ``ds``.

    Parameters
    ----------
    ds : str, path-like or xarray.Dataset
        A run file or a contract Dataset.
    kind : str, optional
        One of KINDS: "instantaneous", "vorticity", "mean", "decay", "multipoles".
    **options
        The keywords of its function: plot_instantaneous, plot_vorticity,
        plot_mean, plot_decay or plot_multipoles.

    Returns
    -------
    matplotlib.figure.Figure
    """
    functions = {
        "instantaneous": plot_instantaneous,
        "vorticity": plot_vorticity,
        "mean": plot_mean,
        "decay": plot_decay,
        "multipoles": plot_multipoles,
    }
    if kind not in functions:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    return functions[kind](ds, **options)
