"""The run file: a netCDF-4 file written while the run goes, safe against kill -9.

The layout is the contract of docs/dataset.md (flowviz.runfile.contract); how it is
written, and why, is docs/model.md §12. One job per module:

- :mod:`sperm.io.provenance`: the commit, the history line, the parameters a run changed;
- :mod:`sperm.io.preflight`: the output path, the disk space, the size estimate;
- :mod:`sperm.io.writer`: :class:`RunWriter`, records appended flush by flush;
- :mod:`sperm.io.publish`: the shadow, hard link and atomic rename of each flush;
- :mod:`sperm.io.hdf5`: compressed chunks and text attributes written through h5py;
- :mod:`sperm.io.checkpoint`: what continues a run exactly, written and read back;
- :mod:`sperm.io.reader`: :func:`open_run`, :func:`run_progress`, :func:`read_attrs`;
- :mod:`sperm.io.continuation`: :func:`state_at`, the :class:`RunState` of one record;
- :mod:`sperm.io.memory`: the Dataset of a run kept in memory, without a file.
"""

from sperm.io.checkpoint import read_checkpoint
from sperm.io.continuation import RunState, state_at
from sperm.io.preflight import RunOutputError, check_disk_space, check_output_path, estimate_size
from sperm.io.provenance import history_line, param_changes
from sperm.io.reader import open_run, read_attrs, run_progress
from sperm.io.writer import RunWriter

__all__ = [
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
