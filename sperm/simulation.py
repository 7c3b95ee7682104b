"""The run loop: a Swimmer advanced by a registered scheme, saved to a run file.

docs/model.md sections 8 (time stepping) and 12 (the run file). A Simulation
holds the model (sperm.swimmer.Swimmer), the stepper (sperm.steppers) with
its history, and the output writer (sperm.io.RunWriter). It saves a record
every save_every * dt of time (record 0 is the initial state; steps land on
the save times, fixed or adaptive, docs/model.md §8.6), flushes every
``flush_every`` records and whenever the loop ends (also by Ctrl-C or an
error), and stops with SimulationError when the state stops being finite or
physical, keeping what was saved. Its checkpoint (what continues it exactly) is
taken and restored by sperm.checkpointing, its start u^d(0) is sperm.initial's.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from flowviz.runfile import checks
from sperm.checkpointing import (
    checkpoint_of,
    noise_generator,
    restore_history,
    restore_lag_next,
    restore_lag_points,
    restore_noise,
)
from sperm.initial import initial_disturbance, initial_state, project_tip
from sperm.io.continuation import RunState
from sperm.io.memory import records_dataset
from sperm.params import D_DEFAULT, Params
from sperm.record import record_state
from sperm.steppers import Stepper, StepSizeError, get_scheme
from sperm.swimmer import Swimmer

__all__ = ["FLUSH_EVERY", "Simulation", "SimulationError", "simulate"]

#: records between flushes of the run file by default
FLUSH_EVERY = 50
#: whether the multirate lag (lag_interval > 0) carries the border rows' sums P_k with
#: u^d (docs/model.md §8.7); False evaluates them at every step, as lag_interval = 0 does
BORDER_LAG = True
#: bound fractions outside [-BOUND, 1 + BOUND] mean the run has blown up
BOUND = 0.5
#: the flagellum's contact with the head is checked every CONTACT_EVERY steps (and
#: when a step fails): a node moves by about CONTACT_EVERY dt |v| < 0.01 L in between
CONTACT_EVERY = 10


@njit(cache=True)
def _state_summary(y, lag, lo, hi):
    """(all of y and lag finite, min and max of y[lo:hi]) in one pass: what
    :meth:`Simulation._check` tests after every step (the bound motor fractions n_pm)."""
    for v in y:
        if not np.isfinite(v):
            return False, 0.0, 0.0
    for v in lag.ravel():
        if not np.isfinite(v):
            return False, 0.0, 0.0
    n = y[lo:hi]
    return True, n.min(), n.max()


def released(y: np.ndarray, params, t: float, s: np.ndarray) -> str | None:
    """What is wrong if both motor populations have let go at a point of the state y of
    one body (ntilde = n_plus + n_minus <= 0), else None.

    The moment balance's sliding friction mu_a zeta ntilde (paper Eqs. (14)-(15),
    docs/model.md §8.5) then vanishes there: the sliding rate is unbounded, a singular
    event of the equations that a smaller step only approaches (the exact kinetics,
    Eq. (16), keep n_pm > 0). Only for an active filament (mu_a > 0 at time t).
    """
    nf = params.Nf
    ntilde = y[nf : 2 * nf] + y[2 * nf : 3 * nf]
    i = int(np.argmin(ntilde))
    if ntilde[i] > 0.0 or params.mu_a_at(t) == 0.0:
        return None
    return (f"both motor populations let go at s = {s[i]:.3g} (n+ + n- = "
            f"{ntilde[i]:.2g} <= 0): the sliding friction mu_a zeta (n+ + n-) of the "
            f"moment balance vanishes there and the sliding rate is unbounded")


def regularise(D: float) -> str:
    """The advice for a singular event of the motor kinetics (:func:`released`) at the
    motor diffusion D."""
    if D == 0.0:
        return ("With D = 0 this is a singularity of the model that no time step "
                "resolves (docs/model.md §8.5); motor diffusion D > 0 regularises it "
                f"(the default D = {D_DEFAULT:g}).")
    return (f"A larger D (now {D:g}) or a finer grid smooths the motor "
            f"fronts (docs/model.md §8.5).")


class SimulationError(RuntimeError):
    """The run stopped: non-finite or unphysical state (blow-up)."""


class Simulation:
    """Run the swimmer of ``params`` and save its records (docs/model.md sections 8, 12).

    Parameters
    ----------
    params : sperm.Params
        The model and numerics.
    output : str, path-like or None, optional
        The run file (netCDF, docs/dataset.md), or None (default) to keep the
        records in memory only.
    overwrite : bool, optional
        Replace an existing output file.
    flush_every : int, optional
        Records between flushes of the run file, >= 1; also the records of one of
        its chunks, so that a flush writes whole chunks (docs/model.md §12.2). A
        resumed file keeps its own chunks and is flushed at their boundaries,
        the first time at the first boundary.
    progress : bool, optional
        Show a tqdm progress bar (only when stderr is a terminal).
    resume : bool, optional
        Continue the existing run file ``output`` (with from_checkpoint).
    initial : dict or sperm.io.RunState, optional
        The start instead of the seeded initial state of :func:`initial_state`:
        a dict with "phi" (Nf,), "n_plus", "n_minus" (Nf,) and "x0" (3,) (a start
        at t = 0; phi's tip value is projected so that phi_s(1) = 0), or a
        :class:`sperm.io.RunState` (``sperm.io.state_at(path, time)``), the state of
        a record of another run: the run continues from it, with these ``params``,
        its clock starting at the record's time. From the last record of a file with
        its checkpoint (and the same scheme) the stepper's history, controller and
        works are taken over, so that with unchanged params the new run is the
        uninterrupted one; from any other record it is a fresh start from that
        state (self-consistent u^d, docs/model.md §8.3). Nf must be the origin's.
        The new file records the start (``continued_from`` attributes,
        docs/dataset.md).
    attrs : dict, optional
        Extra global attributes of a new run file (numbers, strings), e.g. the
        ``command`` that made it (sperm run).

    Notes
    -----
    ``run(t_end)`` advances to t_end and returns the xarray Dataset of the saved
    records; ``record()`` and ``static()`` give the contract variables,
    ``checkpoint()`` everything that continues the run exactly.
    """

    def __init__(
        self,
        params: Params,
        *,
        output: str | Path | None = None,
        overwrite: bool = False,
        flush_every: int = FLUSH_EVERY,
        progress: bool = True,
        resume: bool = False,
        initial: dict[str, Any] | None = None,
        attrs: dict[str, Any] | None = None,
        _checkpoint: dict[str, Any] | None = None,
    ) -> None:
        checks.integer("flush_every", flush_every, 1)
        self.swimmer = self._problem(params)
        self.params = params
        self.flush_every = flush_every
        self.progress = progress
        self.scheme = get_scheme(params.scheme)
        #: global attributes recording a continued start (RunState.attrs), else empty
        self.start_attrs: dict[str, Any] = {}
        works = np.zeros((2, *self._work_shape))
        checkpoint = _checkpoint
        if isinstance(initial, RunState):
            checkpoint, works = self._continuation(initial)
        self.start_attrs.update(attrs or {})
        # the multirate lag carries the border sums too (§8.7), but not where a
        # checkpoint holds u^d alone (one without the border sums, e.g. of lag_interval = 0):
        # such a run continues with its border rows evaluated every step, as it was computed
        old_lag = checkpoint is not None and np.shape(checkpoint.get("disturbance", ()))[1:2] \
            == (params.Nf,)
        self._set_border_lag(BORDER_LAG and params.lag_interval > 0.0 and not old_lag)
        if params.Lambda > 0.0:
            self.swimmer.rng = noise_generator(params.noise_seed, checkpoint)
        noise_history = restore_noise(checkpoint, params.Nf)
        #: whether the checkpoints carry the noise (Lambda > 0, or a noisy run's increments)
        self._noisy = params.Lambda > 0.0 or bool(noise_history)
        if checkpoint is not None:
            history, sizes, controller, self.step_count, self._time = restore_history(
                checkpoint, params.scheme, self._state_size, self._lags_of, params.Nf)
            lag_points = restore_lag_points(checkpoint, self._lags_of, params.Nf)
            lag_next = restore_lag_next(checkpoint)
            self._work = np.array(checkpoint["work"], dtype=np.float64)
        else:
            y0 = self._start(initial)
            self._time = initial.time if isinstance(initial, RunState) else 0.0
            self.swimmer.set_time(self._time)
            history, sizes, controller = [(y0, self._initial_disturbance(y0))], [], [None, None]
            lag_points = lag_next = None
            self.step_count = 0
            self._work = None  # set from the first record, below
        # a resumed run has saved its record at the current time; any other starts with one
        self._last_saved: float | None = self._time if _checkpoint is not None else None
        self._save_first = _checkpoint is None
        self._next_save = self._save_index_after(self._time)
        self.stepper = Stepper(self.scheme, self.swimmer, params.dt, history, step_sizes=sizes,
                               tol=params.tol, next_step=controller[0],
                               last_error=controller[1], prepare=self._prepare_step,
                               lag_interval=params.lag_interval, lag_points=lag_points,
                               lag_tol=params.lag_tol, lag_next=lag_next,
                               noise=params.Lambda > 0.0, noise_history=noise_history)
        self.swimmer.set_time(self._time)
        if self._work is None:
            first = self._record_of(*history[0])
            self._work = np.array([*works, first["active_power"], first["dissipation"]])
        self.output = None if output is None else Path(output)
        self._records: list[tuple[float, dict[str, np.ndarray]]] = []
        self._writer = None
        self._unflushed = 0
        if self.output is not None:
            self._open_writer(overwrite=overwrite, resume=resume)

    # -- construction ---------------------------------------------------------------
    def _problem(self, params) -> Swimmer:
        """The stepper's problem of ``params``: its Swimmer (sperm.group: several bodies)."""
        if not isinstance(params, Params):
            raise TypeError(f"params must be a sperm.Params, got {type(params).__name__}")
        return Swimmer(params)

    def _set_border_lag(self, wanted: bool) -> None:
        """Whether the lag carries the border sums (§8.7): ``wanted`` and the swimmer free
        and nonlocal (the one kind with border sums)."""
        sw = self.swimmer
        sw.border_lag = wanted and sw.free and sw.nonlocal_

    def _start(self, initial) -> np.ndarray:
        """y(0) of a start that takes no checkpoint over: the seeded initial state, or that
        of ``initial`` (a dict or a RunState)."""
        if initial is None:
            return initial_state(self.params, self.swimmer)
        return self._initial(vars(initial) if isinstance(initial, RunState) else initial)

    def _record_of(self, y: np.ndarray, lag: np.ndarray) -> dict[str, np.ndarray]:
        """The instantaneous record variables at the state y with the lagged quantity lag."""
        return record_state(self.swimmer, y, lag)

    #: the shape of each accumulated work and power: one body's numbers
    _work_shape: tuple[int, ...] = ()

    @property
    def _state_size(self) -> int:
        """Length of the state vector, 3 Nf + 3."""
        return 3 * self.params.Nf + 3

    def _continuation(self, state: RunState) -> tuple[dict[str, Any] | None, np.ndarray]:
        """(the checkpoint to take over or None, the works to start from) of a RunState."""
        if state.params.Nf != self.params.Nf:
            raise ValueError(
                f"cannot continue {state.path} (Nf = {state.params.Nf}) with Nf = "
                f"{self.params.Nf}: a continued run keeps the origin's grid (give Nf = "
                f"{state.params.Nf})"
            )
        usable = state.checkpoint is not None and str(state.checkpoint["scheme"]) == \
            self.params.scheme
        self.start_attrs = state.attrs(self.params, checkpoint_used=usable)
        return (state.checkpoint if usable else None), state.works

    def _prepare_step(self, h: float) -> None:
        """Before each attempted step of size h: the activity of its new level (a ramp)."""
        self.swimmer.set_time(self._time + h)

    def _save_index_after(self, time: float) -> int:
        """Index k of the first save time k * save_interval after ``time``."""
        return math.floor(time / self.save_interval + 1e-6) + 1

    def _initial(self, initial: dict[str, Any]) -> np.ndarray:
        nf = self.params.Nf
        out = []
        for name, shape in (("phi", (nf,)), ("n_plus", (nf,)), ("n_minus", (nf,)), ("x0", (3,))):
            if name not in initial:
                raise ValueError(f"initial must hold {name!r} with shape {shape}")
            arr = np.asarray(initial[name], dtype=np.float64)
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise ValueError(f"initial[{name!r}] must be a finite array of shape {shape}")
            out.append(arr)
        return self.swimmer.pack(project_tip(out[0]), *out[1:])

    def _initial_disturbance(self, y0: np.ndarray) -> np.ndarray:
        """Self-consistent u^d(0) of the initial state (:func:`initial_disturbance`)."""
        return initial_disturbance(self.swimmer, y0)

    def _lags_of(self, values: np.ndarray, levels: int) -> np.ndarray | None:
        """A checkpoint's lagged quantities (levels, rows, 3) as this run uses them, or
        None if they do not fit it: u^d alone (Nf rows) without border_lag, or u^d and
        the border sums (border_lag_rows), whose sums go unused without border_lag."""
        sw = self.swimmer
        fits = values.ndim == 3 and values.shape[0] == levels and values.shape[2] == 3 and (
            values.shape[1] == sw.lag_rows
            or (not sw.border_lag and values.shape[1] == sw.border_lag_rows))
        return values[:, : sw.lag_rows] if fits else None

    @classmethod
    def from_checkpoint(cls, params: Params, checkpoint: dict[str, Any], **kw) -> Simulation:
        """A Simulation that continues exactly from ``checkpoint()`` of an earlier one."""
        return cls(params, _checkpoint=checkpoint, **kw)

    def _open_writer(self, overwrite: bool = False, resume: bool = False) -> None:
        from sperm.io.writer import RunWriter

        self._writer = RunWriter(self.output, self.params, self.static(), overwrite, resume=resume,
                                 chunk_records=self.flush_every, attrs=self.start_attrs)
        self._unaligned = self._writer.n_records % self._writer.chunk_records != 0

    # -- state ----------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Current time (units of tau0)."""
        return self._time

    @property
    def save_interval(self) -> float:
        """Time between saved records, save_every * dt (units of tau0)."""
        return self.params.save_every * self.params.dt

    def static(self) -> dict[str, np.ndarray]:
        """The static contract variables: s, s_weight, head_vertices, head_triangles, head_area
        and head_centroids (the curved elements' centroids, the head's torque arms)."""
        sw = self.swimmer
        return {
            "s": np.array(sw.s),
            "s_weight": np.array(sw.w),
            "head_vertices": np.array(sw.head_vertices, dtype=np.float64),
            "head_triangles": np.array(sw.head_triangles, dtype=np.int32),
            "head_area": np.array(sw.head_area, dtype=np.float64),
            "head_centroids": np.array(sw.head_centroids, dtype=np.float64),
        }

    def record(self) -> dict[str, np.ndarray]:
        """Every TIME_SERIES variable of flowviz.runfile.contract at the current state.

        sperm.record.record_state's instantaneous variables (with the activity mu_a of the
        current time), and the active and dissipated work accumulated step by step
        since t = 0 (docs/model.md §8b).
        """
        self.swimmer.set_time(self.time)
        out = self._record_of(self.stepper.y, self.stepper.lag)
        out["active_work"] = self._work[0].copy()  # one number per body, kept as it is now
        out["dissipated_work"] = self._work[1].copy()
        return out

    def checkpoint(self) -> dict[str, Any]:
        """Everything that continues the run exactly (sperm.checkpointing.checkpoint_of):
        step, time, scheme, state and lag history, controller, works and the noise."""
        noise = (self.params.noise_seed, self.swimmer.rng, 3 * self.params.Nf + 3) \
            if self._noisy else None
        return checkpoint_of(self.stepper, step=self.step_count, time=self.time,
                             scheme=self.params.scheme, work=self._work, noise=noise)

    # -- the run loop -----------------------------------------------------------------
    def _check(self, contact: bool | None = None) -> None:
        """SimulationError if the state is not finite, both motor populations let go at a
        point (:meth:`_released`), the motor fractions left their bounds, or (every
        CONTACT_EVERY steps, or if ``contact``) the flagellum entered the head."""
        bad = advice = None
        if contact is None:
            contact = self.step_count % CONTACT_EVERY == 0
        finite, n_min, n_max = self._summary()
        if not finite:
            bad = "the state is not finite"
        elif (found := self._released()) is not None:
            bad, advice = found
        elif n_min < -BOUND or n_max > 1.0 + BOUND:
            bad = f"bound motor fractions left [{-BOUND}, {1 + BOUND}] (min {n_min:.3g}, " \
                  f"max {n_max:.3g})"
        elif contact:
            bad = self._contact()
        if bad is not None:
            raise SimulationError(self._blowup_message(bad, advice))

    def _summary(self) -> tuple[bool, float, float]:
        """(state and lag finite, min and max of the motor fractions) of the newest level."""
        nf = self.params.Nf
        return _state_summary(self.stepper.y, self.stepper.lag, nf, 3 * nf)

    def _contact(self) -> str | None:
        """What is wrong if the flagellum is inside the head at the newest state, else None."""
        y = self.stepper.y
        if not (self.swimmer.nonlocal_ and np.all(np.isfinite(y))):
            return None
        inside = self.swimmer.head_contact(y)
        if not inside.size:
            return None
        s = self.swimmer.s[inside]
        return (f"the flagellum entered the head ({inside.size} nodes, s = {s.min():.3g}.."
                f"{s.max():.3g}); the model has no contact forces")

    def _released(self) -> tuple[str, str] | None:
        """(what is wrong, the advice) if both motor populations have let go at a point of
        the newest state (:func:`released`), else None."""
        what = released(self.stepper.y, self.params, self.time, self.swimmer.s)
        return None if what is None else (what, regularise(self.params.D))

    def _blowup_message(self, what: str, advice: str | None = None) -> str:
        saved = self._last_saved
        kept = "nothing was saved" if saved is None else f"records up to t = {saved:g} are kept"
        if advice is None:
            advice = f"Try a smaller dt (now {self.params.dt:g}) or a finer grid."
            if self._without_diffusion():
                advice += (" With D = 0 the motor fronts can also steepen into a singularity "
                           "that no step resolves (docs/model.md §8.5): D > 0 regularises "
                           "them.")
        return f"blow-up at step {self.step_count} (t = {self.time:g}): {what}; {kept}. {advice}"

    def _without_diffusion(self) -> bool:
        """Whether the motors have no diffusion (D = 0), where fronts can turn singular."""
        return self.params.D == 0.0

    def _save(self) -> None:
        record = self.record()
        if self._writer is not None:
            self._writer.append(self.time, record, self.checkpoint())
        else:
            self._records.append((self.time, record))
        self._last_saved = self.time
        self._save_first = False
        self._next_save = self._save_index_after(self.time)
        self._unflushed += 1
        w = self._writer
        if w is not None and w.n_records % w.chunk_records == 0 and (
                self._unflushed >= self.flush_every or self._unaligned):
            w.flush()
            self._unflushed = 0
            self._unaligned = False

    def run(self, t_end: float, stop=None):
        """Advance to ``t_end`` and return the saved records.

        Steps land exactly on every save time k * save_interval and on t_end
        (docs/model.md §8.6: a step is shortened, or the steps to the next save
        time made equal, never lengthened beyond dt). Returns an xarray Dataset
        (docs/dataset.md): read back from the run file when ``output`` is given,
        else built in memory with the same variables. ``stop``, if given, is
        called after every step; a true value ends the run as Ctrl-C does
        (KeyboardInterrupt, after the file is flushed and closed). The CLI's
        signal handlers use it, since an exception raised from a signal handler
        can be lost inside compiled code.
        """
        p = self.params
        t_end = float(t_end)
        eps = 1e-9 * p.dt
        if not np.isfinite(t_end) or t_end < self.time - eps:
            raise ValueError(
                f"t_end = {t_end!r} must be finite and >= the current time {self.time}"
            )
        if self.output is not None and self._writer is None:
            self._open_writer(resume=True)
        self._unflushed = 0
        from tqdm.auto import tqdm

        bar = tqdm(
            total=round(max(t_end - self.time, 0.0), 6),
            disable=not (self.progress and sys.stderr.isatty()),
            unit="tau0",
            desc=f"t_end = {t_end:g}",
            bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} [{elapsed}<{remaining}]",
        )
        try:
            if self._save_first:
                self._save()
            with np.errstate(all="ignore"):
                while self.time < t_end - eps:
                    target = min(self._next_save * self.save_interval, t_end)
                    h = self._advance(target)
                    bar.update(h)
                    self._check()
                    if self._next_save * self.save_interval <= self.time + eps:
                        self._save()
                    if stop is not None and stop():
                        raise KeyboardInterrupt(f"stopped at step {self.step_count}")
        finally:
            bar.close()
            if self._writer is not None:
                self._writer.close()
                self._writer = None
        return self.dataset()

    def _advance(self, target: float) -> float:
        """One step towards ``target`` (landing on it exactly); returns the step size."""
        st = self.stepper
        remaining = target - self.time
        n_left = max(math.ceil(remaining / st.proposal - 1e-6), 1)
        try:
            h = st.advance(remaining / n_left)
        except (FloatingPointError, ValueError, np.linalg.LinAlgError, StepSizeError) as err:
            self.step_count += 1
            raise SimulationError(self._blowup_message(self._contact() or str(err))) from err
        self.step_count += 1
        p_a, p_d = self.swimmer.last_powers
        work, half = self._work, 0.5 * h
        work[0] += half * (work[2] + p_a)  # trapezoid over the step
        work[1] += half * (work[3] + p_d)
        work[2], work[3] = p_a, p_d
        if n_left == 1 and abs(h - remaining) <= 1e-9 * h:
            self._time = target  # exactly on the save time or t_end
        else:
            self._time += h
        return h

    def dataset(self):
        """The saved records as an xarray Dataset (from the run file if there is one)."""
        if self.output is not None:
            from sperm.io.reader import open_run

            return open_run(self.output)
        return records_dataset(self.params, self.static(), self._records, self.start_attrs)


