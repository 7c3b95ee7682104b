"""The cost of a run file's flush, against netCDF4 writing the same records itself.

    python benchmarks/bench_flush.py [--flushes 40] [--flush-every 50]

Records of a real run (Sp = 4, mu_a = 5820 at the default grids, taken from a
short run in memory) are written by sperm.io.RunWriter in flushes of
``--flush-every`` records (its shadow protocol, docs/model.md §12.2: each flush
brings the shadow up by two batches, whole chunks compressed once by ISA-L and
written directly, the rest through h5py) and, as the reference in the same
process, by netCDF4 alone: open the file, append the same two batches through
HDF5's shuffle and zlib filters at the same level, write the checkpoint, close,
fsync (netCDF4's own append). Prints ms per flush and per record of both,
their ratio, and the sizes of the two files.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from flowviz.runfile.contract import TIME_SERIES
from sperm import Params
from sperm.io.checkpoint import check_checkpoint, checkpoint_layout, write_checkpoint
from sperm.io.hdf5 import COMPLEVEL
from sperm.io.writer import RunWriter
from sperm.simulation import Simulation


def real_records(n: int):
    """n records (and checkpoints) of a running swimmer, cycled from one beat."""
    sim = Simulation(Params(Sp=4, mu_a=5820), progress=False)
    sim.run(3.0)
    beat = []
    for _ in range(min(n, 150)):
        sim.run(sim.time + sim.save_interval)
        beat.append((sim.record(), sim.checkpoint()))
    static = sim.static()
    return sim.params, static, [beat[i % len(beat)] for i in range(n)], sim.save_interval


def with_writer(path, params, static, records, dt, flush_every) -> list[float]:
    times = []
    with RunWriter(path, params, static, chunk_records=flush_every) as w:
        for i, (rec, ck) in enumerate(records):
            w.append(i * dt, rec, ck)
            if (i + 1) % flush_every == 0:
                t0 = time.perf_counter()
                w.flush()
                times.append(time.perf_counter() - t0)
    return times


def with_netcdf(path, params, static, records, dt, flush_every) -> list[float]:
    """The reference: each flush appends the previous and this batch through netCDF4."""
    import netCDF4

    with RunWriter(path, params, static, chunk_records=flush_every) as w:  # the header
        w.append(0.0, *records[0])
    times = []
    for f in range(len(records) // flush_every):
        lo = max(f - 1, 0) * flush_every
        hi = (f + 1) * flush_every
        t0 = time.perf_counter()
        with netCDF4.Dataset(path, "a") as nc:
            if "phi" not in nc.variables:
                raise RuntimeError("the header lacks the time series")
            nc["time"][lo:hi] = np.arange(lo, hi) * dt
            for v in TIME_SERIES:
                data = np.stack([records[i][0][v.name] for i in range(lo, hi)])
                nc[v.name][lo:hi] = data
            ck = check_checkpoint(records[hi - 1][1])
            write_checkpoint(nc, ck, checkpoint_layout(ck, hi - 1, (hi - 1) * dt))
        fd = os.open(path, os.O_RDONLY)
        os.fsync(fd)
        os.close(fd)
        times.append(time.perf_counter() - t0)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flushes", type=int, default=40)
    parser.add_argument("--flush-every", type=int, default=50)
    args = parser.parse_args()
    n = args.flushes * args.flush_every
    params, static, records, dt = real_records(n)
    with tempfile.TemporaryDirectory() as tmp:
        a, b = Path(tmp) / "writer.nc", Path(tmp) / "netcdf.nc"
        t_w = with_writer(a, params, static, records, dt, args.flush_every)
        t_n = with_netcdf(b, params, static, records, dt, args.flush_every)
        size_a, size_b = a.stat().st_size, b.stat().st_size
    k = args.flush_every
    # the steady flushes (the first two create the variables through netCDF4)
    w, r = np.median(t_w[2:]), np.median(t_n[2:])
    print(f"{n} records of Nf = {params.Nf}, Nh = {params.Nh}, flushes of {k} (zlib level "
          f"{COMPLEVEL}):")
    print(f"  RunWriter.flush (shadow protocol, two batches): {1e3 * w:.1f} ms per flush, "
          f"{1e3 * w / k:.3f} ms per record; file {size_a / 1e6:.1f} MB")
    print(f"  netCDF4 alone (two batches, its own zlib): {1e3 * r:.1f} ms per flush, "
          f"{1e3 * r / k:.3f} ms per record; file {size_b / 1e6:.1f} MB")
    print(f"  ratio netCDF4 / RunWriter: {r / w:.1f}x")


if __name__ == "__main__":
    main()
