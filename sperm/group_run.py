"""The run loop of several bodies in one fluid: sperm.simulation's loop over a Group.

:class:`GroupSimulation` is sperm.simulation.Simulation with the stepper's problem a
sperm.group.Group: the same save times, adaptive steps, multirate lag, checks, run
file and checkpoint (docs/model.md §8, §12, §16), with a ``body`` axis on every
per-body record and work (docs/dataset.md, "Several bodies").
"""

from __future__ import annotations

import numpy as np

from sperm.group import Group, GroupParams
from sperm.initial import DISTURBANCE_MAXITER, DISTURBANCE_TOL, initial_disturbance
from sperm.simulation import Simulation, _state_summary, regularise, released

__all__ = ["GroupSimulation", "simulate_group"]


class GroupSimulation(Simulation):
    """Run the bodies of a sperm.group.GroupParams in one fluid and save their records.

    The keywords of sperm.simulation.Simulation (output, overwrite, flush_every,
    progress, resume) but ``initial``: each body carries its start
    (sperm.group.Body.initial). Records hold every per-body variable with a ``body``
    axis after ``time``; the works and powers are per body.
    """

    def __init__(self, group: GroupParams, **kw) -> None:
        if kw.get("initial") is not None:
            raise ValueError("a group's bodies carry their starts (sperm.group.Body.initial); "
                             "initial is not taken")
        super().__init__(group, **kw)

    # -- the hooks of Simulation ----------------------------------------------------------
    def _problem(self, params) -> Group:
        if not isinstance(params, GroupParams):
            raise TypeError(f"params must be a sperm.group.GroupParams, got "
                            f"{type(params).__name__}")
        group = Group(params)
        touch = group.contact(group.start())
        if touch is not None:
            from sperm.params import ParameterError

            raise ParameterError(f"the bodies overlap at the start: {touch}; move them apart "
                                 f"(Body.origin, Body.angle)")
        return group

    @property
    def _work_shape(self) -> tuple[int, ...]:
        return (self.swimmer.n,)

    @property
    def _state_size(self) -> int:
        return self.swimmer.n * (3 * self.params.Nf + 3)

    def _set_border_lag(self, wanted: bool) -> None:
        self.swimmer.set_border_lag(wanted)

    def _start(self, initial) -> np.ndarray:
        return self.swimmer.start()

    def _initial_disturbance(self, y0: np.ndarray) -> np.ndarray:
        """The self-consistent lag of the start: each body's own (Simulation's, the same
        as alone) and, if the bodies interact from the start, the fixed point of the
        coupled loop from there (double precision tractions)."""
        g = self.swimmer
        blocks = []
        for k, b in enumerate(g.bodies):
            blocks.append(initial_disturbance(b, y0[g.state_slices[k]]))
            if g.head_rows(k):
                blocks.append(np.zeros((g.head_rows(k), 3)))
        lag = np.concatenate(blocks)
        if not g.interacting:
            return lag
        for _ in range(DISTURBANCE_MAXITER):
            sols, heads = [], []
            for k, b in enumerate(g.bodies):
                yk, own, head = g.split(y0, lag, k)
                sols.append(b.instantaneous(yk, own, b.head_load(yk[0], head)))
                heads.append(head)
            new = g.lag_of(sols, heads, "double")
            change = np.abs(new - lag).max()
            lag = new
            if change <= DISTURBANCE_TOL * max(np.abs(lag).max(), 1e-300):
                break
        return lag

    def _record_of(self, y: np.ndarray, lag: np.ndarray) -> dict[str, np.ndarray]:
        records = self.swimmer.records(y, lag)
        return {name: np.stack([r[name] for r in records]) for name in records[0]}

    def _lags_of(self, values: np.ndarray, levels: int) -> np.ndarray | None:
        fits = values.shape == (levels, self.swimmer.lag_rows, 3)
        return values if fits else None

    def _summary(self) -> tuple[bool, float, float]:
        g, y = self.swimmer, self.stepper.y
        nf = self.params.Nf
        lo, hi, finite = np.inf, -np.inf, True
        for k in range(g.n):
            start = g.state_slices[k].start
            ok, n_min, n_max = _state_summary(y, self.stepper.lag, start + nf, start + 3 * nf)
            finite = finite and ok
            lo, hi = min(lo, n_min), max(hi, n_max)
        return finite, (lo if finite else 0.0), (hi if finite else 0.0)

    def _released(self) -> tuple[str, str] | None:
        """Simulation's check of every body (sperm.simulation.released): the first body
        whose motors have both let go at a point, named, with its own advice."""
        g, y = self.swimmer, self.stepper.y
        for k, body in enumerate(self.params.bodies):
            what = released(y[g.state_slices[k]], body.params, self.time, g.bodies[k].s)
            if what is not None:
                return f"body {k}: {what}", regularise(body.params.D)
        return None

    def _without_diffusion(self) -> bool:
        return any(body.params.D == 0.0 for body in self.params.bodies)

    def _contact(self) -> str | None:
        y = self.stepper.y
        if not np.all(np.isfinite(y)):
            return None
        return self.swimmer.contact(y)

    def static(self) -> dict[str, np.ndarray]:
        """The static variables: s, s_weight and head_triangles shared; head_vertices,
        head_area and head_centroids per body (a ``body`` axis first)."""
        bodies = self.swimmer.bodies
        first = bodies[0]
        return {
            "s": np.array(first.s),
            "s_weight": np.array(first.w),
            "head_vertices": np.stack([b.head_vertices for b in bodies]).astype(np.float64),
            "head_triangles": np.array(first.head_triangles, dtype=np.int32),
            "head_area": np.stack([b.head_area for b in bodies]).astype(np.float64),
            "head_centroids": np.stack([b.head_centroids for b in bodies]).astype(np.float64),
        }

    def dataset(self):
        """The saved records as an xarray Dataset (from the run file if there is one)."""
        if self.output is not None:
            from sperm.io.reader import open_run

            return open_run(self.output)
        from sperm.io.memory import records_dataset

        return records_dataset(self.params, self.static(), self._records, self.start_attrs)


def simulate_group(group: GroupParams, t_end: float, output=None, **kw):
    """Run the bodies of ``group`` from their starts to ``t_end``; the saved records
    (docs/dataset.md, "Several bodies"). Keywords of :class:`GroupSimulation`."""
    return GroupSimulation(group, output=output, **kw).run(t_end)
