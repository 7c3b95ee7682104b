"""Time per step of the coupled swimmer, with a breakdown, against the machine's floor.

    python benchmarks/bench_step.py [--nf 101 --nh 320] [--steps 300] [--beats 2]

For each configuration: the time of one step (the default scheme) of the free nonlocal swimmer
(docs/model.md sections 7, 8) and of its parts, and the floor that each part's
operation count implies at the machine's measured rates (the dense matrix-vector
product with A_hh^-1's float32 copy, summed in float64, as the step applies it, and
the serial Stokeslet kernel's pairs per second from flowviz.stokes.sums):

- border rows: 3 Stokeslet sums ((Nf + Q) targets x Nh sources: the grid points and the
  junction rule's Q = 36 graded points of the first panel) for the functionals q_k, in
  one pass (flowviz.stokes.sums.stokeslet_sum3; the floor counts them as 3 sums);
- banded LU: assembly, dgbtrf and the Schur complement of the 3 border unknowns;
- head traction: 1 Stokeslet sum (Nh x (Nf + Q)) and one product with A_hh^-1 (3Nh x 3Nh, or
  its mirror-reduced form, about 3Nh/2 x 3Nh/2, sperm.hydro.coupling.mirror_plan);
- non-local K: 1 Stokeslet sum (Nf x Nf) and the self terms;
- head on flagellum: single layer at Nf targets (regular rule of q points per element,
  Params.disturbance_rule, Nf q Nh pairs in the floor; near rules by the junction extra);
- kinetics: the implicit motor update.

``--beats N`` also times N beats of three cases at the given resolution and the
default adaptive steps (docs/model.md §8.6), each after its transient from rest
(records in memory; ``--run-file`` writes them to a run file, as a sweep does;
``--concurrent`` runs each case in 2 processes at once, as a sweep's 2 workers share
the machine, instead of alone):
Sp = 4 at mu_a = 5820 (mode 1), Sp = 4 at 11928 (mode 2) and Sp = 8 at 4000. It
prints seconds, accepted and rejected steps and evaluations of u^d per beat, and the
projected wall time of a 12 Sp x 15 mu_a x 20-beat map on 2 workers. ``--tol``, ``--dt``,
``--scheme``, ``--lag-interval``, ``--lag-tol`` and ``--save-every`` change those
Params fields for the cases.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from flowviz.stokes.quadrature import triangle_rule
from flowviz.stokes.sums import stokeslet_sum
from sperm import Params
from sperm.hydro import slender
from sperm.hydro.coupling import _matvec
from sperm.params import LAG_INTERVAL_DEFAULT
from sperm.simulation import Simulation, SimulationError


def _best(fn, repeat: int) -> float:
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(repeat):
            fn()
        best = min(best, (time.perf_counter() - t0) / repeat)
    return best


def bench(nf: int, nh: int, steps: int) -> None:
    """One step with u^d evaluated (lag_interval = 0) and its parts, against the floor;
    then the mean step at the default multirate lag (docs/model.md §8.7)."""
    p = Params(Sp=4, mu_a=5820, Nf=nf, Nh=nh, perturbation=0.3, lag_interval=0.0)
    sim = Simulation(p, progress=False)
    sim.run(50 * p.dt)  # compile and leave the straight state
    sw = sim.swimmer
    y, lag = sim.stepper.y, sim.stepper.lag
    phi, n_plus, n_minus, x0 = sw.unpack(y)
    system = sw.system(phi, n_plus, n_minus, x0, gamma=2 * p.dt / 3)
    sol = sw.solve_system(system, lag, phi)
    f_hb = sw.head_traction(sol)
    xb = (sol.x - sol.x0) @ sol.rotation + sw.junction
    reps = max(5, 2000 // nf)

    parts = {
        "border weights (3 fields, one Stokeslet pass)": lambda: sw.coupling.border_weights(
            sol.rotation, sol.t, sol.n, sol.x, sol.x0, sw.w),
        "banded LU + Schur (incl. border rows)": lambda: sw.system(
            phi, n_plus, n_minus, x0, gamma=2 * p.dt / 3),
        "right-hand side + solve": lambda: sw.solve_system(system, lag, phi),
        "head traction (sum + A^-1 product)": lambda: sw.head_traction(sol, "single"),
        "non-local K": lambda: slender.nonlocal_operator(sol.x, sol.phi, sol.f_flagellum),
        "head on flagellum (single layer)": lambda: sw.head.single_layer(
            xb, f_hb, parallel=False, rule=p.disturbance_rule),
        "kinetics (implicit motors)": lambda: sw.motor_rates(
            np.stack((n_plus, n_minus)), sol.phi_dot - sol.phi_dot[0], 1e-3),
    }
    t_step = _best(sim.stepper.step, max(3, steps // 3))
    multirate = Simulation(p.replace(lag_interval=LAG_INTERVAL_DEFAULT), progress=False)
    multirate.run(50 * p.dt)
    t_multirate = _best(multirate.stepper.step, max(3, steps // 3))
    print(f"\nNf = {nf}, Nh = {nh}: {1e3 * t_step:.3f} ms per step with u^d, "
          f"{1e3 * t_multirate:.3f} ms per step at the default lag (lag_interval "
          f"{multirate.params.lag_interval:g}, lag_tol {multirate.params.lag_tol:g}; "
          f"dt = {p.dt:g})")
    for name, fn in parts.items():
        print(f"  {name:40s} {1e3 * _best(fn, reps):8.3f} ms")

    # floors from measured machine rates
    # the product the step applies (float32, float64 sums): the mirror-reduced B of
    # sperm.hydro.coupling.mirror_plan where the head is symmetric, else A_hh^-1
    reduced = sw.coupling.mirror["single"][0]
    a_inv = reduced if reduced.size else sw.coupling.A_inv32
    vec = np.ones(a_inv.shape[1])
    t_matvec = _best(lambda: _matvec(a_inv, vec), reps)
    big = np.random.default_rng(0).standard_normal((2000, 3))
    t_pairs = _best(lambda: stokeslet_sum(big, big, big, parallel=False), 3) / 2000**2
    q = triangle_rule(p.disturbance_rule)[1].shape[0]  # the regular rule of u^d's head part
    # the junction rule's points: the Nf nodes and the first panel's Q graded points
    # (sperm.hydro.coupling.JunctionRule), the sources of A_hf and the targets of its adjoint
    nq = nf + sw.junction_rule.panel_sigma.shape[0]
    # border rows 3 (Nf + Q) Nh, head traction Nh (Nf + Q), K Nf^2, head on flagellum Nf q Nh
    pairs = 3 * nq * nh + nh * nq + nf * nf + nf * q * nh
    floor = pairs * t_pairs + t_matvec
    print(f"  floor: {pairs} Stokeslet pairs at {1e9 * t_pairs:.2f} ns + A^-1 product "
          f"{1e3 * t_matvec:.3f} ms ({a_inv.shape[0]} x {a_inv.shape[1]}, 3Nh = {3 * nh}) = "
          f"{1e3 * floor:.3f} ms; "
          f"step / floor = {t_step / floor:.1f} (the single layer's near rules are extra)")


#: the three beats of ``--beats``: (label, Sp, mu_a, transient from rest)
BEAT_CASES = (
    ("Sp = 4, mode 1", 4.0, 5820.0, 12.0),
    ("Sp = 4, mode 2", 4.0, 11928.0, 16.0),
    ("Sp = 8", 8.0, 4000.0, 12.0),
)
#: the time (tau0) after the transient from which each case's period is measured
PERIOD_WINDOW = 8.0
#: the map whose wall time ``--beats`` projects: Sp values x mu_a values x beats per point
MAP_SHAPE = (12, 15, 20)


def _time_case(sp: float, mu_a: float, transient: float, nf: int, nh: int, beats: float,
               output, fields: dict, barrier=None):
    """One case of :func:`bench_beats`: its transient and period window (untimed), then
    ``beats`` beats timed (after ``barrier``, if given, so that concurrent copies time
    the same stretch). Returns (period, wall, accepted, rejected, u^d evaluations) or
    the error's message."""
    from sperm.analysis import analyze

    p = Params(Sp=sp, mu_a=mu_a, Nf=nf, Nh=nh, **fields)
    sim = Simulation(p, output=output, progress=False)
    try:
        sim.run(transient)
        ds = sim.run(transient + PERIOD_WINDOW)  # the period, from two or more beats
        period = float(analyze(ds, transient=transient)["period"])
        if not np.isfinite(period):
            return f"not oscillating by t = {transient + PERIOD_WINDOW:g}"
        steps, rejected = sim.step_count, sim.stepper.n_rejected
        evaluations = sim.stepper.n_lag_evaluations
        if barrier is not None:
            barrier.wait()
        start = time.perf_counter()
        sim.run(sim.time + beats * period)
    except SimulationError as err:
        return str(err)
    wall = time.perf_counter() - start
    return (period, wall, sim.step_count - steps, sim.stepper.n_rejected - rejected,
            sim.stepper.n_lag_evaluations - evaluations)


