"""The run file contract (docs/dataset.md): names, dimensions, meanings and units.

The one owner of the run file's layout: the coordinates, the variables with their
``long_name`` and ``units``, the global attributes and the format version.
``sperm.io`` writes the file by it and builds the in-memory
Dataset of a run without a file by it, and ``flowviz`` checks files against it,
so that a file written elsewhere that follows it works, and one that does not
gives an error naming what is missing. Quantities are those of the paper's scaling
(docs/model.md section 1): L the flagellum length, tau0 the motor correlation
time, B the bending rigidity. In CF terms (CF 3.1) every scaled quantity is a pure
number, ``units = "1"`` (an angle: "rad"), and :data:`SCALE_ATTR` states the product of
L, tau0 and B it is measured in (docs/dataset.md, "Units").
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "AXES",
    "BODY_DIM",
    "CONVENTIONS",
    "COORDINATES",
    "DIMENSIONS",
    "FORMAT_ATTR",
    "FORMAT_READ",
    "FORMAT_VERSION",
    "N_BODIES_ATTR",
    "PER_BODY_STATIC",
    "REQUIRED",
    "REQUIRED_ATTRS",
    "SCALES",
    "SCALE_ATTR",
    "STATIC",
    "TIME_ATTRS",
    "TIME_SERIES",
    "VARIABLES",
    "RunFileError",
    "Variable",
    "check_format",
    "check_run",
    "coordinates",
    "dims_of",
    "quantity",
    "rotation_z",
    "run_attrs",
    "write_labels",
]

#: the metadata conventions every file of the package follows (run files, sweep
#: summaries, hysteresis loops, flow fields)
CONVENTIONS = "CF-1.10"
#: version of the run file layout, written into every new file
FORMAT_VERSION = 3
#: the versions read (check_format): version 1 is version 2 without ``head_centroids``;
#: version 3 adds the files of several bodies (a ``body`` dimension, :func:`dims_of`),
#: its files of one body being those of version 2
FORMAT_READ = (1, 2, 3)
#: the dimension of the bodies of a run of several in one fluid (docs/dataset.md)
BODY_DIM = "body"
#: global attribute holding the number of bodies of a run of several (absent: one body)
N_BODIES_ATTR = "n_bodies"
#: the static variables that belong to each body (a ``body`` axis first in a run of several)
PER_BODY_STATIC = ("head_vertices", "head_area", "head_centroids")
#: global attribute holding FORMAT_VERSION
FORMAT_ATTR = "sperm_run_format"
#: the labels of the vector components (coordinate ``xyz``)
AXES = ("x", "y", "z")
#: the attribute stating the scale a quantity's number is measured in: a product of the
#: SCALES with integer exponents, "B L-2" for B / L^2 (UDUNITS syntax), its ``units``
#: being "1" (or "rad"); docs/dataset.md "Units"
SCALE_ATTR = "nondimensional_units"
#: the symbols of a SCALE_ATTR value -> their meaning (docs/model.md section 1)
SCALES = {
    "L": "length of the flagellum",
    "tau0": "motor correlation time 1/(eps0 + pi0)",
    "B": "bending rigidity of the flagellum",
}

#: dimension name -> meaning
DIMENSIONS = {
    "time": "saved instants (unlimited), in units of tau0",
    "s": "arc length of the flagellum grid points, 0 (head junction) to 1 (tip)",
    "element": "head boundary elements (triangles), one traction vector each",
    "vertex": "head mesh vertices",
    "corner": "the three vertices of a triangle",
    "xyz": "vector component",
    "xyz_strlen": "length of a label of ``xyz`` (1: its labels are characters)",
    BODY_DIM: "the bodies of a run of several in one fluid (absent in a run of one)",
}


_SCALE_FACTOR = re.compile(rf"({'|'.join(SCALES)})(\^?-?[1-9][0-9]*)?")


def quantity(long_name: str, scale: str | None = None, units: str = "1") -> dict[str, str]:
    """CF attributes of a quantity: ``long_name``, ``units`` and, for a scaled one, the
    scale it is measured in (:data:`SCALE_ATTR`).

    Parameters
    ----------
    long_name : str
        What it is.
    scale : str or None
        The product of :data:`SCALES` it is measured in, e.g. ``"B L-2"``; None for a
        pure number (a fraction, a count, one of the paper's dimensionless groups).
    units : str
        The CF units of the number: "1", or "rad" for an angle (then ``scale`` holds
        the rest, e.g. "tau0-1" for an angular velocity), or a physical unit ("Hz",
        "s") for a quantity that is not scaled.

    Returns
    -------
    dict
    """
    if scale is not None:
        unknown = [f for f in scale.split() if not _SCALE_FACTOR.fullmatch(f)]
        if unknown:
            raise ValueError(f"scale = {scale!r}: {unknown} not among the scales "
                             f"{tuple(SCALES)} (with an integer exponent)")
        return {"long_name": long_name, "units": units, SCALE_ATTR: scale}
    return {"long_name": long_name, "units": units}


def write_labels(nc, name: str, labels, long_name: str) -> None:
    """Write the string labels ``labels`` of the dimension ``name`` to the netCDF4 Dataset
    ``nc`` as the CF character array ``name(name, name_strlen)``.

    A coordinate variable of CF is numeric (CF 1.10 section 1.3); labels are a character
    array whose last dimension is their length (CF section 6.1), which xarray and
    netCDF4 read back as strings (``_Encoding``).
    """
    labels = [str(a) for a in labels]
    strlen = f"{name}_strlen"
    nc.createDimension(strlen, max(len(a) for a in labels))
    var = nc.createVariable(name, "S1", (name, strlen))
    var.setncatts({"long_name": long_name, "_Encoding": "utf-8"})
    var[:] = np.array(labels)


@dataclass(frozen=True)
class Variable:
    """One variable of the contract."""

    name: str
    dims: tuple[str, ...]
    long_name: str
    #: the product of SCALES the number is measured in (SCALE_ATTR); None: a pure number
    scale: str | None = None
    #: CF units of the number: "1", "rad" for an angle; None for the labels ``xyz``
    units: str | None = "1"
    dtype: str = "f8"
    #: False for the extras a run file may hold (docs/dataset.md "add more if useful")
    required: bool = True

    @property
    def attrs(self) -> dict[str, str]:
        """The variable's netCDF attributes: long_name, units and the scale
        (:func:`quantity`); long_name only for labels."""
        if self.units is None:
            return {"long_name": self.long_name}
        return quantity(self.long_name, self.scale, self.units)


_V = Variable
#: the coordinate variables, written once when the file is created (``time`` grows).
#: ``time`` is a dimensionless coordinate, not a CF time coordinate (docs/dataset.md "Units")
COORDINATES = (
    _V("time", ("time",), "time", "tau0"),
    _V("s", ("s",), "arc length along the flagellum", "L"),
    _V("xyz", ("xyz",), "vector component", units=None, dtype="S1"),
)
#: the attributes of ``time`` in every file of the package (run, flow field, multipoles)
TIME_ATTRS = COORDINATES[0].attrs
#: variables with a time dimension, written once per saved step
TIME_SERIES = (
    _V("phi", ("time", "s"), "tangent angle of the centreline", units="rad"),
    _V("n_plus", ("time", "s"), "bound motor fraction on filament +"),
    _V("n_minus", ("time", "s"), "bound motor fraction on filament -"),
    _V("tension", ("time", "s"), "tangential contact force T", "B L-2"),
    _V("normal_force", ("time", "s"), "normal contact force N", "B L-2"),
    _V("x", ("time", "s", "xyz"), "centreline position, lab frame", "L"),
    _V("f_flagellum", ("time", "s", "xyz"),
       "force per unit length exerted by the flagellum on the fluid", "B L-3"),
    _V("f_head", ("time", "element", "xyz"),
       "traction exerted by the head on the fluid, lab frame", "B L-4"),
    _V("head_center", ("time", "xyz"), "centre of the head spheroid, lab frame", "L"),
    _V("head_angle", ("time",), "angle of the head major axis with e_x", units="rad"),
    _V("base_velocity", ("time", "xyz"), "velocity of the junction x(s=0)", "L tau0-1"),
    _V("base_angular_velocity", ("time",), "angular velocity dphi/dt at s = 0", "tau0-1",
       units="rad"),
    _V("bending_energy", ("time",), "bending energy E = 1/2 int phi_s^2 ds", "B L-1"),
    _V("active_power", ("time",), "active power P_a = mu_a int f_m dDelta/dt ds",
       "B L-1 tau0-1"),
    _V("dissipation", ("time",), "viscous dissipation P_d (power exerted on the fluid)",
       "B L-1 tau0-1"),
    _V("active_work", ("time",), "active work int_0^t P_a dt, accumulated step by step",
       "B L-1", required=False),
    _V("dissipated_work", ("time",), "dissipated work int_0^t P_d dt, accumulated step by step",
       "B L-1", required=False),
    _V("mu_a", ("time",), "activity mu_a in force (Params.mu_a_at: a ramp of mu_a in time)",
       required=False),
)

#: variables without a time dimension, written once when the file is created
STATIC = (
    _V("s_weight", ("s",), "quadrature weights in s for integrals over the flagellum", "L"),
    _V("head_vertices", ("vertex", "xyz"),
       "head mesh vertices, body frame (centre at origin, major axis e_x, junction at +x pole)",
       "L"),
    _V("head_triangles", ("element", "corner"), "vertex indices of the head triangles",
       dtype="i4"),
    _V("head_area", ("element",), "areas of the head triangles", "L2"),
    _V("head_centroids", ("element", "xyz"),
       "centroids int_e y dS / a_e of the curved head elements, body frame (the torque arms)",
       "L", required=False),
)

VARIABLES = {v.name: v for v in (*TIME_SERIES, *STATIC)}
#: the variables every run file holds
REQUIRED = tuple(n for n, v in VARIABLES.items() if v.required)

#: global attributes every run file carries
REQUIRED_ATTRS = ("Sp", "mu_a", "xi_perp", "xi_par", "Nf", "Nh", "dt", "base", "head_rule")


def dims_of(v: Variable, bodies: bool) -> tuple[str, ...]:
    """The dimensions of the contract variable ``v`` in a run file: ``v.dims``, and in a run
    of several bodies (``bodies``) with ``body`` after ``time`` for a time series and
    first for a static variable of :data:`PER_BODY_STATIC`."""
    if not bodies:
        return v.dims
    if v.dims[:1] == ("time",):
        return ("time", BODY_DIM, *v.dims[1:])
    return (BODY_DIM, *v.dims) if v.name in PER_BODY_STATIC else v.dims


class RunFileError(ValueError):
    """A file that is not a run file of the contract, or lacks part of it."""


def rotation_z(angle: float) -> np.ndarray:
    """R(angle), the 3 x 3 rotation by ``angle`` about e_z: the head's body frame to the
    lab frame (lab vertex = head_center + R(head_angle) head_vertices, docs/dataset.md).

    Parameters
    ----------
    angle : float
        The angle, rad.

    Returns
    -------
    (3, 3) float array
    """
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def coordinates(time, s) -> dict[str, tuple]:
    """The coordinates of a run as xarray ``(dims, values, attrs)`` triples.

    Parameters
    ----------
    time : (T,) float array
        The saved instants, in units of tau0.
    s : (Nf,) float array
        The arc length of the flagellum's grid points.

    Returns
    -------
    dict
        ``{"time": ..., "s": ..., "xyz": ...}``, each ``(dims, values, attrs)`` with the
        attributes of :data:`COORDINATES` and the labels :data:`AXES` for ``xyz``.
    """
    values = {"time": time, "s": s, "xyz": np.array(AXES)}
    return {v.name: (v.dims, values[v.name], v.attrs) for v in COORDINATES}


def run_attrs(params: Mapping[str, Any], *, title: str, head_rule: str,
              **provenance: Any) -> dict[str, Any]:
    """The global attributes of a run: the conventions, the title, the provenance, the
    format version, the head's element rule and every parameter.

    Parameters
    ----------
    params : mapping
        The parameters as attributes (``sperm.Params.to_attrs()``).
    title : str
        The file's ``title``.
    head_rule : str
        The triangle rule of the head's elements (``flowviz.stokes.rules.HEAD_RULE``).
    **provenance
        ``history``, ``source``, versions, commit, date of creation: written after the
        title, in the order given.

    Returns
    -------
    dict
        The attributes, in the order they are written.
    """
    return {"Conventions": CONVENTIONS, "title": title, **provenance,
            FORMAT_ATTR: FORMAT_VERSION, "head_rule": head_rule, **params}


def check_format(attrs: Mapping[str, Any], source: str = "dataset") -> None:
    """Raise RunFileError unless the global attributes ``attrs`` name this layout's version.

    The one check of the version: a file without :data:`FORMAT_ATTR` is not a run file of
    ``sperm``, one of a version not in :data:`FORMAT_READ` is refused (the simulator reads
    its own layouts only; flowviz checks variables instead, see :func:`check_run`).
    """
    if FORMAT_ATTR not in attrs:
        raise RunFileError(f"{source} is not a sperm run file: "
                           f"global attribute {FORMAT_ATTR} missing")
    version = int(attrs[FORMAT_ATTR])
    if version not in FORMAT_READ:
        raise RunFileError(f"{source} has run file format {FORMAT_ATTR} = {version}; this sperm "
                           f"reads formats {', '.join(map(str, FORMAT_READ))}")


def check_run(ds, *, need=None, source: str = "dataset") -> None:
    """Raise RunFileError naming every contract variable or attribute ``ds`` lacks.

    ``ds`` is an xarray Dataset (or anything with ``variables``/``coords`` and
    ``attrs``). ``need`` restricts the check to the given variable names
    (default: every required variable of the contract). A variable with the wrong dimensions is
    reported as well.
    """
    names = REQUIRED if need is None else tuple(need)
    have = set(getattr(ds, "variables", {}))
    missing = [n for n in names if n not in have]
    wrong = []
    attrs = getattr(ds, "attrs", {})
    bodies = N_BODIES_ATTR in attrs
    for n in names:
        expected = dims_of(VARIABLES[n], bodies)
        if n in have and tuple(ds[n].dims) != expected:
            wrong.append(f"{n}{tuple(ds[n].dims)} (expected {expected})")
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
