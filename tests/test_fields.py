"""Flow fields from run files: exact Stokes solutions, no-slip on a head, refined near
fields, analytic vorticity against finite differences, frames, beat averages, errors."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from runfiles import (
    head_run,
    moving_force_run,
    pulsating_run,
    run_dataset,
    sphere_exact,
    stokeslet_exact,
    tip_forces_run,
)
from scipy.integrate import quad

import flowviz
from flowviz.grids import beat_window, comoving_frame, window_weights
from flowviz.runfile.contract import RunFileError, rotation_z
from flowviz.sources import InstantFlow, instant

HEAD = (0.0625, 0.0375, 0.0375)


@pytest.fixture(scope="module")
def head1280():
    from sperm.hydro.head import HeadModel

    return HeadModel(HEAD, 1280)


def _rel(u, exact):
    return np.max(np.linalg.norm(u - exact, axis=-1)) / np.max(np.linalg.norm(exact, axis=-1))


# -- exact flows ---------------------------------------------------------------------


def test_sphere_uniform_traction_matches_translating_sphere(rng):
    """Uniform traction t on a meshed sphere: 4 pi a^2 [G + a^2/3 (I/r^3 - 3rr/r^5)] t outside.

    Measured: at r = 1.01 a the largest error is 2.5% (Nh = 320) and 0.67% (Nh =
    1280), second order in the element size (the polyhedral mesh's geometry), the
    same at r = 1.1 a, 2 a and 10 a; inside the head the field is NaN.
    """
    from flowviz.stokes.mesh import spheroid_mesh

    a, center, angle = 0.5, np.array([0.1, 0.2, 0.0]), 0.4
    traction = np.array([1.0, 0.3, -0.2])
    dirs = rng.normal(size=(30, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    errors = {}
    for nh in (320, 1280):
        v, t = spheroid_mesh((a, a, a), nh)
        ds = head_run(v, t, np.tile(traction, (nh, 1)), center=center, angle=angle)
        for rel in (1.01, 1.1, 2.0, 10.0):
            x = center + a * rel * dirs
            u = flowviz.velocity(ds, x, time=0.0).values
            errors[nh, rel] = _rel(u, sphere_exact(x, center, a, rotation_z(angle) @ traction))
        inside = flowviz.velocity(ds, center + 0.9 * a * dirs, time=0.0).values
        assert np.isnan(inside).all()
    for rel in (1.01, 1.1, 2.0, 10.0):
        assert errors[1280, rel] < 0.008
        order = np.log2(errors[320, rel] / errors[1280, rel]) / np.log2(2.0)  # h halves
        assert order > 1.7, (rel, order)


def test_point_force_field_is_the_stokeslet_with_prefactor(rng):
    """A point force at the tip of a headless filament: (xi_perp/Sp^4) G(x - y) F."""
    force = np.array([0.4, -1.0, 0.3])
    ds = tip_forces_run([force], Sp=1.7, xi_perp=0.31)
    x = np.array([1.0, 0.0, 0.0]) + rng.uniform(0.5, 3.0, (20, 1)) * rng.normal(size=(20, 3))
    u = flowviz.velocity(ds, x, time=0.0).values
    exact = 0.31 / 1.7**4 * stokeslet_exact(x, [1.0, 0.0, 0.0], force)
    assert _rel(u, exact) < 1e-13


def _arc(s, k=2.0):
    return np.stack([np.sin(k * s) / k, (1 - np.cos(k * s)) / k, 0 * s], -1)


def _density(s):
    return np.stack([np.cos(3 * s), np.sin(2 * s) + 0.5, 0.2 * s], -1)


def _line_integral(x):
    """int_0^1 G(x - X(s)) f(s) ds by adaptive quadrature (scipy.integrate.quad)."""

    def g(s, a):
        r = x - _arc(np.array([s]))[0]
        d = np.linalg.norm(r)
        f = _density(np.array([s]))[0]
        return (f / d + r * (r @ f) / d**3)[a]

    return np.array([quad(g, 0, 1, args=(a,), limit=400, epsabs=1e-13, epsrel=1e-12)[0]
                     for a in range(3)])


def test_refined_line_rule_near_a_curved_flagellum():
    """Targets 0.3 .. 0.01 grid spacings from a curved filament: the refined rule
    (cubic interpolation, subdivided Gauss panels) matches adaptive quadrature of the
    same line integral; measured 3e-9 at Nf = 101 and fourth order in ds."""
    s0, k = 0.43, 2.0
    normal = np.array([-np.sin(k * s0), np.cos(k * s0), 0.0])
    errors = {}
    for nf in (26, 51, 101):
        s = np.linspace(0.0, 1.0, nf)
        ds = run_dataset([0.0], s, _arc(s)[None], _density(s)[None], head_center=np.zeros((1, 3)),
                         head_angle=[0.0], head_vertices=np.zeros((0, 3)),
                         head_triangles=np.zeros((0, 3), int), f_head=np.zeros((1, 0, 3)))
        flow = InstantFlow(instant(ds, 0))
        h = 1.0 / (nf - 1)
        for frac in (0.3, 0.1, 0.01):
            x = _arc(np.array([s0]))[0] + frac * h * normal
            exact = _line_integral(x)
            errors[nf, frac] = np.linalg.norm(flow.velocity(x[None])[0] - exact) / np.linalg.norm(
                exact
            )
    assert max(errors[101, f] for f in (0.3, 0.1, 0.01)) < 2e-8
    for frac in (0.3, 0.1, 0.01):
        order = np.polyfit(np.log([1 / 25, 1 / 50, 1 / 100]),
                           np.log([errors[n, frac] for n in (26, 51, 101)]), 1)[0]
        assert order > 3.3, (frac, order)


def test_refined_line_rule_gradient_and_single_precision():
    """Near a curved filament (0.01 .. 0.5 grid spacings, every refinement level in
    use) the refined rule's analytic gradient equals the fourth-order central
    difference of its velocity, and single precision agrees with double to float32
    round-off: the per-target sums of the refined line rule in all their variants."""
    s = np.linspace(0.0, 1.0, 101)
    ds = run_dataset([0.0], s, _arc(s)[None], _density(s)[None], head_center=np.zeros((1, 3)),
                     head_angle=[0.0], head_vertices=np.zeros((0, 3)),
                     head_triangles=np.zeros((0, 3), int), f_head=np.zeros((1, 0, 3)))
    flow = InstantFlow(instant(ds, 0))
    h = s[1]
    x = []
    for s0, frac in ((0.43, 0.5), (0.2, 0.1), (0.71, 0.03), (0.9, 0.01)):
        normal = np.array([-np.sin(2.0 * s0), np.cos(2.0 * s0), 0.0])
        x.append(_arc(np.array([s0]))[0] + frac * h * (normal + np.array([0.0, 0.0, 0.5])))
    x = np.array(x)
    u = flow.velocity(x)
    grad = flow.gradient(x)
    for i, point in enumerate(x):
        step = 1e-3 * np.linalg.norm(point - _arc(np.array([0.43, 0.2, 0.71, 0.9]))[i])
        fd = np.empty((3, 3))
        for b in range(3):
            e = np.zeros(3)
            e[b] = step
            v = flow.velocity(np.array([point - 2 * e, point - e, point + e, point + 2 * e]))
            fd[:, b] = (v[0] - 8 * v[1] + 8 * v[2] - v[3]) / (12 * step)
        assert _rel(grad[i], fd) < 1e-6, (i, _rel(grad[i], fd))
    assert _rel(flow.velocity(x, precision="single"), u) < 1e-5
    assert _rel(flow.gradient(x, precision="single"), grad) < 1e-4


def test_no_slip_on_a_rigid_head(head1280, rng):
    """Tractions solving the head's BEM problem for a rigid motion (collocation on the
    spheroid, sperm.hydro.head): the flow evaluated ON the surface (collocation points,
    vertices including both poles, edge midpoints projected on the spheroid) equals the
    rigid motion within 1% of the head speed (Nh = 1280, moved and rotated head), and
    to 1e-7 at the collocation points."""
    from flowviz.stokes.mesh import project_onto_spheroid

    hm = head1280
    u_body = np.array([1.0, 0.5, 0.0])
    omega_body = np.array([0.0, 0.0, 4.0])
    f_body = hm.solve(hm.rigid_velocity(u_body, omega_body))
    angle, center = 0.7, np.array([0.2, -0.1, 0.0])
    ds = head_run(hm.vertices, hm.triangles, f_body, center=center, angle=angle,
                  head_rule=hm.head_rule, head_semi_axes=hm.semi_axes)
    tri = hm.triangles
    pick = lambda n, k: rng.choice(n, k, replace=False)  # noqa: E731
    e = pick(tri.shape[0], 25)
    mid = 0.5 * (hm.vertices[tri[e, 0]] + hm.vertices[tri[e, 1]])
    body_points = {
        "collocation": hm.collocation[pick(tri.shape[0], 10)],
        "vertices": hm.vertices[np.concatenate([[0, 11], pick(hm.vertices.shape[0], 25)])],
        "edges": project_onto_spheroid(mid, hm.semi_axes),
    }
    rot = rotation_z(angle)
    speed = np.max(np.linalg.norm(u_body + np.cross(omega_body, hm.vertices), axis=1))
    for name, xb in body_points.items():
        u = flowviz.velocity(ds, center + xb @ rot.T, time=0.0).values
        rigid = (u_body + np.cross(omega_body, xb)) @ rot.T
        err = np.max(np.linalg.norm(u - rigid, axis=1)) / speed
        assert err < (1e-7 if name == "collocation" else 0.01), (name, err)


def test_near_head_velocity_agrees_with_single_layer(rng):
    """The near-head rule of flowviz.sources (regular sum plus per-pair corrections) is
    flowviz.stokes.single_layer.single_layer's, to round-off, on and near the surface."""
    from flowviz.stokes.mesh import spheroid_mesh
    from flowviz.stokes.single_layer import single_layer

    v, t = spheroid_mesh(HEAD, 80)
    f = rng.normal(size=(t.shape[0], 3))
    ds = head_run(v, t, f, Sp=1.3, xi_perp=0.4)
    dirs = rng.normal(size=(40, 3))
    surface = v[t[:10]].mean(axis=1)
    x = np.concatenate([surface, v[:5], np.asarray(HEAD) * dirs / np.linalg.norm(
        dirs * [1, 1, 1], axis=1)[:, None] * rng.uniform(1.0, 1.6, (40, 1))])
    u = flowviz.velocity(ds, x, time=0.0).values
    keep = ~np.isnan(u[:, 0])
    assert keep.sum() > 40
    reference = 0.4 / 1.3**4 * single_layer(x[keep], v, t, f)
    assert _rel(u[keep], reference) < 1e-12


