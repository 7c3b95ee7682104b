"""The run file contract (docs/dataset.md): names, dimensions, meanings and units.

The one list of what a run file holds. ``sperm.io`` writes by it and
``flowviz`` checks files against it, so that a file written elsewhere that
follows it works, and one that does not gives an error naming what is missing.
Units are those of the paper's scaling (docs/model.md section 1): L the flagellum
length, tau0 the motor correlation time, B the bending rigidity.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "CONVENTIONS",
    "DIMENSIONS",
    "REQUIRED_ATTRS",
    "STATIC",
    "TIME_SERIES",
    "VARIABLES",
    "RunFileError",
    "Variable",
    "check_run",
]

CONVENTIONS = "CF-1.10"

#: dimension name -> meaning
DIMENSIONS = {
    "time": "saved instants (unlimited), in units of tau0",
    "s": "arc length of the flagellum grid points, 0 (head junction) to 1 (tip)",
    "element": "head boundary elements (triangles), one traction vector each",
    "vertex": "head mesh vertices",
    "corner": "the three vertices of a triangle",
    "xyz": "vector component",
}


@dataclass(frozen=True)
class Variable:
    """One variable of the contract."""

    name: str
    dims: tuple[str, ...]
    long_name: str
    units: str
    dtype: str = "f8"
    #: False for the extras a run file may hold (docs/dataset.md "add more if useful")
    required: bool = True


_V = Variable
#: variables with a time dimension, written once per saved step
TIME_SERIES = (
    _V("phi", ("time", "s"), "tangent angle of the centreline", "rad"),
    _V("n_plus", ("time", "s"), "bound motor fraction on filament +", "1"),
    _V("n_minus", ("time", "s"), "bound motor fraction on filament -", "1"),
    _V("tension", ("time", "s"), "tangential contact force T", "B L-2"),
    _V("normal_force", ("time", "s"), "normal contact force N", "B L-2"),
    _V("x", ("time", "s", "xyz"), "centreline position, lab frame", "L"),
    _V("f_flagellum", ("time", "s", "xyz"),
       "force per unit length exerted by the flagellum on the fluid", "B L-3"),
    _V("f_head", ("time", "element", "xyz"),
       "traction exerted by the head on the fluid, lab frame", "B L-4"),
    _V("head_center", ("time", "xyz"), "centre of the head spheroid, lab frame", "L"),
    _V("head_angle", ("time",), "angle of the head major axis with e_x", "rad"),
    _V("base_velocity", ("time", "xyz"), "velocity of the junction x(s=0)", "L tau0-1"),
    _V("base_angular_velocity", ("time",), "angular velocity dphi/dt at s = 0", "rad tau0-1"),
    _V("bending_energy", ("time",), "bending energy E = 1/2 int phi_s^2 ds", "B L-1"),
    _V("active_power", ("time",), "active power P_a = mu_a int f_m dDelta/dt ds", "B L-1 tau0-1"),
    _V("dissipation", ("time",), "viscous dissipation P_d (power exerted on the fluid)",
       "B L-1 tau0-1"),
    _V("active_work", ("time",), "active work int_0^t P_a dt, accumulated step by step",
       "B L-1", required=False),
    _V("dissipated_work", ("time",), "dissipated work int_0^t P_d dt, accumulated step by step",
       "B L-1", required=False),
    _V("mu_a", ("time",), "activity mu_a in force (Params.mu_a_at: a ramp of mu_a in time)", "1",
       required=False),
)

#: variables without a time dimension, written once when the file is created
STATIC = (
    _V("s_weight", ("s",), "quadrature weights in s for integrals over the flagellum", "L"),
    _V("head_vertices", ("vertex", "xyz"),
       "head mesh vertices, body frame (centre at origin, major axis e_x, junction at +x pole)",
       "L"),
    _V("head_triangles", ("element", "corner"), "vertex indices of the head triangles", "1",
       dtype="i4"),
    _V("head_area", ("element",), "areas of the head triangles", "L2"),
)

VARIABLES = {v.name: v for v in (*TIME_SERIES, *STATIC)}

#: global attributes every run file carries
REQUIRED_ATTRS = ("Sp", "mu_a", "xi_perp", "xi_par", "Nf", "Nh", "dt", "base", "head_rule")


class RunFileError(ValueError):
    """A file that is not a run file of the contract, or lacks part of it."""


def check_run(ds, *, need=None, source: str = "dataset") -> None:
    """Raise RunFileError naming every contract variable or attribute ``ds`` lacks.

    ``ds`` is an xarray Dataset (or anything with ``variables``/``coords`` and
    ``attrs``). ``need`` restricts the check to the given variable names
    (default: every required variable of the contract). A variable with the wrong dimensions is
    reported as well.
    """
    names = tuple(n for n, v in VARIABLES.items() if v.required) if need is None else tuple(need)
    have = set(getattr(ds, "variables", {}))
    missing = [n for n in names if n not in have]
    wrong = []
    for n in names:
        if n in have and tuple(ds[n].dims) != VARIABLES[n].dims:
            wrong.append(f"{n}{tuple(ds[n].dims)} (expected {VARIABLES[n].dims})")
    attrs = getattr(ds, "attrs", {})
    missing_attrs = [a for a in REQUIRED_ATTRS if a not in attrs] if need is None else []
    if missing or wrong or missing_attrs:
        parts = []
        if missing:
            parts.append("missing variable(s) " + ", ".join(missing))
        if wrong:
            parts.append("wrong dimensions " + ", ".join(wrong))
        if missing_attrs:
            parts.append("missing attribute(s) " + ", ".join(missing_attrs))
        raise RunFileError(f"{source} is not a complete run file: " + "; ".join(parts))
