"""The near field of the single layer: the search for near (target, element) pairs, the
near-pair corrections target by target, and the serial velocity in one compiled call.

SingleLayer.evaluate (flowviz.stokes.single_layer) sums the regular rule over all
elements and corrects the near pairs, D = |x - centroid| < NEAR_FACTOR h, by their rule
(MID_RULE, or the polar-sinh rule for D < POLAR_FACTOR h) minus the regular one
(docs/model.md §3.5); a target on the surface takes the rules of its far elements
instead. The compiled loops here take the mesh's arrays as one LayerPlan and the
polar-sinh rule's settings as one PolarRule (flowviz.stokes.quadrature), both built once
per layer, and the near targets of one evaluation as one NearTargets. They are flat
NamedTuples: numba's parallel loops (serial_and_parallel's prange variant) take tuples
of arrays and scalars but not tuples nested in tuples, so PolarRule is a separate
argument rather than a field of LayerPlan.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from flowviz.stokes.blocks import block_into, finish_block
from flowviz.stokes.pair_sums import PAD
from flowviz.stokes.quadrature import target_rule_core
from flowviz.stokes.target_loops import (
    fill_forces,
    pack_segments,
    serial_and_parallel,
    serial_segments_sum,
    serial_sum,
)

__all__ = [
    "CORRECTIONS",
    "NEAR_PAIRS",
    "PARALLEL_MIN_TARGETS",
    "LayerPlan",
    "NearTargets",
    "element_sources",
    "group_starts",
    "mid_by_element",
    "on_surface_loop",
    "velocity_serial",
]


_PAD_DOUBLE, _PAD_SINGLE = PAD["double"], PAD["single"]


class LayerPlan(NamedTuple):
    """The arrays of one mesh that the compiled single layer reads (built once by
    SingleLayer): the flat triangles' centroids (Nh, 3) and longest edges (Nh,); the
    centre and reach of the near-pair search (no centroid is near a target farther than
    ``reach`` from ``center``); the NearRule's near_factor and polar_factor and the
    squared on-surface distance limit2; the regular rule's points (Nh q, 3), the same
    packed with zero forces (flowviz.stokes.target_loops.pack_sources), weights (Nh q,)
    and q; the corners (Nh, 3, 3); MID_RULE's points and weights; and per element the
    MID_RULE correction's points (Nh (q_mid + q), 3) and weights (Nh, q_mid + q)
    (MID_RULE's, then the regular rule's negated)."""

    centroids: np.ndarray
    edges: np.ndarray
    center: np.ndarray
    reach: float
    near_factor: float
    polar_factor: float
    limit2: float
    points: np.ndarray
    packed: np.ndarray
    weights: np.ndarray
    q: int
    corners: np.ndarray
    mid_points: np.ndarray
    mid_weights: np.ndarray
    correction_points: np.ndarray
    correction_weights: np.ndarray


class NearTargets(NamedTuple):
    """The near targets of one evaluation, for the correction loop: near target j is
    x[targets[j]], with the pairs starts[j]:starts[j + 1] (sorted by target) of elements
    pair_element, polar-sinh (``polar``) or MID_RULE pairs, ``skip`` those corrected
    element by element instead (mid_by_element); on_surface (M,) flags the targets on
    the surface."""

    targets: np.ndarray
    starts: np.ndarray
    pair_element: np.ndarray
    polar: np.ndarray
    skip: np.ndarray
    on_surface: np.ndarray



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
    (serial_and_parallel compiles both)."""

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


#: NEAR_PAIRS[parallel]: the compiled near-pair search
NEAR_PAIRS = serial_and_parallel(_near_pair_loop)
#: the parallel search pays off from this many targets (flow fields); the swimmer's
#: per-step searches (~100 targets) stay serial, since a parallel region inside every
#: step costs wake-ups and, on a loaded machine, waits for descheduled threads
PARALLEL_MIN_TARGETS = 4096


@njit(cache=True, error_model="numpy")
def _target_sources(i, lo, hi, x, near, f, plan, rule, centre, scale, pad):
    """The near-pair correction sources of target x[i] (its pairs lo:hi of ``near``, a
    NearTargets) for SingleLayer.evaluate, as one (6, n') array in the layout of
    flowviz.stokes.blocks (rows y_x, y_y, y_z, f_x, f_y, f_z; coordinates
    (y - centre) scale; n' the multiple of ``pad`` above n, padded with sources of zero
    force); the mesh's rules from ``plan`` (a LayerPlan) and ``rule`` (a PolarRule).

    Per pair with element e, unless ``skip`` (corrected element by element
    instead): its rule, the polar-sinh rule (``polar``) or MID_RULE, with forces
    +w f_e; then, unless the target is on the surface (``on_surface``), its regular
    rule with -w f_e. A target on the surface also gets the regular rules of all
    its far elements (+w f_e). Two passes: count, then fill.
    """
    pair_element, polar, skip = near.pair_element, near.polar, near.skip
    surface = near.on_surface[i]
    corners, regular_points, regular_weights = plan.corners, plan.points, plan.weights
    mid_points, mid_weights = plan.mid_points, plan.mid_weights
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
            n = target_rule_core(xi, corners[e, 0], corners[e, 1], corners[e, 2], rule,
                                 no_points, no_weights, n, False)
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
            k = target_rule_core(xi, corners[e, 0], corners[e, 1], corners[e, 2], rule, points,
                                 weights, k, True)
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
        near_element = np.zeros(nh, np.bool_)
        for m in range(lo, hi):
            near_element[pair_element[m]] = True
        for e in range(nh):
            if near_element[e]:
                continue
            for r in range(e * q, (e + 1) * q):
                for a in range(3):
                    points[k, a] = regular_points[r, a]
                    s[3 + a, k] = regular_weights[r] * f[e, a]
                k += 1
    finish_block(s, k, centre, scale)
    return s


