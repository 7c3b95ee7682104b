"""The near-field rules of a run's flow at one instant (docs/model.md §11.2): which targets
are near the body or inside its head, and the flagellum's refined line rule.

- Targets within FLAGELLUM_NEAR panel lengths of the centreline get a refined
  line rule: x_f(s) and f_f(s) are interpolated by cubic splines through the
  grid points, every panel [s_k, s_k+1] gets GAUSS_POINTS Gauss-Legendre points
  ("level 0"), and a panel closer to the target than 2 panel lengths is cut
  into 2^l sub-panels, 2^l >= 2 h / d (h the panel length, d the target's
  distance to the panel's chord), l <= MAX_LEVEL, so that every sub-panel is at
  most half as long as its distance to the target (each (target, panel) pair
  sums over that panel's rule at the pair's level minus its level-0 rule:
  ``base_rule`` and the compiled loop ``LINE_RULE``).
- ``classify_targets`` sorts the targets in one pass: near the flagellum, near the
  head (within the single layer's near zone), in the head's bounding ball or in its
  core (nearer the centre than its distance to the mesh).
- ``inside_mesh``: targets strictly inside the head mesh (winding number 1, farther
  than INSIDE_TOL head radii from its surface); flowviz.sources sets them NaN.

flowviz.sources.InstantFlow applies these rules.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from flowviz.stokes.blocks import block_into, finish_block
from flowviz.stokes.pair_sums import PAD
from flowviz.stokes.stokeslet import check_points
from flowviz.stokes.target_loops import serial_and_parallel

__all__ = [
    "FLAGELLUM_NEAR",
    "GAUSS_POINTS",
    "HEAD_BALL",
    "HEAD_CORE",
    "INSIDE_TOL",
    "LINE_RULE",
    "MAX_LEVEL",
    "NEAR_FLAGELLUM",
    "NEAR_HEAD",
    "base_rule",
    "bounding_ball",
    "classify_targets",
    "inside_mesh",
    "mesh_distance",
    "polyline_balls",
]

#: targets closer than this many panel lengths to the centreline get the refined line rule
FLAGELLUM_NEAR = 3.0
#: Gauss-Legendre points per flagellum (sub-)panel of the refined line rule
GAUSS_POINTS = 6
#: deepest halving of a flagellum panel (sub-panels >= h / 2^MAX_LEVEL)
MAX_LEVEL = 8
#: points within INSIDE_TOL * (head radius) of the head mesh count as on its surface
INSIDE_TOL = 1e-9

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(GAUSS_POINTS)
_PAD_DOUBLE, _PAD_SINGLE = PAD["double"], PAD["single"]


@njit(cache=True, inline="always")
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(cache=True, inline="always")
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, inline="always")
def _axpy(a, t, b):
    """a + t b."""
    return (a[0] + t * b[0], a[1] + t * b[1], a[2] + t * b[2])


@njit(cache=True, inline="always")
def _row(arr, i):
    return (arr[i, 0], arr[i, 1], arr[i, 2])


@njit(cache=True, error_model="numpy")
def _triangle_distance(p, a, b, c):
    """Distance from p to the triangle (a, b, c) (Ericson, Real-Time Collision Detection 5.1.5).

    Points are 3-tuples (no array temporaries in the loops that call this).
    """
    ab = _sub(b, a)
    ac = _sub(c, a)
    ap = _sub(p, a)
    d1 = _dot(ab, ap)
    d2 = _dot(ac, ap)
    if d1 <= 0.0 and d2 <= 0.0:
        q = a
    else:
        bp = _sub(p, b)
        d3 = _dot(ab, bp)
        d4 = _dot(ac, bp)
        cp = _sub(p, c)
        d5 = _dot(ab, cp)
        d6 = _dot(ac, cp)
        vc = d1 * d4 - d3 * d2
        vb = d5 * d2 - d1 * d6
        va = d3 * d6 - d5 * d4
        if d3 >= 0.0 and d4 <= d3:
            q = b
        elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
            q = _axpy(a, d1 / (d1 - d3), ab)
        elif d6 >= 0.0 and d5 <= d6:
            q = c
        elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
            q = _axpy(a, d2 / (d2 - d6), ac)
        elif va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
            q = _axpy(b, (d4 - d3) / ((d4 - d3) + (d5 - d6)), _sub(c, b))
        else:
            den = 1.0 / (va + vb + vc)
            q = _axpy(_axpy(a, vb * den, ab), vc * den, ac)
    r = _sub(p, q)
    return math.sqrt(_dot(r, r))


@njit(parallel=True, cache=True, error_model="numpy")
def _inside_mesh(targets, corners, tol, out):
    """out[i] = True if targets[i] is inside the closed mesh and farther than tol from it.

    Inside means |sum of the signed solid angles of the triangles| > 2 pi (winding
    number 1, Van Oosterom & Strackee 1983), which holds for either orientation.
    The distance to the surface is computed only for points within a longest edge
    of a vertex (any point within tol of the surface is).
    """
    reach2 = 0.0
    for e in range(corners.shape[0]):
        for j in range(3):
            d = _sub(_row(corners[e], j), _row(corners[e], (j + 1) % 3))
            reach2 = max(reach2, _dot(d, d))
    reach2 = (math.sqrt(reach2) + tol) ** 2
    for i in prange(targets.shape[0]):
        x = _row(targets, i)
        omega = 0.0
        near = False
        for e in range(corners.shape[0]):
            a = _sub(_row(corners[e], 0), x)
            b = _sub(_row(corners[e], 1), x)
            c = _sub(_row(corners[e], 2), x)
            la2 = _dot(a, a)
            near = near or la2 < reach2
            la = math.sqrt(la2)
            lb = math.sqrt(_dot(b, b))
            lc = math.sqrt(_dot(c, c))
            det = a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) + a[2] * (
                b[0] * c[1] - b[1] * c[0]
            )
            den = la * lb * lc + _dot(a, b) * lc + _dot(a, c) * lb + _dot(b, c) * la
            omega += 2.0 * math.atan2(det, den)
        inside = abs(omega) > 2.0 * math.pi
        if inside and near:
            for e in range(corners.shape[0]):
                d = _triangle_distance(x, _row(corners[e], 0), _row(corners[e], 1),
                                       _row(corners[e], 2))
                if d <= tol:
                    inside = False
                    break
        out[i] = inside


@njit(cache=True, error_model="numpy")
def mesh_distance(p, corners):
    """Distance from the point p (3,) to the triangle mesh of corners (Nh, 3, 3)."""
    x = (p[0], p[1], p[2])
    d = np.inf
    for e in range(corners.shape[0]):
        d = min(d, _triangle_distance(x, _row(corners[e], 0), _row(corners[e], 1),
                                      _row(corners[e], 2)))
    return d


def inside_mesh(targets, vertices, triangles, tol: float) -> np.ndarray:
    """Boolean mask of ``targets`` (M, 3) strictly inside a closed triangle mesh.

    Points within ``tol`` of the surface count as outside (on it).
    """
    x = check_points("targets", targets)
    v = check_points("vertices", vertices)
    tri = np.asarray(triangles, dtype=np.int64)
    out = np.zeros(x.shape[0], dtype=np.bool_)
    if tri.shape[0] and x.shape[0]:
        _inside_mesh(x, np.ascontiguousarray(v[tri]), float(tol), out)
    return out


@njit(cache=True, error_model="numpy")
def _segment_distance(p, a, b):
    """Distance from p to the segment [a, b] (3-tuples)."""
    ab = _sub(b, a)
    den = _dot(ab, ab)
    t = 0.0 if den == 0.0 else min(1.0, max(0.0, _dot(_sub(p, a), ab) / den))
    r = _sub(p, _axpy(a, t, ab))
    return math.sqrt(_dot(r, r))


#: segments of the centreline per ball of classify_targets
_BLOCK = 8

#: bits of the target classes of classify_targets
NEAR_FLAGELLUM, NEAR_HEAD, HEAD_BALL, HEAD_CORE = 1, 2, 4, 8


def bounding_ball(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and radius of a ball holding ``points`` (the centre of their bounding box),
    the radius rounded up by 1e-12 relative."""
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    return centre, float(np.linalg.norm(points - centre, axis=1).max()) * (1.0 + 1e-12) + 1e-300


