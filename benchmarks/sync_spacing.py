"""The coupling strength |eps| of two clamped filaments against their spacing d.

An experiment (docs/notes/2026-12-24-several-bodies.md), not a speed benchmark: the
2019 PRL's protocol (Chakrabarti & Saintillan, PRL 123, 208101; its Fig. 3(b)) at the
package's reading of its parameters (Sp_2019 = 11 -> Sp = 5.9049, mu_a = 11000,
zeta 0.3, D 0, epsilon 0.004, clamped), Nf = 41: one filament's limit cycle (30 tau0),
the pair started near antiphase (the second the mirror image of the state --offset T
earlier; 0.04 by default), the interactions on after 2 T, then --beats T coupled; delta(t) from the
Hilbert phases of phi(1/2, t), and the Adler fit (sperm.analysis.sync.fit_adler). Prints
one line per spacing and, with --json FILE, writes them.

    python benchmarks/sync_spacing.py --d 0.4,0.6,1,1.5,2,3,4 --beats 100 [--offset 0.25] \
        [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import sperm
from sperm.analysis.sync import fit_adler, hilbert_phase, phase_difference
from sperm.group import Body, GroupParams
from sperm.group_run import GroupSimulation


def limit_cycle(p: sperm.Params):
    """One filament alone for 30 tau0: its records and its period."""
    alone = sperm.simulate(p, 30.0, progress=False)
    t, beta = alone.time.values, alone.phi.values[:, p.Nf // 2]
    late = t > 15.0
    b = beta[late] - beta[late].mean()
    period = float(np.diff(t[late][1:][(b[:-1] < 0) & (b[1:] >= 0)]).mean())
    return alone, period


def coupled(p: sperm.Params, alone, period: float, d: float, beats: float,
            offset: float = 0.04) -> dict:
    """The pair at spacing d: delta(t) after t_on and its Adler fit."""
    def state(time):
        return {k: alone[k].sel(time=time, method="nearest").values
                for k in ("phi", "n_plus", "n_minus")}

    t_last = float(alone.time.values[-1])
    group = GroupParams((Body(p, (0, -d / 2, 0), initial=state(t_last)),
                         Body(p, (0, d / 2, 0), mirror=True,
                              initial=state(t_last - offset * period))),
                        t_on=2 * period)
    start = time.perf_counter()
    ds = GroupSimulation(group, progress=False).run((beats + 2) * period)
    wall = time.perf_counter() - start
    tt = ds.time.values
    mid = p.Nf // 2
    phases = [hilbert_phase(ds.phi.values[:, k, mid], tt) for k in range(2)]
    common = np.intersect1d(phases[0].t, phases[1].t)
    psi = [ph.psi[np.searchsorted(ph.t, common)] for ph in phases]
    on = common >= 2 * period
    delta = phase_difference(*psi)[1][on]
    t_on = common[on] - 2 * period
    fit = fit_adler(delta, t_on)
    return {"d": d, "eps_T": fit.eps * period, "eps_T_err": fit.eps_se * period,
            "alpha_T": fit.alpha * period, "alpha_T_err": fit.alpha_se * period,
            "delta_start_pi": float(delta[0] / np.pi), "delta_end_pi": float(delta[-1] / np.pi),
            "beats": beats, "period": period, "wall_s": wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--d", default="0.4,0.6,1,1.5,2,3,4", help="spacings (units of L)")
    ap.add_argument("--beats", type=float, default=100.0, help="coupled beats per spacing")
    ap.add_argument("--nf", type=int, default=41)
    ap.add_argument("--offset", type=float, default=0.04,
                    help="the second body's start: the mirror image of the state this fraction "
                    "of T earlier (0.04: delta(0) = -0.92 pi, the PRL's; 0.25: -pi/2, where "
                    "eps and alpha separate best)")
    ap.add_argument("--json", default=None, help="write the rows to this file")
    args = ap.parse_args()
    p = sperm.Params(Sp=5.9049, mu_a=11000, base="clamped", zeta=0.3, D=0, epsilon=0.004,
                     Nf=args.nf, Nh=80)
    alone, period = limit_cycle(p)
    rows = []
    for d in (float(v) for v in args.d.split(",")):
        row = coupled(p, alone, period, d, args.beats, args.offset)
        rows.append(row)
        print(f"d = {d:5.2f} L: eps T = {row['eps_T']:+.4f} +- {row['eps_T_err']:.4f}, "
              f"alpha T = {row['alpha_T']:+.4f} +- {row['alpha_T_err']:.4f}, delta/pi "
              f"{row['delta_start_pi']:+.3f} -> {row['delta_end_pi']:+.3f} "
              f"({row['wall_s']:.0f} s)", flush=True)
    d = np.array([r["d"] for r in rows])
    eps = np.abs([r["eps_T"] for r in rows])
    far = d >= 1.2
    if far.sum() >= 2:
        slope = np.polyfit(np.log(d[far]), np.log(eps[far]), 1)[0]
        print(f"log-log slope of |eps| for d >= 1.2: {slope:.2f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