# -- vorticity -----------------------------------------------------------------------


def _swimmer_like(hm):
    """A curved filament with smooth forces attached to a head with BEM tractions."""
    s = np.linspace(0.0, 1.0, 41)
    angle, center = 0.3, np.array([0.05, -0.02, 0.0])
    rot = rotation_z(angle)
    pole = center + rot @ hm.junction
    x = pole + _arc(s, 1.5) @ rot.T
    f = 0.4 * _density(s)
    f_body = hm.solve(hm.rigid_velocity([0.5, 0.2, 0.0], [0.0, 0.0, 2.0]))
    return run_dataset([0.0], s, x[None], f[None], head_center=center[None], head_angle=[angle],
                       head_vertices=hm.vertices, head_triangles=hm.triangles,
                       f_head=(f_body @ rot.T)[None], Sp=2.0, xi_perp=0.3)


def _fd_vorticity(ds, x, h):
    """Fourth-order central differences of the velocity: curl u at points x."""
    shifts = np.array([-2, -1, 1, 2])
    coef = np.array([1, -8, 8, -1]) / (12 * h)
    pts = x[:, None, None, :] + h * shifts[None, None, :, None] * np.eye(3)[None, :, None, :]
    u = flowviz.velocity(ds, pts.reshape(-1, 3), time=0.0).values.reshape(x.shape[0], 3, 4, 3)
    grad = np.einsum("k,mbka->mab", coef, u)  # [m, a, b] = d u_a / d x_b
    return np.stack([grad[:, 2, 1] - grad[:, 1, 2], grad[:, 0, 2] - grad[:, 2, 0],
                     grad[:, 1, 0] - grad[:, 0, 1]], axis=1)


