"""Continuation (``Simulation(initial=sperm.io.state_at(...))``, ``sperm run --from``) and
the ramp of mu_a in time (``Params.mu_a_rate``): a run continued from the last record with
unchanged parameters is the uninterrupted run; from another record it starts at that
record's state and time; the ramp is exactly the plain run where it is off, its records
carry the mu_a in force, its step budget stays exact, and it resumes exactly."""

from __future__ import annotations

import numpy as np
import pytest

import sperm
from flowviz.runfile.contract import TIME_SERIES
from sperm import dynein, flagellum, io
from sperm.cli import main
from sperm.params import ParameterError
from sperm.simulation import Simulation
from sperm.sweeps import resume_run

#: the small free swimmer of tests/test_resume.py
PARAMS = sperm.Params(Sp=4.0, mu_a=5820.0, Nf=21, Nh=80, dt=2e-3, save_every=5,
                      perturbation=0.05)
T_END = 0.6
INTERVAL = PARAMS.dt * PARAMS.save_every
#: a fast ramp (so that a wrong mu_a would show): 5820 -> 4000 over t = 0.1..0.28
RAMP = PARAMS.replace(mu_a_rate=-1e4, mu_a_end=4000.0, mu_a_t0=0.1)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The uninterrupted run to T_END and the same run stopped at T_END / 2 (files)."""
    d = tmp_path_factory.mktemp("continuation")
    sperm.simulate(PARAMS, T_END, output=d / "full.nc", progress=False).close()
    sperm.simulate(PARAMS, T_END / 2, output=d / "half.nc", progress=False).close()
    with io.open_run(d / "full.nc") as ds:
        full = ds.load()
    return d, full


def assert_tail_equal(ds, reference):
    """Every variable of ``ds`` equals the last records of ``reference``, bit for bit."""
    n = ds.sizes["time"]
    np.testing.assert_array_equal(ds.time.values, reference.time.values[-n:])
    for v in TIME_SERIES:
        np.testing.assert_array_equal(ds[v.name].values, reference[v.name].values[-n:],
                                      err_msg=v.name)



def assert_starts_at(ds, full, k):
    """The continued run's first record is record k of the run it continues: every state
    variable, but for the tip value of phi (and x), set again so that the discrete
    phi_s(1) is 0 (a round-off change)."""
    for name in ("n_plus", "n_minus", "head_center", "head_angle", "active_work",
                 "dissipated_work"):
        np.testing.assert_array_equal(ds[name].values[0], full[name].values[k], err_msg=name)
    for name in ("phi", "x"):
        np.testing.assert_array_equal(ds[name].values[0, :-1], full[name].values[k, :-1])
        np.testing.assert_allclose(ds[name].values[0, -1], full[name].values[k, -1], rtol=0,
                                   atol=1e-12)

def test_continued_from_the_last_record_with_unchanged_params_is_the_uninterrupted_run(
        runs, capsys):
    d, full = runs
    state = io.state_at(d / "half.nc")
    assert state.time == pytest.approx(T_END / 2)
    assert state.record == round(T_END / 2 / INTERVAL)
    assert state.checkpoint is not None
    sim = Simulation(PARAMS, output=d / "api.nc", initial=state, progress=False)
    with sim.run(T_END) as ds:
        assert ds.time.values[0] == state.time  # the clock continues from the origin's time
        assert ds.sizes["time"] == full.sizes["time"] - state.record
        assert_tail_equal(ds, full)
        assert ds.attrs["continued_from"] == str(d / "half.nc")
        assert ds.attrs["continued_from_time"] == state.time
        assert ds.attrs["continued_from_record"] == state.record
        assert ds.attrs["continued_with"] == "checkpoint"
        assert ds.attrs["continued_changes"] == ""
    # the command line: the origin's parameters are the defaults
    status = main(["run", "--from", str(d / "half.nc"), "--t-end", str(T_END), "-o",
                   str(d / "cli.nc"), "--no-progress"])
    assert status == 0, capsys.readouterr().err
    with io.open_run(d / "cli.nc") as ds:
        assert sperm.Params.from_attrs(ds.attrs) == PARAMS
        assert_tail_equal(ds, full)
    # a continued run resumes like any other: stopped half-way, then resumed
    sim = Simulation(PARAMS, output=d / "resumed.nc", initial=state, progress=False)
    sim.run(0.45).close()
    assert resume_run(d / "resumed.nc", T_END, progress=False) == "resumed"
    with io.open_run(d / "resumed.nc") as ds:
        assert_tail_equal(ds, full)
        assert ds.attrs["continued_from_time"] == state.time


def test_continued_from_a_middle_record_starts_at_its_state_and_time(runs):
    d, full = runs
    k = 17
    t_k = float(full.time.values[k])
    state = io.state_at(d / "half.nc", t_k)
    assert state.record == k
    assert state.checkpoint is None
    other = PARAMS.replace(mu_a=6500.0)
    ds = Simulation(other, initial=state, progress=False).run(t_k + 10 * INTERVAL)
    np.testing.assert_allclose(ds.time.values, t_k + np.arange(11) * INTERVAL, rtol=0,
                               atol=1e-12)
    assert_starts_at(ds, full, k)
    np.testing.assert_array_equal(ds.mu_a.values, 6500.0)
    assert ds.attrs["continued_with"] == "state"
    assert ds.attrs["continued_changes"] == "mu_a"
    assert ds.attrs["continued_from_mu_a"] == 5820.0
    assert ds.attrs["continued_from_time"] == t_k
    # with unchanged parameters a fresh start from the state stays on the same run
    # (only the first steps differ: one level of history, self-consistent u^d)
    same = Simulation(PARAMS, initial=state, progress=False).run(t_k + 10 * INTERVAL)
    ref = full.phi.values[k:k + 11]
    assert np.abs(same.phi.values - ref).max() < 1e-3 * np.abs(ref).max()
    assert np.abs(ds.phi.values - ref).max() > 1e-3 * np.abs(ref).max()  # mu_a matters


def run_cli(capsys, *argv):
    status = main([str(a) for a in argv])
    return status, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize(
    ("tail", "message"),
    [
        (["--from", "{d}/half.nc:0.123"], "no record at t = 0.123: the nearest records are "
         "t = 0.12 (record 12) and t = 0.13 (record 13)"),
        (["--from", "{d}/half.nc:7"], "the nearest record is t = 0.3 (record 30)"),
        (["--from", "{d}/none.nc"], "none.nc"),
        (["--from", "{d}/half.nc", "--nf", "31"], "Nf = 31"),
        (["--from", "{d}/half.nc:0.1", "--t-end", "0.05"], "must be after the start t = 0.1"),
        (["--from", "{d}/half.nc", "-o", "{d}/half.nc", "--overwrite"], "is the --from file"),
        (["--from", "{d}/half.nc", "--mu-a-rate", "100"], "mu_a_rate = 100.0 needs mu_a_end"),
    ],
)
def test_from_errors_are_one_line_and_leave_no_file(runs, capsys, tail, message):
    d, _ = runs
    argv = ["run", "--t-end", "1", "-o", str(d / "bad.nc"), "--no-progress"]
    argv += [a.format(d=d) for a in tail]
    before = (d / "half.nc").read_bytes()
    status, err = run_cli(capsys, *argv)
    assert status == 2
    assert len(err) == 1, err
    assert message in err[0]
    assert not (d / "bad.nc").exists()
    assert (d / "half.nc").read_bytes() == before


def test_nf_must_match_in_the_api(runs):
    d, _ = runs
    with pytest.raises(ValueError, match=r"Nf = 21\).*with Nf = 31"):
        Simulation(PARAMS.replace(Nf=31), initial=io.state_at(d / "half.nc"), progress=False)


# -- the ramp of mu_a -----------------------------------------------------------------------
def test_ramp_parameters_are_validated_and_give_the_time_law():
    assert RAMP.mu_a_at(0.0) == RAMP.mu_a_at(0.1) == 5820.0
    assert RAMP.mu_a_at(0.15) == pytest.approx(5820.0 - 500.0)
    assert RAMP.mu_a_at(0.2819) == pytest.approx(4001.0)
    assert RAMP.mu_a_at(0.3) == RAMP.mu_a_at(1e3) == 4000.0
    assert PARAMS.mu_a_at(1e3) == 5820.0
    up = PARAMS.replace(mu_a_rate=100.0, mu_a_end=16000.0)
    assert up.mu_a_at(50.0) == pytest.approx(10820.0)
    assert up.mu_a_at(500.0) == 16000.0
    assert up.at_time(50.0) == PARAMS.replace(mu_a=up.mu_a_at(50.0))
    cases = [
        (dict(mu_a_rate=100.0), "mu_a_rate = 100.0 needs mu_a_end"),
        (dict(mu_a_end=7000.0), "mu_a_end = 7000.0 needs a ramp"),
        (dict(mu_a_rate=100.0, mu_a_end=5000.0), "must lie above mu_a = 5820.0"),
        (dict(mu_a_rate=-100.0, mu_a_end=7000.0), "must lie below mu_a = 5820.0"),
        (dict(mu_a_rate=-100.0, mu_a_end=-1.0), "mu_a_end = -1.0 is outside its valid range"),
        (dict(mu_a_rate=float("inf"), mu_a_end=7000.0), "mu_a_rate must be finite"),
        (dict(mu_a_t0=-1.0), "mu_a_t0 = -1.0 is outside its valid range"),
    ]
    for changes, message in cases:
        with pytest.raises(ParameterError, match=message):
            PARAMS.replace(**changes)
    # recorded in the attributes and read back (mu_a_end only where there is a ramp)
    assert sperm.Params.from_attrs(RAMP.to_attrs()) == RAMP
    assert "mu_a_end" not in PARAMS.to_attrs()
    assert PARAMS.to_attrs()["mu_a_rate"] == 0.0


def test_a_ramp_that_has_not_started_is_the_plain_run_and_records_carry_mu_a():
    t_end = 0.3
    later = PARAMS.replace(mu_a_rate=-1e4, mu_a_end=4000.0, mu_a_t0=5.0)  # after t_end
    plain = sperm.simulate(PARAMS, t_end, progress=False)
    waiting = sperm.simulate(later, t_end, progress=False)
    for v in TIME_SERIES:
        np.testing.assert_array_equal(waiting[v.name].values, plain[v.name].values,
                                      err_msg=v.name)
    explicit = sperm.simulate(PARAMS.replace(mu_a_rate=0.0), t_end, progress=False)
    np.testing.assert_array_equal(explicit.phi.values, plain.phi.values)
    np.testing.assert_array_equal(plain.mu_a.values, 5820.0)
    ramp = sperm.simulate(RAMP, t_end, progress=False)
    expected = [RAMP.mu_a_at(t) for t in ramp.time.values]
    np.testing.assert_array_equal(ramp.mu_a.values, expected)
    assert ramp.mu_a.values[0] == 5820.0
    assert ramp.mu_a.values[-1] == 4000.0
    before = ramp.time.values <= 0.1
    np.testing.assert_array_equal(ramp.phi.values[before], plain.phi.values[before])
    assert np.abs(ramp.phi.values[-1] - plain.phi.values[-1]).max() > 1e-3


def test_the_step_budget_of_a_ramp_is_exact():
    """In the ramp, a step's powers and its moment balance use the same mu_a: the discrete
    identity P_a - P_N = dE'/dt (docs/model.md §8b) holds to round-off for the step's
    rates; with P_a of the initial mu_a it would be off by (mu_a(t) - mu_a) / mu_a."""
    sim = Simulation(RAMP, progress=False)
    sim.run(0.2)
    sw = sim.swimmer
    assert sw.mu_a == RAMP.mu_a_at(0.2)
    assert sw.mu_a < 5820.0 - 800.0
    sol = sw.last_solution
    p_a, _ = sw.last_powers
    phi_new = sw.unpack(sim.stepper.y)[0]
    delta_dot = dynein.sliding_rate(sol.phi_dot)
    w = sw.energy_weight
    p_n = -float(w @ (sol.normal_force * delta_dot))
    de_dt = -float(w @ (flagellum.second_derivative(RAMP.Nf)(phi_new) * delta_dot))
    assert abs(p_a - p_n - de_dt) < 1e-9 * abs(p_a)


def test_a_ramp_resumes_exactly_and_continues_from_the_cli(tmp_path, capsys):
    full = sperm.simulate(RAMP, 0.3, output=tmp_path / "full.nc", progress=False).load()
    sperm.simulate(RAMP, 0.15, output=tmp_path / "part.nc", progress=False).close()
    assert resume_run(tmp_path / "part.nc", 0.3, progress=False) == "resumed"
    with io.open_run(tmp_path / "part.nc") as ds:
        assert_tail_equal(ds, full)
    # a ramp given with --from starts at the --from time (the origin's clock)
    # from the activity in force there (4820)
    status = main(["run", "--from", f"{tmp_path / 'full.nc'}:0.2", "--mu-a-rate", "2e3",
                   "--mu-a-end", "5000", "--t-end", "0.26", "-o", str(tmp_path / "up.nc"),
                   "--no-progress"])
    assert status == 0, capsys.readouterr().err
    with io.open_run(tmp_path / "up.nc") as ds:
        p = sperm.Params.from_attrs(ds.attrs)
        assert p.mu_a == pytest.approx(4820.0) == float(full.mu_a.sel(time=0.2))
        assert (p.mu_a_rate, p.mu_a_end, p.mu_a_t0) == (2e3, 5000.0, pytest.approx(0.2))
        assert ds.attrs["continued_changes"] == "mu_a,mu_a_rate,mu_a_end,mu_a_t0"
        assert ds.attrs["continued_from_mu_a"] == 5820.0
        assert ds.attrs["continued_from_mu_a_end"] == 4000.0
        np.testing.assert_allclose(ds.mu_a.values, p.mu_a + 2e3 * (ds.time.values - 0.2),
                                   rtol=1e-12)
        assert ds.mu_a.values[-1] > 4900.0
    # --mu-a-rate 0 ends the origin's ramp: a plain run at --mu-a
    status = main(["run", "--from", str(tmp_path / "full.nc"), "--mu-a-rate", "0", "--mu-a",
                   "4500", "--t-end", "0.34", "-o", str(tmp_path / "flat.nc"), "--no-progress"])
    assert status == 0, capsys.readouterr().err
    with io.open_run(tmp_path / "flat.nc") as ds:
        assert sperm.Params.from_attrs(ds.attrs) == PARAMS.replace(mu_a=4500.0)
        assert ds.attrs["continued_with"] == "checkpoint"
        np.testing.assert_array_equal(ds.mu_a.values, 4500.0)


def test_continued_with_another_scheme_starts_at_the_state_and_records_the_scheme(
        runs, tmp_path, capsys):
    """``--from`` an SBDF3 run with ``--scheme sbdf2``: the origin's checkpoint (SBDF3
    history) is not taken over, the run starts from the last record's state (continued
    with "state", the change "scheme" recorded, the file's scheme sbdf2), its first
    record is the origin's state, the start-up from one level of history stays on the
    uninterrupted SBDF3 run (which the SBDF3 continuation from the same record repeats
    bit for bit; measured: phi within 1.4e-4 of its peak over the 30 records to T_END,
    the second-order scheme's own error) without being it, and the
    continued SBDF2 run resumes exactly from its own (SBDF2) checkpoint."""
    d, full = runs
    state = io.state_at(d / "half.nc")
    out = tmp_path / "sbdf2.nc"
    status = main(["run", "--from", str(d / "half.nc"), "--scheme", "sbdf2", "--t-end",
                   str(T_END), "-o", str(out), "--no-progress"])
    assert status == 0, capsys.readouterr().err
    with io.open_run(out) as ds:
        ds = ds.load()
    assert ds.attrs["scheme"] == "sbdf2"
    assert sperm.Params.from_attrs(ds.attrs) == PARAMS.replace(scheme="sbdf2")
    assert ds.attrs["continued_with"] == "state"
    assert ds.attrs["continued_changes"] == "scheme"
    assert ds.attrs["continued_from_time"] == state.time
    np.testing.assert_array_equal(ds.time.values, full.time.values[state.record:])
    k = state.record
    assert_starts_at(ds, full, k)
    ref = full.phi.values[k:]
    gap = np.abs(ds.phi.values - ref).max() / np.abs(ref).max()
    sbdf3 = Simulation(PARAMS, initial=io.state_at(d / "half.nc", state.time),
                       progress=False).run(T_END)
    np.testing.assert_array_equal(sbdf3.phi.values, ref)  # its checkpoint: exact
    assert 0.0 < gap < 5e-4, gap
    # the SBDF2 run's own checkpoint: stopped half-way and resumed, it is the same run
    part = tmp_path / "part.nc"
    Simulation(PARAMS.replace(scheme="sbdf2"), output=part, initial=state,
               progress=False).run(0.45).close()
    assert resume_run(part, T_END, progress=False) == "resumed"
    with io.open_run(part) as again:
        assert io.read_attrs(part)["continued_with"] == "state"
        assert_tail_equal(again, ds)
