"""The Stokeslet: the one implementation of the free-space Stokes kernel.

G(r) = I/|r| + r r^T/|r|^3 is the paper's Green's function without the factor
1/(8 pi mu) (docs/model.md §2, Eq. (2.1)): a point force f at y makes the velocity
u(x) = G(x - y) f / (8 pi mu). Every Stokeslet evaluation of the package (the head's
boundary elements, the slender-body operator, the flagellum-head coupling, flow
fields) goes through this module.

Kernel design (docs/model.md §2.3). The sums run over sources in the inner loop,
which LLVM vectorises: the sources are the rows of one (6, N) array (y_x, y_y, y_z,
f_x, f_y, f_z), the inner loop has no branches (coincident pairs, r = 0, are masked
arithmetically) and the kernels are compiled with 512-bit vectors preferred. In
double precision 1/|r| is a single-precision reciprocal-square-root estimate refined
in double precision by a Newton step and a second-order step (about 1 ulp); in
single precision it is the hardware estimate with one Newton step. A target with a
pair closer than the estimate allows (a nonzero |r|^2 below 1e-36) is recomputed with
the exact kernel (sqrt and divide in double precision); large coordinates are scaled
by a power of two first (see _prepare). Where sqrt and divide are faster than the
estimate (some AVX2 CPUs), the double-precision sums use the exact kernel instead:
:func:`double_kernel` measures both once per CPU and caches the choice
(docs/model.md §2.3). The parallel kernels split the targets over
numba threads; the serial kernels (``parallel=False``) are for the small sums inside
the time step. stokeslet_sum3 sums three force fields at the same sources in one pass
(r, 1/|r| and 1/|r|^3 shared: the three cost about 1.6 of one); stokeslet_sum3_packed
is the same at sources checked and packed once (Sources3), stokeslet_sum_packed the
plain sum at points packed once with changing forces (PackedPoints). The segmented sums
(stokeslet_sum_segments, stokeslet_gradient_sum_segments) run the same per-target
sums, each target over its own segment of the sources (packed segment by segment), so
that many small near-field sums are one kernel call; block_sum and block_gradient are
the same per-target sums for loops that build every target's own sources in cache
(flowviz.stokes.quadrature, flowviz.sources).
"""

from __future__ import annotations

import math

import numpy as np
from numba import config, float32, float64, njit, prange, types
from numba.extending import intrinsic

from flowviz.runfile import checks

__all__ = [
    "DOUBLE_KERNELS",
    "EXTENT_MAX",
    "PAD",
    "PackedPoints",
    "Sources3",
    "block_gradient",
    "block_into",
    "block_sum",
    "check_points",
    "double_exact",
    "double_kernel",
    "finish_block",
    "kernel_frame",
    "measure_double_kernels",
    "pack_segments",
    "pack_sources",
    "serial_and_parallel",
    "serial_cross_sum",
    "serial_segments_sum",
    "serial_sum",
    "serial_sum3",
    "stokeslet_gradient_sum",
    "stokeslet_gradient_sum_segments",
    "stokeslet_matrix",
    "stokeslet_sum",
    "stokeslet_sum3",
    "stokeslet_sum3_packed",
    "stokeslet_sum_packed",
    "stokeslet_sum_segments",
    "stokeslet_tensor",
]

_DTYPE = {"double": np.float64, "single": np.float32}

_D2_MIN = 1e-36
"""Smallest nonzero |r|^2 for which the fast kernels use the single-precision estimate
of 1/|r|; a target with a pair closer than that is recomputed by the exact kernel."""
_D2_MIN_F32 = np.float32(_D2_MIN)
EXTENT_MAX = 2.0**50
"""Coordinates larger than this are scaled by a power of two (exactly) before the
double-precision kernels run, so that |r|^2 < 1e36 stays within float32 range."""

PAD = {"double": 16, "single": 32}
"""The sources are padded to a multiple of this: the lanes of one iteration of the
vectorised loop (unrolled twice: 2 x 8 doubles, 2 x 16 floats in 512-bit vectors)."""

_JIT = {"cache": True, "error_model": "numpy", "fastmath": {"reassoc", "contract"}}
"""Options of the pair-sum kernels: 'reassoc' lets LLVM vectorise the sums over
sources (it reorders them), 'contract' allows fused multiply-adds."""


def check_points(name: str, a: np.ndarray, ncols: int = 3) -> np.ndarray:
    """Return ``a`` as a C-contiguous float64 (n, ncols) array, or raise ValueError.

    ``a`` must be a real (integer or floating) array of shape (n, ncols) with
    finite entries; ``name`` is the argument's name in the error message.
    """
    return _points_and_extent(name, a, ncols)[0]


def _points_and_extent(name, a, ncols=3):
    """check_points and the largest absolute coordinate (one pass over the array)."""
    arr = np.asarray(a)
    checks.shape(name, arr, ("n", ncols))
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    extent = _abs_max(arr)
    if not math.isfinite(extent):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr, extent


@njit(cache=True)
def _abs_max(a):
    """max |a_ij| of a 2-D float64 array (0 if empty), inf if an entry is NaN or infinite;
    one compiled pass (the validation of every sum's arguments, a few per time step)."""
    m = 0.0
    finite = True
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            v = abs(a[i, j])
            finite &= v < np.inf  # False for inf and NaN
            m = max(m, v)
    return m if finite else np.inf


