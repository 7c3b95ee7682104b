"""The per-target Stokeslet sums over sources, compiled and vectorised over the sources.

Kernel design (docs/model.md §2.3). The sums run over sources in the inner loop,
which LLVM vectorises: the sources are the rows of one (6, N) array (y_x, y_y, y_z,
f_x, f_y, f_z), the inner loop has no branches (coincident pairs, r = 0, are masked
arithmetically) and the kernels are compiled with 512-bit vectors preferred. In
double precision 1/|r| is a single-precision reciprocal-square-root estimate refined
in double precision by a fourth-order step (about 1 ulp, the "estimate" kernel); in
single precision it is the hardware estimate with one Newton step. A target with a
pair closer than the estimate allows (a nonzero |r|^2 below 1e-36) is recomputed with
the exact kernel (sqrt and divide in double precision, the "exact" kernel); large
coordinates are scaled by a power of two first (flowviz.stokes.stokeslet.
coordinate_frame). The three-field sums (target_sum3_*) share r, 1/|r| and 1/|r|^3
between three force fields at the same sources. Each function returns the sums at one
target; the loops over targets are flowviz.stokes.target_loops'.
"""

from __future__ import annotations

import numpy as np
from numba import config, float32, float64, njit, types
from numba.extending import intrinsic

__all__ = [
    "PAD",
    "store_gradient",
    "target_gradient_exact",
    "target_gradient_f32",
    "target_gradient_f64",
    "target_sum3_exact",
    "target_sum3_f64",
    "target_sum_exact",
    "target_sum_f32",
    "target_sum_f64",
]

_D2_MIN = 1e-36
"""Smallest nonzero |r|^2 for which the fast kernels use the single-precision estimate
of 1/|r|; a target with a pair closer than that is recomputed by the exact kernel."""
_D2_MIN_F32 = np.float32(_D2_MIN)
PAD = {"double": 16, "single": 32}
"""The sources are padded to a multiple of this: the lanes of one iteration of the
vectorised loop (unrolled twice: 2 x 8 doubles, 2 x 16 floats in 512-bit vectors)."""

_JIT = {"cache": True, "error_model": "numpy", "fastmath": {"reassoc", "contract"}}
"""Options of the pair-sum kernels: 'reassoc' lets LLVM vectorise the sums over
sources (it reorders them), 'contract' allows fused multiply-adds."""


# --------------------------------------------------------------------------------------
# Code-generation hints and the reciprocal square root
# --------------------------------------------------------------------------------------


def _llvm_function_attribute(key: str, value: str):
    """An intrinsic that sets the LLVM string attribute ``key``=``value`` on the function
    that calls it, and emits no code. Under NUMBA_DISABLE_JIT it is a Python no-op."""
    if config.DISABLE_JIT:
        return lambda: None

    @intrinsic
    def _attribute(typingctx):
        def codegen(context, builder, signature, args):
            # llvmlite's FunctionAttributes accepts only keyword attributes; string
            # attributes are rendered verbatim, so bypass its name check.
            set.add(builder.function.attributes, f'"{key}"="{value}"')
            return context.get_dummy_value()

        return types.none(), codegen

    return _attribute


_wide_vectors = _llvm_function_attribute("prefer-vector-width", "512")
"""Vectorise with 512-bit registers where the CPU has them (LLVM's x86 tuning otherwise
keeps 256-bit vectors on AVX-512 CPUs)."""

_raw_rsqrt_estimate = _llvm_function_attribute("reciprocal-estimates", "vec-sqrtf:0,sqrtf:0")
"""Use the single-precision rsqrt estimate without LLVM's own Newton step (the double
kernels refine it in double precision)."""


@njit(cache=True, fastmath={"afn", "arcp"})
def _rsqrt_f32(x):
    """1/sqrt(x) in single precision; 'afn' and 'arcp' let LLVM use the hardware
    reciprocal-square-root estimate (with one Newton step unless the caller asks for
    none via _raw_rsqrt_estimate)."""
    return float32(1.0) / np.sqrt(x)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _rsqrt_f64(d2):
    """1/sqrt(d2) in double precision from the single-precision estimate y (relative
    error |delta| <= 1.5 * 2^-12 = 3.7e-4 for x86's rsqrtps) and one fourth-order step:
    with e = 1 - d2 y^2 (|e| <= 7.3e-4), 1/sqrt(d2) = y (1 - e)^(-1/2)
    = y (1 + e/2 + 3e^2/8 + 5e^3/16 + 35e^4/128 + O(e^5)), truncation error
    (63/256) |e|^5 < 6e-17: 1/|r| to about one ulp, without divide or square root.
    Valid for 1e-36 <= d2 <= 1e36 (float32 range; docs/model.md §2.3)."""
    y = float64(_rsqrt_f32(float32(d2)))
    e = 1.0 - d2 * (y * y)
    p = ((0.2734375 * e + 0.3125) * e + 0.375) * e + 0.5
    return y + y * (p * e)


