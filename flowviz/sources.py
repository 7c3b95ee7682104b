"""The sources of a run's flow at one saved instant, and their velocity and gradient.

The flow of the paper's section "Flow fields" (docs/model.md §11.1),

    u(x, t) = (xi_perp / Sp^4) [ int_0^1 G(x - x_f(s)) f_f(s) ds
                                 + int_head G(x - y) f_h(y) dS(y) ],

with G the Stokeslet of flowviz.stokes.stokeslet (no 1/(8 pi)), f_f the flagellum's
force per length and f_h the head's piecewise-constant tractions, both on the
fluid, in the lab frame. The head's lab vertices are head_center + R(head_angle)
head_vertices (R the rotation about e_z, head_vertices in the body frame).

Quadrature (docs/model.md §11.2):

- far from the body, the flagellum integral uses the run's own weights
  ``s_weight`` at the grid points, and the head integral the element rule
  ``head_rule`` of the run (flowviz.stokes.quadrature.element_quadrature), on the
  curved elements (the triangles' radial projections onto the spheroid
  ``head_semi_axes``) when head_rule ends in CURVED_SUFFIX, as the swimmer's
  runs do, and on the flat triangles otherwise;
- targets within FLAGELLUM_NEAR panel lengths of the centreline get a refined
  line rule: x_f(s) and f_f(s) are interpolated by cubic splines through the
  grid points, every panel [s_k, s_k+1] gets GAUSS_POINTS Gauss-Legendre points
  ("level 0"), and a panel closer to the target than 2 panel lengths is cut
  into 2^l sub-panels, 2^l >= 2 h / d (h the panel length, d the target's
  distance to the panel's chord), l <= MAX_LEVEL, so that every sub-panel is at
  most half as long as its distance to the target (each (target, panel) pair
  sums over that panel's rule at the pair's level minus its level-0 rule, one
  segment per (panel, level) in use, all pairs in one segmented kernel call,
  flowviz.stokes.sums.stokeslet_sum_segments);
- targets near the head (within NEAR_FACTOR longest edges of its bounding
  sphere) get the whole head term from flowviz.stokes.single_layer.SingleLayer.evaluate,
  the package's one near-surface single layer (polar-sinh rule for D <
  POLAR_FACTOR h, MID_RULE for D < NEAR_FACTOR h), velocity and gradient alike.
  One SingleLayer is built in the body frame per head mesh and shared by all
  instants (``body_layer``): targets x -> R^T (x - c), tractions f -> R^T f,
  velocities u -> R u and gradients G -> R G R^T (c = head_center,
  R = R(head_angle));
- targets strictly inside the head mesh (winding number 1, farther than
  INSIDE_TOL head radii from its surface) are NaN; targets nearer the head
  centre than its distance to the mesh (less that tolerance) are inside
  without the winding-number sum when the centre is.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import xarray as xr
from numba import njit, prange
from scipy.interpolate import CubicSpline

from flowviz.runfile import checks
from flowviz.runfile.contract import rotation_z
from flowviz.stokes.blocks import block_into, finish_block, kernel_frame
from flowviz.stokes.pair_sums import PAD
from flowviz.stokes.rules import head_rule_parts
from flowviz.stokes.single_layer import SingleLayer
from flowviz.stokes.stokeslet import check_points
from flowviz.stokes.sums import stokeslet_gradient_sum, stokeslet_sum
from flowviz.stokes.target_loops import serial_and_parallel

__all__ = [
    "FLAGELLUM_NEAR",
    "GAUSS_POINTS",
    "INSIDE_TOL",
    "MAX_LEVEL",
    "Instant",
    "InstantFlow",
    "body_layer",
    "head_semi_axes",
    "inside_mesh",
    "instant",
]

#: targets closer than this many panel lengths to the centreline get the refined line rule
FLAGELLUM_NEAR = 3.0
#: Gauss-Legendre points per flagellum (sub-)panel of the refined line rule
GAUSS_POINTS = 6
#: deepest halving of a flagellum panel (sub-panels >= h / 2^MAX_LEVEL)
MAX_LEVEL = 8
#: points within INSIDE_TOL * (head radius) of the head mesh count as on its surface
INSIDE_TOL = 1e-9

#: kernel calls with fewer target-source pairs than this run serially
_PARALLEL_PAIRS = 1_000_000

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(GAUSS_POINTS)
_PAD_DOUBLE, _PAD_SINGLE = PAD["double"], PAD["single"]


@dataclass(frozen=True)
class Instant:
    """The sources of one saved instant, lab frame (docs/model.md §11.1).

    prefactor is xi_perp / Sp^4; the head arrays are empty for a run without a head.
    head_vertices are in the lab frame, head_body_vertices in the body frame
    (head_vertices = head_center + head_body_vertices R(head_angle)^T).
    """

    time: float
    prefactor: float
    s: np.ndarray
    s_weight: np.ndarray
    x: np.ndarray
    f_flagellum: np.ndarray
    head_center: np.ndarray
    head_vertices: np.ndarray
    head_triangles: np.ndarray
    f_head: np.ndarray
    head_rule: str
    head_angle: float
    head_body_vertices: np.ndarray
    head_semi_axes: tuple[float, float, float] | None = None


def instant(ds: xr.Dataset, index: int) -> Instant:
    """The sources of saved instant ``index`` of a run Dataset (checked by
    flowviz.runfile.reader.open_run).

    Only that instant's records are read, so a lazily opened file is never
    loaded whole.
    """
    if "s" not in ds.coords:
        raise ValueError("the run has no coordinate variable s (arc length of the grid points)")
    frame = ds.isel(time=index)
    angle = float(frame["head_angle"])
    center = np.asarray(frame["head_center"].values, dtype=float)
    body = np.asarray(ds["head_vertices"].values, dtype=float).reshape(-1, 3)
    out = Instant(
        time=float(frame["time"]),
        prefactor=float(ds.attrs["xi_perp"]) / float(ds.attrs["Sp"]) ** 4,
        s=np.asarray(ds["s"].values, dtype=float),
        s_weight=np.asarray(ds["s_weight"].values, dtype=float),
        x=np.asarray(frame["x"].values, dtype=float),
        f_flagellum=np.asarray(frame["f_flagellum"].values, dtype=float),
        head_center=center,
        head_vertices=center + body @ rotation_z(angle).T,
        head_triangles=np.asarray(ds["head_triangles"].values).astype(np.int64).reshape(-1, 3),
        f_head=np.asarray(frame["f_head"].values, dtype=float).reshape(-1, 3),
        head_rule=str(ds.attrs["head_rule"]),
        head_angle=angle,
        head_body_vertices=body,
        head_semi_axes=head_semi_axes(ds.attrs),
    )
    for name in ("s_weight", "x", "f_flagellum", "head_vertices", "f_head"):
        if not np.all(np.isfinite(getattr(out, name))):
            raise ValueError(f"run record {name} at time {out.time!r} holds NaN or inf")
    if out.s.size < 2 or np.any(np.diff(out.s) <= 0):
        raise ValueError("run coordinate s must hold at least 2 increasing arc lengths")
    return out


# -- geometry kernels ----------------------------------------------------------------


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
def _mesh_distance(p, corners):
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


#: segments of the centreline per ball of _classify
_BLOCK = 8

#: bits of the target classes of _classify
_NEAR_FLAGELLUM, _NEAR_HEAD, _HEAD_BALL, _HEAD_CORE = 1, 2, 4, 8


def _ball(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and radius of a ball holding ``points`` (the centre of their bounding box),
    the radius rounded up by 1e-12 relative."""
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    return centre, float(np.linalg.norm(points - centre, axis=1).max()) * (1.0 + 1e-12) + 1e-300


