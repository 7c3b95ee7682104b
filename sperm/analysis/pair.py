"""Synchronisation of the bodies of one run file (format 3, docs/dataset.md "Several bodies").

``analyze_sync(ds)`` applies sperm.analysis.sync to a run of N >= 2 bodies: the phase of
each body by the Hilbert transform of beta_k(t) = phi_k(1/2, t) (the PRL's choice, sync's
module docstring), the phase difference delta_k = psi_0 - psi_k of each body k >= 1
against body 0 (the PRL's delta = psi_1 - psi_2 with its filament 1 our body 0), and, after
the interactions switch on at the file's ``t_on``: the locked state, the time to lock
(from t_on), the phase slips and the fit of the Adler equation (the PRL's Eq. (7)) with
standard errors, in units of 1 / tau0 and per beat period T. For a pair of free swimmers
also the separation of the head centres and their relative orientation against time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from sperm.analysis.sync import (
    AdlerFit,
    LockedState,
    fit_adler,
    hilbert_phase,
    locked_state,
    phase_difference,
    wrap,
)

__all__ = ["MIN_BEATS", "PairSync", "SyncAnalysis", "analyze_sync", "beat_signal"]

#: beats the record must hold after t_on (or --from-time): the Hilbert phase loses about
#: one period at each end (hilbert_phase's trim), the fit needs the rest
MIN_BEATS = 4.0


@dataclass(frozen=True)
class PairSync:
    """Body ``k`` against body 0 (analyze_sync).

    delta : (n,) unwrapped psi_0 - psi_k on SyncAnalysis.t (the whole analysed record)
    lock : locked_state of delta after t_on; its t_lock measured from t_on
    fit : fit_adler of delta after t_on, rates in 1 / tau0
    separation, angle : (m,) |head_center_k - head_center_0| and the unwrapped
        head_angle_k - head_angle_0 on SyncAnalysis.t_record, for two free bodies; None
        otherwise
    drift : slope of delta over locked_state's final window (rad / tau0): a "locked"
        delta that still drifts by less than tol over that window shows here
    separation_rate, angle_rate : slopes of the least-squares lines of separation and
        angle after t_on (per tau0); nan for clamped bodies
    """

    k: int
    delta: np.ndarray
    lock: LockedState
    drift: float
    fit: AdlerFit
    separation: np.ndarray | None
    angle: np.ndarray | None
    separation_rate: float
    angle_rate: float


@dataclass(frozen=True)
class SyncAnalysis:
    """The synchronisation of a run of several bodies (analyze_sync).

    t : (n,) times of the phases (the record from t_start, trimmed by hilbert_phase)
    psi : (N, n) phase of each body (rad, increasing)
    frequency : (N,) mean angular frequency of each body (rad / tau0)
    period : T = 2 pi / (mean of the frequencies), tau0
    t_on : the time the interactions switch on (the file's attribute)
    t_start : the start of the analysed record (from_time, or the first record)
    t_record : (m,) the record's times from t_start (for separation and angle)
    pairs : one PairSync for each body k = 1 .. N - 1
    """

    t: np.ndarray
    psi: np.ndarray
    frequency: np.ndarray
    period: float
    t_on: float
    t_start: float
    t_record: np.ndarray
    pairs: tuple[PairSync, ...]

    def summary(self) -> dict:
        """Plain numbers (JSON-ready but for NaN): the run, then one entry per pair."""
        after = self.t_record >= max(self.t_on, self.t_start)
        out = {
            "n_bodies": int(self.psi.shape[0]),
            "t_on": self.t_on,
            "t_start": self.t_start,
            "t_phase": [float(self.t[0]), float(self.t[-1])],
            "period": self.period,
            "frequency": [float(f) for f in self.frequency],
            "pairs": [],
        }
        T = self.period
        for p in self.pairs:
            f, lock = p.fit, p.lock
            entry = {
                "bodies": [0, p.k],
                "state": lock.state,
                "delta_start_pi": float(wrap(p.delta[self.t >= self.t_on][0]) / math.pi),
                "delta_end_pi": float(wrap(p.delta[-1]) / math.pi),
                "delta_locked_pi": lock.delta_locked / math.pi,
                "t_lock": lock.t_lock,
                "t_lock_periods": lock.t_lock / T,
                "slips": lock.slips,
                "drift_T": p.drift * T,
                "eps": f.eps, "eps_se": f.eps_se, "alpha": f.alpha, "alpha_se": f.alpha_se,
                "eps_T": f.eps * T, "eps_T_se": f.eps_se * T,
                "alpha_T": f.alpha * T, "alpha_T_se": f.alpha_se * T,
                "residual_rms": f.residual_rms,
            }
            if p.separation is not None:
                sep, ang = p.separation[after], p.angle[after]
                entry.update(
                    separation_start=float(sep[0]), separation_end=float(sep[-1]),
                    separation_rate=p.separation_rate,
                    angle_start=float(wrap(ang[0])), angle_end=float(wrap(ang[-1])),
                    angle_rate=p.angle_rate,
                )
            out["pairs"].append(entry)
        return out


def beat_signal(ds) -> np.ndarray:
    """beta_k(t) = phi_k(s = 1/2, t), (N, n_time): a cubic spline of phi along s (exact at
    a node at s = 1/2, which an odd Nf has)."""
    s = np.asarray(ds["s"].values, dtype=float)
    phi = np.asarray(ds["phi"].transpose("time", "body", "s").values, dtype=float)
    return CubicSpline(s, phi, axis=2)(0.5).T


def _slope(t, y) -> float:
    return float(np.polyfit(t - t[0], y, 1)[0]) if t.size >= 2 else math.nan


def analyze_sync(ds, *, from_time: float | None = None, tol: float = 0.1,
                 window: float = 0.25) -> SyncAnalysis:
    """Phases, phase differences, locking and Adler fit of a run of several bodies.

    ds : an xarray.Dataset of a run file of format 3 with ``n_bodies`` >= 2 (``phi(time,
        body, s)``, attributes ``t_on``, ``base``; ``head_center``, ``head_angle`` for
        free bodies).
    from_time : start of the analysed record (default its first record); the phases are
        taken over the record from there (the time before t_on included, each body beating
        alone), the locking and the fit over the part after max(t_on, from_time).
    tol, window : locked_state's locking tolerance (rad) and final window (fraction).

    ValueError for a file of one body, a from_time outside the record, or a record of
    fewer than MIN_BEATS beats after t_on.
    """
    n_bodies = int(ds.attrs.get("n_bodies", 1))
    if n_bodies < 2 or "body" not in ds.dims:
        raise ValueError(f"sperm sync needs a run of several bodies; this file has {n_bodies}")
    t_all = np.asarray(ds["time"].values, dtype=float)
    if t_all.size < 3:
        raise ValueError(f"the run holds {t_all.size} records; sperm sync needs a beating record")
    t_start = float(t_all[0]) if from_time is None else float(from_time)
    if not t_all[0] <= t_start < t_all[-1]:
        raise ValueError(f"from_time = {from_time!r} must be within the record "
                         f"[{t_all[0]:g}, {t_all[-1]:g})")
    t_on = float(ds.attrs.get("t_on", 0.0))
    if not t_on < t_all[-1]:
        raise ValueError(f"the interactions switch on at t_on = {t_on:g}, after the record's "
                         f"end {t_all[-1]:g}: nothing to synchronise")
    keep = t_all >= t_start
    t_rec = t_all[keep]
    beta = beat_signal(ds)[:, keep]
    t_from = max(t_on, t_start)
    b = beta[0] - beta[0].mean()
    up = t_rec[1:][(b[:-1] < 0) & (b[1:] >= 0)]
    beats = (t_all[-1] - t_from) / float(np.diff(up).mean()) if up.size >= 2 else 0.0
    if beats < MIN_BEATS:
        raise ValueError(
            f"the record holds {beats:.1f} beats of body 0 after t = {t_from:g} (t_on = "
            f"{t_on:g}, end {t_all[-1]:g}); sperm sync needs at least {MIN_BEATS:g}: run longer"
        )
    try:
        phase = hilbert_phase(beta, t_rec)
    except ValueError as err:
        raise ValueError(f"no phase of the beat from t = {t_start:g}: {err}") from None
    period = 2.0 * math.pi / float(np.mean(phase.frequency))
    on = phase.t >= t_from
    if on.sum() < 4:
        raise ValueError(f"the phase after t = {t_from:g} holds {on.sum()} samples: run longer")
    bases = ds.attrs.get("base", ["free"] * n_bodies)
    bases = [bases] * n_bodies if isinstance(bases, str) else list(bases)
    t_after = t_rec >= t_from
    pairs = []
    for k in range(1, n_bodies):
        delta = phase_difference(phase.psi[0], phase.psi[k])[1]
        lock = locked_state(delta[on], phase.t[on], tol=tol, window=window)
        lock = LockedState(lock.state, lock.delta_locked, lock.t_lock - t_on, lock.slips,
                           lock.spread)
        t_on_phase = phase.t[on]
        final = t_on_phase >= t_on_phase[-1] - window * (t_on_phase[-1] - t_on_phase[0])
        drift = _slope(t_on_phase[final], delta[on][final])
        fit = fit_adler(delta[on], t_on_phase)
        separation = angle = None
        sep_rate = ang_rate = math.nan
        if bases[0] == "free" and bases[k] == "free":
            hc = np.asarray(ds["head_center"].transpose("time", "body", "xyz").values)[keep]
            ha = np.asarray(ds["head_angle"].transpose("time", "body").values)[keep]
            separation = np.linalg.norm(hc[:, k] - hc[:, 0], axis=1)
            angle = np.unwrap(ha[:, k] - ha[:, 0])
            angle -= angle[0] - wrap(angle[0])
            sep_rate = _slope(t_rec[t_after], separation[t_after])
            ang_rate = _slope(t_rec[t_after], angle[t_after])
        pairs.append(PairSync(k, delta, lock, drift, fit, separation, angle, sep_rate, ang_rate))
    return SyncAnalysis(
        t=phase.t, psi=phase.psi, frequency=np.asarray(phase.frequency), period=period,
        t_on=t_on, t_start=t_start, t_record=t_rec, pairs=tuple(pairs),
    )