def polyline_balls(nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centres and radii of balls holding the polyline's segments _BLOCK at a time
    (block b: segments b _BLOCK .. (b + 1) _BLOCK - 1), radii rounded up by 1e-12."""
    n_blocks = -(-(nodes.shape[0] - 1) // _BLOCK)
    balls = [bounding_ball(nodes[b * _BLOCK : (b + 1) * _BLOCK + 1]) for b in range(n_blocks)]
    return np.array([c for c, _ in balls]), np.array([r for _, r in balls])


@njit(parallel=True, cache=True, error_model="numpy")
def classify_targets(targets, nodes, centres, radii, whole_centre, whole_radius, near,
              head_centre, head_core, head_radius, head_near, out):
    """out[i] = the class bits of targets[i] (x): NEAR_FLAGELLUM if the distance from x
    to the polyline through nodes is < near, NEAR_HEAD if |x - head_centre| <
    head_near, HEAD_BALL if |x - head_centre| < head_radius, HEAD_CORE if
    |x - head_centre| < head_core; 0 for a far target.

    A target at least ``near`` from the ball (whole_centre, whole_radius) of the
    polyline is not near it; otherwise a block of segments (polyline_balls) whose
    ball is at least ``near`` from the target holds no segment closer than that
    and is skipped (squared distances against (radius + near)^2, enlarged by 1e-12
    relative so that no block with a segment nearer than ``near`` is skipped).
    Negative head_core, head_radius and head_near mean no head.
    """
    n_segments = nodes.shape[0] - 1
    reach2 = (radii + near) ** 2 * (1.0 + 1e-12)
    whole2 = (whole_radius + near) ** 2 * (1.0 + 1e-12)
    for i in prange(targets.shape[0]):
        p = _row(targets, i)
        code = 0
        r = _sub(p, (head_centre[0], head_centre[1], head_centre[2]))
        head_distance = math.sqrt(_dot(r, r))
        if head_distance < head_near:
            code |= NEAR_HEAD
        if head_distance < head_radius:
            code |= HEAD_BALL
        if head_distance < head_core:
            code |= HEAD_CORE
        w = _sub(p, (whole_centre[0], whole_centre[1], whole_centre[2]))
        if _dot(w, w) < whole2:
            hit = False
            for b in range(centres.shape[0]):
                c = _sub(p, _row(centres, b))
                if _dot(c, c) >= reach2[b]:
                    continue
                for k in range(b * _BLOCK, min(n_segments, (b + 1) * _BLOCK)):
                    if _segment_distance(p, _row(nodes, k), _row(nodes, k + 1)) < near:
                        hit = True
                        break
                if hit:
                    code |= NEAR_FLAGELLUM
                    break
        out[i] = code


@njit(cache=True, error_model="numpy", inline="always")
def _level(p, nodes, h, k, cap):
    """Refinement level l of panel k (length h[k]) for the target p: with d the distance
    from p to the panel's chord and ratio = 2 h / d, l = 0 if ratio <= 1, else
    ceil(log2(min(ratio, cap))), cap = 2^MAX_LEVEL (module docstring)."""
    d = _segment_distance(p, _row(nodes, k), _row(nodes, k + 1))
    ratio = 2.0 * h[k] / max(d, 1e-300)
    return math.ceil(math.log2(min(ratio, cap))) if ratio > 1.0 else 0


@njit(cache=True, error_model="numpy")
def _panel_points(coeffs, s, k, level, sign, block, col):
    """Write the GAUSS_POINTS 2^level points of flagellum panel k's rule at ``level`` (its
    2^level equal sub-panels, Gauss-Legendre points on each) into block[:, col:]:
    rows x_f(s) and sign w f_f(s), from the cubic-spline coefficients (n_panels, 4, 6)
    of (x_f, f_f) on [s_k, s_k+1] (value sum_m coeffs[k, m] (s - s_k)^(3 - m)).
    Returns the column after the last point."""
    n_sub = 1 << level
    width = (s[k + 1] - s[k]) / n_sub
    for sub in range(n_sub):
        for g in range(GAUSS_POINTS):
            tau = width * (sub + 0.5 * (_GL_NODES[g] + 1.0))
            weight = sign * 0.5 * width * _GL_WEIGHTS[g]
            for c in range(6):
                value = ((coeffs[k, 0, c] * tau + coeffs[k, 1, c]) * tau
                         + coeffs[k, 2, c]) * tau + coeffs[k, 3, c]
                block[c, col] = value if c < 3 else weight * value
            col += 1
    return col


@njit(cache=True, error_model="numpy")
def base_rule(coeffs, s):
    """The level-0 rule of all panels, (6, GAUSS_POINTS n_panels): panel k in columns
    k GAUSS_POINTS .. (k + 1) GAUSS_POINTS - 1 (_panel_points)."""
    n_panels = s.shape[0] - 1
    block = np.empty((6, GAUSS_POINTS * n_panels))
    col = 0
    for k in range(n_panels):
        col = _panel_points(coeffs, s, k, 0, 1.0, block, col)
    return block


@njit(cache=True, error_model="numpy")
def _line_sources(p, nodes, s, h, coeffs, centres, radii, cap, base, centre, scale, pad):
    """The refinement sources of target p (3,) near the centreline, as one (6, n') array
    in the layout of flowviz.stokes.blocks (coordinates (y - centre) scale, n' a multiple of
    ``pad``, zero-force padding): for every panel of level l > 0 (_level), its rule at
    level l (_panel_points) and its level-0 rule (columns of ``base``) with negated
    forces. A block of segments (polyline_balls) whose ball is at least 2 max(h) from
    p holds no such panel and is skipped. Two passes: count, then fill."""
    n_segments = nodes.shape[0] - 1
    reach = 2.0 * h.max()
    levels = np.zeros(n_segments, np.int64)
    n = 0
    for b in range(centres.shape[0]):
        c = _sub(p, _row(centres, b))
        if math.sqrt(_dot(c, c)) - radii[b] >= reach:
            continue
        for k in range(b * _BLOCK, min(n_segments, (b + 1) * _BLOCK)):
            levels[k] = _level(p, nodes, h, k, cap)
            if levels[k] > 0:
                n += GAUSS_POINTS * ((1 << levels[k]) + 1)
    width = -(-n // pad) * pad
    block = np.empty((6, width))
    col = 0
    for k in range(n_segments):
        if levels[k] == 0:
            continue
        col = _panel_points(coeffs, s, k, levels[k], 1.0, block, col)
        for g in range(k * GAUSS_POINTS, (k + 1) * GAUSS_POINTS):
            for c in range(6):
                block[c, col] = base[c, g] if c < 3 else -base[c, g]
            col += 1
    finish_block(block, col, centre, scale)
    return block


def _line_loop(target_range):
    """The loop of the refined line rule over targets near the centreline, compiled
    (flowviz.stokes.target_loops.serial_and_parallel) with ``target_range`` = range (serial) or
    prange (numba threads): target x[i] sums over
    its _line_sources, its velocity into velocity[i] (flowviz.stokes.blocks.block_sum) or,
    with ``gradient``, its gradient into grad[i] (block_gradient); t holds the targets
    in the kernels' coordinates (x - centre) scale, the sums are in those coordinates
    (``single``: float32 arithmetic)."""

    def line(single, x, t, nodes, s, h, coeffs, centres, radii, cap, base, centre, scale,
             gradient, velocity, grad):
        pad = _PAD_SINGLE if single else _PAD_DOUBLE
        for i in target_range(x.shape[0]):
            block = _line_sources(x[i], nodes, s, h, coeffs, centres, radii, cap, base, centre,
                                  scale, pad)
            block_into(gradient, velocity, grad, i, t[i], block, single)

    return line


LINE_RULE = serial_and_parallel(_line_loop)
"""LINE_RULE[parallel]: the compiled loop of the refined line rule."""
