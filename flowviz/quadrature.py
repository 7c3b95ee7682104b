"""Quadrature on flat triangles for single-layer (Stokeslet) integrals.

The bottom layer shared by the head's boundary elements (sperm.hydro.head) and
by flowviz's near-head flows, so it imports nothing from ``sperm``. Every
Stokeslet evaluation goes through flowviz.kernels; this module makes
quadrature points and weights (docs/model.md, section 3) and owns the one
evaluation of the single layer at arbitrary targets, `SingleLayer.evaluate`
(velocity and gradient), used by the swimmer and by flowviz.sources.

Three kinds of rule, chosen per (target, element) pair by the distance D of the
target from the element's centroid relative to the element's longest edge h
(docs/model.md section 3.5):

- D >= NEAR_FACTOR h: the symmetric Gauss rule HEAD_RULE (regular integrand);
- POLAR_FACTOR h <= D < NEAR_FACTOR h: the degree-8 rule MID_RULE;
- D < POLAR_FACTOR h: the polar-sinh near-singular rule (`target_rule`),
  converging exponentially in its number of nodes; for a target on the
  element (a centroid, an edge or a vertex such as the junction pole) it is
  the Duffy transform and integrates the 1/r singularity exactly.

The polar-sinh rule (Johnston & Elliott 2005 style): with p the projection of
the target x on the element's plane and d = |x - p|, the triangle is split into
the three signed sub-triangles (p, v_i, v_j). On each, y = p + u w(v) with
w(v) = v_i - p + v (v_j - v_i), dS = 2 A_sub u du dv. The radial variable is
u = (d/|w|) sinh t (so that u du / r is smooth in t for r^2 = d^2 + u^2 |w|^2),
and the angular one v = v0 + (h_e/L) sinh s with v0 the foot of p on the edge
line, h_e its distance and L the edge length (so that dv/|w| = ds/L is smooth).
Gauss-Legendre nodes in t and s on panels of length <= PANEL. For d = 0 the
radial integrand u G(u w) is constant in u and one node is exact.
"""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np
import scipy.sparse
from numba import njit, prange

from flowviz import checks
from flowviz.kernels import (
    PAD,
    block_into,
    check_points,
    finish_block,
    kernel_frame,
    stokeslet_gradient_sum,
    stokeslet_gradient_sum_segments,
    stokeslet_matrix,
    stokeslet_sum,
    stokeslet_sum_segments,
)

__all__ = [
    "CURVED_HEAD_RULE",
    "CURVED_SUFFIX",
    "HEAD_RULE",
    "MID_RULE",
    "NEAR_FACTOR",
    "ON_SURFACE",
    "POLAR_FACTOR",
    "RULE_DEGREES",
    "SingleLayer",
    "element_quadrature",
    "head_rule_parts",
    "single_layer",
    "single_layer_matrix",
    "target_rule",
    "triangle_geometry",
    "triangle_rule",
]


def _orbit3(a: float) -> list[tuple[float, float, float]]:
    """The three points of the symmetry orbit (a, a, 1 - 2a)."""
    b = 1.0 - 2.0 * a
    return [(b, a, a), (a, b, a), (a, a, b)]


def _orbit6(a: float, b: float) -> list[tuple[float, float, float]]:
    """The six points of the orbit (a, b, 1 - a - b)."""
    c = 1.0 - a - b
    return [(a, b, c), (a, c, b), (b, a, c), (b, c, a), (c, a, b), (c, b, a)]


def _build(orbits: list[tuple[list[tuple[float, float, float]], float]]):
    points: list[tuple[float, float, float]] = []
    weights: list[float] = []
    for pts, w in orbits:
        points += pts
        weights += [w] * len(pts)
    return np.array(points, dtype=np.float64), np.array(weights, dtype=np.float64)


_SQRT15 = math.sqrt(15.0)
#: rule name -> (barycentric points (q, 3), weights (q,)), symmetric Gauss rules
_RULES = {
    # degree 1: the centroid
    "centroid": _build([([(1 / 3, 1 / 3, 1 / 3)], 1.0)]),
    # degree 2: Strang & Fix, 3 interior points
    "strang3": _build([(_orbit3(1 / 6), 1 / 3)]),
    # degree 4: Dunavant (1985), 6 points
    "dunavant6": _build(
        [
            (_orbit3(0.445948490915965), 0.223381589678011),
            (_orbit3(0.091576213509771), 0.109951743655322),
        ]
    ),
    # degree 5: Radon's 7-point rule (Dunavant degree 5), closed form
    "radon7": _build(
        [
            ([(1 / 3, 1 / 3, 1 / 3)], 9 / 40),
            (_orbit3((6 - _SQRT15) / 21), (155 - _SQRT15) / 1200),
            (_orbit3((6 + _SQRT15) / 21), (155 + _SQRT15) / 1200),
        ]
    ),
    # degree 8: Dunavant (1985), 16 points, all weights positive
    "dunavant16": _build(
        [
            ([(1 / 3, 1 / 3, 1 / 3)], 0.144315607677787),
            (_orbit3(0.459292588292723), 0.095091634267285),
            (_orbit3(0.170569307751760), 0.103217370534718),
            (_orbit3(0.050547228317031), 0.032458497623198),
            (_orbit6(0.263112829634638, 0.728492392955404), 0.027230314174435),
        ]
    ),
}

#: polynomial degree integrated exactly by each rule
RULE_DEGREES = {"centroid": 1, "strang3": 2, "dunavant6": 4, "radon7": 5, "dunavant16": 8}

#: the rule used on head elements (regular integrands)
HEAD_RULE = "radon7"
#: a head rule ending in CURVED_SUFFIX is used on elements curved onto the head's spheroid
#: (head_rule_parts); the swimmer's run files have head_rule = HEAD_RULE + CURVED_SUFFIX
CURVED_SUFFIX = "/spheroid"
#: the head rule of the swimmer's curved elements, written to run files as `head_rule`
CURVED_HEAD_RULE = HEAD_RULE + CURVED_SUFFIX
#: the axes argument of the numba kernels for flat elements
_FLAT = np.zeros(3)

#: a target at D < NEAR_FACTOR h from an element's centroid (h its longest edge) gets
#: MID_RULE on that element, and `target_rule` if D < POLAR_FACTOR h
NEAR_FACTOR = 2.5
POLAR_FACTOR = 1.2
MID_RULE = "dunavant16"

#: Gauss-Legendre nodes per panel of the polar-sinh rule (angular s, radial t)
N_ANGULAR = 6
N_RADIAL = 6
#: longest panel in the sinh variables s and t (the integrands have poles at +-i pi/2)
PANEL = 2.0

