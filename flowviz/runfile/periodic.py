"""Period detection of a (possibly multi-component) signal after its transient.

The one period detection of the package (docs/model.md §10.1): ``sperm.analysis``
finds the beat of a run with it and ``flowviz.average`` its beat averages. It
imports nothing from ``sperm``.

Method, for samples x_c(t_i) of components c (e.g. the curvature kappa(s, t),
one component per grid point s):

1. the samples are put on a uniform grid (linear interpolation, only if the
   saved times are not already uniform);
2. in the analysis window each component has its least-squares linear trend
   removed (so a slow rigid rotation of phi does not hide the beat);
3. the normalised autocorrelation summed over components,
   rho(tau) = 2 sum_i x(t_i) . x(t_i + tau) / sum_i (|x(t_i)|^2 + |x(t_i + tau)|^2)
   (sums over the n - tau overlapping pairs, x the vector of components; rho = 1
   exactly when x(t + tau) = x(t) throughout the window), is computed by FFT
   for lags up to half the window; the period is the first
   local maximum after the first zero crossing of rho whose height is at least
   90 % of the highest one (so T is chosen over 2T, 3T, and over T/2 when a
   harmonic is strong), refined by parabolic interpolation through the three
   samples around it, then refined again at the peak near the largest multiple
   m T that fits in the lag range (T = tau_m / m, which divides the
   interpolation error by m);
4. the signal is "oscillating" only if rho(T) >= ``min_correlation`` (periodic),
   it is not flat, the window holds at least ``min_beats`` whole periods, and
   its per-beat amplitude (the root-mean-square over components and over each
   beat) neither decays nor grows: the log-linear fit of the amplitudes of the
   successive beats changes by less than ``envelope_tol`` per beat, or, over
   three beats or more, by less than _TREND_T standard errors of its slope (a
   trend within the beat-to-beat scatter is no decay);
5. the dominant period T_d is the fast beat: the inverse of the peak of the
   power spectrum (summed over components, Hann window). A periodic signal
   whose period holds m >= 2 fast beats (T within _MULTIPLE_TOL of m T_d) is
   "multi-periodic" (still oscillating, T_d = T / m); a signal that is neither
   periodic nor steady, but whose trend lies within its scatter or whose power
   is concentrated in its dominant peak (at least _PEAK_SHARE of it within two
   bins), is "irregular": not
   oscillating, but its dominant period and the whole dominant periods of the
   window (``beat_period``, ``beat_edges``) are given, so that its frequency
   and amplitude can be measured. A steady decay or growth is still
   "decaying" or "growing", noise "not periodic".

Automatic transient (``transient=None``): a provisional period T0 is found on
the second half of the record; the record is cut into beats of length T0
counted back from its end, and the analysis window starts at the earliest beat
after which every beat's amplitude stays within ``settle_tol`` of the last
beat's (the envelope has settled). If fewer than ``min_beats + 1`` beats have
settled, the window is the second half of the record, and the envelope test of
step 4 reports the signal as decaying or growing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flowviz.runfile import checks

__all__ = ["Periodicity", "detect_period", "periodicity"]

#: relative spread of the sampling interval below which samples count as uniform
_UNIFORM_RTOL = 1e-6
#: a candidate autocorrelation peak must reach this fraction of the highest peak
_PEAK_FRACTION = 0.9
#: components transformed together in the autocorrelation
_FFT_COLUMNS = 16
#: a trend of the beat amplitudes is a decay or growth only if its slope exceeds this
#: many standard errors (over three beats or more; two beats cannot show a scatter)
_TREND_T = 3.0
#: share of the power within two bins of the dominant spectral peak above which a
#: signal that is not periodic is an irregular beat rather than noise
_PEAK_SHARE = 0.5
#: tolerance on period / dominant period being a whole number m >= 2 (multi-periodic)
_MULTIPLE_TOL = 0.05


@dataclass(frozen=True)
class Periodicity:
    """The beat of a signal as found by :func:`periodicity` (docs/model.md §10.1).

    period : float
        Period in the units of ``t`` (NaN if not oscillating).
    oscillating : bool
        True if the signal is periodic with a steady amplitude in the window.
    reason : str
        "periodic" or "multi-periodic" (oscillating), or why it is not: "irregular"
        (a beat, not steady: its dominant period is given), "too short", "flat",
        "not periodic", "decaying", "growing".
    t_start, t_end : float
        The analysis window (after the transient); t_end is the last sample.
    n_beats : int
        Whole periods in the window (0 if not oscillating).
    correlation : float
        Normalised autocorrelation rho(T) at one period (1 for an exactly
        periodic signal, NaN if no candidate period was found).
    envelope_change : float
        Relative change of the per-beat amplitude per beat (NaN if not measured).
    dominant_period : float
        The fast beat T_d (module docstring, step 5): the period itself for a
        simple periodic signal, period / m for a multi-periodic one, the
        dominant period of an irregular one; NaN otherwise.
    """

    period: float
    oscillating: bool
    reason: str
    t_start: float
    t_end: float
    n_beats: int
    correlation: float
    envelope_change: float
    dominant_period: float = math.nan

    @property
    def frequency(self) -> float:
        """1 / period, in the inverse units of ``t`` (NaN if not oscillating)."""
        return 1.0 / self.period if self.oscillating else math.nan

    @property
    def dominant_frequency(self) -> float:
        """1 / dominant_period, the fast beat's frequency (NaN where undefined)."""
        return 1.0 / self.dominant_period

    @property
    def beating(self) -> bool:
        """True if the signal beats, steadily (oscillating) or irregularly."""
        return self.oscillating or self.reason == "irregular"

    @property
    def beat_period(self) -> float:
        """The period the beats are cut by: period when oscillating, the dominant
        period when irregular, NaN otherwise."""
        if self.oscillating:
            return self.period
        return self.dominant_period if self.reason == "irregular" else math.nan

    @property
    def beat_edges(self) -> np.ndarray:
        """Times t_end - (n_beats - k) T, k = 0..n_beats (T = beat_period): the whole
        beats ending at t_end.

        Empty unless beating. Whole-beat averages and integrals are taken over
        [beat_edges[0], beat_edges[-1]].
        """
        if not self.beating:
            return np.empty(0)
        return self.t_end - self.beat_period * np.arange(self.n_beats, -1, -1,
                                                         dtype=np.float64)


