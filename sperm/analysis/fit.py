"""From a measured beat to (Sp, mu_a): the first guess on a stored map (docs/fit.md).

A cell's beat frequency (Hz), head amplitude (L) and speed (L/s), any two or all
three, with their uncertainties, are the data; the sperm number Sp and the
activity mu_a are the unknowns; the other parameters are those of the map. The
map is a sweep summary (sperm.sweeps.sweep) over (Sp, mu_a): its beating cells,
interpolated bilinearly in (Sp, ln mu_a), give the observables m_k(Sp, mu_a) in the
model's units (1/tau0, L, L/tau0). The fit minimises

    chi^2 = sum_k ((m_k - y_k) / sigma_k)^2,   sigma_k^2 = s_k^2 + e_k^2,

with y_k the measured value in the model's units (tau0 converts Hz and L/s),
s_k its uncertainty and e_k the map's interpolation error (:meth:`BeatMap.error`).
The standard errors are those of the linearised problem, cov = (J_w^T J_w)^-1
with J_w = J / sigma the Jacobian of the weighted residuals: scaled by the given
uncertainties, not by the residual variance (zero or one degree of freedom).
A beat whose best misfit exceeds the 3-sigma point of chi^2 is "not reachable":
the answer is then the nearest beat the map makes, not a fit.

This module does not run the model; sperm.refine refines the guess with runs.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np

from flowviz.runfile import checks
from sperm.analysis.metrics import DEFAULT_TAU0
from sperm.params import ParameterError

__all__ = ["DEFAULT_RELATIVE_ERROR", "OBSERVABLES", "PACKAGED_MAP", "REACH_PROBABILITY",
           "Beat", "BeatMap", "FitResult", "fit_map", "load_map", "reduce_map",
           "standard_errors"]

#: the observables, in the order of every array of this module
OBSERVABLES = ("frequency", "amplitude", "speed")
#: their units as measured (amplitude in L; Hz and L/s need tau0)
UNITS = {"frequency": "Hz", "amplitude": "L", "speed": "L/s"}
#: the uncertainty of a measured value given without one, as a fraction of it
DEFAULT_RELATIVE_ERROR = 0.05
#: a misfit beyond this quantile of chi^2 (max(n - 2, 1) degrees of freedom) is not a fit
REACH_PROBABILITY = 0.997
#: the map shipped with the package (the rest sweep of the gallery, reduced by reduce_map)
PACKAGED_MAP = "sweep_rest.nc"
#: what reduce_map keeps of a sweep summary
MAP_VARIABLES = ("oscillating", "status", *OBSERVABLES)
#: ratio of the leave-one-out error (spacing 2h) to the largest error of linear
#: interpolation inside a cell of spacing h: (2h)^2 / h^2
_LOO_RATIO = 4.0


@dataclass(frozen=True)
class Beat:
    """A measured beat: frequency (Hz), head amplitude (L), speed (L/s), tau0 (s).

    Each observable is optional (at least two: the unknowns are two); its
    uncertainty ``*_err`` (same units) defaults to DEFAULT_RELATIVE_ERROR of it.
    """

    frequency: float | None = None
    amplitude: float | None = None
    speed: float | None = None
    tau0: float = DEFAULT_TAU0
    frequency_err: float | None = None
    amplitude_err: float | None = None
    speed_err: float | None = None

    def __post_init__(self):
        checks.positive("tau0", self.tau0, error=ParameterError)
        given = self.names
        if len(given) < 2:
            raise ParameterError(
                f"give at least two of frequency, amplitude, speed (got {list(given) or 'none'}):"
                " the unknowns are two, Sp and mu_a, and one observable fits a whole curve")
        for name in given:
            value = getattr(self, name)
            if name == "speed":
                checks.number(name, value, 0.0, error=ParameterError)
            else:
                checks.positive(name, value, error=ParameterError)
            err = getattr(self, f"{name}_err")
            if err is not None:
                checks.positive(f"{name}_err", err, error=ParameterError)
            elif value == 0.0:
                raise ParameterError(f"{name} = 0 has no default uncertainty; give {name}_err")

    @property
    def names(self) -> tuple[str, ...]:
        """The observables given, in OBSERVABLES order."""
        return tuple(n for n in OBSERVABLES if getattr(self, n) is not None)

    def _scale(self, name: str) -> float:
        return 1.0 if name == "amplitude" else self.tau0  # Hz * tau0 = 1/tau0, L/s * tau0

    @property
    def measured(self) -> np.ndarray:
        """The given values, in their units (UNITS)."""
        return np.array([getattr(self, n) for n in self.names], dtype=float)

    @property
    def sigma(self) -> np.ndarray:
        """Their uncertainties, in their units."""
        out = []
        for n in self.names:
            err = getattr(self, f"{n}_err")
            out.append(DEFAULT_RELATIVE_ERROR * getattr(self, n) if err is None else err)
        return np.array(out, dtype=float)

    def to_model(self, values) -> np.ndarray:
        """Values in the measured units -> the model's (1/tau0, L, L/tau0)."""
        return np.asarray(values, dtype=float) * [self._scale(n) for n in self.names]

    def from_model(self, values) -> np.ndarray:
        """Values in the model's units -> the measured ones."""
        return np.asarray(values, dtype=float) / [self._scale(n) for n in self.names]


