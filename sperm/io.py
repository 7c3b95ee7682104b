"""The run file: a netCDF-4 file written while the run goes, safe against kill -9.

The layout is the contract of docs/dataset.md (names, dimensions, long_name and
units from flowviz.runfile.contract); how it is written, and why, is docs/model.md §12.

Crash safety (docs/model.md §12.2). HDF5, under netCDF-4, is not safe against
a process killed while it writes: its metadata may be left half updated. So the
published file ``run.nc`` is never written in place. The writer keeps a second,
unpublished copy, the *shadow* ``.run.nc.shadow`` (same directory), one flush
behind. A flush appends the records of the previous and of the current flush to
the shadow, closes and fsyncs it, keeps a hard link to the published file, and
``os.replace``-s the shadow over ``run.nc`` (atomic); the old published file,
through the hard link, becomes the next shadow. At every instant ``run.nc`` is
a complete netCDF file holding every record of every finished flush (and the
checkpoint of its last record). A flush costs writing two batches of records,
whatever the size of the file, and compressing one: a whole chunk is compressed
once and its bytes written into both files (h5py's direct chunk write); nothing
is copied, except once when a run is
resumed, when a reader holds the old file open (HDF5's file lock tells), or on
a file system without hard links.

Continuation (docs/dataset.md, optional attributes): ``state_at(path, time)``
reads the state of one record of a run file as a :class:`RunState`, from which
``sperm.Simulation(params, initial=state)`` starts another run, with other
parameters if wanted.

Public API: RunWriter, open_run, read_checkpoint, read_attrs, run_progress, state_at,
RunState, param_changes, estimate_size, check_disk_space, check_output_path, FORMAT_VERSION,
RunOutputError.
"""

from __future__ import annotations

import contextlib
import datetime
import errno
import fcntl
import functools
import json
import math
import os
import shutil
import subprocess
import sys
import weakref
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from flowviz.runfile import checks
from flowviz.runfile.contract import (
    AXES,
    COORDINATES,
    REQUIRED,
    REQUIRED_ATTRS,
    STATIC,
    TIME_SERIES,
    VARIABLES,
    RunFileError,
    check_format,
    run_attrs,
    write_labels,
)
from flowviz.stokes.rules import CURVED_HEAD_RULE
from sperm.params import Params

__all__ = [
    "CHECKPOINT_GROUP",
    "RunOutputError",
    "RunState",
    "RunWriter",
    "check_disk_space",
    "check_output_path",
    "estimate_size",
    "history_line",
    "open_run",
    "param_changes",
    "read_attrs",
    "read_checkpoint",
    "run_progress",
    "state_at",
]

#: netCDF group holding the checkpoint of the last record (xarray ignores groups)
CHECKPOINT_GROUP = "checkpoint"
#: deflate level of the time series (1: nearly all of the gain of 9 at a fraction of the cost)
COMPLEVEL = 1
#: static variables the writer needs, in the order written
STATIC_NAMES = ("s", *(v.name for v in STATIC))
#: a requested record time matches a record within this fraction of the record interval
TIME_MATCH = 1e-6


class RunOutputError(ValueError):
    """The run file cannot be written: unwritable path, full disk, or unsafe to replace."""