# --------------------------------------------------------------------------------------
# Per-target sums over sources (serial; vectorised over sources)
# --------------------------------------------------------------------------------------


@njit(**_JIT)
def target_sum_exact(x0, x1, x2, s):
    """Exact double-precision u = sum_j G(x - y_j) f_j at one target x = (x0, x1, x2)
    (sqrt and divide); s (6, N) holds the source coordinates and forces as rows
    (y_x, y_y, y_z, f_x, f_y, f_z). Coincident pairs are masked, not branched on."""
    u0 = 0.0
    u1 = 0.0
    u2 = 0.0
    for j in range(s.shape[1]):
        r0 = x0 - s[0, j]
        r1 = x1 - s[1, j]
        r2 = x2 - s[2, j]
        d2 = r0 * r0 + r1 * r1 + r2 * r2
        coincident = d2 == 0.0
        inv = 1.0 / np.sqrt(1.0 if coincident else d2)
        inv = 0.0 if coincident else inv
        rf = (r0 * s[3, j] + r1 * s[4, j] + r2 * s[5, j]) * (inv * inv * inv)
        u0 += s[3, j] * inv + r0 * rf
        u1 += s[4, j] * inv + r1 * rf
        u2 += s[5, j] * inv + r2 * rf
    return u0, u1, u2


@njit(**_JIT)
def target_sum_f64(x0, x1, x2, s):
    """Double-precision u = sum_j G(x - y_j) f_j at one target x = (x0, x1, x2), with
    s (6, N) as in target_sum_exact and 1/|r|
    from _rsqrt_f64; recomputed by target_sum_exact if a nonzero |r|^2 lies outside
    [1e-36, infinity)."""
    _wide_vectors()
    _raw_rsqrt_estimate()
    u0 = 0.0
    u1 = 0.0
    u2 = 0.0
    n_small = 0.0
    for j in range(s.shape[1]):
        r0 = x0 - s[0, j]
        r1 = x1 - s[1, j]
        r2 = x2 - s[2, j]
        d2 = r0 * r0 + r1 * r1 + r2 * r2
        coincident = d2 == 0.0
        d2 = 1.0 if coincident else d2
        n_small += 1.0 if d2 < _D2_MIN else 0.0
        inv = 0.0 if coincident else _rsqrt_f64(d2)
        rf = (r0 * s[3, j] + r1 * s[4, j] + r2 * s[5, j]) * (inv * inv * inv)
        u0 += s[3, j] * inv + r0 * rf
        u1 += s[4, j] * inv + r1 * rf
        u2 += s[5, j] * inv + r2 * rf
    if n_small > 0:
        return target_sum_exact(x0, x1, x2, s)
    return u0, u1, u2


@njit(**_JIT)
def target_sum_f32(x0, x1, x2, s):
    """Single-precision u = sum_j G(x - y_j) f_j at one target (float32 inputs, s as in
    target_sum_exact); the last entry flags a nonzero |r|^2 below 1e-36."""
    _wide_vectors()
    zero = float32(0.0)
    one = float32(1.0)
    u0 = zero
    u1 = zero
    u2 = zero
    n_small = zero
    for j in range(s.shape[1]):
        r0 = x0 - s[0, j]
        r1 = x1 - s[1, j]
        r2 = x2 - s[2, j]
        d2 = r0 * r0 + r1 * r1 + r2 * r2
        coincident = d2 == zero
        d2 = one if coincident else d2
        n_small += one if d2 < _D2_MIN_F32 else zero
        inv = zero if coincident else _rsqrt_f32(d2)
        rf = (r0 * s[3, j] + r1 * s[4, j] + r2 * s[5, j]) * (inv * inv * inv)
        u0 += s[3, j] * inv + r0 * rf
        u1 += s[4, j] * inv + r1 * rf
        u2 += s[5, j] * inv + r2 * rf
    return u0, u1, u2, n_small > 0


