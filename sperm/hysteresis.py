"""The hysteresis loop of the beat against mu_a: continuation up, then down (Fig. 5).

The published article traced the two swimming modes at Sp = 4 by ramping mu_a up
from a mode-1 beat and down from a mode-2 beat. ``hysteresis(Sp, mu_a, out=...)``
does it in steps: for each Sp, the up branch walks the mu_a values upwards, the
first point from rest (or from ``start``), each next point from the final state
of the one before (sperm.io.state_at, a continued run); the down branch walks
back from the top point's final state. Each point runs a transient, then as long
as it takes to analyse ``beats`` whole beats (sperm.analyze, extending its own
run file by resuming it), at most ``max_time``. Every point's run file stays in
``out`` (``point_file_name``), and ``out/loop.nc`` holds the beat metrics over
(branch, mu_a), and Sp if several.

The points of one Sp are a chain of dask tasks, each depending on the one
before; the chains of several Sp run in parallel on the sweep's cluster
(sperm.sweeps.dask_client). Rerunning the same loop skips finished points
(their file is replayed: the extension rule is a function of the file's records
only, and a complete file needs no step), resumes a point killed mid-run from its
checkpoint, and keeps the chain. A point that fails (blow-up, contact) is
recorded, and the next point starts from the last point that did not fail.
"""

from __future__ import annotations

import datetime
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from flowviz.runfile import checks
from flowviz.runfile.contract import CONVENTIONS, quantity
from sperm.analysis.metrics import DEFAULT_TAU0
from sperm.io import history_line, open_run, read_attrs, run_progress, state_at
from sperm.params import ParameterError, Params
from sperm.sweeps import (
    RUN_ERRORS,
    SWEEP_ATTRS,
    _check_cluster,
    _values,
    dask_client,
    gather,
    run_to,
    write_atomic,
)

__all__ = [
    "BRANCHES",
    "DRIFT_WARN",
    "LOOP_ATTRS",
    "LOOP_METRICS",
    "LOOP_NAME",
    "PERIOD_GUESS",
    "hysteresis",
    "loop_point",
    "point_file_name",
]

#: name of the loop's table in its directory
LOOP_NAME = "loop.nc"
BRANCHES = ("up", "down")
#: metrics of sperm.analyze kept in loop.nc (NaN where a point has none), and the
#: point's drift (sperm.analysis.amplitude_drift)
LOOP_METRICS = ("amplitude", "concavity", "mode", "frequency", "frequency_hz", "speed",
                "head_rotation",
                "wave_number", "pca_variance", "period", "n_beats", "drift")
#: |drift| (sperm.analysis.amplitude_drift) above this marks a point as not settled
#: (the CLI says so)
DRIFT_WARN = 0.005
#: beat period assumed before one is measured (tau0): a point first runs the transient
#: and beats + 1 periods of this length
PERIOD_GUESS = 4.0
#: the ramp fields: a loop sets mu_a itself, point by point
RAMP_FIELDS = ("mu_a_rate", "mu_a_end", "mu_a_t0")


def point_file_name(Sp: float, branch: str, mu_a: float) -> str:
    """Run file of one point, e.g. ``Sp4_up_mu_a_06000.nc`` (integer mu_a zero-padded)."""
    label = f"{int(mu_a):05d}" if float(mu_a).is_integer() else f"{mu_a:.12g}"
    return f"Sp{Sp:.12g}_{branch}_mu_a_{label}.nc"


def _grid(t: float, interval: float) -> float:
    """``t`` rounded up to the record grid k * interval."""
    return math.ceil(t / interval - 1e-9) * interval


def _analyse(path: Path, target: float, interval: float, transient: float,
             track: str | None, beats: int, tau0: float) -> tuple[dict, float]:
    """sperm.analyze of the records of ``path`` up to ``target`` (Hz at ``tau0``), and
    their last time; once ``beats`` whole beats are found, the metrics hold their
    amplitude_drift too."""
    from sperm.analysis import amplitude_drift, analyze

    kw = {} if track is None else {"track": track}
    with open_run(path) as ds:
        part = ds.sel(time=slice(None, target + 0.5 * interval)).load()
    metrics = analyze(part, tau0=tau0, transient=transient, **kw)
    if metrics["oscillating"] and metrics["n_beats"] >= beats:
        metrics["drift"] = amplitude_drift(part, metrics["t_start"], metrics["t_end"], **kw)
    return metrics, float(part.time.values[-1])


