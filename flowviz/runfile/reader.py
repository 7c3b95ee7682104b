"""Run files as flowviz reads them: open, validate against the contract.

flowviz needs nothing from a run but its netCDF file (docs/dataset.md); this
module opens one (or takes an xarray Dataset already open) and checks it with
flowviz.runfile.contract.check_run, so that a file that is not a run, or lacks part of
what a flow needs, fails with an error naming what is missing.
"""

from __future__ import annotations

import os
from collections.abc import Iterable

import numpy as np
import xarray as xr

from flowviz.runfile.contract import RunFileError, check_run

__all__ = ["FLOW_ATTRS", "FLOW_VARIABLES", "PERIOD_VARIABLES", "open_run"]

#: contract variables the flow of an instant is computed from (docs/model.md §11)
FLOW_VARIABLES = (
    "x",
    "f_flagellum",
    "f_head",
    "head_center",
    "head_angle",
    "s_weight",
    "head_vertices",
    "head_triangles",
)
#: variables the beat window needs besides (period detection on phi)
PERIOD_VARIABLES = ("phi",)
#: global attributes of the flow: prefactor xi_perp / Sp^4 and the head's element rule
FLOW_ATTRS = ("Sp", "xi_perp", "head_rule")


def open_run(
    source: str | os.PathLike | xr.Dataset,
    need: Iterable[str] = FLOW_VARIABLES,
    attrs: Iterable[str] = FLOW_ATTRS,
) -> xr.Dataset:
    """Open a run file (or take an open Dataset) and check it holds ``need`` and ``attrs``.

    The one reader of run files: ``sperm.io.open_run`` is this one with every variable
    and attribute of the contract required, after the check of the format version.

    Parameters
    ----------
    source : str, path-like or xarray.Dataset
        A netCDF run file, or a Dataset following the contract.
    need : iterable of str, optional
        The contract variables required (default: those of a flow field).
    attrs : iterable of str, optional
        The global attributes required (default: Sp, xi_perp, head_rule).

    Returns
    -------
    xarray.Dataset
        ``source`` itself if it is a Dataset, else the file opened lazily (closed again
        if the check fails).

    Raises
    ------
    FileNotFoundError
        If the path does not exist.
    flowviz.runfile.contract.RunFileError (a ValueError)
        If the file is not netCDF, or lacks a variable or attribute, naming them.
    """
    if isinstance(source, xr.Dataset):
        ds, name = source, "dataset"
    else:
        path = os.fspath(source)
        if not os.path.exists(path):
            raise FileNotFoundError(f"no such run file: {path}")
        try:
            ds = xr.open_dataset(path)
        except (OSError, ValueError) as err:
            raise RunFileError(f"{path} is not a netCDF run file ({err})") from None
        name = path
    try:
        _check(ds, tuple(need), tuple(attrs), name)
    except RunFileError:
        if ds is not source:
            ds.close()
        raise
    return ds


def _check(ds: xr.Dataset, need: tuple[str, ...], attrs: tuple[str, ...], name: str) -> None:
    check_run(ds, need=need, source=name)
    missing = [a for a in attrs if a not in ds.attrs]
    if missing:
        raise RunFileError(
            f"{name} is not a complete run file: missing attribute(s) " + ", ".join(missing)
        )
    for a in ("Sp", "xi_perp"):
        if a not in attrs:
            continue
        value = np.asarray(ds.attrs[a], dtype=np.float64)  # one per body in a run of several
        if not np.all(value > 0):
            raise RunFileError(f"{name}: attribute {a} = {ds.attrs[a]!r} must be > 0")
