"""(Sp, mu_a) sweeps on a real dask LocalCluster (docs/model.md §12.4): a summary over
(Sp, mu_a), failures recorded not fatal, restartable, and a killed worker costs a retry."""

from __future__ import annotations

import math
import os
import signal
import threading
import time

import numpy as np
import pytest
import xarray as xr

import sperm
from flowviz.runfile.contract import TIME_SERIES
from sperm import io
from sperm.cli import main
from sperm.sweeps import SUMMARY_NAME, run_file_name

FIXED = {"Nf": 21, "Nh": 80, "dt": 2e-3, "save_every": 5, "perturbation": 0.05}


def test_sweep_summary_failures_and_restart(tmp_path, capsys):
    """2 x 2 grid plus a bad point (mu_a < 0): every good run is a complete run file equal
    to the same run made alone; the summary holds sperm.analyze of each file; the bad
    point is recorded as failed with its message; a second sweep only reads."""
    out = tmp_path / "sweep"
    status = main(["sweep", "--Sp", "3,4", "--mu-a=-1,5820", "--t-end", "0.1",
                   "--out", str(out), "--nf", "21", "--nh", "80", "--dt", "2e-3",
                   "--save-every", "5", "--perturbation", "0.05", "--workers", "2",
                   "--tau0", "0.05", "--no-progress"])
    printed = capsys.readouterr().out
    assert status == 0
    assert "4 runs, 2 ok, 2 failed" in printed
    ds = xr.open_dataset(out / SUMMARY_NAME).load()
    for name in ("frequency_hz", "dominant_frequency_hz"):
        assert ds[name].attrs["units"] == "Hz", name
        assert ds[name].attrs["tau0"] == 0.05, name
    assert ds.attrs["tau0"] == 0.05
    assert ds.attrs["command"].startswith("sperm sweep --Sp 3,4 --mu-a=-1,5820 --t-end 0.1 "
                                          "--tau0 0.05 --out ")
    assert ds.frequency.dims == ("Sp", "mu_a")
    np.testing.assert_array_equal(ds.Sp.values, [3.0, 4.0])
    np.testing.assert_array_equal(ds.mu_a.values, [-1.0, 5820.0])
    assert list(ds.status.values[:, 0]) == ["failed", "failed"]
    assert all("mu_a = -1.0 is outside its valid range" in e for e in ds.error.values[:, 0])
    assert list(ds.status.values[:, 1]) == ["ok", "ok"]
    for key in ("oscillating", "frequency", "amplitude", "speed", "period", "mode",
                "efficiency", "energy_residual", "t_reached"):
        assert key in ds
    for i, sp in enumerate((3.0, 4.0)):
        path = out / run_file_name(sp, 5820.0)
        params = sperm.Params(Sp=sp, mu_a=5820.0, **FIXED)
        alone = sperm.simulate(params, 0.1, progress=False)
        with io.open_run(path) as run:
            for v in TIME_SERIES:
                np.testing.assert_array_equal(run[v.name].values, alone[v.name].values)
            metrics = sperm.analyze(run, tau0=0.05)
        for key, value in metrics.items():
            stored = ds[key].values[i, 1]
            if isinstance(value, float) and math.isnan(value):
                assert np.isnan(stored), key
            else:
                assert stored == value, key
        assert ds.t_reached.values[i, 1] == pytest.approx(0.1)
        assert ds.action.values[i, 1] == "ran"
    assert not (out / run_file_name(3.0, -1.0)).exists()
    # restart: complete runs are left alone (same bytes) and summarised again
    stamp = {p.name: p.read_bytes() for p in out.glob("Sp*.nc")}
    again = sperm.sweep([3.0, 4.0], [-1.0, 5820.0], t_end=0.1, out=out, params=FIXED,
                        progress=False)
    assert list(again.action.values[:, 1]) == ["complete", "complete"]
    assert {p.name: p.read_bytes() for p in out.glob("Sp*.nc")} == stamp
    np.testing.assert_array_equal(again.frequency.values, ds.frequency.values)


