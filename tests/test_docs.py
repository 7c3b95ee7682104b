"""What the docs say is true: the Examples sections of the main entry points run
(doctest, coarse grids, a few seconds each), and the modules of the base
(docs/architecture.md) are importable under their former names too."""

from __future__ import annotations

import doctest
import importlib

import pytest

#: the modules whose docstrings hold Examples (sperm.Params, sperm.simulate,
#: flowviz.velocity, flowviz.multipoles, flowviz.plane_grid)
EXAMPLES = ("sperm.params", "sperm.simulation", "flowviz.fields", "flowviz.moments",
            "flowviz.grids")


@pytest.mark.parametrize("name", EXAMPLES)
def test_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE,
                             verbose=False)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {name} failed"


@pytest.mark.parametrize("name", ["kernels", "periodic", "contract", "io", "checks", "lazy",
                                  "cliframe"])
def test_base_modules_keep_their_former_names(name):
    base = importlib.import_module(f"flowviz.base.{name}")
    assert importlib.import_module(f"flowviz.{name}") is base


def test_former_names_of_moved_functions():
    from flowviz.export import export_vtk
    from flowviz.fields import robust_limit
    from flowviz.grids import movie_grid, swimmer_geometry
    from flowviz.kernels import stokeslet_sum
    from flowviz.plot import robust_limit as plot_robust_limit
    from flowviz.plot import swimmer_geometry as plot_swimmer_geometry
    from flowviz.render import export_vtk as render_export_vtk
    from flowviz.render import movie_grid as render_movie_grid

    assert (render_export_vtk, render_movie_grid) == (export_vtk, movie_grid)
    assert (plot_robust_limit, plot_swimmer_geometry) == (robust_limit, swimmer_geometry)
    assert stokeslet_sum.__module__ == "flowviz.base.kernels"
