"""sperm.analysis: beat metrics, concavity and mode, PCA, energy and efficiency, analyze
and ``sperm analyze`` on synthetic runs with known answers (docs/model.md §10)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import xarray as xr
from scipy.integrate import quad

from flowviz.runfile.contract import RunFileError
from sperm.analysis import analyze, analyze_run
from sperm.analysis.beat import (
    TRACKED_POINTS,
    head_path,
    mode_from_concavity,
    travelling_wave,
    wave_amplitude,
)
from sperm.analysis.energy import energy_budget, head_axial_drag, swimming_efficiency
from sperm.analysis.metrics import tracked_path
from sperm.analysis.pca import curvature_pca
from sperm.cli import main
from sperm.flagellum import s_weight

NF = 41
S = np.linspace(0.0, 1.0, NF)
SP, XI_PERP = 4.0, 0.0814
PERIOD, SPEED, Y_AMP, BULGE = 1.7345, 0.05, 0.03, -0.004


def path(t, period=PERIOD, bulge=BULGE, angle=0.0, mirror=1.0):
    """Head path x = -V t + B cos 2wt, y = Y sin wt, mirrored (y -> -y) and rotated."""
    w = 2 * np.pi / period
    xy = np.stack([-SPEED * t + bulge * np.cos(2 * w * t), mirror * Y_AMP * np.sin(w * t)], 1)
    c, s = math.cos(angle), math.sin(angle)
    return xy @ np.array([[c, -s], [s, c]]).T


def bulge_reference(period=PERIOD, bulge=BULGE):
    """Relative bulge of one half-beat arc (top to bottom) by adaptive quadrature.

    In the swimming frame par = -x, perp = -y; the arc runs from w t = pi/2 to 3 pi/2.
    """
    w = 2 * np.pi / period

    def u(t):
        return SPEED * t - bulge * np.cos(2 * w * t)

    def v(t):
        return -Y_AMP * np.sin(w * t)

    def du(t):
        return SPEED + 2 * w * bulge * np.sin(2 * w * t)

    def dv(t):
        return -Y_AMP * w * np.cos(w * t)

    t0, t1 = 0.25 * period, 0.75 * period
    area = 0.5 * quad(lambda t: u(t) * dv(t) - v(t) * du(t), t0, t1, epsabs=1e-14)[0]
    area += 0.5 * (u(t1) * v(t0) - u(t0) * v(t1))
    chord2 = (u(t1) - u(t0)) ** 2 + (v(t1) - v(t0)) ** 2
    return area * math.copysign(1.0, v(t1) - v(t0)) / chord2


def energies(t, period=PERIOD, drift=0.0):
    """E, P_a, P_d with dE/dt + P_d = P_a exactly; P_d = 2 + cos^2(wt) (mean 2.5)."""
    w = 2 * np.pi / period
    e = 1.0 + 0.2 * np.sin(w * t) + 0.1 * np.cos(2 * w * t) + drift * t
    de = 0.2 * w * np.cos(w * t) - 0.2 * w * np.sin(2 * w * t) + drift
    p_d = 2.0 + np.cos(w * t) ** 2
    return e, de + p_d, p_d


def make_run(t, phi, head_xy, energy=None, head=(0.0625, 0.0375, 0.0375), **attrs):
    """A Dataset shaped like a run file (docs/dataset.md) with the given phi and head path."""
    n = t.size
    e, p_a, p_d = energies(t) if energy is None else energy
    centre = np.zeros((n, 3))
    centre[:, :2] = head_xy
    x = np.zeros((n, NF, 3))  # the junction (the tracked point) follows head_xy
    x[:, :, :2] = np.asarray(head_xy)[:, None, :]
    ds = xr.Dataset(
        {
            "phi": (("time", "s"), phi),
            "x": (("time", "s", "xyz"), x),
            "head_center": (("time", "xyz"), centre),
            "head_angle": (("time",), phi[:, 0]),
            "s_weight": (("s",), np.array(s_weight(NF))),
            "bending_energy": (("time",), e),
            "active_power": (("time",), p_a),
            "dissipation": (("time",), p_d),
        },
        coords={"time": t, "s": S, "xyz": ["x", "y", "z"]},
        attrs={"Sp": SP, "xi_perp": XI_PERP, "head_semi_axes": list(head), "base": "free", **attrs},
    )
    return ds


def wave_phi(t, k=2 * np.pi, amp=1.5, period=PERIOD):
    """phi with curvature kappa = amp cos(k s - w t)."""
    return amp / k * np.sin(k * S[None, :] - 2 * np.pi * t[:, None] / period)


T_RUN = np.arange(0.0, 30.0, 0.02)


# -- head path: speed, amplitude, concavity, mode ------------------------------------------


@pytest.mark.parametrize("angle", [0.0, 0.7, np.pi, 4.0])  # pi: travelling along +x
@pytest.mark.parametrize("mirror", [1.0, -1.0])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_concavity_and_mode_are_rotation_and_mirror_invariant(angle, mirror, sign):
    edges = T_RUN[-1] - PERIOD * np.arange(15, -1, -1)
    hp = head_path(T_RUN, path(T_RUN, bulge=sign * BULGE, angle=angle, mirror=mirror), edges)
    ref = bulge_reference(bulge=sign * BULGE)
    assert abs(ref) > 10 * 1e-3
    assert hp.concavity == pytest.approx(ref, rel=2e-3)
    assert hp.mode == (2.0 if sign > 0 else 1.0)  # forward bulges (C > 0): mode 2
    assert hp.speed == pytest.approx(SPEED, rel=1e-5)  # ends interpolated linearly
    assert hp.amplitude == pytest.approx(2 * Y_AMP, rel=2e-3)
    direction = np.array([-math.cos(angle), -math.sin(angle)])
    np.testing.assert_allclose(hp.direction, direction, atol=2e-5)


def test_concavity_converges_at_second_order_in_the_sampling():
    errors, steps = [], [0.04, 0.02, 0.01]
    ref = bulge_reference()
    for dt in steps:
        t = np.arange(0.0, 30.0, dt)
        edges = t[-1] - PERIOD * np.arange(15, -1, -1)
        errors.append(abs(head_path(t, path(t), edges).concavity - ref))
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert 1.6 < slope < 2.6


def test_amplitude_of_a_turning_path_is_taken_across_each_beat():
    """A zigzag of amplitude Y about a circle of radius 2: A = 2 Y up to one beat's sagitta
    (7e-3 relative); measured across the mean direction of 16 beats it would be ~ 1.4 L."""
    t = T_RUN
    radius, w = 2.0, 2 * np.pi / PERIOD
    angle = SPEED * t / radius
    centre = radius * np.stack([np.cos(angle), np.sin(angle)], 1)
    xy = centre * (1 + Y_AMP * np.sin(w * t) / radius)[:, None]
    edges = t[-1] - PERIOD * np.arange(15, -1, -1)
    hp = head_path(t, xy, edges)
    sagitta = radius * (1 - math.cos(0.5 * SPEED * PERIOD / radius))
    assert abs(hp.amplitude - 2 * Y_AMP) <= sagitta
    r_edge = radius + Y_AMP * math.sin(w * t[-1])  # every beat edge has the same phase
    chord = 2 * r_edge * math.sin(0.5 * SPEED * PERIOD / radius)
    assert hp.speed == pytest.approx(chord / PERIOD, rel=1e-4)


def test_symmetric_zigzag_has_no_mode(rng):
    edges = T_RUN[-1] - PERIOD * np.arange(15, -1, -1)
    hp = head_path(T_RUN, path(T_RUN, bulge=0.0, angle=1.0), edges)
    assert abs(hp.concavity) < 1e-5
    assert math.isnan(hp.mode)
    noisy = path(T_RUN) + 2e-3 * rng.standard_normal((T_RUN.size, 2))
    assert head_path(T_RUN, noisy, edges).mode == 2.0  # the mean survives the noise


def test_mode_from_concavity_thresholds():
    # the article's Fig. 4a: mode 1 bulges backward (C < 0), mode 2 forward (C > 0)
    assert mode_from_concavity(-0.01) == 1.0
    assert mode_from_concavity(0.01) == 2.0
    assert math.isnan(mode_from_concavity(1e-4))
    assert math.isnan(mode_from_concavity(0.01, stderr=0.005))
    assert math.isnan(mode_from_concavity(math.nan))
    # a head turning by more than half a turn per beat draws no crescent
    assert mode_from_concavity(0.1, head_rotation=3.0) == 2.0
    assert math.isnan(mode_from_concavity(0.1, head_rotation=3.5))


def test_tracked_points_of_a_rotating_head_and_their_concavity():
    """A head whose centre zigzags symmetrically (C = 0) while it tilts by theta =
    Theta sin(w t), in phase with the transverse motion: at the extremes the
    junction (a1 behind the centre, at the +a1 pole) is carried forward by
    a1 (1 - cos theta), so its arcs bulge backward (C < 0: mode 1), the nose's
    forward (docs/model.md §10.5). The head rotation is the range 2 Theta."""
    t = T_RUN
    w, a1, tilt = 2 * np.pi / PERIOD, 0.1, 0.7
    centre = np.zeros((t.size, 3))
    centre[:, 0] = -SPEED * t
    centre[:, 1] = Y_AMP * np.sin(w * t)
    theta = tilt * np.sin(w * t)
    x = np.zeros((t.size, NF, 3))
    x[:, 0, 0] = centre[:, 0] + a1 * np.cos(theta)
    x[:, 0, 1] = centre[:, 1] + a1 * np.sin(theta)
    edges = t[-1] - PERIOD * np.arange(15, -1, -1)
    paths = {p: tracked_path(x, centre, theta, (a1, 0.05, 0.05), p) for p in TRACKED_POINTS}
    np.testing.assert_allclose(paths["junction"], x[:, 0])
    np.testing.assert_allclose(paths["nose"] - centre, centre - paths["junction"], atol=1e-15)
    hp = {p: head_path(t, xy, edges, head_angle=theta) for p, xy in paths.items()}
    assert abs(hp["center"].concavity) < 1e-5
    assert hp["junction"].concavity < -1e-3
    assert hp["junction"].mode == 1.0
    assert hp["nose"].concavity > 1e-3  # carried backward at the extremes
    assert hp["center"].head_rotation == pytest.approx(2 * tilt, rel=1e-3)
    with pytest.raises(ValueError, match="track"):
        tracked_path(x, centre, theta, (a1, 0.05, 0.05), "tail")


def test_tethered_head_uses_its_axis():
    t = T_RUN
    xy = np.stack([np.zeros_like(t), 0.02 * np.sin(2 * np.pi * t / PERIOD)], 1)
    edges = t[-1] - PERIOD * np.arange(10, -1, -1)
    hp = head_path(t, xy, edges, head_angle=np.full(t.size, 0.1), tethered=True)
    np.testing.assert_allclose(hp.direction, [-math.cos(0.1), -math.sin(0.1)], atol=1e-12)
    assert hp.speed < 1e-4 * SPEED
    assert hp.amplitude == pytest.approx(0.04 * math.cos(0.1), rel=1e-3)
    assert math.isnan(hp.concavity)
    assert math.isnan(hp.mode)


def test_wave_amplitude_is_the_half_width_of_the_envelope_at_its_widest():
    """A wave y = E(s) sin(k s - w t) with the envelope E(s) = a sin(pi s) (widest, a, at
    s = 1/2; zero at both ends), on a cell swimming along -e_x at SPEED: the wave
    amplitude is a, to the sampling of s and t; the tip's path has no amplitude."""
    t = T_RUN
    s = np.linspace(0.0, 1.0, 201)
    w, k, a = 2 * np.pi / PERIOD, 2 * np.pi, 0.07
    x = np.zeros((t.size, s.size, 3))
    x[:, :, 0] = s[None, :] - SPEED * t[:, None]
    x[:, :, 1] = a * np.sin(np.pi * s)[None, :] * np.sin(k * s[None, :] - w * t[:, None])
    edges = t[-1] - PERIOD * np.arange(6, -1, -1)
    assert wave_amplitude(t, x, edges, np.array([-1.0, 0.0])) == pytest.approx(a, rel=2e-3)
    tip = tracked_path(x, x[:, 0], np.zeros(t.size), (0.1, 0.05, 0.05), "tip")
    np.testing.assert_allclose(tip, x[:, -1])
    assert head_path(t, tip, edges).amplitude < 1e-12
    with pytest.raises(ValueError, match="x must have shape"):
        wave_amplitude(t, x[:, :, 0], edges, np.array([-1.0, 0.0]))


