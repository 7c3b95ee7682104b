"""Runs that survive, and (Sp, mu_a) sweeps of them on dask.distributed (docs/model.md §12).

``run_to(params, path, t_end)`` brings the run file ``path`` to ``t_end``
whatever state it is in: absent (a fresh run), holding part of the run (resumed
from its checkpoint, exactly), complete (left alone). ``resume_run(path, t_end)``
continues a run file with the parameters stored in it. ``sweep(Sp, mu_a, ...)``
runs every (Sp, mu_a) combination as its own run file in a directory, on a
dask cluster, and writes the beat metrics of sperm.analysis over (Sp, mu_a) to
``summary.nc``; it is restartable (complete runs are skipped, interrupted ones
resumed) and a run that fails is recorded, not fatal.
"""

from __future__ import annotations

import contextlib
import datetime
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from flowviz.runfile import checks
from flowviz.runfile.contract import CONVENTIONS, RunFileError, quantity
from sperm.analysis.metrics import DEFAULT_TAU0
from sperm.io import history_line, open_run, param_changes, read_checkpoint, run_progress
from sperm.params import ParameterError, Params

__all__ = [
    "SUMMARY_NAME",
    "SWEEP_ATTRS",
    "dask_client",
    "is_complete",
    "resume_run",
    "run_file_name",
    "run_point",
    "run_to",
    "sweep",
    "write_atomic",
]

#: name of the sweep's summary file in its directory
SUMMARY_NAME = "summary.nc"
#: errors of a run itself (bad parameters, blow-up, unreadable result): recorded in the
#: summary. Anything else (a dead worker, a full disk) goes to dask, which retries.
RUN_ERRORS = (ValueError, ArithmeticError, RuntimeError)


def is_complete(params: Params, t_last: float | None, t_end: float) -> bool:
    """True if no further record would be saved before ``t_end`` (docs/model.md §12.3).

    Records are saved every params.save_every * params.dt of time; a run whose
    last record is at ``t_last`` is complete when the next one would lie past
    t_end.
    """
    if t_last is None:
        return False
    interval = params.dt * params.save_every
    return t_last + interval * (1.0 - 1e-6) > t_end


def _check_t_end(t_end: float) -> float:
    return checks.positive("t_end", t_end)


def run_to(params: Params, path: str | os.PathLike, t_end: float, *,
           flush_every: int | None = None, progress: bool = False, stop=None,
           initial=None) -> str:
    """Bring the run file ``path`` of ``params`` to ``t_end``; returns what was done.

    ``stop`` is passed to Simulation.run (checked after every step); ``initial``
    (Simulation's: a dict or a sperm.io.RunState) is the start of a fresh run.

    "ran": no usable file (absent, or killed before its first flush): a fresh
    run. "resumed": continued from the checkpoint of its last record.
    "complete": nothing to do. A file of other parameters raises ValueError.
    """
    from sperm.simulation import Simulation

    path = Path(path)
    t_end = _check_t_end(t_end)
    kw: dict[str, Any] = {"progress": progress}
    if flush_every is not None:
        kw["flush_every"] = flush_every
    try:
        stored, checkpoint = read_checkpoint(path)
    except FileNotFoundError:
        stored = checkpoint = None
    except RunFileError as err:
        if "no checkpoint" not in str(err):
            raise
        stored = checkpoint = None  # created, but killed before its first flush
    if stored is None:
        Simulation(params, output=path, overwrite=path.exists(), initial=initial, **kw) \
            .run(t_end, stop).close()
        return "ran"
    if stored != params:
        raise ValueError(f"{path} is a run with other parameters "
                         f"({', '.join(param_changes(stored, params))} differ); "
                         f"remove it or write elsewhere")
    if is_complete(params, run_progress(path)[1], t_end):
        return "complete"
    Simulation.from_checkpoint(params, checkpoint, output=path, resume=True, **kw) \
        .run(t_end, stop).close()
    return "resumed"


def resume_run(path: str | os.PathLike, t_end: float, *, flush_every: int | None = None,
               progress: bool = True) -> str:
    """Continue the run file ``path`` to ``t_end`` with the parameters stored in it."""
    params, _ = read_checkpoint(path)
    return run_to(params, path, t_end, flush_every=flush_every, progress=progress)


def run_file_name(Sp: float, mu_a: float) -> str:
    """File name of one sweep point, e.g. ``Sp4_mu_a5820.nc``."""
    return f"Sp{Sp:.12g}_mu_a{mu_a:.12g}.nc"


