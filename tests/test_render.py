"""Off-screen movies and ParaView export (flowviz.render, flowviz.export): fixed colour
limits from the exact Stokeslet field, movies read back frame by frame, VTK files read back
with pyvista."""

from __future__ import annotations

import math

import numpy as np
import pytest
from runfiles import pulsating_run, run_dataset, stokeslet_exact

from flowviz.cli import main as flowviz_main
from flowviz.export import export_vtk
from flowviz.fields import robust_limit
from flowviz.grids import grid_points, plane_grid
from flowviz.render import color_limits, render_movie
from flowviz.runfile.contract import rotation_z

F0, F1 = np.array([1.0, 0.5, 0.0]), np.array([0.0, 1.0, 0.0])
PERIOD = 1.0


@pytest.fixture(scope="module")
def pulsating():
    """A headless filament on [0, 1] x {0} with a tip force F0 + F1 cos(2 pi t): 2 beats."""
    return pulsating_run(F0, F1, period=PERIOD, n_periods=2, samples=21)


@pytest.fixture(scope="module")
def far_grid():
    """A grid farther than 3 panel lengths from the filament: the flow there is the exact
    Stokeslet of the tip force (no near-field line rule)."""
    return plane_grid((-0.5, 1.5, 0.3, 1.0), (41, 15))


def exact_vorticity_z(points, time):
    """omega = curl G F = 2 F x r / r^3 of the tip force at ``time`` (prefactor 1)."""
    force = F0 + math.cos(2 * math.pi * time / PERIOD) * F1
    r = points - np.array([1.0, 0.0, 0.0])
    d = np.linalg.norm(r, axis=1)
    return 2 * (force[0] * r[:, 1] - force[1] * r[:, 0]) / d**3


def test_color_limits_are_the_percentile_of_the_exact_field(pulsating, far_grid):
    idx = np.arange(pulsating.sizes["time"])
    times = pulsating["time"].values
    coarse = far_grid.isel(x=slice(None, None, 4), y=slice(None, None, 4))
    pts, _ = grid_points(coarse)
    omega = np.concatenate([exact_vorticity_z(pts, t) for t in times])
    lo, hi = color_limits(pulsating, far_grid, idx, "vorticity", n_frames=idx.size, stride=4)
    m = robust_limit(omega)
    assert hi == pytest.approx(m, rel=1e-9)
    assert lo == -hi  # symmetric about zero
    # speed: from zero to the percentile of |u|
    speed = np.concatenate([
        np.linalg.norm(stokeslet_exact(pts, [1.0, 0, 0], F0 + math.cos(2 * math.pi * t) * F1),
                       axis=1) for t in times])
    lo, hi = color_limits(pulsating, far_grid, idx, "speed", n_frames=idx.size, stride=4)
    assert lo == 0.0
    assert hi == pytest.approx(robust_limit(speed), rel=1e-9)


def test_cheap_first_pass_bounds_the_full_field(pulsating, far_grid):
    # 4 of 21 frames on a grid thinned 4x: the limit still holds >= 97% of every value
    idx = np.arange(pulsating.sizes["time"])
    pts, _ = grid_points(far_grid)
    full = np.concatenate([exact_vorticity_z(pts, t) for t in pulsating["time"].values])
    _, m = color_limits(pulsating, far_grid, idx, "vorticity", n_frames=4, stride=4)
    assert np.mean(np.abs(full) <= m) > 0.97
    assert m < np.abs(full).max()  # a percentile, not the maximum