@njit(**_JIT)
def target_sum3_exact(x0, x1, x2, s):
    """Exact double-precision sums of three force fields at the same sources, at one
    target x: u_k = sum_j G(x - y_j) f_k,j for k = 0, 1, 2, sharing r, 1/|r| and
    1/|r|^3 between the fields. s (12, N) holds the rows (y_x, y_y, y_z, f_0,x, f_0,y,
    f_0,z, f_1,x, ..., f_2,z); returns (u_0,x, u_0,y, u_0,z, u_1,x, ..., u_2,z).
    Per field the arithmetic of target_sum_exact."""
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    b0 = 0.0
    b1 = 0.0
    b2 = 0.0
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    for j in range(s.shape[1]):
        r0 = x0 - s[0, j]
        r1 = x1 - s[1, j]
        r2 = x2 - s[2, j]
        d2 = r0 * r0 + r1 * r1 + r2 * r2
        coincident = d2 == 0.0
        inv = 1.0 / np.sqrt(1.0 if coincident else d2)
        inv = 0.0 if coincident else inv
        inv3 = inv * inv * inv
        ra = (r0 * s[3, j] + r1 * s[4, j] + r2 * s[5, j]) * inv3
        rb = (r0 * s[6, j] + r1 * s[7, j] + r2 * s[8, j]) * inv3
        rc = (r0 * s[9, j] + r1 * s[10, j] + r2 * s[11, j]) * inv3
        a0 += s[3, j] * inv + r0 * ra
        a1 += s[4, j] * inv + r1 * ra
        a2 += s[5, j] * inv + r2 * ra
        b0 += s[6, j] * inv + r0 * rb
        b1 += s[7, j] * inv + r1 * rb
        b2 += s[8, j] * inv + r2 * rb
        c0 += s[9, j] * inv + r0 * rc
        c1 += s[10, j] * inv + r1 * rc
        c2 += s[11, j] * inv + r2 * rc
    return a0, a1, a2, b0, b1, b2, c0, c1, c2


@njit(**_JIT)
def target_sum3_f64(x0, x1, x2, s):
    """target_sum3_exact with 1/|r| from _rsqrt_f64 (the arithmetic of target_sum_f64
    per field); recomputed by target_sum3_exact if a nonzero |r|^2 lies outside
    [1e-36, infinity)."""
    _wide_vectors()
    _raw_rsqrt_estimate()
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    b0 = 0.0
    b1 = 0.0
    b2 = 0.0
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    n_small = 0.0
    for j in range(s.shape[1]):
        r0 = x0 - s[0, j]
        r1 = x1 - s[1, j]
        r2 = x2 - s[2, j]
        d2 = r0 * r0 + r1 * r1 + r2 * r2
        coincident = d2 == 0.0
        d2 = 1.0 if coincident else d2
        n_small += 1.0 if d2 < _D2_MIN else 0.0
        inv = 0.0 if coincident else _rsqrt_f64(d2)
        inv3 = inv * inv * inv
        ra = (r0 * s[3, j] + r1 * s[4, j] + r2 * s[5, j]) * inv3
        rb = (r0 * s[6, j] + r1 * s[7, j] + r2 * s[8, j]) * inv3
        rc = (r0 * s[9, j] + r1 * s[10, j] + r2 * s[11, j]) * inv3
        a0 += s[3, j] * inv + r0 * ra
        a1 += s[4, j] * inv + r1 * ra
        a2 += s[5, j] * inv + r2 * ra
        b0 += s[6, j] * inv + r0 * rb
        b1 += s[7, j] * inv + r1 * rb
        b2 += s[8, j] * inv + r2 * rb
        c0 += s[9, j] * inv + r0 * rc
        c1 += s[10, j] * inv + r1 * rc
        c2 += s[11, j] * inv + r2 * rc
    if n_small > 0:
        return target_sum3_exact(x0, x1, x2, s)
    return a0, a1, a2, b0, b1, b2, c0, c1, c2


@njit(**_JIT)
def target_gradient_exact(x0, x1, x2, s):
    """Exact double-precision velocity gradient at one target, Eq. (2.3) of docs/model.md:
    returns (W01, W02, W12, T, S00, S01, S02, S11, S12, S22) with
    W_ab = sum (r_a f_b - f_a r_b)/r^3, T = sum (r.f)/r^3, S_ab = sum 3 r_a r_b (r.f)/r^5."""
    w01 = 0.0
    w02 = 0.0
    w12 = 0.0
    t = 0.0
    s00 = 0.0
    s01 = 0.0
    s02 = 0.0
    s11 = 0.0
    s12 = 0.0
    s22 = 0.0
    for j in range(s.shape[1]):
        r0 = x0 - s[0, j]
        r1 = x1 - s[1, j]
        r2 = x2 - s[2, j]
        d2 = r0 * r0 + r1 * r1 + r2 * r2
        coincident = d2 == 0.0
        inv = 1.0 / np.sqrt(1.0 if coincident else d2)
        inv = 0.0 if coincident else inv
        inv3 = inv * inv * inv
        rf3 = (r0 * s[3, j] + r1 * s[4, j] + r2 * s[5, j]) * inv3
        b = 3.0 * rf3 * (inv * inv)
        w01 += (r0 * s[4, j] - s[3, j] * r1) * inv3
        w02 += (r0 * s[5, j] - s[3, j] * r2) * inv3
        w12 += (r1 * s[5, j] - s[4, j] * r2) * inv3
        t += rf3
        s00 += b * r0 * r0
        s01 += b * r0 * r1
        s02 += b * r0 * r2
        s11 += b * r1 * r1
        s12 += b * r1 * r2
        s22 += b * r2 * r2
    return w01, w02, w12, t, s00, s01, s02, s11, s12, s22


