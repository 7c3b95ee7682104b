"""Building blocks for numba loops that make every target's own sources in cache.

The near-field corrections of flowviz.stokes.near_field and flowviz.near_rules build, target
by target, a (6, n') block of sources (rows y_x, y_y, y_z, f_x, f_y, f_z, n' a
multiple of PAD[precision]; finish_block pads it and moves it to the kernels'
coordinates of kernel_frame) and sum over it at once (block_sum, block_gradient,
block_into): the per-target sums of flowviz.stokes.sums without storing the sources
for a segmented call.
"""

from __future__ import annotations

import numpy as np
from numba import float32, njit

from flowviz.stokes.pair_sums import (
    store_gradient,
    target_gradient_exact,
    target_gradient_f32,
    target_gradient_f64,
    target_sum_exact,
    target_sum_f32,
    target_sum_f64,
)
from flowviz.stokes.stokeslet import coordinate_frame, points_and_extent

__all__ = [
    "block_gradient",
    "block_into",
    "block_sum",
    "finish_block",
    "kernel_frame",
]


@njit(cache=True, error_model="numpy")
def finish_block(block, n, centre, scale):
    """Make block (6, n') of sources in its first n columns a block for block_sum:
    the padding columns n: get the first point with zero force (they add exactly zero),
    and the coordinates become the kernels' (y - centre) scale (coordinate_frame)."""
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
    f_y, f_z) and t the target in the kernels' coordinates ((x - centre) scale,
    coordinate_frame), n' a multiple of PAD[precision] (sources of zero force as
    padding)."""
    if single:
        u0, u1, u2, bad = target_sum_f32(float32(t[0]), float32(t[1]), float32(t[2]),
                                         s.astype(np.float32))
        if bad:
            u0, u1, u2 = target_sum_exact(t[0], t[1], t[2], s)
        out[j, 0], out[j, 1], out[j, 2] = u0, u1, u2
    else:
        out[j, 0], out[j, 1], out[j, 2] = target_sum_f64(t[0], t[1], t[2], s)


@njit(cache=True, error_model="numpy")
def block_gradient(out, j, t, s, single):
    """out[j] = the velocity gradient of block_sum's sum (3, 3), [a, b] = du_a/dx_b
    (Eq. (2.3)); arguments as for block_sum."""
    if single:
        g, bad = target_gradient_f32(float32(t[0]), float32(t[1]), float32(t[2]),
                                     s.astype(np.float32))
        if bad:
            store_gradient(out, j, target_gradient_exact(t[0], t[1], t[2], s))
        else:
            store_gradient(out, j, g)
    else:
        store_gradient(out, j, target_gradient_f64(t[0], t[1], t[2], s))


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
    """(centre, scale) of the kernels' coordinates (x - centre) scale (coordinate_frame) for
    the targets (M, 3) and sources inside the bounding box of ``points_bound`` (K, 3),
    for block_sum and block_gradient. Sums in those coordinates are multiplied by
    scale (velocity) or scale^2 (gradient) to give the sums in the original ones."""
    x, x_extent = points_and_extent("targets", targets)
    y, y_extent = points_and_extent("points_bound", points_bound)
    if x.size == 0:
        return np.zeros(3), 1.0
    return coordinate_frame(x, x_extent, y, y_extent, precision)

