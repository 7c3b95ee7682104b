"""Slender-body operators of the flagellum: local L, non-local K (docs/model.md §6).

Paper, Eq. (5) and after: in the scaled units of docs/model.md §1,
(Sp^4/xi_perp) v = L[f] + K[f] + H[f_h] with f the force per length exerted on
the fluid,

    L[f](s) = (1/xi_perp) n n.f + (1/xi_par) t t.f,
    K[f](s) = int_0^1 [ G(R) f(s') - (I + t t)(s) f(s) / |s - s'| ] ds',   R = x(s) - x(s'),

where G(R) = (I + Rhat Rhat)/|R| is the Stokeslet of flowviz.stokes.stokeslet (the one
implementation of the kernel, used here through serial_sum / stokeslet_matrix).

Discretisation of K (docs/model.md §6.2). With sigma = s' - s the integrand is
g(s') = sign(sigma) J(s) + O(sigma), smooth on each side of s' = s, with the jump

    J = (kappa/2) (t n + n t) f + (I + t t) f_s,     kappa = phi_s.

The trapezoidal rule on [0, s_i] and on [s_i, 1] separately (second order, as g
is smooth on each closed side) takes the one-sided limits at s' = s_i with
weight ds/2 each: they cancel at interior points, and leave +w_0 J_0 at s = 0
and -w_{Nf-1} J_{Nf-1} at s = 1. Hence

    K_i = sum_{j != i} w_j G(x_i - x_j) f_j - S_i (I + t_i t_i) f_i
          + delta_{i,0} w_0 J_0 - delta_{i,Nf-1} w_{Nf-1} J_{Nf-1},
    S_i = sum_{j != i} w_j / |s_i - s_j|,

with w = s_weight, f_s by the one-sided D1 of sperm.flagellum. Without the two
end terms the scheme is only first order at the ends.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numba import njit

from flowviz.runfile import checks
from flowviz.stokes.kernel_choice import double_exact
from flowviz.stokes.pair_sums import PAD
from flowviz.stokes.stokeslet import EXTENT_MAX, stokeslet_matrix
from flowviz.stokes.target_loops import pack_sources, serial_sum
from sperm import flagellum
from sperm.params import Params

_PAD = PAD["double"]  # the padding of the packed sources of the compiled sums

__all__ = [
    "balance_projections",
    "local_operator",
    "local_resistance",
    "nonlocal_core",
    "nonlocal_matrix",
    "nonlocal_operator",
]


def _check_field(name: str, a: np.ndarray, nf: int) -> np.ndarray:
    arr = np.ascontiguousarray(a, dtype=np.float64)
    checks.shape(name, arr, (nf, 3))
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def _check_phi(phi: np.ndarray) -> np.ndarray:
    phi = np.asarray(phi, dtype=np.float64)
    if phi.ndim != 1:
        raise ValueError(f"phi must be a 1-D array of Nf tangent angles, got shape {phi.shape}")
    flagellum.grid(phi.shape[0])  # validates Nf
    return phi


def _project(phi: np.ndarray, f: np.ndarray, c_normal: float, c_tangent: float) -> np.ndarray:
    """c_normal n n.f + c_tangent t t.f for f of shape (..., Nf, 3)."""
    t, n = flagellum.tangent(phi), flagellum.normal(phi)
    ft = np.sum(t * f, axis=-1, keepdims=True)
    fn = np.sum(n * f, axis=-1, keepdims=True)
    return c_normal * fn * n + c_tangent * ft * t


def local_operator(phi: np.ndarray, f: np.ndarray, params: Params) -> np.ndarray:
    """L[f] = (1/xi_perp) n n.f + (1/xi_par) t t.f (paper, after Eq. (5)).

    phi : (..., Nf) tangent angles; f : (..., Nf, 3) force per length on the fluid.
    The out-of-plane component of f (along e_z) is not resisted by this planar
    form and is dropped (n n + t t is the in-plane projector).
    """
    f = np.asarray(f, dtype=np.float64)
    return _project(phi, f, 1.0 / params.xi_perp, 1.0 / params.xi_par)


def local_resistance(phi: np.ndarray, v: np.ndarray, params: Params) -> np.ndarray:
    """L^-1[v] = xi_perp n n.v + xi_par t t.v: resistive-force theory (in-plane).

    The force per length of a filament moving with the (scaled) velocity v when
    non-local interactions are neglected.
    """
    v = np.asarray(v, dtype=np.float64)
    return _project(phi, v, params.xi_perp, params.xi_par)


@lru_cache(maxsize=32)
def _self_sum(nf: int) -> np.ndarray:
    """S_i = sum_{j != i} w_j / |s_i - s_j| on the uniform grid (docs/model.md §6.2)."""
    s = flagellum.grid(nf)
    w = flagellum.s_weight(nf)
    dist = np.abs(s[:, None] - s[None, :])
    np.fill_diagonal(dist, np.inf)
    out = (w[None, :] / dist).sum(axis=1)
    out.setflags(write=False)
    return out


@njit(cache=True, error_model="numpy")
def _end_derivative(d1w, g, i):
    """Row i of the D1 stencil (weights d1w, sperm.flagellum) applied to the 1-D g."""
    h = (d1w.shape[1] - 1) // 2
    out = 0.0
    for m in range(d1w.shape[1]):
        j = i + m - h
        if 0 <= j < g.shape[0]:
            out += d1w[i, m] * g[j]
    return out


@njit(cache=True, error_model="numpy")
def _self_and_end_terms(phi, f, self_sum, w, d1w, k):
    """k_i -= S_i (I + t_i t_i) f_i, k_0 += w_0 J_0, k_{Nf-1} -= w_{Nf-1} J_{Nf-1} (in place).

    J = (kappa/2)(t n + n t) f + (I + t t) f_s with kappa = phi_s and f_s by the
    one-sided D1 rows (docs/model.md §4.2, §6.2).
    """
    nf = phi.shape[0]
    for i in range(nf):
        c, s = np.cos(phi[i]), np.sin(phi[i])
        tf = c * f[i, 0] + s * f[i, 1]
        k[i, 0] -= self_sum[i] * (f[i, 0] + c * tf)
        k[i, 1] -= self_sum[i] * (f[i, 1] + s * tf)
        k[i, 2] -= self_sum[i] * f[i, 2]
    for i, sign in ((0, 1.0), (nf - 1, -1.0)):
        kappa = _end_derivative(d1w, phi, i)
        fs0 = _end_derivative(d1w, f[:, 0], i)
        fs1 = _end_derivative(d1w, f[:, 1], i)
        fs2 = _end_derivative(d1w, f[:, 2], i)
        c, s = np.cos(phi[i]), np.sin(phi[i])
        tf = c * f[i, 0] + s * f[i, 1]
        nf_ = -s * f[i, 0] + c * f[i, 1]
        tfs = c * fs0 + s * fs1
        scale = sign * w[i]
        k[i, 0] += scale * (0.5 * kappa * (c * nf_ - s * tf) + fs0 + c * tfs)
        k[i, 1] += scale * (0.5 * kappa * (s * nf_ + c * tf) + fs1 + s * tfs)
        k[i, 2] += scale * fs2


@njit(cache=True, error_model="numpy")
def nonlocal_core(x, phi, f, w, self_sum, d1w, exact):
    """K[f] (Nf, 3) of :func:`nonlocal_operator` in one compiled call, arguments checked by
    the caller: the Stokeslet sum of the point forces w_j f_j at the grid points by the
    serial kernel (flowviz.stokes.target_loops.serial_sum, ``exact`` its double kernel; it
    skips j = i), then :func:`_self_and_end_terms`."""
    nf = x.shape[0]
    wf = np.empty((nf, 3))
    for j in range(nf):
        for a in range(3):
            wf[j, a] = w[j] * f[j, a]
    k = np.empty((nf, 3))
    serial_sum(x, pack_sources(x, wf, _PAD), k, exact)
    _self_and_end_terms(phi, f, self_sum, w, d1w, k)
    return k


def nonlocal_args(nf: int) -> tuple:
    """(w, S, D1 weights) of the grid of Nf points: the constant arguments of
    :func:`nonlocal_core` after x, phi, f (cached per Nf)."""
    return flagellum.s_weight(nf), _self_sum(nf), flagellum.first_derivative(nf).weights


def nonlocal_operator(x: np.ndarray, phi: np.ndarray, f: np.ndarray) -> np.ndarray:
    """K[f] at the grid points, an (Nf, 3) array (paper, K after Eq. (5); §6.2).

    x : (Nf, 3) centreline positions (sperm.flagellum.shape), below 2^50 in magnitude;
    phi : (Nf,) tangent angles (t and kappa = phi_s); f : (Nf, 3) force per length on
    the fluid. The Stokeslet part is the serial kernel of
    flowviz.stokes.sums.stokeslet_sum (serial_sum), which skips the coincident pair
    j = i; one compiled call (:func:`nonlocal_core`).
    """
    phi = _check_phi(phi)
    nf = phi.shape[0]
    x = _check_field("x", x, nf)
    f = _check_field("f", f, nf)
    if np.abs(x).max() > EXTENT_MAX:
        raise ValueError(f"x must be below 2^50 in magnitude, got {np.abs(x).max():.3g}")
    return nonlocal_core(x, phi, f, *nonlocal_args(nf), double_exact())


def nonlocal_matrix(x: np.ndarray, phi: np.ndarray, planar: bool = False) -> np.ndarray:
    """The matrix of :func:`nonlocal_operator`: K[f].ravel() = M @ f.ravel().

    (3 Nf, 3 Nf) with f ordered (f_0x, f_0y, f_0z, f_1x, ...); with ``planar=True``
    the (2 Nf, 2 Nf) in-plane block (x, y components only; for a planar curve the
    z component decouples, K[f]_z depends on f_z alone).

    Block (i, j != i) is w_j G(x_i - x_j); block (i, i) is -S_i (I + t_i t_i); the
    rows of i = 0 and i = Nf - 1 carry the end jumps +/- w J (docs/model.md §6.2).
    Not symmetric in the s-weighted inner product because of those end rows
    (diag(w) M is symmetric once they are removed).
    """
    phi = _check_phi(phi)
    nf = phi.shape[0]
    x = _check_field("x", x, nf)
    w = flagellum.s_weight(nf)
    t = flagellum.tangent(phi)
    n = flagellum.normal(phi)
    m = stokeslet_matrix(x, x).reshape(nf, 3, nf, 3)
    m *= w[None, None, :, None]
    eye_tt = np.eye(3) + t[:, :, None] * t[:, None, :]
    idx = np.arange(nf)
    m[idx, :, idx, :] = -_self_sum(nf)[:, None, None] * eye_tt
    d1 = flagellum.first_derivative(nf).to_dense()
    kappa = flagellum.d_ds(phi)
    for i, sign in ((0, 1.0), (nf - 1, -1.0)):
        tn = t[i][:, None] * n[i][None, :]
        m[i, :, i, :] += sign * w[i] * 0.5 * kappa[i] * (tn + tn.T)
        m[i] += sign * w[i] * d1[i][None, :, None] * eye_tt[i][:, None, :]
    m = m.reshape(3 * nf, 3 * nf)
    if planar:
        keep = (3 * idx[:, None] + np.arange(2)[None, :]).ravel()
        m = m[np.ix_(keep, keep)]
    return m


def balance_projections(phi: np.ndarray, u: np.ndarray,
                        frame=None) -> tuple[np.ndarray, np.ndarray]:
    """The velocity terms of the force balances paper Eqs. (12), (13).

    u : (Nf, 3) (scaled) velocity field along the flagellum, e.g. u^d = K[f] + H[f_h].
    Returns (phi_s u_n - d u_t/ds, u_t phi_s + d u_n/ds) with u_t = u.t, u_n = u.n and
    the derivatives by D1 (sperm.flagellum); continuum values -t.u_s and n.u_s.
    frame : optional (t, n, phi_s) of phi (the coupled solve has them; computed if None).
    """
    phi = _check_phi(phi)
    nf = phi.shape[0]
    u = _check_field("u", u, nf)
    d1 = flagellum.first_derivative(nf)
    if frame is None:
        frame = (flagellum.tangent(phi), flagellum.normal(phi), d1(phi))
    t, n, phi_s = frame
    u_t = np.sum(t * u, axis=1)
    u_n = np.sum(n * u, axis=1)
    return phi_s * u_n - d1(u_t), u_t * phi_s + d1(u_n)