@njit(**_JIT)
def target_gradient_f64(x0, x1, x2, s):
    """Double-precision velocity gradient at one target (as target_gradient_exact, with
    1/|r| from the refined estimate of target_sum_f64)."""
    _wide_vectors()
    _raw_rsqrt_estimate()
    w01 = 0.0
    w02 = 0.0
    w12 = 0.0
    t = 0.0
    s00 = 0.0
    s01 = 0.0
    s02 = 0.0
    s11 = 0.0
    s12 = 0.0
    s22 = 0.0
    n_small = 0.0
    for j in range(s.shape[1]):
        r0 = x0 - s[0, j]
        r1 = x1 - s[1, j]
        r2 = x2 - s[2, j]
        d2 = r0 * r0 + r1 * r1 + r2 * r2
        coincident = d2 == 0.0
        d2 = 1.0 if coincident else d2
        n_small += 1.0 if d2 < _D2_MIN else 0.0
        inv = 0.0 if coincident else _rsqrt_f64(d2)
        inv3 = inv * inv * inv
        rf3 = (r0 * s[3, j] + r1 * s[4, j] + r2 * s[5, j]) * inv3
        b = 3.0 * rf3 * (inv * inv)
        w01 += (r0 * s[4, j] - s[3, j] * r1) * inv3
        w02 += (r0 * s[5, j] - s[3, j] * r2) * inv3
        w12 += (r1 * s[5, j] - s[4, j] * r2) * inv3
        t += rf3
        s00 += b * r0 * r0
        s01 += b * r0 * r1
        s02 += b * r0 * r2
        s11 += b * r1 * r1
        s12 += b * r1 * r2
        s22 += b * r2 * r2
    if n_small > 0:
        return target_gradient_exact(x0, x1, x2, s)
    return w01, w02, w12, t, s00, s01, s02, s11, s12, s22


@njit(**_JIT)
def target_gradient_f32(x0, x1, x2, s):
    """Single-precision velocity gradient at one target (float32 inputs); the last
    entry flags pairs outside the valid range of the estimate."""
    _wide_vectors()
    zero = float32(0.0)
    one = float32(1.0)
    three = float32(3.0)
    w01 = zero
    w02 = zero
    w12 = zero
    t = zero
    s00 = zero
    s01 = zero
    s02 = zero
    s11 = zero
    s12 = zero
    s22 = zero
    n_small = zero
    for j in range(s.shape[1]):
        r0 = x0 - s[0, j]
        r1 = x1 - s[1, j]
        r2 = x2 - s[2, j]
        d2 = r0 * r0 + r1 * r1 + r2 * r2
        coincident = d2 == zero
        d2 = one if coincident else d2
        n_small += one if d2 < _D2_MIN_F32 else zero
        inv = zero if coincident else _rsqrt_f32(d2)
        inv3 = inv * inv * inv
        rf3 = (r0 * s[3, j] + r1 * s[4, j] + r2 * s[5, j]) * inv3
        b = three * rf3 * (inv * inv)
        w01 += (r0 * s[4, j] - s[3, j] * r1) * inv3
        w02 += (r0 * s[5, j] - s[3, j] * r2) * inv3
        w12 += (r1 * s[5, j] - s[4, j] * r2) * inv3
        t += rf3
        s00 += b * r0 * r0
        s01 += b * r0 * r1
        s02 += b * r0 * r2
        s11 += b * r1 * r1
        s12 += b * r1 * r2
        s22 += b * r2 * r2
    return (w01, w02, w12, t, s00, s01, s02, s11, s12, s22), n_small > 0



@njit(cache=True)
def store_gradient(out, i, g):
    """grad[a, b] = W_ab + delta_ab T - S_ab, W antisymmetric and S symmetric (Eq. (2.3))."""
    w01, w02, w12, t, s00, s01, s02, s11, s12, s22 = g
    out[i, 0, 0] = t - s00
    out[i, 1, 1] = t - s11
    out[i, 2, 2] = t - s22
    out[i, 0, 1] = w01 - s01
    out[i, 1, 0] = -w01 - s01
    out[i, 0, 2] = w02 - s02
    out[i, 2, 0] = -w02 - s02
    out[i, 1, 2] = w12 - s12
    out[i, 2, 1] = -w12 - s12
