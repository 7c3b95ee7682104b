"""Fit the head size of the linear stability to the published Fig. 2.

Li et al., Phys. Rev. Fluids 8, 113102 (2023), Fig. 2, digitised in
gallery/data/published_fig2.csv (gallery/data/digitise_fig2.py): (b) the Hopf
and second-bifurcation curves against Sp, (a) the dominant eigenvalue against
mu_a at Sp = 8. The package's linear stability (sperm.analysis.stability,
article Appendix Eqs. (A7)-(A11)) with a prolate spheroidal head of aspect
ratio R_h = a1 / a2 = 2 is fitted in the head length l_h = 2 a1 (units of L):

1. ``fit``: a grid of a1, the error of both thresholds at Sp = 2, 4, 6, 8, 10
   (objective: RMS relative error; Sp = 12 is reported, not fitted: the
   published second bifurcation is off the scale there and no head reaches its
   onset), refined by a parabola through the three best grid points;
2. ``panel_a``: at the fitted head, Re and Im of the dominant sigma at Sp = 8
   against the digitised Fig. 2(a), and the thresholds / Im sigma at onset;
3. ``vary``: at the fitted head, one at a time, epsilon, eta, the motor
   diffusion D (no-flux motor ends), the aspect ratio R_h at the same l_h, the
   article's closed form (A11) of the rotational friction, and the clamped base.

Prints the tables and writes benchmarks/results/fit_head_fig2.json. Runs
serially (about 30 min on one busy core); ``--quick``: a coarse a1 grid, Sp = 4,
8, 12 and fewer variations (about 5 min). Run with ``nice``:

    nice python benchmarks/fit_head_fig2.py [--quick] [--part fit panel_a vary]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import scipy.interpolate

from sperm import Params
from sperm.analysis import stability as st
from sperm.analysis.head_spec import HeadSpec
from sperm.analysis.linearised import LinearisedSwimmer

ROOT = Path(__file__).resolve().parents[1]
CSV = ROOT / "gallery" / "data" / "published_fig2.csv"
RESULTS = ROOT / "benchmarks" / "results" / "fit_head_fig2.json"
ASPECT = 2.0
SP_TABLE = (2.0, 4.0, 6.0, 8.0, 10.0, 12.0)
SP_FIT = (2.0, 4.0, 6.0, 8.0, 10.0)
A1_GRID = (0.06, 0.08, 0.10, 0.12, 0.13, 0.14, 0.15, 0.16, 0.18, 0.20, 0.25, 0.30)
SEARCH = {"n_cheb": 24, "mu_a_max": 30000.0, "n_scan": 30}


def load_published(path: Path = CSV) -> dict:
    """The digitised Fig. 2: interpolants of the curves and the Sp = 8 markers.

    The curves of (b) are interpolated through their dash centres; the
    thresholds at Sp = 8 of the dashed lines of (a) are separate (the Hopf one,
    3.32e3, lies 5 % above the (b) curve interpolated across its gap, 3.15e3).

    Returns a dict with ``hopf``, ``second`` (callables of Sp, PCHIP through the
    dash centres, extrapolated linearly past the last dash), ``b_range`` (the Sp
    range each curve covers in the figure), ``re``, ``im`` (arrays (mu_a,
    sigma) of panel (a)) and ``hopf_line``, ``second_line`` (panel (a)).
    """
    rows = [
        line.strip().split(",")
        for line in path.read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ][1:]
    data: dict = {}
    for panel, curve, x, y in rows:
        data.setdefault((panel, curve), []).append((float(x), float(y)))
    out = {"b_range": {}}
    for curve in ("hopf", "second"):
        # the dashes of (b) are hidden behind the labels near Sp = 8 (Hopf: Sp = 6.8..8.6,
        # second: 6.3..7.5): interpolated across; (a) is reported separately at Sp = 8
        xy = np.array(sorted(data[("b", curve)]))
        spline = scipy.interpolate.PchipInterpolator(xy[:, 0], xy[:, 1], extrapolate=False)
        lo, hi = xy[0, 0], xy[-1, 0]
        slope = np.polyfit(xy[-6:, 0], xy[-6:, 1], 1)[0]

        def f(sp, spline=spline, lo=lo, hi=hi, slope=slope, end=xy[-1, 1]):
            sp = float(sp)
            return float(spline(sp)) if lo <= sp <= hi else end + slope * (sp - hi)

        out[curve] = f
        out["b_range"][curve] = (float(lo), float(hi))
    for curve in ("re", "im"):
        out[curve] = np.array(sorted(data[("a", curve)]))
    out["hopf_line"] = data[("a", "hopf_line")][0][0]
    out["second_line"] = data[("a", "second_line")][0][0]
    return out


def package_thresholds(sp_values, head: HeadSpec, *, model=None) -> list[st.Thresholds]:
    """st.thresholds at each Sp with Params(**model) and the head."""
    model = model or {}
    search = dict(SEARCH)
    if model.get("D", 0.0) > 0.0:
        search["n_cheb"] = 40  # motor boundary layers of width sqrt(D / k)
    return [
        st.thresholds(Params(Sp=float(sp), mu_a=0.0, **model), head, **search)
        for sp in sp_values
    ]


def errors(found, published) -> dict:
    """Relative errors (package - paper) / paper of both thresholds, per Sp."""
    out = {}
    for t in found:
        hopf = published["hopf"](t.Sp)
        second = published["second"](t.Sp)
        out[t.Sp] = {
            "paper_hopf": hopf,
            "paper_second": second,
            "hopf": t.mua_hopf,
            "second": t.mua_second,
            "omega": t.omega_hopf,
            "err_hopf": None if t.mua_hopf is None else t.mua_hopf / hopf - 1.0,
            "err_second": None if t.mua_second is None else t.mua_second / second - 1.0,
        }
    return out


def objective(table: dict, sp_fit=SP_FIT) -> float:
    """RMS relative error of both thresholds over sp_fit (inf if one is missing)."""
    e = []
    for sp in sp_fit:
        row = table.get(sp)
        if row is None:
            continue
        for key in ("err_hopf", "err_second"):
            if row[key] is None:
                return math.inf
            e.append(row[key])
    return float(np.sqrt(np.mean(np.square(e))))


def print_table(title: str, table: dict, published: dict) -> None:
    print(f"\n{title}")
    print(f"{'Sp':>4} {'paper Hopf':>11} {'package':>9} {'err':>7}   "
          f"{'paper 2nd':>10} {'package':>9} {'err':>7}  {'omega':>6}")
    for sp, r in table.items():
        flag = "*" if not (
            published["b_range"]["second"][0] <= sp <= published["b_range"]["second"][1]
        ) else " "
        flag_h = "*" if sp > published["b_range"]["hopf"][1] else " "

        def fmt(v, w=9, p=0):
            return f"{'-':>{w}}" if v is None else f"{v:>{w}.{p}f}"

        print(f"{sp:>4g} {r['paper_hopf']:>10.0f}{flag_h} {fmt(r['hopf'])} "
              f"{fmt(None if r['err_hopf'] is None else 100 * r['err_hopf'], 6, 1)}%   "
              f"{r['paper_second']:>9.0f}{flag} {fmt(r['second'])} "
              f"{fmt(None if r['err_second'] is None else 100 * r['err_second'], 6, 1)}%  "
              f"{fmt(r['omega'], 6, 3)}")
    print("  (* extrapolated: the published curve ends before this Sp)")


def head_of(a1: float, aspect: float = ASPECT, friction: str = "exact") -> HeadSpec:
    """The free base with the head (a1, a1 / aspect, a1 / aspect)."""
    return HeadSpec(semi_axes=(a1, a1 / aspect), friction=friction)


def fit(published, sp_values, a1_grid, out) -> float:
    """Grid in a1 at R_h = 2, parabolic refinement; returns the best a1."""
    scores = {}
    for a1 in a1_grid:
        t0 = time.perf_counter()
        table = errors(package_thresholds(sp_values, head_of(a1)), published)
        scores[a1] = objective(table, [s for s in sp_values if s in SP_FIT])
        out["grid"][f"{a1:.4f}"] = {"objective": scores[a1], "table": table}
        print(f"a1 = {a1:.3f} (l_h = {2 * a1:.3f} L): RMS error {100 * scores[a1]:.2f} %  "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
    ranked = sorted(scores, key=scores.get)
    best = ranked[0]
    three = sorted(ranked[:3])
    if len(three) == 3 and three[0] < best < three[2]:
        x = np.array(three)
        y = np.array([scores[a] for a in three])
        c2, c1, _ = np.polyfit(x, y, 2)
        if c2 > 0:
            best = float(np.clip(-c1 / (2 * c2), three[0], three[2]))
    best = round(best, 3)
    table = errors(package_thresholds(SP_TABLE, head_of(best)), published)
    out["best"] = {"a1": best, "a2": best / ASPECT, "l_h": 2 * best,
                   "objective": objective(table), "table": table}
    print_table(f"best: a1 = {best:.3f}, a2 = {best / ASPECT:.4f} (R_h = 2, l_h = "
                f"{2 * best:.3f} L); RMS error over Sp = 2..10: "
                f"{100 * objective(table):.2f} %", table, published)
    return best


def panel_a(published, a1, out) -> None:
    """Dominant sigma at Sp = 8 against the digitised Fig. 2(a)."""
    problem = LinearisedSwimmer(Params(Sp=8.0, mu_a=0.0), head_of(a1), SEARCH["n_cheb"])
    t = st.thresholds(problem.params, problem.head, **SEARCH)
    rows = []
    for name in ("re", "im"):
        xy = published[name][::6]
        sigma = np.array([problem.dominant(float(m)) for m in xy[:, 0]])
        value = sigma.real if name == "re" else sigma.imag
        rows.append((name, xy[:, 0], xy[:, 1], value))
    print(f"\nFig. 2(a), Sp = 8, head a1 = {a1:.3f}, R_h = 2")
    print(f"  Hopf:   paper {published['hopf_line']:.0f}, package {t.mua_hopf:.0f} "
          f"({100 * (t.mua_hopf / published['hopf_line'] - 1):+.1f} %)")
    print(f"  second: paper {published['second_line']:.0f}, package {t.mua_second:.0f} "
          f"({100 * (t.mua_second / published['second_line'] - 1):+.1f} %)")
    im_paper = float(np.interp(published["hopf_line"], *published["im"].T))
    print(f"  Im sigma at onset: paper {im_paper:.2f}, package {t.omega_hopf:.3f}")
    summary = {"hopf": t.mua_hopf, "second": t.mua_second, "omega_hopf": t.omega_hopf,
               "paper_hopf": published["hopf_line"], "paper_second": published["second_line"],
               "paper_im_onset": im_paper, "curves": {}}
    for name, mu, paper, value in rows:
        above = mu > 2500.0  # beyond the paper's mode switch near mu_a = 1.9e3
        rms = float(np.sqrt(np.mean((value - paper)[above] ** 2)))
        rms_all = float(np.sqrt(np.mean((value - paper) ** 2)))
        print(f"  {name} sigma: RMS deviation {rms:.3f} for mu_a > 2500, {rms_all:.3f} overall")
        summary["curves"][name] = {"mu_a": mu.tolist(), "paper": paper.tolist(),
                                   "package": value.tolist(), "rms_above_2500": rms,
                                   "rms": rms_all}
    for m in (0.0, 1000.0, 2000.0):
        print(f"  mu_a = {m:5.0f}: package sigma = {problem.dominant(m):.3f}")
    out["panel_a"] = summary


def vary(published, a1, sp_values, out, quick=False) -> None:
    """One change at a time from the fitted head, R_h = 2, default model."""
    cases = [
        ("epsilon = 0.002", {"epsilon": 0.002}, head_of(a1)),
        ("epsilon = 0.01", {"epsilon": 0.01}, head_of(a1)),
        ("epsilon = 0.02", {"epsilon": 0.02}, head_of(a1)),
        ("eta = 0.10", {"eta": 0.10}, head_of(a1)),
        ("eta = 0.20", {"eta": 0.20}, head_of(a1)),
        ("D = 1e-3", {"D": 1e-3}, head_of(a1)),
        ("D = 3e-3", {"D": 3e-3}, head_of(a1)),
        ("D = 1e-2", {"D": 1e-2}, head_of(a1)),
        ("R_h = 1 (same l_h)", {}, head_of(a1, 1.0)),
        ("R_h = 3 (same l_h)", {}, head_of(a1, 3.0)),
        ("D^Omega of Eq. (A11)", {}, head_of(a1, friction="article")),
        ("clamped base", {}, HeadSpec("clamped")),
        ("sphere R = 0.05 (old default)", {}, HeadSpec.sphere(0.05)),
    ]
    if quick:
        cases = [cases[i] for i in (0, 2, 7, 8, 9, 11)]
    out["vary"] = {}
    for name, model, head in cases:
        t0 = time.perf_counter()
        table = errors(package_thresholds(sp_values, head, model=model), published)
        obj = objective(table, [s for s in sp_values if s in SP_FIT])
        out["vary"][name] = {"objective": obj, "table": table}
        print_table(f"{name}: RMS error {100 * obj:.2f} % "
                    f"({time.perf_counter() - t0:.0f} s)", table, published)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--part", nargs="+", default=["fit", "panel_a", "vary"],
                        choices=["fit", "panel_a", "vary"])
    parser.add_argument("--a1", type=float, default=None,
                        help="skip the fit and use this semi-major axis (units of L)")
    args = parser.parse_args(argv)
    published = load_published()
    sp_values = (4.0, 8.0, 12.0) if args.quick else SP_TABLE
    a1_grid = (0.08, 0.12, 0.15, 0.2) if args.quick else A1_GRID
    out = {"grid": {}, "search": SEARCH, "aspect": ASPECT}
    a1 = args.a1
    if "fit" in args.part and a1 is None:
        a1 = fit(published, sp_values, a1_grid, out)
    if a1 is None:
        raise SystemExit("give --a1 or include the fit part")
    out["a1"] = a1
    if "panel_a" in args.part:
        panel_a(published, a1, out)
    if "vary" in args.part:
        vary(published, a1, sp_values, out, args.quick)
    for length in (30.0, 40.0, 50.0):
        print(f"L = {length:.0f} um: l_h = {2 * a1 * length:.2f} um, "
              f"w_h = {a1 * length:.2f} um (R_h = 2)")
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=1, default=str))
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