def test_vorticity_is_the_curl_of_the_velocity():
    """Analytic vorticity (Stokeslet gradient) = fourth-order finite difference of u,
    away from the sources (1e-7) and in the refined near field of the flagellum and of
    the head (1e-5), with a head of Nh = 320."""
    from sperm.hydro.head import HeadModel

    ds = _swimmer_like(HeadModel(HEAD, 320))
    far = np.array([[0.9, 0.6, 0.0], [-0.4, 0.3, 0.1], [1.2, -0.5, 0.2], [0.3, -0.6, -0.3]])
    inst = instant(ds, 0)
    s_mid = inst.x[20]
    near = np.array([s_mid + np.array([0.0, 0.012, 0.0]),
                     inst.head_center + np.array([0.0, 0.046, 0.004])])
    for x, h, tol in ((far, 1e-3, 1e-7), (near, 2e-5, 1e-5)):
        w = flowviz.vorticity(ds, x, time=0.0).values
        w_fd = _fd_vorticity(ds, x, h)
        assert _rel(w, w_fd) < tol


# -- frames, grids, averages ---------------------------------------------------------


def test_grid_layout_and_time_selection():
    force = np.array([0.0, 1.0, 0.0])
    ds = tip_forces_run([force])
    grid = flowviz.plane_grid((1.5, 2.5, -0.5, 0.5), (5, 3))
    u = flowviz.velocity(ds, grid, time=0.0)
    assert u.dims == ("y", "x", "component")
    assert u.sizes == {"y": 3, "x": 5, "component": 3}
    x, y = np.meshgrid(grid["x"], grid["y"])
    pts = np.stack([x, y, np.zeros_like(x)], -1).reshape(-1, 3)
    exact = stokeslet_exact(pts, [1.0, 0.0, 0.0], force).reshape(3, 5, 3)
    np.testing.assert_allclose(u.values, exact, rtol=1e-13)
    assert float(u.sel(x=2.5, y=0.0, component="y")) == pytest.approx(1.0 / 1.5, rel=1e-13)
    xz = flowviz.plane_grid((1.5, 2.5, -0.5, 0.5), 4, plane="xz", offset=0.2)
    assert flowviz.velocity(ds, xz).dims == ("time", "z", "x", "component")


