"""The run file writer (sperm.io): contract layout, exact round trip, crash safety.

Records here are arrays of the contract's shapes made by the tests, so the
writer is checked independently of the simulation (docs/model.md §12).
"""

from __future__ import annotations

import collections
import errno
import os
import signal
import subprocess
import sys
import textwrap
import time

import netCDF4
import numpy as np
import pytest
import xarray as xr

import sperm
from flowviz.runfile.contract import (
    FORMAT_ATTR,
    FORMAT_VERSION,
    STATIC,
    TIME_SERIES,
    RunFileError,
    check_run,
)
from sperm import io

NF, NE, NV = 21, 80, 42
Usage = collections.namedtuple("Usage", "total used free")


def make_static(rng, ne=NE, nv=NV):
    return {
        "s": np.linspace(0.0, 1.0, NF),
        "s_weight": rng.random(NF),
        "head_vertices": rng.standard_normal((nv, 3)),
        "head_triangles": rng.integers(0, max(nv, 1), (ne, 3)).astype(np.int32),
        "head_area": rng.random(ne),
        "head_centroids": rng.standard_normal((ne, 3)),
    }


def make_record(rng, ne=NE):
    sizes = {"s": NF, "element": ne, "xyz": 3}
    return {v.name: rng.standard_normal([sizes[d] for d in v.dims[1:]]) for v in TIME_SERIES}


def make_checkpoint(rng, step):
    return {
        "phi": rng.standard_normal(NF),
        "history": rng.standard_normal((2, 3, NF)),
        "step": np.int64(step),
        "time": float(step) * 1e-3,
        "started": step > 0,
        "scheme": "sbdf2",
    }


@pytest.fixture
def params():
    return sperm.Params(Sp=4.0, mu_a=5820.0, Nf=NF, Nh=80, save_every=10)


def write_run(path, params, rng, n, flush_every, **kw):
    static = make_static(rng)
    records, checkpoints = [], []
    with io.RunWriter(path, params, static, **kw) as w:
        for i in range(n):
            records.append(make_record(rng))
            checkpoints.append(make_checkpoint(rng, i))
            w.append(i * 0.01, records[-1], checkpoints[-1])
            if (i + 1) % flush_every == 0:
                w.flush()
    return static, records, checkpoints


def test_round_trip_is_exact_and_follows_the_contract(tmp_path, params, rng):
    path = tmp_path / "run.nc"
    static, records, checkpoints = write_run(path, params, rng, n=13, flush_every=4)
    ds = io.open_run(path)
    check_run(ds)
    assert ds.sizes["time"] == 13
    np.testing.assert_array_equal(ds.time.values, np.arange(13) * 0.01)
    for v in TIME_SERIES:
        assert ds[v.name].dims == v.dims
        assert ds[v.name].attrs == v.attrs  # long_name, units "1" or "rad", the scale
        stored = ds[v.name].values
        for i, rec in enumerate(records):
            np.testing.assert_array_equal(stored[i], rec[v.name])
    for v in STATIC:
        np.testing.assert_array_equal(ds[v.name].values, static[v.name])
        assert ds[v.name].attrs == v.attrs
    assert ds.head_triangles.dtype == np.int32
    np.testing.assert_array_equal(ds.s.values, static["s"])
    assert list(ds.xyz.values) == ["x", "y", "z"]
    # global attributes: every Params field and the provenance
    for key, value in params.to_dict().items():
        np.testing.assert_array_equal(ds.attrs[key], value)
    from flowviz.stokes.rules import CURVED_HEAD_RULE

    assert ds.attrs["head_rule"] == CURVED_HEAD_RULE  # curved elements (docs/model.md §3.3)
    assert ds.attrs["Conventions"] == "CF-1.10"
    assert ds.attrs[FORMAT_ATTR] == FORMAT_VERSION
    assert ds.attrs["sperm_version"] == sperm.__version__
    for key in ("title", "history", "git_commit", "date_created"):
        assert ds.attrs[key]
    ds.close()
    assert sperm.Params.from_attrs(xr.open_dataset(path).attrs) == params
    # the checkpoint of the last record, exact, with its types
    p, ck = io.read_checkpoint(path)
    assert p == params
    want = checkpoints[-1]
    assert set(ck) == set(want)
    for key, value in want.items():
        np.testing.assert_array_equal(ck[key], value)
        assert np.asarray(ck[key]).dtype == np.asarray(value).dtype
    assert io.run_progress(path) == (13, 0.12)
    # chunked along time (one chunk = one flush), compressed with zlib and shuffle
    with netCDF4.Dataset(path) as nc:
        var = nc["f_head"]
        assert var.chunking() == [4, NE, 3]
        assert var.filters()["zlib"]
        assert var.filters()["shuffle"]
        assert nc.dimensions["time"].isunlimited()
    # no shadow or link file stays after close
    assert sorted(os.listdir(tmp_path)) == ["run.nc"]


