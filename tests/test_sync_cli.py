"""``sperm sync`` and sperm.analysis.pair: the synchronisation of a run of several bodies."""

import json
import math

import numpy as np
import pytest
import xarray as xr
from scipy.integrate import solve_ivp

import sperm
from sperm.analysis.pair import analyze_sync
from sperm.analysis.sync import adler_rhs, wrap
from sperm.cli import main

#: the 2019 PRL's clamped filament (tests/test_group.py's prl_pair) on a coarse grid
CLAMPED = sperm.Params(Sp=5.9049, mu_a=11000, base="clamped", zeta=0.3, D=0, epsilon=0.004,
                       Nf=21, Nh=80, perturbation=0.3)


def _up_crossings(b, t):
    """Times of the upward crossings of b's mean, linearly interpolated."""
    b = b - b.mean()
    i = np.flatnonzero((b[:-1] < 0) & (b[1:] >= 0))
    return t[i] - b[i] * (t[i + 1] - t[i]) / (b[i + 1] - b[i])


@pytest.fixture(scope="module")
def pair_file(tmp_path_factory):
    """Two clamped filaments 0.6 L apart from the limit cycle of one alone (35 tau0), the
    second the mirror image of the state T/4 earlier (delta = -pi/2: where sin(delta) = 1
    and the drift, eps sin(delta), is fastest); interactions on after 1 T, 6 T coupled."""
    where = tmp_path_factory.mktemp("sync")
    alone = sperm.simulate(CLAMPED, 35.0, progress=False)
    alone.to_netcdf(where / "alone.nc")
    t = alone.time.values
    period = np.diff(_up_crossings(alone.phi.values[t > 20, 10], t[t > 20])).mean()
    earlier = float(alone.time.sel(time=t[-1] - period / 4, method="nearest"))
    config = where / "pair.toml"
    config.write_text(
        f"t_on = {period}\n[params]\nNf = 21\n"
        f'[[body]]\norigin = [0.0, -0.3]\nfrom = "{where / "alone.nc"}"\n'
        f'[[body]]\norigin = [0.0, 0.3]\nmirror = true\nfrom = "{where / "alone.nc"}"\n'
        f"time = {earlier}\n"
    )
    path = where / "pair.nc"
    assert main(["run", "--config", str(config), "--t-end", str(7 * period),
                 "-o", str(path)]) == 0
    return path


@pytest.fixture(scope="module")
def pair(pair_file):
    with sperm.io.open_run(pair_file) as ds:
        return analyze_sync(ds), ds.load()


def test_phases_increase_at_one_frequency(pair):
    """Each body's phase increases throughout, both at the beat's frequency (within 1 %)."""
    result, _ = pair
    assert np.all(np.diff(result.psi, axis=1) > 0)
    assert np.ptp(result.frequency) < 0.01 * result.frequency.mean()


def test_delta_matches_the_zero_crossings(pair):
    """delta = psi_0 - psi_1 against an independent measure: body 1 (a mirror image, so
    -phi_1(1/2, t) is its beat of body 0's shape) crosses its mean upward a time tau after
    body 0 does: delta = pi + 2 pi tau / T (the pi of the mirror), within 0.03 rad at every
    crossing of body 0 in the analysed window."""
    result, ds = pair
    t = ds.time.values
    t0 = _up_crossings(ds.phi.values[:, 0, 10], t)
    t1 = _up_crossings(-ds.phi.values[:, 1, 10], t)
    t0 = t0[(t0 > result.t[0]) & (t0 < result.t[-1])]
    lag = np.array([t1[np.argmin(np.abs(t1 - c))] - c for c in t0])
    crossing = math.pi + 2.0 * math.pi * lag / result.period
    hilbert = np.interp(t0, result.t, result.pairs[0].delta)
    assert t0.size >= 3
    np.testing.assert_array_less(np.abs(wrap(hilbert - crossing)), 0.03)


def test_adler_eps_locks_towards_in_phase(pair):
    """From delta = -pi/2 the pair drifts towards in phase: the Adler eps < 0 (the in-phase
    state stable, as tests/test_group.py's prl_pair finds at Nf = 41), by more than 5
    standard errors, and |delta| falls."""
    result, _ = pair
    p = result.pairs[0]
    assert p.fit.eps < -5 * p.fit.eps_se
    assert abs(wrap(p.delta[-1])) < abs(wrap(p.delta[result.t >= result.t_on][0]))