def test_comoving_frame_of_a_moving_source():
    """A point force moving at constant velocity at 30 degrees: in the co-moving frame
    the field is steady and equals the rotated Stokeslet about the source (1e-9)."""
    ang = np.pi / 6
    speed = 0.2
    e = np.array([np.cos(ang), np.sin(ang), 0.0])
    force = np.array([0.3, -1.0, 0.2])
    # the filament points from base to tip along -e and moves along +e (head first)
    ds = moving_force_run(force, speed * e, np.linspace(0.0, 3.0, 31), angle=ang + np.pi)
    frame = comoving_frame(ds)
    np.testing.assert_allclose(frame.velocity, speed * e, atol=1e-14)
    assert frame.angle == pytest.approx(ang, abs=1e-12)
    # away from the filament (x' in [-1, 0], y' = 0), where the point force is a point force
    grid = flowviz.plane_grid((-0.5, 0.5, 0.2, 0.6), (5, 4), frame="body")
    u = flowviz.velocity(ds, grid)
    pts = np.stack([*np.meshgrid(grid["x"], grid["y"]), np.zeros((4, 5))], -1).reshape(-1, 3)
    rot = rotation_z(ang)
    source = frame.to_frame(ds["x"].isel(time=0, s=10).values[None], 0.0)[0]
    exact = stokeslet_exact(pts @ rot.T, source @ rot.T, force) @ rot
    for k in range(u.sizes["time"]):
        assert _rel(u.isel(time=k).values.reshape(-1, 3), exact) < 1e-9
    avg = flowviz.time_average(ds, grid, period=1.0)
    assert _rel(avg.values.reshape(-1, 3), exact) < 1e-9
    assert avg.attrs["n_periods"] == 3


