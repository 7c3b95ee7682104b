"""``sperm sweep``: every (Sp, mu_a) combination as its own run, on dask (docs/model.md §12.4).

    sperm sweep --Sp 2,4,6,8 --mu-a 2000:14000:2000 --t-end 40 --out DIR [--tau0 0.04]
                [--workers 2 | --scheduler tcp://host:8786] [--retries 2]
                [any option of sperm run but --Sp, --mu-a, -o]

Writes DIR/<Sp..._mu_a...>.nc per run and DIR/summary.nc (sperm.analyze metrics
over (Sp, mu_a), with status and error per run, the frequencies in Hz at --tau0;
its ``command`` attribute is this command with every parameter explicit). Run it again to finish an
interrupted sweep: complete runs are skipped, partial ones resumed.
"""

from __future__ import annotations

import argparse

from sperm.cli._args import parse_list
from sperm.cli.run import (
    add_cluster_options,
    add_param_options,
    add_run_options,
    add_tau0_option,
    cluster_options,
    command_line,
    flush_every,
    option_list,
    params_fields,
    t_end_of,
    tau0_of,
)


def add_parser(subparsers) -> None:
    """Register ``sperm sweep`` (see sperm.cli)."""
    p = subparsers.add_parser(
        "sweep", help="run a grid of (Sp, mu_a) on dask and summarise the beats",
        description="Run every (Sp, mu_a) combination to --t-end on a dask cluster (a local "
        "one by default), one run file each in --out, and write --out/summary.nc. Lists are "
        "a,b,c or start:stop:step (stop included when on the grid).",
    )
    p.add_argument("--Sp", required=True, help="sperm numbers, e.g. 2,4,6,8")
    p.add_argument("--mu-a", dest="mu_a", required=True, help="activities, e.g. 2000:14000:2000")
    p.add_argument("--t-end", dest="t_end", required=True, help="end time of each run (tau0)")
    p.add_argument("--out", required=True, help="directory of the run files and summary.nc")
    add_tau0_option(p)
    add_cluster_options(p)
    add_param_options(p)
    add_run_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sperm.params import Params
    from sperm.sweeps import SUMMARY_NAME, sweep

    sp, mu_a = parse_list(args.Sp, "--Sp"), parse_list(args.mu_a, "--mu-a")
    t_end, tau0, fields = t_end_of(args), tau0_of(args), params_fields(args)
    command = command_line("sweep", [
        ("--Sp", option_list(sp)), ("--mu-a", option_list(mu_a)),
        ("--t-end", t_end), ("--tau0", tau0), ("--out", args.out)],
        Params.from_dict({**fields, "Sp": 1.0, "mu_a": 1.0}))
    ds = sweep(
        sp,
        mu_a,
        t_end=t_end,
        out=args.out,
        params=fields,
        **cluster_options(args),
        flush_every=flush_every(args),
        progress=args.progress,
        tau0=tau0,
        command=command,
    )
    status = ds.status.values.ravel()
    failed = int((status == "failed").sum())
    print(f"{args.out}/{SUMMARY_NAME}: {status.size} runs, {status.size - failed} ok, "
          f"{failed} failed")
    if failed:
        errors = ds.error.values.ravel()
        sp, mu = (ds[d].values for d in ("Sp", "mu_a"))
        for k in [k for k in range(status.size) if status[k] == "failed"]:
            i, j = divmod(k, mu.size)
            print(f"  Sp = {sp[i]:g}, mu_a = {mu[j]:g}: {errors[k]}")
    return 0
