"""Calibrate the article's unstated choices against its digitised figures (issue 29).

Li et al., Phys. Rev. Fluids 8, 113102 (2023): Figs. 2 (linear thresholds), 6a-c
(amplitude, frequency at tau0 = 40 ms, speed in L/s at tau0 = 40 ms) and 7
(efficiency), digitised in gallery/data/published_fig*.csv. A candidate set is a
dict of sperm.Params fields plus ``k`` (the Sp of the run is k times the published
Sp; the issue's Fig. 2 reading is k = xi_perp^(-1/4) = 1.85 with a sphere of 0.033 L).

Parts (docs/notes/2026-12-24-calibration-li2023.md):

- ``design``: each candidate set of CANDIDATES along mu_a at Sp = 4 (sperm.sweeps,
  one worker), residuals against Figs. 6a-c normalised by the digitised errors;
- ``linear``: each set's Hopf and second thresholds at Sp = 2, 4, 8 against Fig. 2
  (sperm.analysis.stability);
- ``refine``: scipy.optimize.least_squares from the best set of the design in
  (eta, mu, zeta) (or ``--start``/``--fixed``; ``--tau0-fig`` for the 50 ms reading of
  Figs. 6b, 6c), standard errors from the Jacobian;
- ``joint``: the same in (eta, mu, zeta, head) against Figs. 6a-c at Sp = 2, 4, 6 and
  Fig. 2 at Sp = 2, 4;
- ``efficiency``: Fig. 7 against a sweep's efficiency under alternative definitions;
- ``fig4a``: Fig. 4a's two trajectories at the defaults and the li2023 preset;
- ``table``: the rows of docs/validation.md (section 9) from the stored maps.

    nice python benchmarks/calibrate_li2023.py design --data gallery/data --work DIR

The runs go to ``--work`` (one sweep directory per set and Sp; a run already there
with the same parameters is reused).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from sperm import Params
from sperm.sweeps import sweep

ROOT = Path(__file__).resolve().parents[1]
#: the Fig. 6b and 6c units: Hz and L/s at tau0 = 40 ms (the digitisation note)
TAU0_FIG6 = 0.04
MU_DESIGN = (2000.0, 4000.0, 6000.0, 8000.0, 10000.0, 12000.0)
NUMERICS = {"Nf": 61, "Nh": 80}
T_END = 40.0
#: relative reading error of the digitised Fig. 2 curves (dash centres, about 1-2 %)
FIG2_REL_ERR = 0.02
CANDIDATES = {
    "defaults": {},
    "eta0.2": {"eta": 0.2},
    "eta0.2_mu150": {"eta": 0.2, "mu": 150.0},
    "eta0.2_zeta0.3": {"eta": 0.2, "zeta": 0.3},
    "eta0.17": {"eta": 0.17},
    "sphere0.033": {"head_semi_axes": (0.033, 0.033, 0.033)},
    "fig2_reading": {"k": 1.85, "head_semi_axes": (0.033, 0.033, 0.033)},
    "head0.15": {"head_semi_axes": (0.15, 0.075, 0.075)},
    "eta0.2_head0.15": {"eta": 0.2, "head_semi_axes": (0.15, 0.075, 0.075)},
    "eta0.2_mu150_head0.15": {"eta": 0.2, "mu": 150.0, "head_semi_axes": (0.15, 0.075, 0.075)},
    "eta0.17_mu150": {"eta": 0.17, "mu": 150.0},
    "eta0.2_mu200": {"eta": 0.2, "mu": 200.0},
}


def load_maps(data: Path, tau0: float = TAU0_FIG6) -> pd.DataFrame:
    """Figs. 6a, 6b, 6c and 7 on their common samples, in run units (L, tau0), Figs. 6b
    and 6c converted with ``tau0`` (s; the caption's 40 ms by default)."""
    cols = {"6a": ("A", "A"), "6b": ("f_Hz", "f"), "6c": ("v_h", "v"), "7": ("eta_swim", "eff")}
    out = None
    for fig, (src, dst) in cols.items():
        df = pd.read_csv(data / f"published_fig{fig}.csv", comment="#")
        df = df[["Sp", "mu_a", src, "err"]].rename(columns={src: dst, "err": f"err_{dst}"})
        out = df if out is None else out.merge(df, on=["Sp", "mu_a"])
    out["f"] *= tau0  # Hz -> 1/tau0
    out["err_f"] *= tau0
    out["v"] *= tau0  # L/s -> L/tau0
    out["err_v"] *= tau0
    return out


def run_set(name: str, spec: dict, sp: float, mu_a, out: Path, t_end: float = T_END):
    """The summary of a sweep of ``spec`` at the published Sp = ``sp`` along ``mu_a``."""
    spec = dict(spec)
    k = spec.pop("k", 1.0)
    fields = {**NUMERICS, **spec}
    return sweep([sp * k], list(mu_a), t_end=t_end, out=out / f"{name}_Sp{sp:g}",
                 params=fields, workers=1, progress=False).isel(Sp=0)


def nonlinear_residuals(summary, maps: pd.DataFrame, sp: float) -> dict:
    """(package - figure) / err of A, f, v at the summary's mu_a (NaN where no beat)."""
    res = {}
    for mu in summary.mu_a.values:
        row = maps[(maps.Sp == sp) & (maps.mu_a == mu)]
        if row.empty:
            continue
        row = row.iloc[0]
        point = summary.sel(mu_a=mu)
        for key, var in (("A", "amplitude"), ("f", "frequency"), ("v", "speed")):
            value = float(point[var]) if str(point.status.values) == "ok" else math.nan
            res[(key, float(mu))] = {"figure": float(row[key]), "err": float(row[f"err_{key}"]),
                                     "package": value,
                                     "z": (value - row[key]) / row[f"err_{key}"]}
    return res


def rms_relative(res: dict) -> dict:
    """RMS relative error per quantity and missing (failed / no beat) points."""
    out = {}
    for key in ("A", "f", "v"):
        rel = [(r["package"] / r["figure"] - 1.0) for (q, _), r in res.items() if q == key]
        ok = [x for x in rel if math.isfinite(x)]
        out[key] = float(np.sqrt(np.mean(np.square(ok)))) if ok else math.nan
        out[f"{key}_missing"] = len(rel) - len(ok)
    return out


def linear_thresholds(spec: dict, sp_values=(2.0, 4.0, 8.0)) -> dict:
    """Hopf and second thresholds of ``spec`` at k Sp against the digitised Fig. 2."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from fit_head_fig2 import SEARCH

    from sperm.analysis import stability as st
    from sperm.analysis.head_spec import HeadSpec

    spec = dict(spec)
    k = spec.pop("k", 1.0)
    head = None
    if "head_semi_axes" in spec:
        a = spec["head_semi_axes"]
        head = HeadSpec.sphere(a[0]) if a[0] == a[1] else HeadSpec(semi_axes=tuple(a))
    model = {key: v for key, v in spec.items() if key != "head_semi_axes"}
    out = {}
    for sp in sp_values:
        th = st.thresholds(Params(Sp=sp * k, mu_a=0.0, **model), head, **SEARCH)
        out[sp] = {"hopf": th.mua_hopf, "second": th.mua_second}
    return out


def fig2_published(data: Path) -> dict:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from fit_head_fig2 import load_published

    return load_published(data / "published_fig2.csv")


def part_design(args) -> dict:
    maps = load_maps(args.data)
    names = args.sets or list(CANDIDATES)
    results = {}
    for name in names:
        t0 = time.time()
        summary = run_set(name, CANDIDATES[name], 4.0, MU_DESIGN, args.work)
        res = nonlinear_residuals(summary, maps, 4.0)
        results[name] = {"rms": rms_relative(res), "wall": time.time() - t0,
                         "points": {f"{q}@{m:g}": r for (q, m), r in res.items()}}
        print(name, json.dumps(results[name]["rms"]), f"{results[name]['wall']:.0f} s",
              flush=True)
        for key in ("A", "f", "v"):
            print("   ", key, " ".join(f"{m:g}:{r['package']:.4f}/{r['figure']:.4f}"
                                       for (q, m), r in res.items() if q == key), flush=True)
    return results


def part_linear(args) -> dict:
    pub = fig2_published(args.data)
    results = {}
    for name in args.sets or list(CANDIDATES):
        t0 = time.time()
        th = linear_thresholds(CANDIDATES[name])
        rows = {}
        for sp, t in th.items():
            rows[sp] = {"hopf": t["hopf"], "second": t["second"],
                        "paper_hopf": pub["hopf"](sp), "paper_second": pub["second"](sp)}
        results[name] = {"thresholds": rows, "wall": time.time() - t0}
        print(name, " ".join(f"Sp{sp:g}: {r['hopf'] or math.nan:.0f}/{r['paper_hopf']:.0f} "
                             f"{r['second'] or math.nan:.0f}/{r['paper_second']:.0f}"
                             for sp, r in rows.items()), flush=True)
    return results


def efficiency_alternatives(summary, maps: pd.DataFrame, eff_min: float = 1e-5) -> dict:
    """Fig. 7 against the package's efficiency under alternative definitions.

    At every (Sp, mu_a) of ``summary`` where both the package and the figure beat
    (figure above ``eff_min``, well above the bar's floor 3.1e-6), the ratio
    figure / package is fitted as K Sp^-p (least squares in log):

    - "direct": the package's eta_swim = C_f v_h^2 T / W_d on its own beats;
    - "article beats in W_ideal": v_h and T taken from Figs. 6c and 6b (the
      article's beats), C_f and W_d the package's: what is left is the definition;
    - "article beats in W_ideal and W_d": W_d also rescaled to the article's beat,
      W_d ~ A^2 f (the dissipation of a beat of amplitude A at frequency f).

    Returns per variant K, p, its standard error and the RMS scatter in decades, and
    K at p = 4 with its scatter.
    """
    rows = []
    for sp in summary.Sp.values:
        for mu in summary.mu_a.values:
            fig = maps[(maps.Sp == sp) & (maps.mu_a == mu)]
            p = summary.sel(Sp=sp, mu_a=mu)
            eff = float(p.efficiency)
            if fig.empty or not (math.isfinite(eff) and eff > 0):
                continue
            fig = fig.iloc[0]
            if fig.eff < eff_min:
                continue
            w_ideal = (fig.v / float(p.speed)) ** 2 * (float(p.frequency) / fig.f)
            w_d = (fig.A / float(p.amplitude)) ** 2 * (fig.f / float(p.frequency))
            rows.append((sp, fig.eff / eff, w_ideal, w_d))
    o = np.array(rows)
    design = np.c_[np.ones(len(o)), -np.log(o[:, 0])]
    out = {"n": len(o)}
    variants = {"direct": np.log(o[:, 1]),
                "article beats in W_ideal": np.log(o[:, 1] / o[:, 2]),
                "article beats in W_ideal and W_d": np.log(o[:, 1] / o[:, 2] * o[:, 3])}
    for name, y in variants.items():
        coef, *_ = np.linalg.lstsq(design, y, rcond=None)
        r = y - design @ coef
        cov = np.linalg.inv(design.T @ design) * np.sum(r**2) / (len(y) - 2)
        y4 = y + 4.0 * np.log(o[:, 0])
        out[name] = {"K": float(np.exp(coef[0])), "p": float(coef[1]),
                     "p_stderr": float(np.sqrt(cov[1, 1])),
                     "rms_decades": float(np.std(r) / math.log(10)),
                     "K_p4": float(np.exp(np.mean(y4))),
                     "rms_decades_p4": float(np.std(y4) / math.log(10))}
    return out


def part_efficiency(args) -> dict:
    import xarray as xr

    maps = load_maps(args.data)
    out = {}
    for path in args.summaries:
        out[str(path)] = efficiency_alternatives(xr.open_dataset(path), maps)
        print(path, json.dumps(out[str(path)], indent=1))
    return out


#: the free constants of the refinement and their starting point (the best design set)
REFINE_START = {"eta": 0.2, "mu": 150.0, "zeta": 0.4}
#: the fields held fixed in the refinement (the head of the best design set)
REFINE_FIXED = {"head_semi_axes": (0.15, 0.075, 0.075)}
#: a failed run (the flagellum entering the head) counts as this many errors per quantity
FAILED_Z = 30.0


def part_refine(args) -> dict:
    """scipy.optimize.least_squares in REFINE_START's constants against Figs. 6a-c at Sp = 4.

    Residuals (package - figure) / err of A, f and v at MU_DESIGN; a run that fails
    gives FAILED_Z. Standard errors from the Jacobian at the optimum,
    cov = (J^T J)^-1 chi^2 / (m - n), and J's condition number.
    """
    import scipy.optimize

    maps = load_maps(args.data, args.tau0_fig)
    start = json.loads(args.start) if args.start else REFINE_START
    fixed = json.loads(args.fixed) if args.fixed else REFINE_FIXED
    names = list(start)
    x0 = np.array([start[n] for n in names])
    scale = np.abs(x0)
    log = []

    def spec_of(x):
        spec = dict(zip(names, (float(v) for v in x * scale), strict=True))
        if "a1" in spec:  # the head at R_h = 2
            a1 = spec.pop("a1")
            spec["head_semi_axes"] = (a1, a1 / 2, a1 / 2)
        return spec

    def residuals(x):
        spec = spec_of(x)
        tag = "refine_" + "_".join(f"{n}{v:.5g}" for n, v in zip(names, x * scale, strict=True))
        tag += f"_tau{args.tau0_fig:g}" if args.tau0_fig != TAU0_FIG6 else ""
        summary = run_set(tag, {**fixed, **spec}, 4.0, MU_DESIGN, args.work)
        res = nonlinear_residuals(summary, maps, 4.0)
        z = np.array([r["z"] if math.isfinite(r["z"]) else FAILED_Z for r in res.values()])
        log.append({"spec": spec, "chi2": float(z @ z), "rms": rms_relative(res)})
        print(json.dumps(log[-1]), flush=True)
        return z

    fit = scipy.optimize.least_squares(residuals, x0 / scale, diff_step=0.05,
                                       max_nfev=args.max_nfev, x_scale=1.0)
    jac = fit.jac / scale
    dof = max(fit.fun.size - len(names), 1)
    chi2 = float(fit.fun @ fit.fun)
    cov = np.linalg.pinv(jac.T @ jac) * chi2 / dof
    best = {**fixed, **spec_of(fit.x)}
    out = {"best": best, "chi2": chi2, "dof": dof,
           "stderr": dict(zip(names, np.sqrt(np.diag(cov)).tolist(), strict=True)),
           "correlation": (cov / np.sqrt(np.outer(np.diag(cov), np.diag(cov)))).tolist(),
           "jacobian_condition": float(np.linalg.cond(jac)), "nfev": fit.nfev, "log": log}
    print(json.dumps({k: v for k, v in out.items() if k != "log"}, indent=1))
    return out


#: Fig. 7's reading (section 1 of the note): figure = package x (SP_REF / Sp)^4
SP_REF = 3.1
#: Fig. 10's T0 = 0.24 s read at Table II's tau0 = 50 ms
TAU0_TABLE = 0.05


def part_table(args) -> dict:
    """Markdown rows: every digitised value of Figs. 2, 5, 6a-c, 7, 10 on the maps' grid
    against the stored maps (gallery/data/map_*.nc) and, for Fig. 2, the linear problem."""
    import xarray as xr

    maps = load_maps(args.data)
    stored = {name: xr.open_dataset(args.data / f"map_{name}.nc") for name in ("defaults",
                                                                             "li2023")}
    lines = ["| figure | Sp | mu_a | article (+- err) | defaults | li2023 |",
             "|---|---|---|---|---|---|"]

    def cell(ds, var, sp, mu, scale=1.0):
        try:
            value = float(ds[var].sel(Sp=sp, mu_a=mu)) * scale
        except KeyError:
            return "-"
        return "-" if not math.isfinite(value) else f"{value:.3g}"

    quantities = (("6a A", "A", "amplitude", 1.0), ("6b f [Hz]", "f", "frequency", 1 / TAU0_FIG6),
                  ("6c v [L/s]", "v", "speed", 1 / TAU0_FIG6),
                  ("7 eta_swim", "eff", "efficiency", 1.0))
    grid = stored["defaults"]
    summary = {}
    for label, key, var, _ in quantities:
        for name, ds in stored.items():
            rel, lost = [], 0
            for sp in grid.Sp.values:
                for mu in grid.mu_a.values:
                    row = maps[(maps.Sp == sp) & (maps.mu_a == mu)]
                    if row.empty or row.iloc[0].A < 0.01:  # the figure does not beat
                        continue
                    fig_value = row.iloc[0][key]
                    value = float(ds[var].sel(Sp=sp, mu_a=mu))
                    if not math.isfinite(value):
                        lost += 1
                    elif key == "eff":  # in decades, on the Fig. 7 reading
                        rel.append(math.log10(value * (SP_REF / sp) ** 4 / fig_value))
                    else:
                        rel.append(value / fig_value - 1.0)
            summary[(label, name)] = (float(np.sqrt(np.mean(np.square(rel)))), len(rel), lost)
    lines_summary = ["| figure | defaults: RMS (points, no beat) | li2023: RMS (points, no beat) |",
                     "|---|---|---|"]
    for label, *_ in quantities:
        cells = [summary[(label, n)] for n in stored]
        unit = " decades" if label.startswith("7") else ""
        lines_summary.append(f"| {label} | " + " | ".join(
            f"{c[0]:.2f}{unit} ({c[1]}, {c[2]})" for c in cells) + " |")
    for label, key, var, scale in quantities:
        for sp in grid.Sp.values:
            for mu in grid.mu_a.values:
                row = maps[(maps.Sp == sp) & (maps.mu_a == mu)]
                if row.empty:
                    continue
                row = row.iloc[0]
                fig_scale = scale if key in ("f", "v") else 1.0
                value = row[key] * fig_scale
                if key == "eff":
                    err = f"{value:.3g} (+- {100 * (10 ** row['err_eff'] - 1):.0f} %)"
                else:
                    err = f"{value:.3g} +- {row[f'err_{key}'] * fig_scale:.2g}"
                cells = [cell(stored[n], var, sp, mu, scale) for n in stored]
                if key == "eff":
                    cells = [f"{c} ({float(c) * (SP_REF / sp) ** 4:.3g})" if c != "-" else c
                             for c in cells]
                lines.append(f"| {label} | {sp:g} | {mu:g} | {err} | {cells[0]} | {cells[1]} |")
    fig5 = pd.read_csv(args.data / "published_fig5.csv", comment="#")
    for _, r in fig5.iterrows():
        if r.mu_a in grid.mu_a.values:
            cells = [cell(stored[n], "amplitude", 4.0, r.mu_a) for n in stored]
            lines.append(f"| 5 A ({r.branch}) | 4 | {r.mu_a:g} | {r.A:.3g} +- 0.002 | "
                         f"{cells[0]} | {cells[1]} |")
    cells = [cell(stored[n], "period", 5.0, 8000.0, TAU0_TABLE) for n in stored]
    lines.append(f"| 10 T0 [s] at tau0 = 50 ms | 5 | 8000 | 0.24 | {cells[0]} | {cells[1]} |")
    from sperm.params import PRESETS

    pub = fig2_published(args.data)
    sp_values = (2.0, 4.0, 6.0, 8.0, 10.0)
    found = [linear_thresholds(spec, sp_values=sp_values)
             for spec in ({}, PRESETS["li2023"])]
    for sp in sp_values:
        for key in ("hopf", "second"):
            cells = [f"{th[sp][key] or math.nan:.0f}" for th in found]
            lines.append(f"| 2 {key} | {sp:g} | - | {pub[key](sp):.0f} | {cells[0]} | "
                         f"{cells[1]} |")
    text = "\n".join(lines_summary) + "\n\n" + "\n".join(lines)
    print(text)
    return {"table": text}


def part_fig4a(args) -> dict:
    """Fig. 4a's two trajectories (Sp = 4, mu_a = 1749 and 11928): A and the advance per
    beat v_h T, at the defaults and at the preset, from rest (t_end 32 like the maps)."""
    from sperm.params import PRESETS

    fig = pd.read_csv(args.data / "published_fig4a.csv", comment="#")
    out = {}
    for name, spec in (("defaults", {}), ("li2023", PRESETS["li2023"])):
        summary = run_set(f"fig4a_{name}", spec, 4.0, fig.mu_a.tolist(), args.work, t_end=32.0)
        for _, r in fig.iterrows():
            p = summary.sel(mu_a=float(r.mu_a))
            out[f"{name}@{r.mu_a:g}"] = {
                "A": float(p.amplitude), "advance": float(p.speed * p.period),
                "mode": float(p["mode"]), "figure_A": float(r.A),
                "figure_advance": float(r.advance)}
            print(name, r.mu_a, json.dumps(out[f"{name}@{r.mu_a:g}"]), flush=True)
    return out


#: the joint fit: Figs. 6a-c at these Sp, Fig. 2's thresholds at JOINT_SP_LINEAR
JOINT_SP = (2.0, 4.0, 6.0)
JOINT_SP_LINEAR = (2.0, 4.0)


def joint_residuals(spec: dict, maps: pd.DataFrame, pub: dict, work: Path) -> tuple:
    """z of Figs. 6a-c at JOINT_SP (MU_DESIGN) and of Fig. 2's Hopf and second thresholds
    at JOINT_SP_LINEAR (relative error / FIG2_REL_ERR); a lost run or a missing threshold
    counts FAILED_Z."""
    tag = "joint_" + "_".join(f"{n}{v:.5g}" for n, v in spec.items() if n != "head_semi_axes")
    tag += f"_a1{spec['head_semi_axes'][0]:.5g}"
    z, parts = [], {}
    for sp in JOINT_SP:
        summary = run_set(tag, spec, sp, MU_DESIGN, work)
        res = nonlinear_residuals(summary, maps, sp)
        z += [r["z"] if math.isfinite(r["z"]) else FAILED_Z for r in res.values()]
        parts[f"Sp{sp:g}"] = rms_relative(res)
    for sp, th in linear_thresholds(spec, sp_values=JOINT_SP_LINEAR).items():
        for key in ("hopf", "second"):
            rel = math.nan if th[key] is None else th[key] / pub[key](sp) - 1.0
            z.append(rel / FIG2_REL_ERR if math.isfinite(rel) else FAILED_Z)
            parts[f"fig2_{key}_Sp{sp:g}"] = rel
    return np.array(z), parts


def part_joint(args) -> dict:
    """least_squares in (eta, mu, zeta, a1) (head R_h = 2: semi-axes a1, a1/2, a1/2)
    against Figs. 6a-c at JOINT_SP and Fig. 2 at JOINT_SP_LINEAR, from the li2023 preset."""
    import scipy.optimize

    from sperm.params import PRESETS

    maps, pub = load_maps(args.data), fig2_published(args.data)
    start = PRESETS["li2023"]
    names = ("eta", "mu", "zeta", "a1")
    x0 = np.array([start["eta"], start["mu"], start["zeta"], start["head_semi_axes"][0]])
    log = []

    def spec_of(x):
        eta, mu, zeta, a1 = (float(v) for v in x * x0)
        return {"eta": eta, "mu": mu, "zeta": zeta, "head_semi_axes": (a1, a1 / 2, a1 / 2)}

    def residuals(x):
        spec = spec_of(x)
        z, parts = joint_residuals(spec, maps, pub, args.work)
        log.append({"spec": spec, "chi2": float(z @ z), "parts": parts, "z": z.tolist()})
        print(json.dumps({k: v for k, v in log[-1].items() if k != "z"}), flush=True)
        return z

    fit = scipy.optimize.least_squares(residuals, np.ones(4), diff_step=0.05,
                                       max_nfev=args.max_nfev)
    jac = fit.jac / x0
    dof = max(fit.fun.size - 4, 1)
    chi2 = float(fit.fun @ fit.fun)
    cov = np.linalg.pinv(jac.T @ jac) * chi2 / dof
    se = np.sqrt(np.diag(cov))
    out = {"best": spec_of(fit.x), "chi2": chi2, "dof": dof,
           "stderr": dict(zip(names, se.tolist(), strict=True)),
           "correlation": (cov / np.outer(se, se)).tolist(),
           "jacobian_condition_relative": float(np.linalg.cond(fit.jac)),
           "nfev": fit.nfev, "log": log}
    print(json.dumps({k: v for k, v in out.items() if k != "log"}, indent=1))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("part", choices=("design", "linear", "efficiency", "refine", "table",
                                      "fig4a", "joint"))
    p.add_argument("--max-nfev", dest="max_nfev", type=int, default=12)
    p.add_argument("--tau0-fig", dest="tau0_fig", type=float, default=TAU0_FIG6,
                   help="tau0 (s) of Figs. 6b, 6c's Hz and L/s (refine)")
    p.add_argument("--start", default=None, help="refine: JSON of the free constants' start "
                   "(a1: the head's semi-major axis at R_h = 2)")
    p.add_argument("--fixed", default=None, help="refine: JSON of the fixed fields")
    p.add_argument("--summaries", type=Path, nargs="*", default=(),
                   help="sweep summaries for the efficiency part")
    p.add_argument("--data", type=Path, default=ROOT / "gallery" / "data")
    p.add_argument("--work", type=Path, default=Path("calibration_runs"))
    p.add_argument("--sets", nargs="*", default=None)
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    parts = {"design": part_design, "linear": part_linear, "efficiency": part_efficiency,
             "refine": part_refine, "table": part_table, "fig4a": part_fig4a,
             "joint": part_joint}
    results = parts[args.part](args)
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
