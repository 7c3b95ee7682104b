"""The single layer of a triangulated surface with piecewise-constant tractions.

`SingleLayer` is the package's one evaluation of the single layer (Stokeslet
integral) over flat or curved triangular elements at arbitrary targets (on the
surface, near it, far), velocity and gradient, and its dense matrix: used by
the swimmer's head (sperm.hydro.head) and by flowviz's near-head flows
(flowviz.sources); docs/model.md sections 3.3, 3.5 and 11.2. The rules it
applies per (target, element) pair, the triangle rules, the polar-sinh
near-singular rule and the curved elements' mapping, are flowviz.stokes.quadrature's;
their settings (NEAR_FACTOR, POLAR_FACTOR, N_ANGULAR, N_RADIAL, ...) are the layer's
`NearRule` (flowviz.stokes.rules), fixed when it is built; the near-pair search, the
corrections and the serial velocity in one compiled call are flowviz.stokes.near_field's.
"""


from __future__ import annotations

import functools
import itertools

import numpy as np
import scipy.sparse

from flowviz.runfile import checks
from flowviz.stokes.blocks import kernel_frame
from flowviz.stokes.kernel_choice import double_exact
from flowviz.stokes.near_field import (
    CORRECTIONS,
    NEAR_PAIRS,
    PARALLEL_MIN_TARGETS,
    LayerPlan,
    NearTargets,
    element_sources,
    group_starts,
    mid_by_element,
    on_surface_loop,
    velocity_serial,
)
from flowviz.stokes.quadrature import (
    FLAT,
    PolarRule,
    check_mesh,
    element_quadrature,
    pair_rules,
    polar_rule,
    triangle_geometry,
)
from flowviz.stokes.rules import CURVED_SUFFIX, HEAD_RULE, NearRule, head_rule_parts
from flowviz.stokes.stokeslet import EXTENT_MAX, abs_max, check_points, stokeslet_matrix
from flowviz.stokes.sums import (
    PackedPoints,
    stokeslet_gradient_sum,
    stokeslet_gradient_sum_segments,
    stokeslet_sum,
    stokeslet_sum_packed,
    stokeslet_sum_segments,
)

