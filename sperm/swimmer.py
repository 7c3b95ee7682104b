"""The coupled linear system of the swimmer: flagellum forces, base motion and head.

Paper, "Numerical methods", Eqs. (22)-(23), (24)-(26),
(18)-(21), (27)-(31); docs/model.md section 7 writes
every row of the system solved here.

For a given shape phi, motor fractions n_pm and disturbance velocity u^d
(lagged, docs/model.md section 8), the unknowns are the contact forces T_i, N_i,
the angular velocities phidot_i at every grid point, and the base velocity
(v_t(0), v_n(0)). The angular velocities are kept as unknowns (rather than
eliminated as in the paper's Eq. (23)) so that the moment balance
never divides by mu_a zeta ntilde (mu_a = 0 is the passive filament) and so
that the time stepper can treat the stiff bending term implicitly: the moment
balance is imposed on the new shape phi_expl + gamma phidot (docs/model.md
section 8). With gamma = 0 the system gives the instantaneous rates of the
state itself.

The system is banded (the unknowns interleaved point by point, (T_i, N_i,
phidot_i)) but for three border unknowns (v_t(0), v_n(0), phidot(0)) and three
border rows (the head's force and torque balances, or the clamp); it is solved
by a banded LU with a 3 x 3 Schur complement (bordering).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from flowviz.stokes.kernels import double_exact
from flowviz.stokes.mesh import spheroid_mesh
from flowviz.stokes.rules import HEAD_RULE
from flowviz.stokes.single_layer import SingleLayer, velocity_serial
from sperm import dynein, flagellum
from sperm.flagellum import apply_stencil
from sperm.hydro import slender
from sperm.hydro.coupling import (
    HeadCoupling,
    JunctionRule,
    body_points,
    border_weights,
    ez_cross,
)
from sperm.hydro.slender import nonlocal_core
from sperm.params import Params

__all__ = ["Solution", "Swimmer", "System", "bending_energy", "energy_weight", "rotation"]


def energy_weight(nf: int) -> np.ndarray:
    """Weights w'_i of the discrete energy identity (docs/model.md section 8b), (Nf,).

    The moment balance is imposed at the interior points only, and phi's tip value
    is slaved to them by phi_s(1) = 0 (one-sided D1), so the scheme's bending energy
    is :func:`bending_energy` and its rate is exactly

        dE/dt = -sum_i w'_i (D2 phi)_i dDelta_i/dt,   w' = ds (1/2, 1, ..., 1, 3/2, 0),

    (the 3/2 at i = Nf - 2 absorbs the tip constraint, the tip itself carries no
    moment balance). With the moment rows N_i = -(D2 phi)_i - mu_a f_m,i this gives
    dE/dt = P_a - P_N with P_a = sum w' mu_a f_m dDelta/dt and
    P_N = -sum w' N dDelta/dt to round-off. w' is a consistent quadrature of
    int_0^1 ds for functions vanishing at s = 0 (dDelta/dt(0) = 0).
    """
    ds = 1.0 / (nf - 1)
    w = np.full(nf, ds)
    w[0] = 0.5 * ds
    w[-2] = 1.5 * ds
    w[-1] = 0.0
    return w


def bending_energy(phi: np.ndarray) -> float:
    """E = 1/2 int phi_s^2 ds as the scheme conserves it (docs/model.md section 8b).

    E = 1/(2 ds) sum_{i=0}^{Nf-3} (phi_{i+1} - phi_i)^2: the midpoint rule on the
    edges, without the last edge (whose phi_s ~ phi_ss ds/2 is O(ds) since
    phi_s(1) = 0: an O(ds^3) term); its time derivative is the exact discrete
    identity of :func:`energy_weight`.
    """
    phi = np.asarray(phi, dtype=np.float64)
    ds = 1.0 / (phi.shape[-1] - 1)
    return 0.5 * float(np.sum(np.diff(phi)[:-1] ** 2)) / ds


def rotation(angle: float) -> np.ndarray:
    """The rotation R(angle) about e_z (3 x 3): body frame -> lab frame."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@njit(cache=True)
def _row_stencils(d1w, d2w, phi_s, phi_ss, c_active, gamma, xp, xn, sp4, mu):
    """Row-stencil blocks W[a, b] (3, 3, Nf, 7) of docs/model.md section 7.1.

    Row a at point i, field b (T, N, phidot) at offset k - h: d1w, d2w the weights of
    D1, D2 (sperm.flagellum), xp, xn = xi_par, xi_perp, sp4 = Sp^4; c_active =
    mu_a zeta ntilde, gamma the weight of phidot in the new shape.
    """
    nf, h = phi_s.shape[0], (d1w.shape[1] - 1) // 2
    W = np.zeros((3, 3, nf, 2 * h + 1))
    for i in range(1, nf - 1):
        ps, pss = phi_s[i], phi_ss[i]
        # tangential balance, paper Eq. (22)
        for k in range(2 * h + 1):
            W[0, 0, i, k] = d2w[i, k]
            W[0, 1, i, k] = -(1.0 + xp / xn) * ps * d1w[i, k]
        W[0, 0, i, h] -= (xp / xn) * ps**2
        W[0, 1, i, h] -= pss
        # normal balance, paper Eq. (13): Sp^4 phidot - [N_ss + ...] = xi_perp (...)
        for k in range(2 * h + 1):
            W[1, 0, i, k] = -(1.0 + xn / xp) * ps * d1w[i, k]
            W[1, 1, i, k] = -d2w[i, k]
        W[1, 0, i, h] -= pss
        W[1, 1, i, h] += (xn / xp) * ps**2
        W[1, 2, i, h] = sp4
        # moment balance, paper Eq. (14) with Eq. (15), on phi_expl + gamma phidot
        W[2, 1, i, h] = -1.0
        for k in range(2 * h + 1):
            W[2, 2, i, k] = -gamma * d2w[i, k]
        W[2, 2, i, h] += c_active[i] + gamma * mu
    # base, paper Eqs. (26), (25), and phidot_0 (banded copy of the border unknown)
    for k in range(2 * h + 1):
        W[0, 0, 0, k] = -d1w[0, k] / xp
        W[1, 1, 0, k] = -d1w[0, k] / xn
    W[0, 1, 0, h] = phi_s[0] / xp
    W[1, 0, 0, h] = -phi_s[0] / xn
    W[2, 2, 0, h] = 1.0
    # tip, paper Eq. (24) and phi_s(1) = 0 kept: D1 phidot = 0 at s = 1
    W[0, 0, nf - 1, h] = 1.0
    W[1, 1, nf - 1, h] = 1.0
    for k in range(2 * h + 1):
        W[2, 2, nf - 1, k] = d1w[nf - 1, k]
    return W