def stokeslet_tensor(r: np.ndarray) -> np.ndarray:
    """The Stokeslet G(r) = I/|r| + r r^T/|r|^3 (without 1/(8 pi mu)), plain numpy.

    The reference of the compiled sums: the kernel of H[f_h] and K[f_f] in the paper's
    Eq. (5) and of the boundary integral, Eq. (21); docs/model.md Eq. (2.1).

    Parameters
    ----------
    r : (..., 3) float array
        Separations x - y.

    Returns
    -------
    (..., 3, 3) float array
        G(r). No pair is skipped: r = 0 gives non-finite entries.
    """
    r = np.asarray(r, dtype=np.float64)
    if r.shape[-1:] != (3,):
        raise ValueError(f"r must have shape (..., 3), got {r.shape}")
    d = np.linalg.norm(r, axis=-1)
    inv = 1.0 / d
    eye = np.eye(3)
    return (
        eye * inv[..., None, None] + r[..., :, None] * r[..., None, :] * (inv**3)[..., None, None]
    )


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
def _target_sum_exact(x0, x1, x2, s):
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
def _target_sum_f64(x0, x1, x2, s):
    """Double-precision u = sum_j G(x - y_j) f_j at one target x = (x0, x1, x2), with
    s (6, N) as in _target_sum_exact and 1/|r|
    from _rsqrt_f64; recomputed by _target_sum_exact if a nonzero |r|^2 lies outside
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
        return _target_sum_exact(x0, x1, x2, s)
    return u0, u1, u2


@njit(**_JIT)
def _target_sum_f32(x0, x1, x2, s):
    """Single-precision u = sum_j G(x - y_j) f_j at one target (float32 inputs, s as in
    _target_sum_exact); the last entry flags a nonzero |r|^2 below 1e-36."""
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
def _target_sum3_exact(x0, x1, x2, s):
    """Exact double-precision sums of three force fields at the same sources, at one
    target x: u_k = sum_j G(x - y_j) f_k,j for k = 0, 1, 2, sharing r, 1/|r| and
    1/|r|^3 between the fields. s (12, N) holds the rows (y_x, y_y, y_z, f_0,x, f_0,y,
    f_0,z, f_1,x, ..., f_2,z); returns (u_0,x, u_0,y, u_0,z, u_1,x, ..., u_2,z).
    Per field the arithmetic of _target_sum_exact."""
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
def _target_sum3_f64(x0, x1, x2, s):
    """_target_sum3_exact with 1/|r| from _rsqrt_f64 (the arithmetic of _target_sum_f64
    per field); recomputed by _target_sum3_exact if a nonzero |r|^2 lies outside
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
        return _target_sum3_exact(x0, x1, x2, s)
    return a0, a1, a2, b0, b1, b2, c0, c1, c2


@njit(**_JIT)
def _target_gradient_exact(x0, x1, x2, s):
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
def _target_gradient_f64(x0, x1, x2, s):
    """Double-precision velocity gradient at one target (as _target_gradient_exact, with
    1/|r| from the refined estimate of _target_sum_f64)."""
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
        return _target_gradient_exact(x0, x1, x2, s)
    return w01, w02, w12, t, s00, s01, s02, s11, s12, s22


@njit(**_JIT)
def _target_gradient_f32(x0, x1, x2, s):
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


# --------------------------------------------------------------------------------------
# Loops over targets: one body, compiled serial and parallel
# --------------------------------------------------------------------------------------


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
def _store_gradient(out, i, g):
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


@njit(cache=True, error_model="numpy")
def finish_block(block, n, centre, scale):
    """Make block (6, n') of sources in its first n columns a block for block_sum:
    the padding columns n: get the first point with zero force (they add exactly zero),
    and the coordinates become the kernels' (y - centre) scale (see _prepare)."""
    for r in range(n, block.shape[1]):
        for a in range(3):
            block[a, r] = block[a, 0]
            block[3 + a, r] = 0.0
    if scale != 1.0 or centre[0] != 0.0 or centre[1] != 0.0 or centre[2] != 0.0:
        for r in range(block.shape[1]):
            for a in range(3):
                block[a, r] = (block[a, r] - centre[a]) * scale


@njit(cache=True, error_model="numpy")
def block_sum(out, j, t, s, single):
    """out[j] = sum_k G(t - y_k) f_k over one block of sources s (6, n') at one target
    t (3,): the per-target sum of stokeslet_sum, in double precision or (``single``)
    in float32 with the exact double fallback. s holds the rows (y_x, y_y, y_z, f_x,
    f_y, f_z) and t the target in the kernels' coordinates ((x - centre) scale, see
    _prepare), n' a multiple of PAD[precision] (sources of zero force as padding).
    For loops that build every target's own sources in cache (flowviz.stokes.quadrature,
    flowviz.sources), instead of storing them for stokeslet_sum_segments."""
    if single:
        u0, u1, u2, bad = _target_sum_f32(float32(t[0]), float32(t[1]), float32(t[2]),
                                          s.astype(np.float32))
        if bad:
            u0, u1, u2 = _target_sum_exact(t[0], t[1], t[2], s)
        out[j, 0], out[j, 1], out[j, 2] = u0, u1, u2
    else:
        out[j, 0], out[j, 1], out[j, 2] = _target_sum_f64(t[0], t[1], t[2], s)


@njit(cache=True, error_model="numpy")
def block_gradient(out, j, t, s, single):
    """out[j] = the velocity gradient of block_sum's sum (3, 3), [a, b] = du_a/dx_b
    (Eq. (2.3)); arguments as for block_sum."""
    if single:
        g, bad = _target_gradient_f32(float32(t[0]), float32(t[1]), float32(t[2]),
                                      s.astype(np.float32))
        if bad:
            _store_gradient(out, j, _target_gradient_exact(t[0], t[1], t[2], s))
        else:
            _store_gradient(out, j, g)
    else:
        _store_gradient(out, j, _target_gradient_f64(t[0], t[1], t[2], s))


