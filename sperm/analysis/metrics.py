"""The analyses of one run: ``analyze(ds) -> dict`` of the paper's beat metrics.

Combines the period detection (flowviz.runfile.periodic) on the curvature, the head
path metrics (sperm.analysis.beat), the PCA of the curvature
(sperm.analysis.pca) and the energy budget and efficiency
(sperm.analysis.energy), all over the whole beats after the transient
(docs/model.md §10). A run that does not oscillate is not an error: it gives
oscillating = False, its reason, and NaN metrics; an irregular beat (reason
"irregular", flowviz.runfile.periodic) is measured over whole dominant periods.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from flowviz.runfile import checks
from flowviz.runfile.contract import RunFileError, check_run, quantity
from flowviz.runfile.periodic import Periodicity, periodicity
from sperm.analysis.beat import (
    TRACKED_POINTS,
    HeadPath,
    Wave,
    head_path,
    travelling_wave,
    wave_amplitude,
)
from sperm.analysis.energy import (
    EnergyBudget,
    energy_budget,
    head_axial_drag,
    swimming_efficiency,
)
from sperm.analysis.pca import CurvaturePCA, curvature_pca

__all__ = ["ANALYSIS_VARIABLES", "DEFAULT_TAU0", "METRIC_ATTRS", "RunAnalysis", "analyze",
           "analyze_run", "tracked_path"]

#: contract variables the analyses read
ANALYSIS_VARIABLES = (
    "phi",
    "x",
    "head_center",
    "head_angle",
    "s_weight",
    "bending_energy",
    "active_power",
    "dissipation",
)
#: motor correlation time for frequencies in Hz (paper, frequency figure), seconds
DEFAULT_TAU0 = 0.04
#: the netCDF attributes (flowviz.runfile.contract.quantity) of each metric of
#: :func:`analyze`, for the files that store them (sperm.sweep's summary, the hysteresis
#: loop); the strings have a long_name only
METRIC_ATTRS = {
    "oscillating": quantity("1 if the run oscillates (flowviz.runfile.periodic)"),
    "reason": {"long_name": "why the run oscillates or not (the period detection's verdict)"},
    "period": quantity("beat period T", "tau0"),
    "frequency": quantity("beat frequency 1/T", "tau0-1"),
    "frequency_hz": quantity("beat frequency 1/(T tau0) at the motor time tau0", units="Hz"),
    "dominant_frequency": quantity("frequency of the fast beat: the power spectrum's peak "
                                   "(the beat frequency but for a multi-periodic beat)",
                                   "tau0-1"),
    "dominant_frequency_hz": quantity("dominant_frequency at the motor time tau0", units="Hz"),
    "tau0": quantity("motor correlation time tau0 of frequency_hz", units="s"),
    "n_beats": quantity("whole beats analysed"),
    "t_start": quantity("start of the whole beats analysed", "tau0"),
    "t_end": quantity("end of the whole beats analysed", "tau0"),
    "amplitude": quantity("amplitude A of the tracked point's path across its chord", "L"),
    "amplitude_max": quantity("largest amplitude of one beat of the tracked point", "L"),
    "wave_amplitude": quantity("half the widest transverse range along the flagellum", "L"),
    "speed": quantity("swimming speed v_h of the tracked point", "L tau0-1"),
    "wave_direction": {"long_name": "direction of the bending wave: base-to-tip, tip-to-base, "
                                    "standing or none"},
    "wave_number": quantity("wave number k = -d arg(kappa_hat)/ds of the bending wave", "L-1",
                            units="rad"),
    "mode": quantity("swimming mode, 1 or 2, from the concavity of the junction's path"),
    "concavity": quantity("mean bulge of the half-beat arcs of the tracked point's path over "
                          "the chord squared"),
    "concavity_stderr": quantity("standard error of the concavity"),
    "head_rotation": quantity("range of the head angle over a beat", units="rad"),
    "track": {"long_name": "the point whose path gives amplitude, speed and concavity"},
    "pca_variance": quantity("fraction of the curvature's variance in the first two PCA modes"),
    "pca_variance_1": quantity("fraction of the curvature's variance in the first PCA mode"),
    "pca_variance_2": quantity("fraction of the curvature's variance in the second PCA mode"),
    "efficiency": quantity("swimming efficiency C_f v_h^2 T / W_d, paper Eq. (38)"),
    "energy_residual": quantity("(W_a - W_d) / W_a over the whole beats"),
    "energy_closure": quantity("(W_a - W_d - Delta E) / W_a over the whole beats"),
    "active_work": quantity("active work W_a per beat", "B L-1"),
    "dissipated_work": quantity("dissipated work W_d per beat", "B L-1"),
    "head_drag": quantity("axial drag coefficient C_f of the head", "B L-3 tau0"),
}


@dataclass(frozen=True)
class RunAnalysis:
    """Everything the analyses found in a run (docs/model.md §10).

    The parts other than ``beat`` are None when the run does not oscillate;
    ``head_drag`` is NaN for a run without a head (base = "clamped").
    """

    beat: Periodicity
    tau0: float
    head: HeadPath | None
    wave: Wave | None
    pca: CurvaturePCA | None
    energy: EnergyBudget | None
    head_drag: float
    track: str = TRACKED_POINTS[0]
    #: the junction's path, from which the mode is read (the same object as
    #: ``head`` when track = "junction")
    junction: HeadPath | None = None
    #: amplitude of the flagellar wave (half the widest range along the flagellum,
    #: sperm.analysis.beat.wave_amplitude), NaN when it does not oscillate
    wave_amplitude: float = math.nan

    @property
    def mode(self) -> float:
        """Swimming mode 1 or 2 from the concavity of the junction's path (NaN if undefined)."""
        return self.junction.mode if self.junction is not None else math.nan

    @property
    def efficiency(self) -> float:
        """eta_swim = C_f v_h^2 T / W_d, paper Eq. (38) (NaN if it does not swim)."""
        if self.head is None or self.energy is None:
            return math.nan
        return swimming_efficiency(
            self.head_drag, self.head.speed, self.beat.beat_period, self.energy.dissipated_work
        )

    def summary(self) -> dict:
        """The flat dict of metrics (floats, ints, bools, strings; NaN where undefined)."""
        nan = math.nan
        b, h, w, p, e = self.beat, self.head, self.wave, self.pca, self.energy
        var = p.variance if p is not None else np.full(2, nan)
        var = np.concatenate((var, np.zeros(max(0, 2 - var.size))))
        return {
            "oscillating": bool(b.oscillating),
            "reason": b.reason,
            "period": float(b.beat_period),
            "frequency": 1.0 / float(b.beat_period),
            "frequency_hz": 1.0 / (float(b.beat_period) * self.tau0),
            "dominant_frequency": float(b.dominant_frequency),
            "dominant_frequency_hz": float(b.dominant_frequency) / self.tau0,
            "tau0": self.tau0,
            "n_beats": int(b.n_beats),
            "t_start": float(b.beat_edges[0]) if b.beating else float(b.t_start),
            "t_end": float(b.t_end),
            "amplitude": h.amplitude if h else nan,
            "amplitude_max": h.amplitude_max if h else nan,
            "wave_amplitude": self.wave_amplitude,
            "speed": h.speed if h else nan,
            "wave_direction": w.direction if w else "none",
            "wave_number": w.wave_number if w else nan,
            "mode": self.mode,
            "concavity": h.concavity if h else nan,
            "concavity_stderr": h.concavity_stderr if h else nan,
            "head_rotation": h.head_rotation if h else nan,
            "track": self.track,
            "pca_variance": float(var[0] + var[1]),
            "pca_variance_1": float(var[0]),
            "pca_variance_2": float(var[1]),
            "efficiency": self.efficiency,
            "energy_residual": e.residual if e else nan,
            "energy_closure": e.closure if e else nan,
            "active_work": e.active_work if e else nan,
            "dissipated_work": e.dissipated_work if e else nan,
            "head_drag": self.head_drag,
        }


