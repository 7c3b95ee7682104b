"""The record of one body at one state: every per-step variable of the run file.

flowviz.runfile.contract.TIME_SERIES; docs/model.md section 8b for the energy budget.
"""

from __future__ import annotations

import numpy as np

from sperm import dynein, flagellum
from sperm.energy import bending_energy
from sperm.hydro.coupling import ez_cross

__all__ = ["record_state"]


def record_state(body, y: np.ndarray, u_d: np.ndarray, incident=None) -> dict[str, np.ndarray]:
    """Every per-step contract variable (flowviz.runfile.contract.TIME_SERIES) at state y.

    ``body`` a sperm.swimmer.Swimmer: its instantaneous solve (gamma = 0,
    Swimmer.instantaneous) at y with the disturbance u_d (or a lagged quantity), the
    border rows evaluated at y; forces, velocities and the energy budget (docs/model.md
    section 8b) all belong to it, with the activity mu_a in force (Swimmer.set_time).
    The dissipation is the power on the fluid of the flagellum and of the head's
    surface, int f_f . v ds + sum_e a_e f_h,e . v_h,e. ``incident``: the flow of other
    bodies at the head's collocation points (Swimmer.targets, lab frame; None for one
    body), in the head's no-slip and its force and torque balances (Swimmer.head_load);
    their flow at the flagellum is part of u_d.
    """
    y = np.ascontiguousarray(y, dtype=np.float64)
    phi, n_plus, n_minus, x0 = body.unpack(y)
    sol = body.instantaneous(y, u_d, body.head_load(phi[0], incident))
    R = sol.rotation
    f_head = body.head_traction(sol, incident=incident) @ R.T
    delta_dot = dynein.sliding_rate(sol.phi_dot)
    v = flagellum.velocity(phi, sol.phi_dot, sol.base_velocity)
    v_head = sol.base_velocity + sol.omega * ez_cross(body.arm @ R.T)
    dissipation = flagellum.integrate(np.einsum("ij,ij->i", sol.f_flagellum, v)) + float(
        body.head_area @ np.einsum("ij,ij->i", f_head, v_head)
    )
    active = dynein.active_force(n_plus, n_minus, dynein.sliding(phi), delta_dot,
                                 body.current_params)
    return {
        "phi": phi.copy(),
        "n_plus": n_plus.copy(),
        "n_minus": n_minus.copy(),
        "tension": sol.tension,
        "normal_force": sol.normal_force,
        "x": sol.x,
        "f_flagellum": sol.f_flagellum,
        "f_head": f_head,
        "head_center": body.head_center(phi, x0),
        "head_angle": np.float64(phi[0]),
        "base_velocity": sol.base_velocity,
        "base_angular_velocity": np.float64(sol.omega),
        "bending_energy": np.float64(bending_energy(phi)),
        "active_power": np.float64(body.energy_weight @ (active * delta_dot)),
        "dissipation": np.float64(dissipation),
        "mu_a": np.float64(body.mu_a),
    }
