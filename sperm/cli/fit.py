"""``sperm fit``: the (Sp, mu_a) of a measured beat, with standard errors (docs/fit.md).

    sperm fit --frequency 12 --amplitude 0.12 --speed 0.6 --tau0 0.04
              [--amplitude-um A --speed-um V --length-um L] [--frequency-err ...]
              [--map summary.nc] [--refine --out DIR [--workers 2]] [--json]

Any two of the three observables or all three. Exit status 0: a fit; 1: the
beat is not reachable (the nearest beat of the map is printed); 2: bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile

from sperm.analysis.fit import DEFAULT_RELATIVE_ERROR, PACKAGED_MAP
from sperm.analysis.metrics import DEFAULT_TAU0
from sperm.cli._args import parse_float
from sperm.cli.run import parse_count
from sperm.params import ParameterError

#: the command's description (``sperm fit --help``)
DESCRIPTION = ("Fit (Sp, mu_a) to a measured beat: any two of frequency, head amplitude and "
               "speed, or all three. First guess on a stored sweep map (bilinear in (Sp, "
               "ln mu_a) on its beating cells), then, with --refine, least squares on runs. "
               "Exit status 1: no (Sp, mu_a) of the map makes the beat (the nearest one is "
               "printed).")


def add_parser(subparsers) -> None:
    """Register ``sperm fit`` (see sperm.cli)."""
    p = subparsers.add_parser("fit", description=DESCRIPTION, help="the (Sp, mu_a) of a "
                              "measured beat (frequency, amplitude, speed)")
    p.add_argument("--frequency", help="beat frequency (Hz)")
    amp = p.add_mutually_exclusive_group()
    amp.add_argument("--amplitude", help="head amplitude (units of the flagellum length L)")
    amp.add_argument("--amplitude-um", dest="amplitude_um", help="head amplitude (um; "
                     "needs --length-um)")
    speed = p.add_mutually_exclusive_group()
    speed.add_argument("--speed", help="swimming speed (L/s)")
    speed.add_argument("--speed-um", dest="speed_um", help="swimming speed (um/s; needs "
                       "--length-um)")
    p.add_argument("--length-um", dest="length_um", help="flagellum length L (um)")
    p.add_argument("--tau0", default=str(DEFAULT_TAU0),
                   help=f"motor correlation time tau0 (s) converting Hz and L/s to the model's "
                   f"units (default {DEFAULT_TAU0}, the paper's frequency figure)")
    for name in ("frequency", "amplitude", "speed"):
        p.add_argument(f"--{name}-err", dest=f"{name}_err",
                       help=f"uncertainty of the {name}, in its units (default "
                       f"{DEFAULT_RELATIVE_ERROR * 100:g} %% of it)")
    p.add_argument("--map", default=None,
                   help=f"sweep summary.nc of (Sp, mu_a) (default: the packaged {PACKAGED_MAP}, "
                   "the gallery's rest map)")
    p.add_argument("--refine", action="store_true",
                   help="refine the first guess with runs of the map's model (least squares, "
                   "runs on dask)")
    p.add_argument("--out", default=None, help="directory of the refinement's run files "
                   "(default: a temporary one, deleted after)")
    p.add_argument("--workers", default="2", help="worker processes of the refinement")
    p.add_argument("--scheduler", default=None, help="address of a running dask scheduler")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _number(args, name: str, option: str):
    text = getattr(args, name)
    return None if text is None else parse_float(text, option)


def beat_of(args: argparse.Namespace):
    """The sperm.analysis.fit.Beat of the command line (um converted with --length-um)."""
    from sperm.analysis.fit import Beat

    length = _number(args, "length_um", "--length-um")
    if length is not None and length <= 0:
        raise ParameterError(f"--length-um = {length:g} must be > 0 (um)")
    values = {"frequency": _number(args, "frequency", "--frequency"),
              "tau0": parse_float(args.tau0, "--tau0")}
    for name in ("amplitude", "speed"):
        values[name] = _number(args, name, f"--{name}")
        um = _number(args, f"{name}_um", f"--{name}-um")
        if um is not None:
            if length is None:
                raise ParameterError(f"--{name}-um needs --length-um (the flagellum's length)")
            values[name] = um / length
    for name in ("frequency", "amplitude", "speed"):
        err = _number(args, f"{name}_err", f"--{name}-err")
        if err is not None and name != "frequency" and getattr(args, f"{name}_um") is not None:
            err /= length
        values[f"{name}_err"] = err
    for key, value in values.items():
        strict = key != "speed"  # a cell may not swim; every other value is > 0
        if value is not None and (value < 0 or (strict and value == 0)):
            raise ParameterError(f"--{key.replace('_', '-')} = {value:g} must be "
                                 f"{'> 0' if strict else '>= 0'}")
    return Beat(**values)


def run(args: argparse.Namespace) -> int:
    from sperm.analysis.fit import fit_map, load_map

    beat = beat_of(args)
    workers = parse_count(args.workers, "--workers", 1)
    beat_map = load_map(args.map)
    result = fit_map(beat, beat_map)
    if args.refine and result.reachable:
        from sperm.refine import RefineError, refine

        try:
            if args.out is None:
                with tempfile.TemporaryDirectory(prefix="sperm-fit-") as out:
                    result = refine(beat, result, beat_map, out=out, workers=workers,
                                    scheduler=args.scheduler, progress=not args.json)
                    result = _forget_runs(result)
            else:
                result = refine(beat, result, beat_map, out=args.out, workers=workers,
                                scheduler=args.scheduler, progress=not args.json)
        except RefineError as err:
            print(f"sperm fit: refinement stopped: {err}; the first guess stands",
                  file=sys.stderr)
    print(json.dumps(result.to_dict(), indent=2) if args.json else result.table())
    return 0 if result.reachable else 1


def _forget_runs(result):
    from dataclasses import replace

    return replace(result, runs=())
