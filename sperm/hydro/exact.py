"""Exact Stokes resistances of a prolate spheroid (unit viscosity).

A prolate spheroid with semi-axes a1 (along its symmetry axis) >= a2 = a3 and
eccentricity e = sqrt(1 - (a2/a1)^2), translating with U or rotating with
Omega about its centre in fluid of unit viscosity, feels the force and torque
(Chwang & Wu 1975; Kim & Karrila, *Microhydrodynamics*, table 3.4; Happel &
Brenner)

    F_axial      = 6 pi a1 X^A U_axial,    X^A = (8/3) e^3 / (-2e + (1 + e^2) L),
    F_transverse = 6 pi a1 Y^A U_trans,    Y^A = (16/3) e^3 / (2e + (3e^2 - 1) L),
    T_axial      = 8 pi a1^3 X^C Omega_ax, X^C = (4/3) e^3 (1 - e^2) / (2e - (1 - e^2) L),
    T_transverse = 8 pi a1^3 Y^C Omega_tr, Y^C = (4/3) e^3 (2 - e^2) / (-2e + (1 + e^2) L),

with L = ln((1 + e)/(1 - e)) = 2 atanh(e). Each denominator vanishes like e^3
as e -> 0; it is evaluated from its Taylor series D = e^3 sum_k d_k e^(2k-2)
for small e, so the sphere limit (6 pi a, 8 pi a^3, all four functions -> 1) is
reached continuously and without cancellation. These are the trusted peers of
the boundary-element head (docs/model.md, section 3) and give the axial drag
C_f of the swimming efficiency.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from flowviz.runfile import checks

__all__ = ["SpheroidResistance", "prolate_spheroid_resistance"]

#: below this eccentricity the denominators are summed from their Taylor series
_SERIES_BELOW = 0.3
#: Taylor terms kept: the remainder is below e^(2 * _SERIES_TERMS) < 1e-30 for e < 0.3
_SERIES_TERMS = 32


class SpheroidResistance(NamedTuple):
    """Resistances of a prolate spheroid for unit viscosity, torque about its centre.

    axial_force, transverse_force : force per unit velocity along / across the axis
    axial_torque, transverse_torque : torque per unit angular velocity about / across it
    """

    axial_force: float
    transverse_force: float
    axial_torque: float
    transverse_torque: float

    def matrix(self) -> np.ndarray:
        """The 6x6 resistance (F, T) = R (U, Omega) in the body frame, axis along e_x."""
        return np.diag(
            [
                self.axial_force,
                self.transverse_force,
                self.transverse_force,
                self.axial_torque,
                self.transverse_torque,
                self.transverse_torque,
            ]
        )


def _denominators_over_e3(e: float) -> tuple[float, float, float]:
    """(-2e + (1+e^2) L, 2e + (3e^2-1) L, 2e - (1-e^2) L) divided by e^3.

    With L = 2 atanh(e) = 2 sum_k e^(2k+1)/(2k+1), the coefficients of e^(2k+1),
    k >= 1, are 2/(2k+1) + 2/(2k-1), 6/(2k-1) - 2/(2k+1) and 2/(2k-1) - 2/(2k+1);
    the k = 0 terms cancel exactly.
    """
    if e < _SERIES_BELOW:
        e2 = e * e
        d_xa = d_ya = d_xc = 0.0
        power = 1.0
        for k in range(1, _SERIES_TERMS + 1):
            p, m = 2.0 / (2 * k + 1), 2.0 / (2 * k - 1)
            d_xa += (p + m) * power
            d_ya += (3.0 * m - p) * power
            d_xc += (m - p) * power
            power *= e2
        return d_xa, d_ya, d_xc
    big_l = math.log((1.0 + e) / (1.0 - e))
    e3 = e**3
    return (
        (-2.0 * e + (1.0 + e * e) * big_l) / e3,
        (2.0 * e + (3.0 * e * e - 1.0) * big_l) / e3,
        (2.0 * e - (1.0 - e * e) * big_l) / e3,
    )


def prolate_spheroid_resistance(a1: float, a2: float) -> SpheroidResistance:
    """Exact translational and rotational resistances of a prolate spheroid.

    Parameters
    ----------
    a1 : float
        Semi-axis along the symmetry axis, a1 >= a2 > 0.
    a2 : float
        Equatorial semi-axis (a2 = a3), > 0. a1 = a2 is the sphere: 6 pi a, 8 pi a^3.

    Returns
    -------
    SpheroidResistance
        (axial_force, transverse_force, axial_torque, transverse_torque) for unit
        viscosity (formulas in the module docstring), torque about the centre.
        In the swimmer's scaling a body moving at v feels (Sp^4/xi_perp) R v / (8 pi)
        (docs/model.md, sections 1 and 3).
    """
    a1, a2 = checks.positive("a1", a1), checks.positive("a2", a2)
    if a2 > a1:
        raise ValueError(
            f"a2 = {a2!r} must not exceed a1 = {a1!r} (prolate spheroid, a1 >= a2 > 0)"
        )
    e = math.sqrt(max(0.0, 1.0 - (a2 / a1) ** 2))
    d_xa, d_ya, d_xc = _denominators_over_e3(e)
    x_a = (8.0 / 3.0) / d_xa
    y_a = (16.0 / 3.0) / d_ya
    x_c = (4.0 / 3.0) * (1.0 - e * e) / d_xc
    y_c = (4.0 / 3.0) * (2.0 - e * e) / d_xa
    return SpheroidResistance(
        axial_force=6.0 * math.pi * a1 * x_a,
        transverse_force=6.0 * math.pi * a1 * y_a,
        axial_torque=8.0 * math.pi * a1**3 * x_c,
        transverse_torque=8.0 * math.pi * a1**3 * y_c,
    )
