"""The linear algebra of the coupled system: a banded LU, its solves and the 3 x 3 border.

The coupled system of one body (docs/model.md §7.2) is banded but for three border
unknowns and three border rows; it is solved by bordering: the banded part A by an
LU with partial pivoting in LAPACK's dgbtrf storage (:func:`band_lu`,
:func:`band_solve`), the border by the 3 x 3 Schur complement D - C A^-1 B
(:func:`schur_inverse`, :func:`bordered`). Compiled, serial: the time step calls
them once per rate.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["SINGULAR", "band_lu", "band_solve", "bordered", "inverse3", "max_abs",
           "schur_inverse"]

#: the error of a zero pivot in the banded LU (its column)
SINGULAR = "the coupled system is singular (zero pivot in column {} of its banded LU)"


@njit(cache=True)
def band_lu(ab, kl, ku, piv):
    """LU factorisation with partial pivoting of a banded matrix in LAPACK dgbtrf storage,
    in place: LAPACK's unblocked dgbtf2 (which dgbtrf calls for kl below its block size,
    as here), its operations in its order. A[r, c] is ab[kl + ku + r - c, c], the first kl
    rows hold the fill-in; column j: the first largest |A[r, j]|, r = j .. j + kl (idamax),
    is swapped into row j over the columns the band reaches (dswap), the multipliers
    scaled by 1 / A[j, j] (dscal) and the trailing band updated a - x (y) (dger with
    alpha = -1). piv[j] is the 0-based row swapped with j (scipy's convention, which
    :func:`band_solve` takes). Returns LAPACK's info: 0, or j + 1 for the first zero
    pivot A[j, j] (the factorisation is then completed, but singular)."""
    n = ab.shape[1]
    kv = ku + kl
    for j in range(ku + 1, min(kv, n)):  # the fill-in of the first columns
        for i in range(kv - j, kl):
            ab[i, j] = 0.0
    info = 0
    ju = 0
    for j in range(n):
        if j + kv < n:
            for i in range(kl):
                ab[i, j + kv] = 0.0
        km = min(kl, n - 1 - j)
        jp = 0
        big = abs(ab[kv, j])
        for i in range(1, km + 1):
            if abs(ab[kv + i, j]) > big:
                jp, big = i, abs(ab[kv + i, j])
        piv[j] = j + jp
        if ab[kv + jp, j] != 0.0:
            ju = max(ju, min(j + ku + jp, n - 1))
            if jp != 0:
                for c in range(j, ju + 1):
                    a, b = kv + j - c, kv + j + jp - c
                    ab[a, c], ab[b, c] = ab[b, c], ab[a, c]
            if km > 0:
                r = 1.0 / ab[kv, j]
                for i in range(1, km + 1):
                    ab[kv + i, j] *= r
                for c in range(j + 1, ju + 1):
                    y = -ab[kv + j - c, c]
                    if y != 0.0:
                        for i in range(1, km + 1):
                            ab[kv + j + i - c, c] += ab[kv + i, j] * y
        elif info == 0:
            info = j + 1
    return info


@njit(cache=True)
def band_solve(lu, kl, ku, piv, b):
    """A^-1 b for the banded LU of LAPACK dgbtrf (lu in its storage, piv 0-based as scipy
    returns it) and right-hand sides b (n, m): dgbtrs's operations in its order (the
    row interchanges and L multipliers column by column, then the back substitution
    with the band of U), every right-hand side in each sweep, so that the time step's
    border columns and right-hand side share one pass (docs/model.md §8.7); dgbtrs's
    result to round-off."""
    n, m = b.shape
    x = np.empty((n, m))
    for i in range(n):
        for c in range(m):
            x[i, c] = b[i, c]
    kd = kl + ku
    for j in range(n - 1):
        lm = min(kl, n - 1 - j)
        r = piv[j]
        if r != j:
            for c in range(m):
                x[r, c], x[j, c] = x[j, c], x[r, c]
        for i in range(1, lm + 1):
            a = lu[kd + i, j]
            for c in range(m):
                x[j + i, c] -= a * x[j, c]
    for j in range(n - 1, -1, -1):
        d = lu[kd, j]
        for c in range(m):
            x[j, c] /= d
        for i in range(max(0, j - kd), j):
            a = lu[kd + i - j, j]
            for c in range(m):
                x[i, c] -= a * x[j, c]
    return x


@njit(cache=True)
def inverse3(m):
    """The inverse of a 3 x 3 matrix by its adjugate (the Schur complement of the border)."""
    inv = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            # cofactor of m[j, i]: rows and columns other than j, i, cyclically ordered
            r0, r1 = (j + 1) % 3, (j + 2) % 3
            c0, c1 = (i + 1) % 3, (i + 2) % 3
            inv[i, j] = m[r0, c0] * m[r1, c1] - m[r0, c1] * m[r1, c0]
    det = m[0, 0] * inv[0, 0] + m[0, 1] * inv[1, 0] + m[0, 2] * inv[2, 0]
    return inv / det


@njit(cache=True)
def schur_inverse(D, C, Z):
    """(D - C Z)^-1 (3, 3): the inverse Schur complement of the border of a bordered
    system [[A, B], [C, D]] with Z = A^-1 B (n, 3), C (3, n) (docs/model.md §7.2)."""
    m = D.copy()
    for k in range(3):
        for c in range(3):
            acc = 0.0
            for j in range(C.shape[1]):
                acc += C[k, j] * Z[j, c]
            m[k, c] -= acc
    return inverse3(m)


@njit(cache=True)
def bordered(z, Z, C, schur, r):
    """The solution of the bordered system from its banded part z = A^-1 rhs: the border
    unknowns b = (D - C Z)^-1 (r - C z) (r (3,) the border rows' right-hand side, zero
    for one body in the fluid; ``schur`` from :func:`schur_inverse`, C = 0 and schur = 0
    for no border) and the banded unknowns z - Z b. Returns (b (3,), z - Z b)."""
    cz = C @ z
    border = schur @ (r - cz)
    return border, z - Z @ border


@njit(cache=True)
def max_abs(v):
    """max_i |v_i| of a flat array, NaN if any v_i is NaN (np.max(np.abs(v)), compiled): the
    error norm of an adaptive step (docs/model.md section 8.6)."""
    m = 0.0
    for i in range(v.shape[0]):
        a = abs(v[i])
        if a != a:
            return a
        if a > m:
            m = a
    return m