@njit(cache=True)
def _frame(phi, x0, d1w):
    """phi_s = D1 phi, t, n and x of the shape phi (Nf,) with x(0) = x0, in one pass.

    The same t, n and cumulative trapezoid as sperm.flagellum.tangent, normal and
    shape (docs/model.md section 4.3); (phi_s (Nf,), t, n, x (Nf, 3)).
    """
    nf = phi.shape[0]
    phi_s = apply_stencil(d1w, phi.reshape(1, nf))[0]
    t = np.zeros((nf, 3))
    n = np.zeros((nf, 3))
    for i in range(nf):
        c, s = np.cos(phi[i]), np.sin(phi[i])
        t[i, 0], t[i, 1] = c, s
        n[i, 0], n[i, 1] = -s, c
    half_ds = 0.5 / (nf - 1)
    x = np.empty((nf, 3))
    acc = np.zeros(3)
    x[0] = x0
    for i in range(1, nf):
        for c in range(3):
            acc[c] += half_ds * (t[i, c] + t[i - 1, c])
            x[i, c] = acc[c] + x0[c]
    return phi_s, t, n, x


@njit(cache=True)
def _banded_system(phi, x0, n_plus, n_minus, mu_a, zeta, gamma, scale, d1w, d2w, xp, xn, sp4,
                   mu, flat_src, flat_dst, n_rows):
    """The banded part of the system at one state and its border columns, in one pass
    (docs/model.md sections 7.1, 7.2).

    The frame of :func:`_frame`, phi_ss = D2 phi, c_active = mu_a zeta (n_plus + n_minus),
    the row stencils of :func:`_row_stencils` scattered into LAPACK dgbtrf storage
    (entry flat_src of W, the structural non-zeros, to entry flat_dst of the
    column-major (n_rows, 3 Nf) storage), and the border columns B (3 Nf, 3) of
    (v_t0, v_n0, phidot_0): S at the base rows, -1 at phidot_0's banded copy and
    -(c_active + gamma mu) in the interior moment rows (both column-major, as LAPACK
    takes them). Returns (phi_s, t, n, x, ab, B, mu_a nbar).
    """
    nf = phi.shape[0]
    phi_s, t, n, x = _frame(phi, x0, d1w)
    phi_ss = apply_stencil(d2w, phi.reshape(1, nf))[0]
    c_active = np.empty(nf)
    active = np.empty(nf)
    for i in range(nf):
        c_active[i] = mu_a * zeta * (n_plus[i] + n_minus[i])
        active[i] = mu_a * (n_plus[i] - n_minus[i])
    W = _row_stencils(d1w, d2w, phi_s, phi_ss, c_active, gamma, xp, xn, sp4, mu).ravel()
    ab = np.zeros(n_rows * 3 * nf)
    for q in range(flat_src.shape[0]):
        ab[flat_dst[q]] = W[flat_src[q]]
    B = np.zeros((3, 3 * nf))  # B^T, so that B is column-major
    B[0, 0] = scale
    B[1, 1] = scale
    B[2, 2] = -1.0
    for i in range(1, nf - 1):
        B[2, 3 * i + 2] = -(c_active[i] + gamma * mu)
    return phi_s, t, n, x, ab.reshape(3 * nf, n_rows).T, B.T, active


@njit(cache=True)
def _factorised_system(phi, x0, n_plus, n_minus, mu_a, zeta, gamma, scale, d1w, d2w, xp, xn,
                       sp4, mu, flat_src, flat_dst, n_rows, kl, ku):
    """:func:`_banded_system` with its banded matrix LU-factorised in place (:func:`_band_lu`,
    kl, ku its bandwidths), one compiled call: (phi_s, t, n, x, lu, piv, info, B, mu_a nbar)."""
    phi_s, t, n, x, ab, B, active = _banded_system(phi, x0, n_plus, n_minus, mu_a, zeta, gamma,
                                                   scale, d1w, d2w, xp, xn, sp4, mu, flat_src,
                                                   flat_dst, n_rows)
    piv = np.empty(ab.shape[1], dtype=np.int32)
    info = _band_lu(ab, kl, ku, piv)
    return phi_s, t, n, x, ab, piv, info, B, active


#: the error of a zero pivot in the banded LU (its column)
_SINGULAR = "the coupled system is singular (zero pivot in column {} of its banded LU)"


