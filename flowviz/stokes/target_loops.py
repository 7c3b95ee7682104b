"""The loops over targets of the Stokeslet sums, compiled serial and parallel, the
layout of their sources, and the serial entry points for compiled callers.

Every loop runs one per-target sum of flowviz.stokes.pair_sums per target, over the
sources packed as the rows of one (6, N') array (y_x, y_y, y_z, f_x, f_y, f_z; N' a
multiple of PAD[precision], padded by sources of zero force): pack_sources, or segment
by segment (pack_segments) for the segmented sums, where target i sums over its own
segment only, so that many small near-field sums are one kernel call. The parallel
loops split the targets over numba threads; the serial ones are for the small sums
inside the time step (serial_sum, serial_sum3 and serial_segments_sum are those loops
for compiled callers, the kernel chosen by a flag: flowviz.stokes.kernel_choice.
double_exact). serial_and_parallel is the one form of the package's "compile a loop
over targets twice" idiom.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from flowviz.stokes.pair_sums import (
    store_gradient,
    target_gradient_exact,
    target_gradient_f32,
    target_gradient_f64,
    target_sum3_exact,
    target_sum3_f64,
    target_sum_exact,
    target_sum_f32,
    target_sum_f64,
)

__all__ = [
    "LOOPS",
    "fill_forces",
    "pack_segments",
    "pack_sources",
    "serial_and_parallel",
    "serial_cross_sum",
    "serial_segments_sum",
    "serial_sum",
    "serial_sum3",
]


def serial_and_parallel(loop):
    """{False: serial, True: parallel} numba compilations of one loop over targets.

    The one form of the package's "compile a serial and a parallel variant" idiom: the
    serial variant runs inside the time step (no threads on a shared machine), the
    parallel one over the targets of a flow field.

    Parameters
    ----------
    loop : callable
        ``loop(target_range)`` returns a Python function whose loop over targets is
        ``for i in target_range(...)`` (or a dict of such functions); it is called
        with ``range`` for the serial variant and with ``numba.prange`` for the
        parallel one.

    Returns
    -------
    dict
        ``{False: serial, True: parallel}``, each the function (or dict of functions)
        compiled with ``njit(cache=True, error_model="numpy", parallel=...)``.
    """
    variants = {}
    for parallel in (False, True):
        made = loop(prange if parallel else range)
        jit = njit(cache=True, error_model="numpy", parallel=parallel)
        variants[parallel] = ({key: jit(fn) for key, fn in made.items()}
                              if isinstance(made, dict) else jit(made))
    return variants


@njit(cache=True)
def pack_sources(y, f, pad):
    """(3 + k, N') rows (y_x, y_y, y_z, f columns) of the N points y (N, 3) and their
    forces f (N, k), padded to N' (a multiple of ``pad``) by sources of zero force at
    y_0 (they add exactly zero), so that the vectorised loop has no scalar remainder."""
    n, k = y.shape[0], f.shape[1]
    width = -(-n // pad) * pad
    packed = np.zeros((3 + k, width))
    for j in range(width):
        row = j if j < n else 0
        for a in range(3):
            packed[a, j] = y[row, a]
        if j < n:
            for c in range(k):
                packed[3 + c, j] = f[j, c]
    return packed


@njit(cache=True)
def fill_forces(s, f):
    """Copy the forces f (N, 3) into rows 3..5 of the packed sources s (6, N'); False if
    an entry is NaN or infinite (one compiled pass)."""
    finite = True
    for j in range(f.shape[0]):
        for a in range(3):
            v = f[j, a]
            finite &= abs(v) < np.inf
            s[3 + a, j] = v
    return finite


@njit(cache=True)
def pack_segments(y, f, offsets, pad, centre, scale):
    """Pack the sources y (N, 3), f (N, 3) segment by segment, in coordinates
    (y - centre) scale: segment k (rows offsets[k]:offsets[k + 1]) becomes a
    C-contiguous (6, n_k') block (y_x, y_y, y_z, f_x, f_y, f_z as in pack_sources),
    n_k' the multiple of ``pad`` above n_k, padded with sources of zero force at
    the segment's first point (they add exactly zero), stored at
    b[6 packed[k]:6 packed[k + 1]]. Returns (b, packed)."""
    n_segments = offsets.shape[0] - 1
    packed = np.zeros(n_segments + 1, np.int64)
    for k in range(n_segments):
        n = offsets[k + 1] - offsets[k]
        packed[k + 1] = packed[k] + -(-n // pad) * pad
    b = np.zeros(6 * packed[n_segments])
    for k in range(n_segments):
        lo, n = offsets[k], offsets[k + 1] - offsets[k]
        width = packed[k + 1] - packed[k]
        base = 6 * packed[k]
        for q in range(width):
            j = lo + q if q < n else lo
            for a in range(3):
                b[base + a * width + q] = (y[j, a] - centre[a]) * scale
            if q < n:
                for a in range(3):
                    b[base + (3 + a) * width + q] = f[j, a]
    return b, packed


@njit(cache=True, inline="always")
def _segment(b, packed, k):
    """Segment k of a buffer packed by pack_segments, as a C-contiguous (6, n_k') array."""
    lo, hi = packed[k], packed[k + 1]
    return b[6 * lo : 6 * hi].reshape((6, hi - lo))



@njit(cache=True)
def _store_sum3(out, i, u):
    """out[k, i] = (u[3 k], u[3 k + 1], u[3 k + 2]) for the three fields k of a three-field
    sum u (flowviz.stokes.pair_sums.target_sum3_f64)."""
    for k in range(3):
        out[k, i, 0] = u[3 * k]
        out[k, i, 1] = u[3 * k + 1]
        out[k, i, 2] = u[3 * k + 2]


def _target_loops(target_range):
    """The loops over targets (serial_and_parallel), with ``target_range`` = range
    (serial) or prange (numba threads). Each loop names its per-target kernel as a
    global: numba does not cache loops built by a factory over kernels passed in (every
    process would compile them), so the estimate's and the exact double loops are
    written out. t (M, 3) and s (6, N) (flowviz.stokes.sums._prepare) are in the
    kernel's precision; in single precision, a target flagged by the
    kernel (a nonzero |r|^2 below 1e-36) is recomputed by the exact double kernel from
    t64, s64; out is float64. The segmented loops give target i only the sources of its
    segment segment[i] of the packed buffers b, b64 (see pack_segments)."""

    def sum_f64(t, s, out):
        for i in target_range(t.shape[0]):
            u = target_sum_f64(t[i, 0], t[i, 1], t[i, 2], s)
            out[i, 0], out[i, 1], out[i, 2] = u

    def sum_f32(t, s, t64, s64, out):
        for i in target_range(t.shape[0]):
            u0, u1, u2, bad = target_sum_f32(t[i, 0], t[i, 1], t[i, 2], s)
            if bad:
                u0, u1, u2 = target_sum_exact(t64[i, 0], t64[i, 1], t64[i, 2], s64)
            out[i, 0] = u0
            out[i, 1] = u1
            out[i, 2] = u2

    def sum_exact(t, s, out):
        for i in target_range(t.shape[0]):
            u = target_sum_exact(t[i, 0], t[i, 1], t[i, 2], s)
            out[i, 0], out[i, 1], out[i, 2] = u

    def sum3_f64(t, s, out):
        for i in target_range(t.shape[0]):
            _store_sum3(out, i, target_sum3_f64(t[i, 0], t[i, 1], t[i, 2], s))

    def sum3_exact(t, s, out):
        for i in target_range(t.shape[0]):
            _store_sum3(out, i, target_sum3_exact(t[i, 0], t[i, 1], t[i, 2], s))

    def gradient_f64(t, s, out):
        for i in target_range(t.shape[0]):
            g = target_gradient_f64(t[i, 0], t[i, 1], t[i, 2], s)
            store_gradient(out, i, g)

    def gradient_exact(t, s, out):
        for i in target_range(t.shape[0]):
            store_gradient(out, i, target_gradient_exact(t[i, 0], t[i, 1], t[i, 2], s))

    def gradient_f32(t, s, t64, s64, out):
        for i in target_range(t.shape[0]):
            g, bad = target_gradient_f32(t[i, 0], t[i, 1], t[i, 2], s)
            if bad:
                g = target_gradient_exact(t64[i, 0], t64[i, 1], t64[i, 2], s64)
            store_gradient(out, i, g)

    def segments_sum_f64(t, b, offsets, segment, out):
        for i in target_range(t.shape[0]):
            s = _segment(b, offsets, segment[i])
            u = target_sum_f64(t[i, 0], t[i, 1], t[i, 2], s)
            out[i, 0], out[i, 1], out[i, 2] = u

    def segments_sum_f32(t, b, t64, b64, offsets, segment, out):
        for i in target_range(t.shape[0]):
            s = _segment(b, offsets, segment[i])
            u0, u1, u2, bad = target_sum_f32(t[i, 0], t[i, 1], t[i, 2], s)
            if bad:
                s64 = _segment(b64, offsets, segment[i])
                u0, u1, u2 = target_sum_exact(t64[i, 0], t64[i, 1], t64[i, 2], s64)
            out[i, 0] = u0
            out[i, 1] = u1
            out[i, 2] = u2

    def segments_sum_exact(t, b, offsets, segment, out):
        for i in target_range(t.shape[0]):
            s = _segment(b, offsets, segment[i])
            u = target_sum_exact(t[i, 0], t[i, 1], t[i, 2], s)
            out[i, 0], out[i, 1], out[i, 2] = u

    def segments_gradient_f64(t, b, offsets, segment, out):
        for i in target_range(t.shape[0]):
            s = _segment(b, offsets, segment[i])
            g = target_gradient_f64(t[i, 0], t[i, 1], t[i, 2], s)
            store_gradient(out, i, g)

    def segments_gradient_exact(t, b, offsets, segment, out):
        for i in target_range(t.shape[0]):
            s = _segment(b, offsets, segment[i])
            store_gradient(out, i, target_gradient_exact(t[i, 0], t[i, 1], t[i, 2], s))

    def segments_gradient_f32(t, b, t64, b64, offsets, segment, out):
        for i in target_range(t.shape[0]):
            s = _segment(b, offsets, segment[i])
            g, bad = target_gradient_f32(t[i, 0], t[i, 1], t[i, 2], s)
            if bad:
                s64 = _segment(b64, offsets, segment[i])
                g = target_gradient_exact(t64[i, 0], t64[i, 1], t64[i, 2], s64)
            store_gradient(out, i, g)

    return {
        ("sum", "estimate"): sum_f64,
        ("sum", "exact"): sum_exact,
        ("sum", "single"): sum_f32,
        ("sum3", "estimate"): sum3_f64,
        ("sum3", "exact"): sum3_exact,
        ("gradient", "estimate"): gradient_f64,
        ("gradient", "exact"): gradient_exact,
        ("gradient", "single"): gradient_f32,
        ("segments sum", "estimate"): segments_sum_f64,
        ("segments sum", "exact"): segments_sum_exact,
        ("segments sum", "single"): segments_sum_f32,
        ("segments gradient", "estimate"): segments_gradient_f64,
        ("segments gradient", "exact"): segments_gradient_exact,
        ("segments gradient", "single"): segments_gradient_f32,
    }


LOOPS = serial_and_parallel(_target_loops)
"""LOOPS[parallel][(quantity, kernel)]: the compiled loops over targets; kernel is
"single" or one of the double kernels, "estimate" and "exact"."""

# the serial double loops by name, for the compiled entry points below
_SUM_ESTIMATE, _SUM_EXACT = LOOPS[False][("sum", "estimate")], LOOPS[False][("sum", "exact")]
_SUM3_ESTIMATE, _SUM3_EXACT = (LOOPS[False][("sum3", "estimate")],
                               LOOPS[False][("sum3", "exact")])
_SEGMENTS_ESTIMATE, _SEGMENTS_EXACT = (LOOPS[False][("segments sum", "estimate")],
                                       LOOPS[False][("segments sum", "exact")])


@njit(cache=True)
def serial_sum(t, s, out, exact):
    """The serial double-precision loop of flowviz.stokes.sums.stokeslet_sum for compiled
    callers (the swimmer's time step, docs/model.md §7.4): t (M, 3) targets and s (6, N')
    sources packed by pack_sources (PAD["double"]), unscaled (all coordinates below
    2^50, as a swimmer's are); out (M, 3). ``exact`` picks the kernel
    (flowviz.stokes.kernel_choice.double_exact); the arguments are not checked."""
    if exact:
        _SUM_EXACT(t, s, out)
    else:
        _SUM_ESTIMATE(t, s, out)


@njit(cache=True)
def serial_sum3(t, s, out, exact):
    """:func:`serial_sum` for flowviz.stokes.sums.stokeslet_sum3: s (12, N') as
    flowviz.stokes.sums.Sources3 packs it, out (3, M, 3) (zeroed by the caller)."""
    if exact:
        _SUM3_EXACT(t, s, out)
    else:
        _SUM3_ESTIMATE(t, s, out)


@njit(cache=True)
def serial_segments_sum(t, b, packed, segment, out, exact):
    """:func:`serial_sum` for flowviz.stokes.sums.stokeslet_sum_segments: b, packed from
    pack_segments (centre 0, scale 1), segment (M,) the targets' segments, out (M, 3)."""
    if exact:
        _SEGMENTS_EXACT(t, b, packed, segment, out)
    else:
        _SEGMENTS_ESTIMATE(t, b, packed, segment, out)


@njit(cache=True)
def serial_cross_sum(t, group, b, packed, out, exact):
    """The Stokeslet sums at targets from every segment of the sources but their own:
    u_i = sum_{k != group[i]} sum_{j in k} G(x_i - y_j) f_j, serial, double precision.

    t (M, 3) targets, group (M,) the segment each belongs to, b and packed the sources
    packed by :func:`pack_segments` (centre 0, scale 1; a segment: one body's point
    forces), out (M, 3). The flow of several bodies in one fluid at each body from the
    others (sperm.group; the pairs within a body are that body's own operators, so none
    is counted twice); ``exact`` picks the kernel (flowviz.stokes.kernel_choice.
    double_exact). Per segment the arithmetic of :func:`serial_sum`; the segments are
    added in order."""
    for i in range(t.shape[0]):
        u0 = 0.0
        u1 = 0.0
        u2 = 0.0
        for k in range(packed.shape[0] - 1):
            if k == group[i]:
                continue
            s = _segment(b, packed, k)
            if exact:
                v0, v1, v2 = target_sum_exact(t[i, 0], t[i, 1], t[i, 2], s)
            else:
                v0, v1, v2 = target_sum_f64(t[i, 0], t[i, 1], t[i, 2], s)
            u0 += v0
            u1 += v1
            u2 += v2
        out[i, 0] = u0
        out[i, 1] = u1
        out[i, 2] = u2