@dataclass(frozen=True)
class BeatMap:
    """The observables of a sweep over (Sp, mu_a), NaN where the run does not beat.

    ``values[name]`` is an array (len(Sp), len(mu_a)) in the model's units;
    ``attrs`` the summary's attributes (the fixed parameters, t_end); ``source``
    where it was read.
    """

    Sp: np.ndarray
    mu_a: np.ndarray
    values: dict
    attrs: dict = field(default_factory=dict)
    source: str = ""

    @classmethod
    def from_dataset(cls, ds, source: str = "") -> BeatMap:
        """The map of a sweep summary (sperm.sweeps.sweep) or of its reduce_map."""
        missing = [n for n in ("Sp", "mu_a", "oscillating", *OBSERVABLES) if n not in ds.variables]
        if missing:
            raise ParameterError(f"map {source or '(dataset)'}: not a sweep summary, "
                                 f"it lacks {missing}")
        beating = np.asarray(ds.oscillating.values, dtype=bool)
        if "status" in ds:
            beating &= np.asarray(ds.status.values).astype(str) == "ok"
        values = {}
        for n in OBSERVABLES:
            v = np.asarray(ds[n].transpose("Sp", "mu_a").values, dtype=float)
            values[n] = np.where(beating & np.isfinite(v), v, np.nan)
        Sp, mu_a = (np.asarray(ds[d].values, dtype=float) for d in ("Sp", "mu_a"))
        if Sp.size < 2 or mu_a.size < 2 or np.any(mu_a <= 0):
            raise ParameterError(f"map {source}: needs at least 2 Sp and 2 mu_a > 0, got "
                                 f"{Sp.size} x {mu_a.size}")
        if not np.any(np.isfinite(values["frequency"])):
            raise ParameterError(f"map {source}: no run of it beats")
        return cls(Sp, mu_a, values, dict(ds.attrs), source)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of (Sp, ln mu_a) over the map."""
        lo = np.array([self.Sp[0], math.log(self.mu_a[0])])
        hi = np.array([self.Sp[-1], math.log(self.mu_a[-1])])
        return lo, hi

    def __call__(self, names, Sp, mu_a) -> np.ndarray:
        """The observables ``names`` at (Sp, mu_a), shape broadcast(Sp, mu_a) + (len(names),).

        Bilinear in (Sp, ln mu_a) on the cells whose four corners beat (and on the
        edges and nodes of such cells: a non-beating corner of zero weight is not
        read, unlike scipy's RegularGridInterpolator); NaN elsewhere and outside.
        """
        V = np.stack([self.values[n] for n in names], axis=-1)
        x, y = np.broadcast_arrays(np.asarray(Sp, float), np.log(np.asarray(mu_a, float)))
        return _bilinear(self.Sp, np.log(self.mu_a), V, x, y)

    def error(self, names) -> np.ndarray:
        """The map's interpolation error e_k of each observable (model units).

        Leave-one-out: each node with beating neighbours on both sides along Sp
        (ln mu_a) is compared with the linear interpolation between them; the
        error of that (spacing 2h) is _LOO_RATIO times the largest one inside a
        cell of spacing h, so e_k = RMS over nodes of the two directions' errors
        added in quadrature, divided by _LOO_RATIO. Zero if no node has such
        neighbours.
        """
        out = []
        xs = (self.Sp, np.log(self.mu_a))
        for n in names:
            v = self.values[n]
            sq = np.zeros_like(v)
            seen = np.zeros(v.shape, dtype=bool)
            for axis, x in enumerate(xs):
                a = np.moveaxis(v, axis, 0)
                t = ((x[1:-1] - x[:-2]) / (x[2:] - x[:-2]))[:, None]
                e = a[1:-1] - ((1 - t) * a[:-2] + t * a[2:])
                e = np.moveaxis(np.pad(e, ((1, 1), (0, 0)), constant_values=np.nan), 0, axis)
                ok = np.isfinite(e)
                sq[ok] += e[ok] ** 2
                seen |= ok
            out.append(math.sqrt(sq[seen].mean()) / _LOO_RATIO if seen.any() else 0.0)
        return np.array(out)

    def drop(self, Sp: float) -> BeatMap:
        """The map without its row at ``Sp`` (for the leave-one-out checks)."""
        keep = ~np.isclose(self.Sp, Sp)
        return replace(self, Sp=self.Sp[keep],
                       values={n: v[keep] for n, v in self.values.items()},
                       source=f"{self.source} without Sp = {Sp:g}")


def _bilinear(X, Y, V, x, y):
    """Bilinear interpolation of V (nx, ny, k) at (x, y), zero-weight corners unread."""
    shape = x.shape
    x, y = x.ravel(), y.ravel()
    i = np.clip(np.searchsorted(X, x, side="right") - 1, 0, X.size - 2)
    j = np.clip(np.searchsorted(Y, y, side="right") - 1, 0, Y.size - 2)
    t = (x - X[i]) / (X[i + 1] - X[i])
    u = (y - Y[j]) / (Y[j + 1] - Y[j])
    out = np.zeros((x.size, V.shape[-1]))
    for di, wi in ((0, 1 - t), (1, t)):
        for dj, wj in ((0, 1 - u), (1, u)):
            w = (wi * wj)[:, None]
            out += np.where(w > 0, w * V[i + di, j + dj], 0.0)
    tol = 1e-12
    inside = ((x >= X[0] - tol) & (x <= X[-1] + tol) & (y >= Y[0] - tol) & (y <= Y[-1] + tol))
    out[~inside] = np.nan
    return out.reshape(*shape, V.shape[-1])


def load_map(path: str | os.PathLike | None = None) -> BeatMap:
    """The map at ``path`` (a sweep summary.nc), or the packaged one (PACKAGED_MAP)."""
    import xarray as xr

    if path is None:
        ref = resources.files("sperm") / "data" / PACKAGED_MAP
        with resources.as_file(ref) as p:
            if not Path(p).is_file():
                raise FileNotFoundError(f"map: the packaged {PACKAGED_MAP} is not installed; "
                                        "give one (a sweep's summary.nc)")
            with xr.open_dataset(p) as ds:
                return BeatMap.from_dataset(ds.load(), f"sperm/data/{PACKAGED_MAP}")
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"map: no such file {str(path)!r} (give a sweep's summary.nc)")
    with xr.open_dataset(path) as ds:
        return BeatMap.from_dataset(ds.load(), str(path))


def reduce_map(summary: str | os.PathLike, out: str | os.PathLike) -> None:
    """Write the part of the sweep ``summary`` a fit reads (MAP_VARIABLES, the attributes)
    to ``out``; this is how sperm/data/sweep_rest.nc is made from the gallery's map."""
    import xarray as xr

    with xr.open_dataset(summary) as ds:
        small = ds[[n for n in MAP_VARIABLES if n in ds]].load()
    small.attrs["source"] = f"reduced from {Path(summary).name} by sperm.analysis.fit.reduce_map"
    small.to_netcdf(out, engine="netcdf4")


def standard_errors(J: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(standard errors, covariance) of the parameters from the Jacobian J (n x 2) of the
    observables and their uncertainties sigma: cov = (J_w^T J_w)^-1, J_w = J / sigma.
    Infinite where the observables do not determine the parameters (singular J_w)."""
    Jw = J / sigma[:, None]
    M = Jw.T @ Jw
    if not np.all(np.isfinite(M)) or np.linalg.cond(M) > 1e12:
        return np.full(2, np.inf), np.full((2, 2), np.inf)
    cov = np.linalg.inv(M)
    return np.sqrt(np.diag(cov)), cov


@dataclass(frozen=True)
class FitResult:
    """The (Sp, mu_a) of a beat, in the measured units of :class:`Beat`.

    ``reachable`` False: (Sp, mu_a) and ``predicted`` are the nearest beat the
    map (or the runs) make, ``chi2`` its misfit, and the errors are not a fit's.
    """

    Sp: float
    mu_a: float
    Sp_err: float
    mu_a_err: float
    correlation: float
    names: tuple
    measured: np.ndarray
    sigma: np.ndarray
    predicted: np.ndarray
    chi2: float
    threshold: float
    reachable: bool
    at_edge: bool
    stage: str
    source: str
    tau0: float
    map_error: np.ndarray
    alternatives: tuple = ()
    runs: tuple = ()

    @property
    def residuals(self) -> np.ndarray:
        """(predicted - measured) / sigma of each observable."""
        return (self.predicted - self.measured) / self.sigma

    @property
    def dof(self) -> int:
        return len(self.names) - 2

    @property
    def verdict(self) -> str:
        if not self.reachable:
            return "not reachable"
        return "fit, at the edge of the map" if self.at_edge else "fit"

    def to_dict(self) -> dict:
        """A JSON-able dict (inf/NaN -> None)."""
        def num(v):
            v = float(v)
            return v if math.isfinite(v) else None
        return {
            "verdict": self.verdict, "reachable": self.reachable, "stage": self.stage,
            "Sp": num(self.Sp), "Sp_err": num(self.Sp_err),
            "mu_a": num(self.mu_a), "mu_a_err": num(self.mu_a_err),
            "correlation": num(self.correlation),
            "observables": {n: {"units": UNITS[n], "measured": num(m), "sigma": num(s),
                                "predicted": num(p), "residual": num(r),
                                "map_error": num(e)}
                            for n, m, s, p, r, e in zip(self.names, self.measured, self.sigma,
                                                        self.predicted, self.residuals,
                                                        self.map_error, strict=True)},
            "chi2": num(self.chi2), "dof": self.dof, "threshold": num(self.threshold),
            "map": self.source, "tau0": self.tau0,
            "alternatives": [{"Sp": num(s), "mu_a": num(m), "chi2": num(c)}
                             for s, m, c in self.alternatives],
            "runs": list(self.runs),
        }

    def table(self) -> str:
        """A readable table of the fit."""
        head = {"map": "first guess on the map", "refine": "refined with runs"}[self.stage]
        lines = [f"{self.verdict} ({head}); map {self.source}, tau0 = {self.tau0:g} s"]
        if self.reachable:
            lines += [f"  Sp   = {self.Sp:.4g} +- {self.Sp_err:.2g}",
                      f"  mu_a = {self.mu_a:.5g} +- {self.mu_a_err:.2g}"
                      f"   (correlation {self.correlation:+.2f})"]
        else:
            lines += [f"  the nearest beat {'on the map' if self.stage == 'map' else 'of the runs'}"
                      f": Sp = {self.Sp:.4g}, mu_a = {self.mu_a:.5g}, chi2 = "
                      f"{self.chi2:.3g} > {self.threshold:.3g}"]
        lines.append(f"  {'observable':<10} {'units':>5} {'measured':>10} {'sigma':>9} "
                     f"{'predicted':>10} {'residual':>8}")
        for n, m, s, p, r in zip(self.names, self.measured, self.sigma, self.predicted,
                                 self.residuals, strict=True):
            lines.append(f"  {n:<10} {UNITS[n]:>5} {m:10.4g} {s:9.2g} {p:10.4g} {r:+8.2f}")
        lines.append(f"  chi2 = {self.chi2:.3g} with {self.dof} degree(s) of freedom; "
                     f"reachable below {self.threshold:.3g}")
        if self.stage == "map":
            lines.append("  sigma includes the map's interpolation error ("
                         + ", ".join(f"{n} {e:.2g} {UNITS[n]}" for n, e in
                                     zip(self.names, self.map_error, strict=True)) + ")")
        for s, m, c in self.alternatives:
            lines.append(f"  also consistent: Sp = {s:.4g}, mu_a = {m:.5g} (chi2 = {c:.3g})")
        return "\n".join(lines)


def reach_threshold(n: int) -> float:
    """The largest chi^2 of a fit of n observables (REACH_PROBABILITY, max(n - 2, 1) dof)."""
    from scipy.stats import chi2

    return float(chi2.ppf(REACH_PROBABILITY, max(n - 2, 1)))


def _jacobian(f, x, h, lo, hi) -> np.ndarray:
    """Central (one-sided at a bound or a NaN) differences of f at x, columns per x_i."""
    f0 = f(x)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h[i]
        fp = f(x + e) if x[i] + h[i] <= hi[i] else np.full_like(f0, np.nan)
        fm = f(x - e) if x[i] - h[i] >= lo[i] else np.full_like(f0, np.nan)
        if np.all(np.isfinite(fp)) and np.all(np.isfinite(fm)):
            cols.append((fp - fm) / (2 * h[i]))
        elif np.all(np.isfinite(fp)):
            cols.append((fp - f0) / h[i])
        else:
            cols.append((f0 - fm) / h[i])
    return np.stack(cols, axis=1)


def fit_map(beat: Beat, beat_map: BeatMap | None = None, *, grid: int = 161) -> FitResult:
    """The first guess of (Sp, mu_a) for ``beat`` on ``beat_map`` (default: load_map()).

    The misfit chi^2 (module docstring) on a grid x grid lattice of (Sp, ln mu_a)
    over the map, each local minimum polished by Nelder-Mead (chi^2 = inf off the
    beating cells); the best is the fit, the others under the threshold are
    ``alternatives``. Standard errors from the interpolant's Jacobian there.
    """
    from scipy.ndimage import minimum_filter
    from scipy.optimize import minimize

    checks.integer("grid", grid, 11, error=ParameterError)
    bm = load_map() if beat_map is None else beat_map
    names = beat.names
    y = beat.to_model(beat.measured)
    e = bm.error(names)
    sigma = np.sqrt(beat.to_model(beat.sigma) ** 2 + e ** 2)
    lo, hi = bm.bounds

    def model(x):
        return bm(names, x[0], math.exp(x[1]))

    def chi2(x):
        r = (model(x) - y) / sigma
        return float(r @ r) if np.all(np.isfinite(r)) else math.inf

    u = np.linspace(lo[0], hi[0], grid)
    v = np.linspace(lo[1], hi[1], grid)
    U, V = np.meshgrid(u, v, indexing="ij")
    m = bm(names, U, np.exp(V))
    c = np.sum(((m - y) / sigma) ** 2, axis=-1)
    c = np.where(np.isfinite(c), c, np.inf)
    minima = np.argwhere((c == minimum_filter(c, size=5, mode="nearest")) & np.isfinite(c))
    scale = (hi - lo) / (grid - 1)
    found = []
    for i, j in minima[np.argsort(c[tuple(minima.T)])][:20]:
        x0 = np.array([u[i], v[j]])
        res = minimize(lambda z, x0=x0: chi2(x0 + z * scale), np.zeros(2), method="Nelder-Mead",
                       options={"xatol": 1e-4, "fatol": 1e-10})
        x = np.clip(x0 + res.x * scale, lo, hi) if res.fun <= c[i, j] else x0
        if all(np.max(np.abs((x - f) / scale)) > 2 for f, _ in found):
            found.append((x, chi2(x)))
    found.sort(key=lambda p: p[1])
    x, best = found[0]
    threshold = reach_threshold(len(names))
    h = 1e-3 * (hi - lo)
    J = _jacobian(model, x, h, lo, hi)
    err, cov = standard_errors(J, sigma)
    return _result(beat, x, err, cov, beat.from_model(model(x)), best, threshold, "map",
                   bm, beat.from_model(e),
                   alternatives=tuple((f[0], math.exp(f[1]), q) for f, q in found[1:]
                                      if q <= threshold))


def _result(beat, x, err, cov, predicted, chi2, threshold, stage, bm, map_error,
            alternatives=(), runs=()) -> FitResult:
    lo, hi = bm.bounds
    at_edge = bool(np.any(np.isclose(x, lo, rtol=0, atol=1e-6 * (hi - lo))
                          | np.isclose(x, hi, rtol=0, atol=1e-6 * (hi - lo))))
    corr = cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1]) if np.all(np.isfinite(cov)) else math.nan
    mu_a = math.exp(x[1])
    return FitResult(
        Sp=float(x[0]), mu_a=mu_a, Sp_err=float(err[0]), mu_a_err=float(mu_a * err[1]),
        correlation=float(corr), names=beat.names, measured=beat.measured,
        sigma=np.sqrt(beat.sigma ** 2 + map_error ** 2), predicted=np.asarray(predicted),
        chi2=float(chi2), threshold=threshold, reachable=bool(chi2 <= threshold),
        at_edge=at_edge, stage=stage, source=bm.source, tau0=beat.tau0,
        map_error=np.asarray(map_error), alternatives=alternatives, runs=tuple(runs))