def _open(source):
    import xarray as xr

    if isinstance(source, xr.Dataset):
        return source, "dataset"
    path = os.fspath(source)
    if not os.path.exists(path):
        raise FileNotFoundError(f"run file {path!r} does not exist")
    try:
        return xr.open_dataset(path), repr(path)
    except (OSError, ValueError) as err:
        raise RunFileError(f"{path!r} is not a readable netCDF run file: {err}") from err


def _attr(ds, name: str, source: str):
    if name not in ds.attrs:
        raise RunFileError(f"{source} is not a complete run file: missing attribute {name}")
    return ds.attrs[name]


def tracked_path(x, head_center, head_angle, semi_axes, track: str) -> np.ndarray:
    """Path of the tracked point of the cell (docs/model.md §10.4-10.5).

    Parameters
    ----------
    x : (n, Nf, 3) float array
        Centreline positions; the junction is x[:, 0], the distal tip x[:, -1].
    head_center : (n, 3) float array
    head_angle : (n,) float array
        Angle of the head's major axis with e_x; the junction sits at the +a1
        pole of the body frame, the nose at the -a1 pole.
    semi_axes : sequence of 3 floats
        The head's semi-axes (a1 first).
    track : str
        One of TRACKED_POINTS: "junction", "center", "nose" or "tip".

    Returns
    -------
    (n, 3) float array
    """
    if track == "junction":
        return np.asarray(x)[:, 0, :]
    if track == "tip":
        return np.asarray(x)[:, -1, :]
    if track == "center":
        return np.asarray(head_center)
    if track == "nose":
        a1 = float(np.asarray(semi_axes, dtype=np.float64)[0])
        axis = np.stack([np.cos(head_angle), np.sin(head_angle), np.zeros_like(head_angle)], 1)
        return np.asarray(head_center) - a1 * axis
    raise ValueError(f"track = {track!r} is not one of {TRACKED_POINTS}")


