"""The run loop (sperm.simulation): convergence of full nonlinear runs, beating and
swimming above the onset, the energy budget over a beat, checkpoints, bad input
and the blow-up guard (docs/model.md sections 8, 8b)."""

from __future__ import annotations

import numpy as np
import pytest

import sperm
from flowviz.runfile.contract import check_run
from flowviz.runfile.periodic import detect_period
from sperm import ParameterError, Params
from sperm.simulation import Simulation, SimulationError

BEAT = Params(Sp=4, mu_a=5820, Nf=31, Nh=80, dt=1e-3, save_every=10, hydrodynamics="local")


def _phi_at(p: Params, t_end: float) -> np.ndarray:
    return Simulation(p, progress=False).run(t_end).phi.values[-1]


@pytest.mark.parametrize(("hydrodynamics", "scheme", "order", "lag_steps"),
                         [("nonlocal", "sbdf2", 2, 0), ("nonlocal", "sbdf2", 2, 4),
                          ("nonlocal", "sbdf1", 1, 0), ("local", "sbdf2", 2, 0),
                          ("nonlocal", "sbdf3", 2, 0), ("nonlocal", "sbdf3", 2, 4)])
def test_time_convergence_of_the_nonlinear_run(hydrodynamics, scheme, order, lag_steps):
    """phi(t = 0.4) for dt, dt/2, dt/4: successive differences fall by 2^order; with
    the multirate lag (docs/model.md §8.7) evaluated every lag_steps steps too (fixed
    intervals, lag_tol = 0, so that the lag's interval scales with dt). SBDF3 is of
    order 2 here: its lag is extrapolated linearly and, at fixed steps, its SBDF1 start
    step is as long as the others (docs/model.md §8.2)."""
    p = Params(Sp=4, mu_a=5820, Nf=31, Nh=80, perturbation=0.2, hydrodynamics=hydrodynamics,
               scheme=scheme, save_every=25, tol=0.0, lag_tol=0.0)
    phis = [_phi_at(p.replace(dt=dt, lag_interval=lag_steps * dt), 0.4)
            for dt in (4e-3, 2e-3, 1e-3)]
    e1 = np.abs(phis[0] - phis[1]).max()
    e2 = np.abs(phis[1] - phis[2]).max()
    observed = np.log2(e1 / e2)
    assert order - 0.2 < observed < order + 0.3, (observed, e1, e2)