def _correction_loop(target_range):
    """The loop of SingleLayer.evaluate's near-pair corrections over the near targets
    ``near`` (a NearTargets), with ``target_range`` = range (serial) or prange (numba
    threads; compiled by serial_and_parallel): near target j sums over its
    _target_sources, its velocity into velocity[j] (flowviz.stokes.blocks.block_sum) or,
    with ``gradient``, its gradient into grad[j] (block_gradient); t holds the near
    targets in the kernels' coordinates (x - centre) scale, the sums are in those
    coordinates (``single``: float32 arithmetic)."""

    def corrections(single, x, t, near, f, plan, rule, centre, scale, gradient, velocity,
                    grad):
        pad = _PAD_SINGLE if single else _PAD_DOUBLE
        for j in target_range(near.targets.shape[0]):
            s = _target_sources(near.targets[j], near.starts[j], near.starts[j + 1], x, near,
                                f, plan, rule, centre, scale, pad)
            block_into(gradient, velocity, grad, j, t[j], s, single)

    return corrections


CORRECTIONS = serial_and_parallel(_correction_loop)
"""CORRECTIONS[parallel]: the compiled near-pair correction loop,
``corrections(single, x, t, near, f, plan, rule, centre, scale, gradient, velocity, grad)``."""
_NEAR_PAIRS_SERIAL, _CORRECTIONS_SERIAL = NEAR_PAIRS[False], CORRECTIONS[False]


@njit(cache=True, error_model="numpy")
def velocity_serial(x, f, exact, out, plan, rule):
    """SingleLayer.evaluate's velocity in double precision, serial, in one compiled call
    (the swimmer's u^d, docs/model.md §7.4): the same steps and primitives in the same
    order, so the same numbers to the last bit. x (M, 3) targets and f (Nh, 3) tractions,
    checked by the caller, all coordinates below 2^50 (kernel scale 1); ``exact`` the
    double kernel (flowviz.stokes.kernel_choice.double_exact); out (M, 3) receives u;
    ``plan`` the layer's LayerPlan and ``rule`` its PolarRule (SingleLayer.serial_plan)."""
    m, nh = x.shape[0], f.shape[0]
    pair_target, pair_element, ratio = _NEAR_PAIRS_SERIAL(x, plan.centroids, plan.edges,
                                                          plan.center, plan.reach,
                                                          plan.near_factor)
    polar = ratio < plan.polar_factor
    on_surface = on_surface_loop(x, plan.points, plan.q, pair_target, pair_element, polar,
                                 plan.limit2)
    s = plan.packed.copy()
    fill_forces(s, element_sources(f, plan.weights, plan.q))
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
    by_element = mid_by_element(pair_target, pair_element, polar, on_surface, m, nh)
    if by_element.any():  # SingleLayer._add_mid_corrections
        correction_weights = plan.correction_weights
        n_per = correction_weights.shape[1]
        forces = np.empty((nh * n_per, 3))
        for e in range(nh):
            for k in range(n_per):
                for a in range(3):
                    forces[e * n_per + k, a] = correction_weights[e, k] * f[e, a]
        b, packed_offsets = pack_segments(plan.correction_points, forces,
                                          n_per * np.arange(nh + 1), _PAD_DOUBLE,
                                          np.zeros(3), 1.0)
        pairs = np.nonzero(by_element)[0]
        u = np.zeros((pairs.size, 3))
        serial_segments_sum(x[pair_target[pairs]], b, packed_offsets, pair_element[pairs], u,
                            exact)
        for k in range(pairs.size):
            out[pair_target[pairs[k]]] += u[k]
    starts = group_starts(pair_target)  # SingleLayer._add_corrections
    targets = pair_target[starts[:-1]]
    t = x[targets]
    velocity = np.empty((targets.size, 3))
    near = NearTargets(targets, starts, pair_element, polar, by_element, on_surface)
    _CORRECTIONS_SERIAL(False, x, t, near, f, plan, rule, np.zeros(3), 1.0, False, velocity,
                        np.empty((0, 3, 3)))
    for k in range(targets.size):
        out[targets[k]] += velocity[k]


@njit(cache=True)
def mid_by_element(pair_target, pair_element, polar, on_surface, n_targets, n_elements):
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
def group_starts(ids):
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
def element_sources(f, weights, q):
    """(Nh q, 3) point forces w_k f_e of the regular rule: element e's tractions f (Nh, 3)
    times the weights of its q points (weights[q e : q (e + 1)])."""
    sources = np.empty((weights.shape[0], 3))
    for e in range(f.shape[0]):
        for k in range(q * e, q * (e + 1)):
            for a in range(3):
                sources[k, a] = weights[k] * f[e, a]
    return sources


@njit(cache=True)
def on_surface_loop(x, points, q, pair_target, pair_element, polar, limit2):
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

