"""``sperm hysteresis``: the loop of the beat against mu_a, walked up then down (Fig. 5).

    sperm hysteresis --Sp 4 --mu-a 6000:16000:1000 --beats 6 --out DIR [--json]
                     [--transient 8] [--max-time 80] [--from FILE[:TIME]] [--track P]
                     [--tau0 0.04]
                     [--workers 2 | --scheduler tcp://host:8786] [--retries 2]
                     [any option of sperm run but --Sp, --mu-a, -o and the ramp]

Each point continues from the final state of the one before (sperm.hysteresis);
DIR keeps every point's run file (Sp4_up_mu_a_06000.nc, ...) and DIR/loop.nc,
the metrics over (branch, mu_a) (and Sp if several; frequency_hz at --tau0), whose
``command`` attribute is this command with every parameter explicit. With --from the first point
starts from that record, whose parameters are then the defaults. Run the same
command again to finish an interrupted loop: finished points are kept, a partly
written one is resumed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from sperm.cli._args import parse_float, parse_list, parse_origin
from sperm.cli.run import (
    add_cluster_options,
    add_param_options,
    add_run_options,
    add_tau0_option,
    cluster_options,
    command_line,
    flush_every,
    option_list,
    option_value,
    params_fields,
    parse_count,
    tau0_of,
)

#: the columns of the loop table (--json and the printed table)
COLUMNS = ("Sp", "branch", "mu_a", "status", "amplitude", "concavity", "mode", "frequency",
           "frequency_hz", "speed", "head_rotation", "wave_number", "pca_variance", "n_beats",
           "drift", "t_reached", "error")


def add_parser(subparsers) -> None:
    """Register ``sperm hysteresis`` (see sperm.cli)."""
    p = subparsers.add_parser(
        "hysteresis", help="walk mu_a up then down, each point from the last one's state",
        description="Trace the beat against mu_a: walk the --mu-a values up, each point "
        "continued from the final state of the one before, then back down from the top. "
        "Each point discards --transient, then runs until --beats whole beats are analysed "
        "(at most --max-time). Lists are a,b,c or start:stop:step.",
    )
    p.add_argument("--Sp", required=True, help="sperm number(s), e.g. 4 or 2,4,6 (in parallel)")
    p.add_argument("--mu-a", dest="mu_a", required=True,
                   help="activities of the loop, e.g. 6000:16000:1000 (at least 2)")
    p.add_argument("--beats", default="6", help="whole beats analysed per point, >= 1")
    p.add_argument("--out", required=True, help="directory of the run files and loop.nc")
    p.add_argument("--transient", default="8", help="time discarded per point (tau0), >= 0")
    p.add_argument("--max-time", dest="max_time", default="80",
                   help="longest run of one point (tau0), > --transient")
    p.add_argument("--from", dest="origin", default=None, metavar="FILE[:TIME]",
                   help="the first point starts from this record (default: rest)")
    p.add_argument("--track", default=None,
                   help="the point whose path is analysed (sperm analyze --track)")
    p.add_argument("--json", action="store_true", help="print the loop table as JSON")
    add_tau0_option(p)
    add_cluster_options(p)
    add_param_options(p)
    add_run_options(p)
    p.set_defaults(func=run)


def rows(ds) -> list[dict]:
    """The loop table: one dict per (Sp, branch, mu_a), NaN as None."""
    if "Sp" not in ds.dims:
        ds = ds.expand_dims("Sp")
    out = []
    for sp in ds.Sp.values:
        for branch in ds.branch.values:
            for mu in ds.mu_a.values:
                point = ds.sel(Sp=sp, branch=branch, mu_a=mu)
                row = {"Sp": float(sp), "branch": str(branch), "mu_a": float(mu)}
                for key in COLUMNS[3:]:
                    value = point[key].item()
                    if isinstance(value, float) and not math.isfinite(value):
                        value = None
                    row[key] = value
                out.append(row)
    return out


def table(records: list[dict]) -> str:
    """The loop table as aligned text."""
    shown = [c for c in COLUMNS if c != "error"]
    lines = ["  ".join(f"{c:>12}" for c in shown)]
    for row in records:
        cells = []
        for c in shown:
            value = row[c]
            cells.append(f"{'-' if value is None else value:>12}" if isinstance(value, str)
                         or value is None else f"{value:>12.5g}")
        lines.append("  ".join(cells))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from sperm.hysteresis import DRIFT_WARN, LOOP_NAME, RAMP_FIELDS
    from sperm.io import state_at
    from sperm.params import ParameterError

    fields: dict = {}
    start = None
    if args.origin is not None:
        start = parse_origin(args.origin)
        origin = state_at(*start).params.to_dict()
        fields.update({k: v for k, v in origin.items()
                       if k not in ("Sp", "mu_a", *RAMP_FIELDS)})
    given = params_fields(args)
    ramp = sorted(set(RAMP_FIELDS) & set(given))
    if ramp:
        raise ParameterError(f"--{ramp[0].replace('_', '-')}: the loop sets mu_a itself, "
                             f"point by point (no ramp)")
    fields.update(given)
    try:
        ds = _loop(args, fields, start)
    except KeyboardInterrupt:
        print(f"sperm hysteresis: interrupted; the finished points and the flushed records "
              f"are kept in {args.out}: run the same command again to continue",
              file=sys.stderr)
        return 130
    records = rows(ds)
    if args.json:
        print(json.dumps(records, indent=2))
        return 0
    print(table(records))
    failed = [r for r in records if r["status"] != "ok"]
    print(f"{args.out}/{LOOP_NAME}: {len(records)} points, {len(records) - len(failed)} ok")
    for r in failed:
        print(f"  Sp = {r['Sp']:g}, {r['branch']}, mu_a = {r['mu_a']:g}: {r['status']}: "
              f"{r['error']}")
    top = max(r["mu_a"] for r in records)  # the down branch's top point is the up one's run
    unsettled = [r for r in records if r["drift"] is not None and abs(r["drift"]) > DRIFT_WARN
                 and not (r["branch"] == "down" and r["mu_a"] == top)]
    for r in unsettled:
        print(f"  Sp = {r['Sp']:g}, {r['branch']}, mu_a = {r['mu_a']:g}: not settled: the "
              f"amplitude changed by {100 * r['drift']:+.2g} % across the beats analysed; "
              f"its metrics hold a transient (a longer --transient settles it)")
    return 0


def _loop(args: argparse.Namespace, fields: dict, start):
    """sperm.hysteresis.hysteresis with the command line's options."""
    from sperm.hysteresis import RAMP_FIELDS, hysteresis
    from sperm.params import Params

    sp, mu_a = parse_list(args.Sp, "--Sp"), parse_list(args.mu_a, "--mu-a")
    beats = parse_count(args.beats, "--beats", 1)
    transient = parse_float(args.transient, "--transient")
    max_time = parse_float(args.max_time, "--max-time")
    tau0 = tau0_of(args)
    origin = None if start is None else start[0] if start[1] is None else \
        f"{start[0]}:{option_value(start[1])}"
    command = command_line("hysteresis", [
        ("--Sp", option_list(sp)), ("--mu-a", option_list(mu_a)), ("--beats", beats),
        ("--transient", transient), ("--max-time", max_time), ("--from", origin),
        ("--track", args.track), ("--tau0", tau0), ("--out", args.out)],
        Params.from_dict({**fields, "Sp": 1.0, "mu_a": 1.0}), skip=RAMP_FIELDS)
    return hysteresis(
        sp,
        mu_a,
        out=args.out,
        params=fields,
        beats=beats,
        transient=transient,
        max_time=max_time,
        start=start,
        tau0=tau0,
        command=command,
        track=args.track,
        **cluster_options(args),
        flush_every=flush_every(args),
        progress=args.progress,
    )