@njit(cache=True)
def _band_lu(ab, kl, ku, piv):
    """LU factorisation with partial pivoting of a banded matrix in LAPACK dgbtrf storage,
    in place: LAPACK's unblocked dgbtf2 (which dgbtrf calls for kl below its block size,
    as here), its operations in its order. A[r, c] is ab[kl + ku + r - c, c], the first kl
    rows hold the fill-in; column j: the first largest |A[r, j]|, r = j .. j + kl (idamax),
    is swapped into row j over the columns the band reaches (dswap), the multipliers
    scaled by 1 / A[j, j] (dscal) and the trailing band updated a - x (y) (dger with
    alpha = -1). piv[j] is the 0-based row swapped with j (scipy's convention, which
    :func:`_band_solve` takes). Returns LAPACK's info: 0, or j + 1 for the first zero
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
def _inverse3(m):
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
def _border_matrix(g, t, n, phi_s, d1w):
    """The border rows C (3, 3 Nf) of the banded unknowns, docs/model.md section 7.3:
    sum_j g_k,j . f_f,j with f_f = (D1 T - N phi_s) t + (D1 N + T phi_s) n, i.e.
    C[k, 3j] = (gt_k D1)_j + gn_k,j phi_s,j and C[k, 3j+1] = (gn_k D1)_j - gt_k,j phi_s,j,
    gt = g . t, gn = g . n; the transposed stencil D1^T scattered row by row."""
    nf, width = d1w.shape
    h = (width - 1) // 2
    C = np.zeros((3, 3 * nf))
    for k in range(3):
        for i in range(nf):
            gt = g[k, i, 0] * t[i, 0] + g[k, i, 1] * t[i, 1] + g[k, i, 2] * t[i, 2]
            gn = g[k, i, 0] * n[i, 0] + g[k, i, 1] * n[i, 1] + g[k, i, 2] * n[i, 2]
            for m in range(max(0, h - i), min(width, nf + h - i)):
                j = i + m - h
                C[k, 3 * j] += gt * d1w[i, m]
                C[k, 3 * j + 1] += gn * d1w[i, m]
            C[k, 3 * i] += gn * phi_s[i]
            C[k, 3 * i + 1] -= gt * phi_s[i]
    return C


@njit(cache=True)
def _border_rows(p, t, n, x, x0, phi_s, s_weight, node_weight, panel_split, R, d1w, D, Z):
    """The border rows C (3, 3 Nf) and the inverse Schur complement (D - C Z)^-1 (3, 3) of
    a free swimmer, docs/model.md sections 7.2, 7.3, from the head's sums P_k (3, Nf + Q, 3)
    (sperm.hydro.coupling.HeadCoupling.border_sums): the weights g of
    sperm.hydro.coupling.border_weights written in the banded unknowns by
    :func:`_border_matrix`, then :func:`_inverse3` of D - C Z (Z = A^-1 B)."""
    g = border_weights(p, t[0], n[0], x, x0, s_weight, node_weight, panel_split, R)
    C = _border_matrix(g, t, n, phi_s, d1w)
    m = D.copy()
    for k in range(3):
        for c in range(3):
            acc = 0.0
            for j in range(C.shape[1]):
                acc += C[k, j] * Z[j, c]
            m[k, c] -= acc
    return C, _inverse3(m)


@njit(cache=True)
def _right_hand_side(u_d, t, n, phi_s, phi_e, active, d1w, d2w, xp, xn, mu):
    """The right-hand side (3 Nf,) of docs/model.md section 7.1.

    Base rows u^d(0).t(0), u^d(0).n(0); at the interior points the force balances'
    xi_par (phi_s u_n - D1 u_t) and xi_perp (u_t phi_s + D1 u_n) (u_t = u^d.t,
    u_n = u^d.n: sperm.hydro.slender.balance_projections) and the moment balance's
    D2 phi_e + mu_a nbar - mu (phi_e - phi_e(0)) (``active`` = mu_a nbar).
    """
    nf = phi_e.shape[0]
    proj = np.empty((3, nf))  # u_t, u_n, phi_e
    for i in range(nf):
        proj[0, i] = u_d[i, 0] * t[i, 0] + u_d[i, 1] * t[i, 1] + u_d[i, 2] * t[i, 2]
        proj[1, i] = u_d[i, 0] * n[i, 0] + u_d[i, 1] * n[i, 1] + u_d[i, 2] * n[i, 2]
        proj[2, i] = phi_e[i]
    d1 = apply_stencil(d1w, proj[:2])
    d2 = apply_stencil(d2w, proj[2:])[0]
    rhs = np.zeros(3 * nf)
    rhs[0] = proj[0, 0]
    rhs[1] = proj[1, 0]
    for i in range(1, nf - 1):
        rhs[3 * i] = xp * (phi_s[i] * proj[1, i] - d1[0, i])
        rhs[3 * i + 1] = xn * (proj[0, i] * phi_s[i] + d1[1, i])
        rhs[3 * i + 2] = d2[i] + active[i] - mu * (phi_e[i] - phi_e[0])
    return rhs


@njit(cache=True)
def _band_solve(lu, kl, ku, piv, b):
    """A^-1 b for the banded LU of LAPACK dgbtrf (lu in its storage, piv 0-based as scipy
    returns it) and right-hand sides b (n, m): dgbtrs's operations in its order (the
    row interchanges and L multipliers column by column, then the back substitution
    with the band of U), every right-hand side in each sweep: dgbtrs's result to
    round-off (tested; identical here) in 17 against 33 us for the time step's four
    columns (the border columns and the right-hand side, docs/model.md §8.7)."""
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
def _unknowns(z, Z, C, schur, t, n, phi_s, d1w):
    """The border unknowns and the forces of a banded solution z = A^-1 rhs (docs §7.1).

    border = -(D - C Z)^-1 C z, z <- z - Z border (C = 0, schur = 0: the clamp, border 0);
    T, N, phidot from the interleaved z with phidot_0 = border[2],
    f_f = (D1 T - N phi_s) t + (D1 N + T phi_s) n and the base velocity
    v(0) = v_t0 t(0) + v_n0 n(0). Returns (T, N, phidot, border, f_f, v(0)).
    """
    nf = phi_s.shape[0]
    cz = C @ z
    border = -(schur @ cz)
    z = z - Z @ border
    tn = np.empty((2, nf))
    phi_dot = np.empty(nf)
    for i in range(nf):
        tn[0, i] = z[3 * i]
        tn[1, i] = z[3 * i + 1]
        phi_dot[i] = z[3 * i + 2]
    phi_dot[0] = border[2]
    d1 = apply_stencil(d1w, tn)
    f = np.empty((nf, 3))
    for i in range(nf):
        f_t = d1[0, i] - tn[1, i] * phi_s[i]
        f_n = d1[1, i] + tn[0, i] * phi_s[i]
        for c in range(3):
            f[i, c] = f_t * t[i, c] + f_n * n[i, c]
    v0 = np.empty(3)
    for c in range(3):
        v0[c] = border[0] * t[0, c] + border[1] * n[0, c]
    return tn[0], tn[1], phi_dot, border, f, v0


@njit(cache=True)
def _motor_rates(np_expl, nm_expl, delta_dot, h, eta, fbar, zeta, D, sub, diag, sup):
    """dn_pm/dt (2, Nf) of the linearly implicit motors (docs/model.md section 5.2):

    (1 - h dR/dn - h D L) dn/dt = R(n_expl) + D L n_expl for n_plus (np_expl, row 0,
    upper signs) and n_minus (nm_expl, row 1),
    R = eta (1 - n) - (1 - eta) n e^{fbar (1 -/+ zeta Ddot)} and
    dR/dn = -eta - (1 - eta) e^{...} (sperm.dynein.reaction_and_slope), L the
    no-flux Laplacian by its bands (sub, diag, sup); the tridiagonal system is
    strictly diagonally dominant, so it is solved without pivoting (Thomas).
    """
    nf = delta_dot.shape[0]
    out = np.empty((2, nf))
    b = np.empty(nf)
    c = np.empty(nf)
    for row in range(2):
        sign = 1.0 - 2.0 * row
        n = np_expl if row == 0 else nm_expl
        for i in range(nf):
            detach = (1.0 - eta) * np.exp(fbar * (1.0 - sign * zeta * delta_dot[i]))
            react = eta * (1.0 - n[i]) - detach * n[i]
            b[i] = 1.0 + h * (eta + detach)
            out[row, i] = react
        if D == 0.0:
            for i in range(nf):
                out[row, i] /= b[i]
            continue
        hd = h * D
        for i in range(nf):
            lap = diag[i] * n[i]
            if i > 0:
                lap += sub[i - 1] * n[i - 1]
            if i < nf - 1:
                lap += sup[i] * n[i + 1]
            out[row, i] += D * lap
            b[i] -= hd * diag[i]
        # forward sweep on the bands (-hd sub, b, -hd sup), then back substitution
        c[0] = -hd * sup[0] / b[0]
        out[row, 0] /= b[0]
        for i in range(1, nf):
            a = -hd * sub[i - 1]
            denom = b[i] - a * c[i - 1]
            if i < nf - 1:
                c[i] = -hd * sup[i] / denom
            out[row, i] = (out[row, i] - a * out[row, i - 1]) / denom
        for i in range(nf - 2, -1, -1):
            out[row, i] -= c[i] * out[row, i + 1]
    return out


@njit(cache=True)
def _step_powers(phi_dot, n_plus, n_minus, phi_new, n, f, mu_a, zeta, mu, w_energy, w):
    """(P_a, P_d) of a step (:meth:`Swimmer.step_powers`, docs/model.md section 8b):
    P_a = sum w'_i mu_a f_m,i dDelta_i/dt (sperm.dynein.active_force on the new shape),
    P_d = sum w_i f_f,i . int_0^s dDelta/dt n ds' (the cumulative trapezoid)."""
    nf = phi_dot.shape[0]
    half_ds = 0.5 / (nf - 1)
    p_a = 0.0
    p_d = 0.0
    rel = np.zeros(3)
    prev = np.zeros(3)
    for i in range(nf):
        dd = phi_dot[i] - phi_dot[0]
        f_m = mu_a * ((n_plus[i] - n_minus[i]) - zeta * (n_plus[i] + n_minus[i]) * dd) - mu * (
            phi_new[i] - phi_new[0])
        p_a += w_energy[i] * (f_m * dd)
        dot = 0.0
        for c in range(3):
            cur = dd * n[i, c]
            if i > 0:
                rel[c] += half_ds * (cur + prev[c])
            prev[c] = cur
            dot += f[i, c] * rel[c]
        p_d += w[i] * dot
    return p_a, p_d