@njit(cache=True, error_model="numpy")
def block_into(gradient, velocity, grad, j, t, s, single):
    """block_gradient into grad[j] if ``gradient``, else block_sum into velocity[j]:
    the one store of the loops that build every target's sources (velocity (M, 3) or
    grad (M, 3, 3); the other may be empty)."""
    if gradient:
        block_gradient(grad, j, t, s, single)
    else:
        block_sum(velocity, j, t, s, single)


def kernel_frame(targets: np.ndarray, points_bound: np.ndarray, precision: str):
    """(centre, scale) of the kernels' coordinates (x - centre) scale (see _prepare) for
    the targets (M, 3) and sources inside the bounding box of ``points_bound`` (K, 3),
    for block_sum and block_gradient. Sums in those coordinates are multiplied by
    scale (velocity) or scale^2 (gradient) to give the sums in the original ones."""
    x, x_extent = _points_and_extent("targets", targets)
    y, y_extent = _points_and_extent("points_bound", points_bound)
    if x.size == 0:
        return np.zeros(3), 1.0
    return _frame(x, x_extent, y, y_extent, precision)


@njit(cache=True)
def _pack_segments(y, f, offsets, pad, centre, scale):
    """Pack the sources y (N, 3), f (N, 3) segment by segment, in coordinates
    (y - centre) scale: segment k (rows offsets[k]:offsets[k + 1]) becomes a
    C-contiguous (6, n_k') block (y_x, y_y, y_z, f_x, f_y, f_z as in _prepare),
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
    """Segment k of a buffer packed by _pack_segments, as a C-contiguous (6, n_k') array."""
    lo, hi = packed[k], packed[k + 1]
    return b[6 * lo : 6 * hi].reshape((6, hi - lo))


def _target_loops(target_range):
    """The loops over targets (serial_and_parallel), with ``target_range`` = range
    (serial) or prange (numba threads). Each loop names its per-target kernel as a
    global: loops built by a factory over kernels passed in are not cached by numba
    (measured: 2.6 s of compilation in every process instead of a 0.75 s load), so the
    estimate's and the exact double loops are written out. t (M, 3) and s (6, N) (see
    _prepare) are in the kernel's precision; in single precision, a target flagged by the
    kernel (a nonzero |r|^2 below 1e-36) is recomputed by the exact double kernel from
    t64, s64; out is float64. The segmented loops give target i only the sources of its
    segment segment[i] of the packed buffers b, b64 (see _pack_segments)."""

    def sum_f64(t, s, out):
        for i in target_range(t.shape[0]):
            u = _target_sum_f64(t[i, 0], t[i, 1], t[i, 2], s)
            out[i, 0], out[i, 1], out[i, 2] = u

    def sum_f32(t, s, t64, s64, out):
        for i in target_range(t.shape[0]):
            u0, u1, u2, bad = _target_sum_f32(t[i, 0], t[i, 1], t[i, 2], s)
            if bad:
                u0, u1, u2 = _target_sum_exact(t64[i, 0], t64[i, 1], t64[i, 2], s64)
            out[i, 0] = u0
            out[i, 1] = u1
            out[i, 2] = u2

    def sum_exact(t, s, out):
        for i in target_range(t.shape[0]):
            u = _target_sum_exact(t[i, 0], t[i, 1], t[i, 2], s)
            out[i, 0], out[i, 1], out[i, 2] = u

    def sum3_f64(t, s, out):
        for i in target_range(t.shape[0]):
            u = _target_sum3_f64(t[i, 0], t[i, 1], t[i, 2], s)
            for k in range(3):
                out[k, i, 0] = u[3 * k]
                out[k, i, 1] = u[3 * k + 1]
                out[k, i, 2] = u[3 * k + 2]

    def sum3_exact(t, s, out):
        for i in target_range(t.shape[0]):
            u = _target_sum3_exact(t[i, 0], t[i, 1], t[i, 2], s)
            for k in range(3):
                out[k, i, 0] = u[3 * k]
                out[k, i, 1] = u[3 * k + 1]
                out[k, i, 2] = u[3 * k + 2]

    def gradient_f64(t, s, out):
        for i in target_range(t.shape[0]):
            g = _target_gradient_f64(t[i, 0], t[i, 1], t[i, 2], s)
            _store_gradient(out, i, g)

    def gradient_exact(t, s, out):
        for i in target_range(t.shape[0]):
            _store_gradient(out, i, _target_gradient_exact(t[i, 0], t[i, 1], t[i, 2], s))

    def gradient_f32(t, s, t64, s64, out):
        for i in target_range(t.shape[0]):
            g, bad = _target_gradient_f32(t[i, 0], t[i, 1], t[i, 2], s)
            if bad:
                g = _target_gradient_exact(t64[i, 0], t64[i, 1], t64[i, 2], s64)
            _store_gradient(out, i, g)

    def segments_sum_f64(t, b, offsets, segment, out):
        for i in target_range(t.shape[0]):
            s = _segment(b, offsets, segment[i])
            u = _target_sum_f64(t[i, 0], t[i, 1], t[i, 2], s)
            out[i, 0], out[i, 1], out[i, 2] = u

    def segments_sum_f32(t, b, t64, b64, offsets, segment, out):
        for i in target_range(t.shape[0]):
            s = _segment(b, offsets, segment[i])
            u0, u1, u2, bad = _target_sum_f32(t[i, 0], t[i, 1], t[i, 2], s)
            if bad:
                s64 = _segment(b64, offsets, segment[i])
                u0, u1, u2 = _target_sum_exact(t64[i, 0], t64[i, 1], t64[i, 2], s64)
            out[i, 0] = u0
            out[i, 1] = u1
            out[i, 2] = u2

    def segments_sum_exact(t, b, offsets, segment, out):
        for i in target_range(t.shape[0]):
            s = _segment(b, offsets, segment[i])
            u = _target_sum_exact(t[i, 0], t[i, 1], t[i, 2], s)
            out[i, 0], out[i, 1], out[i, 2] = u

    def segments_gradient_f64(t, b, offsets, segment, out):
        for i in target_range(t.shape[0]):
            s = _segment(b, offsets, segment[i])
            g = _target_gradient_f64(t[i, 0], t[i, 1], t[i, 2], s)
            _store_gradient(out, i, g)

    def segments_gradient_exact(t, b, offsets, segment, out):
        for i in target_range(t.shape[0]):
            s = _segment(b, offsets, segment[i])
            _store_gradient(out, i, _target_gradient_exact(t[i, 0], t[i, 1], t[i, 2], s))

    def segments_gradient_f32(t, b, t64, b64, offsets, segment, out):
        for i in target_range(t.shape[0]):
            s = _segment(b, offsets, segment[i])
            g, bad = _target_gradient_f32(t[i, 0], t[i, 1], t[i, 2], s)
            if bad:
                s64 = _segment(b64, offsets, segment[i])
                g = _target_gradient_exact(t64[i, 0], t64[i, 1], t64[i, 2], s64)
            _store_gradient(out, i, g)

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


_LOOPS = serial_and_parallel(_target_loops)
"""_LOOPS[parallel][(quantity, kernel)]: the compiled loops over targets; kernel is
"single" or one of DOUBLE_KERNELS."""

# the serial double loops by name, for the compiled entry points below
_SUM_ESTIMATE, _SUM_EXACT = _LOOPS[False][("sum", "estimate")], _LOOPS[False][("sum", "exact")]
_SUM3_ESTIMATE, _SUM3_EXACT = (_LOOPS[False][("sum3", "estimate")],
                               _LOOPS[False][("sum3", "exact")])
_SEGMENTS_ESTIMATE, _SEGMENTS_EXACT = (_LOOPS[False][("segments sum", "estimate")],
                                       _LOOPS[False][("segments sum", "exact")])


@njit(cache=True)
def serial_sum(t, s, out, exact):
    """The serial double-precision loop of :func:`stokeslet_sum` for compiled callers
    (the swimmer's time step, docs/model.md §7.4): t (M, 3) targets and s (6, N')
    sources packed by pack_sources (PAD["double"]), unscaled (all coordinates below
    2^50, as a swimmer's are); out (M, 3). ``exact`` picks the kernel
    (:func:`double_exact`); the arguments are not checked."""
    if exact:
        _SUM_EXACT(t, s, out)
    else:
        _SUM_ESTIMATE(t, s, out)


@njit(cache=True)
def serial_sum3(t, s, out, exact):
    """:func:`serial_sum` for :func:`stokeslet_sum3`: s (12, N') as Sources3 packs it,
    out (3, M, 3) (zeroed by the caller)."""
    if exact:
        _SUM3_EXACT(t, s, out)
    else:
        _SUM3_ESTIMATE(t, s, out)


@njit(cache=True)
def serial_segments_sum(t, b, packed, segment, out, exact):
    """:func:`serial_sum` for :func:`stokeslet_sum_segments`: b, packed from _pack_segments
    (centre 0, scale 1), segment (M,) the targets' segments, out (M, 3)."""
    if exact:
        _SEGMENTS_EXACT(t, b, packed, segment, out)
    else:
        _SEGMENTS_ESTIMATE(t, b, packed, segment, out)

_PAD_DOUBLE = PAD["double"]


@njit(cache=True)
def pack_segments(y, f, offsets):
    """The sources y (N, 3), f (N, 3) packed segment by segment (rows offsets[k]:
    offsets[k + 1] the segment k) for :func:`serial_segments_sum` and
    :func:`serial_cross_sum`: (b, packed) of _pack_segments in double precision,
    unscaled (centre 0, scale 1: coordinates below EXTENT_MAX)."""
    return _pack_segments(y, f, offsets, _PAD_DOUBLE, np.zeros(3), 1.0)


@njit(cache=True)
def serial_cross_sum(t, group, b, packed, out, exact):
    """The Stokeslet sums at targets from every segment of the sources but their own:
    u_i = sum_{k != group[i]} sum_{j in k} G(x_i - y_j) f_j, serial, double precision.

    t (M, 3) targets, group (M,) the segment each belongs to, b and packed the
    sources packed by :func:`pack_segments` (a segment: one body's point forces),
    out (M, 3). The sum of several bodies in one fluid at each body from the others
    (sperm.group; the pairs within a body are that body's own operators, so none
    is counted twice); ``exact`` picks the kernel (:func:`double_exact`). Per segment
    the arithmetic of :func:`serial_sum`; the segments are added in order."""
    for i in range(t.shape[0]):
        u0 = 0.0
        u1 = 0.0
        u2 = 0.0
        for k in range(packed.shape[0] - 1):
            if k == group[i]:
                continue
            s = _segment(b, packed, k)
            if exact:
                v0, v1, v2 = _target_sum_exact(t[i, 0], t[i, 1], t[i, 2], s)
            else:
                v0, v1, v2 = _target_sum_f64(t[i, 0], t[i, 1], t[i, 2], s)
            u0 += v0
            u1 += v1
            u2 += v2
        out[i, 0] = u0
        out[i, 1] = u1
        out[i, 2] = u2


# --------------------------------------------------------------------------------------
# The double-precision kernel of this CPU
# --------------------------------------------------------------------------------------
DOUBLE_KERNELS = ("estimate", "exact")
"""The two double-precision kernels: 1/|r| from the float32 estimate refined in double
precision (fastest with 512-bit vectors), or from sqrt and divide (fastest on some
AVX2 CPUs, e.g. AMD Zen 3: 1.42 against 0.75 Gpairs/s there). Both are ~1 ulp."""
KERNEL_ENV = "FLOWVIZ_DOUBLE_KERNEL"
"""Environment variable that pins the double-precision kernel (one of DOUBLE_KERNELS)."""
_chosen: dict[str, str] = {}


def _cpu_key() -> str:
    """What identifies this CPU's choice: model name, vector extensions, numba version."""
    import numba

    model, flags = "", ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "model name" and not model:
                    model = value.strip()
                elif key.strip() == "flags" and not flags:
                    flags = " ".join(x for x in value.split() if x.startswith(("avx", "fma")))
    except OSError:
        import platform

        model = platform.processor() or platform.machine()
    return f"{model} | {flags} | numba {numba.__version__}"


def _cache_file():
    import os
    from pathlib import Path

    root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(root) / "flowviz" / "double_kernel.json"


def measure_double_kernels(n_targets: int = 256, n_sources: int = 4096,
                           repeat: int = 9) -> dict[str, float]:
    """Thread CPU seconds of one serial Stokeslet sum (n_targets x n_sources) by each kernel.

    Best of ``repeat`` interleaved runs, after a first call that compiles (or loads)
    the loops; thread CPU time, so that other processes on the machine matter less.

    Returns
    -------
    dict
        {kernel name: seconds} for the names of DOUBLE_KERNELS.
    """
    import time

    rng = np.random.default_rng(0)
    t, _, _, s64, _ = _prepare(rng.random((n_targets, 3)), rng.random((n_sources, 3)),
                               rng.standard_normal((n_sources, 3)), "double", False)
    out = np.empty((n_targets, 3))
    loops = {name: _LOOPS[False][("sum", name)] for name in DOUBLE_KERNELS}
    seconds = dict.fromkeys(DOUBLE_KERNELS, np.inf)
    for loop in loops.values():
        loop(t, s64, out)
    for _ in range(repeat):
        for name, loop in loops.items():
            start = time.thread_time()
            loop(t, s64, out)
            seconds[name] = min(seconds[name], time.thread_time() - start)
    return seconds


def double_kernel() -> str:
    """The double-precision kernel of this CPU, one of DOUBLE_KERNELS.

    Chosen once per process: the environment variable FLOWVIZ_DOUBLE_KERNEL if set;
    else the choice cached for this CPU (model, vector extensions, numba version) in
    $XDG_CACHE_HOME/flowviz/double_kernel.json (default ~/.cache); else measured
    (:func:`measure_double_kernels`, about 0.1 s after compilation): the faster,
    and "estimate" unless "exact" is at least 5 % faster; the measurement is cached.
    Bit-for-bit results (and an exact resume) need the same kernel: pin it with the
    environment variable when runs move between machines.

    Raises
    ------
    ValueError
        FLOWVIZ_DOUBLE_KERNEL holds a name that is not in DOUBLE_KERNELS.
    """
    if "double" in _chosen:
        return _chosen["double"]
    import json
    import os

    pinned = os.environ.get(KERNEL_ENV)
    if pinned is not None:
        checks.choice(KERNEL_ENV, pinned, DOUBLE_KERNELS)
        _chosen["double"] = pinned
        return pinned
    key, path = _cpu_key(), _cache_file()
    try:
        cached = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        cached = {}
    entry = cached.get(key) if isinstance(cached, dict) else None
    if isinstance(entry, dict) and entry.get("kernel") in DOUBLE_KERNELS:
        _chosen["double"] = entry["kernel"]
        return entry["kernel"]
    seconds = measure_double_kernels()
    name = "exact" if seconds["exact"] < 0.95 * seconds["estimate"] else "estimate"
    cached = cached if isinstance(cached, dict) else {}
    cached[key] = {"kernel": name, "seconds": seconds}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(cached, indent=1), encoding="utf-8")
        tmp.replace(path)
    except OSError:
        pass  # a read-only home: measured again by the next process
    _chosen["double"] = name
    return name