def test_ranges_between_coarse_records_are_refined_to_the_extremes():
    """A head path y = Y sin(w t) and a head angle theta = Th sin(w t + 1), sampled 15
    times a beat with the samples off the extremes (docs/model.md §10.4): the amplitude
    A = 2 Y and the turn 2 Th within 1e-3, where the extreme samples miss them by 0.7 %
    and 1.1 % here. The wave amplitude likewise, on a standing wave."""
    w, Y, Th = 2 * np.pi / PERIOD, 0.02, 0.3
    dt = PERIOD / 15
    t = np.arange(0.0, 6 * PERIOD + dt / 2, dt) + 0.37 * dt
    xy = np.stack([-SPEED * t, Y * np.sin(w * t)], axis=1)
    theta = Th * np.sin(w * t + 1.0)
    edges = t[0] + PERIOD * np.arange(1, 6)
    hp = head_path(t, xy, edges, head_angle=theta)
    assert hp.amplitude == pytest.approx(2 * Y, rel=1e-3)
    assert hp.head_rotation == pytest.approx(2 * Th, rel=1e-3)
    inside = (t > edges[0]) & (t < edges[1])
    assert np.ptp(xy[inside, 1]) < 2 * Y * (1 - 5e-3)  # what the extreme samples give
    assert np.ptp(theta[inside]) < 2 * Th * (1 - 5e-3)
    s = np.linspace(0.0, 1.0, 51)
    x = np.zeros((t.size, s.size, 3))
    x[:, :, 0] = s[None, :] - SPEED * t[:, None]
    x[:, :, 1] = 0.07 * np.sin(np.pi * s)[None, :] * np.sin(w * t[:, None])
    assert wave_amplitude(t, x, edges, np.array([-1.0, 0.0])) == pytest.approx(0.07, rel=1e-3)


