"""The coupled linear system of one body: its rows, its assembly and its solution.

Paper, "Numerical methods", Eqs. (22)-(23), (24)-(26), (18)-(21), (27)-(31);
docs/model.md section 7 writes every row of the system assembled here.

For a given shape phi, motor fractions n_pm and disturbance velocity u^d (lagged,
docs/model.md section 8), the unknowns are the contact forces T_i, N_i, the angular
velocities phidot_i at every grid point, and the base velocity (v_t(0), v_n(0)). The
angular velocities are kept as unknowns (rather than eliminated as in the paper's
Eq. (23)) so that the moment balance never divides by mu_a zeta ntilde (mu_a = 0 is
the passive filament) and so that the time stepper can treat the stiff bending term
implicitly: the moment balance is imposed on the new shape phi_expl + gamma phidot
(docs/model.md section 8). With gamma = 0 the system gives the instantaneous rates of
the state itself.

The system is banded (the unknowns interleaved point by point, (T_i, N_i, phidot_i))
but for three border unknowns (v_t(0), v_n(0), phidot(0)) and three border rows (the
head's force and torque balances, or the clamp); it is solved by a banded LU with a
3 x 3 Schur complement (bordering, sperm.linalg). The compiled functions take the
body's constants as named bundles (:class:`Assembly`, :class:`Band`,
:class:`Coefficients`, :class:`Border`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from sperm import flagellum
from sperm.flagellum import apply_stencil
from sperm.hydro.coupling import border_weights
from sperm.linalg import band_lu, bordered, schur_inverse

__all__ = ["Assembly", "Band", "Border", "Coefficients", "Solution", "System", "band_layout",
           "clamp", "coefficients", "rotation"]


def rotation(angle: float) -> np.ndarray:
    """The rotation R(angle) about e_z (3 x 3): body frame -> lab frame."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class Band(NamedTuple):
    """Where the row stencils go in LAPACK dgbtrf storage (:func:`band_layout`).

    src : the flat indices of the structural non-zeros of the blocks W (3, 3, Nf, 7);
    dst : their flat indices in the column-major (n_rows, 3 Nf) storage;
    n_rows = 2 kl + ku + 1; kl, ku : the lower and upper bandwidths.
    """

    src: np.ndarray
    dst: np.ndarray
    n_rows: int
    kl: int
    ku: int


class Coefficients(NamedTuple):
    """The coefficients of the rows (docs/model.md §7.1): the resistance coefficients
    xi_par, xi_perp, sp4 = Sp^4, the elastic resistance mu, S = Sp^4 / xi_perp (``scale``,
    docs/model.md Eq. (1.1)), the activity mu_a and zeta."""

    xi_par: float
    xi_perp: float
    sp4: float
    mu: float
    scale: float
    mu_a: float
    zeta: float


class Assembly(NamedTuple):
    """What the compiled assembly needs of one body besides its state: the weights of
    D1, D2 (d1w, d2w, (Nf, 7)) and the quadrature weights s_weight (Nf,) of its grid
    (sperm.flagellum), the :class:`Band` and the :class:`Coefficients`."""

    d1w: np.ndarray
    d2w: np.ndarray
    s_weight: np.ndarray
    band: Band
    coefficients: Coefficients


class Border(NamedTuple):
    """The constant parts of the border rows (docs/model.md §7.3): ``free`` (False: the
    clamp, a zero border), the junction rule's node weights (Nf,) and first-panel split
    (2, Q) (sperm.hydro.coupling.JunctionRule) and the border block D (3, 3)
    (HeadCoupling.resistance); zeros for the clamp (:func:`clamp`)."""

    free: bool
    node_weight: np.ndarray
    panel_split: np.ndarray
    resistance: np.ndarray


def clamp(nf: int) -> Border:
    """The :class:`Border` of a clamped base, which has no border rows."""
    return Border(False, np.zeros(nf), np.zeros((2, 0)), np.zeros((3, 3)))


def coefficients(params, mu_a: float) -> Coefficients:
    """The :class:`Coefficients` of Params with the activity mu_a."""
    return Coefficients(float(params.xi_par), float(params.xi_perp), float(params.Sp**4),
                        float(params.mu), float(params.Sp**4 / params.xi_perp), float(mu_a),
                        float(params.zeta))