def _check_start(path: Path, state) -> None:
    """An existing point file must have started where this loop starts it."""
    if not path.exists():
        return
    try:
        attrs = read_attrs(path)
    except (OSError, ValueError):
        return  # unreadable (killed before its first flush): run_to starts it afresh
    was = (Path(str(attrs["continued_from"])).name, float(attrs["continued_from_time"])) \
        if "continued_from" in attrs else None
    want = None if state is None else (state.path.name, state.time)
    if was is None and want is None:
        return
    same = was is not None and want is not None and was[0] == want[0] and math.isclose(
        was[1], want[1], rel_tol=0.0, abs_tol=1e-9 * max(1.0, abs(want[1])))
    if not same:
        def where(w):
            return "rest" if w is None else f"{w[0]} at t = {w[1]:.12g}"
        raise ValueError(f"{path} started from {where(was)}, this loop starts it from "
                         f"{where(want)}; remove it or use another output directory")


def loop_point(fields: Mapping[str, Any], path: str, after: Mapping[str, Any] | None, *,
               beats: int, transient: float, max_time: float, track: str | None = None,
               flush_every: int | None = None, tau0: float = DEFAULT_TAU0) -> dict[str, Any]:
    """One point of a branch, as a dask task: run it to enough beats, then analyse it.

    Parameters
    ----------
    fields : sperm.Params fields of the point (its Sp and mu_a among them)
    path : its run file
    after : where it starts: the previous point's result (its ``next`` entry), a
        start ``{"path": run file, "time": record time or None}``, or None (rest)
    beats : whole beats to analyse, >= 1
    transient : time discarded at the start of the point (tau0), sperm.analyze's
    max_time : longest run of the point (tau0, from its start)
    track : sperm.analyze's tracked point (None: its default)
    flush_every : records between flushes of the run file
    tau0 : motor correlation time (s) of frequency_hz

    The point runs to its start + transient + (beats + 1) PERIOD_GUESS; while
    sperm.analyze of its records up to the current end finds fewer than
    ``beats`` whole beats, it is resumed to (beats - n_beats + 1) more measured
    periods (or as many PERIOD_GUESS if it does not oscillate), never past
    start + max_time. Each end is on the record grid and follows from the
    records before it, so a rerun replays the same ends.

    Returns
    -------
    dict with ``status`` ("ok": ``beats`` beats analysed; "incomplete": max_time
    reached with fewer; "failed": the run stopped, see ``error``), ``error``,
    ``action`` (what run_to did at each end, e.g. "ran+resumed"), ``file``,
    ``t_start``, ``t_reached``, the metrics of LOOP_METRICS, and ``next``: the
    start of the next point (this point's final record; the start of this one
    if it failed).
    """
    origin = None if after is None else after.get("next", after)
    origin = None if origin is None else dict(origin)
    out: dict[str, Any] = {"status": "failed", "error": "", "action": "",
                           "file": Path(path).name, "t_start": math.nan,
                           "t_reached": math.nan, "next": origin}
    out.update(dict.fromkeys(LOOP_METRICS, math.nan))
    path = Path(path)
    try:
        params = Params.from_dict(dict(fields))
        state = None if origin is None else state_at(origin["path"], origin["time"])
        t_start = 0.0 if state is None else state.time
        out["t_start"] = t_start
        _check_start(path, state)
        interval = params.dt * params.save_every
        t_cap = _grid(t_start + max_time, interval)
        target = min(_grid(t_start + transient + (beats + 1) * PERIOD_GUESS, interval), t_cap)
        actions = []
        while True:
            actions.append(run_to(params, path, target, flush_every=flush_every,
                                  initial=state))
            metrics, t_last = _analyse(path, target, interval, transient, track, beats, tau0)
            found = int(metrics["n_beats"]) if metrics["oscillating"] else 0
            if found >= beats:
                status, error = "ok", ""
                break
            if target >= t_cap - 1e-6 * interval:
                status = "incomplete"
                error = (f"{found} of {beats} whole beats by t = {t_last:.6g} (max_time "
                         f"{max_time:g})" + ("" if metrics["oscillating"]
                                             else f": {metrics['reason']}"))
                break
            more = (beats - found + 1) * (metrics["period"] if found else PERIOD_GUESS)
            target = min(_grid(target + more, interval), t_cap)
        out.update(status=status, error=error, action="+".join(actions),
                   next={"path": str(path), "time": t_last})
        out.update({key: float(metrics.get(key, math.nan)) for key in LOOP_METRICS})
    except RUN_ERRORS as err:
        out.update(status="failed", error=f"{type(err).__name__}: {err}")
    if path.exists():
        try:
            out["t_reached"] = run_progress(path)[1]
        except RUN_ERRORS:
            pass
    return out