def _validate(t, signal) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(signal, dtype=np.float64)
    if t.ndim != 1 or t.size < 3:
        raise ValueError(f"t must be a 1-D array of at least 3 times, got shape {t.shape}")
    if x.ndim == 0 or x.shape[0] != t.size:
        raise ValueError(
            f"signal must have the time axis first with len(t) = {t.size} samples, "
            f"got shape {x.shape}"
        )
    if not np.all(np.isfinite(t)):
        raise ValueError("t must be finite")
    if not np.all(np.diff(t) > 0):
        raise ValueError("t must be strictly increasing")
    if not np.all(np.isfinite(x)):
        raise ValueError("signal must be finite (it holds NaN or inf)")
    return t, x.reshape(t.size, -1)


def _uniform(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The samples on a uniform grid of the same span (unchanged if already uniform)."""
    dt = np.diff(t)
    if np.ptp(dt) <= _UNIFORM_RTOL * np.mean(dt):
        return t, x
    n = t.size
    tu = np.linspace(t[0], t[-1], n)
    xu = np.empty_like(x)
    for c in range(x.shape[1]):
        xu[:, c] = np.interp(tu, t, x[:, c])
    return tu, xu


def _detrend(x: np.ndarray) -> np.ndarray:
    """Each column minus its least-squares straight line in the sample index."""
    n = x.shape[0]
    u = np.arange(n, dtype=np.float64) - 0.5 * (n - 1)
    slope = (u @ x) / (u @ u)
    return x - x.mean(axis=0) - np.outer(u, slope)


def _autocorrelation(x: np.ndarray) -> np.ndarray:
    """Normalised autocorrelation rho(tau), lags 0..n//2, summed over the columns.

    rho(tau) = 2 sum_i x(i) . x(i + tau) / sum_i (|x(i)|^2 + |x(i + tau)|^2) over the
    n - tau overlapping pairs: 1 exactly when x(i + tau) = x(i) for all of them, so its
    maximum sits at the period whatever fraction of a period the window holds.
    """
    n = x.shape[0]
    nfft = 1 << (2 * n - 1).bit_length()
    power = np.zeros(nfft // 2 + 1)
    for c in range(0, x.shape[1], _FFT_COLUMNS):  # bounded memory for long runs
        spec = np.fft.rfft(x[:, c : c + _FFT_COLUMNS], nfft, axis=0)
        power += (spec.real**2 + spec.imag**2).sum(axis=1)
    lags = np.arange(n // 2 + 1)
    raw = np.fft.irfft(power, nfft)[lags]
    energy = np.concatenate(([0.0], np.cumsum((x**2).sum(axis=1))))
    pairs = energy[n - lags] + (energy[n] - energy[lags])
    return 2.0 * raw / pairs


def _parabolic_peak(rho: np.ndarray, i: int) -> tuple[float, float]:
    """Vertex (fractional lag, value) of the parabola through rho[i-1], rho[i], rho[i+1]."""
    a, b, c = rho[i - 1], rho[i], rho[i + 1]
    curv = a - 2.0 * b + c
    if curv >= 0.0:
        return float(i), float(b)
    p = 0.5 * (a - c) / curv
    return i + p, float(b - 0.25 * (a - c) * p)


def _autocorrelation_period(x: np.ndarray) -> tuple[float, float]:
    """(period in samples, rho at that lag), (nan, nan) if rho has no usable peak.

    The period must be shorter than half the window (lags up to n // 2).
    """
    rho = _autocorrelation(x)
    below = np.flatnonzero(rho < 0.0)
    if below.size == 0:
        return math.nan, math.nan
    z = int(below[0])
    inner = np.arange(max(z, 1), rho.size - 1)
    peaks = inner[(rho[inner] >= rho[inner - 1]) & (rho[inner] > rho[inner + 1])]
    if peaks.size == 0:
        return math.nan, math.nan
    top = rho[peaks].max()
    first = int(peaks[np.argmax(rho[peaks] >= _PEAK_FRACTION * top)])
    lag, height = _parabolic_peak(rho, first)
    # refine at the largest multiple m * lag inside the lag range
    m = int((rho.size - 2) // lag)
    if m >= 2:
        lo = max(1, math.floor(m * lag - 0.25 * lag))
        hi = min(rho.size - 2, math.ceil(m * lag + 0.25 * lag))
        j = lo + int(np.argmax(rho[lo : hi + 1]))
        if lo < j < hi:
            lag = _parabolic_peak(rho, j)[0] / m
    return lag, height


def _beat_amplitudes(x: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """RMS over components and over each beat [edges[k], edges[k+1]) (sample indices)."""
    out = np.empty(edges.size - 1)
    for k in range(edges.size - 1):
        seg = x[edges[k] : edges[k + 1]]
        out[k] = math.sqrt(float(((seg - seg.mean(axis=0)) ** 2).sum(axis=1).mean()))
    return out


def _envelope_trend(amplitudes: np.ndarray) -> tuple[float, bool]:
    """(exp(b) - 1, significant) for the least-squares fit log a_k = a + b k of the
    beat amplitudes; significant: |b| > _TREND_T standard errors of b (always for two
    beats, whose fit has no residual)."""
    k = np.arange(amplitudes.size, dtype=np.float64)
    b, a = np.polyfit(k, np.log(amplitudes), 1)
    if amplitudes.size < 3:
        return math.expm1(b), True
    residual = np.log(amplitudes) - (a + b * k)
    stderr = math.sqrt(float(residual @ residual) / (k.size - 2)
                       / float(((k - k.mean()) ** 2).sum()))
    return math.expm1(b), abs(b) > _TREND_T * stderr


def _dominant_lag(x: np.ndarray) -> tuple[float, float]:
    """(dominant period in samples, share of the power within two bins of its peak).

    The peak of the power spectrum summed over components (Hann window; parabolic
    interpolation in log power); (nan, nan) without a peak between the zero and the
    Nyquist frequencies.
    """
    n = x.shape[0]
    power = np.zeros(n // 2 + 1)
    window = np.hanning(n)[:, None]
    for c in range(0, x.shape[1], _FFT_COLUMNS):
        spec = np.fft.rfft(x[:, c : c + _FFT_COLUMNS] * window, axis=0)
        power += (spec.real**2 + spec.imag**2).sum(axis=1)
    power[0] = 0.0
    k = int(np.argmax(power))
    total = float(power.sum())
    if not (0 < k < power.size - 1) or total <= 0.0:
        return math.nan, math.nan
    share = float(power[max(k - 2, 1) : k + 3].sum()) / total
    a, b, c = np.log(np.maximum(power[k - 1 : k + 2], 1e-300))
    curv = a - 2.0 * b + c
    lag = n / (k + (0.5 * (a - c) / curv if curv < 0.0 else 0.0))
    return lag, share


def periodicity(
    t,
    signal,
    *,
    transient: float | None = None,
    min_beats: int = 2,
    min_correlation: float = 0.5,
    envelope_tol: float = 0.01,
    settle_tol: float = 0.05,
    atol: float = 1e-10,
) -> Periodicity:
    """Period, window and verdict of ``signal`` (docs/model.md §10.1; module docstring).

    Parameters
    ----------
    t : (n,) array
        Strictly increasing sample times (uniform or not).
    signal : (n, ...) array
        Samples, time first; trailing axes are components (e.g. kappa(time, s)).
    transient : float or None
        Length of the initial interval discarded (t < t[0] + transient), >= 0;
        None (default) finds it from the settling of the amplitude envelope.
    min_beats : int
        Whole periods the window must hold, >= 2.
    min_correlation : float
        Lowest normalised autocorrelation rho(T) of a periodic signal, in (0, 1).
    envelope_tol : float
        Largest relative change of the beat amplitude per beat of a steady
        oscillation, > 0.
    settle_tol : float
        Relative band around the last beat's amplitude within which the envelope
        counts as settled (automatic transient), > 0.
    atol : float
        Root-mean-square amplitude (units of the signal) below which it is "flat", > 0.

    Returns
    -------
    Periodicity
        Never raises on a signal that is not periodic: it returns
        oscillating = False, period = NaN and the reason.

    Raises
    ------
    ValueError
        if t or signal are malformed or non-finite, or an option is out of range.
    """
    t, x = _validate(t, signal)
    min_beats = checks.integer("min_beats", min_beats, 2)
    min_correlation = checks.number("min_correlation", min_correlation, 0.0, 1.0,
                                    lo_open=True, hi_open=True)
    envelope_tol = checks.positive("envelope_tol", envelope_tol)
    settle_tol = checks.positive("settle_tol", settle_tol)
    atol = checks.positive("atol", atol)
    if transient is not None:
        transient = checks.number("transient", transient, 0.0)
    t, x = _uniform(t, x)
    dt = (t[-1] - t[0]) / (t.size - 1)
    n = t.size

    def verdict(i0: int, reason: str) -> Periodicity:
        return Periodicity(math.nan, False, reason, float(t[i0]), float(t[-1]), 0, math.nan,
                           math.nan)

    if transient is None:
        i0 = n // 2
        window = x[i0:]
        if window.shape[0] >= 3 and np.sqrt((_detrend(window) ** 2).sum(axis=1).mean()) > atol:
            lag0, _ = _autocorrelation_period(_detrend(window))
            if math.isfinite(lag0):
                nb = int((n - 1) // lag0)
                edges = np.rint(n - 1 - lag0 * np.arange(nb, -1, -1)).astype(int)
                amp = _beat_amplitudes(x, edges)
                settled = np.abs(amp / amp[-1] - 1.0) <= settle_tol
                unsettled = np.flatnonzero(~settled)
                first = int(unsettled[-1]) + 1 if unsettled.size else 0
                if nb - first >= min_beats + 1:
                    i0 = int(edges[first])
    else:
        i0 = int(np.searchsorted(t, t[0] + transient - 1e-9 * dt))
        if i0 >= n:
            return verdict(n - 1, "too short")

    beat = _judge(t, x, i0, min_beats, min_correlation, envelope_tol, atol)
    if transient is None and beat.reason in ("decaying", "growing") and i0 > n // 2:
        # an irregular envelope settles late: a trend seen over the last few beats
        # only is judged again over the second half of the record
        half = _judge(t, x, n // 2, min_beats, min_correlation, envelope_tol, atol)
        if half.reason not in ("decaying", "growing", "too short"):
            return half
    return beat


def _judge(t, x, i0: int, min_beats: int, min_correlation: float, envelope_tol: float,
           atol: float) -> Periodicity:
    """Steps 3-5 of the module docstring on the window x[i0:] (uniform samples)."""
    dt = (t[-1] - t[0]) / (t.size - 1)

    def verdict(reason: str, corr=math.nan, env=math.nan) -> Periodicity:
        return Periodicity(math.nan, False, reason, float(t[i0]), float(t[-1]), 0, corr, env)

    def irregular(reason: str, xd, lag_d, corr=math.nan, env=math.nan,
                  scattered=False, share=math.nan) -> Periodicity:
        """An irregular beat where the window holds min_beats dominant periods and
        its envelope trend is scatter (or its power sits in the dominant peak);
        else the verdict ``reason``."""
        nd = int((xd.shape[0] - 1) // lag_d) if math.isfinite(lag_d) else 0
        if nd < min_beats or not (scattered or share >= _PEAK_SHARE):
            return verdict(reason, corr, env)
        if not scattered:  # a steady decay or growth over the dominant periods stays one
            edges = np.rint(xd.shape[0] - 1 - lag_d * np.arange(nd, -1, -1)).astype(int)
            change, significant = _envelope_trend(_beat_amplitudes(xd, edges))
            if significant and abs(change) > envelope_tol:
                return verdict("decaying" if change < 0 else "growing", corr, change)
        return Periodicity(math.nan, False, "irregular", float(t[i0]), float(t[-1]), nd,
                           corr, env, lag_d * dt)

    window = x[i0:]
    if window.shape[0] < 2 * min_beats + 1:
        return verdict("too short")
    xd = _detrend(window)
    if np.sqrt((xd**2).sum(axis=1).mean()) <= atol:
        return verdict("flat")
    lag, corr = _autocorrelation_period(xd)
    lag_d, share = _dominant_lag(xd)
    if not math.isfinite(lag):
        return irregular("not periodic", xd, lag_d, share=share)
    if corr < min_correlation:
        return irregular("not periodic", xd, lag_d, corr, share=share)
    nb = int((window.shape[0] - 1) // lag)
    if nb < min_beats:
        return verdict("too short", corr)
    edges = np.rint(window.shape[0] - 1 - lag * np.arange(nb, -1, -1)).astype(int)
    amp = _beat_amplitudes(window, edges)
    if amp.min() <= atol:
        return verdict("flat", corr)
    env, significant = _envelope_trend(amp)
    if abs(env) > envelope_tol:
        reason = "decaying" if env < 0 else "growing"
        if significant and nb >= 3:
            return verdict(reason, corr, env)
        # within the scatter, or two beats that cannot show one: judged again over
        # the dominant periods
        return irregular(reason, xd, lag_d, corr, env, scattered=not significant, share=1.0)
    m = round(lag / lag_d) if math.isfinite(lag_d) else 1
    multiple = m >= 2 and abs(lag / lag_d - m) <= _MULTIPLE_TOL * m
    return Periodicity(
        period=lag * dt,
        oscillating=True,
        reason="multi-periodic" if multiple else "periodic",
        t_start=float(t[i0]),
        t_end=float(t[-1]),
        n_beats=nb,
        correlation=corr,
        envelope_change=env,
        dominant_period=lag * dt / (m if multiple else 1),
    )


def detect_period(t, signal, *, transient: float | None = None, **options) -> float:
    """Period of ``signal`` after its transient, NaN if it does not oscillate.

    Shorthand for ``periodicity(t, signal, transient=transient, **options).period``
    (docs/model.md §10.1); see :func:`periodicity` for the method.

    Parameters
    ----------
    t : (n,) float array
        Strictly increasing sample times.
    signal : (n, ...) float array
        Samples, time first; trailing axes are components (e.g. kappa(time, s)).
    transient : float or None, optional
        Length of the initial interval discarded; None finds it (:func:`periodicity`).
    **options
        The other keywords of :func:`periodicity` (min_beats, min_correlation, ...).

    Returns
    -------
    float
        The period, in the units of ``t``; NaN if the signal does not oscillate.
    """
    return periodicity(t, signal, transient=transient, **options).period
