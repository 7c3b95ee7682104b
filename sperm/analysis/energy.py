"""Energy budget over whole beats and the swimming efficiency (paper, section III C).

The run file holds the bending energy E, the active power P_a and the viscous
dissipation P_d of every saved step (docs/dataset.md); the budget of the paper,
paper Eq. (35), dE/dt + P_d = P_a, integrated over whole beats gives
W_d = int P_d dt = int P_a dt, and the efficiency paper Eq. (38) compares
W_d with the work W_ideal = C_f v_h^2 T of towing the head alone at the
swimming speed. Definitions and units: docs/model.md §10.8-10.9.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flowviz.runfile import checks

__all__ = [
    "EnergyBudget",
    "energy_budget",
    "head_axial_drag",
    "swimming_efficiency",
    "window_integral",
]


@dataclass(frozen=True)
class EnergyBudget:
    """Beat-integrated energy budget, paper Eq. (35) (docs/model.md §10.8).

    active_work, dissipated_work : float
        W_a = int P_a dt and W_d = int P_d dt per beat (run units B / L).
    energy_change : float
        E(t1) - E(t0) over the whole window (0 for an exactly periodic beat).
    residual : float
        (W_a - W_d) / W_a: the paper's statement W_d = W_a over a beat; NaN if W_a = 0.
    closure : float
        (W_a - W_d - Delta E) / W_a: the integrated budget itself, which holds for any
        window, periodic or not, up to the run's time-stepping error; NaN if W_a = 0.
    n_beats : int
        Beats in the window.
    """

    active_work: float
    dissipated_work: float
    energy_change: float
    residual: float
    closure: float
    n_beats: int


def window_integral(t, y, t0: float, t1: float) -> float:
    """int_{t0}^{t1} y dt by the trapezoidal rule, y linearly interpolated at t0 and t1."""
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if y.shape != t.shape or t.ndim != 1:
        raise ValueError(f"y must have the shape of t {t.shape}, got {y.shape}")
    if not (t[0] <= t0 <= t1 <= t[-1]):
        raise ValueError(f"window [{t0}, {t1}] must lie inside the samples [{t[0]}, {t[-1]}]")
    inside = (t > t0) & (t < t1)
    tt = np.concatenate(([t0], t[inside], [t1]))
    yy = np.concatenate(([np.interp(t0, t, y)], y[inside], [np.interp(t1, t, y)]))
    return float(np.sum(0.5 * (yy[1:] + yy[:-1]) * np.diff(tt)))


def energy_budget(t, bending_energy, active_power, dissipation, beat_edges,
                  active_work=None, dissipated_work=None) -> EnergyBudget:
    """W_a, W_d per beat and the residuals of paper Eq. (35) over the whole beats.

    Parameters
    ----------
    t : (n,) array of sample times
    bending_energy, active_power, dissipation : (n,) arrays, E, P_a, P_d (run units)
    beat_edges : (m + 1,) array, the edges of m >= 1 whole beats (Periodicity.beat_edges)
    active_work, dissipated_work : optional (n,) arrays, int_0^t P_a dt and int_0^t P_d dt
        accumulated over every time step by the run (docs/model.md §8b). Given both,
        the window's ends are moved to the nearest samples and W_a, W_d, Delta E are
        differences of samples: the budget is then free of the quadrature error of
        the saved samples, which cannot resolve the motors' fast switching (the
        powers change within 1e-5..1e-3 tau0 in the large beat). Otherwise the
        powers are integrated by :func:`window_integral` over the samples.
    """
    edges = np.asarray(beat_edges, dtype=np.float64)
    if edges.ndim != 1 or edges.size < 2:
        raise ValueError("beat_edges must hold the edges of at least one beat")
    t0, t1 = float(edges[0]), float(edges[-1])
    n_beats = edges.size - 1
    e = np.asarray(bending_energy, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    if (active_work is None) != (dissipated_work is None):
        raise ValueError("give both active_work and dissipated_work, or neither")
    if active_work is not None:
        i0, i1 = (int(np.argmin(np.abs(t - te))) for te in (t0, t1))
        if i1 <= i0:
            raise ValueError(f"the window [{t0}, {t1}] holds no two samples")
        w_a = float(active_work[i1] - active_work[i0])
        w_d = float(dissipated_work[i1] - dissipated_work[i0])
        d_e = float(e[i1] - e[i0])
    else:
        w_a = window_integral(t, active_power, t0, t1)
        w_d = window_integral(t, dissipation, t0, t1)
        d_e = float(np.interp(t1, t, e) - np.interp(t0, t, e))
    residual = (w_a - w_d) / w_a if w_a != 0 else math.nan
    closure = (w_a - w_d - d_e) / w_a if w_a != 0 else math.nan
    return EnergyBudget(
        active_work=w_a / n_beats,
        dissipated_work=w_d / n_beats,
        energy_change=d_e,
        residual=residual,
        closure=closure,
        n_beats=n_beats,
    )


def head_axial_drag(Sp: float, xi_perp: float, head_semi_axes) -> float:
    """C_f, the head's resistance to translation along its major axis, in run units.

    C_f = (Sp^4 / xi_perp) R_axial(a1, a2) / (8 pi), with R_axial the exact axial
    resistance of the prolate spheroid for unit viscosity (sperm.hydro.exact) and
    the semi-axes in units of L: in the run's scaling, docs/model.md §1 Eq. (1.1),
    a body moving at v feels the force (Sp^4 / xi_perp) (R / (8 pi)) v
    (docs/model.md §10.9).
    """
    from sperm.hydro.exact import prolate_spheroid_resistance

    axes = checks.semi_axes("head_semi_axes", np.ravel(head_semi_axes), prolate=True)
    for name, value in (("Sp", Sp), ("xi_perp", xi_perp)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} = {value!r} must be positive and finite")
    r_axial = prolate_spheroid_resistance(axes[0], axes[1]).axial_force
    return Sp**4 / xi_perp * r_axial / (8.0 * math.pi)


def swimming_efficiency(
    head_drag: float, speed: float, period: float, dissipated_work: float
) -> float:
    """eta_swim = C_f v_h^2 T / W_d, paper Eq. (38), W_d the work dissipated per beat.

    NaN if W_d <= 0 or any input is not finite (a run that does not swim).
    """
    values = (head_drag, speed, period, dissipated_work)
    if not all(math.isfinite(v) for v in values) or dissipated_work <= 0:
        return math.nan
    return head_drag * speed**2 * period / dissipated_work
