"""Writing into the run file through h5py as netCDF-C would: compressed chunks, text
attributes, records appended along ``time`` (docs/model.md §12.2).

A whole chunk of a time series is compressed once (:func:`deflate_chunk`) and its bytes
written into both the shadow and, one flush later, the next shadow by h5py's direct
chunk write; netCDF-C, or any HDF5 reader, inflates them as its own.
"""

from __future__ import annotations

import numpy as np

__all__ = ["COMPLEVEL", "deflate_chunk", "extend", "put", "set_text_attribute"]

#: deflate level of the time series (1: nearly all of the gain of 9 at a fraction of the cost)
COMPLEVEL = 1


def deflate_chunk(data: np.ndarray) -> bytes:
    """One whole chunk of a time series as HDF5 stores it under shuffle and zlib (the
    filters netCDF4's zlib=True, shuffle=True set): the shuffle filter's byte planes
    (byte j of every element, j = 0 .. itemsize - 1, one plane after the other),
    then a zlib stream (RFC 1950, HDF5's deflate filter, which any zlib inflates),
    here by ISA-L's deflate (isal) at COMPLEVEL, which is faster than zlib's at the
    same level (docs/model.md §12.2)."""
    from isal import isal_zlib

    planes = np.ascontiguousarray(data).view(np.uint8).reshape(-1, data.dtype.itemsize).T
    return isal_zlib.compress(np.ascontiguousarray(planes), COMPLEVEL)


def set_text_attribute(location, name: str, value: str) -> None:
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


def extend(dataset, stop: int) -> None:
    """Extend an h5py dataset along ``time`` to at least ``stop`` records."""
    if dataset.shape[0] < stop:
        dataset.resize(stop, axis=0)


def put(dataset, value: np.ndarray, start: int) -> None:
    """Write ``value`` as records start, start + 1, ... of an h5py dataset, extending it."""
    if not len(value):
        return
    extend(dataset, start + len(value))
    dataset[start:start + len(value)] = value

