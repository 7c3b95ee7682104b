"""The Stokeslet G(r): its numpy reference, its dense matrix, and the checks and
coordinate frame of the compiled sums' arguments.

G(r) = I/|r| + r r^T/|r|^3 is the paper's Green's function without the factor
1/(8 pi mu) (docs/model.md §2, Eq. (2.1)): a point force f at y makes the velocity
u(x) = G(x - y) f / (8 pi mu). Every Stokeslet evaluation of the package (the head's
boundary elements, the slender-body operator, the flagellum-head coupling, flow
fields) goes through flowviz.stokes: this module (the reference and the matrix),
flowviz.stokes.sums (the sums and their gradient), flowviz.stokes.pair_sums (the
compiled per-target sums they run), flowviz.stokes.target_loops (the loops over
targets and the entry points for compiled callers), flowviz.stokes.kernel_choice (the
double-precision kernel of the CPU) and flowviz.stokes.blocks (the building blocks of
loops that make every target's own sources).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from flowviz.runfile import checks

__all__ = [
    "EXTENT_MAX",
    "abs_max",
    "check_points",
    "coordinate_frame",
    "points_and_extent",
    "stokeslet_matrix",
    "stokeslet_tensor",
]

EXTENT_MAX = 2.0**50
"""Coordinates larger than this are scaled by a power of two (exactly) before the
double-precision kernels run, so that |r|^2 < 1e36 stays within float32 range."""


def check_points(name: str, a: np.ndarray, ncols: int = 3) -> np.ndarray:
    """Return ``a`` as a C-contiguous float64 (n, ncols) array, or raise ValueError.

    ``a`` must be a real (integer or floating) array of shape (n, ncols) with
    finite entries; ``name`` is the argument's name in the error message.
    """
    return points_and_extent(name, a, ncols)[0]


def points_and_extent(name, a, ncols=3):
    """check_points and the largest absolute coordinate (one pass over the array)."""
    arr = np.asarray(a)
    checks.shape(name, arr, ("n", ncols))
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    extent = abs_max(arr)
    if not math.isfinite(extent):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr, extent


@njit(cache=True)
def abs_max(a):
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


def coordinate_frame(x, x_extent, y, y_extent, precision):
    """(centre, scale) of the kernels' coordinates (x - centre) scale, for non-empty
    targets x and points y of largest absolute coordinates x_extent, y_extent.

    scale = 2^-k is exact, and since G(c r) = G(r)/c, a sum u' in those coordinates
    gives u = scale u' and grad u = scale^2 grad' u'. In double precision scale = 1
    unless a coordinate exceeds EXTENT_MAX (so |r|^2 stays below 1e36, the range of
    the single-precision estimate of 1/|r|). In single precision the coordinates are
    centred on the point set and scaled to unit extent, so that their rounding to
    float32 is relative to the extent of the point set.
    """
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
    targets, points : (M, 3) and (N, 3) float arrays, the targets x_i and the sources y_j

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