#: the netCDF attributes of the loop's variables other than sperm.analyze's metrics
#: (sperm.analysis.METRIC_ATTRS) and those of a sweep (sperm.sweeps.SWEEP_ATTRS)
LOOP_ATTRS = {
    "branch": {"long_name": "up: mu_a walked upwards from the first point; down: walked back "
                            "from the top point's final state"},
    "status": {"long_name": "ok: the beats analysed; incomplete: max_time reached with fewer; "
                            "failed: see error"},
    "t_start": quantity("time at which the point started", "tau0"),
    "file": {"long_name": "the point's run file in the loop's directory"},
    "drift": quantity("relative change of the amplitude between the two halves of the beats "
                      "analysed (sperm.analysis.amplitude_drift); beyond "
                      f"{DRIFT_WARN:g} the point has not settled"),
}


def _loop_dataset(sp: list[float], mu: list[float], results: dict, attrs: dict):
    """xarray Dataset over (Sp, branch, mu_a) of the points' results."""
    import xarray as xr

    from sperm.analysis.metrics import METRIC_ATTRS

    shape = (len(sp), len(BRANCHES), len(mu))
    numbers = (*LOOP_METRICS, "t_start", "t_reached")
    texts = ("status", "error", "action", "file")
    data: dict[str, Any] = {k: np.full(shape, np.nan) for k in numbers}
    data.update({k: np.full(shape, "", dtype=object) for k in texts})
    for (s, branch, m), res in results.items():
        index = (sp.index(s), BRANCHES.index(branch), mu.index(m))
        for key in (*numbers, *texts):
            data[key][index] = res[key]
    dims = ("Sp", "branch", "mu_a")
    ds = xr.Dataset({k: (dims, v.astype(str) if v.dtype == object else v)
                     for k, v in data.items()},
                    coords={"Sp": sp, "branch": list(BRANCHES), "mu_a": mu}, attrs=attrs)
    for name, var in ds.variables.items():
        var.attrs.update({**METRIC_ATTRS, **SWEEP_ATTRS, **LOOP_ATTRS}.get(name, {}))
    ds.frequency_hz.attrs.update(units="Hz", tau0=float(attrs["tau0"]))
    return ds.squeeze("Sp") if len(sp) == 1 else ds