# -- wave direction ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("k", "direction"),
    [(2 * np.pi, "base-to-tip"), (-2 * np.pi, "tip-to-base"), (np.pi, "base-to-tip"),
     (-3 * np.pi, "tip-to-base")],
)
def test_wave_direction_and_wave_number(k, direction):
    t = T_RUN
    kappa = np.cos(k * S[None, :] - 2 * np.pi * t[:, None] / PERIOD)
    wave = travelling_wave(t, kappa, S, PERIOD, t[-1] - 10 * PERIOD, t[-1])
    assert wave.direction == direction
    assert wave.wave_number == pytest.approx(k, rel=1e-3)


def test_standing_wave():
    t = T_RUN
    kappa = np.cos(2 * np.pi * S)[None, :] * np.cos(2 * np.pi * t / PERIOD)[:, None]
    wave = travelling_wave(t, kappa, S, PERIOD, t[-1] - 10 * PERIOD, t[-1])
    assert wave.direction == "standing"
    assert abs(wave.wave_number) < 1e-2


# -- PCA -----------------------------------------------------------------------------------


def test_pca_rank_one(rng):
    f = S**2 - 0.3 * np.sin(3 * S)
    g = rng.standard_normal(300)
    kappa = 0.7 + np.outer(g, f)  # minus its time mean: (g - <g>) f, rank one
    pca = curvature_pca(kappa, s_weight(NF))
    assert pca.variance[0] == pytest.approx(1.0, abs=1e-13)
    assert np.all(pca.variance[1:] < 1e-13)
    w = np.array(s_weight(NF))
    gamma = f / math.sqrt(np.sum(w * f**2))
    np.testing.assert_allclose(abs(pca.modes[0] @ (w * gamma)), 1.0, rtol=1e-12)
    np.testing.assert_allclose(pca.reconstruct(1), kappa, atol=1e-12)


