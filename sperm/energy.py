"""The discrete energy identity of the scheme: bending energy, its weights and a step's powers.

docs/model.md section 8b. The scheme imposes the moment balance at the interior
points and slaves phi's tip value to them by phi_s(1) = 0, so its bending energy
(:func:`bending_energy`) changes at exactly the rate that the weights of
:func:`energy_weight` give, dE/dt = P_a - P_N, to round-off; :func:`step_powers`
evaluates P_a and the power on the fluid P_d of one step as its balances hold them.
The beat-integrated budget of a run file is sperm.analysis.energy.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["bending_energy", "energy_weight", "step_powers"]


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


@njit(cache=True)
def step_powers(phi_dot, n_plus, n_minus, phi_new, n, f, mu_a, zeta, mu, w_energy, w):
    """(P_a, P_d) of a step (sperm.swimmer.Swimmer.step_powers, docs/model.md section 8b):
    P_a = sum w'_i mu_a f_m,i dDelta_i/dt (sperm.dynein.active_force on the new shape
    phi_new with the motor fractions n_pm; w' = w_energy, :func:`energy_weight`),
    P_d = sum w_i f_f,i . int_0^s dDelta/dt n ds' (the cumulative trapezoid; f (Nf, 3)
    the force density, n (Nf, 3) the normals, w the grid's quadrature weights)."""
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