__all__ = [
    "SingleLayer",
    "single_layer",
    "single_layer_matrix",
]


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
        self.vertices, self.triangles = check_mesh(vertices, triangles)
        self.rule = rule
        geometry = triangle_geometry(self.vertices, self.triangles)
        self.centroids = geometry["centroids"]
        self.areas = geometry["areas"]
        self.normals = geometry["normals"]
        self.edges = geometry["edges"]
        self.semi_axes = None if semi_axes is None else checks.semi_axes("semi_axes", semi_axes)
        self._axes = FLAT if semi_axes is None else np.array(self.semi_axes)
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
        limit = near.on_surface * self._shortest_edge
        #: the compiled single layer's arguments (flowviz.stokes.near_field)
        self._plan = LayerPlan(
            self.centroids, self.edges, self._center, self._reach, float(near.near_factor),
            float(near.polar_factor), limit * limit, self.points, self._packed_points.packed,
            self.weights, self._q, self._corners, self._mid_points, self._mid_weights,
            self._correction_points, self._mid_correction[1])
        self._rule = polar_rule(near.n_angular, near.n_radial, self._axes)

    @property
    def n_triangles(self) -> int:
        """Number of elements Nh."""
        return int(self.triangles.shape[0])

    def _near_pairs(self, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(target, element) pairs, sorted by target, with D < NEAR_FACTOR h; and D / h."""
        kernel = NEAR_PAIRS[x.shape[0] >= PARALLEL_MIN_TARGETS]
        return kernel(x, self.centroids, self.edges, self._center, self._reach,
                      self.near.near_factor)

    def _near_blocks(self, x, pair_target, pair_element, ratio) -> np.ndarray:
        """(P, 3, 3) blocks int_e G(x - y) dS of near pairs: polar-sinh or MID_RULE."""
        blocks = np.empty((pair_target.shape[0], 3, 3))
        polar = ratio < self.near.polar_factor
        pt, pe = pair_target[polar], pair_element[polar]
        pts, wts, offsets = pair_rules(x, self._corners, pt, pe, self._rule)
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
        d u_a / d x_b (flowviz.stokes.sums.stokeslet_gradient_sum). Targets may lie
        anywhere: on the surface (centroids, edges, vertices such as the junction
        pole), close to it, or far. It equals ``matrix(targets) @ f`` to round-off.

        Evaluation by corrections: the regular rule over all elements at all targets
        (one kernel call, ``parallel`` and ``precision`` as in flowviz.stokes.sums);
        then for every near pair (D < NEAR_FACTOR h) its rule (MID_RULE, or the
        polar-sinh rule for D < POLAR_FACTOR h) minus its regular rule, each near
        target's sources built and summed in cache (one loop over the near targets,
        flowviz.stokes.near_field.CORRECTIONS); MID_RULE pairs go element by element
        instead (every pair summing over its element's shared correction sources,
        one segmented call, flowviz.stokes.sums.stokeslet_sum_segments) when fewer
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
        if not (gradient or parallel) and precision == "double" and abs_max(x) <= EXTENT_MAX:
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
        sources = element_sources(f, self.weights, self._q)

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
        by_element = mid_by_element(pair_target, pair_element, polar, on_surface,
                                     x.shape[0], self.n_triangles)
        if by_element.any():
            self._add_mid_corrections(x, f, pair_target[by_element], pair_element[by_element],
                                      segments_kernel, out)
        self._add_corrections(x, f, pair_target, pair_element, polar, on_surface, by_element,
                              gradient, precision, bool(parallel), out)
        return out

    def serial_plan(self) -> tuple[LayerPlan, PolarRule]:
        """The mesh's arguments of the compiled serial velocity (velocity_serial, after
        x, f, exact, out): its LayerPlan (geometry, packed regular points, rules and the
        settings of its NearRule) and its PolarRule, built once with the layer."""
        return self._plan, self._rule

    def __call__(self, targets, tractions, parallel: bool = True) -> np.ndarray:
        """The velocity u at targets (M, 3), an (M, 3) array: ``evaluate(targets, tractions)``."""
        return self.evaluate(targets, tractions, parallel=parallel)

    def _on_surface(self, x, pair_target, pair_element, ratio) -> np.ndarray:
        """Targets within ON_SURFACE * (shortest edge) of a regular quadrature point.

        Only polar pairs are searched: a point of element e lies within 2 h_e / 3 of
        its centroid, so such a target is at D < POLAR_FACTOR h_e from it.
        """
        limit = self.near.on_surface * self._shortest_edge
        return on_surface_loop(x, self.points, self._q, pair_target, pair_element,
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
        own correction sources (flowviz.stokes.near_field, generated and summed target by target
        in one loop, flowviz.stokes.near_field.CORRECTIONS, so that no rule is stored);
        pairs ``skip`` are
        corrected by _add_mid_corrections."""
        starts = group_starts(pair_target)
        targets = pair_target[starts[:-1]]
        xs = x[targets]
        centre, scale = kernel_frame(xs, self.vertices, precision)
        t = (xs - centre) * scale
        velocity = np.empty((0 if gradient else targets.size, 3))
        grad = np.empty((targets.size if gradient else 0, 3, 3))
        near = NearTargets(targets, starts, pair_element, polar, skip, on_surface)
        CORRECTIONS[parallel](precision == "single", x, t, near, f, self._plan, self._rule,
                              centre, scale, gradient, velocity, grad)
        corr = grad if gradient else velocity
        out[targets] += corr if scale == 1.0 else scale ** (2 if gradient else 1) * corr



def _pair_blocks(targets, pair_target, pts, wts, offsets) -> np.ndarray:
    """(P, 3, 3) blocks sum_k w_k G(x_p - y_k) over each pair's points offsets[p]:offsets[p+1].

    Pairs are sorted by target and every pair owns at least one point; the kernel
    is flowviz.stokes.stokeslet.stokeslet_matrix, one call per target.
    """
    n_pairs = pair_target.shape[0]
    blocks = np.empty((n_pairs, 3, 3))
    if n_pairs == 0:
        return blocks
    first = group_starts(pair_target)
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