def double_exact() -> bool:
    """Whether :func:`double_kernel` is "exact": the ``exact`` flag of :func:`serial_sum`."""
    return double_kernel() == "exact"


def _loop(quantity: str, precision: str, parallel: bool):
    """The compiled loop over targets of ``quantity`` in ``precision``."""
    return _LOOPS[bool(parallel)][(quantity, double_kernel() if precision == "double"
                                   else precision)]


# --------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------


def _prepare(targets, points, forces, precision, parallel):
    """Validate the arguments; return (t, s, t64, s64, scale) for the loops over targets.

    t (M, 3) holds the targets and s (6, N') the sources (y_x, y_y, y_z, f_x, f_y, f_z),
    padded to N' (a multiple of PAD) by sources of zero force, in the kernel's
    precision; t64 and s64 are the same in double precision (for the exact
    fallback). The coordinates are multiplied by scale = 2^-k (exact); since
    G(c r) = G(r)/c, u = scale u' and grad u = scale^2 grad' u'. In double precision
    scale = 1 unless a coordinate exceeds 2^50 (so |r|^2 stays below 1e36). In single
    precision the coordinates are centred on the point set and scaled to unit extent,
    so that their rounding to float32 is relative to the extent of the point set.
    """
    x, x_extent, y, y_extent, f = _validate(targets, points, forces, precision, parallel)
    s64 = pack_sources(y, f, PAD[precision])
    if x.size == 0 or y.shape[0] == 0:
        dtype = _DTYPE[precision]
        return x.astype(dtype), s64.astype(dtype), x, s64, 1.0
    centre, scale = _frame(x, x_extent, y, y_extent, precision)
    if scale == 1.0 and precision == "double":
        return x, s64, x, s64, 1.0
    t64 = (x - centre) * scale
    s64[:3] = (s64[:3] - centre[:, None]) * scale
    dtype = _DTYPE[precision]
    return t64.astype(dtype, copy=False), s64.astype(dtype, copy=False), t64, s64, scale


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