def test_pca_travelling_wave_has_two_equal_modes():
    period, dt = 1.6, 0.02  # 80 samples per period: sums over whole periods
    t = np.arange(0, 10 * 80) * dt
    kappa = np.sin(2 * np.pi * S[None, :] - 2 * np.pi * t[:, None] / period)
    pca = curvature_pca(kappa, s_weight(NF))
    np.testing.assert_allclose(pca.variance[:2], [0.5, 0.5], atol=1e-12)
    assert np.all(pca.variance[2:] < 1e-12)
    w = np.array(s_weight(NF))
    gram = (pca.modes[:2] * w) @ pca.modes[:2].T
    np.testing.assert_allclose(gram, np.eye(2), atol=1e-12)
    # the two modes span sin(2 pi s) and cos(2 pi s)
    basis = np.stack([np.sin(2 * np.pi * S), np.cos(2 * np.pi * S)]) * math.sqrt(2)
    overlap = (pca.modes[:2] * w) @ basis.T
    np.testing.assert_allclose(np.abs(np.linalg.det(overlap)), 1.0, atol=1e-12)


# -- energy and efficiency -----------------------------------------------------------------


@pytest.mark.parametrize("dt", [0.04, 0.02, 0.01, 0.005])
def test_energy_budget_over_whole_beats_is_second_order_accurate(dt):
    """W_d = int P_d dt per beat is 2.5 T exactly; the errors are bounded by C dt^2
    (a window off by one sample would be wrong by ~ dt / (8 T) ~ 3e-3)."""
    t = np.arange(0.0, 20.0, dt)
    edges = t[-1] - PERIOD * np.arange(8, -1, -1)
    budget = energy_budget(t, *energies(t), edges)
    assert budget.n_beats == 8
    assert abs(budget.dissipated_work / (2.5 * PERIOD) - 1) < 5e-4 * dt**2
    assert abs(budget.active_work / (2.5 * PERIOD) - 1) < 5e-4 * dt**2
    assert abs(budget.residual) < 5e-4 * dt**2
    assert abs(budget.closure) < 3e-2 * dt**2  # Delta E from linear interpolation


