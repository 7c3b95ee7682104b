"""Argument checks shared by ``sperm`` and ``flowviz``: the one set of validators.

Bottom layer: imports nothing from either package (nor numpy), so every module
may use it. Each check returns the value in plain Python form (int, float or
the option itself) or raises ``error`` with a message that names the parameter
and its valid range. ``error`` is ValueError unless the caller raises a subclass
of its own (``sperm.ParameterError``, ``flowviz.runfile.contract.RunFileError``).

Python and numpy integers are integers; Python and numpy integers and floats
are numbers; booleans (Python or numpy) are neither.
"""

from __future__ import annotations

import math
import numbers

__all__ = [
    "FRAMES",
    "PRECISIONS",
    "choice",
    "frame",
    "integer",
    "interval",
    "is_integer",
    "is_number",
    "number",
    "positive",
    "precision",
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
