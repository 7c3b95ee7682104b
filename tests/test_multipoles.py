"""Force multipoles of the tractions (flowviz.multipoles, the published article's
Eqs. 40-41): exact dipoles and quadrupoles of constructed sources, their parts and
rotation, the point-dipole far field against exact Stokeslet sums, and on a real
free swimmer: torque-free (D^A = 0), a pusher on average, and its beat-averaged far
field equal to the beat-mean stresslet's point-dipole field."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.integrate
import xarray as xr
from runfiles import run_dataset, straight_filament, tip_forces_run, trapezoid_weights

import flowviz
from flowviz.average import time_average
from flowviz.cli import main as flowviz_main
from flowviz.grids import comoving_frame
from flowviz.moments import (
    dipole_velocity,
    lab_moments,
    multipoles,
    parts,
    pusher_fraction,
    source_moments,
)
from flowviz.runfile.contract import RunFileError, rotation_z
from flowviz.stokes.quadrature import element_quadrature
from flowviz.stokes.rules import CURVED_HEAD_RULE
from flowviz.stokes.sums import stokeslet_sum

EPSILON = 0.005
AXES = (0.0625, 0.0375, 0.0375)


def _with_epsilon(ds: xr.Dataset) -> xr.Dataset:
    ds.attrs["epsilon"] = EPSILON
    return ds


def _point_forces_run(points, forces, nf: int = 101, angle: float = 0.3,
                      times=(0.0,)) -> xr.Dataset:
    """A headless straight filament (from the origin at ``angle``) with point forces
    ``forces`` at the grid indices ``points``; stored as f = F / s_weight. With several
    ``times`` each force is a sequence over them (nt, 3)."""
    s, x = straight_filament(nf, angle=angle)
    w = trapezoid_weights(s)
    nt = len(times)
    f = np.zeros((nt, nf, 3))
    for k, force in zip(points, forces, strict=True):
        f[:, k] += np.broadcast_to(np.asarray(force, dtype=float), (nt, 3)) / w[k]
    return _with_epsilon(run_dataset(times, s, np.repeat(x[None], nt, axis=0), f,
                                     base="clamped", head_center=np.zeros((nt, 3)),
                                     head_angle=np.zeros(nt), head_vertices=np.zeros((0, 3)),
                                     head_triangles=np.zeros((0, 3), dtype=np.int32),
                                     f_head=np.zeros((nt, 0, 3))))


def test_public_name_is_the_function():
    """flowviz.multipoles is the function, also after its module (flowviz.moments) is
    imported (a module named like the function would shadow it)."""
    import flowviz.decay  # imports flowviz.moments

    assert flowviz.multipoles is multipoles


def test_two_opposite_point_forces_give_the_exact_dipole():
    """-F at y1 and +F at y2: D_ij = F_i (y2 - y1)_j whatever the centre, net force 0;
    the centre of a headless straight filament is its midpoint, and K about it is
    F_i [(y2 - c)_j (y2 - c)_k - (y1 - c)_j (y1 - c)_k]."""
    angle = 0.3
    e = np.array([np.cos(angle), np.sin(angle), 0.0])
    force = np.array([0.4, -1.3, 0.2])
    ds = _point_forces_run([30, 80], [-force, force], angle=angle)
    y1, y2, c = 0.3 * e, 0.8 * e, 0.5 * e
    m = lab_moments(ds)
    np.testing.assert_allclose(m["x_c"][0], c, atol=1e-15)
    np.testing.assert_allclose(m["F"][0], 0.0, atol=1e-13)
    np.testing.assert_allclose(m["D"][0], np.outer(force, y2 - y1), rtol=1e-13, atol=1e-14)
    exact_k = np.einsum("i,j,k->ijk", force, y2 - c, y2 - c) - np.einsum(
        "i,j,k->ijk", force, y1 - c, y1 - c)
    np.testing.assert_allclose(m["K"][0], exact_k, rtol=1e-13, atol=1e-14)


def test_linear_quadrupole_gives_the_exact_k():
    """F at c + a, -2F at c, F at c - a: no net force, no dipole, K = 2 F a a exactly
    (independent of the centre); its parts K^A_ijk = (F_i a_j - F_j a_i) a_k and
    K^S = K - K^A - delta_ij K_llk / 3 traceless in (i, j)."""
    angle = -0.7
    e = np.array([np.cos(angle), np.sin(angle), 0.0])
    force = np.array([0.0, 0.0, 1.0]) + 0.5 * np.array([-e[1], e[0], 0.0])
    ds = _point_forces_run([40, 50, 60], [force, -2 * force, force], angle=angle)
    a = 0.1 * e
    m = lab_moments(ds)
    np.testing.assert_allclose(m["D"][0], 0.0, atol=1e-13)
    np.testing.assert_allclose(m["K"][0], 2 * np.einsum("i,j,k->ijk", force, a, a),
                               rtol=1e-12, atol=1e-14)
    p = parts(m["D"][0], m["K"][0])
    exact_a = np.einsum("ij,k->ijk", np.outer(force, a) - np.outer(a, force), a)
    np.testing.assert_allclose(p["K_A"], exact_a, atol=1e-14)
    np.testing.assert_allclose(np.einsum("llk->k", p["K_S"]), 0.0, atol=1e-15)
    np.testing.assert_allclose(p["K_S"], np.swapaxes(p["K_S"], 0, 1), atol=1e-15)


def test_torque_free_arrangement_has_no_antisymmetric_dipole():
    """Opposite forces along their separation: no torque, D^A = 0 and D = D^S + trace.
    Turned across the separation, the pair's torque T = (y2 - y1) x F appears as
    D^A_ij = -eps_ijk T_k / 2."""
    angle = 0.3
    e = np.array([np.cos(angle), np.sin(angle), 0.0])
    p_along = parts(lab_moments(_point_forces_run([20, 70], [-e, e]))["D"][0],
                    np.zeros((3, 3, 3)))
    np.testing.assert_allclose(p_along["D_A"], 0.0, atol=1e-15)
    np.testing.assert_allclose(np.trace(p_along["D_S"]), 0.0, atol=1e-15)
    n = np.array([-e[1], e[0], 0.0])
    d = lab_moments(_point_forces_run([20, 70], [-n, n]))["D"][0]
    torque = np.cross(0.5 * e, n)
    eps = np.zeros((3, 3, 3))
    eps[0, 1, 2] = eps[1, 2, 0] = eps[2, 0, 1] = 1.0
    eps[0, 2, 1] = eps[2, 1, 0] = eps[1, 0, 2] = -1.0
    np.testing.assert_allclose(parts(d, np.zeros((3, 3, 3)))["D_A"],
                               -0.5 * np.einsum("ijk,k->ij", eps, torque), atol=1e-14)


def _head_and_filament(angle: float) -> xr.Dataset:
    """One instant: the spheroid head of 80 elements at ``angle`` with random tractions
    and a straight filament from its +x pole with random line forces."""
    from flowviz.stokes.mesh import spheroid_mesh

    verts, tri = spheroid_mesh(AXES, 80)
    rot = rotation_z(angle)
    center = np.array([0.3, -0.2, 0.0])
    s, x = straight_filament(41, origin=center + rot @ [AXES[0], 0.0, 0.0], angle=angle)
    local = np.random.default_rng(7)
    f_head = local.normal(size=(tri.shape[0], 3)) @ rot.T
    f_flag = local.normal(size=(s.size, 3)) @ rot.T
    return _with_epsilon(run_dataset([0.0], s, x[None], f_flag[None], head_center=center[None],
                                     head_angle=[angle], head_vertices=verts,
                                     head_triangles=tri, f_head=f_head[None]))


def test_head_moments_and_rotation():
    """The head's moments from its body-frame element moments rotated by head_angle
    equal the direct sums over its lab-frame quadrature points (the flow sums' rule);
    the whole arrangement turned by alpha about e_z gives R D R^T and the rotated K
    (and the centre of volume turned with it)."""
    ds = _head_and_filament(0.0)
    turned = _head_and_filament(1.1)
    m0, m1 = lab_moments(ds), lab_moments(turned)
    rot = rotation_z(1.1)
    # the same centre, force, dipole and quadrupole seen from the lab, rotated
    shift = np.array([0.3, -0.2, 0.0])
    np.testing.assert_allclose(m1["x_c"][0] - shift, rot @ (m0["x_c"][0] - shift), atol=1e-15)
    np.testing.assert_allclose(m1["F"][0], rot @ m0["F"][0], atol=1e-13)
    np.testing.assert_allclose(m1["D"][0], rot @ m0["D"][0] @ rot.T, atol=1e-13)
    np.testing.assert_allclose(m1["K"][0], np.einsum("ai,bj,ck,ijk->abc", rot, rot, rot,
                                                     m0["K"][0]), atol=1e-13)
    # direct sums over the lab-frame quadrature points of the head and the grid points
    verts = turned["head_center"].values[0] + turned["head_vertices"].values @ rot.T
    points, weights = element_quadrature(verts, turned["head_triangles"].values)
    q = weights.size // turned.sizes["element"]
    w = turned["s_weight"].values
    y = np.concatenate([turned["x"].values[0], points])
    f = np.concatenate([turned["f_flagellum"].values[0] * w[:, None],
                        np.repeat(turned["f_head"].values[0], q, axis=0) * weights[:, None]])
    force, dipole, quad = source_moments(y, f, m1["x_c"][0])
    np.testing.assert_allclose(m1["F"][0], force, atol=1e-13)
    np.testing.assert_allclose(m1["D"][0], dipole, atol=1e-13)
    np.testing.assert_allclose(m1["K"][0], quad, atol=1e-13)


def _spheroid_quadratic_moments(a1: float, a2: float) -> tuple[float, float, float]:
    """Surface area S, int x^2 dS and int y^2 dS of the spheroid (a1, a2, a2), centred:
    the surface of revolution x = a1 cos t, rho = a2 sin t, dS = 2 pi rho |d(x, rho)/dt| dt,
    integrated by scipy.integrate.quad (y^2 averages rho^2 / 2 over a circle)."""
    def ds(t):
        return 2 * math.pi * a2 * math.sin(t) * math.hypot(a1 * math.sin(t), a2 * math.cos(t))

    def quad(g):
        return scipy.integrate.quad(lambda t: g(t) * ds(t), 0.0, math.pi, epsrel=1e-13)[0]

    return (quad(lambda t: 1.0), quad(lambda t: (a1 * math.cos(t)) ** 2),
            quad(lambda t: 0.5 * (a2 * math.sin(t)) ** 2))


def test_curved_head_moments_of_a_constant_traction_are_the_spheroids():
    """The swimmer's curved head rule (elements on the spheroid): a constant traction f0
    on the head alone (no force on the flagellum) has F = f0 S, D = f0 (c - x_c) S and
    K_ijk = f0_i [M2_jk + S d_j d_k] (d = c - x_c), with S the spheroid's area, M2 =
    R diag(int x^2, int y^2, int y^2) R^T its second moment about its centre c and
    x_c weighted by the exact volume 4 pi a1 a2^2 / 3 (quad over the surface of revolution;
    the area also in the prolate spheroid's closed form). Measured: relative errors
    2.4e-5 (F), 2e-5 (K), 2.5e-6 L (x_c) at 80 elements and 3.6e-7, 3.4e-7, 4e-8 at 320
    (the flat rule of the same meshes: 7 % and 2 % in F)."""
    from flowviz.stokes.mesh import spheroid_mesh

    a1, a2 = AXES[0], AXES[1]
    area, ixx, iyy = _spheroid_quadratic_moments(a1, a2)
    ecc = math.sqrt(1.0 - (a2 / a1) ** 2)
    assert area == pytest.approx(2 * math.pi * a2**2 * (1 + a1 / (a2 * ecc) * math.asin(ecc)),
                                 rel=1e-13)
    angle, center, f0 = 0.4, np.array([0.3, -0.2, 0.0]), np.array([0.7, -0.4, 1.1])
    rot = rotation_z(angle)
    errors = {}
    for nh in (80, 320):
        verts, tri = spheroid_mesh(AXES, nh)
        s, x = straight_filament(41, origin=center + rot @ [a1, 0.0, 0.0], angle=angle)
        ds = _with_epsilon(run_dataset(
            [0.0], s, x[None], np.zeros((1, s.size, 3)), head_center=center[None],
            head_angle=[angle], head_vertices=verts, head_triangles=tri,
            f_head=np.tile(f0, (1, tri.shape[0], 1)), head_rule=CURVED_HEAD_RULE,
            head_semi_axes=AXES))
        m = lab_moments(ds)
        v_head, v_flag = 4.0 / 3.0 * math.pi * a1 * a2**2, math.pi * EPSILON**2
        xc = (v_head * center + v_flag * 0.5 * (x[0] + x[-1])) / (v_head + v_flag)
        d = center - xc
        m2 = rot @ np.diag([ixx, iyy, iyy]) @ rot.T
        exact_k = np.einsum("i,jk->ijk", f0, m2 + area * np.outer(d, d))
        errors[nh] = (np.abs(m["F"][0] / (f0 * area) - 1).max(),
                      np.abs(m["K"][0] - exact_k).max() / np.abs(exact_k).max(),
                      np.abs(m["x_c"][0] - xc).max())
        exact_d = area * np.outer(f0, d)
        assert np.abs(m["D"][0] - exact_d).max() < 1e-4 * np.abs(exact_d).max()
    assert max(errors[80][:2]) < 1e-4, errors
    assert errors[80][2] < 1e-5, errors
    # converging at the rule's order: the error falls by > 30 for 4 x the elements
    for coarse, fine in zip(errors[80], errors[320], strict=True):
        assert fine < coarse / 30, errors


def test_centre_of_volume_weighs_head_and_flagellum():
    """x_c = (V_h c_h + V_f c_f) / (V_h + V_f): the (convex) polyhedral head, volume from
    its convex hull, centred at head_center by the mesh's symmetry; the flagellum a
    cylinder of radius epsilon centred at its midpoint."""
    from scipy.spatial import ConvexHull

    ds = _head_and_filament(0.0)
    xc = lab_moments(ds)["x_c"][0]
    v_head = ConvexHull(ds["head_vertices"].values).volume
    assert v_head == pytest.approx(4.0 / 3.0 * np.pi * np.prod(AXES), rel=0.15)
    c_head = np.array([0.3, -0.2, 0.0])
    c_flag = c_head + np.array([AXES[0] + 0.5, 0.0, 0.0])
    v_flag = np.pi * EPSILON**2
    np.testing.assert_allclose(xc, (v_head * c_head + v_flag * c_flag) / (v_head + v_flag),
                               atol=1e-14)


def test_point_dipole_field_is_the_far_field_of_a_force_pair():
    """Two opposite forces at +-a/2 about the origin (no quadrupole about it): the exact
    Stokeslet sum times the prefactor equals dipole_velocity(D, x, prefactor) to
    O((a/r)^2); for symmetric D it is prefactor 3 x (x.D.x) / r^5."""
    a = np.array([0.0, 0.02, 0.0])
    force = np.array([1.0, 0.5, 0.0])
    y = np.stack([a / 2, -a / 2])
    f = np.stack([force, -force])
    _, D, K = source_moments(y, f, np.zeros(3))
    np.testing.assert_allclose(K, 0.0, atol=1e-18)
    rng = np.random.default_rng(3)
    direction = rng.normal(size=(20, 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    prefactor = 0.086 / 4.0**4
    for r, tol in ((2.0, 1e-3), (20.0, 1e-5)):
        x = r * direction
        exact = prefactor * stokeslet_sum(x, y, f)
        u = dipole_velocity(D, x, prefactor)
        err = np.linalg.norm(u - exact, axis=1) / np.linalg.norm(exact, axis=1)
        assert err.max() < tol, (r, err.max())
    sym = 0.5 * (D + D.T)
    x = 5.0 * direction
    r = np.linalg.norm(x, axis=1)
    ref = 3 * x * (np.einsum("mi,ij,mj->m", x, sym - np.trace(sym) / 3 * np.eye(3), x)
                   / r**5)[:, None]
    np.testing.assert_allclose(dipole_velocity(sym, x), ref, rtol=1e-13)


def test_decay_amplitude_of_a_dipole_is_predicted():
    """Opposite tip forces (a stresslet of one grid spacing): the median r^2 |u| over
    the fitted rays equals the point-dipole prediction, placed at the centre of volume
    (the filament's midpoint, half a length from the pair), to the pair's offset
    d / r ~ 0.5 / 200 (the quadrupole about the centre); a run without epsilon gets no
    prediction."""
    ds = _with_epsilon(tip_forces_run([[-1.0, 0.3, 0.0], [1.0, -0.3, 0.0]], nf=101,
                                      angle=0.8))
    fits = flowviz.decay_fit(ds, r_min=200.0, r_max=2000.0, n_r=10, time=0.0)
    for name in ("axial", "transverse"):
        fit = fits[name]
        assert fit["amplitude_ratio"] == pytest.approx(1.0, abs=0.01), (name, fit)
    # the prediction from the dipole computed by hand: D = F (y_tip - y_prev) with F =
    # (1, -0.3, 0) at the tip and -F one spacing h = 0.01 behind it, placed at the
    # filament's midpoint (its centre of volume), along the rays from the tip: +e
    # (axial, -e_x of the frame whose e_x is x(0) - x(1) = -e) and -n (transverse);
    # the median of r^2 |u| over the ten points of geomspace(200, 2000) (xi_perp = Sp = 1)
    e = np.array([np.cos(0.8), np.sin(0.8), 0.0])
    n = np.array([-e[1], e[0], 0.0])
    dipole = np.outer([1.0, -0.3, 0.0], 0.01 * e)
    r = np.geomspace(200.0, 2000.0, 10)
    for name, ray in (("axial", e), ("transverse", -n)):
        points = e + r[:, None] * ray - 0.5 * e
        speed = np.linalg.norm(dipole_velocity(dipole, points), axis=1)
        assert fits[name]["predicted_amplitude"] == pytest.approx(np.median(r**2 * speed),
                                                                  rel=1e-12), name
    del ds.attrs["epsilon"]
    bare = flowviz.decay_fit(ds, r_min=200.0, r_max=2000.0, n_r=10, time=0.0)
    assert bare["axial"]["predicted_amplitude"] is None
    assert bare["axial"]["amplitude"] == pytest.approx(fits["axial"]["amplitude"], rel=1e-12)


def test_pusher_fraction_of_a_shifted_sine():
    """sin(2 pi t) + 1/2 is positive 1/2 + arcsin(1/2)/pi = 2/3 of a period."""
    t = np.linspace(0.0, 3.0, 3001)
    v = np.sin(2 * np.pi * t) + 0.5
    assert pusher_fraction(t, v, 1.0, 3.0) == pytest.approx(2.0 / 3.0, abs=1e-6)
    with pytest.raises(ValueError, match="window"):
        pusher_fraction(t, v, 1.0, 4.0)


# -- a real free swimmer (tests/conftest.py: Sp = 4, mu_a = 5820, Nf 41, Nh 80) ----------------
@pytest.fixture(scope="module")
def swimmer(beating_free_run):
    with xr.open_dataset(beating_free_run) as ds:
        ds = ds.load()
    return ds, multipoles(ds, n_periods=1)


def test_real_swimmer_is_torque_free_and_a_pusher(swimmer):
    """The swimmer's tractions are force- and torque-free with the rules of the flow
    sums, so F and D^A vanish to round-off of the stored tractions (relative to the
    peak |D|); the beat-mean stresslet is a pusher's (D^S_11 > 0, body frame), yet
    D^S_11 changes sign within the beat (article, Fig. 10) and its mean is much smaller
    than its peak. Measured (the last beat): D^S_11 mean 0.63 against a peak of 5.2,
    pusher 58 % of the beat; |D^A| / |D| 3e-15."""
    ds, m = swimmer
    inside = m["beat_weight"].values > 0
    peak = np.abs(m["D"].values[inside]).max()
    assert np.abs(m["D_A"].values).max() < 1e-12 * peak
    assert np.abs(m["F"].values).max() < 1e-12 * peak
    d11 = m["D_S_body"].values[inside, 0, 0]
    mean = float(m["D_S_body_mean"].values[0, 0])
    assert mean > 0
    assert mean < 0.3 * np.abs(d11).max()
    assert d11.min() < 0 < d11.max()
    assert 0.5 < m.attrs["pusher_fraction"] < 0.95
    # body frame = lab frame turned by the co-moving frame's angle
    rot = rotation_z(m.attrs["frame_angle"])
    np.testing.assert_allclose(m["D_body_mean"].values, rot.T @ m["D_mean"].values @ rot,
                               atol=1e-12)
    assert m.attrs["frame_angle"] == pytest.approx(comoving_frame(ds).angle, abs=1e-2)


def test_real_beat_averaged_far_field_is_the_mean_stresslet_dipole(swimmer):
    """The beat-averaged flow (co-moving frame, the same last beat) at 200 L and 500 L
    from the mean centre of volume, axial and transverse, equals the point-dipole
    field of the beat-mean D to 2 %. Measured (1 beat): 0.13 % axial and 0.66 %
    transverse at 200 L, 0.05 % and 0.27 % at 500 L (5 beats: 0.12, 0.76, 0.05, 0.30 %);
    the rest is the quadrupole and the cell's oscillation about the frame, ~ L / r."""
    ds, m = swimmer
    frame = comoving_frame(ds, (m.attrs["t_start"], m.attrs["t_end"]))
    t, w, xc = m["time"].values, m["beat_weight"].values, m["x_c"].values
    centre = sum(w[k] * frame.to_frame(xc[k : k + 1], t[k])[0] for k in np.nonzero(w)[0])
    offsets = np.array([[-200.0, 0, 0], [0, 200.0, 0], [-500.0, 0, 0], [0, 500.0, 0]])
    u = time_average(ds, centre + offsets, frame=frame, period=m.attrs["period"],
                     n_periods=m.attrs["n_periods"]).values
    pred = dipole_velocity(m["D_body_mean"].values, offsets, m.attrs["prefactor"])
    err = np.linalg.norm(u - pred, axis=1) / np.linalg.norm(pred, axis=1)
    assert err.max() < 0.02, err
    # the dipole is the whole of the 1/r^2 field: r^2 |u| the same at 200 and 500 L
    amp = np.linalg.norm(u, axis=1) * np.linalg.norm(offsets, axis=1) ** 2
    assert amp[2] == pytest.approx(amp[0], rel=0.02)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_cli_summary_of_a_constructed_pusher_and_puller(tmp_path, capsys, sign):
    """A static straight filament along e from the base (at the origin) to the tip: its
    body frame has e_x = x(0) - x(1) = -e (no head motion). An axial pair, a(t) e at
    s = 0.8 and -a(t) e at s = 0.3, pushes fluid backwards behind the centre and forwards
    ahead of it for a > 0: D = 0.5 a e e, D^S_11 = a / 3 (body), a pusher; sign = -1 is
    its puller. A transverse pair c n at s = 0.7, -c n at s = 0.2 adds the torque:
    D^A_body = +-c / 4, D_body[1][0] = c / 2, K_body[1][0][0] = 0.05 c. The amplitude
    a = sign (1, 2, 1, -1, 1) at t = 0, 1/4, .., 1 (linear between) has window mean 3/4,
    peak 2, and is positive 3/4 of the beat [0, 1] (zeros at 5/8 and 7/8)."""
    angle, c = 0.3, 0.4
    e = np.array([np.cos(angle), np.sin(angle), 0.0])
    n = np.array([-e[1], e[0], 0.0])
    times = np.linspace(0.0, 1.0, 5)
    a = sign * np.array([1.0, 2.0, 1.0, -1.0, 1.0])
    ds = _point_forces_run([80, 30, 70, 20], [a[:, None] * e, -a[:, None] * e, c * n, -c * n],
                           angle=angle, times=times)
    path = tmp_path / "pair.nc"
    ds.to_netcdf(path)
    window = ["--period", "1", "--n-periods", "1", "--transient", "0"]
    out = tmp_path / "m.nc"
    assert flowviz_main(["multipoles", str(path), "--json", *window, "-o", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["pusher"] is (sign > 0)
    assert summary["pusher_fraction"] == pytest.approx(0.75 if sign > 0 else 0.25, abs=1e-12)
    mean = 0.75 * sign
    d_mean = np.zeros((3, 3))
    d_mean[0, 0], d_mean[1, 0] = 0.5 * mean, 0.5 * c
    np.testing.assert_allclose(summary["D_mean"], d_mean, atol=1e-12)
    assert summary["D_S_mean"][0][0] == pytest.approx(mean / 3, abs=1e-12)
    d_peak = np.zeros((3, 3))
    d_peak[0, 0], d_peak[1, 0] = sign, 0.5 * c
    np.testing.assert_allclose(summary["D_peak"], d_peak, atol=1e-12)
    assert summary["D_antisymmetric_max"] == pytest.approx(0.25 * c, rel=1e-12)
    assert summary["D_antisymmetric_relative"] == pytest.approx(0.25 * c, rel=1e-12)
    k_mean = np.zeros((3, 3, 3))
    # K = a e e e (0.3^2 - 0.2^2) + c n e e (0.2^2 - 0.3^2) about the midpoint; e -> -e_x,
    # n -> -e_y in the body frame
    k_mean[0, 0, 0], k_mean[1, 0, 0] = -0.05 * mean, 0.05 * c
    np.testing.assert_allclose(summary["K_mean"], k_mean, atol=1e-12)
    assert summary["n_beats"] == 1
    with xr.open_dataset(out) as m:
        assert m["D"].dims == ("time", "i", "j")
        assert m["K"].dims == ("time", "i", "j", "k")
        np.testing.assert_allclose(m["D_S_body"].values[:, 0, 0], a / 3, atol=1e-12)
    assert flowviz_main(["multipoles", str(path), *window, "-o", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert flowviz_main(["multipoles", str(path), *window]) == 0
    text = capsys.readouterr().out
    kind = "pusher" if sign > 0 else "puller"
    assert f"D^S_11 = {mean / 3:+.4g}: a {kind} on average" in text
    assert f"pusher (D^S_11 > 0) {75 if sign > 0 else 25}.0 % of the beat" in text


def test_run_without_tractions_is_a_named_error(beating_free_run, tmp_path, capsys):
    with xr.open_dataset(beating_free_run) as ds:
        bare = ds.drop_vars(["f_flagellum", "f_head"]).load()
    with pytest.raises(RunFileError, match="f_flagellum, f_head"):
        multipoles(bare)
    path = tmp_path / "bare.nc"
    bare.to_netcdf(path)
    assert flowviz_main(["multipoles", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "missing variable(s) f_flagellum, f_head" in err[0]


def test_multipoles_plot_draws_the_components_and_means(swimmer):
    """plot_multipoles: three panels (D^S, K^S, K^A) of the body-frame components over the
    last beat, each curve the tensor's component and its dashed mean."""
    from flowviz.plot import MULTIPOLE_CURVES, plot_multipoles

    _, m = swimmer
    fig = plot_multipoles(multipoles=m, n_beats=1.0)
    assert len(fig.axes) == 3
    t = m["time"].values
    shown = t >= t[-1] - m.attrs["period"]
    for ax, (_, var, indices) in zip(fig.axes, MULTIPOLE_CURVES, strict=True):
        lines = [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]
        assert len(lines) == len(indices)
        for line, index in zip(lines, indices, strict=True):
            np.testing.assert_array_equal(line.get_ydata(), m[var].values[(shown, *index)])
        means = sorted(ln.get_ydata()[0] for ln in ax.get_lines() if ln.get_linestyle() == "--")
        assert means == pytest.approx(sorted(m[f"{var}_mean"].values[idx] for idx in indices))
    with pytest.raises(ValueError, match="n_beats"):
        plot_multipoles(multipoles=m, n_beats=100.0)


def test_demo_summary_prints_the_mean_stresslet(beating_free_run):
    """sperm demo's summary: the beat-mean stresslet of the beats of its mean flow, pusher
    on average, and the fraction of the beat spent as a pusher (flowviz.multipoles)."""
    from sperm.cli.demo import _stresslet, _summary_text

    with xr.open_dataset(beating_free_run) as ds:
        m = multipoles(ds, n_periods=2)
        stresslet = _stresslet(ds, m.attrs["period"], 2)
    assert stresslet["pusher"] is True
    assert stresslet["pusher_fraction"] == m.attrs["pusher_fraction"]
    np.testing.assert_allclose(stresslet["D_S_mean"], m["D_S_body_mean"].values, rtol=1e-13)
    fit = {"exponent": -2.0, "r_min": 50.0, "r_max": 1000.0}
    text = _summary_text({
        "parameters": {"Sp": 4.0, "mu_a": 5820.0}, "timings_s": {"total": 1.0},
        "metrics": {"frequency": 0.3, "frequency_hz": 8.0, "tau0": 0.04, "speed": 0.01,
                    "amplitude": 0.2, "wave_direction": "anterograde", "mode": 1.0},
        "decay_exponents": {"axial": fit, "transverse": fit},
        "multipoles": stresslet, "files": {}})
    line = next(ln for ln in text.splitlines() if "mean stresslet" in ln)
    assert f"D^S_11 = {stresslet['D_S_mean'][0][0]:+.3g}" in line
    assert "a pusher on average" in line
    assert f"{100 * stresslet['pusher_fraction']:.0f} % of the beat" in line
