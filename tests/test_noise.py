"""The biochemical noise of the motor kinetics (the PRL's Eq. (6), docs/model.md §5.4, §8.8):
its increments' variance on every grid and step, its time stepping (exact without drift,
Eq. (8.6)), the stationary variance of a passive filament's motors (an Ornstein-Uhlenbeck
process, exact), resume bit for bit, Lambda = 0 unchanged, and the bad input."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import loaded_run
from test_resume import assert_same_run as assert_close_run

import sperm
from flowviz.runfile.contract import TIME_SERIES
from sperm import dynein, flagellum, io
from sperm.params import ParameterError
from sperm.steppers import Stepper, get_scheme, noise_weights
from sperm.sweeps import resume_run

SPERM = [sys.executable, "-c", "import sys; from sperm.cli import main; sys.exit(main())"]
LAMBDA = 2e-3
GRIDS = (21, 41, 81)
STEPS = (1e-3, 4e-3)


def test_wiener_increment_has_the_variance_of_the_cell_averaged_white_noise():
    """Eq. (5.1): node i's increment has the variance 2 Lambda h / w_i (the end nodes,
    half a cell, twice the inner ones'); n_+ and n_- are independent; the integrated
    increment sum_i w_i dW_i has 2 Lambda h on every grid and step."""
    m = 20000
    for nf in GRIDS:
        w = flagellum.s_weight(nf)
        for h in STEPS:
            rng = np.random.default_rng(nf + int(1e6 * h))
            dW = np.stack([dynein.wiener_increment(rng, LAMBDA, w, h) for _ in range(m)])
            assert dW.shape == (m, 2, nf)
            node = dW.var(axis=0) / (2.0 * LAMBDA * h / w)  # (2, nf), each -> 1
            # sample variance of m normals: relative standard deviation sqrt(2/m) = 1 %
            assert np.abs(node - 1.0).max() < 5.0 * np.sqrt(2.0 / m)
            total = dW @ w  # (m, 2): the integrated increments of n_+ and n_-
            ratio = total.var(axis=0) / (2.0 * LAMBDA * h * 1.0)
            np.testing.assert_allclose(ratio, 1.0, atol=5.0 * np.sqrt(2.0 / m))
            corr = np.corrcoef(total[:, 0], total[:, 1])[0, 1]
            assert abs(corr) < 5.0 / np.sqrt(m)


class Drifting:
    """A problem with the drift switched off: dy = dW on the motors' blocks (2 Nf values)
    of the grid's weights, reflected into [0, 1]; Lambda small enough that the path
    started at 1/2 stays far from the bounds."""

    def __init__(self, nf: int, seed: int, Lambda: float = 1e-8) -> None:
        self.w = flagellum.s_weight(nf)
        self.Lambda = Lambda
        self.rng = np.random.default_rng(seed)
        self.drawn: list[np.ndarray] = []

    def rate(self, y_star, y_expl, h, lag):
        return np.zeros_like(y_expl), lag

    def error_norm(self, est, y):
        return float(np.abs(est).max())

    def noise_increment(self, h):
        dW = dynein.wiener_increment(self.rng, self.Lambda, self.w, h).ravel()
        self.drawn.append(dW)
        return dW

    def reflect(self, y):
        return dynein.reflect(y)


@pytest.mark.parametrize("scheme", ["sbdf1", "sbdf2", "sbdf3"])
def test_steps_without_drift_follow_the_wiener_path_on_every_grid_and_step(scheme):
    """Eq. (8.6) with the drift off: every step moves the state by exactly its own
    increment dW^n, at every order, so the integrated increments are independent with
    the variance 2 Lambda h (l = 1) whatever Nf and h. The BDF's weights c_m on the past
    increments make it so: dW^n alone would correlate the steps (BDF2: D^{n+1} = D^n/3 +
    dW^n) and amplify the long-time variance by 1/gamma^2."""
    m = 6000
    for nf in GRIDS:
        for h in STEPS:
            problem = Drifting(nf, seed=nf)
            y0 = np.full(2 * nf, 0.5)
            st = Stepper(get_scheme(scheme), problem, h, [(y0, np.zeros(1))], noise=True)
            ys = [y0]
            for _ in range(m):
                ys.append(st.step())
            steps = np.diff(np.array(ys), axis=0)
            np.testing.assert_allclose(steps, np.array(problem.drawn), rtol=0, atol=1e-15)
            total = steps.reshape(m, 2, nf) @ problem.w
            ratio = total.var(axis=0) / (2.0 * problem.Lambda * h)
            np.testing.assert_allclose(ratio, 1.0, atol=5.0 * np.sqrt(2.0 / m))
            lag1 = np.corrcoef(total[1:, 0], total[:-1, 0])[0, 1]
            assert abs(lag1) < 5.0 / np.sqrt(m)
            assert len(st.noise_history) == get_scheme(scheme).steps - 1


def test_noise_weights_are_exact_at_varying_step_ratios():
    """The path property of Eq. (8.6) at the variable-step coefficients of SBDF3."""
    problem = Drifting(21, seed=1)
    y0 = np.full(42, 0.5)
    st = Stepper(get_scheme("sbdf3"), problem, 4e-3, [(y0, np.zeros(1))], noise=True)
    ys = [y0]
    for h in (1e-3, 2e-3, 1.5e-3, 3e-3, 1e-3, 1.2e-3, 4e-3, 2e-3):
        ys.append(st.step(h))
    np.testing.assert_allclose(np.diff(ys, axis=0), problem.drawn, rtol=0, atol=1e-14)
    assert noise_weights((18 / 11, -9 / 11, 2 / 11)) == pytest.approx((1.0, -7 / 11, 2 / 11))


def test_reflect_keeps_fractions_in_the_unit_interval():
    n = np.array([-0.01, 0.0, 0.3, 1.0, 1.02])
    np.testing.assert_allclose(dynein.reflect(n), [0.01, 0.0, 0.3, 1.0, 0.98], rtol=0,
                               atol=1e-15)


def motor_totals(params: sperm.Params, t_end: float) -> np.ndarray:
    """The integrated fractions N_pm = sum_i w_i n_pm,i of the records, (T, 2)."""
    ds = sperm.simulate(params, t_end, progress=False)
    w = ds.s_weight.values
    return np.stack([ds.n_plus.values @ w, ds.n_minus.values @ w], axis=1)


def test_passive_filament_motors_have_the_ornstein_uhlenbeck_variance():
    """A straight passive filament (mu_a = 0, dDelta/dt = 0) through the whole run: its
    total bound fraction N = sum_i w_i n_i is an Ornstein-Uhlenbeck process, dN = -k (N -
    n0) dt + dW_N, Var dW_N = 2 Lambda dt, k = eta + (1 - eta) e^fbar (diffusion conserves
    N), so its stationary variance is Lambda / k on every grid and step, linear in Lambda
    (docs/model.md §5.4). Two grids, two steps, two schemes, two Lambdas; the noise small
    enough that the fractions stay ten standard deviations from 0 (no reflection). SBDF1's
    implicit reaction gives the discrete process the variance Lambda / (k (1 + k h / 2))
    exactly; SBDF3's differs from Lambda / k by 3e-4 here (its transfer function)."""
    t_end = 400.0
    for nf, dt, scheme, lam in ((21, 1e-2, "sbdf1", 1e-7), (41, 5e-3, "sbdf3", 4e-7)):
        p = sperm.Params(Sp=4.0, mu_a=0.0, Nf=nf, dt=dt, tol=0.0, scheme=scheme,
                         base="clamped", hydrodynamics="local", perturbation=0.0,
                         Lambda=lam, noise_seed=nf, save_every=round(0.05 / dt))
        k = p.eta + (1.0 - p.eta) * np.exp(p.fbar)
        expected = lam / k / (1.0 + k * dt / 2.0 if scheme == "sbdf1" else 1.0)
        totals = motor_totals(p, t_end)[round(2.0 / 0.05):]  # after 13 relaxation times
        # the estimate of an OU variance over T: relative standard deviation sqrt(2/(k T))
        # per population (2.8 %), the two independent
        rel = np.sqrt(2.0 / (k * t_end))
        np.testing.assert_allclose(totals.var(axis=0).mean() / expected, 1.0,
                                   atol=4.0 * rel / np.sqrt(2.0))
        np.testing.assert_allclose(totals.mean(axis=0), p.n0,
                                   atol=5.0 * np.sqrt(lam / k) * rel)


