"""Triangle quadrature and the single layer (flowviz.stokes.quadrature, flowviz.stokes.single_layer;
docs/model.md section 3), on flat and on curved elements.

Exact answers: polynomial moments of a triangle, closed-form integrals of 1/|x - y|
over a flat triangle, the flow of a translating sphere (Stokeslet + source doublet).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flowviz.stokes.mesh import project_onto_spheroid, spheroid_mesh
from flowviz.stokes.quadrature import (
    element_quadrature,
    target_rule,
    triangle_geometry,
    triangle_rule,
)
from flowviz.stokes.rules import HEAD_RULE, RULE_DEGREES, NearRule
from flowviz.stokes.single_layer import SingleLayer, single_layer, single_layer_matrix
from flowviz.stokes.stokeslet import stokeslet_tensor
from flowviz.stokes.sums import stokeslet_sum

TRIANGLE = np.array([[0.1, 0.2, 0.0], [1.3, 0.1, 0.2], [0.4, 1.1, -0.3]])


def _area(tri):
    return 0.5 * np.linalg.norm(np.cross(tri[1] - tri[0], tri[2] - tri[0]))


def _exact_barycentric_moment(a, b, c, area):
    """int_T l1^a l2^b l3^c dS = 2 A a! b! c! / (a + b + c + 2)!."""
    f = math.factorial
    return 2.0 * area * f(a) * f(b) * f(c) / f(a + b + c + 2)


def _inverse_distance_from_vertex(p, b, c):
    """int over triangle (p, b, c) of 1/|y - p| dS: h [asinh(t_c/h) - asinh(t_b/h)]
    with h the distance from p to line bc and t the signed positions along it."""
    e = (c - b) / np.linalg.norm(c - b)
    t_b, t_c = np.dot(b - p, e), np.dot(c - p, e)
    h = np.linalg.norm(np.cross(b - p, e))
    return h * (math.asinh(t_c / h) - math.asinh(t_b / h))


@pytest.mark.parametrize("name", sorted(RULE_DEGREES))
def test_rule_integrates_its_degree_exactly(name):
    bary, w = triangle_rule(name)
    assert w.sum() == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(bary.sum(axis=1), 1.0, atol=1e-14)
    area = _area(TRIANGLE)
    degree = RULE_DEGREES[name]
    worst_next = 0.0
    for total in range(degree + 2):
        for a in range(total + 1):
            for b in range(total + 1 - a):
                c = total - a - b
                approx = area * np.sum(w * bary[:, 0] ** a * bary[:, 1] ** b * bary[:, 2] ** c)
                exact = _exact_barycentric_moment(a, b, c, area)
                if total <= degree:
                    assert approx == pytest.approx(exact, rel=1e-12, abs=1e-15)
                else:
                    worst_next = max(worst_next, abs(approx / exact - 1))
    # the stated degree is sharp: degree + 1 is not integrated exactly
    assert worst_next > 1e-8


def test_element_quadrature_moments(rng):
    vertices, triangles = spheroid_mesh((1.0, 0.6, 0.6), 80)
    points, weights = element_quadrature(vertices, triangles, "dunavant6")
    geometry = triangle_geometry(vertices, triangles)
    assert points.shape == (80 * 6, 3)
    np.testing.assert_allclose(weights.reshape(80, 6).sum(axis=1), geometry["areas"], rtol=1e-13)
    # first moments of each element: area * centroid (degree 1, exact)
    moments = (points * weights[:, None]).reshape(80, 6, 3).sum(axis=1)
    np.testing.assert_allclose(moments, geometry["areas"][:, None] * geometry["centroids"],
                               atol=1e-14)
    # outward normals on a convex surface
    assert np.all(np.einsum("ij,ij->i", geometry["normals"], geometry["centroids"]) > 0)


def test_singular_rule_inverse_distance_at_vertex_and_inside():
    a, b, c = TRIANGLE
    for x in (a, b):
        exact = sum(
            _inverse_distance_from_vertex(x, p, q)
            for p, q in ((a, b), (b, c), (c, a))
            if not (np.array_equal(p, x) or np.array_equal(q, x))
        )
        pts, w = target_rule(x, TRIANGLE)
        assert np.sum(w / np.linalg.norm(x - pts, axis=1)) == pytest.approx(exact, rel=1e-13)
    for bary in ((0.2, 0.5, 0.3), (1 / 3, 1 / 3, 1 / 3), (0.01, 0.01, 0.98), (0.5, 0.5, 0.0)):
        x = np.dot(bary, TRIANGLE)
        exact = sum(
            _inverse_distance_from_vertex(x, p, q)
            for p, q in ((a, b), (b, c), (c, a))
            if np.linalg.norm(np.cross(p - x, q - x)) > 1e-14
        )
        pts, w = target_rule(x, TRIANGLE, n_angular=8, n_radial=1)
        assert np.sum(w / np.linalg.norm(x - pts, axis=1)) == pytest.approx(exact, rel=1e-13)
        assert w.sum() == pytest.approx(_area(TRIANGLE), rel=1e-12)


def _stokeslet_integral(x, pts, w):
    return np.einsum("k,kab->ab", w, stokeslet_tensor(x - pts))


def _subdivision_reference(x, tri, levels):
    """int_T G(x - y) dS by `levels` uniform 4-subdivisions with the degree-8 rule."""
    tris = tri[None]
    for _ in range(levels):
        a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        tris = np.concatenate([np.stack(s, axis=1) for s in
                               ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    bary, w = triangle_rule("dunavant16")
    area = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    pts = np.matmul(bary, tris).reshape(-1, 3)
    return _stokeslet_integral(x, pts, (area[:, None] * w).reshape(-1))


@pytest.mark.parametrize(
    "offset",
    [(0.2, 0.3, 0.05), (0.5, -0.01, 0.01), (1.0, 0.0, 0.001), (0.4, 0.3, 1e-4), (0.5, 0.0, 0.0)],
)
def test_near_singular_rule_converges_exponentially(offset):
    tri = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.3, 0.9, 0.0]])
    x = np.array(offset)
    reference = _stokeslet_integral(x, *target_rule(x, tri, 24, 24))
    if offset[2] >= 0.05:  # an independent reference where plain subdivision converges
        np.testing.assert_allclose(_subdivision_reference(x, tri, 5), reference, rtol=1e-9,
                                   atol=1e-9 * np.abs(reference).max())
    errors = [
        np.abs(_stokeslet_integral(x, *target_rule(x, tri, n, n)) - reference).max()
        / np.abs(reference).max()
        for n in (2, 4, 6, 8)
    ]
    assert errors[2] < 5e-7  # the defaults (6 x 6 nodes per panel)
    assert errors[3] < 1e-9
    assert errors[0] > errors[1] > errors[2]


def _translating_sphere(x, force, a):
    """Exact flow of a sphere (radius a, mu = 1) pulled by `force`, outside it."""
    u_sphere = force / (6 * np.pi * a)
    r = np.linalg.norm(x, axis=1)[:, None]
    return 0.75 * a * ((1 / r + a * a / (3 * r**3)) * u_sphere
                       + (1 / r**3 - a * a / r**5) * (x @ u_sphere)[:, None] * x)


@pytest.fixture(scope="module")
def sphere_layers():
    """Sphere of radius 0.7 at Nh = 80, 320, 1280 with uniform traction F / (4 pi a^2)."""
    a = 0.7
    out = {}
    for n in (80, 320, 1280):
        vertices, triangles = spheroid_mesh((a, a, a), n)
        out[n] = SingleLayer(vertices, triangles)
    return a, out


FORCE = np.array([1.0, 0.3, -0.2])


def test_single_layer_identity_on_sphere(sphere_layers, rng):
    """Uniform traction F/(4 pi a^2) -> u = F/(6 pi a) on (and inside) the sphere and
    the exact translating-sphere flow outside, including 1% and 0.1% of a radius away."""
    a, layers = sphere_layers
    u_sphere = FORCE / (6 * np.pi * a)
    directions = rng.normal(size=(60, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    sizes = np.array(sorted(layers))
    errors = {"collocation": [], "vertices": [], "1%": [], "0.1%": [], "2a": []}
    for n in sizes:
        layer = layers[n]
        f = np.tile(FORCE / (4 * np.pi * a * a), (n, 1))
        on_surface = {
            "collocation": project_onto_spheroid(layer.centroids, (a, a, a))[::4],
            "vertices": layer.vertices[::4],
        }
        for key, pts in on_surface.items():
            u = layer(pts, f) / (8 * np.pi)
            errors[key].append(np.abs(u - u_sphere).max() / np.linalg.norm(u_sphere))
        for key, radius in (("1%", 1.01 * a), ("0.1%", 1.001 * a), ("2a", 2 * a)):
            pts = radius * directions
            u = layer(pts, f) / (8 * np.pi)
            exact = _translating_sphere(pts, FORCE, a)
            errors[key].append(np.abs(u - exact).max() / np.linalg.norm(u_sphere))
    h = 1.0 / np.sqrt(sizes)
    for key, err in errors.items():
        order = np.polyfit(np.log(h), np.log(err), 1)[0]
        # second order in the element size (flat elements, piecewise-constant traction)
        assert 1.8 < order < 2.3, (key, err, order)
        # measured at Nh = 1280: 0.70% collocation, 0.41% vertices, 0.63% at 1.01 a,
        # 0.66% at 1.001 a, 0.2% at 2 a (the polyhedron's area deficit)
        assert err[-1] < 8e-3, (key, err)


def test_single_layer_far_targets_and_matrix_agree(sphere_layers, rng):
    a, layers = sphere_layers
    layer = layers[320]
    f = rng.normal(size=(320, 3))
    far = 3 * a * rng.normal(size=(20, 3)) + np.array([4 * a, 0, 0])
    near = project_onto_spheroid(rng.normal(size=(20, 3)), (a, a, a)) * 1.003
    targets = np.concatenate([far, near, layer.vertices[:5]])
    u = layer(targets, f)
    # the matrix rows and the vector evaluation agree (regular path for the far targets)
    np.testing.assert_allclose(layer.matrix(targets) @ f.ravel(), u.ravel(), rtol=1e-10,
                               atol=1e-10 * np.abs(u).max())
    # far targets: the regular rule is exact up to its tiny error; compare with degree 8
    points, weights = element_quadrature(layer.vertices, layer.triangles, "dunavant16")
    high = stokeslet_sum(far, points, np.repeat(f, 16, axis=0) * weights[:, None])
    np.testing.assert_allclose(u[:20], high, rtol=1e-7, atol=1e-7 * np.abs(high).max())
    # serial and parallel kernels and the functional forms give the same answer
    np.testing.assert_allclose(layer(targets, f, parallel=False), u, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(single_layer(targets, layer.vertices, layer.triangles, f), u,
                               rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(single_layer_matrix(near, layer.vertices, layer.triangles),
                               layer.matrix(near), rtol=1e-13, atol=1e-13)


def test_near_target_converges_under_mesh_refinement(sphere_layers):
    """At 1% of a radius above a vertex (the worst place), the error falls at second order."""
    a, layers = sphere_layers
    errors = []
    for n, layer in sorted(layers.items()):
        x = 1.01 * layer.vertices[:1]
        f = np.tile(FORCE / (4 * np.pi * a * a), (n, 1))
        exact = _translating_sphere(x, FORCE, a)
        errors.append(np.abs(layer(x, f) / (8 * np.pi) - exact).max())
    order = np.polyfit(np.log(1.0 / np.sqrt(sorted(layers))), np.log(errors), 1)[0]
    assert order > 1.8, errors


def test_bad_input_raises():
    vertices, triangles = spheroid_mesh((1.0, 1.0, 1.0), 80)
    f = np.zeros((80, 3))
    with pytest.raises(ValueError, match="rule"):
        triangle_rule("gauss99")
    with pytest.raises(ValueError, match="targets"):
        single_layer(np.zeros((4, 2)), vertices, triangles, f)
    with pytest.raises(ValueError, match="targets"):
        single_layer(np.full((1, 3), np.nan), vertices, triangles, f)
    with pytest.raises(ValueError, match="tractions"):
        single_layer(np.ones((1, 3)), vertices, triangles, np.zeros((79, 3)))
    with pytest.raises(ValueError, match="triangles"):
        single_layer(np.ones((1, 3)), vertices, triangles + 100, f)
    with pytest.raises(ValueError, match="triangles"):
        SingleLayer(vertices, triangles.astype(float))
    with pytest.raises(ValueError, match="degenerate"):
        triangle_geometry(np.zeros((3, 3)), np.array([[0, 1, 2]]))
    with pytest.raises(ValueError, match="n_angular"):
        target_rule(np.zeros(3), TRIANGLE, n_angular=0)
    with pytest.raises(ValueError, match="corners"):
        target_rule(np.zeros(3), TRIANGLE[:2])
    assert HEAD_RULE in RULE_DEGREES


def test_rule_kernel_same_without_jit():
    """The numba rule generator run as plain Python (NUMBA_DISABLE_JIT=1) gives the same
    points and weights as the compiled one."""
    import json
    import os
    import subprocess
    import sys

    targets = [[0.5, -0.01, 0.01], [0.4, 0.3, 0.0], [1.0, 0.0, 0.0]]
    script = (
        "import json, sys, numpy as np\n"
        "from flowviz.stokes.quadrature import target_rule\n"
        "tri = np.array(json.loads(sys.argv[1])); out = []\n"
        "for x in json.loads(sys.argv[2]):\n"
        "    p, w = target_rule(np.array(x), tri)\n"
        "    out.append([p.tolist(), w.tolist()])\n"
        "print(json.dumps(out))\n"
    )
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    result = subprocess.run(
        [sys.executable, "-c", script, json.dumps(TRIANGLE.tolist()), json.dumps(targets)],
        capture_output=True, text=True, env=env, check=True, timeout=120,
    )
    for x, (p_py, w_py) in zip(targets, json.loads(result.stdout), strict=True):
        p, w = target_rule(np.array(x), TRIANGLE)
        np.testing.assert_allclose(np.array(p_py), p, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(np.array(w_py), w, rtol=1e-13, atol=1e-16)


@pytest.fixture(scope="module", params=["flat", "curved"])
def head_layer(request):
    """The former default head: spheroid (0.0625, 0.0375, 0.0375), Nh = 320, with flat
    elements and with the curved ones (the triangles' radial projections on it)."""
    axes = (0.0625, 0.0375, 0.0375)
    vertices, triangles = spheroid_mesh(axes, 320)
    return SingleLayer(vertices, triangles, semi_axes=axes if request.param == "curved" else None)


@pytest.mark.parametrize("kernel", ["estimate", "exact"])
def test_evaluate_equals_the_dense_matrix(head_layer, rng, monkeypatch, kernel):
    """SingleLayer.evaluate (regular sum plus near-pair corrections) equals the dense
    matrix rows (near blocks by the pair rules) to 1e-12 relative per target: on the
    surface (centroids, which are regular quadrature points, vertices with both poles,
    edge midpoints), 1e-3 h .. 2.5 h above it, and far; for few near targets
    (corrections target by target) and many (MID_RULE corrections element by element);
    by either double kernel. The serial evaluation is one compiled call
    (velocity_serial, the swimmer's u^d), the parallel one the Python orchestration of
    the same primitives: they agree to round-off."""
    from flowviz.stokes import kernel_choice

    monkeypatch.setattr(kernel_choice, "_chosen", {"double": kernel})
    layer = head_layer
    v, tri = layer.vertices, layer.triangles
    f = rng.normal(size=(layer.n_triangles, 3))
    h = float(layer.edges.max())
    # both poles (+-a1, 0, 0), the junction among them, are vertices of the mesh
    for pole in (0.0625, -0.0625):
        assert np.any(np.all(np.isclose(v, [pole, 0.0, 0.0], atol=1e-15), axis=1))
    pick = rng.choice(layer.n_triangles, 30, replace=False)
    bary = rng.dirichlet([2.0, 2.0, 2.0], 30)
    base = np.einsum("ij,ijk->ik", bary, v[tri[pick]])
    groups = {
        "centroids": layer.centroids[::3],
        "vertices": v,
        "edge midpoints": 0.5 * (v[tri[:, 0]] + v[tri[:, 1]])[::2],
        "far": 0.5 * rng.normal(size=(30, 3)) + np.array([0.3, 0.0, 0.0]),
    }
    for frac in (1e-3, 1e-2, 0.1, 0.5, 1.0, 2.5):
        groups[f"{frac} h"] = base + frac * h * layer.normals[pick]
    # more near targets than elements: MID_RULE pairs are corrected element by element;
    # with the centroids (on the surface) in the same call
    many = rng.choice(layer.n_triangles, 400)
    lifted = np.einsum("ij,ijk->ik", rng.dirichlet([2.0, 2.0, 2.0], 400), v[tri[many]])
    lifted += rng.uniform(0.01, 2.0, (400, 1)) * h * layer.normals[many]
    groups["many near and centroids"] = np.concatenate([lifted, layer.centroids[::5]])
    for name, x in groups.items():
        u = layer.evaluate(x, f, parallel=False)
        dense = (layer.matrix(x) @ f.ravel()).reshape(-1, 3)
        err = np.linalg.norm(u - dense, axis=1) / np.linalg.norm(dense, axis=1)
        assert err.max() < 1e-12, (name, err.max())
        np.testing.assert_allclose(layer.evaluate(x, f, parallel=True), u, rtol=1e-13,
                                   atol=1e-13 * np.abs(u).max())
        np.testing.assert_array_equal(layer(x, f, parallel=False), u)
    # single precision: float32 arithmetic, the same rules
    x = np.concatenate([groups["vertices"], groups["0.01 h"], groups["far"]])
    u32 = layer.evaluate(x, f, precision="single")
    u = layer.evaluate(x, f)
    assert np.abs(u32 - u).max() < 1e-5 * np.abs(u).max()


def test_evaluate_gradient_is_the_derivative_of_the_velocity(head_layer, rng):
    """The velocity gradient of evaluate (analytic Stokeslet gradient with the same
    rules) equals the 4th-order central difference of its velocity, 0.02 h .. 4 h off
    the surface and far. The rules adapt to the target, so the polar-sinh rule is
    refined (a NearRule of 14 x 14 nodes per panel, error ~1e-14) and targets whose
    stencil crosses a rule threshold (D = polar_factor h, near_factor h) are left out."""
    near = NearRule(n_angular=14, n_radial=14)
    layer = SingleLayer(head_layer.vertices, head_layer.triangles,
                        semi_axes=head_layer.semi_axes, near=near)
    v, tri = layer.vertices, layer.triangles
    f = rng.normal(size=(layer.n_triangles, 3))
    h = float(layer.edges.max())
    pick = rng.choice(layer.n_triangles, 16, replace=False)
    base = np.einsum("ij,ijk->ik", rng.dirichlet([2.0, 2.0, 2.0], 16), v[tri[pick]])
    step = 1e-4 * h
    shifts = np.array([-2, -1, 1, 2])
    coef = np.array([1, -8, 8, -1]) / (12 * step)
    far = 0.4 * rng.normal(size=(8, 3)) + np.array([0.4, 0.0, 0.0])
    for frac in (0.02, 0.2, 1.0, 2.0, 4.0, None):
        x = far if frac is None else base + frac * h * layer.normals[pick]
        stencil = x[:, None, None, :] + step * shifts[None, None, :, None] * np.eye(3)[:, None, :]
        ratio = np.linalg.norm(stencil.reshape(-1, 1, 3) - layer.centroids, axis=2) / layer.edges
        ratio = ratio.reshape(x.shape[0], 12, -1)
        clean = np.ones(x.shape[0], dtype=bool)
        for threshold in (near.polar_factor, near.near_factor):
            below = ratio < threshold
            clean &= np.all(below.all(axis=1) | (~below).all(axis=1), axis=1)
        assert clean.sum() >= 8, frac
        x, stencil = x[clean], stencil[clean]
        u = layer.evaluate(stencil.reshape(-1, 3), f).reshape(x.shape[0], 3, 4, 3)
        fd = np.einsum("k,mbka->mab", coef, u)  # [m, a, b] = d u_a / d x_b
        grad = layer.evaluate(x, f, gradient=True)
        err = np.linalg.norm(grad - fd, axis=(1, 2)) / np.linalg.norm(grad, axis=(1, 2))
        assert err.max() < 1e-9, (frac, err.max())


def test_evaluate_bad_input_raises(head_layer):
    f = np.zeros((head_layer.n_triangles, 3))
    x = np.ones((2, 3))
    with pytest.raises(ValueError, match="precision"):
        head_layer.evaluate(x, f, precision="half")
    with pytest.raises(ValueError, match="gradient"):
        head_layer.evaluate(x, f, gradient="yes")
    with pytest.raises(ValueError, match="parallel"):
        head_layer.evaluate(x, f, parallel=1)
    with pytest.raises(ValueError, match="tractions"):
        head_layer.evaluate(x, f[:-1])
    assert head_layer.evaluate(np.zeros((0, 3)), f, gradient=True).shape == (0, 3, 3)
    with pytest.raises(ValueError, match="near must be a NearRule"):
        SingleLayer(head_layer.vertices, head_layer.triangles, near={"n_angular": 14})
    with pytest.raises(ValueError, match="n_angular"):
        NearRule(n_angular=0)
    with pytest.raises(ValueError, match="near_factor"):
        NearRule(near_factor=1.0)
    with pytest.raises(ValueError, match="mid_rule"):
        NearRule(mid_rule="gauss9")


# -- curved elements (docs/model.md §3.3, issue 14) -------------------------------------

R2_HEAD = (0.1, 0.05, 0.05)


def _block(x, points, weights):
    return np.einsum("k,ikj->ij", weights, stokeslet_tensor(x[None] - points).transpose(1, 0, 2))


@pytest.mark.parametrize("nh", [80, 320])
def test_curved_rule_converges_exponentially(nh):
    """The polar-sinh rule of a curved element (the nose elements of the R_h = 2 head, the
    most curved ones) on it (a corner, the centroid's image, an edge point), 1e-6,
    1e-3 h, 0.1 h off it along the normal (both sides), beside the pole at 1e-2 .. 1e-5
    off the axis: 6 nodes per panel within 5e-6 of 24 (measured <= 1.6e-6, at 0.2 h
    beyond the nose pole at Nh = 80; <= 5e-7 elsewhere), 10 within 1e-9 (measured
    <= 1.8e-10 there, <= 2.4e-11 elsewhere)."""
    axes = np.array(R2_HEAD)
    v, t = spheroid_mesh(R2_HEAD, nh)
    targets = []
    for pole in (11, 0):  # the nose (-a1) and the junction (+a1)
        e = int(np.flatnonzero((t == pole).any(axis=1))[0])
        c = v[t[e]]
        h = np.linalg.norm(c[1] - c[0])
        points = [c[0], project_onto_spheroid(c.mean(axis=0)[None], axes)[0],
                  project_onto_spheroid((0.3 * c[0] + 0.7 * c[1])[None], axes)[0]]
        for y in points:
            normal = y / axes**2 / np.linalg.norm(y / axes**2)
            targets += [(c, y + off * normal) for off in (0.0, 1e-6, 1e-3 * h, 0.1 * h,
                                                         -1e-3 * h)]
        sign = np.sign(v[pole, 0])
        targets += [(c, v[pole] + sign * d * np.array([1.0, lat, 0.3 * lat]))
                    for d in (1e-2, 1e-5) for lat in (0.0, 0.15, 0.3)]
    for c, x in targets:
        blocks = {n: _block(x, *target_rule(x, c, n, n, semi_axes=axes)) for n in (6, 10, 24)}
        scale = np.abs(blocks[24]).max()
        assert np.abs(blocks[6] - blocks[24]).max() < 5e-6 * scale, x
        assert np.abs(blocks[10] - blocks[24]).max() < 1e-9 * scale, x


def test_curved_elements_tile_the_spheroid():
    """The regular rule's points lie on the spheroid, the areas add up to its area and the
    divergence theorem gives its volume (to the rule's accuracy: measured 2.4e-7 and
    5.9e-7 relative at Nh = 320, 3.5e-9 and 9.3e-9 at 1280); the element centroids lie
    just inside the surface; without
    semi_axes the elements are the flat triangles."""
    a1, a2, _ = R2_HEAD
    v, t = spheroid_mesh(R2_HEAD, 320)
    layer = SingleLayer(v, t, semi_axes=R2_HEAD)
    level = np.sum((layer.points / np.array(R2_HEAD)) ** 2, axis=1)
    np.testing.assert_allclose(level, 1.0, atol=1e-14)
    e = math.sqrt(1 - (a2 / a1) ** 2)
    area = 2 * math.pi * a2**2 * (1 + a1 / (a2 * e) * math.asin(e))
    assert abs(layer.areas.sum() / area - 1) < 1e-6
    normal = layer.points / np.array(R2_HEAD) ** 2
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    volume = layer.weights @ np.einsum("ij,ij->i", layer.points, normal) / 3
    assert abs(volume / (4 / 3 * math.pi * a1 * a2 * a2) - 1) < 1e-6
    inside = np.sum((layer.element_centroids / np.array(R2_HEAD)) ** 2, axis=1)
    assert np.all(inside < 1)
    assert np.all(inside > 0.98)  # measured 0.9885 .. 0.9938
    flat = SingleLayer(v, t)
    np.testing.assert_array_equal(flat.areas, triangle_geometry(v, t)["areas"])
    assert layer.areas.sum() > flat.areas.sum()
    with pytest.raises(ValueError, match="semi_axes"):
        SingleLayer(v, t, "radon7/spheroid")
    with pytest.raises(ValueError, match="ellipsoid"):
        SingleLayer(v * 1.01, t, semi_axes=R2_HEAD)


def test_single_layer_identity_on_curved_sphere(rng):
    """Uniform traction F/(4 pi a^2) on the curved elements of a sphere is the exact
    traction of a translating sphere: u = F/(6 pi a) on the surface (collocation points,
    vertices, random points) and the exact flow outside (1.001 a, 1.01 a, 2 a), to the
    quadrature's error (measured, relative to |u|: 7.4e-6 / 1.1e-5 at Nh = 80, 2.9e-7 at
    320, 2e-8 at 1280, on / outside the surface), where the flat elements miss by 9.6 /
    2.7 / 0.69 %."""
    a = 0.5
    u_sphere = FORCE / (6 * np.pi * a)
    directions = rng.normal(size=(40, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    for n, bound in ((80, 3e-5), (320, 2e-6)):
        vertices, triangles = spheroid_mesh((a, a, a), n)
        layer = SingleLayer(vertices, triangles, semi_axes=(a, a, a))
        f = np.tile(FORCE / (4 * np.pi * a * a), (n, 1))
        surface = np.concatenate([project_onto_spheroid(layer.centroids[::4], (a, a, a)),
                                  vertices[::4], a * directions])
        u = layer(surface, f) / (8 * np.pi)
        assert np.abs(u - u_sphere).max() < bound * np.linalg.norm(u_sphere), n
        outside = np.concatenate([1.001 * a * directions, 1.01 * a * directions,
                                  2 * a * directions])
        u = layer(outside, f) / (8 * np.pi)
        exact = _translating_sphere(outside, FORCE, a)
        assert np.abs(u - exact).max() < bound * np.linalg.norm(u_sphere), n