def _polyline_balls(nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centres and radii of balls holding the polyline's segments _BLOCK at a time
    (block b: segments b _BLOCK .. (b + 1) _BLOCK - 1), radii rounded up by 1e-12."""
    n_blocks = -(-(nodes.shape[0] - 1) // _BLOCK)
    balls = [_ball(nodes[b * _BLOCK : (b + 1) * _BLOCK + 1]) for b in range(n_blocks)]
    return np.array([c for c, _ in balls]), np.array([r for _, r in balls])


@njit(parallel=True, cache=True, error_model="numpy")
def _classify(targets, nodes, centres, radii, whole_centre, whole_radius, near,
              head_centre, head_core, head_radius, head_near, out):
    """out[i] = the class bits of targets[i] (x): _NEAR_FLAGELLUM if the distance from x
    to the polyline through nodes is < near, _NEAR_HEAD if |x - head_centre| <
    head_near, _HEAD_BALL if |x - head_centre| < head_radius, _HEAD_CORE if
    |x - head_centre| < head_core; 0 for a far target.

    A target at least ``near`` from the ball (whole_centre, whole_radius) of the
    polyline is not near it; otherwise a block of segments (_polyline_balls) whose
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
            code |= _NEAR_HEAD
        if head_distance < head_radius:
            code |= _HEAD_BALL
        if head_distance < head_core:
            code |= _HEAD_CORE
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
                    code |= _NEAR_FLAGELLUM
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
def _base_rule(coeffs, s):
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
    forces. A block of segments (_polyline_balls) whose ball is at least 2 max(h) from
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


_LINE = serial_and_parallel(_line_loop)
"""_LINE[parallel]: the compiled loop of the refined line rule."""


def head_semi_axes(attrs) -> tuple[float, float, float] | None:
    """The head's semi-axes (a1, a2, a3) for a run whose head_rule names curved elements
    (flowviz.stokes.rules.head_rule_parts: the elements are the triangles' radial
    projections onto that spheroid, docs/model.md §3.3), else None (flat triangles)."""
    if "head_rule" not in attrs or not head_rule_parts(str(attrs["head_rule"]))[1]:
        return None
    if "head_semi_axes" not in attrs:
        raise ValueError(f"run attribute head_rule = {attrs['head_rule']!r} (curved head "
                         "elements) needs the attribute head_semi_axes")
    return checks.semi_axes("run attribute head_semi_axes",
                            np.ravel(attrs["head_semi_axes"]))


@functools.lru_cache(maxsize=4)
def _layer_of(vertices: bytes, triangles: bytes, rule: str,
              semi_axes: tuple[float, float, float] | None) -> SingleLayer:
    return SingleLayer(np.frombuffer(vertices).reshape(-1, 3),
                       np.frombuffer(triangles, dtype=np.int64).reshape(-1, 3), rule, semi_axes)


def body_layer(inst: Instant) -> SingleLayer:
    """The flowviz.stokes.single_layer.SingleLayer of an instant's head in the body frame.

    Cached by mesh, rule and semi-axes, so that all instants of a run share one
    (its precomputed quadrature points); docs/model.md §11.2. Curved elements for
    a head_rule ending in CURVED_SUFFIX (the swimmer's runs), flat triangles else.
    """
    vertices = np.ascontiguousarray(inst.head_body_vertices, dtype=np.float64)
    triangles = np.ascontiguousarray(inst.head_triangles, dtype=np.int64)
    return _layer_of(vertices.tobytes(), triangles.tobytes(), inst.head_rule,
                     inst.head_semi_axes)


class InstantFlow:
    """Velocity and velocity gradient of the flow of one instant at any targets.

    Both are the lab-frame fluid velocity u of docs/model.md §11.1 (with its
    prefactor xi_perp / Sp^4) and its gradient [i, a, b] = d u_a / d x_b, the
    latter from flowviz.stokes.sums.stokeslet_gradient_sum (the analytic gradient
    of the Stokeslet). Quadrature as in the module docstring; NaN inside the head.
    """

    def __init__(self, inst: Instant):
        self.inst = inst
        s, x, f = inst.s, inst.x, inst.f_flagellum
        # flagellum, far rule: the run's own weights at the grid points
        self._far_flag = (x, f * inst.s_weight[:, None])
        self._nodes = np.ascontiguousarray(x)
        self._h = np.diff(s)
        # x_f and f_f interpolated together by cubic splines (columns x, y, z, f_x, f_y,
        # f_z), panel k's coefficients in self._coeffs[k] (_panel_points)
        spline = CubicSpline(s, np.concatenate([x, f], axis=1), axis=0)
        self._coeffs = np.ascontiguousarray(np.moveaxis(spline.c, 0, 1))
        # level 0: GAUSS_POINTS per panel, panel k owning columns k q .. k q + q - 1
        self._base_block = _base_rule(self._coeffs, s)
        self._base = (np.ascontiguousarray(self._base_block[:3].T),
                      np.ascontiguousarray(self._base_block[3:].T))
        self._near_flag = FLAGELLUM_NEAR * float(self._h.max())
        self._balls = (*_polyline_balls(self._nodes), *_ball(self._nodes))
        # head: the body-frame single layer, its rotation and its regular rule in the lab
        self.has_head = inst.head_triangles.shape[0] > 0
        if self.has_head:
            self._layer = layer = body_layer(inst)
            self._rotation = rotation_z(inst.head_angle)
            far_points = inst.head_center + layer.points @ self._rotation.T
            q = layer.weights.size // layer.n_triangles
            self._far_head = (far_points,
                              np.repeat(inst.f_head, q, axis=0) * layer.weights[:, None])
            self._f_head_body = inst.f_head @ self._rotation
            self._radius = float(np.max(np.linalg.norm(inst.head_vertices - inst.head_center,
                                                       axis=1)))
            self._near_head = self._radius + layer.near.near_factor * float(layer.edges.max())
            # no surface point is nearer the centre than its distance to the mesh: if the
            # centre is inside, so is every target nearer it than that distance - tol
            tol = INSIDE_TOL * self._radius
            corners = np.ascontiguousarray(inst.head_vertices[inst.head_triangles])
            centre_inside = inside_mesh(inst.head_center[None], inst.head_vertices,
                                        inst.head_triangles, tol)[0]
            self._core = (_mesh_distance(inst.head_center, corners) - tol if centre_inside
                          else -1.0)
        else:
            self._core = self._radius = self._near_head = -1.0

    # -- flagellum ---------------------------------------------------------------
    def _flagellum_near(self, x: np.ndarray, kernel, gradient: bool, precision: str) -> np.ndarray:
        """Refined line rule at targets x near the centreline (module docstring): the
        level-0 rule of all panels (one kernel call) plus every target's refinement
        sources (_line_sources, generated and summed target by target, _LINE)."""
        out = kernel(x, *self._base)
        centre, scale = kernel_frame(x, self._base[0], precision)
        t = (x - centre) * scale
        velocity = np.empty((0 if gradient else x.shape[0], 3))
        grad = np.empty((x.shape[0] if gradient else 0, 3, 3))
        parallel = x.shape[0] * self._base[0].shape[0] > _PARALLEL_PAIRS
        _LINE[parallel](precision == "single", x, t, self._nodes, self.inst.s, self._h,
                        self._coeffs, *self._balls[:2], 2.0**MAX_LEVEL, self._base_block,
                        centre, scale, gradient, velocity, grad)
        refinement = grad if gradient else velocity
        out += refinement if scale == 1.0 else scale ** (2 if gradient else 1) * refinement
        return out

    # -- head --------------------------------------------------------------------
    def _classes(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Masks of the targets near the flagellum and near the head (module docstring),
        and of those strictly inside the head (excluded from both): inside_mesh for the
        targets in the head's bounding sphere but not in its core (__init__)."""
        codes = np.empty(x.shape[0], dtype=np.int8)
        _classify(x, self._nodes, *self._balls, self._near_flag, self.inst.head_center,
                  self._core, self._radius, self._near_head, codes)
        inside = (codes & _HEAD_CORE) != 0
        if self.has_head:
            cand = np.flatnonzero((codes & (_HEAD_BALL | _HEAD_CORE)) == _HEAD_BALL)
            inside[cand] = inside_mesh(
                x.take(cand, axis=0), self.inst.head_vertices, self.inst.head_triangles,
                INSIDE_TOL * self._radius,
            )
        near_f = ((codes & _NEAR_FLAGELLUM) != 0) & ~inside
        near_h = ((codes & _NEAR_HEAD) != 0) & ~inside
        return near_f, near_h, inside

    def _head_near(self, x: np.ndarray, gradient: bool, precision: str) -> np.ndarray:
        """Head term at targets near the head: SingleLayer.evaluate in the body frame
        (module docstring), rotated back to the lab frame."""
        layer, rot = self._layer, self._rotation
        parallel = x.shape[0] * layer.points.shape[0] > _PARALLEL_PAIRS
        out = layer.evaluate((x - self.inst.head_center) @ rot, self._f_head_body,
                             gradient=gradient, precision=precision, parallel=parallel)
        return rot @ out @ rot.T if gradient else out @ rot.T

    # -- public ------------------------------------------------------------------
    def _evaluate(self, targets, precision: str, gradient: bool) -> np.ndarray:
        x = check_points("targets", targets)
        checks.precision(precision)
        kernel_fn = stokeslet_gradient_sum if gradient else stokeslet_sum

        def kernel(t, p, f):
            # small sums run serially: a parallel launch costs more than it saves
            parallel = t.shape[0] * p.shape[0] > _PARALLEL_PAIRS
            return kernel_fn(t, p, f, precision=precision, parallel=parallel)

        shape = (x.shape[0], 3, 3) if gradient else (x.shape[0], 3)
        out = np.full(shape, np.nan)
        near_f, near_h, inside = self._classes(x)
        rest = np.flatnonzero(~(inside | near_f | near_h))
        far_sources = [self._far_flag] + ([self._far_head] if self.has_head else [])
        pts = np.concatenate([p for p, _ in far_sources])
        frc = np.concatenate([f for _, f in far_sources])
        if rest.size:
            out[rest] = kernel(x.take(rest, axis=0), pts, frc)
        for mask, flag_near in ((near_f, True), (near_h & ~near_f, False)):
            if not mask.any():
                continue
            xs = x[mask]
            flag = (self._flagellum_near(xs, kernel, gradient, precision) if flag_near
                    else kernel(xs, *self._far_flag))
            out[mask] = flag
        if self.has_head:
            head_far = near_f & ~near_h
            if head_far.any():
                out[head_far] += kernel(x[head_far], *self._far_head)
            if near_h.any():
                xs = x[near_h]
                out[near_h] += self._head_near(xs, gradient, precision)
        out *= self.inst.prefactor
        return out

    def velocity(self, targets, precision: str = "double") -> np.ndarray:
        """u at targets (M, 3): an (M, 3) array, NaN inside the head."""
        return self._evaluate(targets, precision, gradient=False)

    def gradient(self, targets, precision: str = "double") -> np.ndarray:
        """grad u at targets (M, 3): (M, 3, 3), [i, a, b] = d u_a / d x_b, NaN inside the head."""
        return self._evaluate(targets, precision, gradient=True)
