"""Parsing of command-line values shared by the ``sperm`` sub-commands.

Bad input raises :class:`sperm.ParameterError` (a ValueError) whose message
names the option, so that the command prints one line and exits with status 2.
"""

from __future__ import annotations

import math
import os

from sperm.params import ParameterError

__all__ = ["MAX_LIST_LENGTH", "parse_float", "parse_list", "parse_origin"]

#: longest list that ``start:stop:step`` may expand to
MAX_LIST_LENGTH = 100_000


def parse_float(text: str, name: str) -> float:
    """One finite number; ParameterError naming ``name`` (e.g. "--mu") otherwise."""
    try:
        value = float(str(text).strip())
    except ValueError:
        raise ParameterError(f"{name}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ParameterError(f"{name}: {text!r} must be a finite number")
    return value


def parse_list(text: str, name: str) -> list[float]:
    """A list of numbers: ``a,b,c`` (or one number ``a``) or a range ``start:stop:step``.

    The range is start, start + step, ... up to stop, inclusive of stop when it
    lands on the grid (within 1e-9 of a step); step > 0 and stop >= start. Each
    value is start + i step rounded to 12 significant digits, so that
    ``0:1:0.1`` gives 0.3, not 0.30000000000000004. Raises ParameterError
    naming ``name`` (the option, e.g. "--Sp") on malformed input.
    """
    text = str(text).strip()
    if not text:
        raise ParameterError(f"{name}: empty list; give a,b,c or start:stop:step")
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise ParameterError(f"{name}: {text!r} is not of the form start:stop:step")
        start, stop, step = (parse_float(p, name) for p in parts)
        if step <= 0.0:
            raise ParameterError(f"{name}: step = {step:g} in {text!r} must be > 0")
        if stop < start:
            raise ParameterError(f"{name}: stop = {stop:g} is below start = {start:g} in {text!r}")
        count = math.floor((stop - start) / step + 1e-9) + 1
        if count > MAX_LIST_LENGTH:
            raise ParameterError(
                f"{name}: {text!r} gives {count} values, more than {MAX_LIST_LENGTH}"
            )
        return [float(f"{start + i * step:.12g}") for i in range(count)]
    items = text.split(",")
    if any(not item.strip() for item in items):
        raise ParameterError(f"{name}: {text!r} has an empty entry; give a,b,c")
    return [parse_float(item, name) for item in items]


def parse_origin(text: str, name: str = "--from") -> tuple[str, float | None]:
    """``FILE`` or ``FILE:TIME`` (a record of a run file to continue from) -> (path, time).

    The time is None (the last record) without ``:TIME``; a path that exists as
    given is taken whole even if it contains a colon. Raises ParameterError
    naming ``name`` for an empty value or a TIME that is not a finite number.
    """
    text = str(text).strip()
    if not text:
        raise ParameterError(f"{name}: empty; give FILE or FILE:TIME")
    if os.path.exists(text) or ":" not in text:
        return text, None
    path, time = text.rsplit(":", 1)
    if not path:
        raise ParameterError(f"{name}: {text!r} names no file; give FILE or FILE:TIME")
    return path, parse_float(time, f"{name} TIME")


def report(args, summary: dict, to_json, summary_text) -> int:
    """Print a run file's ``summary``: one JSON object (``to_json``) with --json, else the
    readable ``summary_text(args.run, summary)``; the command's exit status, 0."""
    print(to_json(summary) if args.json else summary_text(args.run, summary))
    return 0


def jsonable(value):
    """``value`` for json.dumps: non-finite floats as None (JSON null), through dicts and
    lists."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [jsonable(v) for v in value]
    return value