def simulate(params: Params, t_end: float, output: str | Path | None = None, **kw):
    """Run ``params`` from its seeded initial state (or ``initial``) to ``t_end``.

    Parameters
    ----------
    params : sperm.Params
        The model and numerics.
    t_end : float
        The end time, units of tau0.
    output : str, path-like or None, optional
        The run file to write (docs/dataset.md), or None to keep the records in memory.
    **kw
        The keywords of :class:`Simulation`: overwrite, flush_every, progress,
        initial (e.g. ``sperm.state_at(path, time)`` to continue another run).

    Returns
    -------
    xarray.Dataset
        The saved records (docs/dataset.md): T = 1 + t_end / (save_every dt) instants
        from t = 0, e.g. ``phi`` (T, Nf), ``x`` (T, Nf, 3), ``f_head`` (T, Nh, 3);
        read back from the run file when ``output`` is given.

    Raises
    ------
    sperm.SimulationError
        If the run blows up (the records so far are kept).

    Examples
    --------
    A coarse run of 0.05 tau0 (records every save_every * dt = 0.01), in memory and
    into a run file:

    >>> import sperm, tempfile, pathlib
    >>> p = sperm.Params(Sp=5, mu_a=8000, Nf=21, Nh=80, save_every=4)
    >>> ds = sperm.simulate(p, t_end=0.05, progress=False)
    >>> dict(ds.phi.sizes), dict(ds.f_head.sizes)
    ({'time': 6, 's': 21}, {'time': 6, 'element': 80, 'xyz': 3})
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pathlib.Path(tmp) / "run.nc"
    ...     _ = sperm.simulate(p, t_end=0.05, output=path, progress=False).close()
    ...     with sperm.open_run(path) as run:
    ...         print(run.sizes["time"], float(abs(run.phi - ds.phi).max()))
    6 0.0
    """
    return Simulation(params, output=output, **kw).run(t_end)