def test_beat_average_of_a_pulsating_force():
    """Tip force f0 + f1 cos(2 pi t/T) on a static filament: the beat average is the
    Stokeslet of f0. With T given the error is the trapezoid's O(dt^2) (measured
    2e-6 at 30 samples a period); with T detected from phi, that of the period (1e-4)."""
    f0, f1 = np.array([1.0, 0.2, 0.0]), np.array([0.5, 2.0, 0.0])
    ds = pulsating_run(f0, f1, period=1.3, n_periods=6.4, samples=200)
    x = np.array([[1.5, 0.3, 0.0], [0.5, -0.4, 0.1]])
    exact = stokeslet_exact(x, [1.0, 0.0, 0.0], f0)
    given = flowviz.time_average(ds, x, period=1.3)
    assert given.attrs["n_periods"] == 6
    assert _rel(given.values, exact) < 1e-5
    detected = flowviz.time_average(ds, x)
    assert detected.attrs["period"] == pytest.approx(1.3, rel=1e-3)
    assert _rel(detected.values, exact) < 1e-3
    window = beat_window(ds)
    assert window.t_end == pytest.approx(ds["time"].values[-1])
    assert window.t_end - window.t_start == pytest.approx(window.n_periods * window.period)


def test_window_weights_integrate_piecewise_linear_exactly(rng):
    t = np.sort(rng.uniform(0, 5, 40))
    g = rng.normal(size=40)
    t0, t1 = 0.5 * (t[3] + t[4]) + 0.01, t[-2] + 0.3 * (t[-1] - t[-2])
    knots = np.concatenate([[t0], t[(t > t0) & (t < t1)], [t1]])
    reference = np.trapezoid(np.interp(knots, t, g), knots)
    assert window_weights(t, t0, t1) @ g == pytest.approx(reference, rel=1e-13)


# -- bad input -----------------------------------------------------------------------


def test_missing_variable_is_named(tmp_path):
    ds = tip_forces_run([[1.0, 0.0, 0.0]])
    with pytest.raises(RunFileError, match="f_flagellum"):
        flowviz.velocity(ds.drop_vars("f_flagellum"), np.zeros((1, 3)) + 2.0)
    bad = ds.copy()
    del bad.attrs["xi_perp"]
    with pytest.raises(RunFileError, match="xi_perp"):
        flowviz.velocity(bad, np.zeros((1, 3)) + 2.0)
    with pytest.raises(ValueError, match="coordinate variable s"):
        flowviz.velocity(ds.drop_vars("s"), np.zeros((1, 3)) + 2.0)
    path = tmp_path / "other.nc"
    xr.Dataset({"temperature": ("t", np.arange(3.0))}).to_netcdf(path)
    with pytest.raises(RunFileError, match=r"missing variable.*x, f_flagellum"):
        flowviz.velocity(path, np.zeros((1, 3)) + 2.0)
    text = tmp_path / "notes.nc"
    text.write_text("not a netCDF file")
    with pytest.raises(RunFileError, match="not a netCDF"):
        flowviz.velocity(text, np.zeros((1, 3)))


def test_bad_arguments_raise_value_errors():
    ds = tip_forces_run([[1.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="where"):
        flowviz.velocity(ds, np.zeros((4, 2)))
    with pytest.raises(ValueError, match="precision"):
        flowviz.velocity(ds, np.ones((1, 3)), precision="half")
    with pytest.raises(ValueError, match="time"):
        flowviz.velocity(ds, np.ones((1, 3)), time=7.0)
    with pytest.raises(ValueError, match="extent"):
        flowviz.plane_grid((1.0, 0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="resolution"):
        flowviz.plane_grid((0.0, 1.0, 0.0, 1.0), 1)
    with pytest.raises(ValueError, match="plane"):
        flowviz.plane_grid((0.0, 1.0, 0.0, 1.0), plane="xw")
    with pytest.raises(ValueError, match="frame"):
        flowviz.plane_grid((0.0, 1.0, 0.0, 1.0), frame="head")
    steady = moving_force_run([1.0, 0.0, 0.0], [0.1, 0.0, 0.0], np.linspace(0.0, 1.0, 11))
    with pytest.raises(ValueError, match="does not oscillate"):
        flowviz.time_average(steady, np.ones((1, 3)))