def band_layout(d1w: np.ndarray) -> Band:
    """Index map of the row-stencil blocks W[a, b] (Nf, 7) into banded storage.

    Unknown 3 i + b is field b (T, N, phidot) at point i; row 3 i + a is
    equation a at point i. Only the structurally non-zero (a, b, offset)
    entries are mapped, which fixes the bandwidths (kl, ku); d1w the weights of D1.
    """
    nf, h = d1w.shape[0], flagellum.HALF_WIDTH
    structure = np.zeros((3, 3, nf, 2 * h + 1), dtype=bool)
    centred = np.zeros(2 * h + 1, dtype=bool)
    centred[h - 1 : h + 2] = True
    inner = slice(1, nf - 1)
    for a, b in ((0, 0), (0, 1), (1, 0), (1, 1), (2, 2)):
        structure[a, b, inner] = centred
    structure[1, 2, inner, h] = structure[2, 1, inner, h] = True
    one_sided = np.abs(d1w) > 0
    for a, b in ((0, 0), (0, 1), (1, 0), (1, 1)):
        structure[a, b, 0] = one_sided[0]
    structure[2, 2, 0, h] = True
    structure[0, 0, -1, h] = structure[1, 1, -1, h] = True
    structure[2, 2, -1] = one_sided[-1]
    a_, b_, ii, kk = np.nonzero(structure)
    rows = 3 * ii + a_
    cols = 3 * (ii + kk - h) + b_
    ku = int(max(0, (cols - rows).max()))
    kl = int(max(0, (rows - cols).max()))
    src = np.ravel_multi_index((a_, b_, ii, kk), structure.shape)
    # LAPACK dgbtrf storage: A[r, c] at ab[kl + ku + r - c, c] (kl extra rows for the
    # fill-in), column-major (assembled by banded_system in one compiled call)
    n_rows = 2 * kl + ku + 1
    dst = np.ravel_multi_index((kl + ku + rows - cols, cols), (n_rows, 3 * nf), order="F")
    return Band(src, dst, n_rows, kl, ku)


@njit(cache=True)
def row_stencils(d1w, d2w, phi_s, phi_ss, c_active, gamma, coef):
    """Row-stencil blocks W[a, b] (3, 3, Nf, 7) of docs/model.md section 7.1.

    Row a at point i, field b (T, N, phidot) at offset k - h: d1w, d2w the weights of
    D1, D2 (sperm.flagellum), coef the :class:`Coefficients`; c_active =
    mu_a zeta ntilde, gamma the weight of phidot in the new shape.
    """
    xp, xn, sp4, mu = coef.xi_par, coef.xi_perp, coef.sp4, coef.mu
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
def frame(phi, x0, d1w):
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
def banded_system(phi, x0, n_plus, n_minus, gamma, assembly):
    """The banded part of the system at one state and its border columns, in one pass
    (docs/model.md sections 7.1, 7.2).

    The frame of :func:`frame`, phi_ss = D2 phi, c_active = mu_a zeta (n_plus + n_minus),
    the row stencils of :func:`row_stencils` scattered into LAPACK dgbtrf storage
    (entry band.src of W, the structural non-zeros, to entry band.dst of the
    column-major (n_rows, 3 Nf) storage; ``assembly`` an :class:`Assembly`), and the
    border columns B (3 Nf, 3) of (v_t0, v_n0, phidot_0): S at the base rows, -1 at
    phidot_0's banded copy and -(c_active + gamma mu) in the interior moment rows (both
    column-major, as LAPACK takes them). Returns (phi_s, t, n, x, ab, B, mu_a nbar).
    """
    d1w, d2w, _, band, coef = assembly
    nf = phi.shape[0]
    phi_s, t, n, x = frame(phi, x0, d1w)
    phi_ss = apply_stencil(d2w, phi.reshape(1, nf))[0]
    c_active = np.empty(nf)
    active = np.empty(nf)
    for i in range(nf):
        c_active[i] = coef.mu_a * coef.zeta * (n_plus[i] + n_minus[i])
        active[i] = coef.mu_a * (n_plus[i] - n_minus[i])
    W = row_stencils(d1w, d2w, phi_s, phi_ss, c_active, gamma, coef).ravel()
    ab = np.zeros(band.n_rows * 3 * nf)
    for q in range(band.src.shape[0]):
        ab[band.dst[q]] = W[band.src[q]]
    B = np.zeros((3, 3 * nf))  # B^T, so that B is column-major
    B[0, 0] = coef.scale
    B[1, 1] = coef.scale
    B[2, 2] = -1.0
    for i in range(1, nf - 1):
        B[2, 3 * i + 2] = -(c_active[i] + gamma * coef.mu)
    return phi_s, t, n, x, ab.reshape(3 * nf, band.n_rows).T, B.T, active