def test_checkpoint_shapes_may_change_between_flushes(tmp_path, params, rng):
    """A stepper history that grows (first-order start, then two levels) round-trips,
    the flushes going through netCDF4 when a shape changes and through h5py while the
    shapes stay those of the file (docs/model.md §12.2)."""
    path = tmp_path / "run.nc"
    with io.RunWriter(path, params, make_static(rng)) as w:
        for i, levels in enumerate((1, 2, 3, 2, 2, 2, 3, 3, 3, 1)):
            history = rng.standard_normal((levels, NF))
            w.append(i * 0.1, make_record(rng), {"history": history})
            w.flush()
            _, ck = io.read_checkpoint(path)
            np.testing.assert_array_equal(ck["history"], history)


def test_headless_run_has_zero_elements(tmp_path, params, rng):
    path = tmp_path / "tethered.nc"
    static = make_static(rng, ne=0, nv=0)
    records = [make_record(rng, ne=0) for _ in range(9)]
    # flushes of 2 into chunks of 2: the later ones through h5py, f_head (n, 0, 3) aside
    with io.RunWriter(path, params.replace(base="clamped"), static, chunk_records=2) as w:
        for i, rec in enumerate(records):
            w.append(0.2 * i, rec, {"step": np.int64(i)})
            if i % 2:
                w.flush()
    ds = io.open_run(path)
    assert ds.f_head.shape == (9, 0, 3)
    np.testing.assert_array_equal(ds.phi.values, [rec["phi"] for rec in records])
    ds.close()
    assert io.read_checkpoint(path)[1]["step"] == 8


def test_bad_records_and_static_are_rejected(tmp_path, params, rng):
    static = make_static(rng)
    with pytest.raises(ValueError, match="head_area"):
        io.RunWriter(tmp_path / "a.nc", params, {k: v for k, v in static.items()
                                                 if k != "head_area"})
    with pytest.raises(ValueError, match="s_weight"):
        io.RunWriter(tmp_path / "b.nc", params, {**static, "s_weight": np.ones(NF + 1)})
    w = io.RunWriter(tmp_path / "c.nc", params, static)
    rec = make_record(rng)
    with pytest.raises(ValueError, match="missing \\['phi'\\]"):
        w.append(0.0, {k: v for k, v in rec.items() if k != "phi"}, {})
    with pytest.raises(ValueError, match="x has shape"):
        w.append(0.0, {**rec, "x": np.zeros((NF, 2))}, {})
    w.append(0.0, rec, {})
    with pytest.raises(ValueError, match="after the last"):
        w.append(0.0, rec, {})
    with pytest.raises(ValueError, match="dtype"):
        w.append(0.1, rec, {"c": np.array([1j])})
    w.close()


def test_existing_file_is_never_silently_replaced(tmp_path, params, rng):
    path = tmp_path / "run.nc"
    write_run(path, params, rng, n=3, flush_every=1)
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match="overwrite"):
        io.RunWriter(path, params, make_static(rng))
    assert path.read_bytes() == before
    write_run(path, params.replace(Sp=6.0), rng, n=2, flush_every=1, overwrite=True)
    with io.open_run(path) as ds:
        assert ds.attrs["Sp"] == 6.0
        assert ds.sizes["time"] == 2


