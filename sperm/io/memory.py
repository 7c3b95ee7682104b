"""The Dataset of a run kept in memory: the run file's layout without a file.

``Simulation(params)`` without ``output`` keeps its records in memory; :func:`records_dataset`
gives them the coordinates, variables and global attributes of the contract
(flowviz.runfile.contract), so that every reader of a run file reads them alike.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from flowviz.runfile.contract import (
    BODY_DIM,
    STATIC,
    TIME_SERIES,
    coordinates,
    dims_of,
    run_attrs,
)
from flowviz.stokes.rules import CURVED_HEAD_RULE
from sperm.params import Params

__all__ = ["records_dataset"]


def records_dataset(params: Params, static: Mapping[str, np.ndarray],
                    records: Sequence[tuple[float, Mapping[str, np.ndarray]]],
                    extra_attrs: Mapping[str, Any]):
    """The xarray Dataset of a run's records, as its run file would hold them.

    Parameters
    ----------
    params : sperm.Params or sperm.group.GroupParams
        The run's parameters (the global attributes, Params.to_attrs); a GroupParams
        gives the layout of several bodies (a ``body`` axis, docs/dataset.md).
    static : mapping
        ``s`` and the STATIC variables of the contract (``Simulation.static()``).
    records : sequence of (time, record)
        The saved instants and, for each, every TIME_SERIES variable.
    extra_attrs : mapping
        Further global attributes (a continued run's ``continued_from`` ones).

    Returns
    -------
    xarray.Dataset
    """
    import xarray as xr

    times = np.array([t for t, _ in records], dtype=np.float64)
    bodies = hasattr(params, "n_bodies")
    data = {}
    for var in TIME_SERIES:
        values = np.array([rec[var.name] for _, rec in records], dtype=np.float64)
        values = values.reshape((len(records), *values.shape[1:]))
        data[var.name] = (dims_of(var, bodies), values, var.attrs)
    for var in STATIC:
        data[var.name] = (dims_of(var, bodies), static[var.name], var.attrs)
    attrs = dict(run_attrs(params.to_attrs(), head_rule=CURVED_HEAD_RULE,
                           title="sperm swimmer run (in memory)"), **extra_attrs)
    attrs = {k: (int(v) if isinstance(v, bool) else v) for k, v in attrs.items()}
    coords = coordinates(times, static["s"])
    if bodies:
        coords[BODY_DIM] = (BODY_DIM, np.arange(params.n_bodies, dtype=np.int32),
                            {"long_name": "index of the body"})
    return xr.Dataset(data, coords=coords, attrs=attrs)
