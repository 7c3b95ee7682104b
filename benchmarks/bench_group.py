"""Cost per beat of N bodies in one fluid against N times one body's, in one process.

    python benchmarks/bench_group.py [--n 1,2,4,8] [--beats 4] [--kinds clamped,free] \
        [--repeat 3] [--spacing-clamped 0.5] [--spacing-free 1.2] [--settle T] [--nf 41] \
        [--nh 80] [--json FILE]

Two kinds of group (sperm.group, docs/model.md §16), each of N = 1, 2, 4, 8 bodies on a
row across their axes (the bases at (0, k d, 0)), interacting from the start (t_on = 0):

- ``clamped``: the 2019 PRL's filaments at the package's reading of its parameters
  (Sp = 5.9049, mu_a = 11000, zeta 0.3, D 0, epsilon 0.004, clamped; as
  benchmarks/sync_spacing.py), spacing d = 0.5 L;
- ``free``: free swimmers of Sp = 4, mu_a = 5820 (mode 1), spacing 1.2 L, so that they do
  not touch in a short run (a contact stops the run; then increase ``--spacing-free``).

Each body starts from the last record of one body run alone from rest (untimed; 30
tau0 for the filament, as sync_spacing.py, 16 for the swimmer, or ``--settle``), so
that beats of the limit cycle are timed, not the growth from rest; the period T is
that run's (:func:`settled`). Before any timing a small mixed group (a filament and a
swimmer, interacting) runs a few steps so that numba's compilation is not timed. Then
each N runs ``--beats`` T, ``--repeat`` times from the same start (round-robin over
N), the fastest kept (the run call timed: the steps, the lag's evaluations, the
records; the construction, head assembly and initial lag apart; the steps are the
same in every repeat).

Per N it prints the wall time per tau0 and per beat, the ratio to N times the one-body
cost of the same process (the N = 1 row: the reference), the accepted and rejected
steps and the lag's evaluations (the N bodies share one adaptive step sequence, the max
of their error norms, so the count can change with N), the cost per solve (accepted +
rejected) against N times one body's, the shares of the time spent in
Group.cross_flows (the N^2 cross sums, flowviz.stokes.target_loops.serial_cross_sum,
taken at the lag's evaluations) and in Group.contact (the N(N-1)/2 pairs' contact
check, every sperm.simulation.CONTACT_EVERY steps), and the cost per solve without
both against N times one body's without its contact check. Also the CPU (lscpu's
model name, family, model) and the numba and numpy versions.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import time

import numba
import numpy as np

import sperm
from sperm.group import Body, GroupParams
from sperm.group_run import GroupSimulation
from sperm.simulation import SimulationError

#: the two kinds of group: (Params keywords, the row's default spacing in L, the tau0 of
#: the one-body run from rest that each group starts from: near the limit cycle)
KINDS = {
    "clamped": (dict(Sp=5.9049, mu_a=11000, base="clamped", zeta=0.3, D=0, epsilon=0.004),
                0.5, 30.0),
    "free": (dict(Sp=4, mu_a=5820), 1.2, 16.0),
}


def cpu_name() -> str:
    """lscpu's model name, CPU family and model, its widest vector extension and the
    number of CPUs (else platform.processor())."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return f"{platform.processor() or 'unknown'}, {os.cpu_count()} CPUs"
    info = dict(line.split(":", 1) for line in out.splitlines() if ":" in line)
    info = {k.strip().lower(): v.strip() for k, v in info.items()}
    flags = info.get("flags", "").split()
    vector = next((v for f, v in (("avx512f", "AVX-512"), ("avx2", "AVX2")) if f in flags),
                  "no AVX2")
    return (f"{info.get('model name', platform.processor() or 'unknown')} (family "
            f"{info.get('cpu family', '?')}, model {info.get('model', '?')}, {vector}), "
            f"{os.cpu_count()} CPUs")


def warm_up(nf: int, nh: int) -> None:
    """Compile every path the timed runs take: a filament and a swimmer interacting."""
    clamped, free = (sperm.Params(Nf=nf, Nh=nh, **KINDS[k][0]) for k in ("clamped", "free"))
    group = GroupParams((Body(clamped), Body(free, (0.0, 2.0, 0.0))))
    GroupSimulation(group, progress=False).run(0.05)


