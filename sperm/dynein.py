"""Dynein motor kinetics, the sliding force and the active moment (docs/model.md §5).

Dimensionless as in the paper ("Dimensionless governing equations"): the
sliding displacement Delta = phi - phi(0) (scaled by the axoneme diameter a),
the sliding force density f_m by rho f0 (paper Eq. (15)), the bound fractions
n_pm obey paper Eq. (16):

    dn_pm/dt = eta (1 - n_pm) - (1 - eta) n_pm exp[fbar (1 -/+ zeta dDelta/dt)] + D d2n_pm/ds2,

with no-flux ends dn_pm/ds = 0 at s = 0, 1. The quiescent state is
n_pm = ``Params.n0`` = eta / (eta + (1 - eta) e^fbar). With ``Params.Lambda`` > 0 each
n_pm also carries an independent biochemical noise xi_pm(s, t) (Chakrabarti & Saintillan,
PRL 123, 208101 (2019), Eq. (6)), white in s and t: :func:`wiener_increment` is its
integral over one step and one grid cell, :func:`reflect` keeps the fractions in [0, 1]
(docs/model.md §5.4).

The moment balance (paper Eq. (14)) needs mu_a f_m, which is finite for
mu_a = 0 (a passive filament); :func:`active_force` returns it without dividing
by mu_a. Every array argument is a grid function along its last axis (Nf
points, sperm.flagellum); leading axes broadcast.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numba import njit

from sperm import flagellum
from sperm.params import ParameterError, Params

__all__ = [
    "Kinetics",
    "active_force",
    "active_moment",
    "active_power",
    "bending_moment",
    "diffusion",
    "diffusion_operator",
    "implicit_rates",
    "kinetics",
    "motor_kinetics",
    "reaction",
    "reaction_and_slope",
    "reaction_derivatives",
    "reflect",
    "sliding",
    "sliding_force",
    "sliding_rate",
    "wiener_increment",
]


def sliding(phi: np.ndarray) -> np.ndarray:
    """Sliding displacement Delta = phi - phi(0) (in units of a), paper before Eq. (15)."""
    phi = np.asarray(phi, dtype=np.float64)
    return phi - phi[..., :1]


def sliding_rate(phi_dot: np.ndarray) -> np.ndarray:
    """Sliding velocity dDelta/dt = dphi/dt - dphi/dt(0)."""
    return sliding(phi_dot)


def _sign(filament: int) -> float:
    if filament not in (1, -1):
        raise ValueError(f"filament = {filament!r} must be +1 (n_plus) or -1 (n_minus)")
    return float(filament)


def _detachment(filament: int, delta_dot: np.ndarray, params: Params) -> np.ndarray:
    """(1 - eta) exp[fbar (1 -/+ zeta dDelta/dt)]: the detachment rate per bound motor."""
    sign = _sign(filament)
    return (1.0 - params.eta) * np.exp(params.fbar * (1.0 - sign * params.zeta * delta_dot))


def reaction(n: np.ndarray, filament: int, delta_dot: np.ndarray, params: Params) -> np.ndarray:
    """Attachment minus detachment of paper Eq. (16) for one filament.

    R_pm(n, dDelta/dt) = eta (1 - n) - (1 - eta) n exp[fbar (1 -/+ zeta dDelta/dt)],
    ``filament`` = +1 for n_plus (upper sign), -1 for n_minus.
    """
    return reaction_and_slope(n, filament, delta_dot, params)[0]


def reaction_and_slope(
    n: np.ndarray, filament: int, delta_dot: np.ndarray, params: Params
) -> tuple[np.ndarray, np.ndarray]:
    """(R, dR/dn) of :func:`reaction` with one exponential: the linearly implicit motors.

    dR/dn = -eta - (1 - eta) e^{fbar (1 -/+ zeta Ddot)}.
    """
    detach = _detachment(filament, delta_dot, params)
    return params.eta * (1.0 - n) - detach * n, -params.eta - detach


def reaction_derivatives(
    n: np.ndarray, filament: int, delta_dot: np.ndarray, params: Params
) -> tuple[np.ndarray, np.ndarray]:
    """Exact partial derivatives (dR/dn, dR/d(dDelta/dt)) of :func:`reaction`.

    dR/dn = -eta - (1 - eta) e^{fbar (1 -/+ zeta Ddot)};
    dR/dDdot = +/- fbar zeta (1 - eta) n e^{fbar (1 -/+ zeta Ddot)}.
    At the quiescent state the first is -(eta + (1 - eta) e^fbar), the relaxation rate.
    """
    detach = _detachment(filament, delta_dot, params)
    return -params.eta - detach, _sign(filament) * params.fbar * params.zeta * detach * n


@lru_cache(maxsize=32)
def diffusion_operator(nf: int) -> flagellum.Stencil:
    """The no-flux Laplacian d^2/ds^2 with dn/ds = 0 at s = 0, 1 (docs/model.md §5.2).

    Interior (n_{i+1} - 2 n_i + n_{i-1}) / ds^2; at the ends the mirror ghost point
    n_{-1} = n_1 gives 2 (n_1 - n_0) / ds^2 (and likewise at s = 1). Conservative:
    sum_i s_weight_i (L n)_i = 0 exactly for every n; second order.
    """
    nf = len(flagellum.grid(nf))
    ds = 1.0 / (nf - 1)
    h = flagellum.HALF_WIDTH
    w = np.zeros((nf, 2 * h + 1))
    w[1:-1, h - 1 : h + 2] = (1.0, -2.0, 1.0)
    w[0, h : h + 2] = (-2.0, 2.0)
    w[-1, h - 1 : h + 1] = (2.0, -2.0)
    w /= ds * ds
    w.setflags(write=False)
    return flagellum.Stencil(w)


def diffusion(n: np.ndarray, D: float) -> np.ndarray:
    """D d^2 n / ds^2 with no-flux ends (:func:`diffusion_operator`), along the last axis."""
    n = np.asarray(n, dtype=np.float64)
    return D * diffusion_operator(n.shape[-1])(n)


def motor_kinetics(
    n_plus: np.ndarray, n_minus: np.ndarray, delta_dot: np.ndarray, params: Params
) -> tuple[np.ndarray, np.ndarray]:
    """(dn_plus/dt, dn_minus/dt) of paper Eq. (16), diffusion with no-flux ends included."""
    dn_plus = reaction(n_plus, 1, delta_dot, params)
    dn_minus = reaction(n_minus, -1, delta_dot, params)
    if params.D > 0.0:
        dn_plus = dn_plus + diffusion(n_plus, params.D)
        dn_minus = dn_minus + diffusion(n_minus, params.D)
    return dn_plus, dn_minus


def active_force(
    n_plus: np.ndarray,
    n_minus: np.ndarray,
    delta: np.ndarray,
    delta_dot: np.ndarray,
    params: Params,
) -> np.ndarray:
    """mu_a f_m = mu_a nbar - mu_a zeta ntilde dDelta/dt - mu Delta (paper Eq. (15) times mu_a).

    nbar = n_plus - n_minus, ntilde = n_plus + n_minus. This is the term of the
    moment balance phi_ss + mu_a f_m + N = 0 (paper Eq. (14)); defined for mu_a = 0.
    """
    mu_a = params.mu_a
    return mu_a * ((n_plus - n_minus) - params.zeta * (n_plus + n_minus) * delta_dot) - (
        params.mu * delta
    )


def sliding_force(
    n_plus: np.ndarray,
    n_minus: np.ndarray,
    delta: np.ndarray,
    delta_dot: np.ndarray,
    params: Params,
) -> np.ndarray:
    """f_m = nbar - zeta ntilde dDelta/dt - (mu/mu_a) Delta (paper Eq. (15)); needs mu_a > 0."""
    if params.mu_a <= 0.0:
        raise ParameterError(
            f"mu_a = {params.mu_a!r}: the sliding force f_m is defined for mu_a in (0, inf); "
            "use active_force (mu_a f_m) for a passive filament"
        )
    return active_force(n_plus, n_minus, delta, delta_dot, params) / params.mu_a


def active_moment(
    n_plus: np.ndarray,
    n_minus: np.ndarray,
    delta: np.ndarray,
    delta_dot: np.ndarray,
    params: Params,
) -> np.ndarray:
    """int_s^1 mu_a f_m ds' (cumulative trapezoid, sperm.flagellum.tail_integral).

    The active part of the contact moment M = phi_s - int_s^1 mu_a f_m ds'
    (paper, moment before Eq. (14), dimensionless).
    """
    return flagellum.tail_integral(active_force(n_plus, n_minus, delta, delta_dot, params))


def bending_moment(
    phi: np.ndarray,
    n_plus: np.ndarray,
    n_minus: np.ndarray,
    delta_dot: np.ndarray,
    params: Params,
) -> np.ndarray:
    """Contact moment M(s) = phi_s - int_s^1 mu_a f_m ds' (units B/L), M(1) = phi_s(1)."""
    delta = sliding(phi)
    return flagellum.d_ds(phi) - active_moment(n_plus, n_minus, delta, delta_dot, params)