@njit(cache=True)
def _rate_tail(y_expl, phi_dot, v0, n_plus, n_minus, n, f, h, eta, fbar, zeta, D, sub, diag,
               sup, mu_a, mu, w_energy, w):
    """The rest of :meth:`Swimmer.rate` after the solve (docs/model.md sections 5.2, 8, 8b):
    the motors' dn_pm/dt of :func:`_motor_rates` from the explicit fractions in y_expl
    and dDelta/dt = phidot - phidot(0), the step's (P_a, P_d) of :func:`_step_powers` on
    phi_new = phi_expl + h phidot, and dy/dt = (phidot, dn_plus/dt, dn_minus/dt, v(0))
    packed as :meth:`Swimmer.pack` does. Returns (dy/dt, P_a, P_d)."""
    nf = phi_dot.shape[0]
    delta_dot = np.empty(nf)
    phi_new = np.empty(nf)
    for i in range(nf):
        delta_dot[i] = phi_dot[i] - phi_dot[0]
        phi_new[i] = y_expl[i] + h * phi_dot[i]
    ndot = _motor_rates(y_expl[nf : 2 * nf], y_expl[2 * nf : 3 * nf], delta_dot, h, eta, fbar,
                        zeta, D, sub, diag, sup)
    p_a, p_d = _step_powers(phi_dot, n_plus, n_minus, phi_new, n, f, mu_a, zeta, mu, w_energy,
                            w)
    ydot = np.empty(3 * nf + 3)
    for i in range(nf):
        ydot[i] = phi_dot[i]
        ydot[nf + i] = ndot[0, i]
        ydot[2 * nf + i] = ndot[1, i]
    for c in range(3):
        ydot[3 * nf + c] = v0[c]
    return ydot, p_a, p_d


@njit(cache=True)
def _rate_core(phi, x0, n_plus, n_minus, mu_a, zeta, h, scale, d1w, d2w, xp, xn, sp4, mu,
               flat_src, flat_dst, n_rows, kl, ku, P, free, u_d, y_expl, R, s_weight,
               node_weight, panel_split, D, eta, fbar, diffusivity, sub, diag, sup, w_energy):
    """:meth:`Swimmer.rate` in one compiled call (docs/model.md sections 7, 8): the banded
    system at the state with gamma = h, LU-factorised (:func:`_factorised_system`), the
    right-hand side (:func:`_right_hand_side`, the shape phi_expl = y_expl[:Nf]) solved
    with the border columns B (:func:`_band_solve`), the border rows of the sums P
    (:func:`_border_rows`; none if not ``free``, the clamp), the unknowns
    (:func:`_unknowns`) and the motors, powers and dy/dt (:func:`_rate_tail`), as
    :meth:`Swimmer.system`, :meth:`Swimmer.solve_system` and the tail do them one by one.
    Returns (info, phi_s, t, n, x, dy/dt, P_a, P_d, T, N, phidot, border, f_f, v(0)); info
    is the LU's (:func:`_band_lu`): if it is not 0 the system is singular and the rest
    after x is empty."""
    phi_s, t, n, x, lu, piv, info, B, active = _factorised_system(
        phi, x0, n_plus, n_minus, mu_a, zeta, h, scale, d1w, d2w, xp, xn, sp4, mu, flat_src,
        flat_dst, n_rows, kl, ku)
    if info != 0:
        empty = np.empty(0)
        return (info, phi_s, t, n, x, empty, 0.0, 0.0, empty, empty, empty, empty,
                np.empty((0, 3)), empty)
    phi_expl = y_expl[: phi.shape[0]]
    rhs = _right_hand_side(u_d, t, n, phi_s, phi_expl, active, d1w, d2w, xp, xn, mu)
    m, k = B.shape
    columns = np.empty((m, k + 1))
    for i in range(m):
        for c in range(k):
            columns[i, c] = B[i, c]
        columns[i, k] = rhs[i]
    solved = _band_solve(lu, kl, ku, piv, columns)
    Z = np.ascontiguousarray(solved[:, :k])
    z = solved[:, k].copy()
    if free:
        C, schur = _border_rows(P, t, n, x, x0, phi_s, s_weight, node_weight, panel_split, R,
                                d1w, D, Z)
    else:  # clamped: v_t0 = v_n0 = phidot_0 = 0 (a zero border)
        C, schur = np.zeros((3, m)), np.zeros((3, 3))
    tension, normal_force, phi_dot, border, f, v0 = _unknowns(z, Z, C, schur, t, n, phi_s, d1w)
    ydot, p_a, p_d = _rate_tail(y_expl, phi_dot, v0, n_plus, n_minus, n, f, h, eta, fbar, zeta,
                                diffusivity, sub, diag, sup, mu_a, mu, w_energy, s_weight)
    return info, phi_s, t, n, x, ydot, p_a, p_d, tension, normal_force, phi_dot, border, f, v0


@njit(cache=True)
def _disturbance_core(x, phi, f, w, self_sum, d1w, exact, x0, R, f_head_body, junction,
                      plan):
    """u^d = K[f_f] + H[f_h] (Nf, 3), lab frame, of a free swimmer in one compiled call
    (:meth:`Swimmer.disturbance`, docs/model.md §7.4): K by sperm.hydro.slender's
    nonlocal_core, H at the body-frame points R^T (x - x0) + x_junction by the head's
    serial single layer (flowviz.stokes.single_layer.velocity_serial with the layer's
    ``plan``, SingleLayer.serial_plan), rotated to the lab frame, H R^T."""
    u = nonlocal_core(x, phi, f, w, self_sum, d1w, exact)
    xb = body_points(x, x0, R, junction)
    h = np.empty(xb.shape)
    velocity_serial(xb, f_head_body, exact, h, *plan)
    for j in range(u.shape[0]):
        for a in range(3):
            u[j, a] += h[j, 0] * R[a, 0] + h[j, 1] * R[a, 1] + h[j, 2] * R[a, 2]
    return u


@njit(cache=True)
def _inside_head(phi, x0, d1w, junction, axes):
    """Whether each flagellum node lies inside the head's spheroid (Swimmer.head_contact):
    x of :func:`_frame`, body frame R^T (x - x0) + x_junction with R = rotation(phi(0)),
    then (x/a1)^2 + (y/a2)^2 + (z/a3)^2 < 1; the junction node (on the surface) excluded."""
    x = _frame(phi, x0, d1w)[3]
    c, s = np.cos(phi[0]), np.sin(phi[0])
    inside = np.zeros(phi.shape[0], dtype=np.bool_)
    for i in range(1, phi.shape[0]):
        dx, dy, dz = x[i, 0] - x0[0], x[i, 1] - x0[1], x[i, 2] - x0[2]
        b0 = (dx * c + dy * s + junction[0]) / axes[0]
        b1 = (-dx * s + dy * c + junction[1]) / axes[1]
        b2 = (dz + junction[2]) / axes[2]
        inside[i] = b0 * b0 + b1 * b1 + b2 * b2 < 1.0
    return inside


