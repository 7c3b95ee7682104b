"""sperm.analysis.sync on synthetic series with known answers: the Hilbert phase, phase
differences, locking, slips, the Adler fit (the PRL's Eq. (7)) and the noise statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.special import i0

from sperm.analysis.sync import (
    ANTIPHASE,
    IN_PHASE,
    OTHER,
    UNLOCKED,
    fit_adler,
    hilbert_phase,
    locked_state,
    noise_statistics,
    phase_difference,
    phase_slips,
    wrap,
)

OMEGA = 2.0 * math.pi / 1.37  # a period that is no divisor of the series' length
T = np.linspace(0.0, 40.3, 8001)


def beat(x):
    """A non-sinusoidal periodic signal whose Hilbert phase is monotone."""
    return np.cos(x) + 0.25 * np.cos(2.0 * x + 0.5) + 0.1 * np.sin(3.0 * x)


def adler(eps, alpha, delta0, t):
    """The PRL's Eq. (7) integrated independently of the module."""
    with np.errstate(under="ignore"):  # solve_ivp's first step takes nextafter(t0) - t0
        sol = solve_ivp(lambda _, d: eps * np.sin(d) + alpha * np.sin(2.0 * d), (t[0], t[-1]),
                        [delta0],
                        t_eval=t, method="DOP853", rtol=1e-12, atol=1e-12)
    return sol.y[0]


# --- Hilbert phase -----------------------------------------------------------------------

@pytest.mark.parametrize("harmonics", [0, 10])
def test_hilbert_phase_of_a_cosine_is_its_argument(harmonics):
    phase = hilbert_phase(np.cos(OMEGA * T + 0.4), T, harmonics=harmonics)
    assert np.all(np.diff(phase.psi) > 0)
    assert phase.frequency == pytest.approx(OMEGA, rel=1e-6)
    # interior error of the trimmed phase (edges cut to whole cycles, one period trimmed)
    assert np.max(np.abs(wrap(phase.psi - OMEGA * phase.t - 0.4))) < 2e-3
    assert phase.t[0] >= T[0] + 1.37
    assert phase.t[-1] <= T[-1] - 1.37


def test_hilbert_phase_of_a_nonsinusoidal_beat_is_uniform_after_the_gauge():
    true = OMEGA * T + 0.4
    proto = hilbert_phase(beat(true), T, harmonics=0)
    phase = hilbert_phase(beat(true), T)
    for p in (proto, phase):
        assert np.all(np.diff(p.psi) > 0)
        assert p.frequency == pytest.approx(OMEGA, rel=1e-3)
    # the protophase wobbles within each cycle; the gauged phase grows like the true one
    assert np.std(wrap(proto.psi - OMEGA * proto.t)) > 0.1
    assert np.std(wrap(phase.psi - OMEGA * phase.t)) < 0.02


def test_hilbert_phase_of_several_bodies_shares_one_time_axis():
    signals = np.stack([np.cos(OMEGA * T), beat(1.02 * OMEGA * T + 1.0)])
    phase = hilbert_phase(signals, T)
    assert phase.psi.shape == (2, phase.t.size)
    assert phase.frequency == pytest.approx([OMEGA, 1.02 * OMEGA], rel=1e-3)


def test_hilbert_phase_rejects_a_beat_that_turns_back_and_bad_input():
    with pytest.raises(ValueError, match="decreases"):
        hilbert_phase(np.cos(OMEGA * T) + 0.9 * np.cos(2.0 * OMEGA * T), T, harmonics=0)
    with pytest.raises(ValueError, match="fewer than one cycle"):
        hilbert_phase(np.ones_like(T), T)
    with pytest.raises(ValueError, match="uniformly spaced"):
        hilbert_phase(np.cos(T**1.1), T**1.1)
    with pytest.raises(ValueError, match="trim_periods"):
        hilbert_phase(np.cos(OMEGA * T), T, trim_periods=-1)


# --- phase difference, slips, locked state ------------------------------------------------

def test_phase_difference_wraps_into_the_half_open_interval():
    a = np.array([0.0, math.pi, 3.0 * math.pi, 7.0])
    b = np.array([2.0 * math.pi, 0.0, 0.0, 0.0])
    wrapped, unwrapped = phase_difference(a, b)
    assert wrapped == pytest.approx([0.0, math.pi, math.pi, 7.0 - 2.0 * math.pi])
    assert np.all((wrapped > -math.pi) & (wrapped <= math.pi))
    assert unwrapped == pytest.approx(a - b + 2.0 * math.pi)  # starts in (-pi, pi]
    assert wrap(-math.pi) == pytest.approx(math.pi)


def test_phase_slips_counts_wells_entered_not_barrier_visits():
    # levels of delta / 2 pi: 0 -> -1 -> 0 -> -1 -> -3 (a double slip), with a visit to
    # 1.1 pi (past the barrier, not into the next well: no slip) and noise
    rng = np.random.default_rng(3)
    levels = np.repeat([0, -1, 0, -1, -3], 400).astype(float)
    delta = 2.0 * math.pi * levels + 0.2 * rng.standard_normal(levels.size)
    delta[150:160] = 1.1 * math.pi  # crosses the barrier and falls back: no slip
    count, indices, signs = phase_slips(delta)
    assert count == 5
    assert signs.tolist() == [-1, 1, -1, -1, -1]
    assert indices.tolist() == [400, 800, 1200, 1600, 1600]