def _check_parallel(parallel) -> None:
    checks.boolean("parallel", parallel)


def _validate(targets, points, forces, precision, parallel):
    """Check the arguments of the sums; return (x, x_extent, y, y_extent, f): the targets,
    points and forces as float64 (n, 3) arrays and the largest absolute coordinates."""
    checks.precision(precision)
    _check_parallel(parallel)
    x, x_extent = _points_and_extent("targets", targets)
    y, y_extent = _points_and_extent("points", points)
    f = check_points("forces", forces)
    if f.shape[0] != y.shape[0]:
        raise ValueError(f"forces must have one row per point ({y.shape[0]}), got {f.shape[0]}")
    return x, x_extent, y, y_extent, f


def _frame(x, x_extent, y, y_extent, precision):
    """(centre, scale) of the kernels' coordinates (x - centre) scale (see _prepare), for
    non-empty targets x and points y of largest absolute coordinates x_extent, y_extent."""
    if precision == "double":
        extent = max(x_extent, y_extent)
        if extent <= EXTENT_MAX:
            return np.zeros(3), 1.0
        centre = np.zeros(3)
    else:
        both = np.concatenate([x, y])
        centre = 0.5 * (both.min(axis=0) + both.max(axis=0))
        extent = np.max(np.abs(both - centre))
    return centre, (2.0 ** -np.round(np.log2(extent)) if extent > 0 else 1.0)


