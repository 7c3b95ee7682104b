"""Reading a run file of sperm: the Dataset, its progress and its attributes.

Each reader checks the format version first (flowviz.runfile.contract.check_format), so
that a file of another layout is refused by name. :func:`open_run` is flowviz's reader
with every variable and attribute of the contract required; :func:`run_progress` and
:func:`read_attrs` read through netCDF4 alone, without an xarray handle.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from flowviz.runfile.contract import REQUIRED, REQUIRED_ATTRS, RunFileError, check_format

__all__ = ["check_file_format", "open_nc", "open_run", "read_attrs", "run_progress"]


def open_nc(path: Path):
    """The netCDF4.Dataset of ``path``, read only; RunFileError if it is no netCDF-4 file."""
    import netCDF4

    try:
        return netCDF4.Dataset(path, "r")
    except OSError as err:
        raise RunFileError(f"{path} is not a netCDF-4 run file ({err})") from err


def check_file_format(nc, path: Path) -> None:
    """RunFileError unless the open netCDF4 file ``nc`` names this layout's version."""
    check_format(nc.__dict__, str(path))


def open_run(path: str | os.PathLike):
    """Open a run file as an xarray.Dataset: flowviz.runfile.reader.open_run, every variable and
    attribute of the contract required, after the format-version check.

    Parameters
    ----------
    path : str or path-like
        A run file written by :class:`RunWriter`.

    Returns
    -------
    xarray.Dataset
        The run (docs/dataset.md), read lazily from the file; close it when done.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    RunFileError
        Naming what is wrong: not a netCDF file, not a sperm run, another format
        version, missing variables or attributes (no record flushed yet).
    """
    from flowviz.runfile.reader import open_run as open_flowviz_run

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no run file {path}")
    with open_nc(path) as nc:
        check_file_format(nc, path)
        empty = "phi" not in nc.variables
    try:
        return open_flowviz_run(path, need=REQUIRED, attrs=REQUIRED_ATTRS)
    except RunFileError as err:
        if empty:
            raise RunFileError(f"{err} (no record has been flushed to it yet)") from err
        raise



def run_progress(path: str | os.PathLike) -> tuple[int, float | None]:
    """(number of records, time of the last record or None) of a run file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no run file {path}")
    with open_nc(path) as nc:
        check_file_format(nc, path)
        n = len(nc.dimensions["time"])
        return n, (float(nc["time"][n - 1]) if n else None)



def read_attrs(path: str | os.PathLike) -> dict[str, Any]:
    """The global attributes of a run file (netCDF4 directly, no xarray handle)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no run file {path}")
    with open_nc(path) as nc:
        check_file_format(nc, path)
        return {key: nc.getncattr(key) for key in nc.ncattrs()}
