"""H10 of docs/model.md §15.8: the Sp = 4 loop with a first-order split of the motors.

    PYTHONPATH=. python benchmarks/split_motor_loop.py split|unsplit [--dt 5e-4]

The 2019 code advanced the motor kinetics on their own, by implicit Euler. Here the
motors of every step use the previous step's sliding rate dDelta/dt ("split": a
Swimmer whose ``rate`` keeps the last step's rate; fixed steps, so that every rate
call is a step), or this step's as the package does ("unsplit"), everything else
SBDF2 at fixed dt. The loop walks mu_a = 8000..13000 up and back down, every point
20 tau0 from the previous point's last record (Nf = 61, Nh = 80), analysed over its
last 12 tau0 (sperm.analyze); one JSON line per point. An experiment, not a package
option: the split exists only in this script.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import sperm
import sperm.simulation as simulation
from sperm.analysis import analyze
from sperm.swimmer import Swimmer

MU_A = (8000, 9000, 10000, 11000, 12000, 13000)
POINT, WINDOW = 20.0, 12.0  # tau0 per point, and the analysed end of it


class SplitMotorSwimmer(Swimmer):
    """The motors on the previous step's dDelta/dt (fixed steps only)."""

    _previous = None

    def rate(self, y_star, y_expl, h, lag):
        nf = self.nf
        phi, n_plus, n_minus, x0 = self.unpack(y_star)
        u_d, border = self.split_lag(lag)
        sol = self.solve_system(self.system(phi, n_plus, n_minus, x0, gamma=h, border=border),
                                u_d, y_expl[:nf])
        delta_dot = sol.phi_dot - sol.phi_dot[0]
        lagged = delta_dot if self._previous is None else self._previous
        self._previous = delta_dot
        ndot = self.motor_rates(np.stack((y_expl[nf:2 * nf], y_expl[2 * nf:3 * nf])), lagged, h)
        self.last_solution = sol
        self.last_powers = self.step_powers(sol, n_plus, n_minus, y_expl[:nf] + h * sol.phi_dot)
        ydot = self.pack(sol.phi_dot, ndot[0], ndot[1], sol.base_velocity)
        return ydot, lambda: self.lag_of(sol, self.disturbance(sol, self.head_traction(sol,
                                                                                       "single")))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("variant", choices=("split", "unsplit"))
    parser.add_argument("--dt", type=float, default=5e-4)
    args = parser.parse_args()
    if args.variant == "split":
        simulation.Swimmer = SplitMotorSwimmer  # the Simulation builds this class
    base = sperm.Params(Sp=4, mu_a=MU_A[0], Nf=61, Nh=80, tol=0.0, dt=args.dt,
                        save_every=max(1, round(5e-3 / args.dt)))
    state = None
    for branch, values in (("up", MU_A), ("down", MU_A[::-1])):
        for mu_a in values:
            start = time.time()
            sim = simulation.Simulation(base.replace(mu_a=float(mu_a)), initial=state,
                                        progress=False)
            ds = sim.run(POINT)
            summary = analyze(ds, transient=POINT - WINDOW)
            last = ds.isel(time=-1)
            state = {"phi": last.phi.values, "n_plus": last.n_plus.values,
                     "n_minus": last.n_minus.values, "x0": last.x.values[0]}
            row = {k: float(summary[k]) for k in ("amplitude", "concavity", "head_rotation",
                                                  "frequency", "speed")}
            row.update(branch=branch, mu_a=mu_a, wall=round(time.time() - start, 1))
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
