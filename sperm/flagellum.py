"""The flagellum's grid, its finite-difference operators and its shape.

The flagellum is discretised on the uniform grid s_i = i ds, i = 0..Nf-1,
ds = 1/(Nf - 1) (paper, "Numerical methods"; docs/model.md §4). Every
derivative in s is one of the two second-order operators of this module, and
every integral over the flagellum is the trapezoidal rule with the weights
``s_weight`` (written to each run file), or its cumulative form.

Operators are :class:`Stencil` objects in *row-stencil* form: an (Nf, 2h+1)
array ``weights`` with ``(A f)_i = sum_k weights[i, k] f[i + k - h]`` (entries
that would fall outside the grid are zero). This form makes row scaling
(``diag(c) A``) and sums of operators trivial, and converts to
scipy.sparse CSR or to the banded storage of ``scipy.linalg.solve_banded``;
:func:`interleaved_banded` assembles several coupled fields (e.g. T and N)
into one banded matrix.

Stencils (docs/model.md §4.2), h = 3 for both:

    D1: interior (f_{i+1} - f_{i-1}) / (2 ds);
        s = 0: (-3 f_0 + 4 f_1 - f_2) / (2 ds); s = 1: (3 f_N - 4 f_{N-1} + f_{N-2}) / (2 ds)
    D2: interior (f_{i+1} - 2 f_i + f_{i-1}) / ds^2;
        s = 0: (2 f_0 - 5 f_1 + 4 f_2 - f_3) / ds^2, mirrored at s = 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from numba import njit

from flowviz.runfile import checks

__all__ = [
    "HALF_WIDTH",
    "Stencil",
    "apply_stencil",
    "cumulative_integral",
    "curvature",
    "d2_ds2",
    "d_ds",
    "first_derivative",
    "grid",
    "integrate",
    "interleaved_banded",
    "normal",
    "s_weight",
    "second_derivative",
    "shape",
    "tail_integral",
    "tangent",
    "velocity",
]

#: half width h of the row stencils of this module (offsets -h..h)
HALF_WIDTH = 3
#: fewest grid points on which the one-sided second-derivative stencil is defined
MIN_POINTS = 4


def _check_nf(nf: int) -> int:
    return checks.integer("Nf", nf, MIN_POINTS)


@dataclass(frozen=True)
class Stencil:
    """A linear operator on grid functions in row-stencil form (docs/model.md §4.2).

    ``weights`` has shape (Nf, 2h+1); ``(A f)_i = sum_k weights[i, k] f[i + k - h]``,
    with zero weights wherever ``i + k - h`` is outside 0..Nf-1.
    """

    weights: np.ndarray

    @classmethod
    def diagonal(cls, c: np.ndarray) -> Stencil:
        """The multiplication operator f -> c f (half width 0)."""
        c = np.asarray(c, dtype=np.float64)
        if c.ndim != 1:
            raise ValueError(f"diagonal coefficients must be a 1-D array, got shape {c.shape}")
        return cls(c[:, None].copy())

    @property
    def nf(self) -> int:
        """Number of grid points Nf."""
        return self.weights.shape[0]

    @property
    def half_width(self) -> int:
        """Half width h: the operator couples f_i to f_{i-h} .. f_{i+h}."""
        return (self.weights.shape[1] - 1) // 2

    def _columns(self) -> tuple[np.ndarray, np.ndarray]:
        """Column index of every weight (clipped into the grid) and its validity mask."""
        return _stencil_columns(self.nf, self.half_width)

    def __call__(self, f: np.ndarray, axis: int = -1) -> np.ndarray:
        """Apply the operator along ``axis`` of ``f`` (the grid axis, Nf long)."""
        f = np.asarray(f, dtype=np.float64)
        if f.shape[axis] != self.nf:
            raise ValueError(
                f"array has {f.shape[axis]} points along axis {axis}, operator has {self.nf}"
            )
        g = np.moveaxis(f, axis, -1)
        rows = apply_stencil(self.weights, np.ascontiguousarray(g).reshape(-1, self.nf))
        return np.moveaxis(rows.reshape(g.shape), -1, axis)

    def scaled(self, c: np.ndarray | float) -> Stencil:
        """The operator diag(c) A (each row i multiplied by c_i)."""
        c = np.broadcast_to(np.asarray(c, dtype=np.float64), (self.nf,))
        return Stencil(self.weights * c[:, None])

    def __add__(self, other: Stencil) -> Stencil:
        if not isinstance(other, Stencil):
            return NotImplemented
        if other.nf != self.nf:
            raise ValueError(f"cannot add operators on {self.nf} and {other.nf} points")
        h = max(self.half_width, other.half_width)
        return Stencil(_widen(self.weights, h) + _widen(other.weights, h))

    def __sub__(self, other: Stencil) -> Stencil:
        if not isinstance(other, Stencil):
            return NotImplemented
        return self + Stencil(-other.weights)

    def to_csr(self) -> sp.csr_matrix:
        """The (Nf, Nf) scipy.sparse CSR matrix of the operator."""
        cols, valid = self._columns()
        rows = np.broadcast_to(np.arange(self.nf)[:, None], cols.shape)
        return sp.csr_matrix(
            (self.weights[valid], (rows[valid], cols[valid])), shape=(self.nf, self.nf)
        )

    def to_dense(self) -> np.ndarray:
        """The dense (Nf, Nf) matrix (for tests and small problems)."""
        return self.to_csr().toarray()

    def to_banded(self) -> tuple[int, int, np.ndarray]:
        """(l, u, ab) in the storage of scipy.linalg.solve_banded, l = u = h."""
        return interleaved_banded([[self]])


def _widen(weights: np.ndarray, h: int) -> np.ndarray:
    pad = h - (weights.shape[1] - 1) // 2
    return np.pad(weights, ((0, 0), (pad, pad))) if pad else weights


@njit(cache=True)
def apply_stencil(weights: np.ndarray, f: np.ndarray) -> np.ndarray:
    """The row stencil ``weights`` (Nf, 2h+1) applied to each row of f (M, Nf):
    out[m, i] = sum_k weights[i, k] f[m, i + k - h] over the k inside the grid
    (:meth:`Stencil.__call__`, compiled so that the swimmer's compiled rows use it too).
    """
    nf, width = weights.shape
    h = (width - 1) // 2
    out = np.zeros((f.shape[0], nf))
    for m in range(f.shape[0]):
        for i in range(nf):
            acc = 0.0
            for k in range(max(0, h - i), min(width, nf + h - i)):
                acc += weights[i, k] * f[m, i + k - h]
            out[m, i] = acc
    return out


@lru_cache(maxsize=32)
def _stencil_columns(nf: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    cols = np.arange(nf)[:, None] + np.arange(-h, h + 1)[None, :]
    valid = (cols >= 0) & (cols < nf)
    cols = np.clip(cols, 0, nf - 1)
    cols.setflags(write=False)
    valid.setflags(write=False)
    return cols, valid


def interleaved_banded(blocks) -> tuple[int, int, np.ndarray]:
    """Banded storage of an m-field block operator, unknowns interleaved point by point.

    ``blocks[a][b]`` is a :class:`Stencil` (or None for a zero block) acting on
    field b in the equation of field a. The unknown vector is ordered
    ``(u_0^0, .., u_0^{m-1}, u_1^0, ...)``, i.e. index ``m i + a``; the
    (m Nf, m Nf) matrix then has bandwidth l = u = m h + m - 1 and is returned as
    ``(l, u, ab)`` with ``ab[u + r - c, c] = A[r, c]`` (scipy.linalg.solve_banded).
    Every block must have the same Nf; their half widths may differ.
    """
    m = len(blocks)
    present = [blk for row in blocks for blk in row if blk is not None]
    if m == 0 or any(len(row) != m for row in blocks) or not present:
        raise ValueError("blocks must be a non-empty square list of lists of Stencil or None")
    nf = present[0].nf
    if any(blk.nf != nf for blk in present):
        raise ValueError("all blocks must act on the same number of grid points")
    h = max(blk.half_width for blk in present)
    bw = m * h + m - 1
    ab = np.zeros((2 * bw + 1, m * nf))
    cols, valid = _stencil_columns(nf, h)
    rows = np.broadcast_to(np.arange(nf)[:, None], cols.shape)[valid]
    cols = cols[valid]
    for a in range(m):
        for b in range(m):
            blk = blocks[a][b]
            if blk is None:
                continue
            r = m * rows + a
            c = m * cols + b
            ab[bw + r - c, c] = _widen(blk.weights, h)[valid]
    return bw, bw, ab


@lru_cache(maxsize=32)
def grid(nf: int) -> np.ndarray:
    """The arc-length grid s_i = i / (Nf - 1), i = 0..Nf-1 (read-only (Nf,) array)."""
    s = np.linspace(0.0, 1.0, _check_nf(nf))
    s.setflags(write=False)
    return s


@lru_cache(maxsize=32)
def s_weight(nf: int) -> np.ndarray:
    """Trapezoidal weights w_i: int_0^1 g ds ~ sum_i w_i g_i (docs/model.md §4.1).

    w_0 = w_{Nf-1} = ds/2, w_i = ds otherwise; exact for polynomials of degree 1.
    The one quadrature in s of the package (written to the run file as ``s_weight``).
    """
    nf = _check_nf(nf)
    w = np.full(nf, 1.0 / (nf - 1))
    w[[0, -1]] *= 0.5
    w.setflags(write=False)
    return w


@lru_cache(maxsize=32)
def first_derivative(nf: int) -> Stencil:
    """D1, the second-order first derivative d/ds (one-sided at the ends), docs/model.md §4.2."""
    nf = _check_nf(nf)
    ds = 1.0 / (nf - 1)
    h = HALF_WIDTH
    w = np.zeros((nf, 2 * h + 1))
    w[1:-1, h - 1] = -0.5
    w[1:-1, h + 1] = 0.5
    w[0, h : h + 3] = (-1.5, 2.0, -0.5)
    w[-1, h - 2 : h + 1] = (0.5, -2.0, 1.5)
    w /= ds
    w.setflags(write=False)
    return Stencil(w)


@lru_cache(maxsize=32)
def second_derivative(nf: int) -> Stencil:
    """D2, the second-order second derivative d^2/ds^2 (one-sided at the ends), §4.2."""
    nf = _check_nf(nf)
    ds = 1.0 / (nf - 1)
    h = HALF_WIDTH
    w = np.zeros((nf, 2 * h + 1))
    w[1:-1, h - 1 : h + 2] = (1.0, -2.0, 1.0)
    w[0, h : h + 4] = (2.0, -5.0, 4.0, -1.0)
    w[-1, h - 3 : h + 1] = (-1.0, 4.0, -5.0, 2.0)
    w /= ds * ds
    w.setflags(write=False)
    return Stencil(w)


def d_ds(f: np.ndarray, axis: int = -1) -> np.ndarray:
    """d f / ds along ``axis`` (the grid axis) with D1 (second order everywhere, §4.2)."""
    f = np.asarray(f, dtype=np.float64)
    return first_derivative(f.shape[axis])(f, axis)


def d2_ds2(f: np.ndarray, axis: int = -1) -> np.ndarray:
    """d^2 f / ds^2 along ``axis`` (the grid axis) with D2 (second order everywhere, §4.2)."""
    f = np.asarray(f, dtype=np.float64)
    return second_derivative(f.shape[axis])(f, axis)


def curvature(phi: np.ndarray) -> np.ndarray:
    """Curvature kappa = phi_s (D1 along the last axis)."""
    return d_ds(phi)


def tangent(phi: np.ndarray) -> np.ndarray:
    """Unit tangent t = (cos phi, sin phi, 0), shape (..., Nf, 3) (paper, after Eq. for x_f)."""
    phi = np.asarray(phi, dtype=np.float64)
    t = np.zeros((*phi.shape, 3))
    t[..., 0] = np.cos(phi)
    t[..., 1] = np.sin(phi)
    return t


def normal(phi: np.ndarray) -> np.ndarray:
    """Unit normal n = (-sin phi, cos phi, 0) = e_z x t, shape (..., Nf, 3)."""
    phi = np.asarray(phi, dtype=np.float64)
    n = np.zeros((*phi.shape, 3))
    n[..., 0] = -np.sin(phi)
    n[..., 1] = np.cos(phi)
    return n


def cumulative_integral(g: np.ndarray, axis: int = -1) -> np.ndarray:
    """int_0^{s_i} g ds' by the cumulative trapezoidal rule along ``axis`` (grid axis).

    Returns an array of the shape of ``g`` that is 0 at s = 0 and equals
    ``integrate(g)`` at s = 1 (same weights, docs/model.md §4.3).
    """
    g = np.asarray(g, dtype=np.float64).swapaxes(axis, -1)  # a view (cheaper than moveaxis)
    nf = _check_nf(g.shape[-1])
    out = np.empty_like(g)
    out[..., 0] = 0.0
    np.cumsum(0.5 / (nf - 1) * (g[..., 1:] + g[..., :-1]), axis=-1, out=out[..., 1:])
    return out.swapaxes(axis, -1)


def tail_integral(g: np.ndarray, axis: int = -1) -> np.ndarray:
    """int_{s_i}^1 g ds' by the cumulative trapezoidal rule along ``axis`` (0 at s = 1)."""
    g = np.asarray(g, dtype=np.float64).swapaxes(axis, -1)
    nf = _check_nf(g.shape[-1])
    out = np.empty_like(g)
    out[..., -1] = 0.0
    panels = 0.5 / (nf - 1) * (g[..., 1:] + g[..., :-1])
    np.cumsum(panels[..., ::-1], axis=-1, out=out[..., -2::-1])
    return out.swapaxes(axis, -1)


def integrate(g: np.ndarray, axis: int = -1) -> np.ndarray:
    """int_0^1 g ds = sum_i s_weight_i g_i along ``axis`` (the grid axis)."""
    g = np.asarray(g, dtype=np.float64).swapaxes(axis, -1)
    return g @ s_weight(g.shape[-1])


def shape(phi: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
    """Centreline x(s) = x(0) + int_0^s t ds' (paper, Eq. for x_f; docs/model.md §4.3).

    phi : (..., Nf) tangent angles; x0 : (..., 3) position of s = 0 (default the origin).
    Returns (..., Nf, 3) positions with z = x0_z, by the cumulative trapezoidal rule
    (second order; the chord between neighbours is ds cos((phi_{i+1} - phi_i)/2)).
    """
    x = cumulative_integral(tangent(phi), axis=-2)
    if x0 is not None:
        x = x + np.asarray(x0, dtype=np.float64)[..., None, :]
    return x


def velocity(phi: np.ndarray, phi_dot: np.ndarray, v0: np.ndarray) -> np.ndarray:
    """v(s) = v(0) + int_0^s phidot n ds' (paper, Eq. (2)), shape (..., Nf, 3).

    The same cumulative trapezoid as :func:`shape`, so that v is exactly the time
    derivative of the discrete x for the discrete phi(t).
    """
    phi_dot = np.asarray(phi_dot, dtype=np.float64)
    v = cumulative_integral(phi_dot[..., None] * normal(phi), axis=-2)
    return v + np.asarray(v0, dtype=np.float64)[..., None, :]
