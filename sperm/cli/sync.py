"""``sperm sync run.nc [--json] [--from-time T]``: the synchronisation of several bodies.

Prints, for each body k against body 0 of a run of several bodies (sperm.analysis.pair),
the locked state, delta = psi_0 - psi_k at the start and the end (units of pi), the time
to lock (from t_on, in T), the drift of delta over the final quarter (rad per T), the
phase slips, the Adler fit's eps and alpha with standard errors (per beat
period T), and for free pairs the separation and relative orientation; with ``--json``
one JSON object (NaN written as null).
"""

from __future__ import annotations

import json
import math

from sperm.cli._args import jsonable, report


def to_json(summary: dict) -> str:
    """The summary (SyncAnalysis.summary) as one JSON object, NaN -> null."""
    return json.dumps(jsonable(summary), indent=2)


def _num(value, fmt: str) -> str:
    return "-" if value is None or not math.isfinite(value) else fmt.format(value)


def summary_text(path: str, s: dict) -> str:
    """A readable table of the summary, one row per pair."""
    lines = [
        f"{path}: {s['n_bodies']} bodies, beat period T = {s['period']:.5g} tau0, "
        f"interactions on at t_on = {s['t_on']:g} (phases over t = {s['t_phase'][0]:.4g} .. "
        f"{s['t_phase'][1]:.4g}); delta = psi_0 - psi_k; eps, alpha per T "
        "(d delta/dt = eps sin delta + alpha sin 2 delta)",
        f"  {'pair':<6} {'state':<10} {'delta_on/pi':>11} {'delta_end/pi':>12} "
        f"{'t_lock/T':>9} {'drift T':>9} {'slips':>5} {'eps T':>19} {'alpha T':>19}",
    ]
    free = []
    for p in s["pairs"]:
        eps = f"{p['eps_T']:+.4f} ± {p['eps_T_se']:.4f}"
        alpha = f"{p['alpha_T']:+.4f} ± {p['alpha_T_se']:.4f}"
        lines.append(
            f"  {'0-' + str(p['bodies'][1]):<6} {p['state']:<10} "
            f"{p['delta_start_pi']:>+11.4f} {p['delta_end_pi']:>+12.4f} "
            f"{_num(p['t_lock_periods'], '{:.2f}'):>9} {p['drift_T']:>+9.4f} "
            f"{p['slips']:>5d} {eps:>19} {alpha:>19}"
        )
        if "separation_start" in p:
            free.append(
                f"  {'0-' + str(p['bodies'][1]):<6} separation {p['separation_start']:.4g} -> "
                f"{p['separation_end']:.4g} L ({p['separation_rate']:+.3g} L / tau0), "
                f"relative angle {p['angle_start']:+.4f} -> {p['angle_end']:+.4f} rad "
                f"({p['angle_rate']:+.3g} rad / tau0)"
            )
    if free:
        lines.append("  free pairs, from t_on to the end:")
        lines.extend(free)
    return "\n".join(lines)


#: the command's description (``sperm sync --help``)
DESCRIPTION = ("Phases by the Hilbert transform of phi(1/2, t), the phase difference of each "
               "body against body 0, its locked state, time to lock and slips after t_on, and "
               "the fit of the Adler equation (sperm.analysis.pair; the 2019 PRL's Eq. (7)).")


def _run(args) -> int:
    from sperm.analysis.pair import analyze_sync  # scipy.signal: only when it runs
    from sperm.io import open_run

    with open_run(args.run) as ds:
        summary = analyze_sync(ds, from_time=args.from_time).summary()
    return report(args, summary, to_json, summary_text)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("sync", description=DESCRIPTION, help="synchronisation of "
                              "several bodies: phases, locking, Adler fit")
    p.add_argument("run", help="run file of several bodies (netCDF, format 3)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--from-time", dest="from_time", type=float, default=None, metavar="T",
                   help="start of the analysed record (units of tau0; default its start)")
    p.set_defaults(func=_run)
