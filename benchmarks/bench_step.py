"""Time per step of the coupled swimmer, with a breakdown, against the machine's floor.

    /work/venv/bin/python benchmarks/bench_step.py [--nf 101 --nh 320] [--steps 300]

For each configuration: the time of one SBDF2 step of the free nonlocal swimmer
(docs/model.md sections 7, 8) and of its parts, and the floor that each part's
operation count implies at the machine's measured rates (a dense float64
matrix-vector product for A_hh^-1, and the serial Stokeslet kernel's pairs per
second from flowviz.base.kernels):

- border rows: 3 Stokeslet sums (Nf targets x Nh sources) for the functionals q_k;
- banded LU: assembly, dgbtrf and the Schur complement of the 3 border unknowns;
- head traction: 1 Stokeslet sum (Nh x Nf) and one product with A_hh^-1 (3Nh x 3Nh);
- non-local K: 1 Stokeslet sum (Nf x Nf) and the self terms;
- head on flagellum: single layer at Nf targets (regular rule of q points per element,
  Nf q Nh pairs in the floor; near rules by the junction extra);
- kinetics: the implicit motor update.

``--beats T0 T1`` also times the paper's Sp = 4, mu_a = 5820 case at the given
resolution with the default adaptive steps (docs/model.md §8.6) from t = T0
(reached first, untimed) to T1, and reports the wall time per beat (period
2.90 at Nf = 101), the accepted and rejected steps, and the same span with
fixed steps dt = 1e-3 for comparison.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from flowviz.base.kernels import stokeslet_sum
from flowviz.quadrature import HEAD_RULE, triangle_rule
from sperm import Params
from sperm.hydro import slender
from sperm.hydro.coupling import _matvec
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
    p = Params(Sp=4, mu_a=5820, Nf=nf, Nh=nh, perturbation=0.3)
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
        "border rows (3 Stokeslet sums)": lambda: sw._border_rows(
            sol.phi, sol.phi_s, sol.t, sol.n, sol.x, sol.x0),
        "banded LU + Schur (incl. border rows)": lambda: sw.system(
            phi, n_plus, n_minus, x0, gamma=2 * p.dt / 3),
        "right-hand side + solve": lambda: sw.solve_system(system, lag, phi),
        "head traction (sum + A^-1 product)": lambda: sw.head_traction(sol),
        "non-local K": lambda: slender.nonlocal_operator(sol.x, sol.phi, sol.f_flagellum),
        "head on flagellum (single layer)": lambda: sw.head.single_layer(
            xb, f_hb, parallel=False),
        "kinetics (implicit motors)": lambda: sw._motor_rate(n_plus, 1, sol.phi_dot, 1e-3),
    }
    t_step = _best(sim.stepper.step, max(3, steps // 3))
    print(f"\nNf = {nf}, Nh = {nh}: {1e3 * t_step:.3f} ms per step, {1 / t_step:.0f} steps/s")
    for name, fn in parts.items():
        print(f"  {name:40s} {1e3 * _best(fn, reps):8.3f} ms")

    # floors from measured machine rates
    a_inv = sw.coupling.A_inv
    vec = np.ones(a_inv.shape[1])
    t_matvec = _best(lambda: _matvec(a_inv, vec), reps)
    big = np.random.default_rng(0).standard_normal((2000, 3))
    t_pairs = _best(lambda: stokeslet_sum(big, big, big, parallel=False), 3) / 2000**2
    q = triangle_rule(HEAD_RULE)[1].shape[0]
    # border rows 3 Nf Nh, head traction Nh Nf, K Nf^2, head on flagellum Nf q Nh
    pairs = 3 * nf * nh + nh * nf + nf * nf + nf * q * nh
    floor = pairs * t_pairs + t_matvec
    print(f"  floor: {pairs} Stokeslet pairs at {1e9 * t_pairs:.2f} ns + A^-1 product "
          f"{1e3 * t_matvec:.3f} ms (3Nh = {3 * nh}) = {1e3 * floor:.3f} ms; "
          f"step / floor = {t_step / floor:.1f} (the single layer's near rules are extra)")


def bench_beats(nf: int, nh: int, t0: float, t1: float, period: float = 2.90) -> None:
    """Wall time per beat of Sp = 4, mu_a = 5820 over [t0, t1], adaptive and fixed steps."""
    for tol in (Params(Sp=4, mu_a=5820).tol, 0.0):
        p = Params(Sp=4, mu_a=5820, Nf=nf, Nh=nh, perturbation=0.1, tol=tol)
        sim = Simulation(p, progress=False)
        try:
            sim.run(t0)
            steps, rejected = sim.step_count, sim.stepper.n_rejected
            start = time.perf_counter()
            sim.run(t1)
        except SimulationError as err:
            print(f"  tol = {tol:g}: {err}")
            continue
        wall = time.perf_counter() - start
        beats = (t1 - t0) / period
        n_acc = sim.step_count - steps
        n_rej = sim.stepper.n_rejected - rejected
        print(f"  tol = {tol:g}: {wall / beats:.2f} s per beat ({n_acc / beats:.0f} steps + "
              f"{n_rej / beats:.0f} rejected per beat, {1e3 * wall / (n_acc + n_rej):.3f} ms "
              f"per solve)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nf", type=int, nargs="*", default=[101, 201])
    parser.add_argument("--nh", type=int, nargs="*", default=[320, 1280])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--beats", type=float, nargs=2, metavar=("T0", "T1"), default=None,
                        help="also time [T0, T1] of the Sp = 4, mu_a = 5820 run (e.g. 6 12)")
    args = parser.parse_args()
    for nf, nh in zip(args.nf, args.nh, strict=True):
        bench(nf, nh, args.steps)
        if args.beats is not None:
            bench_beats(nf, nh, *args.beats)


if __name__ == "__main__":
    main()