NOISY = sperm.Params(Sp=4.0, mu_a=5820.0, Nf=21, Nh=80, dt=2e-3, tol=0.0, save_every=5,
                     perturbation=0.05, Lambda=1e-5, noise_seed=3)
T_END = 0.4
OPTIONS = ["--Sp", "4", "--mu-a", "5820", "--nf", "21", "--nh", "80", "--dt", "2e-3",
           "--tol", "0", "--save-every", "5", "--perturbation", "0.05", "--Lambda", "1e-5",
           "--noise-seed", "3"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted noisy run to T_END (SBDF3 at fixed steps), in memory."""
    return loaded_run(tmp_path_factory, "noisy", NOISY, T_END)


def assert_same_run(path, reference):
    """Every saved variable of the run file equals the reference's, bit for bit."""
    assert_close_run(path, reference, atol=0.0)


def test_noisy_run_stopped_and_resumed_is_the_uninterrupted_run(tmp_path, reference):
    """The checkpoint carries the generator's state and the last increments (Eq. (8.6)):
    the resumed run draws what the uninterrupted one draws, bit for bit; and the noise
    is there (the deterministic run differs), the fractions within [0, 1]."""
    path = tmp_path / "run.nc"
    sperm.simulate(NOISY, T_END / 2, output=path, progress=False).close()
    _, ck = io.read_checkpoint(path)
    assert ck["noise_increments"].shape == (2, 3 * NOISY.Nf + 3)  # SBDF3: k - 1 = 2
    assert int(ck["noise_seed"]) == 3
    assert '"PCG64"' in ck["noise_state"]
    assert resume_run(path, T_END, progress=False) == "resumed"
    assert_same_run(path, reference)
    plain = sperm.simulate(NOISY.replace(Lambda=0.0), T_END, progress=False)
    change = np.abs(plain.n_plus.values[-1] - reference.n_plus.values[-1]).max()
    assert change > 1e-4
    for name in ("n_plus", "n_minus"):
        assert 0.0 <= reference[name].values.min()
        assert reference[name].values.max() <= 1.0


def test_noisy_sbdf1_run_resumed_with_an_empty_noise_history(tmp_path):
    """SBDF1 keeps no past increments (k - 1 = 0): the checkpoint's empty
    noise_increments and the generator's state still resume it bit for bit."""
    p = NOISY.replace(scheme="sbdf1", dt=1e-3)
    whole, half = tmp_path / "whole.nc", tmp_path / "half.nc"
    sperm.simulate(p, 0.1, output=whole, progress=False).close()
    sperm.simulate(p, 0.05, output=half, progress=False).close()
    assert io.read_checkpoint(half)[1]["noise_increments"].shape == (0, 3 * p.Nf + 3)
    assert resume_run(half, 0.1, progress=False) == "resumed"
    with io.open_run(whole) as ds:
        assert_same_run(half, ds.load())


def test_noisy_run_killed_then_resumed_is_the_uninterrupted_run(tmp_path, reference):
    """`sperm run` killed by SIGKILL mid-run, then `sperm resume`: bit for bit."""
    path = tmp_path / "killed.nc"
    proc = subprocess.Popen([*SPERM, "run", *OPTIONS, "--t-end", str(T_END), "-o", str(path),
                             "--flush-every", "1", "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    start = time.monotonic()
    while time.monotonic() - start < 120:
        assert proc.poll() is None, proc.communicate()
        try:
            if io.run_progress(path)[0] >= 12:
                break
        except (OSError, ValueError):
            pass
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate()
    assert io.run_progress(path)[0] < reference.sizes["time"]
    done = subprocess.run([*SPERM, "resume", str(path), "--t-end", str(T_END), "--no-progress"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert_same_run(path, reference)


def test_lambda_zero_draws_nothing_and_is_the_deterministic_run():
    """Lambda = 0: no generator, no draws, no noise entries in the checkpoint, and the
    noise seed is irrelevant (bit for bit)."""
    p = NOISY.replace(Lambda=0.0, noise_seed=0)
    a = sperm.Simulation(p, progress=False)
    assert a.swimmer.rng is None
    assert not a.stepper.noise
    ds_a = a.run(0.1)
    assert not {"noise_increments", "noise_state", "noise_seed"} & set(a.checkpoint())
    ds_b = sperm.simulate(p.replace(noise_seed=7), 0.1, progress=False)
    for v in TIME_SERIES:
        np.testing.assert_array_equal(ds_a[v.name].values, ds_b[v.name].values)


def test_bad_noise_input_is_a_clear_error():
    with pytest.raises(ParameterError, match=r"Lambda = -1.0 is outside its valid range"):
        sperm.Params(Sp=4, mu_a=5820, Lambda=-1.0, tol=0.0)
    with pytest.raises(ParameterError, match="Lambda"):
        sperm.Params(Sp=4, mu_a=5820, Lambda=float("nan"), tol=0.0)
    with pytest.raises(ParameterError, match=r"Lambda = 1e-06 > 0 needs fixed steps, tol = 0"):
        sperm.Params(Sp=4, mu_a=5820, Lambda=1e-6)  # the default tol is adaptive
    with pytest.raises(ParameterError, match="noise_seed"):
        sperm.Params(Sp=4, mu_a=5820, noise_seed=-1)
    with pytest.raises(ValueError, match="noise needs fixed steps"):
        Stepper(get_scheme("sbdf2"), Drifting(21, 0), 1e-3, [(np.zeros(42), np.zeros(1))],
                tol=1e-3, noise=True)
    bad = subprocess.run([*SPERM, "run", "--Sp", "4", "--mu-a", "5820", "--Lambda", "1e-6",
                          "--t-end", "0.1", "-o", os.devnull], capture_output=True, text=True)
    assert bad.returncode == 2
    assert "needs fixed steps, tol = 0" in bad.stderr


def test_params_carry_lambda_into_the_run_file_and_back():
    p = NOISY
    assert sperm.Params.from_toml(p.to_toml()) == p
    attrs = p.to_attrs()
    assert attrs["Lambda"] == 1e-5
    assert attrs["noise_seed"] == 3
    assert sperm.Params.from_attrs(attrs) == p
    old = {k: v for k, v in attrs.items() if k not in ("Lambda", "noise_seed")}
    assert sperm.Params.from_attrs({**old, "tol": 0.0}).Lambda == 0.0  # a file from before


def test_run_help_shows_lambda_with_its_unit():
    out = subprocess.run([*SPERM, "run", "--help"], capture_output=True, text=True).stdout
    flat = " ".join(out.split())
    assert "--Lambda LAMBDA" in flat
    assert "(L / tau0), >= 0; > 0 needs --tol 0" in flat
    assert "--noise-seed" in flat