def _beats(ds, name: str, transient: float | None):
    """(t, arrays, kappa, beat) of a checked run: its times, the ANALYSIS_VARIABLES as
    float64 arrays, the curvature and its periodicity after ``transient``
    (flowviz.runfile.periodic); beat is the reason instead where the records cannot be
    analysed (too short, not finite). RunFileError if time does not increase."""
    t = np.asarray(ds["time"].values, dtype=np.float64)
    arrays = {v: np.asarray(ds[v].values, dtype=np.float64) for v in ANALYSIS_VARIABLES}
    if t.size < 3:
        return t, arrays, None, "too short"
    for v in ANALYSIS_VARIABLES:
        if not np.all(np.isfinite(arrays[v])):
            return t, arrays, None, f"non-finite values in {v}"
    if not np.all(np.diff(t) > 0):
        raise RunFileError(f"{name}: time must be strictly increasing")

    from sperm.flagellum import curvature

    kappa = curvature(arrays["phi"])
    return t, arrays, kappa, periodicity(t, kappa, transient=transient)


def analyze_run(
    source, *, tau0: float = DEFAULT_TAU0, transient: float | None = None,
    track: str = TRACKED_POINTS[0],
) -> RunAnalysis:
    """All the analyses of a run (docs/model.md §10).

    Parameters
    ----------
    source : str, path-like or xarray.Dataset
        A run file, or a Dataset following the run file contract.
    tau0 : float
        Motor correlation time in seconds, > 0, for the frequency in Hz (default 0.04).
    transient : float or None
        Time (units of tau0) discarded at the start; None finds the transient
        automatically (flowviz.runfile.periodic; docs/model.md §10.1).
    track : str
        The point of the head whose path gives the speed, amplitude and
        concavity: one of TRACKED_POINTS, default "junction" (the article's head
        trajectory). The mode is always read from the junction's path.

    Returns
    -------
    RunAnalysis
        The beat, head, wave, PCA and energy analyses; ``.summary()`` is
        :func:`analyze`'s dict.

    Raises
    ------
    flowviz.runfile.contract.RunFileError (a ValueError)
        Naming a missing variable or attribute; ValueError for a bad tau0 or transient.
    """
    checks.positive("tau0", tau0)
    checks.choice("track", track, TRACKED_POINTS)
    ds, name = _open(source)
    check_run(ds, need=ANALYSIS_VARIABLES, source=name)
    base = str(ds.attrs.get("base", "free"))
    sp = float(_attr(ds, "Sp", name))
    xi_perp = float(_attr(ds, "xi_perp", name))
    head_drag = math.nan
    if base != "clamped":
        head_drag = head_axial_drag(sp, xi_perp, _attr(ds, "head_semi_axes", name))

    t, arrays, kappa, beat = _beats(ds, name, transient)
    if isinstance(beat, str):  # records that cannot be analysed
        t0 = float(t[0]) if t.size else math.nan
        t1 = float(t[-1]) if t.size else math.nan
        beat = Periodicity(math.nan, False, beat, t0, t1, 0, math.nan, math.nan)
        return RunAnalysis(beat, float(tau0), None, None, None, None, head_drag, track)
    if not beat.beating:
        return RunAnalysis(beat, float(tau0), None, None, None, None, head_drag, track)
    edges = beat.beat_edges
    semi_axes = ds.attrs.get("head_semi_axes", (0.0, 0.0, 0.0))

    def path_of(point: str) -> HeadPath:
        xy = tracked_path(arrays["x"], arrays["head_center"], arrays["head_angle"], semi_axes,
                          point)
        return head_path(t, xy, edges, head_angle=arrays["head_angle"],
                         tethered=base == "clamped")

    head = path_of(track)
    junction = head if track == "junction" else path_of("junction")
    s = np.asarray(ds["s"].values, dtype=np.float64)
    wave = travelling_wave(t, kappa, s, beat.beat_period, edges[0], edges[-1])
    inside = (t >= edges[0]) & (t <= edges[-1])
    pca = curvature_pca(kappa[inside], arrays["s_weight"])
    works = {}
    if all(v in ds.variables for v in ("active_work", "dissipated_work")):
        works = {v: np.asarray(ds[v].values, dtype=np.float64)
                 for v in ("active_work", "dissipated_work")}
        if not all(np.all(np.isfinite(w)) for w in works.values()):
            works = {}
    energy = energy_budget(
        t, arrays["bending_energy"], arrays["active_power"], arrays["dissipation"], edges,
        **works,
    )
    amplitude = wave_amplitude(t, arrays["x"], edges, junction.direction)
    return RunAnalysis(beat, float(tau0), head, wave, pca, energy, head_drag, track, junction,
                       amplitude)


