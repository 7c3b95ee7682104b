"""The checkpoint: everything that continues a run exactly from its last record.

The netCDF group CHECKPOINT_GROUP of the run file (xarray ignores groups) holds one
variable per array entry of ``Simulation.checkpoint()`` (the state and the stepper's
history, the lagged disturbance velocity, the step counter, the works) and the group
attribute ``layout`` (JSON): the record it belongs to, its time, the shape and dtype of
each array entry and the string entries (docs/model.md §12). Each flush overwrites it
in place (:func:`write_checkpoint` through netCDF4 on the first flushes,
:func:`write_checkpoint_h5` through h5py once the shapes are fixed); :func:`read_checkpoint`
reads it back as it was given.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from flowviz.runfile.contract import RunFileError
from sperm.io.hdf5 import set_text_attribute
from sperm.io.reader import check_file_format, open_nc
from sperm.params import Params

__all__ = ["CHECKPOINT_GROUP", "check_checkpoint", "checkpoint_layout", "checkpoint_variables",
           "read_checkpoint", "stored_params", "write_checkpoint", "write_checkpoint_h5"]

#: netCDF group holding the checkpoint of the last record (xarray ignores groups)
CHECKPOINT_GROUP = "checkpoint"


def check_checkpoint(checkpoint: Mapping[str, Any]) -> dict[str, Any]:
    """The checkpoint as stored: identifier keys, numeric or boolean arrays and strings;
    ValueError naming the first entry that is neither."""
    out: dict[str, Any] = {}
    for key, value in checkpoint.items():
        if not isinstance(key, str) or not key.isidentifier():
            raise ValueError(f"checkpoint key {key!r} must be an identifier")
        if isinstance(value, str):
            out[key] = value
            continue
        arr = np.array(value)
        if arr.dtype.kind not in "biuf":
            raise ValueError(f"checkpoint entry {key} has dtype {arr.dtype}: only numbers, "
                             f"booleans and strings are stored")
        out[key] = arr
    return out


def checkpoint_layout(checkpoint: dict[str, Any], record: int, time: float) -> str:
    """The group attribute ``layout`` (JSON): the record the checkpoint belongs to, its
    time, the shape and dtype of each array entry and the strings."""
    entries: dict[str, Any] = {}
    for key, value in checkpoint.items():
        entries[key] = {"str": value} if isinstance(value, str) else {
            "dtype": value.dtype.str, "shape": list(value.shape)}
    return json.dumps({"record": record, "time": time, "entries": entries})


def _stored(value: np.ndarray) -> np.ndarray:
    """A checkpoint array as stored (booleans as uint8)."""
    return value.astype(np.uint8) if value.dtype.kind == "b" else value


def write_checkpoint(nc, checkpoint: dict[str, Any], layout: str) -> None:
    """Write ``checkpoint`` into the group CHECKPOINT_GROUP (netCDF4).

    Each array is a variable whose dimensions are unlimited (so a later
    checkpoint may have another shape), chunked and uncompressed, so that it is
    overwritten in place; the group attribute ``layout`` (:func:`checkpoint_layout`)
    records the record it belongs to, the shape and dtype of each entry and the strings.
    """
    group = nc.groups.get(CHECKPOINT_GROUP) or nc.createGroup(CHECKPOINT_GROUP)
    for key, value in checkpoint.items():
        if isinstance(value, str):
            continue
        stored = _stored(value)
        if key in group.variables:
            var = group[key]
            if var.dtype != stored.dtype or var.ndim != stored.ndim:
                raise ValueError(f"checkpoint entry {key} changed dtype or rank during the run")
        else:
            dims = []
            for axis in range(stored.ndim):
                name = f"{key}_dim{axis}"
                group.createDimension(name, None)
                dims.append(name)
            chunks = [max(n, 1) for n in stored.shape] or None
            var = group.createVariable(key, stored.dtype, tuple(dims), chunksizes=chunks)
        if stored.ndim == 0:
            var.assignValue(stored)
        elif stored.size:
            var[tuple(slice(0, n) for n in stored.shape)] = stored
    group.setncattr("layout", layout)


def checkpoint_variables(h5, checkpoint: dict[str, Any]) -> dict[str, Any] | None:
    """The file's checkpoint variables (h5py) of the array entries, if each has its
    entry's dtype and shape, so that :func:`write_checkpoint_h5` can overwrite them in
    place; else None."""
    group = h5.get(CHECKPOINT_GROUP)
    if group is None:
        return None
    variables = {}
    for key, value in checkpoint.items():
        if isinstance(value, str):
            continue
        stored = _stored(value)
        var = group.get(key)
        if var is None or var.dtype != stored.dtype or var.shape != stored.shape:
            return None
        variables[key] = (var, stored)
    return variables


def write_checkpoint_h5(group, variables: dict[str, Any], layout: str) -> None:
    """:func:`write_checkpoint` through h5py, into the variables of
    :func:`checkpoint_variables`: the arrays in place, and ``layout`` as netCDF-C
    writes a text attribute (an HDF5 fixed-length, null-terminated ASCII string,
    which it reads back as NC_CHAR)."""
    for var, stored in variables.values():
        var[()] = stored
    set_text_attribute(group.id, "layout", layout)


def stored_params(attrs):
    """Params.from_attrs of a run file's attributes, or the GroupParams of several bodies."""
    if "n_bodies" in attrs:
        from sperm.group import GroupParams

        return GroupParams.from_attrs(attrs)
    return Params.from_attrs(attrs)


def read_checkpoint(path: str | os.PathLike) -> tuple[Params, dict[str, Any]]:
    """(Params, checkpoint) of the last record of a run file, to continue it exactly.

    Arrays come back with the dtype and shape they were given; 0-d entries as
    numpy scalars, strings as str.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no run file {path}")
    with open_nc(path) as nc:
        check_file_format(nc, path)
        params = stored_params(nc.__dict__)
        group = nc.groups.get(CHECKPOINT_GROUP)
        if group is None or "layout" not in group.ncattrs():
            raise RunFileError(f"{path} holds no checkpoint: no record has been flushed to it")
        layout = json.loads(group.getncattr("layout"))
        n_time = len(nc.dimensions["time"])
        if layout["record"] != n_time - 1:
            raise RunFileError(f"{path}: the checkpoint belongs to record {layout['record']}, "
                               f"the file holds {n_time} records")
        out: dict[str, Any] = {}
        for key, entry in layout["entries"].items():
            if "str" in entry:
                out[key] = entry["str"]
                continue
            var = group[key]
            var.set_auto_mask(False)
            shape = tuple(entry["shape"])
            raw = var.getValue() if not shape else var[tuple(slice(0, n) for n in shape)]
            value = np.array(raw).reshape(shape).astype(np.dtype(entry["dtype"]), copy=False)
            out[key] = value[()] if value.ndim == 0 else value
    return params, out

