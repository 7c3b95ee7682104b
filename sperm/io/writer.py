"""The run file writer: records appended while the run goes, safe against kill -9.

The layout is the contract of docs/dataset.md (names, dimensions, long_name and units
from flowviz.runfile.contract); how it is written, and why, is docs/model.md §12. Each
flush writes to the shadow and publishes it (sperm.io.publish); whole chunks of the time
series are compressed once and written as HDF5 stores them (sperm.io.hdf5); the
checkpoint of the last record goes with them (sperm.io.checkpoint).
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import weakref
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from flowviz.runfile import checks
from flowviz.runfile.contract import (
    AXES,
    BODY_DIM,
    COORDINATES,
    FORMAT_ATTR,
    FORMAT_VERSION,
    STATIC,
    TIME_SERIES,
    VARIABLES,
    dims_of,
    run_attrs,
    write_labels,
)
from flowviz.stokes.rules import CURVED_HEAD_RULE
from sperm.io import checkpoint as ck
from sperm.io import hdf5
from sperm.io.preflight import check_output_path, output_error
from sperm.io.provenance import git_commit, history_line, now, param_changes
from sperm.io.publish import (
    acquire_lock,
    fsync_path,
    lock_path,
    locked_by_reader,
    publish,
    remove_side_files,
    side_paths,
)
from sperm.io.reader import check_file_format, open_nc
from sperm.params import Params

__all__ = ["STATIC_NAMES", "RunWriter"]

#: static variables the writer needs, in the order written
STATIC_NAMES = ("s", *(v.name for v in STATIC))


class RunWriter:
    """Write a run file record by record; crash-safe (docs/model.md §12).

    Parameters
    ----------
    path : path of the run file (netCDF-4), e.g. ``run.nc``.
    params : the run's Params, written as global attributes (Params.to_attrs).
    static : dict with the static variables ``s`` (Nf,), ``s_weight`` (Nf,),
        ``head_vertices`` (Nv, 3), ``head_triangles`` (Nh, 3), ``head_area`` (Nh,) and
        ``head_centroids`` (Nh, 3) (Nh may be 0 for a run without a head).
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
        (:meth:`sperm.io.continuation.RunState.attrs`); not used on resume (the file has them).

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
        #: a run of several bodies (sperm.group.GroupParams): a ``body`` axis (docs/dataset.md)
        self.bodies = hasattr(params, "n_bodies")
        if not (isinstance(params, Params) or self.bodies):
            raise TypeError(f"params must be a sperm.Params, got {type(params).__name__}")
        if chunk_records is not None:
            chunk_records = checks.integer("chunk_records", chunk_records, 1)
        self.path = Path(path)
        self.params = params
        self._static = _check_static(static, params)
        self._sizes = {
            "s": params.Nf,
            "element": self._static["head_area"].shape[-1],
            "vertex": self._static["head_vertices"].shape[-2],
            "corner": 3,
            "xyz": 3,
        }
        if self.bodies:
            self._sizes[BODY_DIM] = params.n_bodies
        self._shadow, self._link, self._creating = side_paths(self.path)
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
        #: static variables a resumed file of an earlier format lacks (written at the flushes)
        self._added: list[str] = []
        self._linked = True
        check_output_path(self.path)
        # the flushes write through h5py and compress with isal: a missing one fails here,
        # before the run, not at its second flush
        import h5py  # noqa: F401
        import isal  # noqa: F401

        self._lock = acquire_lock(self.path)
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

    def _release_lock(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            lock_path(self.path).unlink()
        self._unlock()

    # -- creation / reopening

    def _create(self, overwrite: bool) -> None:
        import netCDF4

        if self.path.exists() and not overwrite:
            raise FileExistsError(f"{self.path} exists; pass overwrite=True (--overwrite) "
                                  f"to replace it")
        remove_side_files(self.path)
        try:
            with netCDF4.Dataset(self._creating, "w", format="NETCDF4") as nc:
                self._write_header(nc)
            fsync_path(self._creating)
            os.replace(self._creating, self.path)
            shutil.copyfile(self.path, self._shadow)
        except OSError as err:
            remove_side_files(self.path)
            raise output_error(self.path, err, "creating") from err
        self._published = 0
        self._in_shadow = 0
        self._last = None

    def _open_existing(self) -> None:
        if not self.path.exists():
            raise FileNotFoundError(f"cannot resume {self.path}: no such file")
        with open_nc(self.path) as nc:
            check_file_format(nc, self.path)
            stored = ck.stored_params(nc.__dict__)
            if stored != self.params:
                raise ValueError(f"cannot resume {self.path} with other parameters: "
                                 f"{', '.join(param_changes(stored, self.params))} differ "
                                 f"from the file's")
            # a file of an earlier format lacks the static variables added since: the first
            # two flushes (the file and its shadow) add them and the version
            older = int(nc.getncattr(FORMAT_ATTR)) < FORMAT_VERSION
            self._added = [v.name for v in STATIC
                           if older and not v.required and v.name not in nc.variables]
            for name, value in self._static.items():
                if name in self._added:
                    continue
                if name not in nc.variables or not np.array_equal(nc[name][...], value):
                    raise ValueError(f"cannot resume {self.path}: static variable {name} "
                                     f"differs from the file's")
            self._published = len(nc.dimensions["time"])
            self._last = float(nc["time"][self._published - 1]) if self._published else None
            if "phi" in nc.variables:
                self._chunk = int(nc["phi"].chunking()[0])
            history = nc.getncattr("history") if "history" in nc.ncattrs() else ""
        self._new_attrs = {"history": f"{history}\n{history_line('resumed')}".strip()}
        if self._added:
            self._new_attrs[FORMAT_ATTR] = FORMAT_VERSION
        remove_side_files(self.path)
        try:
            shutil.copyfile(self.path, self._shadow)
        except OSError as err:
            raise output_error(self.path, err, "copying") from err
        self._in_shadow = self._published

    def _write_header(self, nc) -> None:
        from sperm import __version__

        p = self.params
        first = p.bodies[0].params if self.bodies else p
        what = f"{p.n_bodies} bodies, " if self.bodies else ""
        nc.createDimension("time", None)
        for dim, size in self._sizes.items():
            # netCDF has no fixed dimension of length 0 (a run without a head): unlimited
            nc.createDimension(dim, size if size > 0 else None)
        nc.setncatts({
            **run_attrs(
                p.to_attrs(), head_rule=CURVED_HEAD_RULE,
                title=f"sperm swimmer run, {what}Sp = {first.Sp:g}, mu_a = {first.mu_a:g}, "
                      f"base {first.base}",
                history=history_line("created"),
                source="sperm (chemomechanical sperm swimmer, Li et al.)",
                sperm_version=__version__, git_commit=git_commit(), date_created=now()),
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
        if self.bodies:
            var = nc.createVariable(BODY_DIM, "i4", (BODY_DIM,))
            var.setncatts({"long_name": "index of the body"})
            var[:] = np.arange(p.n_bodies, dtype=np.int32)
        for v in STATIC:
            self._write_static(nc, v.name)

    def _write_static(self, nc, name: str) -> None:
        """Create the static variable ``name`` in the netCDF4 file ``nc`` and write it."""
        v = VARIABLES[name]
        var = nc.createVariable(v.name, v.dtype, dims_of(v, self.bodies))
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
        self._pending.append((time, _check_record(record, self._sizes, self.bodies)))
        self._checkpoint = ck.check_checkpoint(checkpoint)

    @property
    def chunk_records(self) -> int | None:
        """Records per chunk along ``time`` (None until the first flush sets it)."""
        return self._chunk

    @property
    def n_records(self) -> int:
        """Records appended so far (flushed or not), including those of the runs it resumes."""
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
            self._linked = publish(self.path, self._shadow, self._link)
        except OSError as err:
            raise output_error(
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
        if not stale and locked_by_reader(self._shadow):
            stale = True  # a reader still holds the previously published file: leave it alone
        if stale:
            with contextlib.suppress(FileNotFoundError):
                self._shadow.unlink()
            shutil.copyfile(self.path, self._shadow)
            self._in_shadow = self._published

    def _write_batch(self, batch, start: int) -> None:
        """Write ``batch`` as records start, start + 1, ... of the shadow, with the checkpoint.

        The whole chunks of the batch are compressed once (:func:`sperm.io.hdf5.deflate_chunk`,
        kept for the next shadow) and written as they are stored (h5py's direct chunk
        write). Once the shadow has every variable and the checkpoint's shapes, the
        whole flush goes through h5py, which opens a run file much faster than netCDF-C
        (docs/model.md §12.2), with a resumed file's new ``history`` (ASCII text; other
        attributes go through netCDF4); before, netCDF4 creates the variables, attributes
        and checkpoint.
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
                self._deflated[k] = {name: hdf5.deflate_chunk(value[a:a + c])
                                     for name, value in data.items()}
        times = np.array([t for t, _ in batch])
        layout = ck.checkpoint_layout(self._checkpoint, stop - 1, batch[-1][0])
        attrs = self._new_attrs if self._attr_flushes < 2 else {}
        with h5py.File(self._shadow, "r+") as h5:
            structured = set(data) <= set(h5.keys()) and all(
                isinstance(value, str) and value.isascii() for value in attrs.values())
            checkpoint = ck.checkpoint_variables(h5, self._checkpoint) if structured else None
            steady = checkpoint is not None
            if steady:
                for name, value in attrs.items():
                    hdf5.set_text_attribute(h5.id, name, value)
                datasets = {name: h5[name] for name in data}
                hdf5.put(h5["time"], times, start)
                for name, value in data.items():
                    for a, b in ends:
                        hdf5.put(datasets[name], value[a:b], start + a)
                ck.write_checkpoint_h5(h5[ck.CHECKPOINT_GROUP], checkpoint, layout)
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
            hdf5.extend(dataset, stop)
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
                for name in self._added:
                    if name not in nc.variables:
                        self._write_static(nc, name)
            for v in TIME_SERIES:
                if v.name not in nc.variables:
                    dims = dims_of(v, self.bodies)
                    chunks = (self._chunk, *(max(self._sizes[d], 1) for d in dims[1:]))
                    var = nc.createVariable(v.name, v.dtype, dims, zlib=True, shuffle=True,
                                            complevel=hdf5.COMPLEVEL, chunksizes=chunks)
                    var.setncatts(v.attrs)
            nc["time"][start:start + len(times)] = times
            for name, value in data.items():
                for a, b in ends:
                    if a < b:
                        nc[name][start + a:start + b] = value[a:b]
            ck.write_checkpoint(nc, self._checkpoint, layout)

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



def _check_static(static: Mapping[str, Any], params) -> dict[str, np.ndarray]:
    missing = [n for n in STATIC_NAMES if n not in static]
    if missing:
        raise ValueError(f"static variables missing: {', '.join(missing)}")
    out = {n: np.asarray(static[n], dtype=np.int32 if n == "head_triangles" else np.float64)
           for n in STATIC_NAMES}
    nf = params.Nf
    bodies = (params.n_bodies,) if hasattr(params, "n_bodies") else ()
    ne = out["head_triangles"].shape[0] if out["head_triangles"].ndim == 2 else -1
    vertices = out["head_vertices"]
    nv = vertices.shape[-2] if vertices.ndim == 2 + len(bodies) else -1
    expected = {"s": (nf,), "s_weight": (nf,), "head_vertices": (*bodies, nv, 3),
                "head_triangles": (ne, 3), "head_area": (*bodies, ne),
                "head_centroids": (*bodies, ne, 3)}
    for name, shape in expected.items():
        if out[name].shape != shape or -1 in shape:
            dims = dims_of(VARIABLES[name], bool(bodies)) if name in VARIABLES else ("s",)
            raise ValueError(f"static variable {name} has shape {out[name].shape}, expected "
                             f"{dims} = {shape}")
    return out


def _check_record(record: Mapping[str, Any], sizes: dict[str, int],
                  bodies: bool = False) -> dict[str, np.ndarray]:
    names = {v.name for v in TIME_SERIES}
    missing = sorted(names - set(record))
    extra = sorted(set(record) - names)
    if missing or extra:
        raise ValueError(f"record does not match flowviz.runfile.contract.TIME_SERIES: missing "
                         f"{missing}, not in the contract {extra}")
    out = {}
    for v in TIME_SERIES:
        value = np.array(record[v.name], dtype=np.float64)
        dims = dims_of(v, bodies)
        shape = tuple(sizes[d] for d in dims[1:])
        if value.shape != shape:
            raise ValueError(f"record variable {v.name} has shape {value.shape}, expected "
                             f"{dims[1:]} = {shape}")
        out[v.name] = value
    return out