def test_one_writer_per_file(tmp_path, params, rng):
    path = tmp_path / "run.nc"
    first = io.RunWriter(path, params, make_static(rng))
    with pytest.raises(io.RunOutputError, match="being written by another writer"):
        io.RunWriter(path, params, make_static(rng), overwrite=True)
    first.close()
    io.RunWriter(path, params, make_static(rng), overwrite=True).close()
    assert sorted(os.listdir(tmp_path)) == ["run.nc"]


def test_unwritable_paths_and_full_disk_fail_early(tmp_path, params, rng, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(io.RunOutputError, match="not a directory"):
        io.RunWriter(blocker / "run.nc", params, make_static(rng))
    with pytest.raises(io.RunOutputError, match="does not exist"):
        io.RunWriter(tmp_path / "missing" / "run.nc", params, make_static(rng))
    # the space check: 2 (file + shadow) x the uncompressed size of the records
    per_record = 8 * (5 * NF + 2 * 3 * NF + 3 * NE + 3 + 1 + 3 + 1 + 3 + 1)
    size = io.estimate_size(params, t_end=10.0)
    records = 10.0 / (params.dt * params.save_every) + 1
    assert records * per_record < size < records * per_record + 200_000
    monkeypatch.setattr("sperm.io.preflight.shutil.disk_usage", lambda p: Usage(0, 0, size))
    with pytest.raises(io.RunOutputError, match="not enough disk space"):
        io.check_disk_space(tmp_path / "run.nc", params, t_end=10.0)
    monkeypatch.setattr("sperm.io.preflight.shutil.disk_usage", lambda p: Usage(0, 0, 3 * size))
    assert io.check_disk_space(tmp_path / "run.nc", params, t_end=10.0) == 3 * size


def test_failed_flush_keeps_the_published_file_and_recovers(tmp_path, params, rng, monkeypatch):
    """A full disk in the middle of a flush: the published file keeps every record of
    the flushes before; the next flush writes them all."""
    path = tmp_path / "run.nc"
    static = make_static(rng)
    records = [make_record(rng) for _ in range(6)]
    w = io.RunWriter(path, params, static)
    for i in range(4):
        w.append(i * 0.1, records[i], {"i": i})
        w.flush()
    def disk_full(*args):
        raise OSError(errno.ENOSPC, "No space left on device")

    # the checkpoint is written by netCDF4 on the first flushes, by h5py after
    real = sperm.io.checkpoint.write_checkpoint, sperm.io.checkpoint.write_checkpoint_h5
    monkeypatch.setattr("sperm.io.checkpoint.write_checkpoint", disk_full)
    monkeypatch.setattr("sperm.io.checkpoint.write_checkpoint_h5", disk_full)
    w.append(0.4, records[4], {"i": 4})
    with pytest.raises(io.RunOutputError, match=r"disk full.*holds 4 records"):
        w.flush()
    with io.open_run(path) as ds:
        assert ds.sizes["time"] == 4
        np.testing.assert_array_equal(ds.phi.values[3], records[3]["phi"])
    assert io.read_checkpoint(path)[1]["i"] == 3
    monkeypatch.setattr("sperm.io.checkpoint.write_checkpoint", real[0])
    monkeypatch.setattr("sperm.io.checkpoint.write_checkpoint_h5", real[1])
    w.append(0.5, records[5], {"i": 5})
    w.close()
    with io.open_run(path) as ds:
        for i in range(6):
            np.testing.assert_array_equal(ds.phi.values[i], records[i]["phi"])
    assert io.read_checkpoint(path)[1]["i"] == 5


def test_open_reader_keeps_its_snapshot(tmp_path, params, rng):
    """A reader holding the file open is never written under (HDF5 lock -> copy)."""
    path = tmp_path / "run.nc"
    w = io.RunWriter(path, params, make_static(rng))
    first = [make_record(rng) for _ in range(2)]
    for i, rec in enumerate(first):
        w.append(i * 0.1, rec, {})
        w.flush()
    reader = xr.open_dataset(path)
    phi_seen = reader.phi.values.copy()
    for i in range(2, 6):
        w.append(i * 0.1, make_record(rng), {})
        w.flush()
    reader.close()
    reader = xr.open_dataset(path)
    assert reader.sizes["time"] == 6
    np.testing.assert_array_equal(reader.phi.values[:2], phi_seen)
    reader.close()
    w.close()


def test_many_small_flushes_leave_no_dead_space(tmp_path, params, rng):
    """Flush-by-flush writing (double buffer) gives nearly the same file size as one
    write (rewriting partly filled chunks in later sessions would multiply it)."""
    static = make_static(rng)
    records = [make_record(rng) for _ in range(40)]
    sizes = []
    for name, flush_every in (("one.nc", 40), ("many.nc", 1)):
        with io.RunWriter(tmp_path / name, params, static, chunk_records=1) as w:
            for i, rec in enumerate(records):
                w.append(i * 0.1, rec, {"i": i})
                if (i + 1) % flush_every == 0:
                    w.flush()
        sizes.append(os.path.getsize(tmp_path / name))
    assert sizes[1] < 1.1 * sizes[0]


def test_whole_chunks_are_compressed_once_and_read_back_exactly(tmp_path, params, rng,
                                                                monkeypatch):
    """Flushes of 3, 4, 9, 1 and 8 records into chunks of 4 (docs/model.md §12.2): the
    whole chunks go in as compressed bytes (shuffle, then deflate by ISA-L), each
    compressed once though written into two files, the ends of the batches through
    HDF5's filters, from the third flush everything through h5py; netCDF-C's HDF5
    (not the h5py that wrote) and xarray read every record and the checkpoint back
    bit for bit, with the filters the contract names."""
    calls = collections.Counter()
    deflate = sperm.io.hdf5.deflate_chunk

    def counted(data):
        calls[data.tobytes()] += 1
        return deflate(data)

    monkeypatch.setattr("sperm.io.hdf5.deflate_chunk", counted)
    through_netcdf = []
    write_nc = io.RunWriter._write_nc
    monkeypatch.setattr(io.RunWriter, "_write_nc",
                        lambda self, *a: through_netcdf.append(1) or write_nc(self, *a))
    path = tmp_path / "run.nc"
    static = make_static(rng)
    records, n = [], 0
    with io.RunWriter(path, params, static, chunk_records=4) as w:
        for size in (3, 4, 9, 1, 8):
            for _ in range(size):
                records.append(make_record(rng))
                w.append(n * 0.01, records[-1], {"i": n})
                n += 1
            w.flush()
    # netCDF4 creates the variables and checkpoint in both files; then h5py alone
    assert len(through_netcdf) == 2
    assert io.read_checkpoint(path)[1] == {"i": n - 1}
    # records 0-24 fill chunks 0 (records 0-3, by the second flush, which also brings
    # the shadow up to the first), 1-3 (the third) and 4-5 (the last); 6 is partial
    assert len(calls) == 6 * len(TIME_SERIES)
    assert set(calls.values()) == {1}
    with netCDF4.Dataset(path) as nc:
        assert len(nc.dimensions["time"]) == n
        for v in TIME_SERIES:
            var = nc[v.name]
            assert var.filters()["zlib"]
            assert var.filters()["shuffle"]
            assert var.chunking()[0] == 4
            np.testing.assert_array_equal(var[:].data, [rec[v.name] for rec in records])
    with io.open_run(path) as ds:
        assert ds.sizes["time"] == n
        np.testing.assert_array_equal(ds.f_head.values, [rec["f_head"] for rec in records])
    # the compressed chunk inflates with plain zlib to the shuffled bytes
    import zlib

    data = records[0]["f_head"]
    planes = zlib.decompress(deflate(data))
    assert planes == data.view(np.uint8).reshape(-1, 8).T.tobytes()


def test_resume_mode_appends_and_checks_params(tmp_path, params, rng):
    path = tmp_path / "run.nc"
    static, records, _ = write_run(path, params, rng, n=4, flush_every=2)
    with pytest.raises(ValueError, match="Sp differ"):
        io.RunWriter(path, params.replace(Sp=5.0), static, resume=True)
    with pytest.raises(ValueError, match="s_weight differs"):
        io.RunWriter(path, params, {**static, "s_weight": static["s_weight"] + 1}, resume=True)
    more = [make_record(rng) for _ in range(3)]
    with io.RunWriter(path, params, static, resume=True) as w:
        with pytest.raises(ValueError, match="after the last"):
            w.append(0.03, more[0], {})
        for i, rec in enumerate(more):
            w.append(0.04 + 0.01 * i, rec, {"i": i})
    with io.open_run(path) as ds:
        assert ds.sizes["time"] == 7
        for i, rec in enumerate(records + more):
            np.testing.assert_array_equal(ds.x.values[i], rec["x"])
        assert "resumed" in ds.attrs["history"].splitlines()[-1]


@pytest.mark.parametrize("created", ["ascii", "non-ascii"])
def test_a_resumed_file_flushes_through_h5py_with_its_history(tmp_path, params, rng,
                                                              monkeypatch, created):
    """A resumed file has its variables and checkpoint: its flushes go through h5py
    from the first, the new ``history`` line included, which netCDF-C reads back as
    text (NC_CHAR) with the lines before it; a history that is not ASCII text goes
    through netCDF4 for the two flushes that bring both files up (docs/model.md §12.2)."""
    import netCDF4

    path = tmp_path / "run.nc"
    static, records, _ = write_run(path, params, rng, n=4, flush_every=2, chunk_records=2)
    first = "created by caf\u00e9" if created == "non-ascii" else "created"
    with netCDF4.Dataset(path, "a") as nc:
        nc.setncattr("history", first)
    through_netcdf = []
    write_nc = io.RunWriter._write_nc
    monkeypatch.setattr(io.RunWriter, "_write_nc",
                        lambda self, *a: through_netcdf.append(1) or write_nc(self, *a))
    more = [make_record(rng) for _ in range(6)]
    with io.RunWriter(path, params, static, resume=True) as w:
        for i, rec in enumerate(more):
            w.append(0.04 + 0.01 * i, rec, make_checkpoint(rng, 4 + i))
            if i % 2:
                w.flush()
    assert len(through_netcdf) == (0 if created == "ascii" else 2)
    with netCDF4.Dataset(path) as nc:
        history = nc.getncattr("history")
        assert isinstance(history, str)
        assert nc["phi"].chunking()[0] == 2
    lines = history.splitlines()
    assert lines[0] == first
    assert len(lines) == 2
    assert "resumed" in lines[1]
    with io.open_run(path) as ds:
        assert ds.attrs["history"] == history
        np.testing.assert_array_equal(ds.x.values, [rec["x"] for rec in records + more])
    assert io.read_checkpoint(path)[1]["step"] == 9


def test_files_that_are_not_runs_are_refused_by_name(tmp_path, params, rng):
    text = tmp_path / "text.nc"
    text.write_text("hello")
    with pytest.raises(RunFileError, match="not a netCDF"):
        io.open_run(text)
    other = tmp_path / "other.nc"
    xr.Dataset({"a": ("t", np.arange(3.0))}).to_netcdf(other)
    with pytest.raises(RunFileError, match=FORMAT_ATTR):
        io.open_run(other)
    with pytest.raises(FileNotFoundError):
        io.read_checkpoint(tmp_path / "nothing.nc")
    path = tmp_path / "run.nc"
    write_run(path, params, rng, n=2, flush_every=1)
    with netCDF4.Dataset(path, "a") as nc:
        nc.setncattr(FORMAT_ATTR, FORMAT_VERSION + 1)
    with pytest.raises(RunFileError, match="format"):
        io.read_checkpoint(path)
    empty = tmp_path / "empty.nc"
    io.RunWriter(empty, params, make_static(rng)).close()
    with pytest.raises(RunFileError, match=r"missing variable.*phi.*no record"):
        io.open_run(empty)
    with pytest.raises(RunFileError, match="no checkpoint"):
        io.read_checkpoint(empty)


CHILD = textwrap.dedent("""
    import sys
    import numpy as np
    import sperm
    from sperm import io
    from flowviz.runfile.contract import TIME_SERIES

    def record(i):
        sizes = {"s": %(nf)d, "element": %(ne)d, "xyz": 3}
        return {v.name: np.full([sizes[d] for d in v.dims[1:]], float(i) + k)
                for k, v in enumerate(TIME_SERIES)}

    params = sperm.Params(Sp=4.0, mu_a=5820.0, Nf=%(nf)d, Nh=80)
    rng = np.random.default_rng(1)
    static = {"s": np.linspace(0, 1, %(nf)d), "s_weight": np.ones(%(nf)d),
              "head_vertices": np.zeros((%(nv)d, 3)),
              "head_triangles": np.zeros((%(ne)d, 3), np.int32), "head_area": np.ones(%(ne)d),
              "head_centroids": np.zeros((%(ne)d, 3))}
    w = io.RunWriter(sys.argv[1], params, static, overwrite=True)
    for i in range(100000):
        w.append(0.5 * i, record(i), {"i": np.int64(i), "state": np.full(%(nf)d, float(i))})
        w.flush()
        print(i + 1, flush=True)
""") % {"nf": NF, "ne": NE, "nv": NV}


def test_kill_9_at_any_moment_leaves_every_flushed_record(tmp_path):
    """A real writer process killed (SIGKILL) at random moments, mostly mid-flush: the
    file opens with xarray, holds every record reported flushed, each exact, and its
    checkpoint is that of its last record; writing can then resume."""
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    kill_rng = np.random.default_rng(7)
    for trial in range(5):
        path = tmp_path / f"killed{trial}.nc"
        proc = subprocess.Popen([sys.executable, str(script), str(path)],
                                stdout=subprocess.PIPE, text=True)
        flushed = int(proc.stdout.readline())  # first flush done: the writer is running
        time.sleep(kill_rng.uniform(0.0, 0.4))
        proc.send_signal(signal.SIGKILL)
        out, _ = proc.communicate()
        flushed = max([flushed, *map(int, out.split())])
        ds = xr.open_dataset(path)
        n = ds.sizes["time"]
        assert flushed <= n <= flushed + 1
        for k, v in enumerate(TIME_SERIES):
            values = ds[v.name].values.reshape(n, -1)
            np.testing.assert_array_equal(values, np.arange(n)[:, None] + float(k)
                                          + np.zeros_like(values))
        ds.close()
        params, ck = io.read_checkpoint(path)
        assert ck["i"] == n - 1
        np.testing.assert_array_equal(ck["state"], np.full(NF, float(n - 1)))
        static = {"s": np.linspace(0, 1, NF), "s_weight": np.ones(NF),
                  "head_vertices": np.zeros((NV, 3)), "head_triangles": np.zeros((NE, 3), np.int32),
                  "head_area": np.ones(NE), "head_centroids": np.zeros((NE, 3))}
        with io.RunWriter(path, params, static, resume=True) as w:
            rec = {name: np.asarray(value) * 0 + n for name, value in
                   make_record(np.random.default_rng(0)).items()}
            w.append(0.5 * n, rec, {"i": np.int64(n)})
        assert io.run_progress(path) == (n + 1, 0.5 * n)
        assert not [p for p in tmp_path.iterdir() if p.name.startswith(f".killed{trial}")]