def run_point(fields: Mapping[str, Any], path: str, t_end: float,
              flush_every: int | None = None, tau0: float = DEFAULT_TAU0) -> dict[str, Any]:
    """One sweep point, as a dask task: run (or resume) it, then analyse it (the
    frequencies in Hz at ``tau0``, seconds).

    Returns {"status": "ok" | "failed", "error": message or "", "action": what
    run_to did, "t_reached": time of the last record, **sperm.analyze metrics}.
    Errors of the run itself (RUN_ERRORS) are returned, not raised.
    """
    from sperm.analysis import analyze

    out: dict[str, Any] = {"status": "ok", "error": "", "action": "", "t_reached": math.nan}
    try:
        params = Params.from_dict(dict(fields))
        out["action"] = run_to(params, path, t_end, flush_every=flush_every)
    except RUN_ERRORS as err:
        out.update(status="failed", error=f"{type(err).__name__}: {err}")
    if Path(path).exists():
        try:
            with open_run(path) as ds:
                out["t_reached"] = float(ds.time.values[-1]) if ds.sizes["time"] else math.nan
                if out["status"] == "ok":
                    out.update(analyze(ds, tau0=tau0))
        except RUN_ERRORS as err:
            if out["status"] == "ok":
                out.update(status="failed", error=f"{type(err).__name__}: {err}")
    return out


def _check_cluster(workers: int, retries: int) -> None:
    checks.integer("workers", workers, 1, error=ParameterError)
    checks.integer("retries", retries, 0, error=ParameterError)


@contextlib.contextmanager
def dask_client(workers: int = 2, scheduler: str | None = None):
    """A dask.distributed Client: on a LocalCluster of ``workers`` processes with one
    thread each, or on the running scheduler at ``scheduler``; closed on exit."""
    from dask.distributed import Client, LocalCluster

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
    client = Client(cluster if cluster is not None else scheduler)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def gather(futures: Mapping, failed, *, desc: str, unit: str, progress: bool) -> dict:
    """The results of dask ``futures`` (future -> point) as they complete, with a progress bar.

    A task that raised (after its retries) gives ``failed(point, "Type: message")``
    instead of its result: recorded, not fatal.
    """
    from dask.distributed import as_completed
    from tqdm.auto import tqdm

    results = {}
    with tqdm(total=len(futures), desc=desc, unit=unit, disable=not progress) as bar:
        for fut in as_completed(futures):
            point = futures[fut]
            if fut.status == "error":
                err = fut.exception()
                results[point] = failed(point, f"{type(err).__name__}: {err}")
            else:
                results[point] = fut.result()
            bar.update(1)
    return results


def write_atomic(ds, path: Path) -> None:
    """Write the Dataset ``ds`` to ``path`` through a temporary file and os.replace.

    As CF wants coordinates (CF 1.10 sections 1.3, 2.5.1): numeric ones without a fill
    value, string labels (a coordinate of CF is numeric) as character arrays, which
    xarray reads back as strings.
    """
    encoding = {name: ({"dtype": "S1", "char_dim_name": f"{name}_strlen"}
                       if coord.dtype.kind in "OU" else {"_FillValue": None})
                for name, coord in ds.coords.items() if coord.ndim == 1}
    tmp = path.with_name(f".{path.name}.tmp")
    ds.to_netcdf(tmp, engine="netcdf4", encoding=encoding)
    os.replace(tmp, path)


#: the netCDF attributes of the summary's variables other than sperm.analyze's metrics
#: (sperm.analysis.METRIC_ATTRS)
SWEEP_ATTRS = {
    "Sp": quantity("sperm number Sp"),
    "mu_a": quantity("activity mu_a"),
    "status": {"long_name": "ok: run to t_end and analysed; failed: see error"},
    "error": {"long_name": "the error of a failed run"},
    "action": {"long_name": "what the sweep did with the run file (sperm.sweeps.run_to)"},
    "t_reached": quantity("time of the run's last record", "tau0"),
}


def _values(name: str, values: Iterable[float] | float) -> list[float]:
    if checks.is_number(values):
        values = [values]
    out = sorted(float(v) for v in values)
    if not out:
        raise ParameterError(f"{name}: give at least one value")
    if len(set(out)) != len(out):
        raise ParameterError(f"{name}: values repeat in {out}")
    return out


def _summary(sp: list[float], mu_a: list[float], results: dict[tuple[float, float], dict],
             attrs: dict[str, Any]):
    """xarray Dataset over (Sp, mu_a) of the per-run results (NaN / "" where absent)."""
    import xarray as xr

    from sperm.analysis.metrics import METRIC_ATTRS

    keys: dict[str, Any] = {}
    for res in results.values():
        for key, value in res.items():
            keys.setdefault(key, value)
    shape = (len(sp), len(mu_a))
    data = {}
    for key, example in keys.items():
        if isinstance(example, str):
            arr = np.full(shape, "", dtype=object)
        elif isinstance(example, bool | np.bool_):
            arr = np.zeros(shape, dtype=bool)
        else:
            arr = np.full(shape, np.nan)
        for i, s in enumerate(sp):
            for j, m in enumerate(mu_a):
                res = results.get((s, m), {})
                if key in res:
                    arr[i, j] = res[key]
        if arr.dtype == object:
            arr = arr.astype(str)
        data[key] = (("Sp", "mu_a"), arr)
    ds = xr.Dataset(data, coords={"Sp": ("Sp", sp), "mu_a": ("mu_a", mu_a)}, attrs=attrs)
    for name, var in ds.variables.items():
        var.attrs.update({**METRIC_ATTRS, **SWEEP_ATTRS}.get(name, {}))
    for name in [name for name in ds.data_vars if name.endswith("_hz")]:
        ds[name].attrs.update(units="Hz", tau0=float(attrs["tau0"]))
    return ds


