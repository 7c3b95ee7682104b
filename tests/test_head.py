"""The head: exact spheroid resistances, the mesh, the boundary-element model.

Peers: Stokes' law (6 pi a, 8 pi a^3), the exact prolate-spheroid resistances
(sperm.hydro.exact, itself checked against the near-sphere and slender-body
limits), the Chwang & Wu (1975) singularity solution of a translating spheroid.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flowviz.stokes.mesh import JUNCTION_VERTEX, project_onto_spheroid
from sperm import HEAD_MESH_SIZES, HeadModel, head_resistance, spheroid_mesh
from sperm.hydro.exact import _SERIES_BELOW, prolate_spheroid_resistance

PAPER_HEAD = (0.0625, 0.0375, 0.0375)


# -- exact resistances --------------------------------------------------------------


def test_exact_sphere_limit_and_series_continuity():
    a = 0.37
    r = prolate_spheroid_resistance(a, a)
    assert r.axial_force == pytest.approx(6 * math.pi * a, rel=1e-15)
    assert r.transverse_force == pytest.approx(6 * math.pi * a, rel=1e-15)
    assert r.axial_torque == pytest.approx(8 * math.pi * a**3, rel=1e-15)
    assert r.transverse_torque == pytest.approx(8 * math.pi * a**3, rel=1e-15)
    # the Taylor series (small e) and the closed form join continuously
    ratio = math.sqrt(1 - _SERIES_BELOW**2)
    below = prolate_spheroid_resistance(1.0, ratio * (1 + 1e-13))
    above = prolate_spheroid_resistance(1.0, ratio * (1 - 1e-13))
    np.testing.assert_allclose(below, above, rtol=1e-11)
    sphere = np.diag([6 * math.pi * a] * 3 + [8 * math.pi * a**3] * 3)
    np.testing.assert_allclose(r.matrix(), sphere)


def test_exact_near_sphere_first_order():
    """a2 = a (1 - eps): the isotropic parts are those of a sphere of the mean radius,
    6 pi a (1 - 2 eps/3) and 8 pi a^3 (1 - 2 eps) (first-order deformed-sphere theory)."""
    a = 1.3
    for eps in (1e-3, 1e-4):
        r = prolate_spheroid_resistance(a, a * (1 - eps))
        mean_force = (r.axial_force + 2 * r.transverse_force) / 3
        mean_torque = (r.axial_torque + 2 * r.transverse_torque) / 3
        assert abs(mean_force / (6 * math.pi * a) - (1 - 2 * eps / 3)) < 2 * eps**2
        assert abs(mean_torque / (8 * math.pi * a**3) - (1 - 2 * eps)) < 5 * eps**2


def test_exact_slender_limit():
    """Slender spheroid, eps = a2/a1 -> 0 (Batchelor 1970): drag 4 pi a1/(ln(2/eps) - 1/2)
    axially, 8 pi a1/(ln(2/eps) + 1/2) across, torques (8/3) pi a1^3/(ln(2/eps) - 1/2) across
    and (16/3) pi a1 a2^2 about the axis, all with O(eps^2) relative corrections."""
    a1, eps = 2.0, 1e-3
    r = prolate_spheroid_resistance(a1, eps * a1)
    ln = math.log(2 / eps)
    assert r.axial_force == pytest.approx(4 * math.pi * a1 / (ln - 0.5), rel=1e-5)
    assert r.transverse_force == pytest.approx(8 * math.pi * a1 / (ln + 0.5), rel=1e-5)
    assert r.transverse_torque == pytest.approx(8 * math.pi * a1**3 / (3 * (ln - 0.5)), rel=1e-5)
    assert r.axial_torque == pytest.approx(16 * math.pi * a1 * (eps * a1) ** 2 / 3, rel=1e-5)


def test_exact_bad_input():
    with pytest.raises(ValueError, match="a1"):
        prolate_spheroid_resistance(0.0, 0.5)
    with pytest.raises(ValueError, match="a2"):
        prolate_spheroid_resistance(1.0, float("nan"))
    with pytest.raises(ValueError, match="a2"):
        prolate_spheroid_resistance(1.0, 2.0)


# -- mesh ---------------------------------------------------------------------------


@pytest.mark.parametrize("n", HEAD_MESH_SIZES[:3])
def test_mesh_topology_and_geometry(n):
    a1, a2, _ = PAPER_HEAD
    vertices, triangles = spheroid_mesh(PAPER_HEAD, n)
    assert vertices.dtype == np.float64
    assert triangles.dtype == np.int32
    assert triangles.shape == (n, 3)
    assert vertices.shape == (n // 2 + 2, 3)  # Euler: V - E + F = 2 with E = 3F/2
    np.testing.assert_array_equal(vertices[JUNCTION_VERTEX], [a1, 0, 0])
    assert np.any(np.all(vertices == [-a1, 0, 0], axis=1))
    level = vertices[:, 0] ** 2 / a1**2 + (vertices[:, 1] ** 2 + vertices[:, 2] ** 2) / a2**2
    np.testing.assert_allclose(level, 1.0, atol=1e-14)
    # closed, consistently oriented: every directed edge appears once, its reverse once
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    directed = {tuple(e) for e in edges.tolist()}
    assert len(directed) == 3 * n
    assert all((j, i) in directed for i, j in directed)
    # outward: positive normals . centroid on the convex surface, volume close to the spheroid
    c = vertices[triangles]
    normal = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    assert np.all(np.einsum("ij,ij->i", normal, c.mean(axis=1)) > 0)
    volume = np.einsum("ij,ij->", normal, c[:, 0]) / 6
    assert 0.85 < volume / (4 / 3 * math.pi * a1 * a2 * a2) < 1
    # fairly uniform elements, mirror symmetric about the beat plane z = 0
    area = 0.5 * np.linalg.norm(normal, axis=1)
    assert area.max() / area.min() < 1.35
    mirrored = vertices * [1, 1, -1]
    distance = np.min(np.linalg.norm(mirrored[:, None] - vertices[None], axis=2), axis=1)
    assert distance.max() < 1e-14


def test_mesh_bad_input():
    with pytest.raises(ValueError, match="n_triangles"):
        spheroid_mesh(PAPER_HEAD, 100)
    with pytest.raises(ValueError, match="semi_axes"):
        spheroid_mesh((0.0, 0.1, 0.1), 80)
    with pytest.raises(ValueError, match="semi_axes"):
        spheroid_mesh((0.05, 0.1, 0.1), 80)  # oblate
    with pytest.raises(ValueError, match="semi_axes"):
        spheroid_mesh((0.1, 0.05), 80)
    with pytest.raises(ValueError, match="semi_axes"):
        spheroid_mesh((0.1, float("nan"), 0.05), 80)


# -- boundary elements ---------------------------------------------------------------

SHAPES = {"sphere": (0.5, 0.5, 0.5), "0.6": PAPER_HEAD, "0.3": (1.0, 0.3, 0.3)}
SIZES = (80, 320, 1280)


@pytest.fixture(scope="module")
def models():
    """(shape, Nh) -> HeadModel, shared by the tests of this module."""
    return {(key, n): HeadModel(axes, n) for key, axes in SHAPES.items() for n in SIZES}


@pytest.fixture(scope="module")
def resistances(models):
    """(shape, Nh) -> 6x6 resistance R = 8 pi (unit-response forces and torques)."""
    return {k: 8 * np.pi * m.unit_responses().force_torque for k, m in models.items()}


def test_head_resistance_function(resistances):
    np.testing.assert_allclose(head_resistance(SHAPES["0.3"], 80), resistances["0.3", 80],
                               rtol=1e-12, atol=1e-12)


def _exact(key):
    a1, a2, _ = SHAPES[key]
    return np.diag(prolate_spheroid_resistance(a1, a2).matrix())


@pytest.mark.parametrize("key", list(SHAPES))
def test_head_resistance_matches_exact_and_converges(resistances, key):
    """Curved elements (docs/model.md §3.3, §3.6): third order in h ~ Nh^(-1/2).

    Measured relative errors of the diagonal at Nh = 80 / 320 / 1280: forces
    (axial, transverse) 2.4e-5 / 2.5e-7 / 2.3e-9 (sphere: the exact traction is
    uniform, what remains is the quadrature of the curved elements), 1.1e-4 / 1.2e-5 /
    1.4e-6 (0.6), -2.6e-3 / 8.6e-5 / 1.2e-5 and -6.3e-3 / 9.3e-5 / 1.4e-5 (0.3);
    torques -0.25 / -0.032 / -0.0040 % (sphere), the largest -1.07 / -0.065 / -0.0085 %
    (axial torque of the 0.3 spheroid); fitted orders of the torques 2.96-3.49, of the
    spheroids' forces 3.0-4.4 (flat elements: second order, 0.17-0.83 % at Nh = 320).
    """
    exact = _exact(key)
    errors = np.array([np.abs(np.diag(resistances[key, n]) / exact - 1) for n in SIZES])
    assert np.all(errors[-1] < 5e-4), errors[-1]
    assert np.all(errors[1] < 1e-3), errors[1]
    h = 1 / np.sqrt(np.array(SIZES))
    for k in (3, 4):  # torques about the major and a minor axis
        order = np.polyfit(np.log(h), np.log(errors[:, k]), 1)[0]
        assert 2.7 < order < 3.8, (k, errors[:, k], order)
    for k in (0, 1):  # forces: exact to quadrature on the sphere, third order else
        assert errors[-1, k] < 3e-5, (k, errors[:, k])
        if key != "sphere":
            order = np.polyfit(np.log(h[1:]), np.log(errors[1:, k]), 1)[0]
            assert 2.6 < order < 4.6, (k, errors[:, k], order)


@pytest.mark.parametrize("key", list(SHAPES))
def test_curved_elements_beat_flat_ones(resistances, key):
    """Every diagonal resistance of the curved elements is at least 3x closer to the exact
    spheroid than the flat elements' (the model before issue 14) at Nh = 320 (measured
    6.4x for the 0.3 spheroid's axial torque, 9.6-40x for the other torques, 24-6500x
    for the forces)."""
    exact = _exact(key)
    flat = np.abs(np.diag(head_resistance(SHAPES[key], 320, curved=False)) / exact - 1)
    curved = np.abs(np.diag(resistances[key, 320]) / exact - 1)
    assert np.all(curved < flat / 3), (curved, flat)


@pytest.mark.parametrize("key", list(SHAPES))
def test_head_resistance_symmetric_positive_definite(resistances, key):
    r = resistances[key, 320]
    scale = np.abs(r).max()
    assert np.abs(r - r.T).max() < 1e-10 * scale  # measured 2e-16 .. 3e-14
    assert np.linalg.eigvalsh(0.5 * (r + r.T)).min() > 0
    # translation-rotation coupling and off-diagonal terms vanish by symmetry of the mesh
    assert np.abs(r - np.diag(np.diag(r))).max() < 1e-10 * scale


def test_unit_responses_about_junction_transform_rigidly():
    model = HeadModel(PAPER_HEAD, 80)
    centre = model.unit_responses()
    junction = model.unit_responses(model.junction)
    px = np.array([[0, -model.junction[2], model.junction[1]],
                   [model.junction[2], 0, -model.junction[0]],
                   [-model.junction[1], model.junction[0], 0]])
    m = np.block([[np.eye(3), px], [np.zeros((3, 3)), np.eye(3)]])
    np.testing.assert_allclose(junction.force_torque, m.T @ centre.force_torque @ m,
                               rtol=1e-10, atol=1e-12 * np.abs(centre.force_torque).max())
    # the responses solve A f = w: the single layer reproduces the rigid motion at collocation
    for k in (0, 5):
        u = model.single_layer(model.collocation, junction.tractions[k])
        w = model.rigid_velocity(*np.split(np.eye(6)[k], 2), point=model.junction)
        np.testing.assert_allclose(u, w, atol=1e-10)


def _chwang_wu_axial(x, a1, a2, nodes=400):
    """Exact flow of a spheroid translating with unit velocity along its axis: Stokeslets
    (strength alpha) and source doublets (beta (c^2 - xi^2)) between the foci +-c."""
    e = math.sqrt(1 - (a2 / a1) ** 2)
    c = a1 * e
    alpha = e * e / (-2 * e + (1 + e * e) * math.log((1 + e) / (1 - e)))
    beta = (1 - e * e) * alpha / (2 * e * e)
    t, w = np.polynomial.legendre.leggauss(nodes)
    xi, w = c * t, c * w
    r = x[:, None, :] - np.stack([xi, 0 * xi, 0 * xi], axis=1)[None]
    d = np.linalg.norm(r, axis=2)
    ex = np.array([1.0, 0.0, 0.0])
    stokeslet = ex / d[..., None] + (r[..., 0] / d**3)[..., None] * r
    doublet = -ex / d[..., None] ** 3 + (3 * r[..., 0] / d**5)[..., None] * r
    return np.einsum("k,mkd->md", w * alpha, stokeslet) - np.einsum(
        "k,mkd->md", w * beta * (c * c - xi**2), doublet
    )


@pytest.fixture(scope="module")
def paper_heads(models):
    return {n: models["0.6", n] for n in (320, 1280)}


def test_no_slip_on_surface_and_at_junction(paper_heads):
    """Rigid motions of the paper's head: the single layer of the BEM tractions, evaluated
    between the collocation points (vertices, including the junction and the other
    valence-5 vertices where the error peaks, and edge midpoints on the spheroid), is the
    rigid motion to the discretisation error, which falls at third order on the curved
    elements (second on flat ones); on the axis
    beyond the junction it matches the exact flow (Chwang & Wu)."""
    a1, a2, _ = PAPER_HEAD
    s = a1 * np.array([1e-4, 1e-3, 1e-2, 0.05, 0.2, 1.0])
    axis = np.stack([a1 + s, 0 * s, 0 * s], axis=1)
    np.testing.assert_allclose(_chwang_wu_axial(np.array([[a1, 0, 0], [0, 0, a2]]), a1, a2),
                               [[1, 0, 0], [1, 0, 0]], atol=1e-12)  # the peer is exact
    motions = {"x": ([1, 0, 0], [0, 0, 0]), "y": ([0, 1, 0], [0, 0, 0]),
               "rot": ([0, 0, 0], [0, 0, 1 / a1])}
    errors = {}
    for n, model in paper_heads.items():
        tri = model.triangles[::16]
        midpoints = project_onto_spheroid(
            0.5 * (model.vertices[tri[:, 0]] + model.vertices[tri[:, 1]]), PAPER_HEAD
        )
        surface = np.concatenate([model.vertices[:42], midpoints])  # vertex 0: the junction
        rows = model.layer.matrix(surface)
        # the vector evaluation on the surface agrees with the matrix rows and with A
        f_test = model.solve(model.rigid_velocity(*motions["y"]))
        np.testing.assert_allclose(model.single_layer(surface[:8], f_test).ravel(),
                                   rows[:24] @ f_test.ravel(), atol=1e-12)
        np.testing.assert_allclose(model.single_layer(model.collocation[:8], f_test).ravel(),
                                   model.A[:24] @ f_test.ravel(), atol=1e-12)
        for name, (u_rigid, omega) in motions.items():
            f = model.solve(model.rigid_velocity(u_rigid, omega, point=model.junction))
            expected = np.asarray(u_rigid) + np.cross(omega, surface - model.junction)
            miss = np.linalg.norm((rows @ f.ravel()).reshape(-1, 3) - expected, axis=1)
            speed = np.linalg.norm(expected, axis=1).max()
            errors[n, name] = miss.max() / speed
            errors[n, name, "junction"] = miss[0] / speed
        f = model.solve(np.tile([1.0, 0, 0], (n, 1)))
        exact = _chwang_wu_axial(axis, a1, a2)
        errors[n, "axis"] = np.abs(model.single_layer(axis, f) - exact).max()
    # measured, relative to the largest rigid speed, at Nh = 320 / 1280 with the curved
    # elements: on the surface x 0.082% / 0.011%, y 0.12% / 0.015% (at the junction),
    # rotation about e_z through the junction 0.23% / 0.030%; at the junction x 0.082% /
    # 0.011%; on the axis beyond the junction against Chwang & Wu 0.082% / 0.011% (flat
    # elements: x 1.2% / 0.31%, y 2.5% / 0.72%, rotation 3.4% / 1.0%, axis 1.0% / 0.12%)
    for name, bound in (("x", 5e-4), ("y", 5e-4), ("rot", 1e-3)):
        assert errors[1280, name] < bound
        assert errors[1280, name] < 0.25 * errors[320, name]
        assert errors[1280, name, "junction"] < 1e-3
    assert errors[1280, "x", "junction"] < 3e-4
    assert errors[1280, "axis"] < 3e-4
    assert errors[1280, "axis"] < 0.25 * errors[320, "axis"]


def test_null_space_and_deflated_solve(paper_heads, rng):
    """A uniform normal traction makes no flow on a closed surface: on the curved elements
    the piecewise-constant mean normal n is that null vector up to the discretisation,
    |A n| ~ 5e-4 |A| |n| at Nh = 320, second order (1.3e-4 at 1280); the deflated solve
    A' f = A f + n (a n . f) = w gives, for w = A g in the range of A, f = g - c n with
    zero mean normal traction up to that error, also in float32."""
    model = paper_heads[320]
    n, a = model.normals, model.areas
    null = {k: np.linalg.norm(m.A @ m.normals.ravel()) / (np.linalg.norm(m.A, 2)
                                                           * np.linalg.norm(m.normals))
            for k, m in paper_heads.items()}
    assert null[320] < 1e-3, null  # measured 4.7e-4 at 320, 1.3e-4 at 1280
    assert null[1280] < 0.4 * null[320], null
    # the mean normal carries no force and no torque (closed surface, mirror symmetries)
    assert np.abs(a @ n).max() < 1e-14 * a.sum()
    assert np.abs(a @ np.cross(model.centroids, n)).max() < 1e-14 * a.sum()
    assert np.linalg.cond(model.A_deflated) < 1e3  # measured 53
    g = rng.normal(size=(320, 3))
    w = (model.A @ g.ravel()).reshape(-1, 3)
    f = model.solve(w)
    c = np.sum(a[:, None] * n * g) / a.sum()
    np.testing.assert_allclose(f, g - c * n, atol=1e-3 * np.abs(g).max())  # measured 7e-5
    np.testing.assert_allclose(model.A_deflated @ f.ravel(), w.ravel(),
                               atol=1e-12 * np.abs(w).max())
    assert abs(np.sum(a[:, None] * n * f)) < 1e-4 * np.abs(w).max()  # measured 1e-5
    np.testing.assert_allclose(model.A_inv @ w.ravel(), f.ravel(), atol=1e-10 * np.abs(f).max())
    f32 = model.solve(w.ravel(), precision="single")
    assert np.abs(f32 - f).max() < 1e-5 * np.abs(f).max()
    assert model.A_inv32.dtype == np.float32
    np.testing.assert_allclose(model.net_force(f), a @ f)


def test_head_bad_input(paper_heads):
    with pytest.raises(ValueError, match="semi_axes"):
        head_resistance((-1.0, 0.5, 0.5), 80)
    with pytest.raises(ValueError, match="n_triangles"):
        head_resistance(PAPER_HEAD, 81)
    with pytest.raises(ValueError, match="semi_axes"):
        HeadModel((float("nan"), 0.5, 0.5), 80)
    model = paper_heads[320]
    with pytest.raises(ValueError, match="velocity"):
        model.solve(np.zeros((319, 3)))
    with pytest.raises(ValueError, match="velocity"):
        model.solve(np.full((320, 3), np.nan))
    with pytest.raises(ValueError, match="precision"):
        model.solve(np.zeros((320, 3)), precision="half")
    with pytest.raises(ValueError, match="point"):
        model.unit_responses(point=(1.0, 2.0))
    with pytest.raises(ValueError, match="tractions"):
        model.single_layer(np.zeros((1, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="targets"):
        model.single_layer(np.zeros((1, 4)), np.zeros((320, 3)))


# -- no-slip over the whole surface (issue 14) ----------------------------------------

DEFAULT_HEAD = (0.1, 0.05, 0.05)  # sperm.params.HEAD_SEMI_AXES_DEFAULT, R_h = 2


def _whole_surface(model, rng, n_random=2000, offset=1e-6):
    """Vertices, all edge midpoints (projected) and random points of the spheroid (radial
    projections of Gaussian directions), each pushed ``offset`` outwards along the
    spheroid's normal."""
    axes = np.asarray(model.semi_axes)
    tri = model.triangles
    edges = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]),
                              axis=1), axis=0)
    sets = {"vertices": model.vertices,
            "midpoints": project_onto_spheroid(model.vertices[edges].mean(axis=1), axes),
            "random": project_onto_spheroid(rng.normal(size=(n_random, 3)), axes)}
    out = {}
    for name, y in sets.items():
        normal = y / axes**2
        out[name] = y + offset * normal / np.linalg.norm(normal, axis=1)[:, None]
    return out


