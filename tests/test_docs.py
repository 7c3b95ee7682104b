"""What the docs say is true: the Examples sections of the main entry points run
(doctest, coarse grids, a few seconds each)."""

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