def analyze(source, *, tau0: float = DEFAULT_TAU0, transient: float | None = None,
            track: str = TRACKED_POINTS[0]) -> dict:
    """The paper's metrics of a run as a flat dict (docs/model.md §10).

    Parameters
    ----------
    source : str, path-like or xarray.Dataset
        A run file, or a Dataset following the run file contract.
    tau0 : float, optional
        Motor correlation time in seconds, > 0, for the frequency in Hz.
    transient : float or None, optional
        Time (units of tau0) discarded at the start; None finds it.
    track : str, optional
        One of TRACKED_POINTS (:func:`analyze_run`).

    Returns
    -------
    dict
        oscillating (bool), reason (str: "periodic", "multi-periodic", "irregular" or
        why it does not beat), period (of an irregular beat: its dominant period),
        frequency (1/tau0 units), frequency_hz (at tau0), dominant_frequency and
        dominant_frequency_hz (the fast beat: frequency but for a multi-periodic beat,
        whose period holds several), tau0 (s), n_beats, t_start, t_end (the whole
        beats analysed),
        amplitude, amplitude_max (the tracked point's range across the path),
        wave_amplitude (half the widest range along the flagellum), speed,
        wave_direction (str), wave_number, mode
        (1.0, 2.0 or NaN, from the junction's path), concavity, concavity_stderr,
        head_rotation (range of the head angle over a beat, rad), track (the
        point whose path gives amplitude, speed and concavity), pca_variance
        (fraction captured by the first two PCA modes), pca_variance_1,
        pca_variance_2, efficiency, energy_residual, energy_closure, active_work,
        dissipated_work (per beat), head_drag (C_f). A run that does not beat gives
        oscillating = False and NaN metrics, no error; an irregular one gives
        oscillating = False and its metrics over whole dominant periods.

    Raises
    ------
    flowviz.runfile.contract.RunFileError (a ValueError)
        As :func:`analyze_run`.
    """
    return analyze_run(source, tau0=tau0, transient=transient, track=track).summary()


def amplitude_drift(source, t_start: float, t_end: float,
                    track: str = TRACKED_POINTS[0]) -> float:
    """(A_late - A_early) / A: how much the beat still changes over a window of a run.

    The beats are the whole beats that :func:`analyze_run` finds in [t_start, t_end]
    (no transient discarded; only the beat detection and the tracked path are
    computed); A is the tracked point's amplitude over all of them
    (:func:`analyze`'s ``amplitude``), A_early and A_late the same over the first and
    the last n // 2 of the n beats, on the same beat edges. Near a crossover a beat
    relaxes over several beats (docs/model.md §15.8): a window whose metrics still
    hold that transient has a drift well above the beat-to-beat scatter (below 1e-3
    once settled). NaN if the window holds fewer than two whole beats.

    Parameters
    ----------
    source : str, path-like or xarray.Dataset
        A run file, or a Dataset following the run file contract.
    t_start, t_end : float
        The window (units of tau0), e.g. :func:`analyze`'s t_start and t_end.
    track : str, optional
        One of TRACKED_POINTS.
    """
    checks.choice("track", track, TRACKED_POINTS)
    ds, name = _open(source)
    check_run(ds, need=ANALYSIS_VARIABLES, source=name)
    times = np.asarray(ds["time"].values, dtype=np.float64)
    pad = 0.5 * float(np.min(np.diff(times))) if times.size > 1 else 0.0
    window = ds.sel(time=slice(t_start - pad, t_end + pad))
    t, arrays, _, beat = _beats(window, name, 0.0)
    if isinstance(beat, str) or not beat.oscillating:
        return math.nan
    edges = np.asarray(beat.beat_edges)
    n = edges.size - 1
    if n < 2:
        return math.nan
    xy = tracked_path(arrays["x"], arrays["head_center"], arrays["head_angle"],
                      window.attrs.get("head_semi_axes", (0.0, 0.0, 0.0)), track)
    tethered = str(window.attrs.get("base", "free")) == "clamped"

    def amplitude(beat_edges) -> float:
        return head_path(t, xy, beat_edges, head_angle=arrays["head_angle"],
                         tethered=tethered).amplitude

    half = n // 2
    return float((amplitude(edges[n - half:]) - amplitude(edges[: half + 1]))
                 / amplitude(edges))