@njit(cache=True)
def _max_abs(v):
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


@dataclass
class Solution:
    """One solve of the coupled system (docs/model.md section 7), lab frame.

    phi, x0 : the shape (Nf,) and base position (3,) the system was built on;
    x (Nf, 3), t, n (Nf, 3), phi_s (Nf,) its geometry; tension, normal_force :
    T, N (Nf,); phi_dot : dphi/dt (Nf,) with phi_dot[0] = dphi/dt(0); v_t0,
    v_n0 : base velocity components; base_velocity : (3,) = v_t0 t(0) + v_n0 n(0);
    f_flagellum : (Nf, 3) force per length on the fluid f_f = dF/ds.
    """

    phi: np.ndarray
    x0: np.ndarray
    x: np.ndarray
    t: np.ndarray
    n: np.ndarray
    phi_s: np.ndarray
    tension: np.ndarray
    normal_force: np.ndarray
    phi_dot: np.ndarray
    v_t0: float
    v_n0: float
    base_velocity: np.ndarray
    f_flagellum: np.ndarray

    @property
    def omega(self) -> float:
        """Angular velocity of the base (and of the head), dphi/dt(0)."""
        return float(self.phi_dot[0])

    @functools.cached_property
    def rotation(self) -> np.ndarray:
        """R(phi(0)), the head's orientation (body frame -> lab frame)."""
        return rotation(self.phi[0])


@dataclass
class System:
    """The coupled system factorised at one state (:meth:`Swimmer.system`).

    Geometry of the state (phi, x0, x, t, n, phi_s), mu_a nbar (``active``),
    the banded LU (lu, piv), Z = A^-1 B for the border columns, and for a free
    swimmer the border rows C and the inverse 3 x 3 Schur complement (D - C Z)^-1
    (both zero for the clamped base, whose border unknowns are zero).
    """

    phi: np.ndarray
    x0: np.ndarray
    x: np.ndarray
    t: np.ndarray
    n: np.ndarray
    phi_s: np.ndarray
    active: np.ndarray
    lu: np.ndarray
    piv: np.ndarray
    Z: np.ndarray
    C: np.ndarray
    schur: np.ndarray


