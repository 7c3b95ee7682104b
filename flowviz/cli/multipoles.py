"""``flowviz multipoles RUN [--json] [-o multipoles.nc]``: force dipole and quadrupole of a run.

The dipole D and quadrupole K of the tractions about the centre of volume
(the published article's Eqs. 40-41, flowviz.multipoles), their stresslet,
rotlet and quadrupole parts over time and their means over whole beats. The
summary (and ``--json``) is in the body frame, x along the mean swimming
direction, force index first: D[i][j] = int (x_j - x_c,j) f_i; a pusher has
D^S_11 > 0. ``-o`` writes the whole time series (lab and body frames) to netCDF.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from flowviz.cli._args import add_beat_window_options, refuse_existing, run_command


def add_parser(subparsers) -> None:
    p = run_command(subparsers, "multipoles", __doc__,
                    "force dipole (stresslet) and quadrupole of the tractions over the beat")
    p.add_argument("--json", action="store_true",
                   help="print the body-frame summary as JSON (D_mean, D_peak, K_mean, "
                        "D_antisymmetric_max, pusher_fraction, period, n_beats, ...)")
    p.add_argument("-o", "--output", default=None,
                   help="netCDF file of the time series (D, K, their parts, lab and body frame)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    add_beat_window_options(p)
    p.set_defaults(func=run)


def _matrix(rows) -> str:
    return "\n".join("      [" + " ".join(f"{v:+.4e}" for v in row) + "]" for row in rows)


def run(args: argparse.Namespace) -> int:
    from flowviz.moments import multipole_summary, multipoles

    if args.output is not None:
        refuse_existing(args.output, args.overwrite)
    m = multipoles(args.run, period=args.period, n_periods=args.n_periods,
                   transient=args.transient)
    summary = multipole_summary(m)
    if args.output is not None:
        m.to_netcdf(args.output)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    d_s = np.asarray(summary["D_S_mean"])
    print(f"force multipoles of {args.run}, body frame (x along the mean swimming direction), "
          f"{summary['n_beats']} beats of period {summary['period']:.4g}:")
    print("  beat-mean stresslet D^S [i][j] (force index first):")
    print(_matrix(d_s))
    print("  peak D (value of largest magnitude in the beats):")
    print(_matrix(summary["D_peak"]))
    kind = "pusher" if summary["pusher"] else "puller"
    print(f"  D^S_11 = {d_s[0, 0]:+.4g}: a {kind} on average; pusher (D^S_11 > 0) "
          f"{100 * summary['pusher_fraction']:.1f} % of the beat")
    print(f"  max |D^A| = {summary['D_antisymmetric_max']:.2e} "
          f"({summary['D_antisymmetric_relative']:.1e} of the peak |D|; 0 for a torque-free cell)")
    k_s = np.asarray(summary["K_S_mean"])
    print("  beat-mean K^S [i][j][k], i = x:")
    print(_matrix(k_s[0]))
    if args.output is not None:
        print(f"wrote {args.output}")
    return 0