def test_locked_state_in_phase_antiphase_other_and_unlocked():
    t = np.linspace(0.0, 200.0, 2001)
    in_phase = locked_state(adler(-0.109, 0.0, 0.92 * math.pi, t), t)
    assert in_phase.state == IN_PHASE
    assert in_phase.slips == 0
    assert abs(in_phase.delta_locked) < 1e-3
    # delta = 2 atan(tan(delta0 / 2) exp(eps t)) (alpha = 0): |delta| < tol from t_lock on
    t_exact = math.log(math.tan(0.05) / math.tan(0.46 * math.pi)) / -0.109
    assert in_phase.t_lock == pytest.approx(t_exact, abs=t[1] - t[0])

    anti = locked_state(adler(0.109, 0.0, 0.1, t), t)
    assert anti.state == ANTIPHASE
    assert abs(wrap(anti.delta_locked - math.pi)) < 1e-3

    # eps + 2 alpha cos(delta) = 0 with alpha > 0: a stable lock at acos(1/4)
    other = locked_state(adler(-0.05, 0.1, 0.3, t), t)
    assert other.state == OTHER
    assert other.delta_locked == pytest.approx(math.acos(0.25), abs=1e-3)

    drifting = 0.3 * t + 0.5 * np.sin(0.3 * t)  # a frequency mismatch: slips for ever
    unlocked = locked_state(drifting, t)
    assert unlocked.state == UNLOCKED
    assert math.isnan(unlocked.delta_locked)
    assert unlocked.slips == pytest.approx(drifting[-1] / (2.0 * math.pi), abs=1)


# --- Adler fit ----------------------------------------------------------------------------

def test_fit_adler_recovers_the_prl_values_exactly_without_noise():
    # the PRL's Fig. 3(a): eps = -1.02, alpha = 0.15 per second, T = 0.107 s, from 0.92 pi
    t = np.linspace(0.0, 6.4, 641)
    fit = fit_adler(adler(-1.02, 0.15, 0.92 * math.pi, t), t)
    assert fit.eps == pytest.approx(-1.02, rel=1e-8)
    assert fit.alpha == pytest.approx(0.15, rel=1e-7)
    assert fit.delta0 == pytest.approx(0.92 * math.pi, rel=1e-9)
    assert fit.residual_rms < 1e-8


def test_fit_adler_with_noise_is_within_its_standard_errors():
    t = np.linspace(0.0, 6.4, 641)
    clean = adler(-1.02, 0.15, 0.92 * math.pi, t)
    z = []
    for seed in range(20):
        noisy = clean + 0.02 * np.random.default_rng(seed).standard_normal(t.size)
        fit = fit_adler(noisy, t)
        assert fit.residual_rms == pytest.approx(0.02, rel=0.15)
        z.append([(fit.eps + 1.02) / fit.eps_se, (fit.alpha - 0.15) / fit.alpha_se])
    z = np.array(z)
    assert np.all(np.abs(z) < 4.0)
    # the standard errors are the scatter: z is standard normal, its rms about 1
    assert np.sqrt(np.mean(z**2, axis=0)) == pytest.approx([1.0, 1.0], abs=0.4)


# --- noise statistics ---------------------------------------------------------------------

def test_noise_statistics_of_a_von_mises_lock_with_slips():
    kappa = 8.0
    rng = np.random.default_rng(11)
    x = rng.vonmises(0.0, kappa, 40000)
    wells = np.repeat([0, 1, 1, 0, -1, -2, -2, -1], 5000)
    stats = noise_statistics(2.0 * math.pi * wells + x)
    assert stats.slips == 5
    assert stats.variance == pytest.approx(np.var(x), rel=1e-12)
    assert abs(stats.mean) < 3.0 * math.sqrt(np.var(x) / x.size)
    assert stats.kappa == pytest.approx(kappa, rel=0.05)
    centres = 0.5 * (stats.edges[1:] + stats.edges[:-1])
    pdf = np.exp(kappa * np.cos(centres)) / (2.0 * math.pi * i0(kappa))
    assert np.sum(np.abs(stats.density - pdf) * np.diff(stats.edges)) < 0.05


def test_noise_statistics_of_the_stochastic_adler_equation():
    # d(delta) = eps sin(delta) dt + sqrt(2 D) dW: stationary density exp(-eps cos / D)
    eps, diff, dt = -1.0, 0.33, 1e-3
    rng = np.random.default_rng(5)
    n = 400000
    kicks = math.sqrt(2.0 * diff * dt) * rng.standard_normal(n)
    delta = np.empty(n)
    d = 0.0
    for i in range(n):
        d += eps * math.sin(d) * dt + kicks[i]
        delta[i] = d
    stats = noise_statistics(delta[20000:])
    assert stats.kappa == pytest.approx(abs(eps) / diff, rel=0.15)