class Swimmer:
    """The discretised swimmer of Params: flagellum, head and their coupled system.

    Parameters
    ----------
    params : sperm.Params
        Model and numerical parameters; ``base`` = "free" couples the head
        (boundary elements, sperm.hydro.head.HeadModel), "clamped" tethers the
        base (phi(0) fixed, v(0) = 0, no head in the hydrodynamics);
        ``hydrodynamics`` = "local" drops the disturbance velocity u^d and the
        flagellum-head interaction (A_hf = 0, H = 0).

    The state of the swimmer is a flat vector y = (phi, n_plus, n_minus, x0) of
    length 3 Nf + 3 (:meth:`pack`, :meth:`unpack`); x0 is the position of the
    junction x(s = 0), the head is clamped to the flagellum with its major axis
    along t(0) (head angle phi(0)), its centre at x0 - a1 t(0).

    The activity in force is ``mu_a`` (params.mu_a_at of the time last given to
    :meth:`set_time`; params.mu_a until then): the system, the motor force, the
    powers and the records all use it.
    """

    def __init__(self, params: Params) -> None:
        self.params = params
        #: the activity in force and the parameters with it frozen (Params.at_time)
        self.mu_a = params.mu_a
        self._active = params.at_time(params.mu_a_t0)
        nf = params.Nf
        self.nf = nf
        self.s = flagellum.grid(nf)
        self.w = flagellum.s_weight(nf)
        self._d1 = flagellum.first_derivative(nf)
        self._d2 = flagellum.second_derivative(nf)
        self._nonlocal_args = slender.nonlocal_args(nf)  # (w, S, D1 weights) of K
        # the no-flux Laplacian's three bands: row i has sub[i-1] n_{i-1} + diag[i] n_i
        # + sup[i] n_{i+1} (sperm.dynein.diffusion_operator)
        lap = dynein.diffusion_operator(nf).weights
        hw = flagellum.HALF_WIDTH
        self._diffusion = (lap[1:, hw - 1].copy(), lap[:, hw].copy(), lap[:-1, hw + 1].copy())
        self.energy_weight = energy_weight(nf)
        #: the flagellum-to-head line rule of A_hf (sperm.hydro.coupling, docs §7.3)
        self.junction_rule = JunctionRule(self.w)
        self.scale = params.Sp**4 / params.xi_perp  # S = Sp^4/xi_perp, docs/model.md Eq. (1.1)
        self._drag = (params.xi_par, params.xi_perp)  # the resistance coefficients, once
        self._semi_axes = np.array(params.head_semi_axes, dtype=np.float64)
        self.free = params.base == "free"
        self.nonlocal_ = params.hydrodynamics == "nonlocal"
        self._init_head()
        self._init_banded()
        #: the border arguments of _rate_core for a clamped filament, which has no border
        #: rows: (P, D, node weights, first-panel split), empty
        self._no_border = (np.zeros((3, 0, 3)), np.zeros((3, 3)), np.zeros(nf), np.zeros((2, 0)))
        self.last_solution: Solution | None = None
        #: whether the lagged quantity of the time step carries the border sums P_k too,
        #: extrapolated in time between evaluations as u^d is (docs/model.md §8.7); set
        #: by sperm.simulation.Simulation for the multirate lag of a free nonlocal swimmer
        self.border_lag = False

    def set_time(self, t: float) -> None:
        """Use the activity of time t, params.mu_a_at(t), from now on (a ramp of mu_a)."""
        mu_a = self.params.mu_a_at(t)
        if mu_a != self.mu_a:
            self.mu_a = mu_a
            self._active = self.params.at_time(t)

    # -- the head ----------------------------------------------------------------
    def _init_head(self) -> None:
        """Head mesh (always, for the run file) and, for a free swimmer, its coupling to the
        flagellum (sperm.hydro.coupling.HeadCoupling: the BEM operators, docs/model.md
        section 7.3)."""
        p = self.params
        a1 = p.head_semi_axes[0]
        self.junction = np.array([a1, 0.0, 0.0])
        if self.free:
            from sperm.hydro.head import HeadModel

            head = HeadModel(p.head_semi_axes, p.Nh)
            self.head = head
            self.coupling = HeadCoupling(head, self.junction_rule, self.scale, self.nonlocal_)
            self.head_vertices, self.head_triangles = head.vertices, head.triangles
            self.head_area, self.head_centroids = head.areas, head.centroids
            self.junction = self.coupling.junction
            self._arm = self.coupling.arm
        else:
            self.head = None
            self.coupling = None
            self.head_vertices, self.head_triangles = spheroid_mesh(p.head_semi_axes, p.Nh)
            # the curved elements' areas and centroids, as for the free swimmer (HeadModel)
            layer = SingleLayer(self.head_vertices, self.head_triangles, HEAD_RULE,
                                p.head_semi_axes)
            self.head_area, self.head_centroids = layer.areas, layer.element_centroids
            self._arm = self.head_centroids - self.junction

    def head_sources(self, xb: np.ndarray, fb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Source points (Nf + Q, 3) and point forces of A_hf f_f, body frame (docs §7.3).

        xb, fb : the flagellum's nodes and f_f (Nf, 3) in the body frame; the grid
        points with the trapezoid weights but the first panel's, then the first
        panel's Q graded Gauss points (sperm.hydro.coupling.JunctionRule).
        """
        return self.junction_rule.sources(xb, fb)

    def error_norm(self, est: np.ndarray, y: np.ndarray) -> float:
        """Size of a step's local error estimate (stepper protocol): max |est| over the state.

        The state's blocks phi (rad), n_pm (fractions in [0, 1]) and x0 (units of L)
        are all O(1) quantities, so one absolute tolerance serves them
        (docs/model.md section 8.6).
        """
        return _max_abs(est)

    def lag_error_norm(self, new: np.ndarray, extrapolated: np.ndarray) -> float:
        """Relative error of an extrapolated lag (stepper protocol, Eq. (8.5) of
        sperm.steppers): max |new - extrapolated| / max |new| of u^d and, with
        :attr:`border_lag`, of the border sums, whichever is larger (docs/model.md §8.7).
        """
        parts = (slice(0, self.nf), slice(self.nf, None)) if self.border_lag else (slice(None),)
        return max(_max_abs((new[part] - extrapolated[part]).ravel())
                   / max(_max_abs(new[part].ravel()), 1e-300) for part in parts)

    def head_contact(self, y: np.ndarray) -> np.ndarray:
        """Indices of the flagellum nodes inside the head (free swimmer), else empty.

        The model has no contact forces: a flagellum that folds back onto its head
        puts nodes inside the spheroid (x/a1)^2 + (y/a2)^2 + (z/a3)^2 < 1 (body frame,
        centred), where u^d = H[f_h] is meaningless and the run blows up (measured:
        Sp = 4, mu_a = 11928, docs/model.md section 8.5). The junction node (on the
        surface) is excluded.
        """
        if not self.free:
            return np.zeros(0, dtype=np.intp)
        phi, _, _, x0 = self.unpack(np.asarray(y, dtype=np.float64))
        return np.nonzero(_inside_head(phi, x0, self._d1.weights, self.junction,
                                       self._semi_axes))[0]

    def head_center(self, phi: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """Centre of the head x0 - a1 t(0), lab frame (3,)."""
        return x0 - self.junction[0] * flagellum.tangent(phi[0])

    # -- the banded part ---------------------------------------------------------
    def _init_banded(self) -> None:
        """Index map of the row-stencil blocks W[a, b] (Nf, 7) into banded storage.

        Unknown 3 i + b is field b (T, N, phidot) at point i; row 3 i + a is
        equation a at point i. Only the structurally non-zero (a, b, offset)
        entries are mapped, which fixes the bandwidths (l, u).
        """
        nf, h = self.nf, flagellum.HALF_WIDTH
        structure = np.zeros((3, 3, nf, 2 * h + 1), dtype=bool)
        centred = np.zeros(2 * h + 1, dtype=bool)
        centred[h - 1 : h + 2] = True
        inner = slice(1, nf - 1)
        for a, b in ((0, 0), (0, 1), (1, 0), (1, 1), (2, 2)):
            structure[a, b, inner] = centred
        structure[1, 2, inner, h] = structure[2, 1, inner, h] = True
        one_sided = np.abs(self._d1.weights) > 0
        for a, b in ((0, 0), (0, 1), (1, 0), (1, 1)):
            structure[a, b, 0] = one_sided[0]
        structure[2, 2, 0, h] = True
        structure[0, 0, -1, h] = structure[1, 1, -1, h] = True
        structure[2, 2, -1] = one_sided[-1]
        a_, b_, ii, kk = np.nonzero(structure)
        rows = 3 * ii + a_
        cols = 3 * (ii + kk - h) + b_
        self._u = int(max(0, (cols - rows).max()))
        self._l = int(max(0, (rows - cols).max()))
        self._flat_src = np.ravel_multi_index((a_, b_, ii, kk), structure.shape)
        # LAPACK dgbtrf storage: A[r, c] at ab[l + u + r - c, c] (l extra rows for the
        # fill-in), column-major (assembled by _banded_system in one compiled call)
        self._n_rows = 2 * self._l + self._u + 1
        self._flat_dst = np.ravel_multi_index(
            (self._l + self._u + rows - cols, cols), (self._n_rows, 3 * nf), order="F"
        )
        self._n_band = 3 * nf

    # -- state -------------------------------------------------------------------
    def pack(self, phi, n_plus, n_minus, x0) -> np.ndarray:
        """The state vector y = (phi, n_plus, n_minus, x0), length 3 Nf + 3."""
        return np.concatenate([phi, n_plus, n_minus, np.asarray(x0, dtype=np.float64)])

    def unpack(self, y: np.ndarray):
        """(phi, n_plus, n_minus, x0) views of the state vector y."""
        nf = self.nf
        return y[:nf], y[nf : 2 * nf], y[2 * nf : 3 * nf], y[3 * nf :]

    # -- the coupled system --------------------------------------------------------
    def system(
        self,
        phi: np.ndarray,
        n_plus: np.ndarray,
        n_minus: np.ndarray,
        x0: np.ndarray,
        gamma: float = 0.0,
        border: np.ndarray | None = None,
    ) -> System:
        """Assemble and factorise the coupled system at one state (docs/model.md section 7).

        phi, n_plus, n_minus : (Nf,) shape and motor fractions (the coefficients);
        x0 : (3,) base position; gamma : weight of phidot in the new shape on which
        the moment balance is imposed (0: the instantaneous rates); border : the
        border sums P_k (3, Nf + Q, 3) of the border rows, or None (default) to
        evaluate them at this state (HeadCoupling.border_sums; the time step passes
        its extrapolated ones with :attr:`border_lag`, §8.7). The banded part
        is LU-factorised (LAPACK dgbtrf) and the 3 x 3 Schur complement of the
        border unknowns (v_t0, v_n0, phidot_0) formed, so that :meth:`solve_system`
        costs two triangular sweeps per right-hand side.
        """
        phi = np.array(phi, dtype=np.float64)
        x0 = np.array(x0, dtype=np.float64)
        phi_s, t, n, x, lu, piv, B, active = self._banded(phi, x0, n_plus, n_minus, gamma)
        Z = _band_solve(lu, self._l, self._u, piv, B)
        if self.free:
            c = self.coupling
            R = rotation(phi[0])
            P = c.border_sums(R, x, x0) if border is None else border
            C, schur = _border_rows(P, t, n, x, x0, phi_s, self.w,
                                    self.junction_rule.node_weight,
                                    self.junction_rule.panel_split, R, self._d1.weights,
                                    c.resistance, Z)
        else:  # clamped: v_t0 = v_n0 = phidot_0 = 0 (a zero border)
            C, schur = np.zeros((3, self._n_band)), np.zeros((3, 3))
        return System(phi=phi, x0=x0, x=x, t=t, n=n, phi_s=phi_s, active=active, lu=lu,
                      piv=piv, Z=Z, C=C, schur=schur)

    def _banded(self, phi, x0, n_plus, n_minus, gamma):
        """The banded part of the system at one state, LU-factorised (LAPACK's dgbtf2,
        compiled), and its border columns: (phi_s, t, n, x, lu, piv, B, mu_a nbar)
        (:func:`_factorised_system`)."""
        p = self.params
        phi_s, t, n, x, lu, piv, info, B, active = _factorised_system(
            phi, x0, np.asarray(n_plus, dtype=np.float64), np.asarray(n_minus, dtype=np.float64),
            self.mu_a, p.zeta, float(gamma), self.scale, self._d1.weights, self._d2.weights,
            *self._drag, p.Sp**4, p.mu, self._flat_src, self._flat_dst, self._n_rows, self._l,
            self._u)
        if info != 0:
            raise np.linalg.LinAlgError(_SINGULAR.format(info - 1))
        return phi_s, t, n, x, lu, piv, B, active

    def solve_system(self, sys_: System, u_d: np.ndarray, phi_expl: np.ndarray) -> Solution:
        """Solve a factorised system for the disturbance u_d (Nf, 3) and the shape phi_expl.

        The right-hand side of docs/model.md section 7.1: the u^d terms of the
        force balances and base conditions, and the moment balance's
        phi_expl_ss + mu_a nbar - mu (phi_expl - phi_expl(0)).
        """
        p = self.params
        t, n, phi_s = sys_.t, sys_.n, sys_.phi_s
        rhs = _right_hand_side(np.asarray(u_d, dtype=np.float64), t, n, phi_s,
                               np.asarray(phi_expl, dtype=np.float64), sys_.active,
                               self._d1.weights, self._d2.weights, *self._drag, p.mu)
        z = _band_solve(sys_.lu, self._l, self._u, sys_.piv, rhs[:, None]).ravel()
        tension, normal_force, phi_dot, border, f_flagellum, base_velocity = _unknowns(
            z, sys_.Z, sys_.C, sys_.schur, t, n, phi_s, self._d1.weights)
        return Solution(
            phi=sys_.phi,
            x0=sys_.x0,
            x=sys_.x,
            t=t,
            n=n,
            phi_s=phi_s,
            tension=tension,
            normal_force=normal_force,
            phi_dot=phi_dot,
            v_t0=float(border[0]),
            v_n0=float(border[1]),
            base_velocity=base_velocity,
            f_flagellum=f_flagellum,
        )

    def solve(
        self,
        phi: np.ndarray,
        n_plus: np.ndarray,
        n_minus: np.ndarray,
        x0: np.ndarray,
        u_d: np.ndarray,
        phi_expl: np.ndarray | None = None,
        gamma: float = 0.0,
    ) -> Solution:
        """:meth:`system` then :meth:`solve_system` (phi_expl defaults to phi), the border
        rows evaluated at this state; u_d may be a lagged quantity (:meth:`split_lag`)."""
        sys_ = self.system(phi, n_plus, n_minus, x0, gamma)
        return self.solve_system(sys_, self.split_lag(u_d)[0],
                                 sys_.phi if phi_expl is None else phi_expl)

    # -- head tractions and the disturbance velocity ------------------------------
    def head_traction(self, sol: Solution, precision: str = "double") -> np.ndarray:
        """Head tractions on the fluid in the BODY frame, (Nh, 3) (zeros if clamped).

        f_h = A_hh^-1 [S (v(0) + dphi/dt(0) e_z x (x_h - x(0))) - A_hf f_f]
        (sperm.hydro.coupling.HeadCoupling.traction; ``precision`` "single" applies
        A_hh^-1 in float32, as the time step's u^d does). Rotate to the lab frame with
        ``f @ sol.rotation.T``.
        """
        if not self.free:
            return np.zeros((self.head_area.shape[0], 3))
        return self.coupling.traction(sol, precision)

    def disturbance(self, sol: Solution, f_head_body: np.ndarray) -> np.ndarray:
        """u^d = K[f_f] + H[f_h] at the grid points, (Nf, 3), lab frame (paper Eq. (17)).

        H by the head's single layer with Params.disturbance_rule as the regular rule of
        the elements not near a point (docs/model.md §7.4). Zero for hydrodynamics =
        "local"; H = 0 for a clamped filament. One compiled call (:func:`_disturbance_core`;
        f_head_body (Nh, 3) body frame, as :meth:`head_traction` gives it).
        """
        if not self.nonlocal_:
            return np.zeros((self.nf, 3))
        K = (sol.x, sol.phi, sol.f_flagellum, *self._nonlocal_args, double_exact())
        if not self.free:
            return nonlocal_core(*K)
        f_hb = np.ascontiguousarray(f_head_body, dtype=np.float64)
        if f_hb.shape != (self.head.n_triangles, 3):
            raise ValueError(f"f_head_body must have shape ({self.head.n_triangles}, 3), "
                             f"got {f_hb.shape}")
        return _disturbance_core(*K, sol.x0, sol.rotation, f_hb, self.junction,
                                 self.head.layer_of(self.params.disturbance_rule).serial_plan())

    # -- the lagged quantity of the time step (docs/model.md §8.7) ---------------------
    @property
    def lag_rows(self) -> int:
        """Rows (of 3) of the lagged quantity: u^d (Nf), then with :attr:`border_lag` the
        border sums P_k, 3 (Nf + Q) rows (:attr:`border_lag_rows` in all)."""
        return self.border_lag_rows if self.border_lag else self.nf

    @property
    def border_lag_rows(self) -> int:
        """Rows of the lagged quantity with the border sums: Nf + 3 (Nf + Q)."""
        return self.nf + 3 * (self.nf + self.junction_rule.panel_sigma.shape[0])

    def split_lag(self, lag: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(u^d (Nf, 3), the border sums (3, Nf + Q, 3) or None) of a lagged quantity."""
        lag = np.asarray(lag, dtype=np.float64)
        if not self.border_lag:
            return lag[: self.nf], None
        return lag[: self.nf], lag[self.nf :].reshape(3, -1, 3)

    def lag_of(self, sol: Solution, u_d: np.ndarray) -> np.ndarray:
        """The lagged quantity of a solution: u_d and, with :attr:`border_lag`, the border
        sums P_k at its geometry (HeadCoupling.border_sums), (lag_rows, 3)."""
        if not self.border_lag:
            return u_d
        P = self.coupling.border_sums(sol.rotation, sol.x, sol.x0)
        return np.concatenate([u_d, P.reshape(-1, 3)])

    # -- the rate of the state (stepper protocol, sperm.steppers) ---------------------
    def rate(self, y_star, y_expl, h, lag):
        """dy/dt for the linearly implicit step y_new = y_expl + h dy/dt (docs/model.md §8).

        The coupled system is built on the extrapolated state y_star with the
        extrapolated disturbance ``lag`` and the moment balance imposed on
        phi_expl + h phidot; the motor kinetics then use the new sliding rate and
        treat the (linear in n) reaction and diffusion implicitly. With
        :attr:`border_lag` the lag also carries the border rows' sums P_k (§8.7).
        Returns (dy/dt, a function giving the lagged quantity of the new forces,
        :meth:`lag_of`, which the stepper calls for accepted steps only; its head
        tractions apply A_hh^-1 in float32, 3e-8 relative, docs/model.md section 7.3)
        and keeps the solution in ``last_solution`` and its powers in ``last_powers``.
        """
        u_d, border = self.split_lag(lag)
        sol, ydot, p_a, p_d = self._solved(y_star, y_expl, float(h), u_d, border)
        self.last_solution = sol
        self.last_powers = (p_a, p_d)
        return ydot, lambda: self.lag_of(sol, self.disturbance(sol, self.head_traction(sol,
                                                                                       "single")))

    def _solved(self, y_star, y_expl, h: float, u_d, border):
        """(Solution, dy/dt, P_a, P_d) of the linearly implicit step at y_star with u_d
        (Nf, 3) and the border sums ``border`` (None: evaluated at y_star), in one
        compiled call (:func:`_rate_core`); h = 0 and y_expl = y_star give the
        instantaneous solve of :meth:`solve` (gamma = 0)."""
        phi, n_plus, n_minus, x0 = self.unpack(y_star)
        p = self.params
        R = rotation(phi[0])
        if self.free:
            c = self.coupling
            if border is None:  # the sums at this state: its points x first
                border = c.border_sums(R, _frame(phi, x0, self._d1.weights)[3], x0)
            P, rule, D = border, self.junction_rule, c.resistance
            node_weight, panel_split = rule.node_weight, rule.panel_split
        else:
            P, D, node_weight, panel_split = self._no_border
        info, phi_s, t, n, x, ydot, p_a, p_d, tension, normal_force, phi_dot, v, f, v0 = \
            _rate_core(phi, x0, n_plus, n_minus, self.mu_a, p.zeta, h, self.scale,
                       self._d1.weights, self._d2.weights, *self._drag, p.Sp**4, p.mu,
                       self._flat_src, self._flat_dst, self._n_rows, self._l, self._u, P,
                       self.free, u_d, y_expl, R, self.w, node_weight, panel_split, D, p.eta,
                       p.fbar, p.D, *self._diffusion, self.energy_weight)
        if info != 0:
            raise np.linalg.LinAlgError(_SINGULAR.format(info - 1))
        sol = Solution(phi=phi, x0=x0, x=x, t=t, n=n, phi_s=phi_s, tension=tension,
                       normal_force=normal_force, phi_dot=phi_dot, v_t0=float(v[0]),
                       v_n0=float(v[1]), base_velocity=v0, f_flagellum=f)
        return sol, ydot, p_a, p_d

    def step_powers(self, sol: Solution, n_plus, n_minus, phi_new) -> tuple[float, float]:
        """(P_a, P_d) of a step's solution, as its balances hold them (docs/model.md §8b).

        The step solves the moment balance on phi_new with the motor fractions
        n_pm (the extrapolated state): P_a = sum w' mu_a f_m dDelta/dt with that
        f_m, so that P_a - P_N = dE/dt(phi_new) for the step's rates exactly;
        P_d = sum_i w_i f_f,i . (v_i - v(0) - dphi/dt(0) e_z x (x_i - x(0))), the
        power on the fluid of flagellum and head, the head's part reduced to the
        flagellum's by the global force and torque balances (the head moves
        rigidly and the cell is force- and torque-free; clamped: v(0) = 0 =
        dphi/dt(0)). With x and v the same cumulative trapezoid of t and phidot n
        (sperm.flagellum), v - v(0) - dphi/dt(0) e_z x (x - x(0)) is exactly the
        cumulative trapezoid of dDelta/dt n. Their step-by-step time integrals are
        the run's active and dissipated work.
        """
        a = self._active
        p_a, p_d = _step_powers(sol.phi_dot, np.asarray(n_plus, dtype=np.float64),
                                np.asarray(n_minus, dtype=np.float64),
                                np.asarray(phi_new, dtype=np.float64), sol.n, sol.f_flagellum,
                                a.mu_a, a.zeta, a.mu, self.energy_weight, self.w)
        return float(p_a), float(p_d)

    def motor_rates(self, n_expl: np.ndarray, delta_dot: np.ndarray, h: float) -> np.ndarray:
        """dn_pm/dt (2, Nf) with n_new = n_expl + h dn/dt in the (linear) reaction and
        diffusion, n_expl = (n_plus, n_minus) (2, Nf) (docs/model.md section 5.2):

        (1 - h dR/dn - h D L) dn/dt = R(n_expl) + D L n_expl, L the no-flux Laplacian,
        a tridiagonal system per filament (compiled, :func:`_motor_rates`).
        """
        p = self.params
        sub, diag, sup = self._diffusion
        n_expl = np.asarray(n_expl, dtype=np.float64)
        return _motor_rates(n_expl[0], n_expl[1], np.asarray(delta_dot, dtype=np.float64),
                            float(h), p.eta, p.fbar, p.zeta, p.D, sub, diag, sup)

    # -- diagnostics -----------------------------------------------------------------
    def record(self, y: np.ndarray, u_d: np.ndarray) -> dict[str, np.ndarray]:
        """Every per-step contract variable (flowviz.runfile.contract.TIME_SERIES) at state y.

        The instantaneous solve (gamma = 0) at y with the disturbance u_d (or a lagged
        quantity, :meth:`split_lag`), the border rows evaluated at y; forces,
        velocities and the energy budget (docs/model.md section 8b) all belong to it.
        """
        y = np.ascontiguousarray(y, dtype=np.float64)
        phi, n_plus, n_minus, x0 = self.unpack(y)
        sol = self._solved(y, y, 0.0, self.split_lag(u_d)[0], None)[0]
        f_hb = self.head_traction(sol)
        R = sol.rotation
        f_head = f_hb @ R.T
        delta_dot = dynein.sliding_rate(sol.phi_dot)
        v = flagellum.velocity(phi, sol.phi_dot, sol.base_velocity)
        v_head = sol.base_velocity + sol.omega * ez_cross(self._arm @ R.T)
        dissipation = flagellum.integrate(np.einsum("ij,ij->i", sol.f_flagellum, v)) + float(
            self.head_area @ np.einsum("ij,ij->i", f_head, v_head)
        )
        return {
            "phi": phi.copy(),
            "n_plus": n_plus.copy(),
            "n_minus": n_minus.copy(),
            "tension": sol.tension,
            "normal_force": sol.normal_force,
            "x": sol.x,
            "f_flagellum": sol.f_flagellum,
            "f_head": f_head,
            "head_center": self.head_center(phi, x0),
            "head_angle": np.float64(phi[0]),
            "base_velocity": sol.base_velocity,
            "base_angular_velocity": np.float64(sol.omega),
            "bending_energy": np.float64(bending_energy(phi)),
            "active_power": np.float64(self.energy_weight @ (dynein.active_force(
                n_plus, n_minus, dynein.sliding(phi), delta_dot, self._active) * delta_dot)),
            "dissipation": np.float64(dissipation),
            "mu_a": np.float64(self.mu_a),
        }