def active_power(
    n_plus: np.ndarray,
    n_minus: np.ndarray,
    delta: np.ndarray,
    delta_dot: np.ndarray,
    params: Params,
) -> np.ndarray:
    """P_a = mu_a int_0^1 f_m dDelta/dt ds with the weights s_weight (paper, Eq. (35))."""
    power = active_force(n_plus, n_minus, delta, delta_dot, params) * delta_dot
    return flagellum.integrate(power)


def wiener_increment(rng: np.random.Generator, Lambda: float, s_weight: np.ndarray,
                     h: float) -> np.ndarray:
    """The noise of n_plus and n_minus over one step of size h, (2, Nf) (docs/model.md §5.4).

    xi_pm(s, t) of the PRL's Eq. (6), <xi(s, t) xi(s', t')> = 2 Lambda delta(s - s')
    delta(t - t'), independent for the two filaments, integrated over the step and
    averaged over the quadrature cell of node i (width w_i = ``s_weight[i]``):
    sqrt(2 Lambda h / w_i) N(0, 1), drawn from ``rng`` as one (2, Nf) block of standard
    normals (row 0 n_plus). Then sum_i w_i dW_i has the variance 2 Lambda h whatever the
    grid and the step.
    """
    w = np.asarray(s_weight, dtype=np.float64)
    return np.sqrt(2.0 * Lambda * h / w) * rng.standard_normal((2, w.shape[0]))


