"""Runs that survive (docs/model.md §12.3): a run stopped and resumed is the run that
was never stopped, whether it was stopped by its end time, Ctrl-C, SIGTERM or kill -9."""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from conftest import loaded_run

import sperm
from flowviz.runfile.contract import TIME_SERIES
from sperm import io
from sperm.sweeps import resume_run

SPERM = [sys.executable, "-c", "import sys; from sperm.cli import main; sys.exit(main())"]
#: a small free swimmer above the Hopf threshold: coarse grids, a few hundred steps
PARAMS = sperm.Params(Sp=4.0, mu_a=5820.0, Nf=21, Nh=80, dt=2e-3, save_every=5,
                      perturbation=0.05)
T_END = 0.6
OPTIONS = ["--Sp", "4", "--mu-a", "5820", "--nf", "21", "--nh", "80", "--dt", "2e-3",
           "--save-every", "5", "--perturbation", "0.05"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run to T_END (Python API), loaded into memory."""
    return loaded_run(tmp_path_factory, "ref", PARAMS, T_END)


def assert_same_run(path, reference, atol=1e-12):
    """Every saved variable of the run file equals the reference's (to atol)."""
    with io.open_run(path) as ds:
        assert ds.sizes["time"] == reference.sizes["time"]
        np.testing.assert_array_equal(ds.time.values, reference.time.values)
        worst = 0.0
        for v in TIME_SERIES:
            a, b = ds[v.name].values, reference[v.name].values
            assert a.shape == b.shape
            np.testing.assert_allclose(a, b, rtol=0, atol=atol, err_msg=v.name)
            worst = max(worst, float(np.max(np.abs(a - b), initial=0.0)))
    return worst


def test_run_has_the_expected_records(reference):
    n = round(T_END / (PARAMS.dt * PARAMS.save_every)) + 1
    assert reference.sizes["time"] == n
    np.testing.assert_allclose(reference.time.values,
                               np.arange(n) * PARAMS.dt * PARAMS.save_every, rtol=1e-12)


def test_stopped_at_half_and_resumed_is_the_uninterrupted_run(tmp_path, reference):
    path = tmp_path / "run.nc"
    sperm.simulate(PARAMS, T_END / 2, output=path, progress=False).close()
    n_half = io.run_progress(path)[0]
    assert 1 < n_half < reference.sizes["time"]
    assert resume_run(path, T_END, progress=False) == "resumed"
    assert assert_same_run(path, reference) == 0.0  # bit for bit
    assert resume_run(path, T_END, progress=False) == "complete"


def test_flushes_fall_on_chunk_boundaries_after_a_resume(tmp_path, reference, monkeypatch):
    """Stopped mid-chunk, a resumed run flushes at the file's chunk boundaries (the
    first one early), so that its flushes write whole chunks (docs/model.md §12.2);
    the run is still the uninterrupted one, bit for bit."""
    flushed = []
    flush = io.RunWriter.flush

    def counted(self):
        if self._pending:
            flushed.append((self.n_records, self.chunk_records))
        flush(self)

    monkeypatch.setattr(io.RunWriter, "flush", counted)
    path = tmp_path / "run.nc"
    sim = sperm.Simulation(PARAMS, output=path, flush_every=4, progress=False)
    sim.run(0.13)  # records at 0, 0.01, ..., 0.13: 14, two whole chunks and 2 more
    assert flushed == [(4, 4), (8, 4), (12, 4), (14, 4)]
    flushed.clear()
    sim.run(T_END)
    n = reference.sizes["time"]
    assert flushed == [(k, 4) for k in range(16, n, 4)] + [(n, 4)] * (n % 4 != 0)
    assert assert_same_run(path, reference) == 0.0


def wait_for_records(path: Path, n: int, proc, timeout=60.0) -> None:
    """Wait until the published run file holds at least ``n`` records."""
    start = time.monotonic()
    while time.monotonic() - start < timeout:
        assert proc.poll() is None, proc.communicate()
        try:
            if io.run_progress(path)[0] >= n:
                return
        except (OSError, ValueError):
            pass
        time.sleep(0.02)
    raise AssertionError(f"{path} did not reach {n} records")


def start_run(path: Path, t_end: float):
    return subprocess.Popen(
        [*SPERM, "run", *OPTIONS, "--t-end", str(t_end), "-o", str(path), "--flush-every", "1",
         "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


@pytest.mark.parametrize(("sig", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_and_sigterm_flush_and_print_the_resume_command(tmp_path, reference, sig, status):
    path = tmp_path / "run.nc"
    proc = start_run(path, T_END * 50)  # far beyond: it is stopped by the signal
    wait_for_records(path, 3, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == status, err
    assert signal.Signals(sig).name in err
    command = err.strip().splitlines()[-1].strip()
    assert command == f"sperm resume {shlex.quote(str(path))} --t-end {T_END * 50:.17g}"
    n = io.run_progress(path)[0]
    assert f"holds {n} records" in err
    assert 3 <= n < reference.sizes["time"]
    assert not (tmp_path / ".run.nc.shadow").exists()  # closed cleanly
    with io.open_run(path) as ds:
        np.testing.assert_array_equal(ds.x.values, reference.x.values[:n])
    # the printed command, to T_END instead, continues it into the uninterrupted run
    args = shlex.split(command)[1:]
    args[args.index("--t-end") + 1] = str(T_END)
    done = subprocess.run([*SPERM, *args, "--no-progress"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert assert_same_run(path, reference) == 0.0


def test_kill_9_mid_run_then_resume_from_the_last_complete_record(tmp_path, reference):
    """A real `sperm run` killed by SIGKILL at several moments (flushing every record,
    so that kills land in flushes too): the file opens, and `sperm resume` continues
    it into the uninterrupted run."""
    n_ref = reference.sizes["time"]
    for trial, records in enumerate((2, 9, 20)):
        path = tmp_path / f"killed{trial}.nc"
        proc = start_run(path, T_END)
        wait_for_records(path, records, proc)
        time.sleep(0.01 * trial)
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate()
        with xr.open_dataset(path) as ds:
            n = ds.sizes["time"]
            assert records <= n <= n_ref
            np.testing.assert_array_equal(ds.phi.values, reference.phi.values[:n])
        done = subprocess.run([*SPERM, "resume", str(path), "--t-end", str(T_END),
                               "--no-progress"], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        assert assert_same_run(path, reference) == 0.0
        assert sorted(p.name for p in tmp_path.iterdir() if f"killed{trial}" in p.name) == [
            path.name]


def test_resume_of_a_complete_run_does_nothing(tmp_path, reference):
    path = tmp_path / "run.nc"
    sperm.simulate(PARAMS, T_END, output=path, progress=False).close()
    before = path.read_bytes()
    done = subprocess.run([*SPERM, "resume", str(path), "--t-end", str(T_END)],
                          capture_output=True, text=True)
    assert done.returncode == 0
    assert "already at t_end" in done.stdout
    assert path.read_bytes() == before
    bad = subprocess.run([*SPERM, "resume", str(tmp_path / "none.nc"), "--t-end", "1"],
                         capture_output=True, text=True)
    assert bad.returncode == 2
    assert "none.nc" in bad.stderr
