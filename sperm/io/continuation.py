"""Continuation: the state of one record of a run file, to start another run from it.

``state_at(path, time)`` reads the record as a :class:`RunState`, from which
``sperm.Simulation(params, initial=state)`` starts another run, with other parameters if
wanted (``sperm run --from FILE[:TIME]``); the new file records the start in its
``continued_from`` attributes (docs/dataset.md, docs/model.md §12.5).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flowviz.runfile.contract import RunFileError
from sperm.io.checkpoint import read_checkpoint
from sperm.io.provenance import param_changes
from sperm.io.reader import check_file_format, open_nc
from sperm.params import Params

__all__ = ["TIME_MATCH", "RunState", "state_at"]

#: a requested record time matches a record within this fraction of the record interval
TIME_MATCH = 1e-6


@dataclass(frozen=True)
class RunState:
    """The state of one record of a run file, to start another run from it.

    Made by :func:`state_at`; ``sperm.Simulation(params, initial=state)`` starts
    from it, at time ``time`` (docs/model.md §12.5).

    Attributes
    ----------
    path : the run file it was read from
    time : the record's time (units of tau0); the new run's clock starts there
    record : the record's index in the file
    params : the Params of that file (the origin's parameters)
    phi, n_plus, n_minus : (Nf,) the record's tangent angle and motor fractions
        (phi(0) is the head's orientation)
    x0 : (3,) the record's junction position x(s = 0)
    works : (2,) the accumulated active and dissipated work at the record (zeros
        for a file without ``active_work`` / ``dissipated_work``)
    checkpoint : the file's checkpoint (``read_checkpoint``) if the record is
        the last one, so that the new run takes over the stepper's history;
        None for any other record (the new run starts afresh from the state)
    """

    path: Path
    time: float
    record: int
    params: Params
    phi: np.ndarray
    n_plus: np.ndarray
    n_minus: np.ndarray
    x0: np.ndarray
    works: np.ndarray
    checkpoint: dict[str, Any] | None

    def attrs(self, params: Params, *, checkpoint_used: bool) -> dict[str, Any]:
        """The global attributes recording this start in the new run's file.

        ``continued_from`` (the origin's path), ``continued_from_time``,
        ``continued_from_record``, ``continued_with`` ("checkpoint": the
        stepper's history was taken over; "state": a fresh start from the
        record's state), ``continued_changes`` (comma-separated names of the
        Params fields that differ from the origin's, "" if none) and, for each
        of them that the origin sets, ``continued_from_<name>`` = the origin's value.
        """
        changes = param_changes(self.params, params)
        out: dict[str, Any] = {
            "continued_from": str(self.path),
            "continued_from_time": float(self.time),
            "continued_from_record": int(self.record),
            "continued_with": "checkpoint" if checkpoint_used else "state",
            "continued_changes": ",".join(changes),
        }
        for name in changes:
            value = getattr(self.params, name)
            if value is not None:
                out[f"continued_from_{name}"] = list(value) if isinstance(value, tuple) else value
        return out


def _record_index(path: Path, times: np.ndarray, time: float, interval: float) -> int:
    """Index of the record at ``time``; ValueError naming the nearest records otherwise."""
    if not math.isfinite(time):
        raise ValueError(f"the time of a record of {path} must be finite, got {time!r}")
    i = int(np.argmin(np.abs(times - time)))
    if abs(times[i] - time) <= TIME_MATCH * interval:
        return i
    j = int(np.searchsorted(times, time))
    near = [f"t = {times[k]:.12g} (record {k})" for k in (j - 1, j) if 0 <= k < times.size]
    span = f"its {times.size} records span t = {times[0]:.12g}..{times[-1]:.12g}"
    raise ValueError(f"{path} has no record at t = {time:.12g}: the nearest "
                     f"{'records are' if len(near) > 1 else 'record is'} {' and '.join(near)} "
                     f"({span})")


def state_at(path: str | os.PathLike, time: float | None = None) -> RunState:
    """The state of the record at ``time`` of the run file ``path`` (default: the last).

    Parameters
    ----------
    path : str or path-like
        A run file (docs/dataset.md).
    time : float or None, optional
        The time of one of its records (units of tau0), within 1e-6 record
        intervals; None for the last record.

    Returns
    -------
    RunState
        The record's phi, n_plus, n_minus (Nf,), x0 (3,), its works (2,), the file's
        Params and, for the last record, the file's checkpoint.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    RunFileError
        Not a run file, or no record flushed yet.
    ValueError
        Naming the nearest records if no record lies at ``time``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no run file {path}")
    # netCDF4 directly (one record is read): an xarray handle of the same file opened and
    # closed here while the caller holds another can crash netCDF-C (a segfault)
    with open_nc(path) as nc:
        check_file_format(nc, path)
        nc.set_auto_mask(False)
        missing = [n for n in ("phi", "n_plus", "n_minus", "x") if n not in nc.variables]
        if missing:
            raise RunFileError(f"{path} holds no record" if "phi" in missing else
                               f"{path} is not a complete run file: missing variable(s) "
                               f"{', '.join(missing)}")
        params = Params.from_attrs(nc.__dict__)
        times = np.asarray(nc["time"][:], dtype=np.float64)
        if times.size == 0:
            raise RunFileError(f"{path} holds no record")
        i = times.size - 1 if time is None else _record_index(
            path, times, float(time), params.dt * params.save_every)
        arrays = {name: np.array(nc[name][i, :], dtype=np.float64)
                  for name in ("phi", "n_plus", "n_minus")}
        x0 = np.array(nc["x"][i, 0, :], dtype=np.float64)
        works = np.zeros(2)
        if all(name in nc.variables for name in ("active_work", "dissipated_work")):
            works = np.array([float(nc["active_work"][i]), float(nc["dissipated_work"][i])])
            if not np.all(np.isfinite(works)):
                works = np.zeros(2)
    checkpoint = None
    if i == times.size - 1:
        try:
            _, checkpoint = read_checkpoint(path)
        except RunFileError:
            checkpoint = None  # a file written by another tool: the record's state only
    return RunState(path=path, time=float(times[i]), record=i, params=params, works=works,
                    x0=x0, checkpoint=checkpoint, **arrays)

