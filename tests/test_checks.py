"""The argument validators shared by sperm and flowviz (flowviz.runfile.checks): each
accepts what its docstring says, and names the parameter and what it must be otherwise."""

from __future__ import annotations

import numpy as np
import pytest

from flowviz.runfile import checks
from sperm import ParameterError


def test_boolean_takes_python_and_numpy_bools_only():
    assert checks.boolean("parallel", True) is True
    assert checks.boolean("parallel", np.bool_(False)) is False
    for value in (1, 0, np.int64(1), 1.0, "True", None, np.array([True])):
        with pytest.raises(ValueError, match=r"^parallel must be True or False, got "):
            checks.boolean("parallel", value)
    with pytest.raises(ParameterError, match="curved"):
        checks.boolean("curved", 1, error=ParameterError)


def test_shape_names_the_shape_wanted_and_given():
    a = np.zeros((4, 3))
    assert checks.shape("x", a, ("n", 3)) is a
    assert checks.shape("x", a, (4, 3)) is a
    assert checks.shape("v", np.zeros(3), (3,)).shape == (3,)
    cases = [
        (np.zeros((4, 2)), ("n", 3), r"x must have shape \(n, 3\), got \(4, 2\)"),
        (np.zeros(3), (3, 3), r"x must have shape \(3, 3\), got \(3,\)"),
        (np.zeros(4), (3,), r"x must have shape \(3,\), got \(4,\)"),
        (np.zeros((2, 3, 3)), ("n", 3), r"x must have shape \(n, 3\), got \(2, 3, 3\)"),
        ([1.0, 2.0], (2,), r"x must have shape \(2,\), got list"),
    ]
    for array, expected, message in cases:
        with pytest.raises(ValueError, match=message):
            checks.shape("x", array, expected)


def test_semi_axes_of_an_ellipsoid_and_of_a_prolate_spheroid():
    assert checks.semi_axes("a", (0.1, 0.05, 0.02)) == (0.1, 0.05, 0.02)
    assert checks.semi_axes("a", np.array([2, 1, 1]), prolate=True) == (2.0, 1.0, 1.0)
    assert checks.semi_axes("a", (0.05, 0.05, 0.05), prolate=True) == (0.05, 0.05, 0.05)
    for value in (0.05, (0.1, 0.05), (0.1, 0.05, 0.05, 0.05), (0.1, float("nan"), 0.05),
                  (0.1, -0.05, -0.05), (0.1, 0.0, 0.0), ("0.1", "0.05", "0.05"),
                  (True, 1, 1)):
        with pytest.raises(ValueError, match=r"^head = .* must be three positive finite"):
            checks.semi_axes("head", value)
    for value in ((0.05, 0.1, 0.1), (0.1, 0.05, 0.04)):
        checks.semi_axes("head", value)  # an ellipsoid ...
        with pytest.raises(ValueError, match=r"^head = .* must describe a prolate spheroid"):
            checks.semi_axes("head", value, prolate=True)  # ... but not a prolate spheroid
