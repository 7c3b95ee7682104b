"""The fit of (Sp, mu_a) to a measured beat, refined with runs (docs/fit.md).

``refine(beat, first, beat_map, out=DIR)`` starts from the map's first guess
(sperm.analysis.fit.fit_map) and minimises the same misfit with the observables
of runs instead of the map's interpolation: scipy.optimize.least_squares in
(Sp, ln mu_a), each residual evaluation run together with its two forward
finite-difference neighbours on dask (sperm.sweeps: one run file per point in
``out``, analysed by sperm.analyze; a point already run is read, not re-run).
The runs take the map's parameters and t_end, so the refined beat is the map's
model without its interpolation error: sigma is the measured uncertainty alone,
and the standard errors are (J_w^T J_w)^-1 with the last finite-difference
Jacobian, scaled by the given uncertainties (not by the residual variance).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from sperm.analysis.fit import Beat, BeatMap, FitResult, _result, reach_threshold, standard_errors
from sperm.params import ParameterError, Params
from sperm.sweeps import dask_client, gather, run_file_name, run_point

__all__ = ["DEFAULT_STEP", "RefineError", "map_params", "refine"]

#: forward finite-difference steps in (Sp, ln mu_a)
DEFAULT_STEP = (0.1, 0.025)
#: least_squares' xtol and ftol: it stops when a step changes (Sp, ln mu_a) by less than
#: about XTOL of their norm, or chi^2 by less than FTOL of it
XTOL, FTOL = 1e-3, 1e-3


class RefineError(RuntimeError):
    """A run of the refinement failed or does not beat: the misfit is undefined there."""


def map_params(beat_map: BeatMap) -> tuple[dict, float]:
    """The fixed Params fields of the map's runs (its attributes) and their t_end."""
    fields = set(Params.__dataclass_fields__) - {"Sp", "mu_a"}
    fixed = {}
    for key in fields & set(beat_map.attrs):
        value = beat_map.attrs[key]
        value = value.tolist() if isinstance(value, np.ndarray) else value
        fixed[key] = value.item() if isinstance(value, np.generic) else value
    if "t_end" not in beat_map.attrs:
        raise ParameterError(f"map {beat_map.source}: no t_end attribute; not a sweep summary")
    return fixed, float(beat_map.attrs["t_end"])


def _point(x) -> tuple[float, float]:
    """(Sp, mu_a) of x = (Sp, ln mu_a), to 6 significant digits (the run file's name)."""
    return float(f"{x[0]:.6g}"), float(f"{math.exp(x[1]):.6g}")


def refine(beat: Beat, first: FitResult, beat_map: BeatMap, *, out: str | os.PathLike,
           workers: int = 2, scheduler: str | None = None, step=DEFAULT_STEP,
           max_iterations: int = 8, progress: bool = False) -> FitResult:
    """Refine the first guess ``first`` of ``beat`` with runs of ``beat_map``'s model.

    ``out``: the directory of the run files; ``workers``/``scheduler`` as in
    sperm.sweep; ``step`` the finite-difference steps in (Sp, ln mu_a);
    ``max_iterations`` bounds the least-squares iterations (each 1-3 runs).
    Raises RefineError if a run fails or does not beat.
    """
    from scipy.optimize import least_squares

    from flowviz.runfile import checks

    checks.integer("max_iterations", max_iterations, 1, error=ParameterError)
    h = np.array([checks.positive("step", float(s), error=ParameterError) for s in step])
    fixed, t_end = map_params(beat_map)
    names = beat.names
    y = beat.to_model(beat.measured)
    sigma = beat.to_model(beat.sigma)
    lo, hi = beat_map.bounds
    directory = Path(out)
    directory.mkdir(parents=True, exist_ok=True)
    cache: dict[tuple[float, float], np.ndarray] = {}

    with dask_client(workers, scheduler) as client:
        def evaluate(points):
            todo = sorted({p for p in points if p not in cache})
            if not todo:
                return
            futures = {client.submit(run_point, {**fixed, "Sp": s, "mu_a": m},
                                     str((directory / run_file_name(s, m)).resolve()), t_end,
                                     pure=False, key=f"sperm-fit-{run_file_name(s, m)}-"
                                                     f"{os.getpid()}"): (s, m)
                       for s, m in todo}
            results = gather(futures, lambda p, err: {"status": "failed", "error": err},
                             desc="refine", unit="run", progress=progress)
            for (s, m), res in results.items():
                if res.get("status") != "ok" or not res.get("oscillating"):
                    why = res.get("error") or res.get("reason", "")
                    raise RefineError(f"the run at Sp = {s:g}, mu_a = {m:g} does not beat "
                                      f"({why}); the misfit is undefined there")
                cache[(s, m)] = np.array([res[n] for n in names], dtype=float)

        def stencil(x):
            # forward neighbours, backward where the forward one leaves the map
            sides = [(1.0 if x[i] + h[i] <= hi[i] else -1.0) for i in range(2)]
            return [x] + [x + sides[i] * h[i] * np.eye(2)[i] for i in range(2)], sides

        def residual(x):
            points, _ = stencil(x)
            evaluate([_point(p) for p in points])  # the Jacobian's runs with the residual's
            return (cache[_point(x)] - y) / sigma

        def jacobian(x):
            points, sides = stencil(x)
            evaluate([_point(p) for p in points])
            f0 = cache[_point(x)]
            cols = [(cache[_point(points[i + 1])] - f0) / (sides[i] * h[i]) for i in range(2)]
            return np.stack(cols, axis=1) / sigma[:, None]

        x0 = np.clip([first.Sp, math.log(first.mu_a)], lo, hi)
        fit = least_squares(residual, x0, jac=jacobian, bounds=(lo, hi), x_scale=h,
                            max_nfev=max_iterations, method="trf", xtol=XTOL, ftol=FTOL)
        J = jacobian(fit.x) * sigma[:, None]
    err, cov = standard_errors(J, sigma)
    predicted = beat.from_model(cache[_point(fit.x)])
    chi2 = float(np.sum(((cache[_point(fit.x)] - y) / sigma) ** 2))
    runs = [str(directory / run_file_name(s, m)) for s, m in sorted(cache)]
    return _result(beat, np.asarray(fit.x), err, cov, predicted, chi2,
                   reach_threshold(len(names)), "refine", beat_map, np.zeros(len(names)),
                   runs=runs)