def test_movie_frames_size_and_fixed_scalar_bar(pulsating, far_grid, tmp_path, monkeypatch):
    import imageio.v2 as imageio

    monkeypatch.delenv("DISPLAY", raising=False)  # off-screen: no display needed
    path = tmp_path / "vorticity.mp4"
    movie = render_movie(pulsating, path, grid=far_grid, time=slice(0.0, 0.5),
                         window_size=(192, 128), fps=10, progress=False)
    n = int(np.sum(pulsating["time"].values <= 0.5))
    assert movie.frames == n
    assert movie.clim == color_limits(pulsating, far_grid, np.arange(n), "vorticity")
    assert all(r == pytest.approx(movie.clim, rel=1e-12) for r in movie.scalar_ranges)
    reader = imageio.get_reader(path)
    assert reader.count_frames() == n
    first, later = reader.get_data(0), reader.get_data(n // 2)
    reader.close()
    assert first.shape == (128, 192, 3)
    assert first.std() > 10  # not blank
    assert np.abs(first.astype(float) - later).mean() > 1  # the field pulsates
    with pytest.raises(FileExistsError, match="overwrite"):
        render_movie(pulsating, path, grid=far_grid, progress=False)


def test_gif_speed_movie(pulsating, far_grid, tmp_path):
    import imageio.v2 as imageio

    path = tmp_path / "speed.gif"
    movie = render_movie(pulsating, path, quantity="speed", grid=far_grid, stride=5,
                         window_size=(128, 96), progress=False, clim=(0.0, 3.0))
    assert movie.frames == len(range(0, pulsating.sizes["time"], 5))
    assert set(movie.scalar_ranges) == {(0.0, 3.0)}
    frames = imageio.mimread(path)
    assert len(frames) == movie.frames
    assert frames[0].shape[:2] == (96, 128)


@pytest.mark.parametrize(
    ("kw", "match"),
    [({"quantity": "pressure"}, "quantity"), ({"fps": 0}, "fps"),
     ({"window_size": (101, 100)}, "window_size"), ({"clim": (1.0, -1.0)}, "clim")],
)
def test_movie_bad_input(pulsating, far_grid, tmp_path, kw, match):
    with pytest.raises(ValueError, match=match):
        render_movie(pulsating, tmp_path / "m.mp4", grid=far_grid, progress=False, **kw)
    with pytest.raises(ValueError, match="must end in one of"):
        render_movie(pulsating, tmp_path / "m.avi", grid=far_grid, progress=False)


@pytest.fixture(scope="module")
def arc_run():
    """Three instants of a circular-arc flagellum (radius R, curvature 1/R) with a rotated,
    translated head and random tractions, tensions and normal forces."""
    from flowviz.stokes.mesh import spheroid_mesh

    rng = np.random.default_rng(7)
    radius, nf, nt = 0.8, 21, 3
    s = np.linspace(0.0, 1.0, nf)
    times = np.array([0.0, 0.1, 0.2])
    angle = np.array([0.3, 0.4, 0.5])
    phi = angle[:, None] + s[None, :] / radius
    x = np.zeros((nt, nf, 3))
    x[..., 0] = radius * (np.sin(phi) - np.sin(angle[:, None]))
    x[..., 1] = -radius * (np.cos(phi) - np.cos(angle[:, None]))
    verts, tri = spheroid_mesh((0.0625, 0.0375, 0.0375), 80)
    center = np.stack([-0.0625 * np.array([math.cos(a), math.sin(a), 0.0]) for a in angle])
    ds = run_dataset(times, s, x, rng.normal(size=(nt, nf, 3)), head_center=center,
                     head_angle=angle, head_vertices=verts, head_triangles=tri,
                     f_head=rng.normal(size=(nt, tri.shape[0], 3)), phi=phi)
    ds["tension"][:] = rng.normal(size=(nt, nf))
    ds["normal_force"][:] = rng.normal(size=(nt, nf))
    return ds, radius


def _read_series(path):
    import pyvista as pv

    reader = pv.get_reader(str(path))
    out = []
    for t in reader.time_values:
        reader.set_active_time_value(t)
        out.append((t, reader.read()[0]))
    return out


def test_export_vtk_reads_back(arc_run, tmp_path):
    from flowviz import velocity

    ds, radius = arc_run
    grid = plane_grid((-1.0, 1.0, -0.6, 1.2), (9, 8))
    paths = export_vtk(ds, tmp_path, field=True, grid=grid, progress=False)
    assert set(paths) == {"flagellum", "head", "field"}
    times = ds["time"].values
    flag = _read_series(paths["flagellum"])
    assert [t for t, _ in flag] == pytest.approx(times)
    for k, (_, mesh) in enumerate(flag):
        rec = ds.isel(time=k)
        np.testing.assert_allclose(mesh.points, rec["x"].values, atol=1e-6)
        assert mesh.n_cells == 1  # one polyline
        for name in ("f_flagellum", "tension", "normal_force", "phi"):
            np.testing.assert_allclose(mesh.point_data[name], rec[name].values, rtol=1e-12)
        np.testing.assert_allclose(mesh.point_data["curvature"], 1 / radius, rtol=1e-10)
    head = _read_series(paths["head"])
    verts = ds["head_vertices"].values
    for k, (_, mesh) in enumerate(head):
        rec = ds.isel(time=k)
        lab = rec["head_center"].values + verts @ rotation_z(float(rec["head_angle"])).T
        np.testing.assert_allclose(mesh.points, lab, atol=1e-6)
        np.testing.assert_allclose(mesh.cell_data["f_head"], rec["f_head"].values, rtol=1e-12)
        np.testing.assert_allclose(mesh.cell_data["head_area"], ds["head_area"].values)
    field = _read_series(paths["field"])
    u = velocity(ds, grid).values.reshape(times.size, -1, 3)
    for k, (_, mesh) in enumerate(field):
        np.testing.assert_allclose(mesh.points, grid_points(grid)[0], atol=1e-6)
        np.testing.assert_allclose(mesh.point_data["velocity"], u[k], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(mesh.point_data["speed"], np.linalg.norm(u[k], axis=1),
                                   rtol=1e-10, atol=1e-12)
        assert mesh.point_data["vorticity"].shape == (grid_points(grid)[0].shape[0], 3)


def test_export_body_frame_and_overwrite(arc_run, tmp_path):
    from flowviz.grids import comoving_frame

    ds, _ = arc_run
    paths = export_vtk(ds, tmp_path, frame="body", progress=False)
    assert set(paths) == {"flagellum", "head"}
    frame = comoving_frame(ds)
    flag = _read_series(paths["flagellum"])
    for k, (t, mesh) in enumerate(flag):
        x = frame.to_frame(ds["x"].values[k], t)
        np.testing.assert_allclose(mesh.points, x, atol=1e-6)
        np.testing.assert_allclose(mesh.point_data["f_flagellum"],
                                   frame.components(ds["f_flagellum"].values[k]), rtol=1e-12)
    with pytest.raises(FileExistsError, match="overwrite"):
        export_vtk(ds, tmp_path, progress=False)


def test_cli_movie_and_export(pulsating, tmp_path, capsys):
    run = tmp_path / "run.nc"
    pulsating.to_netcdf(run)
    movie = tmp_path / "w.mp4"
    args = ["movie", str(run), "-o", str(movie), "--size", "128", "96", "--resolution", "16",
            "--time", "0", "0.2", "--no-progress"]
    assert flowviz_main(args) == 0
    assert "3 frames" in capsys.readouterr().out  # saved every 0.1
    assert flowviz_main(args) == 2  # exists
    assert "--overwrite" in capsys.readouterr().err
    assert flowviz_main([*args, "--quantity", "speed", "--overwrite"]) == 0
    out = tmp_path / "pv"
    assert flowviz_main(["export", str(run), str(out), "--field", "--resolution", "10",
                         "--stride", "10", "--no-progress"]) == 0
    assert (out / "field.pvd").exists()
    assert (out / "flagellum.pvd").exists()
    assert len(list((out / "field").glob("*.vts"))) == 3
    capsys.readouterr()
    assert flowviz_main(["movie", str(run), "-o", str(tmp_path / "w.avi")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "must end in one of" in err[0]