@njit(cache=True)
def factorised_system(phi, x0, n_plus, n_minus, gamma, assembly):
    """:func:`banded_system` with its banded matrix LU-factorised in place
    (sperm.linalg.band_lu), one compiled call: (phi_s, t, n, x, lu, piv, info, B, mu_a nbar)."""
    phi_s, t, n, x, ab, B, active = banded_system(phi, x0, n_plus, n_minus, gamma, assembly)
    piv = np.empty(ab.shape[1], dtype=np.int32)
    info = band_lu(ab, assembly.band.kl, assembly.band.ku, piv)
    return phi_s, t, n, x, ab, piv, info, B, active


@njit(cache=True)
def border_matrix(g, t, n, phi_s, d1w):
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
def border_rows(p, t, n, x, x0, phi_s, R, assembly, border, Z):
    """The border rows C (3, 3 Nf) and the inverse Schur complement (D - C Z)^-1 (3, 3),
    docs/model.md sections 7.2, 7.3: for a free swimmer (``border`` a :class:`Border`,
    ``assembly`` the :class:`Assembly`) from the head's sums P_k (3, Nf + Q, 3)
    (sperm.hydro.coupling.HeadCoupling.border_sums) the weights g of
    sperm.hydro.coupling.border_weights written in the banded unknowns by
    :func:`border_matrix`, then sperm.linalg.schur_inverse with Z = A^-1 B; for the clamp
    (not ``border.free``: v_t0 = v_n0 = phidot_0 = 0) both zero."""
    if not border.free:
        return np.zeros((3, Z.shape[0])), np.zeros((3, 3))
    g = border_weights(p, t[0], n[0], x, x0, assembly.s_weight, border.node_weight,
                       border.panel_split, R)
    C = border_matrix(g, t, n, phi_s, assembly.d1w)
    return C, schur_inverse(border.resistance, C, Z)


@njit(cache=True)
def right_hand_side(u_d, t, n, phi_s, phi_e, active, assembly):
    """The right-hand side (3 Nf,) of docs/model.md section 7.1.

    Base rows u^d(0).t(0), u^d(0).n(0); at the interior points the force balances'
    xi_par (phi_s u_n - D1 u_t) and xi_perp (u_t phi_s + D1 u_n) (u_t = u^d.t,
    u_n = u^d.n: sperm.hydro.slender.balance_projections) and the moment balance's
    D2 phi_e + mu_a nbar - mu (phi_e - phi_e(0)) (``active`` = mu_a nbar).
    """
    coef = assembly.coefficients
    nf = phi_e.shape[0]
    proj = np.empty((3, nf))  # u_t, u_n, phi_e
    for i in range(nf):
        proj[0, i] = u_d[i, 0] * t[i, 0] + u_d[i, 1] * t[i, 1] + u_d[i, 2] * t[i, 2]
        proj[1, i] = u_d[i, 0] * n[i, 0] + u_d[i, 1] * n[i, 1] + u_d[i, 2] * n[i, 2]
        proj[2, i] = phi_e[i]
    d1 = apply_stencil(assembly.d1w, proj[:2])
    d2 = apply_stencil(assembly.d2w, proj[2:])[0]
    rhs = np.zeros(3 * nf)
    rhs[0] = proj[0, 0]
    rhs[1] = proj[1, 0]
    for i in range(1, nf - 1):
        rhs[3 * i] = coef.xi_par * (phi_s[i] * proj[1, i] - d1[0, i])
        rhs[3 * i + 1] = coef.xi_perp * (proj[0, i] * phi_s[i] + d1[1, i])
        rhs[3 * i + 2] = d2[i] + active[i] - coef.mu * (phi_e[i] - phi_e[0])
    return rhs


@njit(cache=True)
def unknowns(z, Z, C, schur, load, t, n, phi_s, d1w):
    """The border unknowns and the forces of a banded solution z = A^-1 rhs (docs §7.1).

    border and z - Z border by sperm.linalg.bordered with the border rows' right-hand
    side ``load`` (3,) (the head's q_k . u_ext of a flow incident from other bodies,
    sperm.swimmer.Swimmer.head_load; zero for one body) (C = 0, schur = 0: the clamp,
    border 0); T, N, phidot from the interleaved z with phidot_0 = border[2],
    f_f = (D1 T - N phi_s) t + (D1 N + T phi_s) n and the base velocity
    v(0) = v_t0 t(0) + v_n0 n(0). Returns (T, N, phidot, border, f_f, v(0)).
    """
    nf = phi_s.shape[0]
    border, z = bordered(z, Z, C, schur, load)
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
    """The coupled system factorised at one state (sperm.swimmer.Swimmer.system).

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
