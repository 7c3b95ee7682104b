"""Quadrature on flat and curved triangles for single-layer (Stokeslet) integrals.

The bottom layer shared by the head's boundary elements (sperm.hydro.head) and
by flowviz's near-head flows, so it imports nothing from ``sperm``. This
module makes quadrature points and weights (docs/model.md, sections 3.3 and
3.5): the symmetric triangle rules, the polar-sinh near-singular rule and the
mapping of both onto curved elements. The single layer that applies them is
flowviz.stokes.single_layer; the rules' names and settings (HEAD_RULE,
RULE_DEGREES, NEAR_FACTOR, ...) are flowviz.stokes.rules.

Curved elements (``semi_axes`` given): the element is the radial projection
P(T) of the flat triangle T onto the ellipsoid sum_i (x_i/a_i)^2 = 1, with
P(p) = p / |p|_M, |p|_M^2 = sum_i (p_i/a_i)^2 (docs/model.md Eq. (3.3c)); every
rule is built on T as parameter plane and mapped: points y = P(p), weights
times the area ratio J(p) = |n . p| |M p| / |p|_M^4 (Eq. (3.3d), n the unit
normal of T, M = diag(a_i^-2)). The vertices of T lie on the ellipsoid, so
neighbouring elements share their curved edges (P of the common flat edge).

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
radial integrand u G(u w) is constant in u and one node is exact. On a curved
element the centre p is the preimage P^-1(y*) of the ellipsoid's point y*
nearest to x, d = |x - y*|, the radial scale d / |DP w| (DP the differential
of P at p, so that r^2 = d^2 + u^2 |DP w|^2 + O(u^3)), and for d = 0 the
radial integrand u G(x - P(p + u w)) J is smooth but not constant: N_RADIAL
Gauss nodes on u in [0, 1]. Errors measured against 24 x 24 nodes: below 1.6e-6
(6 nodes) and 2e-10 (10) on the pole elements of the R_h = 2 head at Nh = 80
and 320, on and off the surface (tests/test_quadrature.py).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
from numba import njit

from flowviz.runfile import checks
from flowviz.stokes.rules import (
    CURVED_SUFFIX,
    HEAD_RULE,
    N_ANGULAR,
    N_RADIAL,
    PANEL,
    head_rule_parts,
)
from flowviz.stokes.stokeslet import check_points

__all__ = [
    "FLAT",
    "PolarRule",
    "check_mesh",
    "element_quadrature",
    "pair_rules",
    "polar_rule",
    "target_rule",
    "target_rule_core",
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

#: the semi-axes of a PolarRule for flat elements
FLAT = np.zeros(3)

#: a target closer to an element's plane than this fraction of its edge is on the plane
_ON_PLANE = 1e-10
#: curved elements: a polar-sinh centre within _SNAP d of a corner is moved onto it
_SNAP = 0.2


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


def check_mesh(vertices, triangles) -> tuple[np.ndarray, np.ndarray]:
    """The vertices (Nv, 3) float64 and triangles (Nh, 3) int64 of a mesh, or ValueError."""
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
    v, t = check_mesh(vertices, triangles)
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
    v, t = check_mesh(vertices, triangles)
    areas = triangle_geometry(v, t)["areas"]
    points = np.matmul(bary, v[t]).reshape(-1, 3)
    weights = (areas[:, None] * w[None, :]).reshape(-1)
    if semi_axes is not None:
        axes = np.array(checks.semi_axes("semi_axes", semi_axes))
        normals = np.repeat(triangle_geometry(v, t)["normals"], bary.shape[0], axis=0)
        _map_to_ellipsoid(points, weights, normals, axes)
    return points, weights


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


class PolarRule(NamedTuple):
    """The settings of the polar-sinh rule on one mesh's elements, one argument of the
    compiled rule (target_rule_core): Gauss-Legendre nodes and weights on [-1, 1] of the
    angular variable s (s_nodes, s_weights) and the radial one t (t_nodes, t_weights),
    the panel length, and the semi-axes of the ellipsoid of curved elements (FLAT:
    flat triangles). Made by :func:`polar_rule`."""

    s_nodes: np.ndarray
    s_weights: np.ndarray
    t_nodes: np.ndarray
    t_weights: np.ndarray
    panel: float
    axes: np.ndarray


def polar_rule(n_angular: int, n_radial: int, axes=None) -> PolarRule:
    """The PolarRule of n_angular x n_radial Gauss nodes per panel of length PANEL, on flat
    triangles (``axes`` None) or on the curved elements of an ellipsoid of semi-axes
    ``axes`` (a (3,) float array of checks.semi_axes)."""
    s_nodes, s_weights = _gauss(n_angular)
    t_nodes, t_weights = _gauss(n_radial)
    return PolarRule(s_nodes, s_weights, t_nodes, t_weights, float(PANEL),
                     FLAT if axes is None else axes)


@njit(cache=True, error_model="numpy")
def target_rule_core(x, a, b, c, rule, pts, wts, k, fill):
    """Polar-sinh rule of triangle (a, b, c) for target x (module docstring), with the
    nodes, panel length and semi-axes of ``rule`` (a PolarRule).

    Writes points and weights into pts[k:], wts[k:] if ``fill``, and returns the
    index after the last point (so a call with fill=False counts the points).
    Gauss-Legendre nodes and weights are given on [-1, 1]; the s and t ranges are
    cut into equal panels no longer than ``rule.panel``, each with all the nodes.

    Curved element (rule.axes[0] > 0: the triangle's radial projection onto the
    ellipsoid of semi-axes ``rule.axes``, docs/model.md §3.5): the rule is built in the
    flat triangle as parameter plane around p = the plane's point on the ray
    through y*, the ellipsoid's point nearest to x, with d = |x - y*| and the
    radial scale d / |DP w| (DP the projection's differential at p); on the
    surface (d = 0) the radial integrand u G(x - P(p + u w)) J is smooth but no
    longer constant and gets the t nodes on u in [0, 1]. Every point p is then
    mapped to P(p) and its weight multiplied by J(p) (Eq. (3.3d)).
    """
    s_nodes, s_weights, t_nodes, t_weights, panel, axes = rule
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
def _pair_rules_core(targets, corners, pair_target, pair_element, rule, offsets, pts, wts,
                     fill):
    """Polar-sinh rules (``rule`` a PolarRule) of (target, element) pairs, counts into
    offsets[1:] or points: with fill=False, offsets[m + 1] receives the size of pair m's
    rule; with fill=True, pair m's points and weights go to pts, wts[offsets[m]:offsets[m + 1]]."""
    for m in range(pair_target.shape[0]):
        e = pair_element[m]
        start = offsets[m] if fill else 0
        end = target_rule_core(targets[pair_target[m]], corners[e, 0], corners[e, 1],
                               corners[e, 2], rule, pts, wts, start, fill)
        if not fill:
            offsets[m + 1] = end


@functools.lru_cache(maxsize=16)
def _gauss(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [-1, 1] (cached; callers must not modify them)."""
    nodes, weights = np.polynomial.legendre.leggauss(n)
    return nodes.astype(np.float64), weights.astype(np.float64)


def pair_rules(targets, corners, pair_target, pair_element, rule: PolarRule):
    """Points (K, 3), weights (K,) and offsets (P + 1,) of the pairs' polar-sinh rules (for
    the dense matrix and target_rule; SingleLayer.evaluate makes them target by target)."""
    offsets = np.zeros(pair_target.shape[0] + 1, dtype=np.int64)
    args = (targets, corners, pair_target, pair_element, rule)
    _pair_rules_core(*args, offsets, np.empty((0, 3)), np.empty(0), False)
    offsets = np.cumsum(offsets)
    pts = np.empty((offsets[-1], 3))
    wts = np.empty(offsets[-1])
    _pair_rules_core(*args, offsets, pts, wts, True)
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
    axes = None if semi_axes is None else np.array(checks.semi_axes("semi_axes", semi_axes))
    x = check_points("target", np.reshape(np.asarray(target, dtype=np.float64), (1, 3)))
    tri = check_points("corners", corners)
    checks.shape("corners", tri, (3, 3))
    triangle_geometry(tri, np.array([[0, 1, 2]]))
    zero = np.zeros(1, np.int64)
    pts, wts, _ = pair_rules(x, tri[None], zero, zero, polar_rule(n_angular, n_radial, axes))
    return pts, wts
