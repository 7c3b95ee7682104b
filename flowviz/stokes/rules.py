"""The names and settings of the head's quadrature rules, without numba.

The triangle rules' names and degrees, the head rule a run file records
(``head_rule``), and the near-field settings `NearRule` that
flowviz.stokes.single_layer.SingleLayer applies per (target, element) pair
(docs/model.md §3.3 and §3.5). Plain Python: ``sperm.params``, ``sperm.io`` and
``sperm.simulation`` read them without loading numba (``import sperm`` and
``sperm --help`` stay cheap); the rules themselves are flowviz.stokes.quadrature.
"""

from __future__ import annotations

from dataclasses import dataclass

from flowviz.runfile import checks

__all__ = [
    "CURVED_HEAD_RULE",
    "CURVED_SUFFIX",
    "HEAD_RULE",
    "MID_RULE",
    "NEAR_FACTOR",
    "N_ANGULAR",
    "N_RADIAL",
    "ON_SURFACE",
    "PANEL",
    "POLAR_FACTOR",
    "RULE_DEGREES",
    "NearRule",
    "head_rule_parts",
]

#: polynomial degree integrated exactly by each symmetric triangle rule
#: (flowviz.stokes.quadrature.triangle_rule)
RULE_DEGREES = {"centroid": 1, "strang3": 2, "dunavant6": 4, "radon7": 5, "dunavant16": 8}

#: the rule used on head elements (regular integrands)
HEAD_RULE = "radon7"
#: a head rule ending in CURVED_SUFFIX is used on elements curved onto the head's spheroid
#: (head_rule_parts); the swimmer's run files have head_rule = HEAD_RULE + CURVED_SUFFIX
CURVED_SUFFIX = "/spheroid"
#: the head rule of the swimmer's curved elements, written to run files as `head_rule`
CURVED_HEAD_RULE = HEAD_RULE + CURVED_SUFFIX

#: a target at D < NEAR_FACTOR h from an element's centroid (h its longest edge) gets
#: MID_RULE on that element, and the polar-sinh rule if D < POLAR_FACTOR h
NEAR_FACTOR = 2.5
POLAR_FACTOR = 1.2
MID_RULE = "dunavant16"

#: Gauss-Legendre nodes per panel of the polar-sinh rule (angular s, radial t)
N_ANGULAR = 6
N_RADIAL = 6
#: longest panel in the sinh variables s and t (the integrands have poles at +-i pi/2);
#: a constant of the compiled rule, not a setting
PANEL = 2.0

#: a target within ON_SURFACE * (shortest edge) of a regular quadrature point is on the
#: surface for SingleLayer.evaluate: its near elements' regular rules are left out of
#: the sum instead of subtracted (the subtraction would cancel catastrophically)
ON_SURFACE = 1e-6


@dataclass(frozen=True)
class NearRule:
    """The near-field settings of a single layer (docs/model.md §3.5).

    Per (target, element) pair, with D the target's distance from the element's
    centroid and h the element's longest edge: D >= near_factor h the regular rule;
    polar_factor h <= D < near_factor h the rule ``mid_rule``; D < polar_factor h the
    polar-sinh rule with ``n_angular`` x ``n_radial`` Gauss nodes per panel. A target
    within ``on_surface`` times the shortest edge of a regular quadrature point is on
    the surface. The defaults are the package's (the module constants above).
    """

    near_factor: float = NEAR_FACTOR
    polar_factor: float = POLAR_FACTOR
    mid_rule: str = MID_RULE
    n_angular: int = N_ANGULAR
    n_radial: int = N_RADIAL
    on_surface: float = ON_SURFACE

    def __post_init__(self) -> None:
        checks.positive("polar_factor", self.polar_factor)
        checks.number("near_factor", self.near_factor, self.polar_factor)
        checks.choice("mid_rule", self.mid_rule, sorted(RULE_DEGREES))
        checks.integer("n_angular", self.n_angular, 1)
        checks.integer("n_radial", self.n_radial, 1)
        checks.positive("on_surface", self.on_surface)


def head_rule_parts(name: str) -> tuple[str, bool]:
    """(triangle rule name, curved) of a head rule: "radon7" (flat elements) or
    "radon7" + CURVED_SUFFIX (elements curved onto the head's spheroid, the run
    file's head_rule; docs/model.md §3.3)."""
    if not isinstance(name, str):
        raise ValueError(f"rule must be a string, got {name!r}")
    curved = name.endswith(CURVED_SUFFIX)
    base = name[: -len(CURVED_SUFFIX)] if curved else name
    if base not in RULE_DEGREES:
        raise ValueError(f"rule = {base!r} is not a triangle rule; valid names: "
                         f"{sorted(RULE_DEGREES)}")
    return base, curved