def settled(p: sperm.Params, settle: float):
    """One body alone for ``settle`` tau0 from rest: (its last state in its own frame, T),
    T the mean interval between the upward crossings of the mean by the bend angle
    phi(1/2) - phi(0) over the run's second half."""
    ds = sperm.simulate(p, settle, progress=False)
    t, phi = ds.time.values, ds.phi.values
    late = t >= settle / 2
    bend = phi[late, p.Nf // 2] - phi[late, 0]
    b = bend - bend.mean()
    up = t[late][1:][(b[:-1] < 0) & (b[1:] >= 0)]
    if up.size < 3:
        raise SystemExit(f"{p.base} body: fewer than two beats in t = {settle / 2:g}.."
                         f"{settle:g}; raise --settle")
    period = float(np.diff(up).mean())
    state = {k: ds[k].values[-1] for k in ("phi", "n_plus", "n_minus")}
    return state, period


def time_group(p: sperm.Params, state: dict, n: int, spacing: float, span: float) -> dict:
    """N bodies of ``p`` on a row at ``spacing``, all from ``state``, run for ``span``
    tau0: wall time, steps, lag evaluations and the time in Group.cross_flows."""
    group = GroupParams(tuple(Body(p, (0.0, k * spacing, 0.0), initial=state)
                              for k in range(n)), t_on=0.0)
    sim = GroupSimulation(group, progress=False)
    g = sim.swimmer
    spent = {"cross_flows": 0.0, "contact": 0.0}

    def timed(name):
        inner = getattr(g, name)

        def wrapper(*args):
            start = time.perf_counter()
            out = inner(*args)
            spent[name] += time.perf_counter() - start
            return out
        setattr(g, name, wrapper)

    timed("cross_flows")
    timed("contact")
    st = sim.stepper
    steps, rejected, lags = sim.step_count, st.n_rejected, st.n_lag_evaluations
    start = time.perf_counter()
    try:
        sim.run(sim.time + span)
    except SimulationError as err:
        raise SystemExit(f"N = {n} at spacing {spacing:g} L stopped: {err}; increase the "
                         f"spacing") from err
    wall = time.perf_counter() - start
    return {"n": n, "wall": wall, "steps": sim.step_count - steps,
            "rejected": st.n_rejected - rejected, "lags": st.n_lag_evaluations - lags,
            "cross": spent["cross_flows"], "contact": spent["contact"]}


def bench(kind: str, ns: list[int], beats: float, spacing: float, settle: float, nf: int,
          nh: int, repeat: int) -> list[dict]:
    """The rows of one kind: N = 1 first (the reference), then the others."""
    p = sperm.Params(Nf=nf, Nh=nh, **KINDS[kind][0])
    state, period = settled(p, settle)
    span = beats * period
    ns = sorted(set(ns) | {1})
    best: dict[int, dict] = {}
    for _ in range(repeat):  # round-robin, so that a slow spell of the machine hits every N
        for n in ns:
            r = time_group(p, state, n, spacing, span)
            if n not in best or r["wall"] < best[n]["wall"]:
                best[n] = r
    rows = [best[n] for n in ns]
    ref = rows[0]
    ref_solves = ref["steps"] + ref["rejected"]
    ref_solve = ref["wall"] / ref_solves
    ref_rest = (ref["wall"] - ref["contact"]) / ref_solves
    print(f"\n{kind}: Nf = {nf}, Nh = {nh}, spacing {spacing:g} L, period T = {period:.3f} "
          f"tau0, {beats:g} T = {span:.2f} tau0 timed per N, best of {repeat}")
    print(f"{'N':>2} {'s/tau0':>7} {'s/beat':>7} {'/(N*1)':>7} {'steps':>6} {'rej':>4} "
          f"{'lag ev':>6} {'ms/solve':>8} {'/(N*1)':>7} {'cross %':>7} {'contact %':>9} "
          f"{'rest /(N*1)':>11}")
    for r in rows:
        n, solves = r["n"], r["steps"] + r["rejected"]
        r.update(kind=kind, period=period, span=span, spacing=spacing,
                 ratio=r["wall"] / (n * ref["wall"]),
                 solve_ratio=r["wall"] / solves / (n * ref_solve),
                 rest_solve_ratio=(r["wall"] - r["cross"] - r["contact"]) / solves
                 / (n * ref_rest),
                 cross_share=r["cross"] / r["wall"], contact_share=r["contact"] / r["wall"])
        print(f"{n:2d} {r['wall'] / span:7.2f} {r['wall'] / beats:7.2f} {r['ratio']:7.2f} "
              f"{r['steps']:6d} {r['rejected']:4d} {r['lags']:6d} "
              f"{1e3 * r['wall'] / solves:8.3f} {r['solve_ratio']:7.2f} "
              f"{100 * r['cross_share']:7.1f} {100 * r['contact_share']:9.1f} "
              f"{r['rest_solve_ratio']:11.2f}", flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", default="1,2,4,8", help="numbers of bodies (1 is always run)")
    ap.add_argument("--beats", type=float, default=4.0, help="beats timed per N")
    ap.add_argument("--repeat", type=int, default=3, help="runs per N, the fastest kept")
    ap.add_argument("--kinds", default="clamped,free", help="clamped, free or both")
    ap.add_argument("--spacing-clamped", type=float, default=KINDS["clamped"][1],
                    help="the filaments' spacing on their row (L)")
    ap.add_argument("--spacing-free", type=float, default=KINDS["free"][1],
                    help="the swimmers' spacing on their row (L)")
    ap.add_argument("--settle", type=float, default=None,
                    help="tau0 of the one-body run each group starts from (untimed; "
                    "default 30 for clamped, 16 for free)")
    ap.add_argument("--nf", type=int, default=41)
    ap.add_argument("--nh", type=int, default=80)
    ap.add_argument("--json", default=None, help="write the rows to this file")
    args = ap.parse_args()
    ns = [int(v) for v in args.n.split(",")]
    kinds = args.kinds.split(",")
    for kind in kinds:
        if kind not in KINDS:
            ap.error(f"--kinds: {kind!r} is not one of {sorted(KINDS)}")
    if args.repeat < 1:
        ap.error(f"--repeat: {args.repeat}; must be >= 1")
    if min(ns) < 1:
        ap.error(f"--n: {min(ns)} bodies; N must be >= 1")
    cpu = cpu_name()
    print(f"CPU: {cpu}; numba {numba.__version__}, numpy {np.__version__}; "
          f"NUMBA_NUM_THREADS {numba.config.NUMBA_NUM_THREADS}")
    warm_up(args.nf, args.nh)
    spacing = {"clamped": args.spacing_clamped, "free": args.spacing_free}
    rows = []
    for kind in kinds:
        settle = KINDS[kind][2] if args.settle is None else args.settle
        rows += bench(kind, ns, args.beats, spacing[kind], settle, args.nf, args.nh,
                      args.repeat)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"cpu": cpu, "numba": numba.__version__, "numpy": np.__version__,
                       "rows": rows}, fh, indent=1)


if __name__ == "__main__":
    main()
