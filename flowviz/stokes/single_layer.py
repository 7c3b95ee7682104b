"""The single layer of a triangulated surface with piecewise-constant tractions.

`SingleLayer` is the package's one evaluation of the single layer (Stokeslet
integral) over flat or curved triangular elements at arbitrary targets (on the
surface, near it, far), velocity and gradient, and its dense matrix: used by
the swimmer's head (sperm.hydro.head) and by flowviz's near-head flows
(flowviz.sources); docs/model.md sections 3.3, 3.5 and 11.2. The rules it
applies per (target, element) pair, the triangle rules, the polar-sinh
near-singular rule and the curved elements' mapping, are flowviz.stokes.quadrature's;
their settings (NEAR_FACTOR, POLAR_FACTOR, N_ANGULAR, N_RADIAL, ...) are the layer's
`NearRule` (flowviz.stokes.rules), fixed when it is built.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np
import scipy.sparse
from numba import njit

from flowviz.runfile import checks
from flowviz.stokes.kernels import (
    EXTENT_MAX,
    PAD,
    PackedPoints,
    _abs_max,
    _fill_forces,
    _pack_segments,
    block_into,
    check_points,
    double_exact,
    finish_block,
    kernel_frame,
    serial_and_parallel,
    serial_segments_sum,
    serial_sum,
    stokeslet_gradient_sum,
    stokeslet_gradient_sum_segments,
    stokeslet_matrix,
    stokeslet_sum,
    stokeslet_sum_packed,
    stokeslet_sum_segments,
)
from flowviz.stokes.quadrature import (
    _FLAT,
    _check_mesh,
    _gauss,
    _rules,
    _target_rule_core,
    element_quadrature,
    triangle_geometry,
)
from flowviz.stokes.rules import CURVED_SUFFIX, HEAD_RULE, PANEL, NearRule, head_rule_parts

__all__ = [
    "PARALLEL_MIN_TARGETS",
    "SingleLayer",
    "single_layer",
    "single_layer_matrix",
    "velocity_serial",
]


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
    """The near-pair search with ``target_range`` = range (serial) or prange
    (flowviz.stokes.kernels.serial_and_parallel compiles both)."""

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

    return near_pair_kernel


#: _NEAR_PAIRS[parallel]: numba threads pay off from this many targets (flow fields);
#: the swimmer's per-step searches (~100 targets) stay serial, since a parallel region
#: inside every step costs wake-ups and, on a loaded machine, waits for descheduled threads
_NEAR_PAIRS = serial_and_parallel(_near_pair_loop)
PARALLEL_MIN_TARGETS = 4096


@njit(cache=True, error_model="numpy")
def _target_sources(i, lo, hi, x, pair_element, polar, skip, surface, f, corners,
                    regular_points, regular_weights, mid_points, mid_weights, s_nodes, s_weights,
                    t_nodes, t_weights, centre, scale, pad, axes):
    """The near-pair correction sources of target x[i] (its pairs lo:hi) for
    SingleLayer.evaluate, as one (6, n') array in the layout of flowviz.stokes.kernels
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
    with ``target_range`` = range (serial) or prange (numba threads; compiled by
    flowviz.stokes.kernels.serial_and_parallel): target
    j = targets[j] with pairs starts[j]:starts[j + 1] sums over its _target_sources,
    its velocity into velocity[j] (flowviz.stokes.kernels.block_sum) or, with ``gradient``,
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

    return corrections


_CORRECTIONS = serial_and_parallel(_correction_loop)
"""_CORRECTIONS[parallel]: the compiled near-pair correction loop."""
_NEAR_PAIRS_SERIAL, _CORRECTIONS_SERIAL = _NEAR_PAIRS[False], _CORRECTIONS[False]


@njit(cache=True, error_model="numpy")
def velocity_serial(x, f, exact, out, centroids, edges, center, reach, near_factor,
                     polar_factor, limit2, points, packed, weights, q, corners, mid_points,
                     mid_weights, correction_points, correction_weights, s_nodes, s_weights,
                     t_nodes, t_weights, axes):
    """SingleLayer.evaluate's velocity in double precision, serial, in one compiled call
    (the swimmer's u^d, docs/model.md §7.4): the same steps and primitives in the same
    order, so the same numbers to the last bit. x (M, 3) targets and f (Nh, 3) tractions,
    checked by the caller, all coordinates below 2^50 (kernel scale 1); ``exact`` the
    double kernel (flowviz.stokes.kernels.double_exact); out (M, 3) receives u. The other
    arguments are SingleLayer._serial_plan's."""
    m, nh = x.shape[0], f.shape[0]
    pair_target, pair_element, ratio = _NEAR_PAIRS_SERIAL(x, centroids, edges, center, reach,
                                                          near_factor)
    polar = ratio < polar_factor
    on_surface = _on_surface_loop(x, points, q, pair_target, pair_element, polar, limit2)
    s = packed.copy()
    _fill_forces(s, _element_sources(f, weights, q))
    n_regular = m - np.count_nonzero(on_surface)
    if n_regular == m:
        serial_sum(x, s, out, exact)
    else:  # targets on the surface take the rules of their far elements instead
        regular = np.empty(n_regular, np.int64)
        k = 0
        for i in range(m):
            if not on_surface[i]:
                regular[k] = i
                k += 1
        u = np.empty((n_regular, 3))
        serial_sum(x[regular], s, u, exact)
        out[:] = 0.0
        for k in range(n_regular):
            out[regular[k]] = u[k]
    if pair_target.size == 0:
        return
    by_element = _mid_by_element(pair_target, pair_element, polar, on_surface, m, nh)
    if by_element.any():  # SingleLayer._add_mid_corrections
        n_per = correction_weights.shape[1]
        forces = np.empty((nh * n_per, 3))
        for e in range(nh):
            for k in range(n_per):
                for a in range(3):
                    forces[e * n_per + k, a] = correction_weights[e, k] * f[e, a]
        b, packed_offsets = _pack_segments(correction_points, forces,
                                           n_per * np.arange(nh + 1), _PAD_DOUBLE,
                                           np.zeros(3), 1.0)
        pairs = np.nonzero(by_element)[0]
        u = np.zeros((pairs.size, 3))
        serial_segments_sum(x[pair_target[pairs]], b, packed_offsets, pair_element[pairs], u,
                            exact)
        for k in range(pairs.size):
            out[pair_target[pairs[k]]] += u[k]
    starts = _group_starts(pair_target)  # SingleLayer._add_corrections
    targets = pair_target[starts[:-1]]
    t = x[targets]
    velocity = np.empty((targets.size, 3))
    _CORRECTIONS_SERIAL(False, x, t, targets, starts, pair_element, polar, by_element,
                        on_surface, f, corners, points, weights, mid_points, mid_weights,
                        s_nodes, s_weights, t_nodes, t_weights, np.zeros(3), 1.0, False,
                        velocity, np.empty((0, 3, 3)), axes)
    for k in range(targets.size):
        out[targets[k]] += velocity[k]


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
    near : the near-field settings, a NearRule (default: the package's, NearRule())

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
    near : the NearRule
    """

    def __init__(self, vertices, triangles, rule: str = HEAD_RULE, semi_axes=None,
                 near: NearRule | None = None) -> None:
        near = NearRule() if near is None else near
        if not isinstance(near, NearRule):
            raise ValueError(f"near must be a NearRule, got {near!r}")
        self.near = near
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
        self.semi_axes = None if semi_axes is None else checks.semi_axes("semi_axes", semi_axes)
        self._axes = _FLAT if semi_axes is None else np.array(self.semi_axes)
        if semi_axes is not None:
            level = np.sum((self.vertices / self._axes) ** 2, axis=1)
            if np.abs(level - 1.0).max() > 1e-9:
                raise ValueError("vertices must lie on the ellipsoid of semi_axes for curved "
                                 f"elements (|x|_M - 1 up to {np.abs(level - 1).max():.2g})")
        self.points, self.weights = element_quadrature(self.vertices, self.triangles, rule,
                                                       self.semi_axes)
        self._mid_points, self._mid_weights = element_quadrature(
            self.vertices, self.triangles, near.mid_rule, self.semi_axes
        )
        self._corners = self.vertices[self.triangles]
        self._packed_points = PackedPoints(self.points)  # the regular rule's, packed once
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
        self._correction_points = np.ascontiguousarray(self._mid_correction[0].reshape(-1, 3))
        self._shortest_edge = float(self.edges.min())  # the scale of the on-surface test
        # no centroid is near a target farther than _reach from _center
        self._center = self.centroids.mean(axis=0)
        self._reach = float(np.linalg.norm(self.centroids - self._center, axis=1).max()
                            + near.near_factor * self.edges.max()) * (1.0 + 1e-12)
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
        return kernel(x, self.centroids, self.edges, self._center, self._reach,
                      self.near.near_factor)

    def _near_blocks(self, x, pair_target, pair_element, ratio) -> np.ndarray:
        """(P, 3, 3) blocks int_e G(x - y) dS of near pairs: polar-sinh or MID_RULE."""
        blocks = np.empty((pair_target.shape[0], 3, 3))
        polar = ratio < self.near.polar_factor
        pt, pe = pair_target[polar], pair_element[polar]
        pts, wts, offsets = _rules(x, self._corners, pt, pe, self.near.n_angular,
                                   self.near.n_radial, self._axes)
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
        d u_a / d x_b (flowviz.stokes.kernels.stokeslet_gradient_sum). Targets may lie
        anywhere: on the surface (centroids, edges, vertices such as the junction
        pole), close to it, or far. It equals ``matrix(targets) @ f`` to round-off.

        Evaluation by corrections: the regular rule over all elements at all targets
        (one kernel call, ``parallel`` and ``precision`` as in flowviz.stokes.kernels);
        then for every near pair (D < NEAR_FACTOR h) its rule (MID_RULE, or the
        polar-sinh rule for D < POLAR_FACTOR h) minus its regular rule, each near
        target's sources built and summed in cache (_target_sources, one loop over
        the near targets, _CORRECTIONS); MID_RULE pairs go element by element
        instead (every pair summing over its element's shared correction sources,
        one segmented call, flowviz.stokes.kernels.stokeslet_sum_segments) when fewer
        elements than targets have them (many targets, as on flowviz grids). A
        target within ON_SURFACE times the
        shortest edge of a regular quadrature point (on the surface), where the
        subtraction would cancel catastrophically, takes instead the regular rules
        of its far elements and the rules of its near ones.

        The serial double-precision velocity (``parallel=False``, as in the swimmer's
        time step) runs these steps in one compiled call, `velocity_serial` with
        :meth:`serial_plan`, which the swimmer's u^d calls too (docs/model.md §7.4).
        """
        x = check_points("targets", targets)
        f = check_points("tractions", tractions)
        if f.shape[0] != self.n_triangles:
            raise ValueError(
                f"tractions has {f.shape[0]} rows but the mesh has {self.n_triangles} triangles"
            )
        checks.boolean("gradient", gradient)
        checks.precision(precision)
        checks.boolean("parallel", parallel)
        if not (gradient or parallel) and precision == "double" and _abs_max(x) <= EXTENT_MAX:
            out = np.empty((x.shape[0], 3))
            velocity_serial(x, f, double_exact(), out, *self.serial_plan())
            return out
        kernel = functools.partial(stokeslet_gradient_sum if gradient else stokeslet_sum,
                                   precision=precision)
        segments_kernel = functools.partial(
            stokeslet_gradient_sum_segments if gradient else stokeslet_sum_segments,
            precision=precision, parallel=bool(parallel),
        )
        pair_target, pair_element, ratio = self._near_pairs(x)
        on_surface = self._on_surface(x, pair_target, pair_element, ratio)
        sources = _element_sources(f, self.weights, self._q)

        def regular_rule(xr):
            if gradient or precision != "double":
                return kernel(xr, self.points, sources, parallel=bool(parallel))
            return stokeslet_sum_packed(xr, self._packed_points, sources, parallel=bool(parallel))

        if not on_surface.any():
            out = regular_rule(x)
        else:
            out = np.zeros((x.shape[0], 3, 3) if gradient else (x.shape[0], 3))
            regular = ~on_surface
            if regular.any():
                out[regular] = regular_rule(x[regular])
        if pair_target.size == 0:
            return out
        polar = ratio < self.near.polar_factor
        by_element = _mid_by_element(pair_target, pair_element, polar, on_surface,
                                     x.shape[0], self.n_triangles)
        if by_element.any():
            self._add_mid_corrections(x, f, pair_target[by_element], pair_element[by_element],
                                      segments_kernel, out)
        self._add_corrections(x, f, pair_target, pair_element, polar, on_surface, by_element,
                              gradient, precision, bool(parallel), out)
        return out

    def serial_plan(self) -> tuple:
        """The mesh's arguments of the compiled serial velocity (velocity_serial, after
        x, f, exact, out): geometry, packed regular points, rules, and the settings of
        its NearRule."""
        s_nodes, s_weights = _gauss(self.near.n_angular)
        t_nodes, t_weights = _gauss(self.near.n_radial)
        limit = self.near.on_surface * self._shortest_edge
        return (self.centroids, self.edges, self._center, self._reach,
                float(self.near.near_factor), float(self.near.polar_factor), limit * limit,
                self.points, self._packed_points.packed, self.weights, self._q, self._corners,
                self._mid_points, self._mid_weights, self._correction_points,
                self._mid_correction[1], s_nodes, s_weights, t_nodes, t_weights, self._axes)

    def __call__(self, targets, tractions, parallel: bool = True) -> np.ndarray:
        """The velocity u at targets (M, 3), an (M, 3) array: ``evaluate(targets, tractions)``."""
        return self.evaluate(targets, tractions, parallel=parallel)

    def _on_surface(self, x, pair_target, pair_element, ratio) -> np.ndarray:
        """Targets within ON_SURFACE * (shortest edge) of a regular quadrature point.

        Only polar pairs are searched: a point of element e lies within 2 h_e / 3 of
        its centroid, so such a target is at D < POLAR_FACTOR h_e from it.
        """
        limit = self.near.on_surface * self._shortest_edge
        return _on_surface_loop(x, self.points, self._q, pair_target, pair_element,
                                ratio < self.near.polar_factor, limit * limit)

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
        starts = _group_starts(pair_target)
        targets = pair_target[starts[:-1]]
        xs = x[targets]
        centre, scale = kernel_frame(xs, self.vertices, precision)
        t = (xs - centre) * scale
        s_nodes, s_weights = _gauss(self.near.n_angular)
        t_nodes, t_weights = _gauss(self.near.n_radial)
        velocity = np.empty((0 if gradient else targets.size, 3))
        grad = np.empty((targets.size if gradient else 0, 3, 3))
        _CORRECTIONS[parallel](
            precision == "single", x, t, targets, starts, pair_element, polar, skip, on_surface,
            f, self._corners, self.points, self.weights, self._mid_points, self._mid_weights,
            s_nodes, s_weights, t_nodes, t_weights, centre, scale, gradient, velocity, grad,
            self._axes)
        corr = grad if gradient else velocity
        out[targets] += corr if scale == 1.0 else scale ** (2 if gradient else 1) * corr


@njit(cache=True)
def _mid_by_element(pair_target, pair_element, polar, on_surface, n_targets, n_elements):
    """The MID_RULE pairs (not polar, target not on the surface) that SingleLayer.evaluate
    corrects element by element: all of them if fewer elements than targets have such
    pairs (many targets, as on flowviz grids), else none."""
    mid = np.zeros(pair_target.shape[0], np.bool_)
    seen_target = np.zeros(n_targets, np.bool_)
    seen_element = np.zeros(n_elements, np.bool_)
    targets = elements = 0
    for p in range(pair_target.shape[0]):
        i, e = pair_target[p], pair_element[p]
        if polar[p] or on_surface[i]:
            continue
        mid[p] = True
        if not seen_target[i]:
            seen_target[i] = True
            targets += 1
        if not seen_element[e]:
            seen_element[e] = True
            elements += 1
    if elements >= targets:
        mid[:] = False
    return mid


@njit(cache=True)
def _group_starts(ids):
    """Starts of the runs of equal values in the sorted ``ids`` (P,), and P: the
    (G + 1,) boundaries of its G groups (those of pairs sorted by target)."""
    n = ids.shape[0]
    starts = np.empty(n + 1, np.int64)
    g = 0
    for p in range(n):
        if p == 0 or ids[p] != ids[p - 1]:
            starts[g] = p
            g += 1
    starts[g] = n
    return starts[: g + 1]


@njit(cache=True)
def _element_sources(f, weights, q):
    """(Nh q, 3) point forces w_k f_e of the regular rule: element e's tractions f (Nh, 3)
    times the weights of its q points (weights[q e : q (e + 1)])."""
    sources = np.empty((weights.shape[0], 3))
    for e in range(f.shape[0]):
        for k in range(q * e, q * (e + 1)):
            for a in range(3):
                sources[k, a] = weights[k] * f[e, a]
    return sources


@njit(cache=True)
def _on_surface_loop(x, points, q, pair_target, pair_element, polar, limit2):
    """SingleLayer._on_surface: the targets of polar pairs with one of the q regular
    points of their element (points[q e : q (e + 1)]) closer than sqrt(limit2)."""
    on_surface = np.zeros(x.shape[0], dtype=np.bool_)
    for p in range(pair_target.shape[0]):
        i = pair_target[p]
        if not polar[p] or on_surface[i]:
            continue
        for k in range(q * pair_element[p], q * (pair_element[p] + 1)):
            d2 = ((x[i, 0] - points[k, 0]) ** 2 + (x[i, 1] - points[k, 1]) ** 2
                  + (x[i, 2] - points[k, 2]) ** 2)
            if d2 < limit2:
                on_surface[i] = True
                break
    return on_surface


def _pair_blocks(targets, pair_target, pts, wts, offsets) -> np.ndarray:
    """(P, 3, 3) blocks sum_k w_k G(x_p - y_k) over each pair's points offsets[p]:offsets[p+1].

    Pairs are sorted by target and every pair owns at least one point; the kernel
    is flowviz.stokes.kernels.stokeslet_matrix, one call per target.
    """
    n_pairs = pair_target.shape[0]
    blocks = np.empty((n_pairs, 3, 3))
    if n_pairs == 0:
        return blocks
    first = _group_starts(pair_target)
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