def stokeslet_sum(
    targets: np.ndarray,
    points: np.ndarray,
    forces: np.ndarray,
    precision: str = "double",
    parallel: bool = True,
) -> np.ndarray:
    """The Stokeslet sum u_i = sum_j G(x_i - y_j) f_j (no 1/(8 pi mu) factor).

    The discrete form of the single-layer integrals of the paper (H[f_h] and the
    Stokeslet part of K[f_f]); docs/model.md §2, Eq. (2.2). Coincident pairs (r = 0)
    are skipped.

    Parameters
    ----------
    targets : (M, 3) float array
        The targets x_i.
    points : (N, 3) float array
        The source points y_j.
    forces : (N, 3) float array
        The point forces f_j.
    precision : {"double", "single"}, optional
        "double" (relative error ~1e-15, default) or "single" (float32 arithmetic,
        relative error ~1e-6; pairs closer than the float32 resolution of the
        coordinates, about 1e-7 of the extent of the point set, count as coincident).
    parallel : bool, optional
        numba threads over targets (True, default) or the serial kernel (False), for
        small sums inside the time step.

    Returns
    -------
    (M, 3) float64 array
        u_i.

    Raises
    ------
    ValueError
        Arrays of the wrong shape or with NaN/inf, unknown precision.
    """
    t, s, t64, s64, scale = _prepare(targets, points, forces, precision, parallel)
    out = np.empty((t.shape[0], 3))
    loop = _loop("sum", precision, parallel)
    if precision == "double":
        loop(t, s, out)
    else:
        loop(t, s, t64, s64, out)
    return out if scale == 1.0 else scale * out


def stokeslet_sum3(
    targets: np.ndarray,
    points: np.ndarray,
    forces: np.ndarray,
    parallel: bool = True,
) -> np.ndarray:
    """Three Stokeslet sums at the same sources and targets in one pass, double precision:
    u_k,i = sum_j G(x_i - y_j) f_k,j for k = 0, 1, 2 (docs/model.md §2.3).

    Each pair's r, 1/|r| and 1/|r|^3 serve the three force fields, so the three sums
    cost about 1.6 of :func:`stokeslet_sum` (measured 70 against 126 us for 137 targets
    and 320 sources, serial; for the head's three border-row
    functionals of the swimmer, docs/model.md §7.3). Per field the arithmetic of
    stokeslet_sum in double precision with the kernel of :func:`double_kernel`
    (agreement to rounding); coincident pairs are skipped.

    Parameters
    ----------
    targets : (M, 3) float array
    points : (N, 3) float array
    forces : (3, N, 3) float array
        The three force fields f_k at the points.
    parallel : bool, optional
        As for :func:`stokeslet_sum`.

    Returns
    -------
    (3, M, 3) float64 array
        u_k,i.

    Raises
    ------
    ValueError
        As for :func:`stokeslet_sum`; forces not of shape (3, N, 3).
    """
    return stokeslet_sum3_packed(targets, Sources3(points, forces), parallel)


class Sources3:
    """The sources of :func:`stokeslet_sum3` checked and packed once, for sums at fixed
    sources and changing targets (the head's border-row functionals, docs/model.md §7.3).

    Parameters
    ----------
    points : (N, 3) float array
    forces : (3, N, 3) float array
        As for :func:`stokeslet_sum3`.

    Raises
    ------
    ValueError
        As for :func:`stokeslet_sum3`.
    """

    def __init__(self, points: np.ndarray, forces: np.ndarray) -> None:
        f = np.asarray(forces)
        checks.shape("forces", f, (3, "n", 3))
        y, self.extent = _points_and_extent("points", points)
        f = check_points("forces", f.transpose(1, 0, 2).reshape(-1, 9), 9)  # row j: f_0,j..f_2,j
        if f.shape[0] != y.shape[0]:
            raise ValueError(f"forces must have one row per point ({y.shape[0]}), "
                             f"got {f.shape[0]}")
        #: (12, N') points and forces, padded as in _prepare
        self.packed = pack_sources(y, f, PAD["double"])
        self.points = y