def sweep(Sp: Iterable[float] | float, mu_a: Iterable[float] | float, *, t_end: float,
          out: str | os.PathLike, params: Mapping[str, Any] | None = None, workers: int = 2,
          scheduler: str | None = None, retries: int = 2, flush_every: int | None = None,
          progress: bool = True, tau0: float = DEFAULT_TAU0, command: str | None = None):
    """Run every (Sp, mu_a) combination to ``t_end`` on dask; returns the summary Dataset.

    Parameters
    ----------
    Sp, mu_a : float or iterable of floats
        The values of the sperm number and of the activity.
    t_end : float
        The end time of each run (units of tau0).
    out : str or path-like
        The directory of the run files (``run_file_name``) and of ``summary.nc``.
    params : mapping, optional
        The other fields of sperm.Params, the same for every run.
    workers : int, optional
        Worker processes of the LocalCluster started when no ``scheduler`` is given
        (one thread each).
    scheduler : str or None, optional
        The address of a running dask scheduler, e.g. ``tcp://host:8786``.
    retries : int, optional
        Extra attempts of a task that raises (a dead worker is replaced and its task
        resubmitted by dask itself; the run resumes from its file).
    flush_every : int or None, optional
        Records between flushes of each run file (Simulation's default).
    progress : bool, optional
        A progress bar over the runs.
    tau0 : float, optional
        Motor correlation time in seconds, > 0, of the frequencies in Hz (sperm.analyze):
        the ``tau0`` attribute of every ``*_hz`` variable and of the summary.
    command : str or None, optional
        The command that remakes the summary (sperm.cli.run.command_line), stored as
        its ``command`` attribute.

    Returns
    -------
    xarray.Dataset
        The summary (also written to ``out/summary.nc``): over (Sp, mu_a), of sizes
        (len(Sp), len(mu_a)), every metric of sperm.analyze plus ``status`` ("ok" or
        "failed"), ``error`` (the message of a failed run), ``action`` and
        ``t_reached``; e.g. ``ds.frequency.plot()``.
    """

    from sperm import __version__

    sp_values, mu_values = _values("Sp", Sp), _values("mu_a", mu_a)
    t_end = _check_t_end(t_end)
    tau0 = checks.positive("tau0", tau0, error=ParameterError)
    fixed = dict(params or {})
    clash = sorted({"Sp", "mu_a"} & set(fixed))
    if clash:
        raise ParameterError(f"params must not contain the swept {clash}")
    Params.from_dict({"Sp": 1.0, "mu_a": 1.0, **fixed})  # unknown names fail here, early
    _check_cluster(workers, retries)
    directory = Path(out)
    directory.mkdir(parents=True, exist_ok=True)

    points = [(s, m) for s in sp_values for m in mu_values]
    with dask_client(workers, scheduler) as client:
        futures = {}
        for s, m in points:
            path = str((directory / run_file_name(s, m)).resolve())
            fut = client.submit(run_point, {**fixed, "Sp": s, "mu_a": m}, path, t_end,
                                flush_every, tau0, retries=retries, pure=False,
                                key=f"sperm-run-{run_file_name(s, m)}-{os.getpid()}")
            futures[fut] = (s, m)
        results = gather(futures, lambda point, error: {
            "status": "failed", "error": error, "action": "", "t_reached": math.nan},
            desc="sweep", unit="run", progress=progress)

    attrs = {
        "title": "sperm (Sp, mu_a) sweep: beat metrics of each run (sperm.analyze)",
        "history": history_line("summary written"),
        "t_end": t_end,
        "tau0": tau0,
        "sperm_version": __version__,
        "date_created": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "Conventions": CONVENTIONS,
    }
    if command is not None:
        attrs["command"] = command
    for key, value in Params.from_dict({"Sp": 1.0, "mu_a": 1.0, **fixed}).to_dict().items():
        if key not in ("Sp", "mu_a"):
            attrs[key] = value
    ds = _summary(sp_values, mu_values, results, attrs)
    write_atomic(ds, directory / SUMMARY_NAME)
    return ds
