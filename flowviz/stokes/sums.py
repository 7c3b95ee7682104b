"""The Stokeslet sums and their gradient: u_i = sum_j G(x_i - y_j) f_j (docs/model.md §2).

Each sum checks its arguments, packs the sources (flowviz.stokes.target_loops), moves
the coordinates to the kernels' frame (flowviz.stokes.stokeslet.coordinate_frame) and
runs the compiled loop over targets of its precision; the double precision uses the
kernel of this CPU (flowviz.stokes.kernel_choice). The parallel loops split the targets
over numba threads; the serial ones (``parallel=False``) are for the small sums inside
the time step. stokeslet_sum3 sums three force fields at the same sources in one pass
(r, 1/|r| and 1/|r|^3 shared); stokeslet_sum3_packed is the same at sources checked and
packed once (Sources3), stokeslet_sum_packed the plain sum at points packed once with
changing forces (PackedPoints). The segmented sums (stokeslet_sum_segments,
stokeslet_gradient_sum_segments) run the same per-target sums, each target over its own
segment of the sources, so that many small near-field sums are one kernel call.
"""

from __future__ import annotations

import numpy as np

from flowviz.runfile import checks
from flowviz.stokes.kernel_choice import double_kernel
from flowviz.stokes.pair_sums import PAD
from flowviz.stokes.stokeslet import check_points, coordinate_frame, points_and_extent
from flowviz.stokes.target_loops import LOOPS, fill_forces, pack_segments, pack_sources

__all__ = [
    "PackedPoints",
    "Sources3",
    "stokeslet_gradient_sum",
    "stokeslet_gradient_sum_segments",
    "stokeslet_sum",
    "stokeslet_sum3",
    "stokeslet_sum3_packed",
    "stokeslet_sum_packed",
    "stokeslet_sum_segments",
]

_DTYPE = {"double": np.float64, "single": np.float32}


def _loop(quantity: str, precision: str, parallel: bool):
    """The compiled loop over targets of ``quantity`` in ``precision``."""
    return LOOPS[bool(parallel)][(quantity, double_kernel() if precision == "double"
                                   else precision)]


def _prepare(targets, points, forces, precision, parallel):
    """Validate the arguments; return (t, s, t64, s64, scale) for the loops over targets.

    t (M, 3) holds the targets and s (6, N') the sources (y_x, y_y, y_z, f_x, f_y, f_z),
    padded to N' (a multiple of PAD) by sources of zero force, in the kernel's
    precision; t64 and s64 are the same in double precision (for the exact
    fallback). The coordinates are those of coordinate_frame, (x - centre) scale with
    scale = 2^-k, so that u = scale u' and grad u = scale^2 grad' u'.
    """
    x, x_extent, y, y_extent, f = _validate(targets, points, forces, precision, parallel)
    s64 = pack_sources(y, f, PAD[precision])
    if x.size == 0 or y.shape[0] == 0:
        dtype = _DTYPE[precision]
        return x.astype(dtype), s64.astype(dtype), x, s64, 1.0
    centre, scale = coordinate_frame(x, x_extent, y, y_extent, precision)
    if scale == 1.0 and precision == "double":
        return x, s64, x, s64, 1.0
    t64 = (x - centre) * scale
    s64[:3] = (s64[:3] - centre[:, None]) * scale
    dtype = _DTYPE[precision]
    return t64.astype(dtype, copy=False), s64.astype(dtype, copy=False), t64, s64, scale


def _check_parallel(parallel) -> None:
    checks.boolean("parallel", parallel)


def _validate(targets, points, forces, precision, parallel):
    """Check the arguments of the sums; return (x, x_extent, y, y_extent, f): the targets,
    points and forces as float64 (n, 3) arrays and the largest absolute coordinates."""
    checks.precision(precision)
    _check_parallel(parallel)
    x, x_extent = points_and_extent("targets", targets)
    y, y_extent = points_and_extent("points", points)
    f = check_points("forces", forces)
    if f.shape[0] != y.shape[0]:
        raise ValueError(f"forces must have one row per point ({y.shape[0]}), got {f.shape[0]}")
    return x, x_extent, y, y_extent, f