def test_energy_budget_with_a_drift_closes_with_delta_e():
    t = np.arange(0.0, 20.0, 0.005)
    edges = t[-1] - PERIOD * np.arange(8, -1, -1)
    budget = energy_budget(t, *energies(t, drift=0.3), edges)
    w_a = (2.5 + 0.3) * 8 * PERIOD
    assert budget.energy_change == pytest.approx(0.3 * 8 * PERIOD, rel=1e-5)
    assert budget.residual == pytest.approx(0.3 * 8 * PERIOD / w_a, rel=1e-4)
    assert abs(budget.closure) < 1e-5


def test_head_drag_in_run_units_for_a_sphere():
    r = 0.05
    # a sphere of radius r feels 6 pi nu r v; in run units nu -> Sp^4 / (8 pi xi_perp)
    expected = 6 * math.pi * r * SP**4 / (8 * math.pi * XI_PERP)
    assert head_axial_drag(SP, XI_PERP, (r, r, r)) == pytest.approx(expected, rel=1e-12)
    # prolate: the Chwang-Wu axial resistance 6 pi a1 X^A (value for a2/a1 = 0.6)
    a1, a2 = 0.0625, 0.0375
    e = math.sqrt(1 - (a2 / a1) ** 2)
    big_l = math.log((1 + e) / (1 - e))
    x_a = (8 / 3) * e**3 / (-2 * e + (1 + e**2) * big_l)
    expected = 6 * math.pi * a1 * x_a * SP**4 / (8 * math.pi * XI_PERP)
    assert head_axial_drag(SP, XI_PERP, (a1, a2, a2)) == pytest.approx(expected, rel=1e-12)