def bench_beats(nf: int, nh: int, beats: float, workers: int = 2, run_file: bool = False,
                concurrent: bool = False, **fields) -> None:
    """Seconds and steps per beat of BEAT_CASES at the defaults (docs/model.md §8.6).

    Each case runs from rest through its transient (untimed), then ``beats`` beats
    of its own period (timed); the period is the analysis' own (sperm.analysis).
    The projected wall time is that of a map of MAP_SHAPE (Sp x mu_a x beats, the
    transients not counted) at this case's cost per beat on ``workers`` workers:
    measured alone, the other cores idle, or with ``concurrent`` in ``workers``
    processes at once, as a sweep's workers share the machine (its caches and memory),
    their mean per beat. The records are kept in memory, or with ``run_file`` written to
    a run file in a temporary directory, as a sweep writes them (its compression and
    flushes; each ``run`` call reopens the file, which copies it once for its shadow).
    """
    import tempfile
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import Manager, get_context
    from pathlib import Path

    n_sp, n_mu, n_beats = MAP_SHAPE
    where = "with a run file" if run_file else "records in memory"
    if concurrent:
        where += f", {workers} at once"
    scratch = tempfile.TemporaryDirectory() if run_file else None

    def output(sp, mu_a, k):
        return None if scratch is None else Path(scratch.name) / f"Sp{sp:g}_{mu_a:g}_{k}.nc"

    for label, sp, mu_a, transient in BEAT_CASES:
        if concurrent:
            with Manager() as manager, ProcessPoolExecutor(
                    workers, mp_context=get_context("spawn")) as pool:
                barrier = manager.Barrier(workers)
                results = list(pool.map(
                    _time_case, *zip(*[(sp, mu_a, transient, nf, nh, beats,
                                        output(sp, mu_a, k), fields, barrier)
                                       for k in range(workers)], strict=True)))
        else:
            results = [_time_case(sp, mu_a, transient, nf, nh, beats, output(sp, mu_a, 0),
                                  fields)]
        errors = [r for r in results if isinstance(r, str)]
        if errors:
            print(f"  {label}: {errors[0]}")
            continue
        period = results[0][0]
        wall, n_acc, n_rej, n_lag = (np.mean([r[i] for r in results]) / beats
                                     for i in range(1, 5))
        projected = n_sp * n_mu * n_beats * wall / workers
        print(f"  {label} (mu_a = {mu_a:g}, period {period:.3f}): {wall:.2f} s per beat "
              f"({where}), {n_acc:.0f} steps + {n_rej:.0f} rejected and {n_lag:.0f} u^d "
              f"evaluations per beat, "
              f"{1e3 * wall / (n_acc + n_rej):.3f} ms per solve; a "
              f"{n_sp} x {n_mu} x {n_beats}-beat map: {projected / 3600:.2f} h on {workers} "
              f"workers")
    if scratch is not None:
        scratch.cleanup()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nf", type=int, nargs="*", default=[101, 201])
    parser.add_argument("--nh", type=int, nargs="*", default=[320, 1280])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--beats", type=float, default=None, metavar="N",
                        help="also time N beats of each of the three BEAT_CASES (e.g. 2)")
    parser.add_argument("--tol", type=float, default=None, help="Params.tol of --beats")
    parser.add_argument("--dt", type=float, default=None, help="Params.dt of --beats")
    parser.add_argument("--scheme", default=None, help="Params.scheme of --beats")
    parser.add_argument("--lag-interval", type=float, default=None,
                        help="Params.lag_interval of --beats (0: u^d after every step)")
    parser.add_argument("--lag-tol", type=float, default=None,
                        help="Params.lag_tol of --beats (0: fixed intervals lag_interval)")
    parser.add_argument("--save-every", type=int, default=None,
                        help="Params.save_every of --beats")
    parser.add_argument("--run-file", action="store_true",
                        help="--beats write their records to a run file, as a sweep does")
    parser.add_argument("--concurrent", action="store_true",
                        help="--beats run each case in 2 processes at once, as a sweep's 2 "
                        "workers share the machine")
    args = parser.parse_args()
    for nf, nh in zip(args.nf, args.nh, strict=True):
        bench(nf, nh, args.steps)
        if args.beats is not None:
            fields = {k: v for k, v in (("tol", args.tol), ("dt", args.dt),
                                        ("scheme", args.scheme),
                                        ("lag_interval", args.lag_interval),
                                        ("lag_tol", args.lag_tol),
                                        ("save_every", args.save_every)) if v is not None}
            bench_beats(nf, nh, args.beats, run_file=args.run_file,
                        concurrent=args.concurrent, **fields)


if __name__ == "__main__":
    main()
