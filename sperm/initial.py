"""The start of a run: the seeded initial state y(0) (docs/model.md section 8.4).

A straight flagellum along +e_x, slightly bent, with slightly perturbed motors; the
tip value of phi is projected so that the discrete phi_s(1) is zero (docs §7.1).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from sperm.params import Params

if TYPE_CHECKING:
    from sperm.swimmer import Swimmer

__all__ = ["N_MODES", "initial_state", "project_tip"]

#: initial-perturbation modes cos(k pi s), k = 1..N_MODES
N_MODES = 4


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