def hysteresis(Sp: Iterable[float] | float, mu_a: Iterable[float], *, out: str | os.PathLike,
               params: Mapping[str, Any] | None = None, beats: int = 6,
               transient: float = 8.0, max_time: float = 80.0,
               start: tuple[str | os.PathLike, float | None] | None = None,
               track: str | None = None, workers: int = 2, scheduler: str | None = None,
               retries: int = 2, flush_every: int | None = None, progress: bool = True,
               tau0: float = DEFAULT_TAU0, command: str | None = None):
    """Trace the loop of the beat against mu_a, up then down, at each Sp.

    Parameters
    ----------
    Sp : sperm numbers (one value or several: one chain each, in parallel)
    mu_a : the activities of the loop (at least 2; walked in increasing order,
        then back)
    out : directory of the points' run files (``point_file_name``) and of loop.nc
    params : the other sperm.Params fields, the same for every point (no ramp)
    beats : whole beats analysed per point, >= 1
    transient : time discarded at the start of each point (tau0), >= 0
    max_time : longest run of one point (tau0), > transient
    start : (run file, record time or None for the last) the first point of each
        up branch starts from, instead of rest; its Nf must be that of ``params``
    track : sperm.analyze's tracked point (None: its default)
    workers, scheduler, retries, flush_every, tau0, command : as for sperm.sweep

    Returns
    -------
    xarray.Dataset over (branch, mu_a), and Sp first if several Sp, with the
    metrics of LOOP_METRICS, ``status``, ``error``, ``action``, ``file``,
    ``t_start``, ``t_reached`` (also written to ``out/loop.nc``). The down branch's
    top point is the up branch's (the same run file).
    """

    from sperm import __version__

    sp_values, mu_values = _values("Sp", Sp), _values("mu_a", mu_a)
    if len(mu_values) < 2:
        raise ParameterError(f"mu_a: a loop needs at least 2 values, got {mu_values}")
    fixed = dict(params or {})
    clash = sorted(({"Sp", "mu_a"} & set(fixed))
                   | {k for k in RAMP_FIELDS if fixed.get(k) not in (None, 0.0)})
    if clash:
        raise ParameterError(f"params must not contain {clash}: the loop sets mu_a itself, "
                             f"point by point")
    base = Params.from_dict({"Sp": sp_values[0], "mu_a": mu_values[0], **fixed})
    checks.integer("beats", beats, 1, error=ParameterError)
    tau0 = checks.positive("tau0", tau0, error=ParameterError)
    checks.number("transient", transient, 0.0, error=ParameterError)
    if not (isinstance(max_time, int | float) and math.isfinite(max_time)
            and max_time > transient):
        raise ParameterError(f"max_time = {max_time!r} must be a finite time > transient = "
                             f"{transient:g} (tau0)")
    _check_cluster(workers, retries)
    first = None
    if start is not None:
        origin = state_at(start[0], start[1])  # errors here, before any run
        if origin.params.Nf != base.Nf:
            raise ParameterError(f"start {origin.path} has Nf = {origin.params.Nf}, the loop "
                                 f"Nf = {base.Nf}: a continued run keeps the origin's grid")
        first = {"path": str(origin.path.resolve()), "time": origin.time}
    directory = Path(out)
    directory.mkdir(parents=True, exist_ok=True)
    options = dict(beats=beats, transient=float(transient), max_time=float(max_time),
                   track=track, flush_every=flush_every, tau0=tau0)

    with dask_client(workers, scheduler) as client:
        futures = {}
        for s in sp_values:
            fields = {**fixed, "Sp": s}
            previous: Any = first
            walk = [("up", m) for m in mu_values] + [("down", m) for m in mu_values[-2::-1]]
            for branch, m in walk:
                name = point_file_name(s, branch, m)
                path = str((directory / name).resolve())
                previous = client.submit(loop_point, {**fields, "mu_a": m}, path, previous,
                                         **options, retries=retries, pure=False,
                                         key=f"sperm-loop-{name}-{os.getpid()}")
                futures[previous] = (s, branch, m)
        results = gather(futures, lambda point, error: {
            **dict.fromkeys((*LOOP_METRICS, "t_start", "t_reached"), math.nan),
            "status": "failed", "error": error, "action": "", "file": point_file_name(*point)},
            desc="hysteresis", unit="point", progress=progress)
    for s in sp_values:  # the down branch starts at the top point: the same run
        results[(s, "down", mu_values[-1])] = results[(s, "up", mu_values[-1])]

    attrs = {
        "title": "sperm hysteresis loop: beat metrics (sperm.analyze) walking mu_a up, then "
                 "down, each point continued from the final state of the one before",
        "history": history_line("loop written"),
        "beats": beats, "transient": float(transient), "max_time": float(max_time),
        "tau0": tau0,
        "start": "rest" if first is None else f"{first['path']}:{first['time']:.17g}",
        "sperm_version": __version__,
        "date_created": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "Conventions": CONVENTIONS,
    }
    if track is not None:
        attrs["track"] = track
    if command is not None:
        attrs["command"] = command
    for key, value in base.to_dict().items():
        if key not in ("Sp", "mu_a", *RAMP_FIELDS):
            attrs[key] = value
    ds = _loop_dataset(sp_values, mu_values, results, attrs)
    write_atomic(ds, directory / LOOP_NAME)
    return ds
