"""``sperm hysteresis`` (sperm.hysteresis): mu_a walked up then down, each point continued
from the final state of the one before, on a real dask LocalCluster; loop.nc over
(Sp, branch, mu_a); an interrupted loop resumes to the same files and the same loop.nc."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import xarray as xr

import sperm
from flowviz.runfile.contract import TIME_SERIES
from sperm import io
from sperm.cli import main
from sperm.hysteresis import (
    DRIFT_WARN,
    LOOP_METRICS,
    LOOP_NAME,
    hysteresis,
    point_file_name,
)
from sperm.simulation import Simulation
from sperm.sweeps import run_to

FIXED = {"Nf": 21, "Nh": 80, "dt": 2e-3, "save_every": 5, "perturbation": 0.05}
SMALL = ["--nf", "21", "--nh", "80", "--dt", "2e-3", "--save-every", "5",
         "--perturbation", "0.05"]
#: a coarse, short loop: 0.3 tau0 per point (too short for a beat: every point is
#: "incomplete", which is what the machinery must record)
LOOP = ["--mu-a", "5000:7000:1000", "--beats", "1", "--transient", "0.1", "--max-time", "0.3"]
MU = [5000.0, 6000.0, 7000.0]
#: (branch, mu_a) in the order walked, and the point each starts from
WALK = [("up", 5000.0), ("up", 6000.0), ("up", 7000.0), ("down", 6000.0), ("down", 5000.0)]


def same_files(a, b) -> None:
    """Two run files hold the same records, bit for bit."""
    with io.open_run(a) as x, io.open_run(b) as y:
        np.testing.assert_array_equal(x.time.values, y.time.values)
        for v in TIME_SERIES:
            np.testing.assert_array_equal(x[v.name].values, y[v.name].values, err_msg=v.name)


def test_loop_chain_files_table_and_resume_after_interruption(tmp_path, capsys):
    out = tmp_path / "loop"
    status = main(["hysteresis", "--Sp", "3,4", *LOOP, "--out", str(out), *SMALL,
                   "--no-progress", "--json"])
    printed = capsys.readouterr().out
    assert status == 0
    rows = json.loads(printed)
    assert len(rows) == 2 * 2 * 3
    assert {(r["Sp"], r["branch"], r["mu_a"]) for r in rows} == {
        (s, b, m) for s in (3.0, 4.0) for b in ("up", "down") for m in MU}
    assert all(r["status"] == "incomplete" and r["amplitude"] is None for r in rows)
    assert "0 of 1 whole beats by t = 0.3" in rows[0]["error"]

    ds = xr.load_dataset(out / LOOP_NAME)
    assert ds.amplitude.dims == ("Sp", "branch", "mu_a")
    assert list(ds.branch.values) == ["up", "down"]
    np.testing.assert_array_equal(ds.mu_a.values, MU)
    for name in (*LOOP_METRICS, "status", "error", "t_start", "t_reached", "file", "action"):
        assert name in ds, name
    assert ds.attrs["beats"] == 1
    assert ds.attrs["Nf"] == 21
    assert ds.frequency_hz.attrs["units"] == "Hz"
    assert ds.frequency_hz.attrs["tau0"] == ds.attrs["tau0"] == 0.04
    assert ds.attrs["command"].startswith("sperm hysteresis --Sp 3,4 --mu-a 5000,6000,7000 "
                                          "--beats 1 --transient 0.1 --max-time 0.3 "
                                          "--tau0 0.04 --out ")
    assert "--mu-a-rate" not in ds.attrs["command"]
    assert "--scheme sbdf3" in ds.attrs["command"]
    names = sorted(point_file_name(s, b, m) for s in (3.0, 4.0) for b, m in WALK)
    assert sorted(p.name for p in out.iterdir()) == sorted([*names, LOOP_NAME])

    # the chain: each point starts at the final record of the one before it
    for s in (3.0, 4.0):
        point = ds.sel(Sp=s)
        t_end = 0.0
        previous = None
        for branch, m in WALK:
            assert point.t_start.sel(branch=branch, mu_a=m) == pytest.approx(t_end)
            t_end += 0.3
            assert point.t_reached.sel(branch=branch, mu_a=m) == pytest.approx(t_end)
            attrs = io.read_attrs(out / point_file_name(s, branch, m))
            if previous is None:
                assert "continued_from" not in attrs
            else:
                assert attrs["continued_from"] == str(out.resolve() / previous)
                assert attrs["continued_from_time"] == pytest.approx(t_end - 0.3)
                assert attrs["continued_with"] == "checkpoint"
                assert attrs["continued_changes"] == "mu_a"
            previous = point_file_name(s, branch, m)
        top = point.sel(mu_a=7000.0)  # the down branch's top point is the up branch's
        assert str(top.file.sel(branch="down").item()) == point_file_name(s, "up", 7000.0)
    # the first point is the run from rest; the next one the continued run
    first = out / point_file_name(4.0, "up", 5000.0)
    params = sperm.Params(Sp=4.0, mu_a=5000.0, **FIXED)
    sperm.simulate(params, 0.3, output=tmp_path / "rest.nc", progress=False).close()
    same_files(first, tmp_path / "rest.nc")
    state = io.state_at(first)
    Simulation(params.replace(mu_a=6000.0), output=tmp_path / "next.nc", initial=state,
               progress=False).run(0.6).close()
    same_files(out / point_file_name(4.0, "up", 6000.0), tmp_path / "next.nc")

    # interrupted after the first point of each chain, the second killed mid-run: rerun
    kept = tmp_path / "kept"
    shutil.copytree(out, kept)
    for s in (3.0, 4.0):
        for branch, m in WALK[1:]:
            (out / point_file_name(s, branch, m)).unlink()
    (out / LOOP_NAME).unlink()
    second = out / point_file_name(4.0, "up", 6000.0)
    run_to(params.replace(mu_a=6000.0), second, 0.45, initial=io.state_at(first))
    assert io.run_progress(second)[1] == pytest.approx(0.45)
    again = hysteresis([3.0, 4.0], MU, out=out, params=FIXED, beats=1, transient=0.1,
                       max_time=0.3, progress=False)
    actions = again.action.sel(Sp=4.0)
    assert actions.sel(branch="up", mu_a=5000.0) == "complete"
    assert actions.sel(branch="up", mu_a=6000.0) == "resumed"
    assert actions.sel(branch="down", mu_a=5000.0) == "ran"
    for name in names:
        same_files(out / name, kept / name)
    reread = xr.load_dataset(out / LOOP_NAME)
    for name in ("t_start", "t_reached", *LOOP_METRICS):
        np.testing.assert_array_equal(reread[name].values, ds[name].values, err_msg=name)
    for name in ("status", "error", "file"):
        np.testing.assert_array_equal(reread[name].values, ds[name].values, err_msg=name)
    # a point file that started elsewhere is not taken for this loop's
    shutil.copyfile(kept / point_file_name(4.0, "up", 5000.0),
                    out / point_file_name(4.0, "down", 5000.0))
    moved = hysteresis([4.0], MU, out=out, params=FIXED, beats=1, transient=0.1,
                       max_time=0.3, progress=False)
    assert moved.amplitude.dims == ("branch", "mu_a")
    assert moved.status.sel(branch="down", mu_a=5000.0) == "failed"
    assert "started from rest, this loop starts it from" in str(
        moved.error.sel(branch="down", mu_a=5000.0).item())


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--mu-a", "6000", "--beats", "1"], "a loop needs at least 2 values"),
        (["--mu-a", "6000,7000", "--beats", "0"], "--beats = 0 must be an integer >= 1"),
        (["--mu-a", "6000,7000", "--max-time", "5"], "max_time = 5.0 must be a finite time > "
         "transient = 8"),
        (["--mu-a", "6000,7000", "--mu-a-rate", "10"], "--mu-a-rate: the loop sets mu_a"),
        (["--mu-a", "6000,x"], "--mu-a: 'x' is not a number"),
        (["--mu-a", "6000,7000", "--from", "{tmp}/none.nc"], "none.nc"),
        (["--mu-a", "6000,7000", "--nf", "5"], "Nf = 5 is outside its valid range"),
    ],
)
def test_bad_input_is_one_line_with_status_2(tmp_path, capsys, argv, message):
    argv = [a.format(tmp=tmp_path) for a in argv]
    status = main(["hysteresis", "--Sp", "4", "--out", str(tmp_path / "loop"), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert len(err) == 1, err
    assert message in err[0]
    assert not (tmp_path / "loop").exists()


@pytest.mark.slow
def test_a_beating_start_gives_analysed_points(beating_free_run, tmp_path):
    """From the beat of Sp = 4, mu_a = 5820 (Nf = 41, tests/conftest.py) the points beat:
    each runs until two whole beats are analysed, and loop.nc holds their metrics."""
    from conftest import BEATING_FREE

    fixed = {k: v for k, v in BEATING_FREE.items() if k not in ("Sp", "mu_a")}
    ds = hysteresis([4.0], [5820.0, 6500.0], out=tmp_path, params=fixed, beats=2,
                    transient=2.0, max_time=30.0, start=(beating_free_run, None),
                    progress=False)
    assert list(ds.status.values.ravel()) == ["ok"] * 4
    assert np.all(ds.n_beats.values >= 2)
    assert np.all(np.isfinite(ds.amplitude.values))
    assert np.all(ds.frequency.values > 0)
    # the first point continues the settled beat it starts from: no drift
    assert abs(float(ds.drift.sel(branch="up", mu_a=5820.0))) < DRIFT_WARN


def test_the_drift_sees_a_beat_that_has_not_settled(beating_free_run):
    """The beat from rest (Sp = 4, mu_a = 5820, Nf = 41) overshoots and settles: over its
    beats after t = 2 the amplitude still falls (measured -0.45 %), over those after
    t = 8 it has settled (-0.03 %, beat-to-beat scatter): amplitude_drift tells the
    beats that hold a transient from those that do not (docs/model.md §15.8)."""
    from sperm.analysis import amplitude_drift, analyze

    ds = xr.load_dataset(beating_free_run)
    early = analyze(ds, transient=2.0)
    late = analyze(ds, transient=8.0)
    assert early["n_beats"] >= 4
    assert late["n_beats"] >= 4
    drift_early = amplitude_drift(ds, early["t_start"], early["t_end"])
    drift_late = amplitude_drift(ds, late["t_start"], late["t_end"])
    assert drift_early < 0.0
    assert abs(drift_late) < 0.1 * DRIFT_WARN
    assert abs(drift_early) > 5 * abs(drift_late)
    assert np.isnan(amplitude_drift(ds, 0.0, 1.0))  # no whole beat: no drift


@pytest.mark.xfail(strict=False, raises=AssertionError,
                   reason="measured on the stored loop (gallery/data/loop_Sp4.nc, "
                   "Nf = 61, D = 3.33e-3): both branches leave mode 1 between mu_a = 10000 and "
                   "11000 and no mu_a holds both modes; the article's loop spans 5500-10000")
def test_the_stored_loop_at_sp_4_is_bistable():
    """The article's Fig. 5: at Sp = 4 the up branch keeps mode 1 to mu_a ~ 10000 and the
    down branch keeps mode 2 down to ~ 5500, so over 6000..10000 the two branches hold
    different modes and the mode-2 amplitude is lower. Read from the loop that
    ``sperm hysteresis`` wrote (the command is in gallery/plot_hysteresis.py)."""
    from pathlib import Path

    loop = xr.load_dataset(Path(__file__).resolve().parents[1] / "gallery" / "data"
                           / "loop_Sp4.nc")
    up = loop["mode"].sel(branch="up")
    down = loop["mode"].sel(branch="down")
    both = (up == 1.0) & (down == 2.0)
    assert int(both.sum()) >= 3, both.values
    assert float((loop.amplitude.sel(branch="up") - loop.amplitude.sel(branch="down"))
                 .where(both).min()) > 0.02


def test_a_failing_point_in_the_middle_of_a_chain(beating_free_run, tmp_path):
    """From the settled beat of Sp = 4, mu_a = 5820 (Nf = 41, tests/conftest.py, period
    2.95, amplitude 0.143 after t = 8), the loop mu_a = 5820, 1e5: the up point at 5820
    continues that beat and completes with its metrics in loop.nc; the top point at 1e5
    fails in the middle of the chain (the flagellum enters the head within 2 tau0);
    the down point at 5820 starts from the last
    point that did not fail (the up point's final record), not from the failed run, and
    completes with the same beat."""
    from conftest import BEATING_FREE

    from sperm.analysis import analyze

    fixed = {k: v for k, v in BEATING_FREE.items() if k not in ("Sp", "mu_a")}
    top = 1.0e5
    ds = hysteresis([4.0], [5820.0, top], out=tmp_path, params=fixed, beats=1,
                    transient=0.0, max_time=8.0, start=(beating_free_run, None),
                    progress=False)
    loop = xr.load_dataset(tmp_path / LOOP_NAME)
    beat = analyze(xr.load_dataset(beating_free_run), transient=8.0)
    up, down = loop.sel(branch="up", mu_a=5820.0), loop.sel(branch="down", mu_a=5820.0)
    for point in (up, down):
        assert str(point.status.item()) == "ok", str(point.error.item())
        for name in LOOP_METRICS:
            assert np.isfinite(float(point[name])), name
        # the same settled beat continued: its amplitude and period within 1 %
        assert float(point.amplitude) == pytest.approx(beat["amplitude"], rel=0.01)
        assert float(point.period) == pytest.approx(beat["period"], rel=0.01)
        assert float(point.n_beats) >= 1
        assert abs(float(point.drift)) < DRIFT_WARN
    # the failed point: recorded with its error, no metric, its records kept
    failed = loop.sel(branch="up", mu_a=top)
    assert str(failed.status.item()) == "failed"
    assert "SimulationError" in str(failed.error.item())
    assert "entered the head" in str(failed.error.item())
    assert all(np.isnan(float(failed[name])) for name in LOOP_METRICS)
    assert float(failed.t_start) == pytest.approx(float(up.t_reached))
    # stopped long before max_time = 8 (measured: 1.23 tau0 after its start)
    assert float(up.t_reached) < float(failed.t_reached) < float(up.t_reached) + 2.0
    assert str(loop.status.sel(branch="down", mu_a=top).item()) == "failed"
    # after it: the down point continues the up point at 5820, from its final record
    assert float(down.t_start) == pytest.approx(float(up.t_reached))
    attrs = io.read_attrs(tmp_path / point_file_name(4.0, "down", 5820.0))
    assert attrs["continued_from"] == str(tmp_path.resolve() / point_file_name(4.0, "up", 5820.0))
    assert attrs["continued_from_time"] == pytest.approx(float(up.t_reached))
    for name in ("status", "t_start", "t_reached", *LOOP_METRICS):
        np.testing.assert_array_equal(ds[name].values, loop[name].values, err_msg=name)