def reflect(n: np.ndarray) -> np.ndarray:
    """Bound fractions reflected into [0, 1]: -n below 0, 2 - n above 1 (docs/model.md
    §5.4), the discrete reflecting boundary of the noisy kinetics; a new array."""
    n = np.asarray(n, dtype=np.float64)
    return np.where(n < 0.0, -n, np.where(n > 1.0, 2.0 - n, n))


class Kinetics(NamedTuple):
    """The constants of the compiled motors (:func:`implicit_rates`): eta, fbar, zeta and
    D of paper Eq. (16), and the no-flux Laplacian's three bands (:func:`diffusion_operator`):
    row i of L n is sub[i-1] n_{i-1} + diag[i] n_i + sup[i] n_{i+1}."""

    eta: float
    fbar: float
    zeta: float
    D: float
    sub: np.ndarray
    diag: np.ndarray
    sup: np.ndarray


def kinetics(params: Params) -> Kinetics:
    """The :class:`Kinetics` of Params on its grid of Params.Nf points."""
    lap = diffusion_operator(params.Nf).weights
    hw = flagellum.HALF_WIDTH
    return Kinetics(float(params.eta), float(params.fbar), float(params.zeta), float(params.D),
                    lap[1:, hw - 1].copy(), lap[:, hw].copy(), lap[:-1, hw + 1].copy())


@njit(cache=True)
def implicit_rates(np_expl, nm_expl, delta_dot, h, kin):
    """dn_pm/dt (2, Nf) of the linearly implicit motors (docs/model.md section 5.2):

    (1 - h dR/dn - h D L) dn/dt = R(n_expl) + D L n_expl for n_plus (np_expl, row 0,
    upper signs) and n_minus (nm_expl, row 1),
    R = eta (1 - n) - (1 - eta) n e^{fbar (1 -/+ zeta Ddot)} and
    dR/dn = -eta - (1 - eta) e^{...} (:func:`reaction_and_slope`), L the no-flux
    Laplacian by its bands; ``kin`` the :class:`Kinetics`. The tridiagonal system is
    strictly diagonally dominant, so it is solved without pivoting (Thomas).
    """
    eta, fbar, zeta, D, sub, diag, sup = kin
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
