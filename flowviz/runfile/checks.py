"""Argument checks shared by ``sperm`` and ``flowviz``: the one set of validators.

Bottom layer: imports nothing from either package (nor numpy), so every module
may use it. Each check returns the value in plain Python form (int, float or
the option itself) or raises ``error`` with a message that names the parameter
and its valid range. ``error`` is ValueError unless the caller raises a subclass
of its own (``sperm.ParameterError``, ``flowviz.runfile.contract.RunFileError``).

Python and numpy integers are integers; Python and numpy integers and floats
are numbers; booleans (Python or numpy) are neither, and only they pass
:func:`boolean`. Arrays are checked by their ``shape`` attribute only.
"""

from __future__ import annotations

import math
import numbers

__all__ = [
    "FRAMES",
    "PRECISIONS",
    "boolean",
    "choice",
    "frame",
    "integer",
    "interval",
    "is_integer",
    "is_number",
    "number",
    "positive",
    "precision",
    "semi_axes",
    "shape",
]

#: the floating-point precisions of the Stokeslet sums
PRECISIONS = ("double", "single")
#: the frames of a grid or of points: the lab frame, the swimmer's co-moving frame
FRAMES = ("lab", "body")

_INF = math.inf


def interval(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False) -> str:
    """The range as text, e.g. "(0, inf)" or "[8, 512]"; an infinite end is open."""
    left = "(" if lo_open or lo == -_INF else "["
    right = ")" if hi_open or hi == _INF else "]"
    return f"{left}{lo:g}, {hi:g}{right}"


def is_integer(value) -> bool:
    """A Python or numpy integer, not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def is_number(value) -> bool:
    """A Python or numpy integer or float, not a bool (finite or not)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def integer(name: str, value, lo: float = -_INF, hi: float = _INF, *,
            error: type[Exception] = ValueError) -> int:
    """``value`` as an int in [lo, hi]; ``error`` naming ``name`` and the range otherwise."""
    valid = interval(lo, hi)
    if not is_integer(value):
        raise error(f"{name} must be an integer in {valid}, got {value!r}")
    if not lo <= value <= hi:
        raise error(f"{name} = {value!r} is outside its valid range {valid}")
    return int(value)


def number(name: str, value, lo: float = -_INF, hi: float = _INF, *, lo_open: bool = False,
           hi_open: bool = False, error: type[Exception] = ValueError) -> float:
    """``value`` as a finite float in the range from lo to hi (each end closed unless
    ``lo_open`` / ``hi_open``); ``error`` naming ``name`` and the range otherwise."""
    valid = interval(lo, hi, lo_open, hi_open)
    if not is_number(value):
        raise error(f"{name} must be a number in {valid}, got {value!r}")
    if not math.isfinite(value):
        raise error(f"{name} must be finite, in {valid}, got {value!r}")
    below = value <= lo if lo_open else value < lo
    above = value >= hi if hi_open else value > hi
    if below or above:
        raise error(f"{name} = {value!r} is outside its valid range {valid}")
    return float(value)


def positive(name: str, value, *, error: type[Exception] = ValueError) -> float:
    """A finite number > 0 (:func:`number` on (0, inf))."""
    return number(name, value, 0.0, _INF, lo_open=True, error=error)


def boolean(name: str, value, *, error: type[Exception] = ValueError) -> bool:
    """``value`` as a bool if it is a Python or numpy bool (not 0 or 1, nor a string);
    ``error`` naming ``name`` otherwise."""
    kind = type(value)
    if not (isinstance(value, bool) or (kind.__module__ == "numpy"
                                        and kind.__name__ in ("bool", "bool_"))):
        raise error(f"{name} must be True or False, got {value!r}")
    return bool(value)


def shape(name: str, array, expected: tuple, *, error: type[Exception] = ValueError):
    """``array`` if its shape is ``expected``, a tuple whose entries are lengths (int)
    or names of free lengths (str, e.g. ``("n", 3)``: any number of rows of 3);
    ``error`` naming ``name``, the shape wanted and the shape given otherwise."""
    got = getattr(array, "shape", None)
    if got is None or len(got) != len(expected) or any(
        not isinstance(want, str) and length != want
        for length, want in zip(got, expected, strict=True)
    ):
        wanted = "(" + ", ".join(str(want) for want in expected) + ("," * (len(expected) == 1))
        raise error(f"{name} must have shape {wanted}), got "
                    f"{type(array).__name__ if got is None else tuple(got)}")
    return array


def semi_axes(name: str, value, *, prolate: bool = False,
              error: type[Exception] = ValueError) -> tuple[float, float, float]:
    """The semi-axes (a1, a2, a3) of an ellipsoid sum_i (x_i / a_i)^2 = 1 as floats: three
    finite numbers > 0; with ``prolate``, those of a prolate spheroid about its first
    axis, a1 >= a2 = a3 (a2 = a3 to 1e-12 relative, the head of docs/model.md §3.1).
    ``error`` naming ``name`` and the condition otherwise."""
    try:
        values = tuple(value)
    except TypeError:  # not a sequence
        values = ()
    if len(values) != 3 or not all(is_number(a) and math.isfinite(a) and a > 0
                                   for a in values):
        raise error(f"{name} = {value!r} must be three positive finite numbers (a1, a2, a3)")
    a1, a2, a3 = (float(a) for a in values)
    if prolate and (abs(a2 - a3) > 1e-12 * a2 or a1 < a2):
        raise error(f"{name} = {value!r} must describe a prolate spheroid a1 >= a2 = a3 > 0")
    return a1, a2, a3


def choice(name: str, value, options, *, error: type[Exception] = ValueError):
    """``value`` if it is one of ``options``; ``error`` naming ``name`` and them otherwise."""
    options = tuple(options)
    try:
        known = value in options
    except (TypeError, ValueError):  # e.g. an array: no single truth value
        known = False
    if not known:
        raise error(f"{name} = {value!r} is not one of {options}")
    return value


def precision(value, *, error: type[Exception] = ValueError) -> str:
    """``value`` if it is one of :data:`PRECISIONS`."""
    return choice("precision", value, PRECISIONS, error=error)


def frame(value, *, error: type[Exception] = ValueError) -> str:
    """``value`` if it is one of :data:`FRAMES`."""
    return choice("frame", value, FRAMES, error=error)
