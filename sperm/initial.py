"""The start of a run: the seeded initial state y(0) (docs/model.md section 8.4) and
its self-consistent disturbance velocity u^d(0) (§8.3).

A straight flagellum along +e_x, slightly bent, with slightly perturbed motors; the
tip value of phi is projected so that the discrete phi_s(1) is zero (docs §7.1).
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np

from sperm.params import Params

if TYPE_CHECKING:
    from sperm.swimmer import Swimmer

__all__ = ["DISTURBANCE_MAXITER", "DISTURBANCE_TOL", "N_MODES", "initial_disturbance",
           "initial_state", "project_tip"]

#: initial-perturbation modes cos(k pi s), k = 1..N_MODES
N_MODES = 4
#: the disturbance iteration at t = 0 stops at this relative change
DISTURBANCE_TOL = 1e-12
DISTURBANCE_MAXITER = 500


def initial_state(params: Params, swimmer: Swimmer) -> np.ndarray:
    """The seeded initial state y(0) (docs/model.md section 8.4).

    Straight along +e_x with x(0) at the origin, slightly bent and with slightly
    perturbed motors: with a_k, b_k, c_k standard normal from
    numpy.random.default_rng(params.seed) and eps = params.perturbation,

        phi = eps sum_k a_k (1 - cos(k pi s)) / k,
        n_pm = n0 (1 + eps sum_k {b_k, c_k} cos(k pi s) / k),   k = 1..N_MODES,

    smooth, with phi(0) = 0, phi_s(1) = 0 and no-flux motors; phi at the tip
    is then set so that the discrete phi_s(1) (one-sided D1) is exactly zero.
    """
    rng = np.random.default_rng(params.seed)
    a, b, c = rng.standard_normal((3, N_MODES))
    s = swimmer.s
    k = np.arange(1, N_MODES + 1)
    modes = np.cos(np.pi * k[:, None] * s[None, :]) / k[:, None]
    eps = params.perturbation
    phi = eps * (a @ (1.0 / k[:, None] - modes))
    n0 = params.n0
    return swimmer.pack(
        project_tip(phi), n0 * (1.0 + eps * b @ modes), n0 * (1.0 + eps * c @ modes), np.zeros(3)
    )


def project_tip(phi: np.ndarray) -> np.ndarray:
    """phi with its tip value set so that D1 phi = 0 at s = 1 (M(1) = 0, docs §7.1)."""
    phi = np.array(phi, dtype=np.float64)
    phi[-1] = (4.0 * phi[-2] - phi[-3]) / 3.0
    return phi


def initial_disturbance(sw: Swimmer, y0: np.ndarray) -> np.ndarray:
    """Self-consistent u^d(0) = K[f_f] + H[f_h] of the initial state (docs §8.3).

    Fixed-point iteration of the lagged loop (gain below 1 in modulus), so that
    the first steps carry no O(1) error in u^d (which would cost an order). If it
    does not converge (a loop gain >= 1, which the lagged scheme could not step
    either), the start falls back to the paper's u^d(0) = 0 with a
    RuntimeWarning: the run starts, and the blow-up guard reports a diverging loop.
    """
    u = np.zeros((sw.nf, 3))
    if not sw.nonlocal_:
        return u
    phi, n_plus, n_minus, x0 = sw.unpack(y0)
    system = sw.system(phi, n_plus, n_minus, x0)
    for _ in range(DISTURBANCE_MAXITER):
        sol = sw.solve_system(system, u, system.phi)
        new = sw.disturbance(sol, sw.head_traction(sol))
        change = np.abs(new - u).max()
        u = new
        if change <= DISTURBANCE_TOL * max(np.abs(u).max(), 1e-300):
            return sw.lag_of(sol, u)
    warnings.warn(
        f"the disturbance velocity at t = 0 did not converge in {DISTURBANCE_MAXITER} "
        f"iterations (last change {change:.3g}) at Nf = {sw.params.Nf}, "
        f"Nh = {sw.params.Nh}; starting with u^d(0) = 0 (the paper's start)",
        RuntimeWarning,
        stacklevel=4,
    )
    return sw.lag_of(sol, np.zeros((sw.nf, 3)))