#: a target closer to an element's plane than this fraction of its edge is on the plane
_ON_PLANE = 1e-10
#: curved elements: a polar-sinh centre within _SNAP d of a corner is moved onto it
_SNAP = 0.2

#: a target within ON_SURFACE * (shortest edge) of a regular quadrature point is on the
#: surface for SingleLayer.evaluate: its near elements' regular rules are left out of
#: the sum instead of subtracted (the subtraction would cancel catastrophically)
ON_SURFACE = 1e-6


def triangle_rule(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric Gauss rule on a triangle: (barycentric points (q, 3), weights (q,)).

    The weights sum to 1 (multiply by the area); the rule integrates polynomials
    of degree RULE_DEGREES[name] exactly. Names: "centroid" (1 point, degree 1),
    "strang3" (3, degree 2), "dunavant6" (6, degree 4), "radon7" (7, degree 5),
    "dunavant16" (16, degree 8).
    """
    if name not in _RULES:
        raise ValueError(f"rule = {name!r} is not a triangle rule; valid names: {sorted(_RULES)}")
    points, weights = _RULES[name]
    return points.copy(), weights.copy()


def _check_mesh(vertices, triangles) -> tuple[np.ndarray, np.ndarray]:
    v = check_points("vertices", vertices)
    t = np.asarray(triangles)
    if t.ndim != 2 or t.shape[1] != 3 or t.shape[0] == 0:
        raise ValueError(f"triangles must have shape (n, 3) with n >= 1, got {t.shape}")
    if not np.issubdtype(t.dtype, np.integer):
        raise ValueError(f"triangles must be integer vertex indices, got dtype {t.dtype}")
    if t.min() < 0 or t.max() >= v.shape[0]:
        raise ValueError(f"triangles index vertices outside [0, {v.shape[0] - 1}]")
    return v, np.ascontiguousarray(t, dtype=np.int64)


def triangle_geometry(vertices, triangles) -> dict[str, np.ndarray]:
    """Centroids (Nh, 3), areas (Nh,), unit normals (Nh, 3) and longest edges (Nh,).

    Normals follow the corner order (v1 - v0) x (v2 - v0), i.e. outward for an
    outward-oriented mesh. Degenerate (zero-area) triangles raise ValueError.
    """
    v, t = _check_mesh(vertices, triangles)
    c = v[t]
    cross = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    twice_area = np.linalg.norm(cross, axis=1)
    edges = np.stack([c[:, 1] - c[:, 0], c[:, 2] - c[:, 1], c[:, 0] - c[:, 2]], axis=1)
    longest = np.linalg.norm(edges, axis=2).max(axis=1)
    if np.any(twice_area <= 1e-14 * longest**2):
        raise ValueError("triangles contains degenerate (zero-area) triangles")
    return {
        "centroids": c.mean(axis=1),
        "areas": 0.5 * twice_area,
        "normals": cross / twice_area[:, None],
        "edges": longest,
    }


def element_quadrature(vertices, triangles, rule: str = HEAD_RULE,
                       semi_axes=None) -> tuple[np.ndarray, np.ndarray]:
    """Quadrature points (Nh q, 3) and weights (Nh q,) = area * w_q of every element.

    Element e owns rows e q .. e q + q - 1, so that for piecewise-constant
    tractions f (Nh, 3) the regular single layer is
    ``stokeslet_sum(x, points, np.repeat(f, q, axis=0) * weights[:, None])``.

    ``rule`` is a triangle_rule name or a run file's head_rule (head_rule_parts).
    With ``semi_axes`` (a1, a2, a3) the elements are curved: each flat triangle's
    radial projection onto the ellipsoid sum_i (x_i/a_i)^2 = 1 (docs/model.md
    §3.3, Eq. (3.3c)); the points are the projections y = P(p) of the flat rule's
    points p and the weights carry the area ratio J(p) of Eq. (3.3d). Without
    them (default) the elements are the flat triangles.
    """
    rule, curved = head_rule_parts(rule)
    if curved and semi_axes is None:
        raise ValueError(f"rule = {rule + CURVED_SUFFIX!r} needs the ellipsoid's semi_axes")
    bary, w = triangle_rule(rule)
    v, t = _check_mesh(vertices, triangles)
    areas = triangle_geometry(v, t)["areas"]
    points = np.matmul(bary, v[t]).reshape(-1, 3)
    weights = (areas[:, None] * w[None, :]).reshape(-1)
    if semi_axes is not None:
        axes = _check_axes(semi_axes)
        normals = np.repeat(triangle_geometry(v, t)["normals"], bary.shape[0], axis=0)
        _map_to_ellipsoid(points, weights, normals, axes)
    return points, weights


def head_rule_parts(name: str) -> tuple[str, bool]:
    """(triangle rule name, curved) of a head rule: "radon7" (flat elements) or
    "radon7" + CURVED_SUFFIX (elements curved onto the head's spheroid, the run
    file's head_rule since issue 14; docs/model.md §3.3)."""
    if not isinstance(name, str):
        raise ValueError(f"rule must be a string, got {name!r}")
    curved = name.endswith(CURVED_SUFFIX)
    base = name[: -len(CURVED_SUFFIX)] if curved else name
    triangle_rule(base)
    return base, curved


def _check_axes(semi_axes) -> np.ndarray:
    axes = np.asarray(semi_axes, dtype=np.float64)
    if axes.shape != (3,) or not np.all(np.isfinite(axes)) or np.any(axes <= 0):
        raise ValueError(f"semi_axes must be three positive finite numbers, got {semi_axes!r}")
    return axes


# -- curved elements: the radial projection onto an ellipsoid -----------------------


@njit(cache=True, error_model="numpy", inline="always")
def _project_point(p0, p1, p2, n0, n1, n2, axes):
    """y = P(p) = p / lambda(p), lambda = |p|_M = sqrt(sum_i (p_i/a_i)^2), and the area
    ratio J(p) = |n . p| |M p| / lambda^4 of the radial projection of the flat plane
    with unit normal n onto the ellipsoid (M = diag(a_i^-2); docs/model.md Eq. (3.3d))."""
    m0 = p0 / (axes[0] * axes[0])
    m1 = p1 / (axes[1] * axes[1])
    m2 = p2 / (axes[2] * axes[2])
    lam2 = p0 * m0 + p1 * m1 + p2 * m2
    lam = np.sqrt(lam2)
    jac = abs(n0 * p0 + n1 * p1 + n2 * p2) * np.sqrt(m0 * m0 + m1 * m1 + m2 * m2) / (lam2 * lam2)
    return p0 / lam, p1 / lam, p2 / lam, jac


@njit(cache=True, error_model="numpy")
def _map_to_ellipsoid(points, weights, normals, axes):
    """In place: points p -> P(p), weights w -> w J(p) (normals: the flat plane of each point)."""
    for k in range(points.shape[0]):
        y0, y1, y2, jac = _project_point(points[k, 0], points[k, 1], points[k, 2],
                                         normals[k, 0], normals[k, 1], normals[k, 2], axes)
        points[k, 0] = y0
        points[k, 1] = y1
        points[k, 2] = y2
        weights[k] *= jac


@njit(cache=True, error_model="numpy")
def _closest_on_ellipsoid(x, axes):
    """The point y* of the ellipsoid nearest to x (near the surface): y_i = x_i a_i^2 /
    (a_i^2 + t) with sum_i (y_i/a_i)^2 = 1, Newton in t from t = 0 (monotone for this
    convex decreasing equation; kept above -min a_i^2)."""
    t = 0.0
    floor = -min(axes[0], min(axes[1], axes[2])) ** 2
    for _ in range(50):
        g = -1.0
        dg = 0.0
        for i in range(3):
            a2 = axes[i] * axes[i]
            q = x[i] * axes[i] / (a2 + t)
            g += q * q
            dg -= 2.0 * q * q / (a2 + t)
        if dg == 0.0:
            break
        step = g / dg
        t_new = t - step
        if t_new <= floor:
            t_new = 0.5 * (t + floor)
        if abs(t_new - t) <= 1e-15 * (abs(t) + abs(floor)):
            t = t_new
            break
        t = t_new
    return (x[0] * axes[0] ** 2 / (axes[0] ** 2 + t), x[1] * axes[1] ** 2 / (axes[1] ** 2 + t),
            x[2] * axes[2] ** 2 / (axes[2] ** 2 + t))


# -- the polar-sinh (near-)singular rule ------------------------------------------


@njit(cache=True, error_model="numpy")
def _target_rule_core(x, a, b, c, s_nodes, s_weights, t_nodes, t_weights, panel, pts, wts, k,
                      fill, axes):
    """Polar-sinh rule of triangle (a, b, c) for target x (module docstring).

    Writes points and weights into pts[k:], wts[k:] if ``fill``, and returns the
    index after the last point (so a call with fill=False counts the points).
    Gauss-Legendre nodes and weights are given on [-1, 1]; the s and t ranges are
    cut into equal panels no longer than ``panel``, each with all the nodes.

    Curved element (axes[0] > 0: the triangle's radial projection onto the
    ellipsoid of semi-axes ``axes``, docs/model.md §3.5): the rule is built in the
    flat triangle as parameter plane around p = the plane's point on the ray
    through y*, the ellipsoid's point nearest to x, with d = |x - y*| and the
    radial scale d / |DP w| (DP the projection's differential at p); on the
    surface (d = 0) the radial integrand u G(x - P(p + u w)) J is smooth but no
    longer constant and gets the t nodes on u in [0, 1]. Every point p is then
    mapped to P(p) and its weight multiplied by J(p) (Eq. (3.3d)).
    """
    curved = axes[0] > 0.0
    n0 = (b[1] - a[1]) * (c[2] - a[2]) - (b[2] - a[2]) * (c[1] - a[1])
    n1 = (b[2] - a[2]) * (c[0] - a[0]) - (b[0] - a[0]) * (c[2] - a[2])
    n2 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    twice_area = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    n0 /= twice_area
    n1 /= twice_area
    n2 /= twice_area
    scale = 0.0
    for side in range(3):
        va = a if side == 0 else (b if side == 1 else c)
        vb = b if side == 0 else (c if side == 1 else a)
        scale = max(scale, np.sqrt((vb[0] - va[0]) ** 2 + (vb[1] - va[1]) ** 2
                                   + (vb[2] - va[2]) ** 2))
    y0 = y1 = y2 = 0.0
    my0 = my1 = my2 = 0.0
    lam = 1.0
    if curved:
        y0, y1, y2 = _closest_on_ellipsoid(x, axes)
        d = np.sqrt((x[0] - y0) ** 2 + (x[1] - y1) ** 2 + (x[2] - y2) ** 2)
        # p = lam y on the plane n . (p - a) = 0; lam = lambda(p) since y is on the ellipsoid
        lam = (n0 * a[0] + n1 * a[1] + n2 * a[2]) / (n0 * y0 + n1 * y1 + n2 * y2)
        p0 = lam * y0
        p1 = lam * y1
        p2 = lam * y2
        # a centre within _SNAP d of a corner moves onto it: the two sub-triangles at
        # that corner vanish instead of being slivers needing many angular panels (the
        # flagellum's points beyond the junction pole); the radial rule still resolves
        # the peak, of width d
        for corner in range(3):
            vc = a if corner == 0 else (b if corner == 1 else c)
            gap = np.sqrt((p0 - vc[0]) ** 2 + (p1 - vc[1]) ** 2 + (p2 - vc[2]) ** 2)
            if 0.0 < gap < _SNAP * d:
                p0, p1, p2 = vc[0], vc[1], vc[2]
                lam = np.sqrt((p0 / axes[0]) ** 2 + (p1 / axes[1]) ** 2 + (p2 / axes[2]) ** 2)
                y0, y1, y2 = p0 / lam, p1 / lam, p2 / lam
                break
        my0 = y0 / (axes[0] * axes[0])
        my1 = y1 / (axes[1] * axes[1])
        my2 = y2 / (axes[2] * axes[2])
    else:
        height = (x[0] - a[0]) * n0 + (x[1] - a[1]) * n1 + (x[2] - a[2]) * n2
        p0 = x[0] - height * n0
        p1 = x[1] - height * n1
        p2 = x[2] - height * n2
        d = abs(height)
    on_plane = d < _ON_PLANE * scale
    n_ang = s_nodes.shape[0]
    n_rad = t_nodes.shape[0]
    first = k
    for side in range(3):
        va = a if side == 0 else (b if side == 1 else c)
        vb = b if side == 0 else (c if side == 1 else a)
        e0 = vb[0] - va[0]
        e1 = vb[1] - va[1]
        e2 = vb[2] - va[2]
        length = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        # (va - p) and the signed twice-area of the sub-triangle (p, va, vb)
        q0 = va[0] - p0
        q1 = va[1] - p1
        q2 = va[2] - p2
        signed = (q1 * e2 - q2 * e1) * n0 + (q2 * e0 - q0 * e2) * n1 + (q0 * e1 - q1 * e0) * n2
        h_e = abs(signed) / length
        if h_e <= 1e-13 * scale:
            continue
        v0 = -(q0 * e0 + q1 * e1 + q2 * e2) / (length * length)
        s_lo = np.arcsinh(-v0 * length / h_e)
        s_hi = np.arcsinh((1.0 - v0) * length / h_e)
        n_sp = max(1, int(np.ceil((s_hi - s_lo) / panel)))
        width_s = (s_hi - s_lo) / n_sp
        for ip in range(n_sp):
            for i in range(n_ang):
                s = s_lo + width_s * (ip + 0.5 * (s_nodes[i] + 1.0))
                # sinh and cosh from one exponential (the cheapest transcendental)
                exp_s = np.exp(s)
                sinh_s = 0.5 * (exp_s - 1.0 / exp_s)
                v = v0 + (h_e / length) * sinh_s
                dv = (h_e / length) * (sinh_s + 1.0 / exp_s) * 0.5 * width_s * s_weights[i]
                w0 = q0 + v * e0
                w1 = q1 + v * e1
                w2 = q2 + v * e2
                if on_plane and not curved:
                    # u G(x - p - u w) is constant in u: one node, u = 1/2, weight 1
                    if fill:
                        pts[k, 0] = p0 + 0.5 * w0
                        pts[k, 1] = p1 + 0.5 * w1
                        pts[k, 2] = p2 + 0.5 * w2
                        wts[k] = signed * 0.5 * dv
                    k += 1
                    continue
                if on_plane:
                    # curved, on the surface: u G(x - P(p + u w)) J smooth in u on [0, 1]
                    for j in range(n_rad):
                        if fill:
                            u = 0.5 * (t_nodes[j] + 1.0)
                            pts[k, 0] = p0 + u * w0
                            pts[k, 1] = p1 + u * w1
                            pts[k, 2] = p2 + u * w2
                            wts[k] = signed * u * 0.5 * t_weights[j] * dv
                        k += 1
                    continue
                if curved:
                    # |DP w| = |w - y (M y . w)| / lam: the radial scale on the ellipsoid
                    dot = my0 * w0 + my1 * w1 + my2 * w2
                    g0 = w0 - y0 * dot
                    g1 = w1 - y1 * dot
                    g2 = w2 - y2 * dot
                    ratio = d * lam / np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
                else:
                    ratio = d / np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
                t_max = np.arcsinh(1.0 / ratio)
                n_tp = max(1, int(np.ceil(t_max / panel)))
                width_t = t_max / n_tp
                for jp in range(n_tp):
                    for j in range(n_rad):
                        if fill:
                            t = width_t * (jp + 0.5 * (t_nodes[j] + 1.0))
                            exp_t = np.exp(t)
                            sinh_t = 0.5 * (exp_t - 1.0 / exp_t)
                            u = ratio * sinh_t
                            du_u = ratio * u * (sinh_t + 1.0 / exp_t) * 0.5 * width_t
                            pts[k, 0] = p0 + u * w0
                            pts[k, 1] = p1 + u * w1
                            pts[k, 2] = p2 + u * w2
                            wts[k] = signed * du_u * t_weights[j] * dv
                        k += 1
    if curved and fill:
        for r in range(first, k):
            z0, z1, z2, jac = _project_point(pts[r, 0], pts[r, 1], pts[r, 2], n0, n1, n2, axes)
            pts[r, 0] = z0
            pts[r, 1] = z1
            pts[r, 2] = z2
            wts[r] *= jac
    return k


@njit(cache=True, error_model="numpy")
def _pair_rules(targets, corners, pair_target, pair_element, s_nodes, s_weights, t_nodes,
                t_weights, panel, offsets, pts, wts, fill, axes):
    """Polar-sinh rules of (target, element) pairs, counts into offsets[1:] or points: with
    fill=False, offsets[m + 1] receives the size of pair m's rule; with fill=True, pair
    m's points and weights go to pts, wts[offsets[m]:offsets[m + 1]]."""
    for m in range(pair_target.shape[0]):
        e = pair_element[m]
        start = offsets[m] if fill else 0
        end = _target_rule_core(
            targets[pair_target[m]], corners[e, 0], corners[e, 1], corners[e, 2],
            s_nodes, s_weights, t_nodes, t_weights, panel, pts, wts, start, fill, axes,
        )
        if not fill:
            offsets[m + 1] = end


@functools.lru_cache(maxsize=16)
def _gauss(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [-1, 1] (cached; callers must not modify them)."""
    nodes, weights = np.polynomial.legendre.leggauss(n)
    return nodes.astype(np.float64), weights.astype(np.float64)


def _rules(targets, corners, pair_target, pair_element, n_angular, n_radial, axes=None):
    """Flat points (K, 3), weights (K,) and offsets (P + 1,) of the pairs' rules (for the
    dense matrix and target_rule; SingleLayer.evaluate makes them target by target)."""
    s_nodes, s_weights = _gauss(n_angular)
    t_nodes, t_weights = _gauss(n_radial)
    offsets = np.zeros(pair_target.shape[0] + 1, dtype=np.int64)
    dummy_p, dummy_w = np.empty((0, 3)), np.empty(0)
    args = (targets, corners, pair_target, pair_element, s_nodes, s_weights, t_nodes, t_weights,
            PANEL)
    axes = _FLAT if axes is None else axes
    _pair_rules(*args, offsets, dummy_p, dummy_w, False, axes)
    offsets = np.cumsum(offsets)
    pts = np.empty((offsets[-1], 3))
    wts = np.empty(offsets[-1])
    _pair_rules(*args, offsets, pts, wts, True, axes)
    return pts, wts, offsets


def _check_orders(n_angular: int, n_radial: int) -> None:
    checks.integer("n_angular", n_angular, 1)
    checks.integer("n_radial", n_radial, 1)


def target_rule(target, corners, n_angular: int = N_ANGULAR, n_radial: int = N_RADIAL,
                semi_axes=None):
    """Quadrature points (K, 3) and weights (K,) on one flat triangle, adapted to a target.

    The polar-sinh rule of the module docstring: for any x (on the triangle, at a
    vertex, on an edge, or at any distance), sum_k w_k g(x - y_k) approximates
    int_T g(x - y) dS(y) for g with a 1/r singularity (the Stokeslet), converging
    exponentially in n_angular and n_radial (Gauss-Legendre nodes per panel of
    length <= PANEL in the angular variable s and the radial variable t). For x
    on the triangle's plane the 1/r part is integrated exactly.

    Parameters
    ----------
    target : (3,) array, the point x
    corners : (3, 3) array, the triangle's vertices (rows)
    n_angular, n_radial : int >= 1
    semi_axes : None (flat triangle, default) or the ellipsoid's (a1, a2, a3): the
        rule of the curved element, the triangle's radial projection onto it
        (element_quadrature), whose corners must lie on the ellipsoid
    """
    _check_orders(n_angular, n_radial)
    axes = None if semi_axes is None else _check_axes(semi_axes)
    x = check_points("target", np.reshape(np.asarray(target, dtype=np.float64), (1, 3)))
    tri = check_points("corners", corners)
    if tri.shape[0] != 3:
        raise ValueError(f"corners must have shape (3, 3), got {tri.shape}")
    triangle_geometry(tri, np.array([[0, 1, 2]]))
    zero = np.zeros(1, np.int64)
    pts, wts, _ = _rules(x, tri[None], zero, zero, n_angular, n_radial, axes)
    return pts, wts


# -- single layer ------------------------------------------------------------------


_PAD_DOUBLE, _PAD_SINGLE = PAD["double"], PAD["single"]


@njit(cache=True, error_model="numpy", inline="always")
def _is_near(x, i, centroids, edges, e, factor):
    """D / h of target i and element e if it is below ``factor``, else -1."""
    r0 = x[i, 0] - centroids[e, 0]
    r1 = x[i, 1] - centroids[e, 1]
    r2 = x[i, 2] - centroids[e, 2]
    d = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2) / edges[e]
    return d if d < factor else -1.0


def _near_pair_loop(target_range):
    """_near_pair_kernel compiled with ``target_range`` = range (serial) or prange."""

    def near_pair_kernel(x, centroids, edges, center, reach, factor):
        """(target, element) pairs with D = |x - centroid| < factor h, sorted by target, and D / h.

        Brute force over the centroids, skipping targets at least ``reach`` from
        ``center`` (no centroid can then be near); the exact test D / h < factor runs
        only where the squared distance passes the test with (factor h)^2 enlarged by
        1e-12 relative. Two passes over the targets: count, then fill.
        """
        m, nh = x.shape[0], centroids.shape[0]
        reach2 = reach * reach
        loose = (factor * edges) ** 2 * (1.0 + 1e-12)
        count = np.zeros(m + 1, np.int64)
        for i in target_range(m):
            c0 = x[i, 0] - center[0]
            c1 = x[i, 1] - center[1]
            c2 = x[i, 2] - center[2]
            if c0 * c0 + c1 * c1 + c2 * c2 >= reach2:
                continue
            n = 0
            for e in range(nh):
                r0 = x[i, 0] - centroids[e, 0]
                r1 = x[i, 1] - centroids[e, 1]
                r2 = x[i, 2] - centroids[e, 2]
                if r0 * r0 + r1 * r1 + r2 * r2 < loose[e] and _is_near(x, i, centroids, edges, e,
                                                                       factor) >= 0.0:
                    n += 1
            count[i + 1] = n
        start = np.cumsum(count)
        total = start[m]
        pair_target = np.empty(total, np.int64)
        pair_element = np.empty(total, np.int64)
        ratio = np.empty(total)
        for i in target_range(m):
            k = start[i]
            if k == start[i + 1]:
                continue
            for e in range(nh):
                r0 = x[i, 0] - centroids[e, 0]
                r1 = x[i, 1] - centroids[e, 1]
                r2 = x[i, 2] - centroids[e, 2]
                if r0 * r0 + r1 * r1 + r2 * r2 < loose[e]:
                    d = _is_near(x, i, centroids, edges, e, factor)
                    if d >= 0.0:
                        pair_target[k] = i
                        pair_element[k] = e
                        ratio[k] = d
                        k += 1
        return pair_target, pair_element, ratio

    return njit(cache=True, error_model="numpy", parallel=target_range is prange)(
        near_pair_kernel)


#: _NEAR_PAIRS[parallel]: numba threads pay off from this many targets (flow fields);
#: the swimmer's per-step searches (~100 targets) stay serial, since a parallel region
#: inside every step costs wake-ups and, on a loaded machine, waits for descheduled threads
_NEAR_PAIRS = {False: _near_pair_loop(range), True: _near_pair_loop(prange)}
PARALLEL_MIN_TARGETS = 4096


@njit(cache=True, error_model="numpy")
def _target_sources(i, lo, hi, x, pair_element, polar, skip, surface, f, corners,
                    regular_points, regular_weights, mid_points, mid_weights, s_nodes, s_weights,
                    t_nodes, t_weights, centre, scale, pad, axes):
    """The near-pair correction sources of target x[i] (its pairs lo:hi) for
    SingleLayer.evaluate, as one (6, n') array in the layout of flowviz.kernels
    (rows y_x, y_y, y_z, f_x, f_y, f_z; coordinates (y - centre) scale; n' the
    multiple of ``pad`` above n, padded with sources of zero force).

    Per pair with element e, unless ``skip`` (corrected element by element
    instead): its rule, the polar-sinh rule (``polar``) or MID_RULE, with forces
    +w f_e; then, unless the target is on the surface (``surface``), its regular
    rule with -w f_e. A target on the surface also gets the regular rules of all
    its far elements (+w f_e). Two passes: count, then fill.
    """
    nh = f.shape[0]
    q = regular_weights.shape[0] // nh
    q_mid = mid_weights.shape[0] // nh
    xi = x[i]
    no_points = np.empty((0, 3))
    no_weights = np.empty(0)
    n = 0
    for m in range(lo, hi):
        e = pair_element[m]
        if skip[m]:
            continue
        if polar[m]:
            n = _target_rule_core(xi, corners[e, 0], corners[e, 1], corners[e, 2], s_nodes,
                                  s_weights, t_nodes, t_weights, PANEL, no_points, no_weights,
                                  n, False, axes)
        else:
            n += q_mid
        if not surface:
            n += q
    if surface:
        n += (nh - (hi - lo)) * q
    width = -(-n // pad) * pad
    s = np.empty((6, width))
    points = s[:3].T
    weights = np.empty(width)
    k = 0
    for m in range(lo, hi):
        e = pair_element[m]
        first = k
        if skip[m]:
            continue
        if polar[m]:
            k = _target_rule_core(xi, corners[e, 0], corners[e, 1], corners[e, 2], s_nodes,
                                  s_weights, t_nodes, t_weights, PANEL, points, weights, k, True,
                                  axes)
        else:
            for r in range(e * q_mid, (e + 1) * q_mid):
                for a in range(3):
                    points[k, a] = mid_points[r, a]
                weights[k] = mid_weights[r]
                k += 1
        if not surface:
            for r in range(e * q, (e + 1) * q):
                for a in range(3):
                    points[k, a] = regular_points[r, a]
                weights[k] = -regular_weights[r]
                k += 1
        for r in range(first, k):
            for a in range(3):
                s[3 + a, r] = weights[r] * f[e, a]
    if surface:
        near = np.zeros(nh, np.bool_)
        for m in range(lo, hi):
            near[pair_element[m]] = True
        for e in range(nh):
            if near[e]:
                continue
            for r in range(e * q, (e + 1) * q):
                for a in range(3):
                    points[k, a] = regular_points[r, a]
                    s[3 + a, k] = regular_weights[r] * f[e, a]
                k += 1
    finish_block(s, k, centre, scale)
    return s


def _correction_loop(target_range):
    """The loop of SingleLayer.evaluate's near-pair corrections over near targets,
    compiled with ``target_range`` = range (serial) or prange (numba threads): target
    j = targets[j] with pairs starts[j]:starts[j + 1] sums over its _target_sources,
    its velocity into velocity[j] (flowviz.kernels.block_sum) or, with ``gradient``,
    its gradient into grad[j] (block_gradient); t holds the targets in the kernels'
    coordinates (x - centre) scale, the sums are in those coordinates (``single``:
    float32 arithmetic)."""

    def corrections(single, x, t, targets, starts, pair_element, polar, skip, on_surface, f,
                    corners, regular_points, regular_weights, mid_points, mid_weights, s_nodes,
                    s_weights, t_nodes, t_weights, centre, scale, gradient, velocity, grad,
                    axes):
        pad = _PAD_SINGLE if single else _PAD_DOUBLE
        for j in target_range(targets.shape[0]):
            i = targets[j]
            s = _target_sources(i, starts[j], starts[j + 1], x, pair_element, polar, skip,
                                on_surface[i], f, corners, regular_points, regular_weights,
                                mid_points, mid_weights, s_nodes, s_weights, t_nodes, t_weights,
                                centre, scale, pad, axes)
            block_into(gradient, velocity, grad, j, t[j], s, single)

    return njit(cache=True, error_model="numpy", parallel=target_range is prange)(corrections)


_CORRECTIONS = {False: _correction_loop(range), True: _correction_loop(prange)}
"""_CORRECTIONS[parallel]: the compiled near-pair correction loop."""


class SingleLayer:
    """Single-layer operator of a flat-triangle mesh with piecewise-constant tractions.

    The one implementation of the near-surface single layer in the package
    (docs/model.md sections 3.5 and 11.2): the swimmer (sperm.hydro.head) and
    flowviz.sources evaluate through `evaluate`. Precomputes the geometry and the
    regular (`rule`) and MID_RULE quadrature points, so that repeated evaluations
    (the swimmer's time step, flowviz frames) pay only for the targets. Rules per
    (target, element) pair by D = |x - centroid| and the longest edge h (module
    docstring): D >= NEAR_FACTOR h the regular rule; POLAR_FACTOR h <= D <
    NEAR_FACTOR h MID_RULE; D < POLAR_FACTOR h the polar-sinh rule `target_rule`,
    which is the singular (Duffy) rule for targets on the element.

    Curved elements (``semi_axes`` given, docs/model.md §3.3): element e is the
    radial projection of flat triangle e onto the ellipsoid of those semi-axes
    (whose vertices must lie on it), the traction constant on it; every rule is
    built on the flat triangle as parameter plane and mapped (element_quadrature,
    target_rule). The near-pair search still uses the flat centroids and edges.

    Parameters
    ----------
    vertices : (Nv, 3) array; triangles : (Nh, 3) integer array
    rule : name of the regular rule (triangle_rule), default HEAD_RULE; a name
        ending in CURVED_SUFFIX (a run file's head_rule) needs ``semi_axes``
    semi_axes : None (flat triangles, default) or the ellipsoid's (a1, a2, a3)

    Attributes
    ----------
    centroids, normals, edges : (Nh, 3), (Nh, 3), (Nh,) of the flat triangles
    areas : (Nh,) element areas (of the curved elements if curved: the sum of
        the regular rule's weights), the weights of integrals of the traction
    element_centroids : (Nh, 3) int_e y dS / area_e, the torque arms (the flat
        centroids if flat)
    element_normals : (Nh, 3) the unit mean normal int_e n dS / |int_e n dS|
        (the flat normals if flat)
    semi_axes : None or the tuple (a1, a2, a3)
    """

    def __init__(self, vertices, triangles, rule: str = HEAD_RULE, semi_axes=None) -> None:
        rule, curved = head_rule_parts(rule)
        if curved and semi_axes is None:
            raise ValueError(f"rule = {rule + CURVED_SUFFIX!r} needs the ellipsoid's semi_axes")
        self.vertices, self.triangles = _check_mesh(vertices, triangles)
        self.rule = rule
        geometry = triangle_geometry(self.vertices, self.triangles)
        self.centroids = geometry["centroids"]
        self.areas = geometry["areas"]
        self.normals = geometry["normals"]
        self.edges = geometry["edges"]
        self.semi_axes = None if semi_axes is None else tuple(float(a) for a in
                                                              _check_axes(semi_axes))
        self._axes = _FLAT if semi_axes is None else _check_axes(semi_axes)
        if semi_axes is not None:
            level = np.sum((self.vertices / self._axes) ** 2, axis=1)
            if np.abs(level - 1.0).max() > 1e-9:
                raise ValueError("vertices must lie on the ellipsoid of semi_axes for curved "
                                 f"elements (|x|_M - 1 up to {np.abs(level - 1).max():.2g})")
        self.points, self.weights = element_quadrature(self.vertices, self.triangles, rule,
                                                       self.semi_axes)
        self._mid_points, self._mid_weights = element_quadrature(
            self.vertices, self.triangles, MID_RULE, self.semi_axes
        )
        self._corners = self.vertices[self.triangles]
        nh = self.n_triangles
        self._q = self.weights.shape[0] // nh
        self._q_mid = self._mid_weights.shape[0] // nh
        self.element_centroids, self.element_normals = self.centroids, self.normals
        if semi_axes is not None:
            w = self.weights.reshape(nh, -1)
            y = self.points.reshape(nh, -1, 3)
            self.areas = w.sum(axis=1)
            self.element_centroids = np.einsum("eq,eqd->ed", w, y) / self.areas[:, None]
            grad = y / self._axes**2  # the ellipsoid's outward normal direction at y
            n_mean = np.einsum("eq,eqd->ed", w, grad / np.linalg.norm(grad, axis=2)[..., None])
            self.element_normals = n_mean / np.linalg.norm(n_mean, axis=1)[:, None]
        # per element (Nh, q_mid + q, 3): MID_RULE points then regular points, and their
        # weights with the regular ones negated (the MID_RULE correction of one element)
        self._mid_correction = (
            np.concatenate([self._mid_points.reshape(nh, -1, 3), self.points.reshape(nh, -1, 3)],
                           axis=1),
            np.concatenate([self._mid_weights.reshape(nh, -1), -self.weights.reshape(nh, -1)],
                           axis=1),
        )
        # no centroid is near a target farther than _reach from _center
        self._center = self.centroids.mean(axis=0)
        self._reach = float(np.linalg.norm(self.centroids - self._center, axis=1).max()
                            + NEAR_FACTOR * self.edges.max()) * (1.0 + 1e-12)
        # sparse (3 Nh q, 3 Nh) sum over each element's quadrature points with their weights
        q = self._q
        column = 3 * np.arange(nh)[:, None, None] + np.arange(3)[None, None, :]
        self._quadrature_sum = scipy.sparse.csr_matrix(
            (
                np.repeat(self.weights, 3),
                (np.arange(3 * nh * q), np.broadcast_to(column, (nh, q, 3)).ravel()),
            ),
            shape=(3 * nh * q, 3 * nh),
        )

    @property
    def n_triangles(self) -> int:
        """Number of elements Nh."""
        return int(self.triangles.shape[0])

    def _near_pairs(self, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(target, element) pairs, sorted by target, with D < NEAR_FACTOR h; and D / h."""
        kernel = _NEAR_PAIRS[x.shape[0] >= PARALLEL_MIN_TARGETS]
        return kernel(x, self.centroids, self.edges, self._center, self._reach, NEAR_FACTOR)

    def _near_blocks(self, x, pair_target, pair_element, ratio) -> np.ndarray:
        """(P, 3, 3) blocks int_e G(x - y) dS of near pairs: polar-sinh or MID_RULE."""
        blocks = np.empty((pair_target.shape[0], 3, 3))
        polar = ratio < POLAR_FACTOR
        pt, pe = pair_target[polar], pair_element[polar]
        pts, wts, offsets = _rules(x, self._corners, pt, pe, N_ANGULAR, N_RADIAL, self._axes)
        blocks[polar] = _pair_blocks(x, pt, pts, wts, offsets)
        mid = ~polar
        if np.any(mid):
            q = self._q_mid
            pe = pair_element[mid]
            pts = self._mid_points.reshape(-1, q, 3)[pe].reshape(-1, 3)
            wts = self._mid_weights.reshape(-1, q)[pe].reshape(-1)
            offsets = q * np.arange(pe.shape[0] + 1)
            blocks[mid] = _pair_blocks(x, pair_target[mid], pts, wts, offsets)
        return blocks

    def matrix(self, targets) -> np.ndarray:
        """Dense (3M, 3Nh) matrix, block (i, j) = int_{e_j} G(x_i - y) dS(y).

        The boundary-element operator for piecewise-constant tractions (paper
        Eq. (eq:discrBI); docs/model.md section 3).
        """
        x = check_points("targets", targets)
        pair_target, pair_element, ratio = self._near_pairs(x)
        nh, m = self.n_triangles, x.shape[0]
        out = np.empty((3 * m, 3 * nh))
        chunk = max(1, 4_000_000 // (3 * self.points.shape[0]))
        for start in range(0, m, chunk):
            stop = min(m, start + chunk)
            g = stokeslet_matrix(x[start:stop], self.points)
            out[3 * start : 3 * stop] = g @ self._quadrature_sum
        view = out.reshape(m, 3, nh, 3)
        view[pair_target, :, pair_element, :] = self._near_blocks(
            x, pair_target, pair_element, ratio
        )
        return out

    def evaluate(self, targets, tractions, gradient: bool = False, precision: str = "double",
                 parallel: bool = True) -> np.ndarray:
        """u(x_i) = sum_e int_e G(x_i - y) f_e dS(y) at targets (M, 3), or its gradient.

        The single layer of paper Eq. (eq:discrBI) for piecewise-constant tractions
        f (Nh, 3), no 1/(8 pi mu) factor (docs/model.md sections 2, 3.5 and 11.2):
        an (M, 3) array, or with ``gradient`` the (M, 3, 3) array [i, a, b] =
        d u_a / d x_b (flowviz.kernels.stokeslet_gradient_sum). Targets may lie
        anywhere: on the surface (centroids, edges, vertices such as the junction
        pole), close to it, or far. It equals ``matrix(targets) @ f`` to round-off.

        Evaluation by corrections: the regular rule over all elements at all targets
        (one kernel call, ``parallel`` and ``precision`` as in flowviz.kernels);
        then for every near pair (D < NEAR_FACTOR h) its rule (MID_RULE, or the
        polar-sinh rule for D < POLAR_FACTOR h) minus its regular rule, each near
        target's sources built and summed in cache (_target_sources, one loop over
        the near targets, _CORRECTIONS); MID_RULE pairs go element by element
        instead (every pair summing over its element's shared correction sources,
        one segmented call, flowviz.kernels.stokeslet_sum_segments) when fewer
        elements than targets have them (many targets, as on flowviz grids). A
        target within ON_SURFACE times the
        shortest edge of a regular quadrature point (on the surface), where the
        subtraction would cancel catastrophically, takes instead the regular rules
        of its far elements and the rules of its near ones.
        """
        x = check_points("targets", targets)
        f = check_points("tractions", tractions)
        if f.shape[0] != self.n_triangles:
            raise ValueError(
                f"tractions has {f.shape[0]} rows but the mesh has {self.n_triangles} triangles"
            )
        if not isinstance(gradient, bool | np.bool_):
            raise ValueError(f"gradient must be True or False, got {gradient!r}")
        checks.precision(precision)
        if not isinstance(parallel, bool | np.bool_):
            raise ValueError(f"parallel must be True or False, got {parallel!r}")
        kernel = functools.partial(stokeslet_gradient_sum if gradient else stokeslet_sum,
                                   precision=precision)
        segments_kernel = functools.partial(
            stokeslet_gradient_sum_segments if gradient else stokeslet_sum_segments,
            precision=precision, parallel=bool(parallel),
        )
        pair_target, pair_element, ratio = self._near_pairs(x)
        on_surface = self._on_surface(x, pair_target, pair_element, ratio)
        out = np.zeros((x.shape[0], 3, 3) if gradient else (x.shape[0], 3))
        regular = ~on_surface
        if regular.any():
            sources = np.repeat(f, self._q, axis=0) * self.weights[:, None]
            out[regular] = kernel(x[regular], self.points, sources, parallel=bool(parallel))
        if pair_target.size == 0:
            return out
        by_element = (ratio >= POLAR_FACTOR) & ~on_surface[pair_target]
        n_elements = np.count_nonzero(np.bincount(pair_element[by_element]))
        if n_elements < np.count_nonzero(np.bincount(pair_target[by_element])):
            self._add_mid_corrections(x, f, pair_target[by_element], pair_element[by_element],
                                      segments_kernel, out)
        else:
            by_element[:] = False
        self._add_corrections(x, f, pair_target, pair_element, ratio < POLAR_FACTOR, on_surface,
                              by_element, gradient, precision, bool(parallel), out)
        return out

    def __call__(self, targets, tractions, parallel: bool = True) -> np.ndarray:
        """The velocity u at targets (M, 3), an (M, 3) array: ``evaluate(targets, tractions)``."""
        return self.evaluate(targets, tractions, parallel=parallel)

    def _on_surface(self, x, pair_target, pair_element, ratio) -> np.ndarray:
        """Targets within ON_SURFACE * (shortest edge) of a regular quadrature point.

        Only polar pairs are searched: a point of element e lies within 2 h_e / 3 of
        its centroid, so such a target is at D < POLAR_FACTOR h_e from it.
        """
        polar = ratio < POLAR_FACTOR
        pt, pe = pair_target[polar], pair_element[polar]
        own = self.points.reshape(self.n_triangles, self._q, 3)[pe]
        gap2 = np.sum((x[pt, None, :] - own) ** 2, axis=2).min(axis=1, initial=np.inf)
        on_surface = np.zeros(x.shape[0], dtype=bool)
        on_surface[pt[gap2 < (ON_SURFACE * float(self.edges.min())) ** 2]] = True
        return on_surface

    def _add_mid_corrections(self, x, f, pair_target, pair_element, segments_kernel,
                             out) -> None:
        """Add MID_RULE minus the regular rule of MID_RULE pairs (none of their targets on
        the surface): one segmented kernel call, pair p summing over the correction
        sources of its element (segment pair_element[p] of all elements' sources)."""
        points, weights = self._mid_correction
        n_per = weights.shape[1]
        forces = (weights[:, :, None] * f[:, None, :]).reshape(-1, 3)
        offsets = n_per * np.arange(self.n_triangles + 1)
        u = segments_kernel(x[pair_target], points.reshape(-1, 3), forces, offsets,
                            segment=pair_element)
        np.add.at(out, pair_target, u)

    def _add_corrections(self, x, f, pair_target, pair_element, polar, on_surface, skip,
                         gradient, precision, parallel, out) -> None:
        """Add the near-pair corrections of `evaluate`: each near target sums over its
        own correction sources (_target_sources, generated and summed target by target
        in one loop, _CORRECTIONS, so that no rule is stored); pairs ``skip`` are
        corrected by _add_mid_corrections."""
        starts = np.flatnonzero(np.r_[True, pair_target[1:] != pair_target[:-1], True])
        targets = pair_target[starts[:-1]]
        xs = x[targets]
        centre, scale = kernel_frame(xs, self.vertices, precision)
        t = (xs - centre) * scale
        s_nodes, s_weights = _gauss(N_ANGULAR)
        t_nodes, t_weights = _gauss(N_RADIAL)
        velocity = np.empty((0 if gradient else targets.size, 3))
        grad = np.empty((targets.size if gradient else 0, 3, 3))
        _CORRECTIONS[parallel](
            precision == "single", x, t, targets, starts, pair_element, polar, skip, on_surface,
            f, self._corners, self.points, self.weights, self._mid_points, self._mid_weights,
            s_nodes, s_weights, t_nodes, t_weights, centre, scale, gradient, velocity, grad,
            self._axes)
        corr = grad if gradient else velocity
        out[targets] += corr if scale == 1.0 else scale ** (2 if gradient else 1) * corr


def _pair_blocks(targets, pair_target, pts, wts, offsets) -> np.ndarray:
    """(P, 3, 3) blocks sum_k w_k G(x_p - y_k) over each pair's points offsets[p]:offsets[p+1].

    Pairs are sorted by target and every pair owns at least one point; the kernel
    is flowviz.kernels.stokeslet_matrix, one call per target.
    """
    n_pairs = pair_target.shape[0]
    blocks = np.empty((n_pairs, 3, 3))
    if n_pairs == 0:
        return blocks
    first = np.flatnonzero(np.r_[True, pair_target[1:] != pair_target[:-1], True])
    for lo, hi in itertools.pairwise(first):
        sl = slice(offsets[lo], offsets[hi])
        i = pair_target[lo]
        g = stokeslet_matrix(targets[i : i + 1], pts[sl]).reshape(3, -1, 3) * wts[sl, None]
        sums = np.add.reduceat(g, offsets[lo:hi] - offsets[lo], axis=1)
        blocks[lo:hi] = sums.transpose(1, 0, 2)
    return blocks


def single_layer_matrix(targets, vertices, triangles, rule: str = HEAD_RULE,
                        semi_axes=None) -> np.ndarray:
    """Dense (3M, 3Nh) matrix, block (i, j) = int_{e_j} G(x_i - y) dS(y): SingleLayer.matrix."""
    return SingleLayer(vertices, triangles, rule, semi_axes).matrix(targets)


def single_layer(targets, vertices, triangles, tractions, rule: str = HEAD_RULE,
                 parallel: bool = True, semi_axes=None) -> np.ndarray:
    """sum_e int_e G(x_i - y) f_e dS(y) at targets (M, 3), an (M, 3) array: SingleLayer.__call__.

    Accurate for targets on the surface (including vertices and edges), near it
    and far from it; no 1/(8 pi mu) factor. Build a SingleLayer once to evaluate
    the same mesh repeatedly.
    """
    return SingleLayer(vertices, triangles, rule, semi_axes)(targets, tractions,
                                                             parallel=parallel)
