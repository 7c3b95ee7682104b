"""``flowviz decay RUN [--json]``: far-field decay exponents of a run's flow.

|u| of the beat-averaged flow (or of one instant, --time) along the axial and
transverse rays from the flagellum tip, fitted by a power law over the far
field [--r-min, --r-max] (docs/model.md §11.5), and the far field's amplitude,
the median of r^2 |u| over the fitted points, against that of the tractions'
point force dipole (flowviz.multipoles).
"""

from __future__ import annotations

import argparse
import json

from flowviz.cli._args import add_beat_window_options, run_command


def add_parser(subparsers) -> None:
    p = run_command(subparsers, "decay", __doc__,
                    "far-field decay exponents of the flow along rays from the flagellum tip")
    p.add_argument("--json", action="store_true",
                   help='print {"axial": {...}, "transverse": {...}} as JSON (exponent, '
                        'stderr, ..., amplitude, predicted_amplitude, amplitude_ratio)')
    p.add_argument("--time", type=float, default=None,
                   help="fit the instant nearest this time instead of the beat average")
    p.add_argument("--r-min", type=float, default=50.0,
                   help="start of the fitted range, distance from the tip in L (default 50)")
    p.add_argument("--r-max", type=float, default=1000.0,
                   help="end of the fitted range in L (default 1000)")
    p.add_argument("--n-r", type=int, default=40, help="points per ray (default 40)")
    add_beat_window_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from flowviz.decay import decay_fit
    from flowviz.runfile.reader import open_run

    ds = open_run(args.run)
    fits = decay_fit(ds, args.r_min, args.r_max, args.n_r, time=args.time, period=args.period,
                     n_periods=args.n_periods, transient=args.transient)
    if args.json:
        print(json.dumps(fits, indent=2))
        return 0
    what = "beat-averaged flow" if args.time is None else f"flow at t = {args.time:g}"
    print(f"far-field decay of |u| of the {what}, |u| ~ C r^p from the flagellum tip:")
    for name, fit in fits.items():
        print(f"  {name:<10} p = {fit['exponent']:+.4f} +- {fit['stderr']:.1e}   "
              f"r in [{fit['r_min']:g}, {fit['r_max']:g}] L ({fit['n_points']} points, "
              f"rms log residual {fit['rms_residual']:.1e})")
    for name, fit in fits.items():
        line = f"  {name:<10} median r^2 |u| = {fit['amplitude']:.4g} L^3/tau0"
        if fit["predicted_amplitude"] is None:
            line += " (no dipole prediction: the run lacks the attribute epsilon)"
        else:
            line += (f", point force dipole of the tractions {fit['predicted_amplitude']:.4g}"
                     f" (ratio {fit['amplitude_ratio']:.4f})")
        print(line)
    return 0
