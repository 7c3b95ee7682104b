"""flowviz: flow fields of a swimmer from the tractions stored in its run file.

Stokeslet sums of the flagellum and head tractions on planar grids or arbitrary
points (numba, parallel), vorticity from the analytic Stokeslet gradient, beat
averages, far-field decay fits, force multipoles, plots and off-screen movies. It needs nothing
from a run but its netCDF file (see docs/dataset.md). Its floor, the Stokes numerics
(flowviz.stokes) and the run file (flowviz.runfile), is the floor that ``sperm``
stands on too (docs/architecture.md).

Names are imported lazily so that ``import flowviz`` does not import matplotlib,
pyvista or compile numba kernels.
"""

from __future__ import annotations

from flowviz.runfile.lazy import lazy_exports

__version__ = "0.1.0"

#: public name -> module that defines it
_LAZY = {
    "stokeslet_sum": "flowviz.stokes.sums",
    "stokeslet_gradient_sum": "flowviz.stokes.sums",
    "stokeslet_matrix": "flowviz.stokes.stokeslet",
    "stokeslet_tensor": "flowviz.stokes.stokeslet",
    "detect_period": "flowviz.runfile.periodic",
    "velocity": "flowviz.fields",
    "vorticity": "flowviz.fields",
    "plane_grid": "flowviz.grids",
    "time_average": "flowviz.average",
    "decay_fit": "flowviz.decay",
    "multipoles": "flowviz.moments",
    "plot_flow": "flowviz.plot",
    "render_movie": "flowviz.render",
    "export_vtk": "flowviz.export",
}

__all__ = list(_LAZY)


__getattr__, __dir__ = lazy_exports("flowviz", _LAZY, globals())
