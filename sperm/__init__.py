"""sperm: the chemomechanical model of a swimming spermatozoon.

Implements Li, Chakrabarti, Castilla, Mahajan and Saintillan, "A chemomechanical
model of sperm locomotion reveals two modes of swimming": a sliding-control
active flagellum (geometrically nonlinear Euler-Bernoulli beam driven by dynein
kinetics), non-local slender-body hydrodynamics, and a rigid spheroidal head
solved by a boundary-element single layer, fully coupled. The derivation and
the discretised equations are in docs/model.md.

The public API is imported lazily, so that ``import sperm`` is cheap and the
numba kernels compile only when first used.
"""

from __future__ import annotations

from flowviz.runfile.lazy import lazy_exports
from flowviz.stokes.mesh import HEAD_MESH_SIZES
from sperm.params import ParameterError, Params

__version__ = "0.1.0"


class SpermWarning(UserWarning):
    """A warning of this package (errors in the test suite)."""


#: public name -> module that defines it
_LAZY = {
    "head_resistance": "sperm.hydro.head",
    "HeadModel": "sperm.hydro.head",
    "spheroid_mesh": "flowviz.stokes.mesh",
    "Simulation": "sperm.simulation",
    "simulate": "sperm.simulation",
    "SimulationError": "sperm.simulation",
    "open_run": "sperm.io",
    "analyze": "sperm.analysis",
    "stability": "sperm.analysis.stability",
    "sweep": "sperm.sweeps",
    "state_at": "sperm.io",
}

__all__ = ["HEAD_MESH_SIZES", "ParameterError", "Params", "SpermWarning", *_LAZY]


__getattr__, __dir__ = lazy_exports("sperm", _LAZY, globals())