def test_a_killed_worker_costs_only_a_retry(tmp_path):
    """SIGKILL one worker process of a 2-worker LocalCluster while it runs: the nanny
    restarts it, dask resubmits the task, the run resumes from its file, and the
    summary is complete with each run equal to the run made alone."""
    from dask.distributed import Client, LocalCluster

    out = tmp_path / "sweep"
    t_end = 0.4
    points = [(4.0, 5000.0), (4.0, 5820.0)]
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        killed = {}

        def kill_a_busy_worker():
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and not killed:
                for path in out.glob("Sp*.nc"):
                    try:
                        n = io.run_progress(path)[0]
                    except (OSError, ValueError):
                        continue
                    running = [w for w, keys in client.processing().items()
                               if any(path.name in str(k) for k in keys)]
                    if n >= 5 and running:
                        for pid in client.run(os.getpid, workers=running[:1]).values():
                            os.kill(pid, signal.SIGKILL)
                            killed[path.name] = pid
                        return
                time.sleep(0.05)

        killer = threading.Thread(target=kill_a_busy_worker)
        killer.start()
        ds = sperm.sweep([4.0], [5000.0, 5820.0], t_end=t_end, out=out,
                         params={**FIXED, "save_every": 2}, scheduler=cluster.scheduler_address,
                         progress=False, flush_every=1)
        killer.join()
    assert killed, "no worker was killed"
    assert list(ds.status.values.ravel()) == ["ok", "ok"]
    for j, mu in enumerate(ds.mu_a.values):  # the killed run resumed from its file
        if run_file_name(4.0, mu) in killed:
            assert ds.action.values[0, j] == "resumed"
    assert np.all(ds.t_reached.values == pytest.approx(t_end))
    for sp, mu in points:
        alone = sperm.simulate(sperm.Params(Sp=sp, mu_a=mu, **{**FIXED, "save_every": 2}),
                               t_end, progress=False)
        with io.open_run(out / run_file_name(sp, mu)) as run:
            for v in TIME_SERIES:
                np.testing.assert_array_equal(run[v.name].values, alone[v.name].values)


def test_the_frequency_in_hz_carries_its_tau0(beating_tethered_run, tmp_path):
    """A sweep point's frequency_hz is frequency / tau0 at the tau0 it was given (the
    2019 article's 50 ms, the 2023 article's 40 ms), and records that tau0."""
    import shutil

    from sperm.sweeps import _summary, run_point

    path = tmp_path / "point.nc"
    shutil.copy(beating_tethered_run, path)
    params, _ = io.read_checkpoint(path)
    t_end = float(io.run_progress(path)[1])
    got = {tau0: run_point(params.to_dict(), str(path), t_end, tau0=tau0)
           for tau0 in (0.04, 0.05)}
    assert all(g["action"] == "complete" and g["oscillating"] for g in got.values())
    assert got[0.04]["frequency"] == got[0.05]["frequency"] > 0
    for tau0, g in got.items():
        assert g["tau0"] == tau0
        assert g["frequency_hz"] == pytest.approx(g["frequency"] / tau0, rel=1e-15)
        assert g["dominant_frequency_hz"] == pytest.approx(g["dominant_frequency"] / tau0,
                                                           rel=1e-15)
    assert got[0.04]["frequency_hz"] / got[0.05]["frequency_hz"] == pytest.approx(1.25)
    ds = _summary([params.Sp], [params.mu_a], {(params.Sp, params.mu_a): got[0.05]},
                  {"tau0": 0.05})
    assert ds.frequency_hz.attrs["units"] == "Hz"
    assert ds.frequency_hz.attrs["tau0"] == 0.05
    assert ds.frequency_hz.item() == got[0.05]["frequency_hz"]
