"""Synchronisation of beating flagella: phases, phase differences, locking, Adler fit, noise.

Chakrabarti & Saintillan, "Hydrodynamic synchronization of spontaneously beating
filaments", Phys. Rev. Lett. 123, 208101 (2019) (the "PRL"; its model and results are
summarised in docs/notes/2026-12-24-prl-synchronisation.md):

- the phase psi of each filament is that of the analytic signal of beta(t) = phi(1/2, t)
  (the PRL's Hilbert transform), taken to a phase that grows uniformly by the
  protophase-to-phase transform the PRL cites (Kralemann et al., Phys. Rev. E 77,
  066205 (2008));
- the phase difference delta(t) = psi_1 - psi_2 locks in phase (delta -> 0), in
  antiphase (delta -> pi) or elsewhere, and follows the Adler equation, the PRL's
  Eq. (7): d(delta)/dt = eps sin(delta) + alpha sin(2 delta);
- with biochemical noise (the PRL's Eq. (6)) delta fluctuates about its locked value
  (the PRL's Fig. 4(a, b)) and slips by +-2 pi (its Fig. 4(c)); the stationary
  density of the stochastic Adler equation is the von Mises density
  P(delta) = exp(-eps cos(delta) / D) / (2 pi I0(|eps| / D)).

Every function takes plain arrays (no run file, no solver): t in any unit, the rates
eps and alpha come out in the inverse of that unit (per tau0 for a run's time; pass
t / T for rates per period). The PRL's eps = -1.02, alpha = 0.15 are per second at
tau0 = 50 ms (the note, section "units").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal, special
from scipy.integrate import solve_ivp

__all__ = [
    "ANTIPHASE",
    "IN_PHASE",
    "OTHER",
    "UNLOCKED",
    "AdlerFit",
    "LockedState",
    "NoiseStatistics",
    "Phase",
    "adler_rhs",
    "fit_adler",
    "hilbert_phase",
    "locked_state",
    "noise_statistics",
    "phase_difference",
    "phase_slips",
    "wrap",
]

IN_PHASE = "in-phase"
ANTIPHASE = "antiphase"
OTHER = "other"
UNLOCKED = "unlocked"


def wrap(x):
    """x mapped to (-pi, pi] (x - 2 pi k for the integer k that puts it there)."""
    return math.pi - np.mod(math.pi - np.asarray(x, dtype=float), 2.0 * math.pi)


def _as_series(t, name="t"):
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 3:
        raise ValueError(f"{name} must be a 1-D array of at least 3 times, got shape {t.shape}")
    dt = np.diff(t)
    if not np.all(np.isfinite(t)) or np.any(dt <= 0):
        raise ValueError(f"{name} must be finite and strictly increasing")
    if np.ptp(dt) > 1e-6 * dt.mean():
        raise ValueError(f"{name} must be uniformly spaced (the Hilbert transform is an FFT)")
    return t


@dataclass(frozen=True)
class Phase:
    """Phases of one or several signals on a common, trimmed time axis.

    t : (n,) times kept (both ends trimmed, see hilbert_phase)
    psi : (..., n) phase of each signal, increasing, in rad
    frequency : (...,) mean angular frequency of each signal (slope of psi, rad / unit t)
    trim : time removed at each end
    """

    t: np.ndarray
    psi: np.ndarray
    frequency: np.ndarray
    trim: float


def hilbert_phase(beta, t, *, trim_periods=1.0, harmonics=10):
    """Phase of a (nearly) periodic signal by the Hilbert transform (the PRL, Sec. "phase").

    beta : (..., n) signal(s) sampled at the uniform times t (the PRL takes
        beta(t) = phi(1/2, t)); several signals (one per body) along the leading axes.
    t : (n,) uniform times.
    trim_periods : time cut at each end, in mean periods of the slowest signal (>= 0).
    harmonics : terms of the protophase-to-phase transform (0: keep the protophase).

    The mean of each signal is removed and scipy.signal.hilbert gives the analytic
    signal zeta = beta + i H[beta] (the PRL's zeta(t)); its argument, unwrapped, is the
    protophase theta. The FFT behind hilbert treats the series as periodic: a series of a
    non-integer number of periods jumps between its last and first samples, and the
    analytic signal near both ends is wrong by an error that decays only like 1 / (distance
    from the end) (0.03 rad one period in, for a cosine). Each signal is therefore first
    cut to whole cycles, from its first to its last upward crossing of its mean, so that
    its periodic extension is continuous with a continuous slope (the error one period in
    drops to about 1e-3 rad), and the phase is then trimmed by ``trim_periods`` mean
    periods of the slowest signal at both ends of the range every signal covers. The
    result lives on that shorter time axis ``Phase.t``, the same for every signal, so
    that phase differences line up. (Mirror padding does not help: an even extension
    only moves the jump to the slope, 0.04 rad one period in.)

    The protophase of a non-sinusoidal beat does not grow uniformly within a cycle. The
    PRL's "geometric gauge" [its Ref. 67, Kralemann et al. 2008, Eq. (13)] maps it to
    the phase whose density over a cycle is uniform:
        psi = theta + sum_{0 < |k| <= K} S_k / (i k) (exp(i k theta) - 1),
        S_k = < exp(-i k theta) >   (average over the kept samples),
    with K = ``harmonics``. psi equals theta on average over a cycle (the mean frequency
    is unchanged). A phase that decreases anywhere (the analytic signal turning back
    around the origin: a beat whose harmonics dominate its fundamental, or noise larger
    than the beat) is an error, not something to be smoothed away: ValueError.
    """
    t = _as_series(t)
    beta = np.asarray(beta, dtype=float)
    if beta.shape[-1] != t.size:
        raise ValueError(f"beta's last axis ({beta.shape[-1]}) must match t ({t.size})")
    if not np.all(np.isfinite(beta)):
        raise ValueError("beta must be finite")
    if not trim_periods >= 0:
        raise ValueError(f"trim_periods must be >= 0, got {trim_periods}")
    if int(harmonics) != harmonics or harmonics < 0:
        raise ValueError(f"harmonics must be an integer >= 0, got {harmonics}")
    flat = beta.reshape(-1, t.size)
    theta = np.full(flat.shape, np.nan)
    for j, b in enumerate(flat):
        b = b - b.mean()
        up = np.flatnonzero((b[:-1] < 0) & (b[1:] >= 0))
        if up.size < 2:
            raise ValueError(f"beta (signal {j}) completes fewer than one cycle about its mean")
        cut = slice(up[0] + 1, up[-1] + 1)  # whole cycles: its periodic extension is smooth
        theta[j, cut] = np.unwrap(np.angle(signal.hilbert(b[cut] - b[cut].mean())))
    finite = np.all(np.isfinite(theta), axis=0)
    ends = t[finite][[0, -1]]
    omega = np.array([(th[finite][-1] - th[finite][0]) / (ends[1] - ends[0]) for th in theta])
    trim = trim_periods * 2.0 * math.pi / float(np.min(omega))
    keep = finite & (t >= ends[0] + trim) & (t <= ends[1] - trim)
    if keep.sum() < 3:
        raise ValueError(
            f"the series ({t[-1] - t[0]:g}) is too short for a trim of {trim:g} at each end"
        )
    t, theta = t[keep], theta[:, keep]
    psi = theta.copy()
    if harmonics:
        # the density of theta over whole protophase cycles (a part-cycle biases S_k)
        cycles = np.floor((theta[:, -1] - theta[:, 0]) / (2.0 * math.pi))
        if np.any(cycles < 1):
            raise ValueError("the trimmed series holds less than one cycle: shorten trim_periods")
        whole = theta - theta[:, :1] < 2.0 * math.pi * cycles[:, None]
        for k in range(1, int(harmonics) + 1):
            e = np.exp(-1j * k * theta)
            s_k = np.where(whole, e, 0.0).sum(axis=1, keepdims=True)
            s_k /= whole.sum(axis=1, keepdims=True)
            # the +k and -k terms together: 2 Re[S_k (exp(i k theta) - 1) / (i k)]
            psi += 2.0 * np.real(s_k * (np.exp(1j * k * theta) - 1.0) / (1j * k))
    psi = psi.reshape((*beta.shape[:-1], t.size))
    dpsi = np.diff(psi, axis=-1)
    if np.any(dpsi < 0):
        idx = np.unravel_index(np.argmin(dpsi), dpsi.shape)
        raise ValueError(
            f"the phase decreases at t = {t[idx[-1]]:g} (signal {idx[:-1] or 0}): the "
            "analytic signal turns back, so the beat has no monotone Hilbert phase"
        )
    frequency = np.polyfit(t - t[0], np.moveaxis(psi, -1, 0).reshape(t.size, -1), 1)[0]
    return Phase(t=t, psi=psi, frequency=frequency.reshape(psi.shape[:-1]), trim=trim)


def phase_difference(phase_a, phase_b):
    """delta(t) = psi_a - psi_b (the PRL's delta = psi_1 - psi_2): (wrapped, unwrapped).

    phase_a, phase_b : (n,) continuous phases on the same times (hilbert_phase's psi).
    wrapped : delta in (-pi, pi].
    unwrapped : the continuous delta, shifted by a multiple of 2 pi so that it starts in
        (-pi, pi]; its steps of 2 pi are the phase slips (phase_slips).
    """
    a = np.asarray(phase_a, dtype=float)
    b = np.asarray(phase_b, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(
            f"phase_a and phase_b must be 1-D of equal length, got {a.shape}, {b.shape}"
        )
    delta = a - b
    unwrapped = delta - (delta[0] - wrap(delta[0]))
    return wrap(delta), unwrapped


def phase_slips(delta, center=0.0, capture=math.pi / 2):
    """Phase slips of an unwrapped delta(t): (count, indices, signs).

    delta sits in the well about ``center + 2 pi m`` for some integer m; a slip is
    counted when it enters the core |delta - center - 2 pi m'| < ``capture`` of
    another well m' (|m' - m| slips at once if it skipped wells). The hysteresis
    (0 < capture < pi) keeps noise about a barrier at center + (2m + 1) pi from
    counting as slips. Signs are +1 for delta gaining 2 pi, -1 for losing it.
    """
    delta = np.asarray(delta, dtype=float)
    if delta.ndim != 1 or delta.size < 1:
        raise ValueError("delta must be a non-empty 1-D array")
    if not 0 < capture < math.pi:
        raise ValueError(f"capture must be in (0, pi), got {capture}")
    m = np.rint((delta - center) / (2.0 * math.pi))
    core = np.abs(delta - center - 2.0 * math.pi * m) < capture
    well = int(m[0])
    indices, signs = [], []
    for i in np.flatnonzero(core):
        if m[i] != well:
            step = int(m[i]) - well
            indices.extend([int(i)] * abs(step))
            signs.extend([int(np.sign(step))] * abs(step))
            well = int(m[i])
    return len(indices), np.array(indices, dtype=int), np.array(signs, dtype=int)


@dataclass(frozen=True)
class LockedState:
    """The state delta(t) settles into (locked_state).

    state : IN_PHASE, ANTIPHASE, OTHER or UNLOCKED
    delta_locked : locked value in (-pi, pi] (circular mean over the final window);
        nan when unlocked
    t_lock : first time after which |wrap(delta - delta_locked)| < tol for good; nan
        when unlocked
    slips : phase slips over the whole series (phase_slips about delta_locked, or about
        the final circular mean when unlocked)
    spread : max |wrap(delta - circular mean)| over the final window
    """

    state: str
    delta_locked: float
    t_lock: float
    slips: int
    spread: float


def locked_state(delta, t, *, tol=0.1, window=0.25, class_tol=0.2):
    """Classify an unwrapped phase difference delta(t) (the PRL's Figs. 1(e)-(g), 3(a)).

    tol : locking tolerance (rad): the series is locked when, over the final ``window``
        (fraction of its duration, in (0, 1]), delta stays within tol of its circular
        mean and slips no more.
    class_tol : a locked value within class_tol (rad) of 0 is IN_PHASE, of pi ANTIPHASE;
        otherwise OTHER.
    """
    t = np.asarray(t, dtype=float)
    delta = np.asarray(delta, dtype=float)
    if t.ndim != 1 or t.shape != delta.shape or t.size < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing and delta of the same 1-D shape")
    if not tol > 0:
        raise ValueError(f"tol must be > 0, got {tol}")
    if not 0 < window <= 1:
        raise ValueError(f"window must be in (0, 1], got {window}")
    if not 0 < class_tol < math.pi / 2:
        raise ValueError(f"class_tol must be in (0, pi/2), got {class_tol}")
    final = t >= t[-1] - window * (t[-1] - t[0])
    mean = float(np.angle(np.exp(1j * delta[final]).mean()))
    spread = float(np.max(np.abs(wrap(delta[final] - mean))))
    slips, _, _ = phase_slips(delta, center=mean)
    final_slips, _, _ = phase_slips(delta[final], center=mean)
    if spread >= tol or final_slips:
        return LockedState(UNLOCKED, math.nan, math.nan, slips, spread)
    outside = np.flatnonzero(np.abs(wrap(delta - mean)) >= tol)
    t_lock = float(t[0] if outside.size == 0 else t[outside[-1] + 1])
    locked = float(wrap(mean))
    if abs(locked) < class_tol:
        state = IN_PHASE
    elif abs(wrap(locked - math.pi)) < class_tol:
        state = ANTIPHASE
    else:
        state = OTHER
    return LockedState(state, locked, t_lock, slips, spread)


def adler_rhs(delta, eps, alpha):
    """The PRL's Eq. (7): d(delta)/dt = eps sin(delta) + alpha sin(2 delta)."""
    return eps * np.sin(delta) + alpha * np.sin(2.0 * delta)


@dataclass(frozen=True)
class AdlerFit:
    """Least-squares fit of the Adler equation (fit_adler).

    eps, alpha, delta0 : fitted coupling, second harmonic (1 / unit of t) and delta(t0)
    eps_se, alpha_se, delta0_se : their standard errors, sqrt(diag(s^2 (J^T J)^-1)),
        s^2 = sum(r^2) / (n - 3), J the exact Jacobian (sensitivity equations)
    residual_rms : sqrt(mean(r^2)), r = delta_Adler(t) - delta(t) (rad)
    residual : r
    """

    eps: float
    alpha: float
    delta0: float
    eps_se: float
    alpha_se: float
    delta0_se: float
    residual_rms: float
    residual: np.ndarray


def _adler_solution(params, t):
    """delta(t) of Eq. (7) from delta(t[0]) = delta0, and its derivatives in the 3 parameters."""
    eps, alpha, delta0 = params

    def rhs(_, y):
        d = y[0]
        lin = eps * np.cos(d) + 2.0 * alpha * np.cos(2.0 * d)  # d f / d delta
        return [
            adler_rhs(d, eps, alpha),
            np.sin(d) + lin * y[1],
            np.sin(2.0 * d) + lin * y[2],
            lin * y[3],
        ]

    with np.errstate(under="ignore"):  # solve_ivp's first step takes nextafter(t0) - t0
        sol = solve_ivp(rhs, (t[0], t[-1]), [delta0, 0.0, 0.0, 1.0], t_eval=t,
                        method="DOP853", rtol=1e-10, atol=1e-12)
    if not sol.success:
        raise RuntimeError(f"the Adler equation failed to integrate: {sol.message}")
    return sol.y


def fit_adler(delta, t, *, guess=None):
    """Fit the PRL's Eq. (7), d(delta)/dt = eps sin(delta) + alpha sin(2 delta), to delta(t).

    delta : (n,) unwrapped phase difference (phase_difference), t : (n,) its times.
    guess : (eps, alpha) to start from; by default alpha = 0 and eps from the mean
        log-rate of tan(delta / 2), the exact solution of the alpha = 0 equation, over the
        samples with |delta| > 0.1 (a locked, noisy tail would flip its sign).

    The ODE's solution from delta0 = delta(t[0]) (a third fitted parameter) is fitted to
    the data, rather than its right-hand side to a differentiated delta: a derivative of
    a Hilbert phase amplifies its noise and its residual within-cycle wiggle, and a fit of
    the trajectory weighs the whole transient evenly. The Jacobian comes from the
    sensitivity equations integrated with delta, so the standard errors are those of the
    linearised least-squares problem, sqrt(diag(s^2 (J^T J)^-1)), s^2 = SSR / (n - 3).
    They are meaningful when the residuals are independent; residuals correlated in time
    (an Adler law that is not exact, a noise with a memory) make them optimistic.
    """
    t = np.asarray(t, dtype=float)
    delta = np.asarray(delta, dtype=float)
    if t.ndim != 1 or t.shape != delta.shape or t.size < 4 or np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing, of >= 4 times, and delta of its shape")
    if not np.all(np.isfinite(delta)):
        raise ValueError("delta must be finite")
    if guess is None:
        half = np.tan(np.clip(delta, -3.1, 3.1) / 2.0)
        ok = np.abs(half) > 0.05  # |delta| > 0.1: noise about delta = 0 flips the sign
        if ok.sum() >= 2 and np.all(np.sign(half[ok]) == np.sign(half[ok][0])):
            eps0 = np.polyfit(t[ok], np.log(np.abs(half[ok])), 1)[0]
        else:
            eps0 = 0.0
        guess = (eps0, 0.0)
    x0 = np.array([guess[0], guess[1], delta[0]], dtype=float)

    def residual(p):
        return _adler_solution(p, t)[0] - delta

    def jacobian(p):
        return _adler_solution(p, t)[1:].T

    res = optimize.least_squares(residual, x0, jac=jacobian, method="lm", xtol=1e-14, ftol=1e-14)
    r = res.fun
    dof = t.size - 3
    s2 = float(r @ r) / dof
    cov = s2 * np.linalg.pinv(res.jac.T @ res.jac)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    eps, alpha, delta0 = res.x
    return AdlerFit(
        eps=float(eps), alpha=float(alpha), delta0=float(delta0),
        eps_se=float(se[0]), alpha_se=float(se[1]), delta0_se=float(se[2]),
        residual_rms=float(np.sqrt(np.mean(r**2))), residual=r,
    )


@dataclass(frozen=True)
class NoiseStatistics:
    """Fluctuations of a noisy locked delta (the PRL's Fig. 4; noise_statistics).

    mean, variance : of the fluctuation delta - 2 pi m(t) about the current well m
    kappa : von Mises concentration kappa = |eps| / D of the fluctuation's circular
        distribution, from its mean resultant length R = I1(kappa) / I0(kappa) (the
        stationary density of the stochastic Adler equation, the PRL's Fig. 4(d));
        inf when R = 1
    density, edges : histogram of the fluctuation (numpy density, integrates to 1)
    slips : phase slips (phase_slips about ``center``)
    """

    mean: float
    variance: float
    kappa: float
    density: np.ndarray
    edges: np.ndarray
    slips: int


def _von_mises_kappa(r):
    """kappa with I1(kappa) / I0(kappa) = r (0 <= r < 1)."""
    if r <= 0:
        return 0.0
    if r >= 1:
        return math.inf

    def f(k):
        return special.i1e(k) / special.i0e(k) - r

    hi = 1.0
    while f(hi) < 0:
        hi *= 2.0
    return float(optimize.brentq(f, 0.0, hi, xtol=1e-12))


def noise_statistics(delta, *, center=0.0, bins=41, capture=math.pi / 2):
    """Distribution of a noisy phase difference about its locked value (the PRL's Fig. 4).

    delta : (n,) unwrapped phase difference over the stationary part of a noisy run.
    center : the locked value the wells sit at (0 for the PRL's in-phase lock).
    bins : histogram bins over (center - pi, center + pi].
    The fluctuation is delta - 2 pi m(t), m the well delta is in (the slips of
    phase_slips moved it between wells), so a slip does not inflate the variance; the
    PRL's Fig. 4(a, b) variance (proportional to the spacing d) is that of this
    fluctuation.
    """
    delta = np.asarray(delta, dtype=float)
    if delta.ndim != 1 or delta.size < 2 or not np.all(np.isfinite(delta)):
        raise ValueError("delta must be a finite 1-D array of at least 2 values")
    if int(bins) != bins or bins < 1:
        raise ValueError(f"bins must be a positive integer, got {bins}")
    slips, indices, signs = phase_slips(delta, center=center, capture=capture)
    well = np.zeros(delta.size)
    m0 = np.rint((delta[0] - center) / (2.0 * math.pi))
    for i, s in zip(indices, signs, strict=True):
        well[i:] += s
    fluct = delta - center - 2.0 * math.pi * (m0 + well)
    r = float(np.abs(np.exp(1j * fluct).mean()))
    density, edges = np.histogram(wrap(fluct), bins=int(bins), range=(-math.pi, math.pi),
                                  density=True)
    return NoiseStatistics(
        mean=float(fluct.mean()), variance=float(fluct.var()), kappa=_von_mises_kappa(r),
        density=density, edges=edges + center, slips=slips,
    )