# -- small helpers ---------------------------------------------------------
@functools.cache
def _git_commit() -> str:
    """The commit of the package's source tree, or "unknown"."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"],
            capture_output=True, text=True, timeout=5, check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() or "unknown"


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def _fsync_path(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _locked_by_reader(path: Path) -> bool:
    """True if another open file holds an HDF5 (flock) lock on ``path``."""
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


def _side_paths(path: Path) -> tuple[Path, Path, Path]:
    """(shadow, link, creating) file names next to ``path``."""
    return (
        path.with_name(f".{path.name}.shadow"),
        path.with_name(f".{path.name}.link"),
        path.with_name(f".{path.name}.creating"),
    )


def _remove_side_files(path: Path) -> None:
    for side in _side_paths(path):
        with contextlib.suppress(FileNotFoundError):
            side.unlink()


def _output_error(path: Path, err: OSError, what: str) -> RunOutputError:
    if err.errno == errno.ENOSPC:
        return RunOutputError(f"disk full while {what} {path}: {err.strerror}")
    return RunOutputError(f"cannot write the run file {path} ({what}): {err}")


def history_line(action: str) -> str:
    """A line of a file's CF ``history``: the time, ``action``, the package version and
    the command line of the process."""
    from sperm import __version__

    command = " ".join(os.path.basename(a) if i == 0 else a for i, a in enumerate(sys.argv))
    return f"{_now()}: {action} by sperm {__version__} ({command})"


def param_changes(old: Params, new: Params) -> list[str]:
    """Names of the Params fields whose values differ between ``old`` and ``new``."""
    return [f.name for f in fields(Params) if getattr(old, f.name) != getattr(new, f.name)]


# -- size estimate and disk space -------------------------------------------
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
    static = 8 * (2 * params.Nf + 4 * sizes["element"] + 3 * vertices)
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


# -- the writer ---------------------------------------------------------------
class RunWriter:
    """Write a run file record by record; crash-safe (docs/model.md §12).

    Parameters
    ----------
    path : path of the run file (netCDF-4), e.g. ``run.nc``.
    params : the run's Params, written as global attributes (Params.to_attrs).
    static : dict with the static variables ``s`` (Nf,), ``s_weight`` (Nf,),
        ``head_vertices`` (Nv, 3), ``head_triangles`` (Nh, 3) and ``head_area``
        (Nh,) (Nh may be 0 for a run without a head).
    overwrite : replace an existing file at ``path``; without it an existing
        file raises FileExistsError.
    resume : continue the existing run file at ``path`` (same params and static
        variables) after its last record, instead of creating one.
    chunk_records : records per chunk along ``time`` of a new file; default: the
        number of records of the first flush, so that a flush writes whole chunks
        (a chunk rewritten by later flushes would leave dead space in the file). A
        resumed file keeps its own (:attr:`chunk_records`).
    attrs : extra global attributes of a new file (numbers, strings or lists of
        numbers), e.g. the ``continued_from`` attributes of a continued run
        (:meth:`RunState.attrs`); not used on resume (the file has them).

    ``append(time, record, checkpoint)`` keeps one saved step in memory (record:
    every TIME_SERIES variable of flowviz.runfile.contract at that step; checkpoint: the
    arrays and scalars that continue the run exactly from it); ``flush()`` writes
    the kept records and the last checkpoint to disk atomically; ``close()``
    flushes and removes the shadow. Usable as a context manager.
    """

    def __init__(self, path: str | os.PathLike, params: Params, static: Mapping[str, Any],
                 overwrite: bool = False, *, resume: bool = False,
                 chunk_records: int | None = None,
                 attrs: Mapping[str, Any] | None = None) -> None:
        if not isinstance(params, Params):
            raise TypeError(f"params must be a sperm.Params, got {type(params).__name__}")
        if chunk_records is not None:
            chunk_records = checks.integer("chunk_records", chunk_records, 1)
        self.path = Path(path)
        self.params = params
        self._static = _check_static(static, params)
        self._sizes = {
            "s": params.Nf,
            "element": self._static["head_area"].shape[0],
            "vertex": self._static["head_vertices"].shape[0],
            "corner": 3,
            "xyz": 3,
        }
        self._shadow, self._link, self._creating = _side_paths(self.path)
        self._pending: list[tuple[float, dict[str, np.ndarray]]] = []
        self._behind: list[tuple[float, dict[str, np.ndarray]]] = []
        #: whole chunks of the last flush, compressed, for the shadow at the next one
        self._deflated: dict[int, dict[str, bytes]] = {}
        self._checkpoint: dict[str, Any] | None = None
        self._chunk = chunk_records
        self._extra_attrs = dict(attrs or {})
        self._closed = False
        self._new_attrs: dict[str, Any] = {}
        self._attr_flushes = 0
        self._linked = True
        check_output_path(self.path)
        # the flushes write through h5py and compress with isal: a missing one fails here,
        # before the run, not at its second flush
        import h5py  # noqa: F401
        import isal  # noqa: F401

        self._lock = self._acquire_lock()
        # a writer dropped without close() (an exception in a long-lived worker) must not
        # keep its lock for the life of the process
        self._unlock = weakref.finalize(self, os.close, self._lock)
        try:
            if resume:
                self._open_existing()
            else:
                self._create(overwrite)
        except BaseException:
            self._release_lock()
            raise

    def _acquire_lock(self) -> int:
        """flock on ``.run.nc.lock`` for the writer's life: one writer per run file
        (e.g. a sweep task resubmitted while its first worker still writes)."""
        lock = self.path.with_name(f".{self.path.name}.lock")
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:
            raise _output_error(self.path, err, "locking") from err
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise RunOutputError(f"{self.path} is being written by another writer "
                                 f"(it holds {lock})") from None
        return fd

    def _release_lock(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            self.path.with_name(f".{self.path.name}.lock").unlink()
        self._unlock()

    # -- creation / reopening

    def _create(self, overwrite: bool) -> None:
        import netCDF4

        if self.path.exists() and not overwrite:
            raise FileExistsError(f"{self.path} exists; pass overwrite=True (--overwrite) "
                                  f"to replace it")
        _remove_side_files(self.path)
        try:
            with netCDF4.Dataset(self._creating, "w", format="NETCDF4") as nc:
                self._write_header(nc)
            _fsync_path(self._creating)
            os.replace(self._creating, self.path)
            shutil.copyfile(self.path, self._shadow)
        except OSError as err:
            _remove_side_files(self.path)
            raise _output_error(self.path, err, "creating") from err
        self._published = 0
        self._in_shadow = 0
        self._last = None

    def _open_existing(self) -> None:
        if not self.path.exists():
            raise FileNotFoundError(f"cannot resume {self.path}: no such file")
        with _open_nc(self.path) as nc:
            _check_format(nc, self.path)
            stored = Params.from_attrs(nc.__dict__)
            if stored != self.params:
                raise ValueError(f"cannot resume {self.path} with other parameters: "
                                 f"{', '.join(param_changes(stored, self.params))} differ "
                                 f"from the file's")
            for name, value in self._static.items():
                if name not in nc.variables or not np.array_equal(nc[name][...], value):
                    raise ValueError(f"cannot resume {self.path}: static variable {name} "
                                     f"differs from the file's")
            self._published = len(nc.dimensions["time"])
            self._last = float(nc["time"][self._published - 1]) if self._published else None
            if "phi" in nc.variables:
                self._chunk = int(nc["phi"].chunking()[0])
            history = nc.getncattr("history") if "history" in nc.ncattrs() else ""
        self._new_attrs = {"history": f"{history}\n{history_line('resumed')}".strip()}
        _remove_side_files(self.path)
        try:
            shutil.copyfile(self.path, self._shadow)
        except OSError as err:
            raise _output_error(self.path, err, "copying") from err
        self._in_shadow = self._published

    def _write_header(self, nc) -> None:
        from sperm import __version__

        p = self.params
        nc.createDimension("time", None)
        for dim, size in self._sizes.items():
            # netCDF has no fixed dimension of length 0 (a run without a head): unlimited
            nc.createDimension(dim, size if size > 0 else None)
        nc.setncatts({
            **run_attrs(
                p.to_attrs(), head_rule=CURVED_HEAD_RULE,
                title=f"sperm swimmer run, Sp = {p.Sp:g}, mu_a = {p.mu_a:g}, base {p.base}",
                history=history_line("created"),
                source="sperm (chemomechanical sperm swimmer, Li et al.)",
                sperm_version=__version__, git_commit=_git_commit(), date_created=_now()),
            **self._extra_attrs,
        })
        for v in COORDINATES:  # time grows with the records
            if v.name == "xyz":
                write_labels(nc, v.name, AXES, v.long_name)
                continue
            var = nc.createVariable(v.name, v.dtype, v.dims)
            var.setncatts(v.attrs)
            if v.name == "s":
                var[:] = self._static["s"]
        for v in STATIC:
            var = nc.createVariable(v.name, v.dtype, v.dims)
            var.setncatts(v.attrs)
            value = self._static[v.name]
            if value.size:
                var[...] = value

    # -- appending
    def append(self, time: float, record: Mapping[str, Any], checkpoint: Mapping[str, Any]) -> None:
        """Keep one saved step (written at the next flush)."""
        if self._closed:
            raise ValueError(f"run file {self.path} is closed")
        time = float(time)
        last = self._pending[-1][0] if self._pending else self._last
        if not math.isfinite(time) or (last is not None and time <= last):
            raise ValueError(f"record time {time!r} must be finite and after the last "
                             f"record's time {last!r}")
        self._pending.append((time, _check_record(record, self._sizes)))
        self._checkpoint = _check_checkpoint(checkpoint)

    @property
    def chunk_records(self) -> int | None:
        """Records per chunk along ``time`` (None until the first flush sets it)."""
        return self._chunk

    @property
    def n_records(self) -> int:
        """Records appended so far (flushed or not), including those of earlier sessions."""
        return self._published + len(self._pending)

    def flush(self) -> None:
        """Write the kept records and the last checkpoint; atomic (docs/model.md §12.2)."""
        if self._closed or not self._pending:
            return
        if self._chunk is None:
            self._chunk = len(self._pending)
        try:
            self._prepare_shadow()
            # the shadow lacks the previous flush's records, unless it was just rebuilt
            batch = self._behind + self._pending if self._in_shadow < self._published \
                else list(self._pending)
            self._in_shadow = -1  # unknown until the write below completes
            start = self._published + len(self._pending) - len(batch)
            self._write_batch(batch, start)
            self._publish()
        except OSError as err:
            raise _output_error(
                self.path, err,
                f"flushing (the file holds {self._published} records; resume with sperm resume)",
            ) from err
        old_published = self._published
        self._published += len(self._pending)
        self._last = self._pending[-1][0]
        self._in_shadow = old_published if self._linked else self._published
        self._behind = self._pending if self._linked else []
        self._deflated = {k: chunks for k, chunks in self._deflated.items()
                          if k * self._chunk >= old_published} if self._linked else {}
        self._pending = []
        if self._attr_flushes < 2:
            self._attr_flushes += 1

    def _prepare_shadow(self) -> None:
        """Make the shadow a clean copy one flush behind (or equal to) the published file."""
        stale = self._in_shadow < 0 or not self._shadow.exists()
        if not stale and _locked_by_reader(self._shadow):
            stale = True  # a reader still holds the previously published file: leave it alone
        if stale:
            with contextlib.suppress(FileNotFoundError):
                self._shadow.unlink()
            shutil.copyfile(self.path, self._shadow)
            self._in_shadow = self._published

    def _write_batch(self, batch, start: int) -> None:
        """Write ``batch`` as records start, start + 1, ... of the shadow, with the checkpoint.

        The whole chunks of the batch are compressed once (:func:`_deflate_chunk`, kept
        for the next shadow) and written as they are stored (h5py's direct chunk
        write). Once the shadow has every variable and the checkpoint's shapes, the
        whole flush goes through h5py, which opens the file in 0.2 ms where netCDF-C
        takes about 10 ms on a run file (measured, §12.2), with a resumed file's new
        ``history`` (ASCII text; other text goes through netCDF4); before, netCDF4
        creates the variables, attributes and checkpoint (docs/model.md §12.2).
        """
        import h5py

        stop = start + len(batch)
        c = self._chunk
        whole = range(-(-start // c), stop // c)  # the chunks the batch fills
        ends = ((0, whole.start * c - start), (whole.stop * c - start, len(batch))) if whole \
            else ((0, len(batch)),)  # the parts of chunks at either end
        data = {v.name: np.stack([rec[v.name] for _, rec in batch]) for v in TIME_SERIES}
        data = {name: value for name, value in data.items() if value.size}
        for k in whole:
            if k not in self._deflated:
                a = k * c - start
                self._deflated[k] = {name: _deflate_chunk(value[a:a + c])
                                     for name, value in data.items()}
        times = np.array([t for t, _ in batch])
        layout = _checkpoint_layout(self._checkpoint, stop - 1, batch[-1][0])
        attrs = self._new_attrs if self._attr_flushes < 2 else {}
        with h5py.File(self._shadow, "r+") as h5:
            structured = set(data) <= set(h5.keys()) and all(
                isinstance(value, str) and value.isascii() for value in attrs.values())
            checkpoint = _checkpoint_variables(h5, self._checkpoint) if structured else None
            steady = checkpoint is not None
            if steady:
                for name, value in attrs.items():
                    _set_text_attribute(h5.id, name, value)
                datasets = {name: h5[name] for name in data}
                _put(h5["time"], times, start)
                for name, value in data.items():
                    for a, b in ends:
                        _put(datasets[name], value[a:b], start + a)
                _write_checkpoint_h5(h5[CHECKPOINT_GROUP], checkpoint, layout)
                self._put_chunks(datasets, whole, stop)
        if not steady:
            self._write_nc(times, data, start, ends, layout)
            if whole:
                with h5py.File(self._shadow, "r+") as h5:
                    self._put_chunks({name: h5[name] for name in data}, whole, stop)

    def _put_chunks(self, datasets, whole: range, stop: int) -> None:
        """The compressed whole chunks ``whole`` into their h5py datasets (extended to
        ``stop`` records), as HDF5 stores them (write_direct_chunk)."""
        c = self._chunk
        for name, dataset in datasets.items():
            _extend(dataset, stop)
            rest = (0,) * (dataset.ndim - 1)
            for k in whole:
                dataset.id.write_direct_chunk((k * c, *rest), self._deflated[k][name])

    def _write_nc(self, times, data, start: int, ends, layout: str) -> None:
        """The netCDF4 part of a flush: the attributes, the variables (created on the
        first flush), the times, the ends of the batch and the checkpoint."""
        import netCDF4

        with netCDF4.Dataset(self._shadow, "a") as nc:
            if self._attr_flushes < 2 and self._new_attrs:
                nc.setncatts(self._new_attrs)
            for v in TIME_SERIES:
                if v.name not in nc.variables:
                    chunks = (self._chunk, *(max(self._sizes[d], 1) for d in v.dims[1:]))
                    var = nc.createVariable(v.name, v.dtype, v.dims, zlib=True, shuffle=True,
                                            complevel=COMPLEVEL, chunksizes=chunks)
                    var.setncatts(v.attrs)
            nc["time"][start:start + len(times)] = times
            for name, value in data.items():
                for a, b in ends:
                    if a < b:
                        nc[name][start + a:start + b] = value[a:b]
            _write_checkpoint(nc, self._checkpoint, layout)

    def _publish(self) -> None:
        _fsync_path(self._shadow)
        with contextlib.suppress(FileNotFoundError):
            self._link.unlink()
        try:
            os.link(self.path, self._link)
            self._linked = True
        except OSError as err:
            if err.errno == errno.ENOSPC:
                raise
            self._linked = False  # no hard links here: the next shadow is a copy
        os.replace(self._shadow, self.path)
        if self._linked:
            os.replace(self._link, self._shadow)
        else:
            shutil.copyfile(self.path, self._shadow)
        dir_fd = os.open(self.path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)

    def close(self) -> None:
        """Flush what is kept and remove the shadow; the run file stays (idempotent)."""
        if self._closed:
            return
        try:
            self.flush()
        finally:
            self._closed = True
            for side in (self._shadow, self._link):
                with contextlib.suppress(FileNotFoundError):
                    side.unlink()
            self._release_lock()

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _deflate_chunk(data: np.ndarray) -> bytes:
    """One whole chunk of a time series as HDF5 stores it under shuffle and zlib (the
    filters netCDF4's zlib=True, shuffle=True set): the shuffle filter's byte planes
    (byte j of every element, j = 0 .. itemsize - 1, one plane after the other),
    then a zlib stream (RFC 1950, HDF5's deflate filter, which any zlib inflates),
    here by ISA-L's deflate (isal) at COMPLEVEL, 7x faster than zlib's level 1
    (docs/model.md §12.2)."""
    from isal import isal_zlib

    planes = np.ascontiguousarray(data).view(np.uint8).reshape(-1, data.dtype.itemsize).T
    return isal_zlib.compress(np.ascontiguousarray(planes), COMPLEVEL)


# -- validation of what is written ---------------------------------------------
def _check_static(static: Mapping[str, Any], params: Params) -> dict[str, np.ndarray]:
    missing = [n for n in STATIC_NAMES if n not in static]
    if missing:
        raise ValueError(f"static variables missing: {', '.join(missing)}")
    out = {n: np.asarray(static[n], dtype=np.int32 if n == "head_triangles" else np.float64)
           for n in STATIC_NAMES}
    nf = params.Nf
    ne = out["head_area"].shape[0] if out["head_area"].ndim == 1 else -1
    nv = out["head_vertices"].shape[0] if out["head_vertices"].ndim == 2 else -1
    expected = {"s": (nf,), "s_weight": (nf,), "head_vertices": (nv, 3),
                "head_triangles": (ne, 3), "head_area": (ne,)}
    for name, shape in expected.items():
        if out[name].shape != shape or -1 in shape:
            raise ValueError(f"static variable {name} has shape {out[name].shape}, expected "
                             f"{VARIABLES[name].dims if name in VARIABLES else ('s',)} = {shape}")
    return out


def _check_record(record: Mapping[str, Any], sizes: dict[str, int]) -> dict[str, np.ndarray]:
    names = {v.name for v in TIME_SERIES}
    missing = sorted(names - set(record))
    extra = sorted(set(record) - names)
    if missing or extra:
        raise ValueError(f"record does not match flowviz.runfile.contract.TIME_SERIES: missing "
                         f"{missing}, not in the contract {extra}")
    out = {}
    for v in TIME_SERIES:
        value = np.array(record[v.name], dtype=np.float64)
        shape = tuple(sizes[d] for d in v.dims[1:])
        if value.shape != shape:
            raise ValueError(f"record variable {v.name} has shape {value.shape}, expected "
                             f"{v.dims[1:]} = {shape}")
        out[v.name] = value
    return out


def _check_checkpoint(checkpoint: Mapping[str, Any]) -> dict[str, Any]:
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


# -- the checkpoint group ---------------------------------------------------------
def _checkpoint_layout(checkpoint: dict[str, Any], record: int, time: float) -> str:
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


def _write_checkpoint(nc, checkpoint: dict[str, Any], layout: str) -> None:
    """Write ``checkpoint`` into the group CHECKPOINT_GROUP (netCDF4).

    Each array is a variable whose dimensions are unlimited (so a later
    checkpoint may have another shape), chunked and uncompressed, so that it is
    overwritten in place; the group attribute ``layout`` (:func:`_checkpoint_layout`)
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


def _checkpoint_variables(h5, checkpoint: dict[str, Any]) -> dict[str, Any] | None:
    """The file's checkpoint variables (h5py) of the array entries, if each has its
    entry's dtype and shape, so that :func:`_write_checkpoint_h5` can overwrite them in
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


def _write_checkpoint_h5(group, variables: dict[str, Any], layout: str) -> None:
    """:func:`_write_checkpoint` through h5py, into the variables of
    :func:`_checkpoint_variables`: the arrays in place, and ``layout`` as netCDF-C
    writes a text attribute (an HDF5 fixed-length, null-terminated ASCII string,
    which it reads back as NC_CHAR)."""
    for var, stored in variables.values():
        var[()] = stored
    _set_text_attribute(group.id, "layout", layout)


def _set_text_attribute(location, name: str, value: str) -> None:
    """The attribute ``name`` of an h5py object id (a group's) set to the ASCII text
    ``value`` as netCDF-C writes a text attribute: an HDF5 fixed-length,
    null-terminated ASCII string, which netCDF-C reads back as NC_CHAR."""
    import h5py

    text = value.encode("ascii")
    size = max(len(text), 1)  # HDF5 has no string type of size 0
    string = h5py.h5t.C_S1.copy()
    string.set_size(size)
    key = name.encode("ascii")
    if h5py.h5a.exists(location, key):
        h5py.h5a.delete(location, key)
    attr = h5py.h5a.create(location, key, string, h5py.h5s.create(h5py.h5s.SCALAR))
    attr.write(np.array(text, dtype=f"S{size}"), mtype=string)


def _extend(dataset, stop: int) -> None:
    """Extend an h5py dataset along ``time`` to at least ``stop`` records."""
    if dataset.shape[0] < stop:
        dataset.resize(stop, axis=0)


def _put(dataset, value: np.ndarray, start: int) -> None:
    """Write ``value`` as records start, start + 1, ... of an h5py dataset, extending it."""
    if not len(value):
        return
    _extend(dataset, start + len(value))
    dataset[start:start + len(value)] = value


def _open_nc(path: Path):
    import netCDF4

    try:
        return netCDF4.Dataset(path, "r")
    except OSError as err:
        raise RunFileError(f"{path} is not a netCDF-4 run file ({err})") from err


def _check_format(nc, path: Path) -> None:
    check_format(nc.__dict__, str(path))


# -- reading ---------------------------------------------------------------------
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
    with _open_nc(path) as nc:
        _check_format(nc, path)
        empty = "phi" not in nc.variables
    try:
        return open_flowviz_run(path, need=REQUIRED, attrs=REQUIRED_ATTRS)
    except RunFileError as err:
        if empty:
            raise RunFileError(f"{err} (no record has been flushed to it yet)") from err
        raise


def read_checkpoint(path: str | os.PathLike) -> tuple[Params, dict[str, Any]]:
    """(Params, checkpoint) of the last record of a run file, to continue it exactly.

    Arrays come back with the dtype and shape they were given; 0-d entries as
    numpy scalars, strings as str.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no run file {path}")
    with _open_nc(path) as nc:
        _check_format(nc, path)
        params = Params.from_attrs(nc.__dict__)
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


def run_progress(path: str | os.PathLike) -> tuple[int, float | None]:
    """(number of records, time of the last record or None) of a run file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no run file {path}")
    with _open_nc(path) as nc:
        _check_format(nc, path)
        n = len(nc.dimensions["time"])
        return n, (float(nc["time"][n - 1]) if n else None)


# -- continuation: the state of one record ------------------------------------------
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
    # closed here while the caller holds another can crash netCDF-C (seen: a segfault)
    with _open_nc(path) as nc:
        _check_format(nc, path)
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


def read_attrs(path: str | os.PathLike) -> dict[str, Any]:
    """The global attributes of a run file (netCDF4 directly, no xarray handle)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no run file {path}")
    with _open_nc(path) as nc:
        _check_format(nc, path)
        return {key: nc.getncattr(key) for key in nc.ncattrs()}
