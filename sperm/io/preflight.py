"""Before a run: can its file be written where asked, and does the disk hold it?

``sperm run`` checks these before it starts a run (docs/model.md §12), so that a run of
hours does not fail at its first flush; :class:`RunOutputError` is the error of every
write of the run file that fails.
"""

from __future__ import annotations

import errno
import math
import os
import shutil
from pathlib import Path

from flowviz.runfile.contract import TIME_SERIES
from sperm.params import Params

__all__ = ["RunOutputError", "check_disk_space", "check_output_path", "estimate_size",
           "output_error"]


class RunOutputError(ValueError):
    """The run file cannot be written: unwritable path, full disk, or unsafe to replace."""


def output_error(path: Path, err: OSError, what: str) -> RunOutputError:
    """The RunOutputError of ``err`` raised while ``what`` (e.g. "flushing") the file ``path``."""
    if err.errno == errno.ENOSPC:
        return RunOutputError(f"disk full while {what} {path}: {err.strerror}")
    return RunOutputError(f"cannot write the run file {path} ({what}): {err}")


def estimate_size(params: Params, t_end: float, n_elements: int | None = None,
                  n_vertices: int | None = None) -> int:
    """Upper bound (bytes, uncompressed) of the run file of a run to ``t_end``.

    One record holds the TIME_SERIES variables of flowviz.runfile.contract (Nf grid
    points, ``n_elements`` head elements, default params.Nh).
    """
    if not (math.isfinite(t_end) and t_end >= 0):
        raise ValueError(f"t_end = {t_end!r} must be a finite number >= 0")
    sizes = {"s": params.Nf, "element": params.Nh if n_elements is None else n_elements,
             "xyz": 3}
    per_record = sum(8 * math.prod(sizes[d] for d in v.dims[1:]) for v in TIME_SERIES) + 8
    records = math.floor(t_end / (params.dt * params.save_every) + 1e-9) + 1
    vertices = sizes["element"] // 2 + 2 if n_vertices is None else n_vertices
    static = 8 * (2 * params.Nf + 7 * sizes["element"] + 3 * vertices)
    return records * per_record + static + 65536


def check_output_path(path: str | os.PathLike) -> Path:
    """Raise RunOutputError unless a run file can be created at ``path``."""
    path = Path(path)
    parent = path.parent
    if not parent.exists():
        raise RunOutputError(f"cannot write the run file {path}: "
                             f"directory {parent} does not exist")
    if not parent.is_dir():
        raise RunOutputError(f"cannot write the run file {path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RunOutputError(f"cannot write the run file {path}: "
                             f"directory {parent} is not writable")
    if path.is_dir():
        raise RunOutputError(f"cannot write the run file {path}: it is a directory")
    return path


def check_disk_space(path: str | os.PathLike, params: Params, t_end: float) -> int:
    """Raise RunOutputError unless the disk holding ``path`` has room for the run.

    The writer needs room for twice the file (the published file and its
    shadow, docs/model.md §12.2); the estimate is uncompressed (estimate_size).
    Returns the free space in bytes.
    """
    path = check_output_path(path)
    need = 2 * estimate_size(params, t_end)
    free = shutil.disk_usage(path.parent).free
    if free < need:
        raise RunOutputError(
            f"not enough disk space for {path}: the run to t_end = {t_end:g} needs about "
            f"{need / 1e6:.1f} MB (file and its shadow copy, uncompressed), {free / 1e6:.1f} MB "
            f"free; raise save_every or lower t_end"
        )
    return free