class PackedPoints:
    """Source points checked and packed once, for double-precision Stokeslet sums with
    changing forces at fixed points (the head's quadrature points in the swimmer's
    time step, flowviz.stokes.single_layer.SingleLayer.evaluate): :func:`stokeslet_sum_packed`.

    Parameters
    ----------
    points : (N, 3) float array

    Raises
    ------
    ValueError
        As for :func:`stokeslet_sum`.
    """

    def __init__(self, points: np.ndarray) -> None:
        y, self.extent = _points_and_extent("points", points)
        #: (6, N') points and zero forces, padded as in _prepare
        self.packed = pack_sources(y, np.zeros((y.shape[0], 3)), PAD["double"])
        self.points = y


@njit(cache=True)
def _fill_forces(s, f):
    """Copy the forces f (N, 3) into rows 3..5 of the packed sources s (6, N'); False if
    an entry is NaN or infinite (one compiled pass)."""
    finite = True
    for j in range(f.shape[0]):
        for a in range(3):
            v = f[j, a]
            finite &= abs(v) < np.inf
            s[3 + a, j] = v
    return finite


def stokeslet_sum_packed(targets: np.ndarray, points: PackedPoints, forces: np.ndarray,
                         parallel: bool = True) -> np.ndarray:
    """:func:`stokeslet_sum` in double precision at the packed ``points`` (a
    :class:`PackedPoints`) with the point forces ``forces`` (N, 3): the same loops, the
    points' checks and packing done once. (M, 3)."""
    _check_parallel(parallel)
    x, x_extent = _points_and_extent("targets", targets)
    f = np.asarray(forces)
    if f.shape != points.points.shape or f.dtype.kind not in "iuf":
        raise ValueError(f"forces must be a real array of shape {points.points.shape}, "
                         f"got {f.dtype} {f.shape}")
    s = points.packed.copy()
    if not _fill_forces(s, np.ascontiguousarray(f, dtype=np.float64)):
        raise ValueError("forces contains NaN or infinite values")
    out = np.empty((x.shape[0], 3))
    if x.size == 0 or s.shape[1] == 0:
        out[:] = 0.0
        return out
    centre, scale = _frame(x, x_extent, points.points, points.extent, "double")
    if scale != 1.0:
        x = (x - centre) * scale
        s[:3] = (s[:3] - centre[:, None]) * scale
    _loop("sum", "double", parallel)(x, s, out)
    return out if scale == 1.0 else scale * out


def stokeslet_sum3_packed(targets: np.ndarray, sources: Sources3,
                          parallel: bool = True) -> np.ndarray:
    """:func:`stokeslet_sum3` at the packed ``sources`` (a :class:`Sources3`), (3, M, 3)."""
    _check_parallel(parallel)
    x, x_extent = _points_and_extent("targets", targets)
    y, s = sources.points, sources.packed
    out = np.zeros((3, x.shape[0], 3))
    if x.size == 0 or y.shape[0] == 0:
        return out
    centre, scale = _frame(x, x_extent, y, sources.extent, "double")
    if scale != 1.0:
        x = (x - centre) * scale
        s = s.copy()
        s[:3] = (s[:3] - centre[:, None]) * scale
    _loop("sum3", "double", parallel)(x, s, out)
    return out if scale == 1.0 else scale * out


def stokeslet_gradient_sum(
    targets: np.ndarray,
    points: np.ndarray,
    forces: np.ndarray,
    precision: str = "double",
    parallel: bool = True,
) -> np.ndarray:
    """The velocity gradient of :func:`stokeslet_sum` at the targets, analytic.

    d/dx_b [G_ac f_c] = (r_a f_b - f_a r_b + delta_ab (r.f)) / r^3 - 3 r_a r_b (r.f) / r^5
    (docs/model.md §2, Eq. (2.3)); coincident pairs are skipped.

    Parameters
    ----------
    targets : (M, 3) float array
    points : (N, 3) float array
    forces : (N, 3) float array
    precision : {"double", "single"}, optional
    parallel : bool, optional
        As for :func:`stokeslet_sum`.

    Returns
    -------
    (M, 3, 3) float64 array
        [i, a, b] = du_a/dx_b at target i.

    Raises
    ------
    ValueError
        As for :func:`stokeslet_sum`.
    """
    t, s, t64, s64, scale = _prepare(targets, points, forces, precision, parallel)
    out = np.empty((t.shape[0], 3, 3))
    loop = _loop("gradient", precision, parallel)
    if precision == "double":
        loop(t, s, out)
    else:
        loop(t, s, t64, s64, out)
    return out if scale == 1.0 else scale**2 * out


def _segments(offsets, segment, n_targets, n_points):
    """Validate the segment arguments of the segmented sums; return them as int64 arrays."""
    off = np.asarray(offsets)
    if off.ndim != 1 or off.size < 1 or off.dtype.kind not in "iu":
        raise ValueError(f"offsets must be a 1-d integer array of length >= 1, got "
                         f"shape {off.shape} and dtype {off.dtype}")
    off = np.ascontiguousarray(off, dtype=np.int64)
    if off[0] != 0 or off[-1] != n_points or np.any(np.diff(off) < 0):
        raise ValueError(f"offsets must be non-decreasing from 0 to the number of points "
                         f"({n_points}), got {off[0]} .. {off[-1]}")
    n_segments = off.size - 1
    if segment is None:
        if n_segments != n_targets:
            raise ValueError(f"offsets must have one entry per target plus one "
                             f"({n_targets + 1}) when segment is None, got {off.size}")
        return off, np.arange(n_targets, dtype=np.int64)
    seg = np.asarray(segment)
    if seg.shape != (n_targets,) or seg.dtype.kind not in "iu":
        raise ValueError(f"segment must be an integer array of shape ({n_targets},), got "
                         f"shape {seg.shape} and dtype {seg.dtype}")
    seg = np.ascontiguousarray(seg, dtype=np.int64)
    if seg.size and (seg.min() < 0 or seg.max() >= n_segments):
        raise ValueError(f"segment entries must lie in [0, {n_segments}), got "
                         f"{seg.min()} .. {seg.max()}")
    return off, seg


