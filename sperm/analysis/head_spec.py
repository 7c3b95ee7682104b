"""The base end of the linearised swimmer: its condition and its head (docs/model.md §9.3).

A :class:`HeadSpec` names what holds the flagellum at s = 0 in the linear
stability problem of :mod:`sperm.analysis.linearised`: a clamp, a hinge, or
nothing but a prolate spheroidal head (the free base; article Appendix,
Eqs. (A7)-(A11)), with the form of the head's rotational friction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from flowviz.runfile import checks
from sperm.hydro.exact import prolate_spheroid_resistance
from sperm.params import ParameterError, Params

__all__ = [
    "BASES",
    "HEAD_FRICTION",
    "HEAD_RADIUS",
    "HEAD_SIZE_MAX",
    "HeadSpec",
    "head_friction_factors",
]

#: base conditions of the linearised problem
BASES = ("free", "clamped", "hinged")
#: the sphere radius of the package's former default head, in units of L (the
#: default head is now ``Params.head_semi_axes``; ``HeadSpec.sphere(HEAD_RADIUS)``
#: selects this sphere)
HEAD_RADIUS = 0.05
#: largest head semi-axis accepted, in units of L (large heads approach the clamped base)
HEAD_SIZE_MAX = 10.0
#: forms of the head's rotational friction factor D^Omega (:func:`head_friction_factors`)
HEAD_FRICTION = ("exact", "article")


def head_friction_factors(a1: float, a2: float, form: str = "exact") -> tuple[float, float]:
    """Friction factors (D^n, D^Omega) of a prolate spheroidal head, article Eqs. (A10), (A11).

    The spheroid of semi-axes (a1, a2, a2), a1 >= a2 > 0 and aspect ratio
    R_h = a1 / a2, translating normal to its axis feels the force 6 pi nu a1 D^n V
    and rotating about a minor axis the torque (about its centre)
    8 pi nu a1^3 D^Omega Omega: the factors are relative to the sphere of radius
    a1 (the semi-major axis r of Eqs. (A7), (A8)); both are 1 for the sphere.

    Parameters
    ----------
    a1, a2 : float
        Semi-major and semi-minor axes, a1 >= a2 > 0 (any common unit).
    form : {"exact", "article"}
        ``"exact"``: both factors from the exact resistances of
        :func:`sperm.hydro.exact.prolate_spheroid_resistance` (Y^A and Y^C of
        Kim & Karrila, Table 3.4); the same head as the package's boundary-integral
        simulations. ``"article"``: D^n from the same exact resistance (Eq. (A10)
        is exact) and D^Omega from the article's closed form (A11),
        (3 R_h^2 + 5 R_h + 2) / (10 R_h^3), which is not the exact rotational
        resistance (0.300 against 0.376 at R_h = 2).

    Returns
    -------
    (D_n, D_Omega) : tuple of float
    """
    if form not in HEAD_FRICTION:
        raise ParameterError(f"head_friction = {form!r} is not one of {HEAD_FRICTION}")
    exact = prolate_spheroid_resistance(a1, a2)
    d_n = exact.transverse_force / (6.0 * math.pi * a1)
    if form == "exact":
        d_omega = exact.transverse_torque / (8.0 * math.pi * a1**3)
    else:
        aspect = a1 / a2
        d_omega = (3.0 * aspect**2 + 5.0 * aspect + 2.0) / (10.0 * aspect**3)
    return d_n, d_omega


def _is_number(value) -> bool:
    return checks.is_number(value) and math.isfinite(value)


def _semi_axes(axes) -> tuple[float, float]:
    """(a1, a2) of a prolate spheroid given as (a1, a2[, a2]); (0, 0) is no head."""
    try:
        values = tuple(axes)
    except TypeError:
        values = ()
    if len(values) not in (2, 3) or not all(_is_number(v) for v in values):
        raise ParameterError(
            f"head_semi_axes = {axes!r} must be 2 or 3 finite numbers (a1, a2[, a2]) in units of L"
        )
    a1, a2 = float(values[0]), float(values[1])
    if len(values) == 3 and abs(float(values[2]) - a2) > 1e-12 * abs(a2):
        raise ParameterError(
            f"head_semi_axes = {axes!r} must describe a prolate spheroid (a1, a2, a3 = a2)"
        )
    if (a1, a2) != (0.0, 0.0) and not 0.0 < a2 <= a1 <= HEAD_SIZE_MAX:
        raise ParameterError(
            f"head_semi_axes = {axes!r} is outside its valid range "
            f"0 < a2 <= a1 <= {HEAD_SIZE_MAX:g} (units of L), or (0, 0) for no head"
        )
    return a1, a2


@dataclass(frozen=True)
class HeadSpec:
    """What holds the flagellum's base in the linear problem (docs/model.md §9.3).

    Parameters
    ----------
    base : {"free", "clamped", "hinged"}
        The base condition. Only the free base has a head: ``semi_axes`` and
        ``friction`` enter its force and torque balances, paper Eqs. (18), (19).
    semi_axes : sequence of 2 or 3 floats, or None
        The head, a prolate spheroid (a1, a2[, a2]) in units of L attached at its
        pole, its major axis along the flagellum, 0 < a2 <= a1 <= HEAD_SIZE_MAX;
        (0, 0) for no head (free-free ends). Stored as (a1, a2). None (default):
        the swimmer's own ``Params.head_semi_axes`` (:meth:`of`), so that the
        linear problem and the simulations describe the same swimmer.
    friction : {"exact", "article"}
        Form of the rotational friction factor (:func:`head_friction_factors`).

    ``HeadSpec.sphere(r)`` is the sphere of radius r (0: no head).
    """

    base: str = "free"
    semi_axes: tuple[float, float] | None = None
    friction: str = "exact"

    def __post_init__(self) -> None:
        checks.choice("base", self.base, BASES, error=ParameterError)
        checks.choice("head_friction", self.friction, HEAD_FRICTION, error=ParameterError)
        if self.semi_axes is not None:
            object.__setattr__(self, "semi_axes", _semi_axes(self.semi_axes))

    @classmethod
    def sphere(cls, radius: float, *, base: str = "free", friction: str = "exact") -> HeadSpec:
        """The spherical head of ``radius`` in units of L, in [0, 1] (0: no head)."""
        if not _is_number(radius) or not 0.0 <= radius <= 1.0:
            raise ParameterError(f"head_radius = {radius!r} is outside its valid range [0, 1]")
        return cls(base, (float(radius), float(radius)), friction)

    def of(self, params: Params) -> HeadSpec:
        """This spec with the swimmer's head (``params.head_semi_axes``) if it names none."""
        if self.semi_axes is not None:
            return self
        return replace(self, semi_axes=params.head_semi_axes)

    @property
    def has_neutral_mode(self) -> bool:
        """True if the base admits the rigid rotation phi = const (free, hinged)."""
        return self.base in ("free", "hinged")
