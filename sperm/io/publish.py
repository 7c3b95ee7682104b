"""Crash-safe publishing of the run file: the shadow, the hard link, the atomic rename.

HDF5, under netCDF-4, is not safe against a process killed while it writes: its metadata
may be left half updated. So the published file ``run.nc`` is never written in place
(docs/model.md §12.2). The writer keeps a second, unpublished copy, the *shadow*
``.run.nc.shadow`` (same directory), one flush behind. A flush appends the records of
the previous and of the current flush to the shadow, which :func:`publish` then fsyncs,
keeps a hard link ``.run.nc.link`` to the published file, and ``os.replace``-s the
shadow over ``run.nc`` (atomic); the old published file, through the hard link, becomes
the next shadow. At every instant ``run.nc`` is a complete netCDF file holding every
record of every finished flush (and the checkpoint of its last record). Nothing is
copied, except once when a run is resumed, when a reader holds the old file open
(HDF5's file lock tells, :func:`locked_by_reader`), or on a file system without hard
links. One writer per file: :func:`acquire_lock` holds ``.run.nc.lock``.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import shutil
from pathlib import Path

from sperm.io.preflight import RunOutputError, output_error

__all__ = ["acquire_lock", "fsync_path", "lock_path", "locked_by_reader", "publish",
           "remove_side_files", "side_paths"]


def fsync_path(path: Path) -> None:
    """fsync the file (or directory) ``path``."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def locked_by_reader(path: Path) -> bool:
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


def side_paths(path: Path) -> tuple[Path, Path, Path]:
    """(shadow, link, creating) file names next to ``path``."""
    return (
        path.with_name(f".{path.name}.shadow"),
        path.with_name(f".{path.name}.link"),
        path.with_name(f".{path.name}.creating"),
    )


def remove_side_files(path: Path) -> None:
    """Remove the side files of :func:`side_paths` that exist."""
    for side in side_paths(path):
        with contextlib.suppress(FileNotFoundError):
            side.unlink()


def lock_path(path: Path) -> Path:
    """The lock file ``.run.nc.lock`` of the run file ``path``."""
    return path.with_name(f".{path.name}.lock")


def acquire_lock(path: Path) -> int:
    """The descriptor of the flock on :func:`lock_path`, held for the writer's life: one
    writer per run file (e.g. a sweep task resubmitted while its first worker still
    writes); RunOutputError if another writer holds it."""
    lock = lock_path(path)
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as err:
        raise output_error(path, err, "locking") from err
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise RunOutputError(f"{path} is being written by another writer "
                             f"(it holds {lock})") from None
    return fd


def publish(path: Path, shadow: Path, link: Path) -> bool:
    """Make the written ``shadow`` the published file ``path``, atomically and durably.

    Returns whether the old published file became the new shadow through the hard link
    ``link`` (True), or the new shadow is a copy (False: no hard links here).
    """
    fsync_path(shadow)
    with contextlib.suppress(FileNotFoundError):
        link.unlink()
    try:
        os.link(path, link)
        linked = True
    except OSError as err:
        if err.errno == errno.ENOSPC:
            raise
        linked = False
    os.replace(shadow, path)
    if linked:
        os.replace(link, shadow)
    else:
        shutil.copyfile(path, shadow)
    fsync_path(path.parent)
    return linked