def stokeslet_sum(targets: np.ndarray, points: np.ndarray, forces: np.ndarray,
                  precision: str = "double", parallel: bool = True) -> np.ndarray:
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

    Each pair's r, 1/|r| and 1/|r|^3 serve the three force fields (the head's three
    border-row functionals of the swimmer, docs/model.md §7.3). Per field the arithmetic of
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
        y, self.extent = points_and_extent("points", points)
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
        y, self.extent = points_and_extent("points", points)
        #: (6, N') points and zero forces, padded as in _prepare
        self.packed = pack_sources(y, np.zeros((y.shape[0], 3)), PAD["double"])
        self.points = y


def stokeslet_sum_packed(targets: np.ndarray, points: PackedPoints, forces: np.ndarray,
                         parallel: bool = True) -> np.ndarray:
    """:func:`stokeslet_sum` in double precision at the packed ``points`` (a
    :class:`PackedPoints`) with the point forces ``forces`` (N, 3): the same loops, the
    points' checks and packing done once. (M, 3)."""
    _check_parallel(parallel)
    x, x_extent = points_and_extent("targets", targets)
    f = np.asarray(forces)
    if f.shape != points.points.shape or f.dtype.kind not in "iuf":
        raise ValueError(f"forces must be a real array of shape {points.points.shape}, "
                         f"got {f.dtype} {f.shape}")
    s = points.packed.copy()
    if not fill_forces(s, np.ascontiguousarray(f, dtype=np.float64)):
        raise ValueError("forces contains NaN or infinite values")
    out = np.empty((x.shape[0], 3))
    if x.size == 0 or s.shape[1] == 0:
        out[:] = 0.0
        return out
    centre, scale = coordinate_frame(x, x_extent, points.points, points.extent, "double")
    if scale != 1.0:
        x = (x - centre) * scale
        s[:3] = (s[:3] - centre[:, None]) * scale
    _loop("sum", "double", parallel)(x, s, out)
    return out if scale == 1.0 else scale * out


def stokeslet_sum3_packed(targets: np.ndarray, sources: Sources3,
                          parallel: bool = True) -> np.ndarray:
    """:func:`stokeslet_sum3` at the packed ``sources`` (a :class:`Sources3`), (3, M, 3)."""
    _check_parallel(parallel)
    x, x_extent = points_and_extent("targets", targets)
    y, s = sources.points, sources.packed
    out = np.zeros((3, x.shape[0], 3))
    if x.size == 0 or y.shape[0] == 0:
        return out
    centre, scale = coordinate_frame(x, x_extent, y, sources.extent, "double")
    if scale != 1.0:
        x = (x - centre) * scale
        s = s.copy()
        s[:3] = (s[:3] - centre[:, None]) * scale
    _loop("sum3", "double", parallel)(x, s, out)
    return out if scale == 1.0 else scale * out


def stokeslet_gradient_sum(targets: np.ndarray, points: np.ndarray, forces: np.ndarray,
                           precision: str = "double", parallel: bool = True) -> np.ndarray:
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
    centre, scale = coordinate_frame(x, x_extent, y, y_extent, precision)
    t64 = x if scale == 1.0 and precision == "double" else (x - centre) * scale
    b64, packed = pack_segments(y, f, off, PAD[precision], centre, scale)
    loop = _loop("segments " + quantity, precision, parallel)
    if precision == "double":
        loop(t64, b64, packed, seg, out)
    else:
        loop(t64.astype(np.float32), b64.astype(np.float32), t64, b64, packed, seg, out)
    return out if scale == 1.0 else scale ** (1 if quantity == "sum" else 2) * out


def stokeslet_sum_segments(targets: np.ndarray, points: np.ndarray, forces: np.ndarray,
                           offsets: np.ndarray, segment: np.ndarray | None = None,
                           precision: str = "double", parallel: bool = True) -> np.ndarray:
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


def stokeslet_gradient_sum_segments(targets: np.ndarray, points: np.ndarray, forces: np.ndarray,
                                    offsets: np.ndarray, segment: np.ndarray | None = None,
                                    precision: str = "double", parallel: bool = True) -> np.ndarray:
    """Velocity gradient of stokeslet_sum_segments, (M, 3, 3), [i, a, b] = du_a/dx_b.

    Per target exactly stokeslet_gradient_sum of its segment (Eq. (2.3) of
    docs/model.md); arguments and errors as for stokeslet_sum_segments.
    """
    return _segments_sum("gradient", targets, points, forces, offsets, segment, precision,
                         parallel)

