"""flowviz.runfile.periodic: period detection on signals of known periods (docs/model.md §10.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flowviz.runfile.periodic import detect_period, periodicity

S = np.linspace(0.0, 1.0, 41)


def wave(t, period, k=2 * np.pi, harmonic=0.3):
    """A travelling wave in s with a second harmonic, one component per s."""
    arg = k * S[None, :] - 2 * np.pi * t[:, None] / period
    return np.sin(arg) + harmonic * np.sin(2 * arg + 0.4)


@pytest.mark.parametrize("k", [2 * np.pi, -2 * np.pi])
def test_travelling_wave_period_both_directions(k):
    t = np.arange(0.0, 40.0, 0.02)
    period = 1.7345  # not a multiple of the sampling interval
    p = periodicity(t, wave(t, period, k))
    assert p.oscillating
    assert p.reason == "periodic"
    assert abs(p.period - period) / period < 2e-6
    assert p.frequency == pytest.approx(1 / period, rel=2e-6)
    assert p.correlation > 0.9999
    edges = p.beat_edges
    assert edges.size == p.n_beats + 1
    assert p.n_beats >= 20
    assert edges[-1] == t[-1]
    np.testing.assert_allclose(np.diff(edges), p.period, rtol=1e-12)


@pytest.mark.parametrize("period", [0.43, 1.0, 3.3, 6.1])
def test_period_accuracy_over_a_range_of_periods(period):
    t = np.arange(0.0, 40.0, 0.02)
    w = 2 * np.pi / period
    signal = np.sin(w * t) + 0.5 * np.cos(3 * w * t)  # strong harmonic: T, not T/3
    assert abs(detect_period(t, signal) - period) / period < 5e-5


def test_noise_and_decaying_transient(rng):
    t = np.arange(0.0, 50.0, 0.02)
    period = 1.61
    envelope = 1.0 + 2.0 * np.exp(-t / 3.0)  # within 5 % of 1 for t > 3 ln 40 = 11.07
    x = envelope[:, None] * wave(t, period) + 0.1 * rng.standard_normal((t.size, S.size))
    p = periodicity(t, x)
    assert p.oscillating
    assert abs(p.period - period) / period < 1e-3
    assert 11.07 - p.period <= p.t_start <= 11.07 + 2 * p.period
    assert p.n_beats >= 20


def test_slow_rigid_rotation_is_detrended():
    """phi of a swimmer turning at a constant rate: the linear drift does not hide the beat."""
    t = np.arange(0.0, 30.0, 0.02)
    period = 1.37
    phi = 0.4 * wave(t, period, harmonic=0.0) + 0.05 * t[:, None]
    assert abs(detect_period(t, phi) - period) / period < 1e-4


def test_non_uniform_sampling(rng):
    dt = 0.02
    t = np.arange(0.0, 40.0, dt) + rng.uniform(-0.2, 0.2, 2000) * dt
    period = 1.523
    assert abs(detect_period(t, wave(t, period)) - period) / period < 1e-4


def test_decaying_signal_is_not_oscillating():
    t = np.arange(0.0, 40.0, 0.02)
    x = np.exp(-t / 15.0)[:, None] * wave(t, 1.5)
    p = periodicity(t, x)
    assert not p.oscillating
    assert p.reason == "decaying"
    assert math.isnan(p.period)
    assert math.isnan(p.frequency)
    assert p.envelope_change < -0.05
    assert p.beat_edges.size == 0


def test_growing_signal_is_not_oscillating():
    t = np.arange(0.0, 40.0, 0.02)
    p = periodicity(t, np.exp(t / 20.0)[:, None] * wave(t, 1.5))
    assert not p.oscillating
    assert p.reason == "growing"


def test_noise_flat_and_monotone_signals(rng):
    t = np.arange(0.0, 40.0, 0.02)
    assert periodicity(t, rng.standard_normal((t.size, 3))).reason == "not periodic"
    assert periodicity(t, np.exp(-t)).reason == "not periodic"
    assert periodicity(t, np.full(t.size, 3.0)).reason == "flat"
    assert math.isnan(detect_period(t, np.zeros((t.size, 4))))


def test_explicit_transient_and_too_short():
    t = np.arange(0.0, 20.0, 0.02)
    x = wave(t, 1.5)
    p = periodicity(t, x, transient=12.0)
    assert p.oscillating
    assert p.t_start == pytest.approx(12.0)
    assert p.beat_edges[0] >= 12.0
    short = periodicity(t, x, transient=18.0)  # 1.3 periods: no period below half of it
    assert not short.oscillating
    assert short.reason == "not periodic"
    assert periodicity(t, x, transient=25.0).reason == "too short"
    assert periodicity(t[:5], x[:5]).reason == "too short"


@pytest.mark.parametrize(
    ("t", "x", "match"),
    [
        (np.arange(5.0)[::-1], np.zeros(5), "increasing"),
        (np.arange(5.0), np.zeros(4), "len"),
        (np.arange(5.0), np.array([0, 1, np.nan, 0, 1]), "finite"),
        (np.arange(2.0), np.zeros(2), "at least 3"),
    ],
)
def test_malformed_input_raises(t, x, match):
    with pytest.raises(ValueError, match=match):
        periodicity(t, x)


@pytest.mark.parametrize(
    ("option", "value"),
    [("transient", -1.0), ("min_beats", 1), ("min_correlation", 1.5), ("envelope_tol", 0.0)],
)
def test_bad_options_raise_naming_them(option, value):
    t = np.arange(0.0, 10.0, 0.1)
    with pytest.raises(ValueError, match=option):
        periodicity(t, np.sin(t), **{option: value})


def test_large_irregular_beat_is_irregular_not_decaying():
    """A large beat whose amplitude wanders by +-10 % from beat to beat, at a drifting
    phase (no exact period): "irregular", with its dominant period, not "decaying"."""
    rng = np.random.default_rng(0)  # the amplitudes' random walk must show no trend
    t = np.arange(0.0, 60.0, 0.02)
    period = 3.16
    beats = np.arange(t[-1] / period + 2)
    amplitude = np.interp(t / period, beats, 1.0 + 0.1 * rng.standard_normal(beats.size))
    phase = 2 * np.pi * t / period + 0.6 * np.sin(2 * np.pi * t / (4.3 * period))
    x = amplitude[:, None] * np.sin(2 * np.pi * S[None, :] - phase[:, None])
    p = periodicity(t, x)
    assert p.reason == "irregular"
    assert not p.oscillating
    assert p.beating
    assert abs(p.dominant_period - period) / period < 0.05
    assert p.n_beats >= 5
    np.testing.assert_allclose(np.diff(p.beat_edges), p.dominant_period, rtol=1e-12)


def test_decaying_beat_stays_decaying_with_scatter(rng):
    """A beat decaying at 5 % per beat with 1 % scatter of its amplitudes: "decaying"."""
    t = np.arange(0.0, 60.0, 0.02)
    period = 3.16
    beats = np.arange(t[-1] / period + 2)
    scatter = np.interp(t / period, beats, 1.0 + 0.01 * rng.standard_normal(beats.size))
    x = (0.95 ** (t / period) * scatter)[:, None] * wave(t, period)
    p = periodicity(t, x)
    assert p.reason == "decaying"
    assert not p.beating
    assert p.envelope_change < -0.03


def test_multi_periodic_beat_names_its_fast_beat():
    """Three fast beats of unequal size per period: "multi-periodic", T = 3 T_d."""
    t = np.arange(0.0, 80.0, 0.02)
    fast = 1.62
    arg = 2 * np.pi * S[None, :] - 2 * np.pi * t[:, None] / fast
    x = (1.0 + 0.6 * np.sin(2 * np.pi * t / (3 * fast)))[:, None] * np.sin(arg)
    p = periodicity(t, x)
    assert p.oscillating
    assert p.reason == "multi-periodic"
    assert p.period == pytest.approx(3 * fast, rel=1e-4)
    assert p.dominant_period == pytest.approx(fast, rel=1e-4)
