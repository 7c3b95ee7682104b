"""Beat metrics of a run: swimming speed, amplitude, wave direction, concavity and mode.

Paper, section III B ("Nonlinear dynamics, waveforms, and trajectory
analysis"); the definitions and formulas are in docs/model.md §10. Every
metric is taken over the whole beats [beat_edges[0], beat_edges[-1]] that
flowviz.runfile.periodic finds after the transient.

The head path is analysed in the frame of its mean swimming direction e_par
(the unit vector of the head's displacement over the whole beats) and
e_perp = e_z x e_par, so each metric is invariant under rotations of the
plane and under the direction in which the cell happens to travel.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from flowviz.runfile import checks

__all__ = [
    "CONCAVITY_TOL",
    "MODE_ROTATION_MAX",
    "STANDING_WAVE_NUMBER",
    "TRACKED_POINTS",
    "HeadPath",
    "Wave",
    "head_path",
    "mode_from_concavity",
    "travelling_wave",
    "wave_amplitude",
]

#: |concavity| below this (relative bulge of the half-beat arcs) leaves the mode undefined
CONCAVITY_TOL = 1e-3
#: a head that turns by more than this within a beat (rad) leaves the mode undefined:
#: its path is no crescent (docs/model.md §10.5; the cells at Sp >= 8 and high mu_a of
#: the stored maps, which turn by 3.5-3.9 rad and hardly swim)
MODE_ROTATION_MAX = math.pi
#: points of the cell whose path the analyses follow: the junction x(s = 0) (the
#: published article's "head trajectory", and the default), the centre of the
#: spheroid, its nose (the pole opposite the junction), and the distal tip x(s = 1)
#: (the amplitude of a tethered filament, whose junction does not move)
TRACKED_POINTS = ("junction", "center", "nose", "tip")
#: |mean phase lag per unit length| (rad / L) below which the wave counts as standing
STANDING_WAVE_NUMBER = 0.5


@dataclass(frozen=True)
class HeadPath:
    """Metrics of the head trajectory over whole beats (docs/model.md §10.3-10.5).

    speed : float
        v_h, mean over beats of |X_h(t_k + T) - X_h(t_k)| / T (run units L / tau0).
    amplitude : float
        A, mean over beats of the range (max - min) of the displacement across the
        beat's chord X_h(t_k + T) - X_h(t_k).
    amplitude_max : float
        The largest of the per-beat ranges.
    direction : (2,) array
        e_par, the unit mean swimming direction in the x-y plane.
    concavity : float
        Mean signed bulge of the half-beat arcs of the path relative to the chord
        between successive transverse extremes, divided by the chord length
        squared; > 0 when the arcs bulge forward (towards e_par). NaN if the
        path has fewer than two half-beat arcs or the cell does not swim.
    concavity_stderr : float
        Standard error of that mean over the arcs (NaN for fewer than two arcs).
    mode : float
        1.0 or 2.0 (see :func:`mode_from_concavity`), NaN if undefined.
    head_rotation : float
        Mean over beats of the range (max - min) of the head angle within the beat
        (rad); NaN without ``head_angle``.
    """

    speed: float
    amplitude: float
    amplitude_max: float
    direction: np.ndarray
    concavity: float
    concavity_stderr: float
    mode: float
    head_rotation: float = math.nan


@dataclass(frozen=True)
class Wave:
    """Direction of the bending wave (docs/model.md §10.6).

    direction : str
        "base-to-tip", "tip-to-base" or "standing".
    wave_number : float
        Amplitude-weighted mean phase lag of the beat's first temporal Fourier
        mode of kappa per unit arc length, k = -d arg(kappa_hat)/ds (rad / L);
        > 0 for a wave travelling from base (s = 0) to tip (s = 1).
    """

    direction: str
    wave_number: float


def _window_samples(t: np.ndarray, y: np.ndarray, t0: float, t1: float):
    """Samples of y (time first) in [t0, t1] with the end values interpolated in."""
    inside = (t > t0) & (t < t1)
    ends = np.stack([_interp(t, y, t0), _interp(t, y, t1)])
    tt = np.concatenate(([t0], t[inside], [t1]))
    yy = np.concatenate((ends[:1], y[inside], ends[1:]))
    return tt, yy


def _sampled_range(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """max - min over time (axis 0) of sampled y, each extreme refined by the vertex of
    the parabola through its sample and the two neighbours (docs/model.md §10.4).

    The largest sample of a smooth y falls short of its maximum by y'' dt^2 / 8 at
    worst (a sinusoid sampled n times a period: a (pi / n)^2 / 2 of its amplitude a,
    2.2 % at n = 15); the parabola's vertex leaves O(dt^3). An extreme at the first or
    last sample is kept as sampled.
    """
    t = np.asarray(t, dtype=np.float64)
    flat = np.asarray(y, dtype=np.float64).reshape(t.size, -1)
    cols = np.arange(flat.shape[1])
    out = []
    for sign in (1.0, -1.0):
        v = sign * flat
        i = np.argmax(v, axis=0)
        best = v[i, cols]
        c = np.nonzero((i > 0) & (i < t.size - 1))[0]
        j = i[c]
        h1, h2 = t[j] - t[j - 1], t[j + 1] - t[j]
        d1 = (v[j, c] - v[j - 1, c]) / h1
        d2 = (v[j + 1, c] - v[j, c]) / h2
        curv = (d2 - d1) / (h1 + h2)  # p(t) = v_j + slope (t - t_j) + curv (t - t_j)^2
        slope = (d1 * h2 + d2 * h1) / (h1 + h2)
        peak = curv < 0.0  # a maximum of the parabola (else the sample stands)
        best[c[peak]] -= slope[peak] ** 2 / (4.0 * curv[peak])
        out.append(sign * best)
    return (out[0] - out[1]).reshape(np.shape(y)[1:])


def _interp(t: np.ndarray, y: np.ndarray, ti: float) -> np.ndarray:
    """y (time first, trailing components) linearly interpolated at time ti."""
    flat = y.reshape(t.size, -1)
    return np.array([np.interp(ti, t, flat[:, c]) for c in range(flat.shape[1])]).reshape(
        y.shape[1:]
    )


def mode_from_concavity(concavity: float, stderr: float = math.nan,
                        head_rotation: float = math.nan) -> float:
    """Swimming mode from the concavity of the junction's path (docs/model.md §10.5).

    The published article's Fig. 4a: the head path of mode 1 (Sp = 4,
    mu_a = 1749) has its half-beat arcs bulging backward (concavity < 0), that
    of mode 2 (mu_a = 11928) bulging forward (concavity > 0), the path being
    that of the head-flagellum junction x(s = 0) (``TRACKED_POINTS[0]``; the
    sign is calibrated for that point only). The mode is NaN if |concavity| <
    CONCAVITY_TOL, when ``stderr`` is given if |concavity| < 3 stderr, and when
    ``head_rotation`` (the range of the head angle over a beat) is given if it
    exceeds MODE_ROTATION_MAX: a head turning by more than half a turn per beat
    traces no crescent.
    """
    if not math.isfinite(concavity) or abs(concavity) < CONCAVITY_TOL:
        return math.nan
    if math.isfinite(stderr) and abs(concavity) < 3.0 * stderr:
        return math.nan
    if math.isfinite(head_rotation) and head_rotation > MODE_ROTATION_MAX:
        return math.nan
    return 1.0 if concavity < 0 else 2.0


def _half_beat_extremes(perp: np.ndarray, samples_per_beat: float) -> np.ndarray:
    """Sample indices of the successive transverse extremes (alternating max and min).

    Zero crossings of the mean-removed transverse displacement closer than a
    quarter beat are merged (noise); between consecutive crossings the extreme
    is the sample of largest |perp| with the sign of the half-beat's mean.
    """
    y = perp - perp.mean()
    crossings = np.flatnonzero(np.signbit(y[:-1]) != np.signbit(y[1:]))
    kept: list[int] = []
    for c in crossings:
        if not kept or c - kept[-1] >= 0.25 * samples_per_beat:
            kept.append(int(c))
    extremes = []
    for a, b in itertools.pairwise(kept):
        seg = y[a + 1 : b + 1]
        sign = 1.0 if seg.sum() >= 0 else -1.0
        extremes.append(a + 1 + int(np.argmax(sign * seg)))
    return np.asarray(extremes, dtype=int)


def _vertex(par: np.ndarray, perp: np.ndarray, i: int) -> tuple[float, float]:
    """The extreme of perp near sample i, by the parabola through samples i-1, i, i+1.

    Returns (par, perp) at the parabola's vertex (par from the parabola through the
    same samples), so the arc's end points are located to O(dt^2) rather than O(dt).
    """
    if i == 0 or i == perp.size - 1:
        return float(par[i]), float(perp[i])
    a, b, c = perp[i - 1 : i + 2]
    curv = a - 2.0 * b + c
    x = 0.0 if curv == 0 else float(np.clip(0.5 * (a - c) / curv, -1.0, 1.0))
    pa, pb, pc = par[i - 1 : i + 2]

    def parabola(fa, fb, fc):
        return fb + 0.5 * (fc - fa) * x + 0.5 * (fa - 2.0 * fb + fc) * x * x

    return parabola(pa, pb, pc), parabola(a, b, c)


def _arc_bulges(par: np.ndarray, perp: np.ndarray, extremes: np.ndarray) -> np.ndarray:
    """Signed bulge of each arc between successive extremes: area / chord^2, > 0 forward.

    The area is the shoelace area of the arc closed by its chord, in the
    right-handed (par, perp) frame; it is counter-clockwise for an upward arc
    bulging forward and clockwise for a downward one, hence the factor
    sign(delta perp).
    """
    ends = [_vertex(par, perp, int(i)) for i in extremes]
    out = []
    for k, (a, b) in enumerate(itertools.pairwise(extremes)):
        u = np.concatenate(([ends[k][0]], par[a + 1 : b], [ends[k + 1][0]]))
        v = np.concatenate(([ends[k][1]], perp[a + 1 : b], [ends[k + 1][1]]))
        area = 0.5 * float(np.sum(u * np.roll(v, -1) - np.roll(u, -1) * v))
        chord2 = (u[-1] - u[0]) ** 2 + (v[-1] - v[0]) ** 2
        if chord2 > 0:
            out.append(area * math.copysign(1.0, v[-1] - v[0]) / chord2)
    return np.asarray(out)


def head_path(t, xy, beat_edges, head_angle=None, tethered: bool = False) -> HeadPath:
    """Speed, amplitude, concavity and mode of the head trajectory (docs/model.md §10.3-10.5).

    Parameters
    ----------
    t : (n,) array
        Sample times.
    xy : (n, 2) or (n, 3) array
        Head centre positions (only x and y are used: the beat is planar).
    beat_edges : (m + 1,) array
        Times of the edges of m >= 1 whole beats (Periodicity.beat_edges).
    head_angle : (n,) array, optional
        Angle of the head's major axis (continuous in time, not wrapped): gives
        ``head_rotation``. For a tethered cell, and for a free one
        without any net displacement, e_par = -(cos, sin) of its mean (the
        direction the head points in); without it, e_x.
    tethered : bool
        A cell held at its base (base = "clamped"): e_par from the head axis as
        above, and the concavity and mode, defined relative to the direction of
        travel, are NaN.
    """
    t = np.asarray(t, dtype=np.float64)
    xy = np.asarray(xy, dtype=np.float64)
    edges = np.asarray(beat_edges, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[0] != t.size or xy.shape[1] not in (2, 3):
        raise ValueError(f"xy must have shape (len(t), 2 or 3) = ({t.size}, 2|3), got {xy.shape}")
    if edges.ndim != 1 or edges.size < 2 or edges[0] < t[0] or edges[-1] > t[-1]:
        raise ValueError("beat_edges must hold at least two times inside the sampled interval")
    xy = xy[:, :2]
    period = float(np.mean(np.diff(edges)))
    at_edges = np.stack([_interp(t, xy, e) for e in edges])
    chords = np.diff(at_edges, axis=0)
    speed = float(np.mean(np.linalg.norm(chords, axis=1))) / period
    net = chords.sum(axis=0)
    swims = not tethered and bool(np.any(net != 0.0))
    if swims:
        e_par = net / np.linalg.norm(net)
    elif head_angle is not None:
        theta = float(np.mean(np.asarray(head_angle, dtype=np.float64)))
        e_par = -np.array([math.cos(theta), math.sin(theta)])
    else:
        e_par = np.array([1.0, 0.0])
    e_perp = np.array([-e_par[1], e_par[0]])
    ranges, turns = [], []
    angle = None if head_angle is None else np.asarray(head_angle, dtype=np.float64)
    for (a, b), d in zip(itertools.pairwise(edges), chords, strict=True):
        # each beat in the frame of its own chord, so a slowly turning path is measured
        # across its local direction; the global frame for a cell that does not swim
        length = float(np.linalg.norm(d))
        normal = np.array([-d[1], d[0]]) / length if swims and length > 0 else e_perp
        tt, seg = _window_samples(t, xy, a, b)
        ranges.append(float(_sampled_range(tt, seg @ normal)))
        if angle is not None:
            turns.append(float(_sampled_range(*_window_samples(t, angle, a, b))))
    rotation = float(np.mean(turns)) if turns else math.nan
    concavity = stderr = math.nan
    if swims:
        tt, seg = _window_samples(t, xy, edges[0], edges[-1])
        rel = seg - seg[0]
        perp = rel @ e_perp
        extremes = _half_beat_extremes(perp, period / np.mean(np.diff(tt)))
        bulges = _arc_bulges(rel @ e_par, perp, extremes)
        if bulges.size >= 1:
            concavity = float(bulges.mean())
        if bulges.size >= 2:
            stderr = float(bulges.std(ddof=1) / math.sqrt(bulges.size))
    return HeadPath(
        speed=speed,
        amplitude=float(np.mean(ranges)),
        amplitude_max=float(np.max(ranges)),
        direction=e_par,
        concavity=concavity,
        concavity_stderr=stderr,
        mode=mode_from_concavity(concavity, stderr, rotation),
        head_rotation=rotation,
    )


def wave_amplitude(t, x, beat_edges, e_par) -> float:
    """Amplitude a of the flagellar wave: half the largest range, over the flagellum, of the
    transverse displacement within a beat (docs/model.md §10.4).

    With y(s, t) = x(s, t) . (e_z x e_par),

        a_k = max over s of [max over beat k of y - min over beat k of y] / 2,
        a = (1/n) sum_k a_k.

    For a tethered filament this is the envelope's half-width at its widest point,
    the "A/L" of the clamped-filament article (Chakrabarti & Saintillan 2019, Fig. 5;
    §15.7). It is half a range, where the head amplitude A of :func:`head_path` is a
    whole range (the 2023 article's definitions).

    Parameters
    ----------
    t : (n,) array
        Sample times.
    x : (n, Nf, 2 or 3) array
        Centreline positions.
    beat_edges : (m + 1,) array
        Times of the edges of m >= 1 whole beats.
    e_par : (2,) array
        Unit mean swimming direction (HeadPath.direction; the head axis of a tethered
        cell).

    Returns
    -------
    float
        a, in units of L.

    Raises
    ------
    ValueError
        If x is not (len(t), Nf, 2 or 3).
    """
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    edges = np.asarray(beat_edges, dtype=np.float64)
    if x.ndim != 3 or x.shape[0] != t.size or x.shape[2] not in (2, 3):
        raise ValueError(f"x must have shape (len(t), Nf, 2 or 3), got {x.shape}")
    e_perp = np.array([-e_par[1], e_par[0]], dtype=np.float64)
    y = x[:, :, :2] @ e_perp
    halves = []
    for a, b in itertools.pairwise(edges):
        halves.append(float(np.max(_sampled_range(*_window_samples(t, y, a, b)))) / 2)
    return float(np.mean(halves))


def travelling_wave(t, kappa, s, period: float, t0: float, t1: float) -> Wave:
    """Direction of the bending wave from the phase of kappa along s (docs/model.md §10.6).

    kappa_hat(s) = sum_i kappa'(t_i, s) exp(-i omega t_i), omega = 2 pi / period, over
    the samples in [t0, t1] (kappa' = kappa minus its time mean); a wave
    kappa = cos(k s - omega t) gives kappa_hat ~ exp(-i k s). The mean phase lag per
    unit length is k = -arg(sum_j kappa_hat(s_{j+1}) conj(kappa_hat(s_j))) / ds,
    which weights each interval by the amplitudes at its ends.

    Parameters
    ----------
    t : (n,) array; kappa : (n, Nf) array; s : (Nf,) uniform arc-length grid;
    period : the beat period T > 0; t0, t1 : the whole-beat window.
    """
    t = np.asarray(t, dtype=np.float64)
    kappa = np.asarray(kappa, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64)
    checks.shape("kappa", kappa, (t.size, s.size))
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f"period = {period!r} must be positive and finite")
    inside = (t >= t0) & (t <= t1)
    k = kappa[inside] - kappa[inside].mean(axis=0)
    hat = np.exp(-2j * math.pi * t[inside] / period) @ k
    g = np.sum(hat[1:] * hat[:-1].conj())
    ds = float(np.mean(np.diff(s)))
    wave_number = -float(np.angle(g)) / ds if abs(g) > 0 else 0.0
    if abs(wave_number) < STANDING_WAVE_NUMBER:
        direction = "standing"
    else:
        direction = "base-to-tip" if wave_number > 0 else "tip-to-base"
    return Wave(direction=direction, wave_number=wave_number)
