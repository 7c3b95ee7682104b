"""Flow figures (flowviz.plot): the drawn maps are the exact Stokeslet flow, the vorticity's
colour limits are symmetric, the decay plot recovers r^-1 and r^-2, the head outline is
the spheroid's ellipse, and the images have the requested size."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import xarray as xr
from runfiles import head_run, pulsating_run, stokeslet_exact, tip_forces_run

from flowviz.cli import main as flowviz_main
from flowviz.fields import robust_limit
from flowviz.grids import grid_points, plane_grid, snapshot_extent
from flowviz.map_geometry import head_outline
from flowviz.plot import (
    plot_decay,
    plot_flow,
    plot_instantaneous,
    plot_mean,
    plot_vorticity,
)
from flowviz.runfile.contract import rotation_z
from flowviz.stokes.mesh import spheroid_mesh
from flowviz.stokes.rules import CURVED_HEAD_RULE

FORCE = np.array([0.3, 1.0, 0.0])
TIP = np.array([1.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def stokeslet_run():
    """A headless straight filament on [0, 1] x {0} with a point force at its tip (Sp = 1,
    xi_perp = 1: u = G F exactly, away from the filament's near field)."""
    return tip_forces_run([FORCE])


@pytest.fixture(scope="module")
def far_grid():
    """Every point farther than 3 panel lengths from the filament."""
    return plane_grid((-0.5, 1.5, 0.25, 1.1), (24, 12))


def _quadmesh(fig):
    """The Gouraud-shaded map of a figure (a matplotlib TriMesh over the grid's points,
    then the band points near the flagellum)."""
    from matplotlib.collections import TriMesh

    return next(c for c in fig.axes[0].collections if isinstance(c, TriMesh))


def test_robust_limit():
    v = np.concatenate([np.arange(1.0, 101.0), [np.nan, -1e6]])
    assert robust_limit(v, 100) == 1e6
    assert robust_limit(np.arange(-100.0, 101.0), 50) == pytest.approx(50.0)
    assert robust_limit(np.full(4, np.nan)) == 1.0
    assert robust_limit(np.zeros(4)) == 1.0
    with pytest.raises(ValueError, match="percentile"):
        robust_limit(v, 0)


def test_instantaneous_map_is_the_exact_speed(stokeslet_run, far_grid, tmp_path):
    import matplotlib.image

    fig = plot_instantaneous(stokeslet_run, grid=far_grid)
    pts, _ = grid_points(far_grid)
    exact = np.linalg.norm(stokeslet_exact(pts, TIP, FORCE), axis=1)
    mesh = _quadmesh(fig)
    np.testing.assert_allclose(np.asarray(mesh.get_array()).ravel(), exact, rtol=1e-10)
    assert mesh.get_clim() == pytest.approx((0.0, robust_limit(exact)))
    assert "L/$\\tau_0$" in fig.axes[1].get_ylabel()  # colour bar with units
    assert fig.axes[0].get_xlabel().startswith("x / L")
    lines = [ln for ln in fig.axes[0].get_lines() if ln.get_xdata().size == 21]
    np.testing.assert_allclose(lines[0].get_xdata(), stokeslet_run["x"].values[0, :, 0])
    # streamlines are drawn
    assert any(type(c).__name__ == "LineCollection" for c in fig.axes[0].collections)
    path = tmp_path / "inst.png"
    fig.savefig(path, dpi=40)
    image = matplotlib.image.imread(path)
    w, h = fig.get_size_inches()
    assert abs(image.shape[0] - h * 40) <= 1  # the requested size, to a pixel
    assert abs(image.shape[1] - w * 40) <= 1
    assert image[..., :3].std() > 0.05  # not blank


def test_vorticity_map_is_exact_and_symmetric(stokeslet_run, far_grid):
    fig = plot_vorticity(stokeslet_run, grid=far_grid, percentile=95.0)
    pts, _ = grid_points(far_grid)
    r = pts - TIP
    d = np.linalg.norm(r, axis=1)
    omega_z = 2 * (FORCE[0] * r[:, 1] - FORCE[1] * r[:, 0]) / d**3  # curl G F = 2 F x r / r^3
    mesh = _quadmesh(fig)
    np.testing.assert_allclose(np.asarray(mesh.get_array()).ravel(), omega_z, rtol=1e-8,
                               atol=1e-12 * np.abs(omega_z).max())
    m = robust_limit(omega_z, 95.0)
    assert mesh.get_clim() == pytest.approx((-m, m))
    assert mesh.get_cmap().name == "RdBu_r"  # diverging
    assert "1/$\\tau_0$" in fig.axes[1].get_ylabel()


def test_default_grid_surrounds_the_swimmer(stokeslet_run):
    fig = plot_flow(stokeslet_run, "instantaneous", resolution=12)
    ext = snapshot_extent(stokeslet_run, 0)
    assert fig.axes[0].get_xlim() == pytest.approx(ext[:2])
    assert ext == pytest.approx((-0.4, 1.4, -0.4, 0.4))
    with pytest.raises(ValueError, match="kind"):
        plot_flow(stokeslet_run, "pressure")
    with pytest.raises(ValueError, match="time"):
        plot_instantaneous(stokeslet_run, time=[0.0, 1.0])


def test_head_outline_is_the_spheroid_ellipse():
    from flowviz.stokes.mesh import spheroid_mesh

    a1, a2 = 0.0625, 0.0375
    verts, _ = spheroid_mesh((a1, a2, a2), 320)
    angle, center = 0.6, np.array([0.2, -0.1, 0.0])
    lab = center + verts @ rotation_z(angle).T
    ring = head_outline(lab)
    assert np.allclose(ring[0], ring[-1])
    body = (ring - center[:2]) @ rotation_z(angle)[:2, :2]
    radius = np.hypot(body[:, 0] / a1, body[:, 1] / a2)
    # hull vertices: mesh vertices, on the ellipse or just inside it (off the equator)
    assert np.all((radius <= 1 + 1e-12) & (radius > 0.97))
    x, y = ring[:, 0], ring[:, 1]
    area = 0.5 * abs(np.dot(x[:-1], y[1:]) - np.dot(x[1:], y[:-1]))
    # an inscribed polygon: slightly less than the ellipse's area (2.1% at Nh = 320)
    assert 0.97 * math.pi * a1 * a2 < area < math.pi * a1 * a2


def test_mean_flow_is_normalised_by_its_maximum():
    from flowviz import time_average

    f0, f1 = np.array([1.0, 0.5, 0.0]), np.array([0.0, 1.0, 0.0])
    ds = pulsating_run(f0, f1, period=1.0, n_periods=2, samples=21)
    grid = plane_grid((-0.5, 1.5, 0.25, 1.1), (16, 8))
    avg = time_average(ds, grid, period=1.0)
    fig = plot_mean(ds, grid=grid, average=avg, period=1.0)
    speed = np.linalg.norm(avg.values, axis=-1).ravel()
    shown = np.asarray(_quadmesh(fig).get_array()).ravel()
    np.testing.assert_allclose(shown, speed / speed.max(), rtol=1e-12)
    assert shown.max() == 1.0
    # the beat average of f0 + f1 cos over whole beats is the Stokeslet of f0
    pts, _ = grid_points(grid)
    np.testing.assert_allclose(speed, np.linalg.norm(stokeslet_exact(pts, TIP, f0), axis=1),
                               rtol=1e-9)
    assert "dimensionless" in fig.axes[1].get_ylabel()


def _legend_exponents(fig) -> dict[str, float]:
    out = {}
    for text in fig.axes[0].get_legend().get_texts():
        m = re.match(r"(axial|transverse): exponent (\S+)", text.get_text())
        if m:
            out[m.group(1)] = float(m.group(2))
    return out


@pytest.mark.parametrize(
    ("forces", "exponent"),
    [([FORCE], -1.0), ([[-1.0, 0.4, 0.0], [1.0, -0.4, 0.0]], -2.0)],
    ids=["stokeslet", "dipole"],
)
def test_decay_plot_exponents_and_guides(forces, exponent):
    ds = tip_forces_run(forces)
    fig = plot_decay(ds, time=0.0, n_r=30)
    found = _legend_exponents(fig)
    assert found["axial"] == pytest.approx(exponent, abs=0.01)
    assert found["transverse"] == pytest.approx(exponent, abs=0.01)
    ax = fig.axes[0]
    assert ax.get_xscale() == "log"
    assert ax.get_yscale() == "log"
    guides = {ln.get_label(): ln for ln in ax.get_lines() if ln.get_label().startswith("$r^")}
    for label, p in (("$r^{-1}$", -1), ("$r^{-2}$", -2)):
        x, y = guides[label].get_xdata(), guides[label].get_ydata()
        assert np.polyfit(np.log(x), np.log(y), 1)[0] == pytest.approx(p)
    assert "L/$\\tau_0$" in ax.get_ylabel()


def test_decay_plot_draws_the_point_dipole_of_the_tractions():
    """With the attribute epsilon (the centre of volume), the decay plot also draws the
    tractions' point force dipole on each ray; for a pair of tip forces it lies on the
    computed |u| far out (ratio of the median r^2 |u| in the legend), and it is absent
    for a run without epsilon."""
    ds = tip_forces_run([[-1.0, 0.4, 0.0], [1.0, -0.4, 0.0]], nf=101)
    ds.attrs["epsilon"] = 0.005
    fig = plot_decay(ds, time=0.0, n_r=30, fit_range=(200.0, 1000.0))
    ax = fig.axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    for d in ("axial", "transverse"):
        label = next(k for k in lines if k.startswith(f"{d}: point dipole"))
        ratio = float(re.search(r"amplitude ratio (\S+)\)", label).group(1))
        assert ratio == pytest.approx(1.0, abs=0.01)
        data = next(ln for k, ln in lines.items() if k.startswith(f"{d}: exponent"))
        r, y = lines[label].get_xdata(), lines[label].get_ydata()
        assert r.min() >= 20.0 * (1 - 1e-9)
        far = r >= 500.0
        np.testing.assert_allclose(y[far], data.get_ydata()[-far.sum():], rtol=0.01)
    del ds.attrs["epsilon"]
    bare = plot_decay(ds, time=0.0, n_r=30, fit_range=(200.0, 1000.0))
    assert not [ln for ln in bare.axes[0].get_lines() if "point dipole" in ln.get_label()]


def test_cli_plot(stokeslet_run, tmp_path, capsys):
    import matplotlib.image

    run = tmp_path / "run.nc"
    stokeslet_run.to_netcdf(run)
    out = tmp_path / "w.png"
    args = ["plot", str(run), "--kind", "vorticity", "-o", str(out), "--resolution", "16",
            "--dpi", "30"]
    assert flowviz_main(args) == 0
    assert matplotlib.image.imread(out).shape[2] in (3, 4)
    assert flowviz_main(args) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert flowviz_main(["plot", str(run), "--kind", "decay", "-o", str(tmp_path / "d.png"),
                         "--time", "0"]) == 0
    assert flowviz_main(["plot", str(tmp_path / "none.nc"), "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "no such run file" in err[0]


# -- the masks are the head's outline and the region it sweeps ------------------------

HEAD = (0.0625, 0.0375, 0.0375)


def _rocking_head(times, angles):
    """A curved-element spheroid head (the swimmer's rule: the head is the spheroid HEAD)
    at the origin at head angles ``angles``, a uniform body-frame traction, and the
    force-free filament of runfiles.head_run at its +x pole."""
    verts, tri = spheroid_mesh(HEAD, 80)
    traction = np.tile([1.0, 0.3, 0.0], (tri.shape[0], 1))
    runs = [head_run(verts, tri, traction, angle=a, head_rule=CURVED_HEAD_RULE,
                     head_semi_axes=HEAD) for a in angles]
    static = [v for v in runs[0].data_vars if "time" not in runs[0][v].dims]
    ds = xr.concat([r.drop_vars(static) for r in runs], dim="time").assign_coords(
        time=np.asarray(times, dtype=float))
    return ds.assign(runs[0][static]).assign_attrs(runs[0].attrs)


def _inside_ellipses(points, angles, pad=0.0):
    """True where a point (M, 2) is inside the head's ellipse HEAD[0], HEAD[1] grown by
    ``pad`` at any of the head angles."""
    inside = np.zeros(points.shape[0], dtype=bool)
    for a in angles:
        body = points @ rotation_z(a)[:2, :2]
        inside |= np.hypot(body[:, 0] / (HEAD[0] + pad), body[:, 1] / (HEAD[1] + pad)) < 1
    return inside


def _pixels(fig, points):
    """RGB (M, 3) in [0, 1] of the rendered figure at the data points (M, 2) of its map, with
    the streamlines and the centrelines hidden."""
    ax = fig.axes[0]
    for artist in [*ax.lines, *[p for p in ax.patches if type(p).__name__ == "FancyArrowPatch"],
                   *[c for c in ax.collections if type(c).__name__ == "LineCollection"]]:
        artist.set_visible(False)
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3] / 255.0
    col, row = ax.transData.transform(points).T
    return image[image.shape[0] - 1 - np.round(row).astype(int), np.round(col).astype(int)]


@pytest.mark.parametrize("kind", ["instantaneous", "mean"])
def test_the_map_is_masked_by_the_head_outline_not_by_grid_cells(kind):
    """Around the head, what a reader sees: every location outside the head's ellipse (at
    the instant; over the beat window for the mean: the region it sweeps) by more than a
    line width is coloured by the map, however near its grid point is to a masked one,
    and every location inside it is grey. The grid is coarse (spacing a third of the
    head's width), so the cells of the grid points inside the head stick out of the
    ellipse: the locations tested are those in these cells."""
    times = np.linspace(0.0, 1.0, 9)
    angles = 0.5 * np.sin(2 * np.pi * times) if kind == "mean" else np.zeros(1)
    ds = _rocking_head(times if kind == "mean" else [0.0], angles)
    grid = plane_grid((-0.15, 0.15, -0.15, 0.15), 11)
    if kind == "mean":
        fig = plot_mean(ds, grid=grid, period=1.0, n_periods=1)
    else:
        fig = plot_instantaneous(ds, grid=grid)
    fig.set_dpi(200)
    fig.canvas.draw()
    pts, _ = grid_points(grid)
    h = 0.03
    masked = pts[_inside_ellipses(pts[:, :2], angles), :2]
    assert masked.shape[0] >= 3
    # locations in the grid cells of the points inside the head, h/10 apart
    offsets = np.linspace(-h / 2, h / 2, 11)
    cells = (masked[:, None, None, :] + np.stack(np.meshgrid(offsets, offsets), -1)[None]
             ).reshape(-1, 2)
    # the outlines' width (1.6 pt) and two pixels of antialiasing, in units of L
    ax = fig.axes[0]
    line = (1.6 * 200 / 72 + 2) * np.ptp(ax.get_xlim()) / ax.bbox.width
    outside = cells[~_inside_ellipses(cells, angles, line)]
    inside = cells[_inside_ellipses(cells, angles, -line)]
    assert outside.shape[0] > 20
    assert inside.shape[0] > 20
    rgb = _pixels(fig, np.vstack([outside, inside]))
    chroma = rgb.max(axis=1) - rgb.min(axis=1)  # viridis > 0.3 everywhere; white, grey 0
    assert np.all(chroma[: outside.shape[0]] > 0.15), "a location outside the head is blank"
    assert np.all(chroma[outside.shape[0]:] < 0.05), "a location inside the head is coloured"


def test_mean_colour_scale_ends_at_the_maximum_shown():
    """The mean map's colour bar runs 0..1 of max |<u>| over the grid points outside the
    region the head sweeps, the maximum the title states: the largest shown value is the
    top of the colour scale (no saturation, no maximum hidden in the mask)."""
    times = np.linspace(0.0, 1.0, 9)
    angles = 0.5 * np.sin(2 * np.pi * times)
    ds = _rocking_head(times, angles)
    grid = plane_grid((-0.3, 0.3, -0.2, 0.2), (31, 21))
    from flowviz import time_average

    avg = time_average(ds, grid, period=1.0)
    fig = plot_mean(ds, grid=grid, average=avg, period=1.0, n_periods=1)
    speed = np.linalg.norm(avg.values, axis=-1).ravel()
    pts, _ = grid_points(grid)
    shown = ~_inside_ellipses(pts[:, :2], angles)
    mesh = _quadmesh(fig)
    assert mesh.get_clim() == (0.0, 1.0)
    values = np.asarray(mesh.get_array())[: speed.size]
    np.testing.assert_allclose(values[shown], speed[shown] / speed[shown].max(), rtol=1e-12)
    assert values[shown].max() == 1.0
    stated = float(re.search(r"= (\S+) L/", fig.axes[0].get_title()).group(1))
    assert stated == pytest.approx(speed[shown].max(), rel=5e-3)
    # the field is largest at the head: unmasked, the top would sit inside the swept region
    assert np.nanmax(speed) > 1.05 * speed[shown].max()


def test_snapshot_maps_are_refined_near_the_flagellum(stokeslet_run):
    """Within BAND_CELLS grid spacings of the centreline the map also holds the points of a
    grid REFINE times finer (band_points), carrying the flow there (flowviz.velocity at
    those points: the map draws the field, not an interpolation of the coarse grid)."""
    from flowviz import velocity
    from flowviz.map_geometry import BAND_CELLS, REFINE

    grid = plane_grid((-0.4, 1.4, -0.4, 0.4), (19, 9))
    h = 0.1
    mesh = _quadmesh(plot_instantaneous(stokeslet_run, grid=grid))
    tri = mesh._triangulation  # matplotlib keeps it private
    n = grid.sizes["x"] * grid.sizes["y"]  # the grid's points first, then the band's
    x, y, values = tri.x[n:], tri.y[n:], np.asarray(mesh.get_array())[n:]
    assert x.size > 0
    distance = np.hypot(np.clip(x, 0.0, 1.0) - x, y)  # to the centreline [0, 1] x {0}
    assert distance.max() <= BAND_CELLS * h * (1 + 1e-12)
    assert np.min(np.diff(np.unique(np.round(y, 12)))) == pytest.approx(h / REFINE)
    u = velocity(stokeslet_run, np.column_stack([x, y, np.zeros_like(x)]), time=0.0)
    np.testing.assert_allclose(values, np.linalg.norm(u.values, axis=1), rtol=1e-12)
    # the flow varies on the band's scale there: the coarse grid's interpolation misses it
    from scipy.interpolate import RegularGridInterpolator

    coarse = np.linalg.norm(velocity(stokeslet_run, grid, time=0.0).values, axis=-1)
    bilinear = RegularGridInterpolator((grid.y.values, grid.x.values), coarse)
    interp = bilinear(np.column_stack([y, x]))
    assert np.max(np.abs(interp - values)) > 0.1 * values.max()