def test_space_convergence_of_the_nonlinear_run():
    """phi(t = 0.2) on Nf = 41, 81, 161 at the common points: differences fall by 4.

    With the default motor diffusion the motors have boundary layers of width
    sqrt(D / k) ~ 0.02 at the no-flux ends, which Nf = 21 does not resolve (observed
    order 1.66 on 21, 41, 81; 1.78 on 41, 81, 161)."""
    p = Params(Sp=4, mu_a=5820, Nh=80, perturbation=0.2, dt=5e-4, save_every=100,
               hydrodynamics="local", tol=0.0)
    phis = [_phi_at(p.replace(Nf=nf), 0.2)[:: (nf - 1) // 20] for nf in (41, 81, 161)]
    e1 = np.abs(phis[0] - phis[1]).max()
    e2 = np.abs(phis[1] - phis[2]).max()
    observed = np.log2(e1 / e2)
    assert 1.7 < observed < 2.5, (observed, e1, e2)


# -- spontaneous beating above the onset ------------------------------------------------------
@pytest.fixture(scope="module")
def beating():
    return sperm.simulate(BEAT, 15.0, progress=False)


def _late(ds, fraction=0.5):
    return ds.isel(time=slice(int(fraction * ds.sizes["time"]), None))


def _wave_slope(ds) -> float:
    """d(phase)/ds of the dominant temporal Fourier mode of phi - phi(0): < 0 base to tip."""
    late = _late(ds)
    shape = late.phi.values - late.phi.values[:, :1]
    spectrum = np.fft.rfft(shape - shape.mean(axis=0), axis=0)
    k = 1 + np.argmax(np.abs(spectrum[1:]).sum(axis=1))
    phase = np.unwrap(np.angle(spectrum[k]))
    s = ds.s.values
    inner = (s > 0.2) & (s < 0.9)
    return float(np.polyfit(s[inner], phase[inner], 1)[0])


def test_free_swimmer_beats_and_swims_head_first(beating):
    late = _late(beating)
    bend = late.phi.values[:, -1] - late.phi.values[:, 0]
    assert np.ptp(bend) > 1.0  # a large spontaneous beat from a 1e-3 perturbation
    assert _wave_slope(beating) < -1.0  # waves travel from base to tip
    t = late.time.values
    centre = late.head_center.values
    velocity = (centre[-1] - centre[0]) / (t[-1] - t[0])
    assert np.linalg.norm(velocity) > 0.01
    axis = np.mean(late.x.values[:, -1] - late.x.values[:, 0], axis=0)
    assert velocity @ axis < 0  # the head leads


def test_energy_budget_over_a_beat(beating):
    """W_a - W_d over one period equals E(end) - E(start), Eq. (eq:budget), to 3 % of W_a.

    The works are those the run accumulates step by step (docs/model.md §8b), so the
    saved samples' quadrature does not enter; what remains is the O(ds^2) gap between
    the power of the moment balance and the power on the fluid, about 2 % at Nf = 31
    (1.11 % at Nf = 41 and 0.53 % at 61, docs/model.md §8b)."""
    late = _late(beating)
    t = late.time.values
    period = detect_period(t, late.bending_energy.values)
    first, last = 0, int(np.searchsorted(t, t[0] + period))
    w_a = late.active_work.values[last] - late.active_work.values[first]
    w_d = late.dissipated_work.values[last] - late.dissipated_work.values[first]
    energy = late.bending_energy.values
    balance = w_a - w_d - (energy[last] - energy[first])
    assert w_a > 0
    assert abs(balance) < 0.03 * w_a, (balance, w_a, period)
    assert np.all(late.dissipation.values > 0)  # dissipation is positive (Stokes flow)


def test_tethered_flagellum_beats_without_swimming():
    ds = sperm.simulate(BEAT.replace(base="clamped", save_every=20), 12.0, progress=False)
    late = _late(ds)
    assert np.ptp(late.phi.values[:, -1]) > 1.0
    assert np.all(ds.head_center.values == ds.head_center.values[0])
    assert np.all(ds.base_velocity.values == 0.0)
    assert np.all(ds.f_head.values == 0.0)
    assert _wave_slope(ds) < -1.0
    # the tether holds a nonzero mean force on the fluid (the thrust)
    thrust = np.einsum("tsk,s->k", late.f_flagellum.values, ds.s_weight.values) / late.sizes["time"]
    assert abs(thrust[0]) > 1.0


@pytest.mark.slow
def test_nonlocal_swimmer_beats_and_swims():
    """Defaults but Nf = 51: nonlocal slender body + BEM head, Sp = 4, mu_a = 5820 (~2 min)."""
    ds = sperm.simulate(Params(Sp=4, mu_a=5820, Nf=51, save_every=20), 20.0, progress=False)
    late = _late(ds)
    assert np.ptp(late.phi.values[:, -1] - late.phi.values[:, 0]) > 1.0
    assert _wave_slope(ds) < -1.0
    t = late.time.values
    velocity = (late.head_center.values[-1] - late.head_center.values[0]) / (t[-1] - t[0])
    assert np.linalg.norm(velocity) > 0.01


# -- the run file, checkpoints and the contract ------------------------------------------------
def test_multirate_lag_keeps_the_beat(beating_free_run):
    """u^d at the default adaptive lag intervals (lag_tol = 0.2, at most lag_interval =
    1e-2) instead of after every step: the coarse beat of Sp = 4, mu_a = 5820
    (tests/conftest.py BEATING_FREE) keeps its period, amplitude and speed over t = 6..14
    (measured: +0.0054 %, +0.0064 %, +0.28 %; bounds 0.03 %, 0.03 %, 0.5 %; docs/model.md
    §8.7: 0.15 % at Nf = 101, Nh = 320, against tol / 10), with
    u^d evaluated after fewer than a quarter of the steps, and no interval longer than
    lag_interval."""
    import xarray as xr

    from sperm.analysis import analyze
    from tests.conftest import BEATING_FREE

    with xr.open_dataset(beating_free_run) as ds:
        multirate = analyze(ds.sel(time=slice(None, 14.0)).load(), transient=6.0)
        stored = Params.from_attrs(ds.attrs)
        assert (stored.lag_interval, stored.lag_tol) == (1e-2, 0.2)
    sim = Simulation(Params(**BEATING_FREE, lag_interval=0.0), progress=False)
    every_step = analyze(sim.run(14.0), transient=6.0)
    assert sim.stepper.n_lag_evaluations == sim.step_count
    assert every_step["n_beats"] >= 2
    for key, rel in (("period", 3e-4), ("amplitude", 3e-4), ("speed", 5e-3)):
        assert multirate[key] == pytest.approx(every_step[key], rel=rel), key
    probe = Simulation(Params(**BEATING_FREE), progress=False)
    probe.run(8.0)
    # every interval at most lag_interval, overshot by less than a step (dt = 2e-3)
    assert 8.0 / (1e-2 + 2e-3) <= probe.stepper.n_lag_evaluations < probe.step_count / 4


def test_the_default_steps_match_a_tenfold_tighter_tolerance(beating_free_run):
    """Issue 13's accuracy target on the coarse beat of tests/conftest.py: period,
    amplitude and speed at the default tolerance and lag (tol = 4e-4, lag_tol = 0.2)
    against a run with tol / 10, over t = 6..14 (the target 0.5 %; measured with SBDF3
    at dt = 2e-3: -0.012 %, +0.005 %, -0.042 %; bounds 0.05 %, 0.025 %, 0.2 %; at the
    defaults: test_the_defaults_match_a_tenfold_tighter_tolerance)."""
    import xarray as xr

    from sperm.analysis import analyze
    from tests.conftest import BEATING_FREE

    with xr.open_dataset(beating_free_run) as ds:
        default = analyze(ds.sel(time=slice(None, 14.0)).load(), transient=6.0)
    tight = analyze(Simulation(Params(**BEATING_FREE, tol=4e-5), progress=False).run(14.0),
                    transient=6.0)
    assert tight["n_beats"] >= 2
    for key, rel in (("period", 5e-4), ("amplitude", 2.5e-4), ("speed", 2e-3)):
        assert default[key] == pytest.approx(tight[key], rel=rel), key


def test_the_defaults_match_a_tenfold_tighter_tolerance():
    """Issue 13's accuracy target at the defaults (Nf = 101, Nh = 320, tol = 4e-4, the
    adaptive lag), Sp = 4, mu_a = 5820 started from its state at t = 8 for 12 tau0 and
    analysed over the last 9: period, amplitude and speed within 0.5 % of tol / 10
    (measured with SBDF3, dt = 2e-3: -0.085 %, -0.169 %, -0.282 %; docs/model.md §8.7,
    seventh pass), and the energy budget closed to 1 % over whole beats (0.27 %). About
    20 s."""
    from sperm.analysis import analyze

    start = Simulation(Params(Sp=4, mu_a=5820), progress=False)
    start.run(8.0)
    state = {name: arr for name, arr in zip(("phi", "n_plus", "n_minus", "x0"),
                                            start.swimmer.unpack(start.stepper.y), strict=True)}
    runs = {}
    for tol in (4e-4, 4e-5):
        sim = Simulation(Params(Sp=4, mu_a=5820, tol=tol), initial=state, progress=False)
        runs[tol] = analyze(sim.run(12.0), transient=3.0)
    assert runs[4e-5]["n_beats"] >= 2
    for key in ("period", "amplitude", "speed"):
        assert runs[4e-4][key] == pytest.approx(runs[4e-5][key], rel=5e-3), key
    assert abs(runs[4e-4]["energy_closure"]) < 0.01


def test_records_follow_the_contract_and_the_file_matches_memory(tmp_path):
    p = Params(Sp=4, mu_a=5820, Nf=21, Nh=80, dt=2e-3, save_every=5)
    mem = sperm.simulate(p, 0.05, progress=False)
    check_run(mem)
    assert mem.sizes["time"] == 6
    assert mem.time.values[0] == 0.0
    disk = sperm.simulate(p, 0.05, output=tmp_path / "run.nc", progress=False, flush_every=2)
    for name in ("phi", "tension", "f_head", "x", "dissipation"):
        np.testing.assert_array_equal(disk[name].values, mem[name].values)
    disk.close()


@pytest.mark.parametrize("tol", [0.0, 1e-4])
def test_checkpoint_continues_exactly(tol):
    # records every 4 dt = 0.01: 0.03, where the first run stops, is a save time
    p = Params(Sp=4, mu_a=5820, Nf=21, Nh=80, save_every=4, perturbation=0.1, tol=tol)
    whole = Simulation(p, progress=False)
    full = whole.run(0.06)
    first = Simulation(p, progress=False)
    first.run(0.03)
    second = Simulation.from_checkpoint(p, first.checkpoint(), progress=False)
    rest = second.run(0.06)
    np.testing.assert_array_equal(rest.phi.values, full.phi.values[-rest.sizes["time"] :])
    np.testing.assert_array_equal(second.stepper.y, whole.stepper.y)


def test_border_lag_keeps_the_beat(beating_free_run, monkeypatch):
    """The multirate lag's border sums (docs/model.md §8.7), extrapolated between the
    evaluations of u^d, against border rows evaluated every step on the same coarse
    beat (BEATING_FREE): period, amplitude and speed agree to 1e-3 (measured at
    Nf = 101, Nh = 320: 1e-5, 6e-5, 1.5e-4), and the lag carries the sums."""
    import xarray as xr

    import sperm.simulation as simulation
    from sperm.analysis import analyze
    from tests.conftest import BEATING_FREE

    with xr.open_dataset(beating_free_run) as ds:
        lagged = analyze(ds.sel(time=slice(None, 14.0)).load(), transient=6.0)
    probe = Simulation(Params(**BEATING_FREE), progress=False)
    assert probe.swimmer.border_lag
    assert probe.stepper.lag.shape == (probe.swimmer.border_lag_rows, 3)
    monkeypatch.setattr(simulation, "BORDER_LAG", False)
    sim = Simulation(Params(**BEATING_FREE), progress=False)
    assert not sim.swimmer.border_lag
    assert sim.stepper.lag.shape == (BEATING_FREE["Nf"], 3)
    every_step = analyze(sim.run(14.0), transient=6.0)
    assert every_step["n_beats"] >= 2
    for key in ("period", "amplitude", "speed"):
        assert lagged[key] == pytest.approx(every_step[key], rel=1e-3), key


def test_a_checkpoint_without_border_sums_continues_as_it_was_computed(monkeypatch):
    """A checkpoint whose lag is u^d alone (written before the border lag, or with
    BORDER_LAG off) continues with the border rows evaluated every step, bit for bit
    the uninterrupted run; one with the sums continues under lag_interval = 0, which
    does not use them."""
    import sperm.simulation as simulation

    p = Params(Sp=4, mu_a=5820, Nf=21, Nh=80, save_every=4, perturbation=0.1, tol=1e-4)
    monkeypatch.setattr(simulation, "BORDER_LAG", False)
    whole = Simulation(p, progress=False)
    whole.run(0.06)
    first = Simulation(p, progress=False)
    first.run(0.03)
    old = first.checkpoint()
    assert old["disturbance"].shape[1:] == (21, 3)
    monkeypatch.setattr(simulation, "BORDER_LAG", True)
    second = Simulation.from_checkpoint(p, old, progress=False)
    assert not second.swimmer.border_lag
    second.run(0.06)
    np.testing.assert_array_equal(second.stepper.y, whole.stepper.y)
    lagged = Simulation(p, progress=False)
    lagged.run(0.03)
    assert lagged.swimmer.border_lag
    every = Simulation.from_checkpoint(p.replace(lag_interval=0.0), lagged.checkpoint(),
                                       progress=False)
    assert not every.swimmer.border_lag
    assert every.stepper.lag.shape == (21, 3)
    every.run(0.06)
    assert np.all(np.isfinite(every.stepper.y))


def test_adaptive_run_lands_on_the_save_times():
    """tol > 0: steps of varying size, each record exactly at k save_every dt (docs §8.6)."""
    p = Params(Sp=4, mu_a=5820, Nf=21, Nh=80, save_every=5, perturbation=0.1, tol=1e-5)
    sim = Simulation(p, progress=False)
    ds = sim.run(0.2)
    interval = p.save_every * p.dt
    np.testing.assert_array_equal(ds.time.values, np.arange(round(0.2 / interval) + 1) * interval)
    assert sim.step_count > 0.2 / p.dt  # the start is taken in small steps
    assert sim.stepper.next_step <= p.dt


def test_accumulated_work_is_the_time_integral_of_the_powers():
    """active_work, dissipated_work against the trapezoid of the saved powers, saved every step.

    The step's own powers (Swimmer.step_powers) and the instantaneous powers of the
    records differ at O(dt) per step only where the state is extrapolated, so in a
    smooth transient both integrals agree to a small fraction; and the step powers
    close the discrete budget W_a - W_N = Delta E (checked in the validation tests).
    """
    p = Params(Sp=4, mu_a=5820, Nf=31, Nh=80, save_every=1, perturbation=0.2)
    ds = sperm.simulate(p, 0.3, progress=False)
    t = ds.time.values
    for work, power in (("active_work", "active_power"), ("dissipated_work", "dissipation")):
        w = ds[work].values
        trap = np.concatenate(([0.0], np.cumsum(0.5 * np.diff(t) * (ds[power].values[1:]
                                                                   + ds[power].values[:-1]))))
        scale = np.abs(trap).max()
        assert w[0] == 0.0
        assert np.abs(w - trap).max() < 0.01 * scale, (work, np.abs(w - trap).max(), scale)


# -- bad input and blow-up ---------------------------------------------------------------------
def test_bad_parameters_are_rejected():
    with pytest.raises(ParameterError, match="Sp"):
        sperm.simulate(Params(Sp=-1.0, mu_a=100.0), 1.0)
    with pytest.raises(ParameterError, match="scheme"):
        sperm.simulate(Params(Sp=4.0, mu_a=100.0, Nf=21, Nh=80, scheme="euler"), 0.01)
    with pytest.raises(ValueError, match="flush_every"):
        Simulation(Params(Sp=4.0, mu_a=100.0, Nf=21, Nh=80), flush_every=0)
    sim = Simulation(Params(Sp=4.0, mu_a=100.0, Nf=21, Nh=80), progress=False)
    with pytest.raises(ValueError, match="t_end"):
        sim.run(-1.0)


def test_blow_up_stops_with_simulation_error_and_keeps_the_records(tmp_path):
    # fixed steps far beyond stability (adaptive steps would shrink and survive)
    p = Params(Sp=4, mu_a=5820, Nf=31, Nh=80, dt=0.05, tol=0.0, save_every=1, perturbation=0.1)
    path = tmp_path / "blowup.nc"
    with pytest.raises(SimulationError, match="blow-up"):
        sperm.simulate(p, 50.0, output=path, progress=False)
    ds = sperm.open_run(path)
    assert ds.sizes["time"] > 10
    assert np.all(np.isfinite(ds.phi.values))
    ds.close()


def test_flagellum_entering_the_head_stops_the_run_with_a_diagnosis():
    """The contact guard on a constructed contact. A flagellum bent into slightly more
    than a full circle (phi = 2.04 pi s) comes back behind its junction along the
    head's axis, so its distal nodes lie inside the spheroid; one bent into 0.8 of a
    circle does not. The model has no contact forces: the guard (Swimmer.head_contact,
    checked every CONTACT_EVERY steps and when a step fails) stops the run with a
    SimulationError that names the nodes and what was saved."""
    p = Params(Sp=4, mu_a=0.0, Nf=41, Nh=80, dt=1e-3, save_every=1)
    s = np.linspace(0.0, 1.0, p.Nf)
    n0 = np.full(p.Nf, p.n0)

    def start(turns):
        return {"phi": 2 * np.pi * turns * s, "n_plus": n0, "n_minus": n0, "x0": np.zeros(3)}

    sim = Simulation(p, initial=start(0.8), progress=False)
    assert sim.swimmer.head_contact(sim.stepper.y).size == 0
    sim._check()  # no contact: no error
    contact = Simulation(p, initial=start(1.02), progress=False).stepper.y
    inside = sim.swimmer.head_contact(contact)
    a1 = p.head_semi_axes[0]
    assert inside.size > 0
    assert np.all(s[inside] > 1.0 - 2.0 * a1 / 1.02 - 0.05), s[inside]
    sim.stepper.history[-1] = (contact, sim.stepper.lag)  # the step that went inside
    with pytest.raises(SimulationError, match=r"entered the head \(\d+ nodes, s = 0\.[89].*"
                                              r"no contact forces; nothing was saved"):
        sim._check(contact=True)


def test_both_motor_populations_letting_go_stops_the_run_with_its_cause():
    """The release guard on a constructed state. Where n+ + n- <= 0 the moment balance's
    sliding friction mu_a zeta (n+ + n-) (paper Eqs. (14)-(15)) vanishes and the sliding
    rate is unbounded: the run stops with a SimulationError naming the point, and with
    D = 0 the advice is motor diffusion, not a smaller step. A sum just above zero (both
    populations nearly detached, a legal state) passes."""
    p = Params(Sp=4.8313, mu_a=14000.0, base="clamped", zeta=0.3, D=0.0, epsilon=0.004,
               Nf=21, save_every=1)
    s = np.linspace(0.0, 1.0, p.Nf)

    def start(n_at_half):
        n_plus = np.full(p.Nf, p.n0)
        n_minus = np.full(p.Nf, p.n0)
        n_plus[10], n_minus[10] = n_at_half
        return {"phi": 0.1 * s, "n_plus": n_plus, "n_minus": n_minus, "x0": np.zeros(3)}

    Simulation(p, initial=start((1e-6, 0.0)), progress=False)._check()
    with pytest.raises(SimulationError, match=r"let go at s = 0\.5 \(n\+ \+ n- = -1e-06 <= 0\)"
                                              r".*nothing was saved\. With D = 0 .*D > 0"):
        Simulation(p, initial=start((1e-6, -2e-6)), progress=False)._check()
    with pytest.raises(SimulationError, match=r"let go at s = 0\.5 .*A larger D \(now 0\.001\)"):
        Simulation(p.replace(D=1e-3), initial=start((0.0, 0.0)), progress=False)._check()


def test_the_d0_singularity_of_the_2019_filament_is_named_and_d_regularises_it():
    """Sp_2019 = 9, mu_a = 14000 of Chakrabarti & Saintillan (2019) with D = 0 (the
    2019 parameters, docs/model.md §15.7): the converged run reaches a singular event at
    t ~ 17-18 (docs/notes/2026-12-24-clamped-2019-regimes.md §2); at SBDF2 the step
    that crosses it leaves n+ + n- < 0 at a point near the base, and the run stops
    there naming the cause instead of the step size. (Whether a given step sequence
    lands in the event or steps over it depends on the steps: the default SBDF3 steps,
    or these with records every 1 tau0, pass it, the note's table.) The package's
    D = 3.33e-3 passes the same time."""
    p = Params(Sp=4.8313, mu_a=14000.0, base="clamped", zeta=0.3, D=0.0, epsilon=0.004,
               Nf=61, scheme="sbdf2")
    sim = Simulation(p, progress=False)
    with pytest.raises(SimulationError, match=r"both motor populations let go at s = .* "
                                              r"With D = 0 this is a singularity"):
        sim.run(18.5)
    assert 17.5 < sim.time < 18.5, sim.time
    assert Simulation(p.replace(D=3.33e-3), progress=False).run(18.5).time.values[-1] == 18.5