def test_swimming_efficiency_formula():
    assert swimming_efficiency(2.0, 0.1, 1.5, 0.6) == pytest.approx(2.0 * 0.01 * 1.5 / 0.6)
    assert math.isnan(swimming_efficiency(2.0, 0.1, 1.5, 0.0))
    assert math.isnan(swimming_efficiency(2.0, math.nan, 1.5, 0.6))


# -- analyze -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("k", "direction"), [(2 * np.pi, "base-to-tip"), (-2 * np.pi, "tip-to-base")]
)
def test_analyze_synthetic_run(k, direction):
    t = T_RUN
    ds = make_run(t, wave_phi(t, k), path(t, angle=2.0))
    m = analyze(ds, tau0=0.04)
    assert m["oscillating"] is True
    assert m["reason"] == "periodic"
    assert m["period"] == pytest.approx(PERIOD, rel=1e-5)
    assert m["frequency_hz"] == pytest.approx(1 / (PERIOD * 0.04), rel=1e-5)
    assert m["wave_direction"] == direction
    assert m["speed"] == pytest.approx(SPEED, rel=1e-4)
    assert m["amplitude"] == pytest.approx(2 * Y_AMP, rel=2e-3)
    assert m["mode"] == 2.0  # the junction's arcs bulge forward
    assert m["track"] == "junction"
    assert m["concavity"] == pytest.approx(bulge_reference(), rel=5e-3)
    assert m["pca_variance"] == pytest.approx(1.0, abs=1e-12)  # a pure wave has rank two
    assert m["pca_variance_1"] == pytest.approx(0.5, abs=0.02)
    assert abs(m["energy_residual"]) < 1e-3
    c_f = head_axial_drag(SP, XI_PERP, (0.0625, 0.0375, 0.0375))
    assert m["head_drag"] == c_f
    w_d = 2.5 * PERIOD
    assert m["dissipated_work"] == pytest.approx(w_d, rel=1e-3)
    assert m["efficiency"] == pytest.approx(c_f * SPEED**2 * PERIOD / w_d, rel=2e-3)
    for key in ("oscillating", "period", "frequency", "frequency_hz", "amplitude", "speed",
                "wave_direction", "mode", "pca_variance", "efficiency", "energy_residual"):
        assert isinstance(m[key], bool | int | float | str)


def test_analyze_decaying_run_does_not_raise():
    t = T_RUN
    phi = np.exp(-t / 8)[:, None] * wave_phi(t)
    m = analyze(make_run(t, phi, path(t)))
    assert m["oscillating"] is False
    assert m["reason"] == "decaying"
    for key in ("period", "frequency", "frequency_hz", "amplitude", "speed", "mode",
                "efficiency", "energy_residual", "pca_variance"):
        assert math.isnan(m[key]), key
    assert m["wave_direction"] == "none"