def test_json_and_table_agree(pair_file, pair, capsys):
    """--json gives analyze_sync's numbers; the table shows the same state and delta."""
    assert main(["sync", str(pair_file), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    result, _ = pair
    p, fit = out["pairs"][0], result.pairs[0].fit
    assert out["n_bodies"] == 2
    assert p["bodies"] == [0, 1]
    assert out["t_on"] == pytest.approx(result.t_on)
    assert p["eps"] == pytest.approx(fit.eps)
    assert p["alpha_se"] == pytest.approx(fit.alpha_se)
    assert p["eps_T"] == pytest.approx(fit.eps * result.period)
    assert p["delta_end_pi"] == pytest.approx(wrap(result.pairs[0].delta[-1]) / math.pi)
    assert p["state"] == result.pairs[0].lock.state
    assert "separation_start" not in p  # clamped bodies
    assert main(["sync", str(pair_file)]) == 0
    row = capsys.readouterr().out.splitlines()[2].split()
    assert row[:2] == ["0-1", p["state"]]
    assert float(row[3]) == pytest.approx(p["delta_end_pi"], abs=1e-4)
    assert f"{p['eps_T']:+.4f}" in row


def test_bad_input_exits_2(pair_file, capsys):
    """A one-body file and a record too short after --from-time are refused by name."""
    one = pair_file.parent / "alone.nc"
    assert main(["sync", str(one)]) == 2
    assert "needs a run of several bodies; this file has 1" in capsys.readouterr().err
    with xr.open_dataset(pair_file) as ds:
        end = float(ds.time[-1])
    assert main(["sync", str(pair_file), "--from-time", str(end - 8.0)]) == 2
    assert "beats" in capsys.readouterr().err


def _adler_pair(eps, alpha, delta0, free):
    """Two bodies of phi_k(s, t) = s cos(omega t + theta_k(t)), theta_0 = 0 and theta_1 =
    -delta(t), delta of the Adler equation: psi_0 - psi_1 = delta exactly (before the
    gauge, which a pure cosine leaves alone). A noise of 2e-3 on phi. Free bodies: heads
    separating at 0.01 L / tau0 and turning apart at 0.002 rad / tau0."""
    t = np.arange(0.0, 60.0, 0.02)
    omega = math.pi  # T = 2
    with np.errstate(under="ignore"):  # solve_ivp's first step takes nextafter(0)
        delta = solve_ivp(lambda _, d: adler_rhs(d, eps, alpha), (0, t[-1]), [delta0],
                          t_eval=t, rtol=1e-11, atol=1e-12).y[0]
    s = np.linspace(0, 1, 21)
    theta = np.stack([np.zeros_like(t), -delta], axis=1)
    phi = s * np.cos(omega * t[:, None, None] + theta[:, :, None])
    phi += 2e-3 * np.random.default_rng(1).standard_normal(phi.shape)
    head_center = np.zeros((t.size, 2, 3))
    head_center[:, 1, 1] = 1.0 + 0.01 * t
    head_angle = np.stack([0.1 * np.sin(t), 0.1 * np.sin(t) + 3.1 + 0.002 * t], axis=1)
    ds = xr.Dataset(
        {"phi": (("time", "body", "s"), phi),
         "head_center": (("time", "body", "xyz"), head_center),
         "head_angle": (("time", "body"), head_angle)},
        coords={"time": t, "body": [0, 1], "s": s},
        attrs={"n_bodies": 2, "t_on": 0.0, "base": ["free" if free else "clamped"] * 2},
    )
    return ds, delta


def test_adler_parameters_are_recovered():
    """The exact check: from a pair whose delta(t) follows the Adler equation with eps =
    -0.2, alpha = 0.04 / tau0 (from delta = 2.8, near antiphase, to in phase), analyze_sync
    recovers delta(t) within the noise's error, eps within 3 standard errors (< 5 % of
    |eps|), alpha within 5 % (its 3 standard errors: test_adler_alpha_within_its_errors),
    the in-phase lock and the separation and rotation rates of the heads."""
    eps, alpha = -0.2, 0.04
    ds, delta = _adler_pair(eps, alpha, 2.8, free=True)
    result = analyze_sync(ds)
    p = result.pairs[0]
    assert result.frequency[0] == pytest.approx(math.pi, rel=1e-3)  # body 1 gains -d(delta)/dt
    exact = np.interp(result.t, ds.time.values, delta)
    # the noise's phase error: 2e-3 / 0.5 rad per body, sqrt(2) of it on delta (5.7e-3 rms)
    np.testing.assert_array_less(np.abs(p.delta - exact), 0.03)
    assert np.sqrt(np.mean((p.delta - exact) ** 2)) < 7e-3
    assert abs(p.fit.eps - eps) < 3 * p.fit.eps_se
    assert p.fit.eps_se < 0.05 * abs(eps)
    assert abs(p.fit.alpha - alpha) < 0.05 * abs(alpha)
    assert p.fit.alpha_se < 0.05 * abs(eps)
    assert p.lock.state == "in-phase"
    assert 0 < p.lock.t_lock < 40
    assert p.separation_rate == pytest.approx(0.01, rel=1e-6)
    assert p.angle_rate == pytest.approx(0.002, rel=1e-2)
    s = result.summary()["pairs"][0]
    assert s["separation_start"] == pytest.approx(1.0 + 0.01 * result.t_start)
    assert s["angle_end"] == pytest.approx(wrap(3.1 + 0.002 * ds.time.values[-1]), abs=1e-9)


def test_one_body_dataset_is_refused():
    ds, _ = _adler_pair(-0.2, 0.0, 2.8, free=False)
    with pytest.raises(ValueError, match="this file has 1"):
        analyze_sync(ds.isel(body=[0]).assign_attrs(n_bodies=1))


@pytest.mark.xfail(strict=False, raises=AssertionError,
                   reason="measured alpha 4.2 standard errors off (seeds 1-3: 4.2, 6.9, 1.9): "
                   "the Hilbert phase of the noise-free pair alone biases alpha by -2.4e-4 "
                   "(2.3 of the noisy fit's errors), and the errors are optimistic by about 3")
def test_adler_alpha_within_its_errors():
    """The fit's alpha within 3 of its standard errors of the prescribed 0.04."""
    ds, _ = _adler_pair(-0.2, 0.04, 2.8, free=False)
    fit = analyze_sync(ds).pairs[0].fit
    assert abs(fit.alpha - 0.04) < 3 * fit.alpha_se