def _segments_sum(quantity, targets, points, forces, offsets, segment, precision, parallel):
    """The segmented loops of stokeslet_sum_segments / stokeslet_gradient_sum_segments."""
    x, x_extent, y, y_extent, f = _validate(targets, points, forces, precision, parallel)
    off, seg = _segments(offsets, segment, x.shape[0], y.shape[0])
    out = np.zeros((x.shape[0], 3) if quantity == "sum" else (x.shape[0], 3, 3))
    if x.size == 0 or y.size == 0:
        return out
    centre, scale = _frame(x, x_extent, y, y_extent, precision)
    t64 = x if scale == 1.0 and precision == "double" else (x - centre) * scale
    b64, packed = _pack_segments(y, f, off, PAD[precision], centre, scale)
    loop = _loop("segments " + quantity, precision, parallel)
    if precision == "double":
        loop(t64, b64, packed, seg, out)
    else:
        loop(t64.astype(np.float32), b64.astype(np.float32), t64, b64, packed, seg, out)
    return out if scale == 1.0 else scale ** (1 if quantity == "sum" else 2) * out


def stokeslet_sum_segments(
    targets: np.ndarray,
    points: np.ndarray,
    forces: np.ndarray,
    offsets: np.ndarray,
    segment: np.ndarray | None = None,
    precision: str = "double",
    parallel: bool = True,
) -> np.ndarray:
    """u_i = sum_{j in segment k_i} G(x_i - y_j) f_j: many small sums in one kernel call.

    The sources are cut into segments, segment k being the rows
    offsets[k]:offsets[k + 1] of points and forces; target i sums over segment
    k_i = segment[i], or over its own segment k_i = i when ``segment`` is None
    (then offsets has M + 1 entries). Per target it is exactly stokeslet_sum of
    that segment (the same per-pair arithmetic, docs/model.md §2.3), for the
    near-field corrections of flowviz (a per-target rule near a surface or a line).

    Parameters
    ----------
    targets, points, forces, precision, parallel : as for stokeslet_sum (in single
        precision the coordinates are scaled by the extent of all targets and points)
    offsets : (S + 1,) non-decreasing integers from 0 to N
    segment : (M,) integers in [0, S), or None

    Raises
    ------
    ValueError : as for stokeslet_sum; offsets or segment of the wrong shape, type or range.
    """
    return _segments_sum("sum", targets, points, forces, offsets, segment, precision, parallel)


def stokeslet_gradient_sum_segments(
    targets: np.ndarray,
    points: np.ndarray,
    forces: np.ndarray,
    offsets: np.ndarray,
    segment: np.ndarray | None = None,
    precision: str = "double",
    parallel: bool = True,
) -> np.ndarray:
    """Velocity gradient of stokeslet_sum_segments, (M, 3, 3), [i, a, b] = du_a/dx_b.

    Per target exactly stokeslet_gradient_sum of its segment (Eq. (2.3) of
    docs/model.md); arguments and errors as for stokeslet_sum_segments.
    """
    return _segments_sum("gradient", targets, points, forces, offsets, segment, precision,
                         parallel)


@njit(cache=True, error_model="numpy")
def _matrix(x, y, out):
    for i in range(x.shape[0]):
        for j in range(y.shape[0]):
            r0 = x[i, 0] - y[j, 0]
            r1 = x[i, 1] - y[j, 1]
            r2 = x[i, 2] - y[j, 2]
            d2 = r0 * r0 + r1 * r1 + r2 * r2
            if d2 == 0.0:
                for a in range(3):
                    for b in range(3):
                        out[3 * i + a, 3 * j + b] = 0.0
                continue
            inv = 1.0 / np.sqrt(d2)
            inv3 = inv * inv * inv
            out[3 * i, 3 * j] = inv + r0 * r0 * inv3
            out[3 * i, 3 * j + 1] = r0 * r1 * inv3
            out[3 * i, 3 * j + 2] = r0 * r2 * inv3
            out[3 * i + 1, 3 * j] = r1 * r0 * inv3
            out[3 * i + 1, 3 * j + 1] = inv + r1 * r1 * inv3
            out[3 * i + 1, 3 * j + 2] = r1 * r2 * inv3
            out[3 * i + 2, 3 * j] = r2 * r0 * inv3
            out[3 * i + 2, 3 * j + 1] = r2 * r1 * inv3
            out[3 * i + 2, 3 * j + 2] = inv + r2 * r2 * inv3


def stokeslet_matrix(targets: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The dense matrix of the Stokeslet sum, block (i, j) = G(x_i - y_j).

    ``stokeslet_matrix(x, y) @ f.ravel()`` equals ``stokeslet_sum(x, y, f).ravel()``;
    used to assemble boundary-element and slender-body matrices (docs/model.md §2).
    Exact double precision, serial.

    Parameters
    ----------
    targets : (M, 3) float array
        The targets x_i.
    points : (N, 3) float array
        The source points y_j.

    Returns
    -------
    (3M, 3N) float64 array
        The blocks G(x_i - y_j), zero where x_i = y_j.
    """
    x = check_points("targets", targets)
    y = check_points("points", points)
    out = np.empty((3 * x.shape[0], 3 * y.shape[0]))
    _matrix(x, y, out)
    return out