def test_analyze_irregular_large_beat_gives_its_dominant_frequency_and_amplitude():
    """A large beat whose amplitude wanders from beat to beat at a wandering phase
    (flowviz.runfile.periodic "irregular"): measured over whole dominant periods,
    not NaN; its dominant frequency is the wave's."""
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 60.0, 0.02)
    beats = np.arange(t[-1] / PERIOD + 2)
    amp = np.interp(t / PERIOD, beats, 1.5 * (1.0 + 0.1 * rng.standard_normal(beats.size)))
    phase = 2 * np.pi * t / PERIOD + 0.6 * np.sin(2 * np.pi * t / (4.3 * PERIOD))
    phi = amp[:, None] / (2 * np.pi) * np.sin(2 * np.pi * S[None, :] - phase[:, None])
    m = analyze(make_run(t, phi, path(t)), tau0=0.05)
    assert m["reason"] == "irregular"
    assert m["oscillating"] is False  # not a steady beat: a loop does not settle on it
    assert m["frequency"] == pytest.approx(1 / PERIOD, rel=0.05)
    assert m["dominant_frequency_hz"] == pytest.approx(m["frequency"] / 0.05, rel=1e-12)
    assert m["n_beats"] >= 5
    assert m["wave_direction"] == "base-to-tip"
    assert m["wave_amplitude"] > 0.0
    assert math.isfinite(m["amplitude"])


@pytest.mark.parametrize("tau0", [0.04, 0.05])
def test_frequency_in_hz_carries_its_tau0_and_scales_as_its_inverse(tau0):
    t = T_RUN
    m = analyze(make_run(t, wave_phi(t), path(t)), tau0=tau0)
    assert m["tau0"] == tau0
    assert m["frequency_hz"] * tau0 == pytest.approx(1 / PERIOD, rel=1e-5)
    assert m["dominant_frequency_hz"] == pytest.approx(m["frequency_hz"], rel=1e-12)


def test_analyze_straight_and_non_finite_runs():
    t = T_RUN
    straight = analyze(make_run(t, np.zeros((t.size, NF)), path(t)))
    assert straight["oscillating"] is False
    assert straight["reason"] == "flat"
    phi = wave_phi(t)
    phi[-3] = np.nan
    blown = analyze(make_run(t, phi, path(t)))
    assert blown["oscillating"] is False
    assert "phi" in blown["reason"]


def test_clamped_run_has_no_efficiency():
    t = T_RUN
    xy = np.zeros((t.size, 2))
    run = analyze_run(make_run(t, wave_phi(t), xy, base="clamped"))
    assert run.beat.oscillating
    assert math.isnan(run.head_drag)
    assert math.isnan(run.efficiency)


def test_missing_variable_or_attribute_is_named():
    t = T_RUN
    ds = make_run(t, wave_phi(t), path(t))
    with pytest.raises(RunFileError, match="dissipation"):
        analyze(ds.drop_vars("dissipation"))
    ds = make_run(t, wave_phi(t), path(t))
    del ds.attrs["head_semi_axes"]
    with pytest.raises(RunFileError, match="head_semi_axes"):
        analyze(ds)
    with pytest.raises(ValueError, match="tau0"):
        analyze(make_run(t, wave_phi(t), path(t)), tau0=0.0)


def test_cli_json_and_summary(tmp_path, capsys):
    t = T_RUN
    path_nc = tmp_path / "run.nc"
    make_run(t, wave_phi(t), path(t)).to_netcdf(path_nc)
    assert main(["analyze", str(path_nc), "--json", "--tau0", "0.05"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("oscillating", "period", "frequency", "frequency_hz", "amplitude", "speed",
                "wave_direction", "mode", "pca_variance", "efficiency", "energy_residual"):
        assert key in out
    assert out["mode"] == 2  # forward-bulging junction path
    assert isinstance(out["mode"], int)
    assert out["frequency_hz"] == pytest.approx(1 / (PERIOD * 0.05), rel=1e-5)
    assert main(["analyze", str(path_nc)]) == 0
    text = capsys.readouterr().out
    assert "period T" in text
    assert "swimming mode" in text

    decayed = tmp_path / "decayed.nc"
    make_run(t, np.exp(-t / 8)[:, None] * wave_phi(t), path(t)).to_netcdf(decayed)
    assert main(["analyze", str(decayed), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["oscillating"] is False
    assert out["period"] is None
    assert out["mode"] is None

    assert main(["analyze", str(tmp_path / "absent.nc")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["analyze", str(path_nc), "--transient", "-1"]) == 2
    assert "transient" in capsys.readouterr().err
