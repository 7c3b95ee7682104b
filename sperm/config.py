"""The input of a run of several bodies: a TOML file with one ``[[body]]`` table per body.

``sperm run --config pair.toml`` (docs/model.md §16, docs/dataset.md "Several bodies")::

    t_on = 10.0            # the interactions switch on at t_on (default 0)
    contact = 1.0          # touching distance in units of epsilon_i + epsilon_j

    [params]               # Params fields of every body (over the CLI's options)
    Sp = 5.9049
    mu_a = 11000
    base = "clamped"
    Nf = 41

    [[body]]
    origin = [0.0, -0.2]   # base point at the start (x, y) or (x, y, 0)
    angle = 0.0            # angle of t(0) at the start (rad)

    [[body]]
    origin = [0.0, 0.2]
    mirror = true          # start from the mirror image of its state
    seed = 3               # any Params field: this body's own
    from = "alone.nc"      # start from a record of a run file (as --from) ...
    time = 12.5            # ... at this time (default: its last record)

A file without ``[[body]]`` tables is the one-body ``--config`` of Params.from_toml.
``kind`` ("free" or "clamped") is a synonym of ``base``. Unknown keys, no body, bodies
outside the plane or overlapping at the start are errors naming the key or the body.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

from sperm.group import KINDS, Body, GroupParams
from sperm.params import ParameterError, Params

__all__ = ["BODY_KEYS", "TOP_KEYS", "group_from_config", "is_group_config", "pair"]

#: the keys of a ``[[body]]`` table besides the Params fields
BODY_KEYS = ("kind", "origin", "angle", "mirror", "from", "time")
#: the keys of the file's top level
TOP_KEYS = ("t_on", "contact", "params", "body")


def _read(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"no config file {path}") from None
    except tomllib.TOMLDecodeError as err:
        raise ParameterError(f"{path} is not TOML: {err}") from None


def is_group_config(path: str | Path) -> bool:
    """Whether the TOML file ``path`` describes several bodies: a ``body``, ``t_on`` or
    ``contact`` key (one without bodies is then refused as N = 0)."""
    return bool({"body", "t_on", "contact"} & set(_read(Path(path))))


def _params(fields_: Mapping[str, Any], where: str) -> Params:
    try:
        return Params.from_dict(dict(fields_))
    except (ParameterError, TypeError, ValueError) as err:
        raise ParameterError(f"{where}: {err}") from None


def group_from_config(path: str | Path, defaults: Mapping[str, Any] | None = None
                      ) -> GroupParams:
    """The GroupParams of a TOML file (module docstring); ``defaults`` Params fields under
    the file's ``[params]`` (the CLI's options)."""
    path = Path(path)
    data = _read(path)
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise ParameterError(f"{path}: unknown key(s) {unknown}; the top level takes "
                             f"{list(TOP_KEYS)}")
    names = {f.name for f in fields(Params)}
    base = dict(defaults or {})
    given = data.get("params", {})
    bad = sorted(set(given) - names)
    if bad:
        raise ParameterError(f"{path} [params]: unknown key(s) {bad}; valid: Params fields "
                             f"{sorted(names)}")
    base.update(given)
    tables = data.get("body", [])
    if not isinstance(tables, list) or not tables:
        raise ParameterError(f"{path}: no [[body]] table (N = 0); give one per body")
    bodies = []
    for k, table in enumerate(tables):
        where = f"{path} body {k}"
        bad = sorted(set(table) - names - set(BODY_KEYS))
        if bad:
            raise ParameterError(f"{where}: unknown key(s) {bad}; valid: {list(BODY_KEYS)} and "
                                 f"the Params fields {sorted(names)}")
        own = {**base, **{key: v for key, v in table.items() if key in names}}
        if "kind" in table:
            if table["kind"] not in KINDS:
                raise ParameterError(f"{where}: kind = {table['kind']!r} must be one of {KINDS}")
            own["base"] = table["kind"]
        initial = None
        if "from" in table:
            from sperm.io import state_at

            initial = state_at(Path(table["from"]), table.get("time"))
            own = {**initial.params.to_dict(), **own}
        elif "time" in table:
            raise ParameterError(f"{where}: time is the record of 'from', which is missing")
        try:
            bodies.append(Body(_params(own, where), tuple(table.get("origin", (0.0, 0.0))),
                               table.get("angle", 0.0), table.get("mirror", False), initial))
        except ParameterError as err:
            raise ParameterError(f"{where}: {err}") from None
    return GroupParams(tuple(bodies), data.get("t_on", 0.0), data.get("contact", 1.0))


def pair(params: Params, d: float, *, mirror: bool = False, t_on: float = 0.0) -> GroupParams:
    """Two bodies of ``params`` side by side, bases at (0, -d/2) and (0, d/2), parallel;
    the second the mirror image of the first if ``mirror`` (an antiphase start)."""
    if not d > 0.0:
        raise ParameterError(f"--pair D = {d!r} must be > 0 (the spacing of the bases, units L)")
    return GroupParams((Body(params, (0.0, -d / 2, 0.0)),
                        Body(params, (0.0, d / 2, 0.0), mirror=mirror)), t_on)