def _no_slip_errors(model, rng):
    """(max, median) of |u - rigid| / max |rigid| per (motion, point set): translations
    along e_x, e_y and the rotation about e_z through the junction (|Omega| a1 = 1)."""
    a1 = model.semi_axes[0]
    motions = {"x": ([1.0, 0, 0], [0, 0, 0]), "y": ([0, 1.0, 0], [0, 0, 0]),
               "rot": ([0, 0, 0], [0, 0, 1 / a1])}
    points = _whole_surface(model, rng)
    out = {}
    for name, (u, omega) in motions.items():
        f = model.solve(model.rigid_velocity(u, omega, point=model.junction))
        for key, x in points.items():
            rigid = np.asarray(u) + np.cross(omega, x - model.junction)
            miss = np.linalg.norm(model.single_layer(x, f) - rigid, axis=1)
            speed = np.linalg.norm(rigid, axis=1).max()
            out[name, key] = (miss.max() / speed, np.median(miss) / speed)
    return out


@pytest.fixture(scope="module")
def default_head_errors():
    rng = np.random.default_rng(14)
    return {n: _no_slip_errors(HeadModel(DEFAULT_HEAD, n), rng) for n in SIZES}


def test_no_slip_everywhere_on_the_default_head(default_head_errors):
    """Issue 14: the BEM tractions of rigid motions of the default head (0.1, 0.05, 0.05),
    evaluated 1e-6 outside the spheroid at every vertex, every edge midpoint and 2000
    random surface points, give the rigid motion within 1 % of the head speed at
    Nh = 320. Measured with the curved elements (docs/model.md §3.6), max / largest
    median over the three motions: vertices 0.45 / 0.018 %, midpoints 0.11 / 0.019 %,
    random 0.46 / 0.078 % (the worst: rotation, element interiors near the nose; 0.58 %
    with another draw of the random points); with the flat elements 4.5 / 0.64 %,
    1.0 / 0.14 %, 3.1 / 0.13 %."""
    errors = default_head_errors[320]
    worst = max(e[0] for e in errors.values())
    assert worst < 0.01, {k: e[0] for k, e in errors.items()}
    for key in ("vertices", "midpoints", "random"):
        assert max(errors[m, key][1] for m in ("x", "y", "rot")) < 1.5e-3, key


def test_no_slip_error_order_in_nh(default_head_errors):
    """The whole-surface maximum falls at second order in h ~ Nh^(-1/2) or faster over
    Nh = 80, 320, 1280 (measured: max 2.7 / 0.46 / 0.13 %, fitted order 2.2, set by the
    piecewise-constant traction inside the elements; at the vertices 2.7 / 0.45 /
    0.065 %, order 2.7; at the edge midpoints 0.69 / 0.11 / 0.025 %, order 2.4)."""
    h = 1 / np.sqrt(np.array(SIZES))
    worst = np.array([max(e[0] for e in default_head_errors[n].values()) for n in SIZES])
    order = np.polyfit(np.log(h), np.log(worst), 1)[0]
    assert order > 1.8, (worst, order)
    assert worst[-1] < 0.003, worst
    for key in ("vertices", "midpoints", "random"):
        series = np.array([max(default_head_errors[n][m, key][0] for m in ("x", "y", "rot"))
                           for n in SIZES])
        assert np.polyfit(np.log(h), np.log(series), 1)[0] > 1.8, (key, series)
