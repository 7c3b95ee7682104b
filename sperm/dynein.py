"""Dynein motor kinetics, the sliding force and the active moment (docs/model.md §5).

Dimensionless as in the paper ("Dimensionless governing equations"): the
sliding displacement Delta = phi - phi(0) (scaled by the axoneme diameter a),
the sliding force density f_m by rho f0 (paper Eq. (15)), the bound fractions
n_pm obey paper Eq. (16):

    dn_pm/dt = eta (1 - n_pm) - (1 - eta) n_pm exp[fbar (1 -/+ zeta dDelta/dt)] + D d2n_pm/ds2,

with no-flux ends dn_pm/ds = 0 at s = 0, 1. The quiescent state is
n_pm = ``Params.n0`` = eta / (eta + (1 - eta) e^fbar).

The moment balance (paper Eq. (14)) needs mu_a f_m, which is finite for
mu_a = 0 (a passive filament); :func:`active_force` returns it without dividing
by mu_a. Every array argument is a grid function along its last axis (Nf
points, sperm.flagellum); leading axes broadcast.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from sperm import flagellum
from sperm.params import ParameterError, Params

__all__ = [
    "active_force",
    "active_moment",
    "active_power",
    "bending_moment",
    "diffusion",
    "diffusion_operator",
    "motor_kinetics",
    "reaction",
    "reaction_and_slope",
    "reaction_derivatives",
    "sliding",
    "sliding_force",
    "sliding_rate",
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
