"""Time-stepping schemes: linearly implicit (IMEX) backward-differentiation formulas.

docs/model.md section 8. A scheme of order k advances the state y over a step
h_n = t_{n+1} - t_n with

    y^{n+1} = sum_j alpha_j y^{n-j} + gamma h_n ydot^{n+1},                     (8.1)

where ydot^{n+1} is given by the problem's ``rate(y_star, y_expl, h, lag)``:
the problem's stiff linear part is evaluated on the new state
y_expl + h ydot (y_expl = sum_j alpha_j y^{n-j}, h = gamma h_n), everything
else on the extrapolated state y_star = sum_j e_j y^{n-j}, and the lagged
quantities (the swimmer's disturbance velocity u^d) are extrapolated from their
values after the previous steps, through the last ``lag_order`` of them (SBDF2:
the same weights e_j; SBDF3: linearly). The rate returns
the lagged quantity of the new step with ydot. This is SBDF-k (semi-implicit
BDF; Ascher, Ruuth & Wetton 1995) in its variable-step form (Wang & Ruuth
2008): BDF-k for the implicit part, k-th order extrapolation for the explicit
part; order k. The coefficients depend on the step ratios omega = h_n/h_{n-1}.

Adaptive steps (docs/model.md section 8.6): the local error of a step is
estimated by Milne's device, from the distance between y^{n+1} and the
extrapolation of degree k through the last k + 1 levels,

    est = r/(1 + r) (y^{n+1} - y_pred),   r = gamma h_n / (t_{n+1} - t_{n-k}),  (8.2)

(r is the ratio of the BDF-k error constant to the predictor's, exact for
variable steps), and :meth:`Stepper.advance` accepts a step when the problem's
``error_norm(est, y) / tol`` =: err is at most 1, choosing the next step by the
PI controller (Gustafsson 1991; Hairer & Wanner, section IV.2)

    h_new = h 0.9 err^(-0.7/(k+1)) err_prev^(0.4/(k+1)),                      (8.3)

clipped to [0.2 h, omega_max h] (omega_max = the scheme's ``max_ratio``: 2 for
SBDF2, within its zero-stability bound omega < 1 + sqrt 2; 1.5 for SBDF3,
within its bound (1 + sqrt 5)/2 at constant ratios) and to h after a
rejection; a rejected step is retried with h 0.9 err^(-1/(k+1)) (at most 0.9 h,
at least 0.2 h). The PI term damps
the accept/reject cycles where the step is limited by the stability of the
explicit parts rather than by accuracy.

Multirate lag (docs/model.md §8.7): with ``lag_interval`` > 0 the lagged
quantity is not evaluated after every step but only when its newest evaluation
is ``lag_interval`` old or more; in between, every step uses its extrapolation
in time of degree m - 1 through the last m evaluations, m = the scheme's
``lag_order`` (linear, m = 2, for SBDF2 and SBDF3),

    lag(t) = sum_i l_i(t) lag(t_i),   t_i the times of the last m evaluations,   (8.4)

and the level keeps that value. The lag loop then runs on the coarse times t_i
with the gains of 8.2, and the lag adds an O(lag_interval^m) error.

Adaptive lag intervals (``lag_tol`` > 0, docs/model.md §8.7): every evaluation
measures the error of the extrapolation it replaces, e = the problem's
``lag_error_norm(lag_new, lag_extrapolated)`` (relative), and sets the interval
to the next one from the interval H just taken,

    H_next = min(lag_interval, H min(2, max(0.5, 0.9 (lag_tol / e)^(1/m)))),    (8.5)

the error of Eq. (8.4) being O(H^m); ``lag_interval`` is then the largest
interval. The lag is evaluated after every step until the first estimate, so the
intervals start at the step size and grow from there.

Noise (docs/model.md §8.8): with ``noise`` the problem's state carries an additive
white noise, whose Wiener increment dW^n over the step h_n the problem draws
(``noise_increment(h)``); the step is

    y^{n+1} = sum_j alpha_j y^{n-j} + sum_m c_m dW^{n-m} + gamma h_n ydot^{n+1},
    c_m = sum_{j >= m} alpha_j   (c_0 = 1),                                      (8.6)

the noise with the BDF's own weights on the past increments, so that with no drift
y^{n+1} - y^n = dW^n exactly for every order and step ratio (for BDF2 the
BDF2-Maruyama scheme, c = (1, -1/3)); the new state is then reflected into the
problem's bounds (``reflect(y)``). The increments of the last ``steps - 1`` steps are
kept with the history. Noise needs fixed steps (tol = 0): every attempt is accepted,
so each step draws once and the random sequence is the steps' sequence.

Schemes are small classes registered by name in SCHEMES; Params.scheme names
one. A k-step scheme starts with the lower-order members of its family
(SBDF1, then SBDF2, ...), so it needs no start-up values.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np
from numba import njit

from sperm.params import ParameterError

__all__ = [
    "SBDF1", "SBDF2", "SBDF3", "SCHEMES", "Problem", "Scheme", "StepSizeError", "Stepper",
    "get_scheme", "noise_weights", "register",
]

#: step-size controller: safety factor and the bounds of h_new / h
SAFETY, GROW_MAX, SHRINK_MIN = 0.9, 2.0, 0.2
#: an adaptive step shorter than this fraction of the largest step is a failure
H_MIN_FRACTION = 1e-6
#: bounds of H_next / H of the adaptive lag intervals (8.5)
LAG_SHRINK_MIN, LAG_GROW_MAX = 0.5, 2.0


class StepSizeError(RuntimeError):
    """The adaptive step size fell below H_MIN_FRACTION of the largest step."""


class Problem(Protocol):
    """What a scheme needs from a problem (sperm.swimmer.Swimmer implements it for one body)."""

    def rate(self, y_star: np.ndarray, y_expl: np.ndarray, h: float, lag):
        """Return (ydot, lag_new): ydot with the implicit part on y_expl + h ydot.

        lag_new may be a function of no arguments giving it: it is called only if
        the step is accepted (a rejected adaptive step then costs no lagged work).
        """

    def error_norm(self, est: np.ndarray, y: np.ndarray) -> float:
        """Size of the local error estimate est of a step to y (<= 1: accept). Adaptive only."""

    def lag_error_norm(self, new: np.ndarray, extrapolated: np.ndarray) -> float:
        """Relative size of the error of an extrapolated lag against its evaluation ``new``
        (Eq. (8.5)). Adaptive lag intervals only."""

    def noise_increment(self, h: float) -> np.ndarray:
        """The Wiener increment dW of the state over a step of size h (Eq. (8.6)), an
        array of the state's shape. With noise only."""

    def reflect(self, y: np.ndarray) -> np.ndarray:
        """The state y brought back into its bounds after a noisy step. With noise only."""


class Scheme(ABC):
    """A linearly implicit multistep scheme, Eq. (8.1) of docs/model.md.

    Subclasses set ``name``, ``order`` and ``coefficients(ratios)`` -> (alpha,
    gamma, extrap), where ``ratios`` holds omega_j = h_{n-j}/h_{n-j-1} for the
    available past steps (newest first; empty for the first step), so that
    len(ratios) + 1 past levels exist; a scheme uses at most ``steps`` of them.
    ``lag_order`` (default ``order``) is the number of past values the lagged
    quantity is extrapolated through (Eqs. (8.1), (8.4)); ``max_ratio`` bounds the
    controller's growth h_new / h (8.3).
    """

    name: str = ""
    order: int = 0
    steps: int = 1
    lag_order: int = 0
    max_ratio: float = GROW_MAX

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if not cls.lag_order:
            cls.lag_order = cls.order

    @abstractmethod
    def coefficients(self, ratios: Sequence[float]) -> tuple[tuple[float, ...], float,
                                                             tuple[float, ...]]:
        """(alpha, gamma, extrap) of Eq. (8.1) given the step ratios (newest first)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


#: scheme name -> Scheme subclass
SCHEMES: dict[str, type[Scheme]] = {}


def register(cls: type[Scheme]) -> type[Scheme]:
    """Class decorator: add a scheme to SCHEMES under its ``name``."""
    SCHEMES[cls.name] = cls
    return cls


def get_scheme(name: str) -> Scheme:
    """An instance of the registered scheme ``name``; ParameterError if there is none."""
    if name not in SCHEMES:
        raise ParameterError(f"scheme = {name!r} is not a registered scheme {sorted(SCHEMES)}")
    return SCHEMES[name]()


@register
class SBDF1(Scheme):
    """IMEX Euler: y^{n+1} = y^n + h ydot(implicit on y^{n+1}, explicit on y^n). Order 1."""

    name = "sbdf1"
    order = 1
    steps = 1

    def coefficients(self, ratios):
        return (1.0,), 1.0, (1.0,)


@register
class SBDF2(Scheme):
    """Variable-step SBDF2; omega = h_n/h_{n-1}:

    y^{n+1} = [(1 + omega)^2 y^n - omega^2 y^{n-1}]/(1 + 2 omega)
              + (1 + omega)/(1 + 2 omega) h_n ydot,
    extrapolation (1 + omega) y^n - omega y^{n-1}; at omega = 1 the familiar
    (4 y^n - y^{n-1})/3 + (2/3) h ydot and 2 y^n - y^{n-1}. Order 2; the first
    step is SBDF1 (its O(h^2) local error keeps order 2). A lagged algebraic
    loop of gain g (the swimmer's disturbance velocity, docs/model.md §8.2)
    propagates errors by z^2 - 2 g z + g = 0 at constant steps: stable for
    -1/3 < g < 1 (the plain lag of SBDF1: |g| < 1).
    """

    name = "sbdf2"
    order = 2
    steps = 2

    def coefficients(self, ratios):
        if not ratios:
            return SBDF1().coefficients(())
        w = float(ratios[0])
        d = 1.0 + 2.0 * w
        return ((1.0 + w) ** 2 / d, -(w * w) / d), (1.0 + w) / d, (1.0 + w, -w)


@register
class SBDF3(Scheme):
    """Variable-step SBDF3: BDF3 for the implicit part, quadratic extrapolation for the
    explicit part, the lagged quantity extrapolated linearly (lag_order 2).

    With t_{n+1}, t_n, t_{n-1}, t_{n-2} and l_j the Lagrange basis through them,
    p'(t_{n+1}) = ydot for the interpolant p gives

        y^{n+1} = -sum_{j>=1} (l_j'/l_0') y^{n+1-j} + (1/l_0') ydot,

    i.e. alpha_j = -l_j'(t_{n+1})/l_0'(t_{n+1}), gamma h_n = 1/l_0'(t_{n+1}); at
    equal steps (18 y^n - 9 y^{n-1} + 2 y^{n-2})/11 + (6/11) h ydot, extrapolation
    3 y^n - 3 y^{n-1} + y^{n-2}. Order 3 in the state's own dynamics. The first two
    steps are SBDF1 and SBDF2. Zero-stable at constant step ratios omega < (1 +
    sqrt 5)/2 (the spurious roots of z^3 = sum_j alpha_j z^{2-j} reach |z| = 1
    there; 0.88 at omega = 1.5): the controller's growth is capped at
    max_ratio = 1.5.

    The lag: a lagged algebraic loop of gain g (the swimmer's u^d, gains in [0,
    0.75], docs/model.md §8.7) extrapolated quadratically propagates its error by
    z^3 = g (3 z^2 - 3 z + 1), unstable beyond g = 0.49 (measured: a blow-up at
    t = 0.71); extrapolated linearly, as SBDF2 does, by z^2 - 2 g z + g = 0, stable
    for g < 1. The lag's extrapolation error is then O(h^2) per evaluation (or
    O(H^2) of the multirate lag, controlled by lag_tol), so the run as a whole is
    of order 2 in the lag and 3 in the rest (docs/model.md §8.7, seventh pass).
    """

    name = "sbdf3"
    order = 3
    steps = 3
    lag_order = 2
    max_ratio = 1.5

    def coefficients(self, ratios):
        if len(ratios) < 2:
            return SBDF2().coefficients(ratios)
        # the levels' times in units of h_n: t_{n+1} = 1, t_n = 0, -a, -a - b
        a = 1.0 / float(ratios[0])
        b = a / float(ratios[1])
        ab, a1, ab1 = a + b, 1.0 + a, 1.0 + a + b
        # l_j'(t_{n+1}) of the Lagrange basis through the four times
        d0 = 1.0 + 1.0 / a1 + 1.0 / ab1
        d1 = -a1 * ab1 / (a * ab)
        d2 = ab1 / (a * b * a1)
        d3 = -a1 / (ab1 * ab * b)
        alpha = (-d1 / d0, -d2 / d0, -d3 / d0)
        extrap = (a1 * ab1 / (a * ab), -ab1 / (a * b), a1 / (ab * b))
        return alpha, 1.0 / d0, extrap


@njit(cache=True)
def _combine(weights, values):
    """sum_j weights_j values_j (the combinations of Eqs. (8.1), (8.2), (8.4)), compiled:
    a tuple of floats and a tuple of C-contiguous float64 arrays of one shape, summed
    left to right as w_0 v_0 + w_1 v_1 + ... (the numpy expression, bit for bit)."""
    out = np.empty_like(values[0])
    acc = out.ravel()
    first = values[0].ravel()
    for i in range(acc.shape[0]):
        acc[i] = weights[0] * first[i]
    for j in range(1, len(values)):
        vj = values[j].ravel()
        for i in range(acc.shape[0]):
            acc[i] = acc[i] + weights[j] * vj[i]
    return out


@njit(cache=True)
def _milne(y_new, weights, ys, c):
    """Milne's estimate c (y_new - y_pred) of Eq. (8.2), y_pred = sum_j weights_j ys_j
    (:func:`_combine`), c = r/(1 + r)."""
    pred = _combine(weights, ys)
    est = np.empty_like(y_new)
    for i in range(est.shape[0]):
        est[i] = c * (y_new[i] - pred[i])
    return est


def noise_weights(alpha: Sequence[float]) -> tuple[float, ...]:
    """The weights c_m = sum_{j >= m} alpha_j of the increments dW^{n-m} in Eq. (8.6)
    (c_0 = sum_j alpha_j = 1): with them the step is exact for y' = 0 plus noise."""
    return tuple(float(sum(alpha[m:])) for m in range(len(alpha)))


def _newest(items: list, keep: int) -> list:
    """The newest ``keep`` of ``items`` (oldest first)."""
    return items[max(len(items) - keep, 0):]


def _extrapolation_weights(times: Sequence[float], t: float) -> list[float]:
    """Lagrange weights at t of the interpolant through ``times`` (newest first)."""
    weights = []
    for j, tj in enumerate(times):
        w = 1.0
        for m, tm in enumerate(times):
            if m != j:
                w *= (t - tm) / (tj - tm)
        weights.append(w)
    return weights


class Stepper:
    """Advance a Problem with a Scheme; keeps the history the scheme and its error need.

    Parameters
    ----------
    scheme : Scheme
    problem : Problem
    dt : the step of :meth:`step`; the largest step of :meth:`advance`
    history : list of (y, lag) pairs, oldest first (at least one: the initial
        state and its lagged quantity); at most ``scheme.steps + 1`` are kept
        (the last one for the error estimate, Eq. (8.2)).
    step_sizes : the steps between consecutive history levels (len(history) - 1
        values, oldest first); default dt each.
    tol : local error tolerance of :meth:`advance` (the problem's error_norm
        divides by it); 0 for fixed steps.
    next_step : the step :meth:`advance` tries first (default dt; adaptive:
        dt min(0.1, sqrt(tol)), since the first ``steps`` steps have no error
        estimate, and an O(h^2) start error stays below tol for O(1) rates).
    last_error : the controller's memory (8.3), default 1.
    prepare : optional function called with the size h of every attempted step
        before its rate is evaluated, so that a problem with time-dependent
        coefficients sets those of the new level (the swimmer's ramp of mu_a).
    lag_interval : the multirate lag of Eq. (8.4): the lagged quantity is evaluated
        only when its newest evaluation is this old (in time) or older; 0
        (default) evaluates it after every step (Eq. (8.1)).
    lag_points : the last evaluations of the lagged quantity as (age, value)
        pairs, newest first, the age counted back from the newest level (at most
        ``scheme.lag_order`` are kept); default: the newest level's lag, age 0.
        Only used with lag_interval > 0.
    lag_tol : with lag_interval > 0, the tolerance of the adaptive lag intervals
        (Eq. (8.5); the problem's lag_error_norm divides by it): lag_interval is then
        the largest interval; 0 (default) keeps every interval lag_interval.
    lag_next : the interval the adaptive lag waits for next (default 0 with
        lag_tol > 0, an evaluation after every step until the first estimate of
        Eq. (8.5); lag_interval without).
    noise : whether every step draws the problem's noise_increment and reflects the
        new state (Eq. (8.6)); needs tol = 0. Default False.
    noise_history : the increments dW of the last steps, oldest first (at most
        ``scheme.steps - 1`` are kept; default none, i.e. zero). Without ``noise`` a
        given history still enters the next steps, with zero new increments, until it
        has aged out (a noiseless continuation of a noisy run).
    """

    def __init__(self, scheme: Scheme, problem: Problem, dt: float, history,
                 step_sizes: Sequence[float] | None = None, tol: float = 0.0,
                 next_step: float | None = None, last_error: float | None = None,
                 prepare: Callable[[float], None] | None = None,
                 lag_interval: float = 0.0, lag_points=None, lag_tol: float = 0.0,
                 lag_next: float | None = None, noise: bool = False,
                 noise_history=None) -> None:
        if not history:
            raise ValueError("history must hold at least the initial (y, lag) pair")
        if noise and tol > 0.0:
            raise ValueError(f"noise needs fixed steps, tol = 0 (got tol = {tol!r}): a rejected "
                             f"step would change the random sequence (Eq. (8.6))")
        self.scheme = scheme
        self.problem = problem
        self.dt = float(dt)
        self.tol = float(tol)
        keep = scheme.steps + 1
        self.history = [(np.array(y, dtype=np.float64, order="C"),
                         np.array(lag, dtype=np.float64, order="C"))
                        for y, lag in history][-keep:]
        n_steps = len(self.history) - 1
        sizes = [self.dt] * n_steps if step_sizes is None else [float(h) for h in step_sizes]
        if len(sizes) < n_steps or any(not h > 0.0 for h in sizes):
            raise ValueError(f"step_sizes must hold {n_steps} positive steps, got {sizes}")
        self.step_sizes = sizes[len(sizes) - n_steps:] if n_steps else []
        if next_step is None:  # the first steps have no error estimate: start small
            next_step = self.dt if self.tol == 0.0 else self.dt * min(0.1, self.tol**0.5)
        self.next_step = float(next_step)
        #: error norm (in units of tol) of the last accepted estimated step, for (8.3)
        self.last_error = 1.0 if last_error is None else float(last_error)
        self.prepare = prepare
        self.n_rejected = 0
        if not (np.isfinite(lag_interval) and lag_interval >= 0.0):
            raise ValueError(f"lag_interval must be finite and >= 0, got {lag_interval!r}")
        self.lag_interval = float(lag_interval)
        if not (np.isfinite(lag_tol) and lag_tol >= 0.0):
            raise ValueError(f"lag_tol must be finite and >= 0, got {lag_tol!r}")
        self.lag_tol = float(lag_tol)
        if lag_next is None:
            lag_next = 0.0 if self.lag_tol > 0.0 else self.lag_interval
        #: the age of the newest evaluation at which the lag is evaluated again
        self.lag_next = float(lag_next)
        if lag_points is None:
            lag_points = [(0.0, self.history[-1][1])]
        #: (age, value) of the last evaluations of the lag, newest first (Eq. (8.4))
        self.lag_points = [(float(a), np.array(v, dtype=np.float64, order="C"))
                           for a, v in lag_points][: scheme.lag_order]
        #: how many times the problem's lag was evaluated
        self.n_lag_evaluations = 0
        self.noise = bool(noise)
        #: the Wiener increments of the last steps, oldest first (Eq. (8.6))
        self.noise_history = _newest([np.array(v, dtype=np.float64, order="C")
                                      for v in (noise_history or ())], scheme.steps - 1)

    @property
    def y(self) -> np.ndarray:
        """The newest state."""
        return self.history[-1][0]

    @property
    def lag(self) -> np.ndarray:
        """The newest lagged quantity."""
        return self.history[-1][1]

    @property
    def proposal(self) -> float:
        """The step :meth:`advance` tries next when h_max allows: dt, or
        min(dt, next_step) when adaptive."""
        return min(self.dt, self.next_step) if self.tol > 0.0 else self.dt

    def _attempt(self, h: float):
        """A step of size h from the history: (y_new, (lag_new, lag), gamma, order used,
        dW).

        lag_new is as the problem's rate returned it (maybe a deferred function),
        lag the extrapolated lag the step used, dW the step's Wiener increment
        (Eq. (8.6); None without noise).
        """
        past = self.history[::-1]
        sizes = [h, *self.step_sizes[::-1]]
        ratios = [sizes[j] / sizes[j + 1] for j in range(len(past) - 1)]
        alpha, gamma, extrap = self.scheme.coefficients(ratios)
        ys = tuple(y for y, _ in past)
        y_expl = _combine(tuple(alpha), ys[: len(alpha)])
        y_star = _combine(tuple(extrap), ys[: len(extrap)])
        dW = None
        if self.noise or self.noise_history:
            dW = self.problem.noise_increment(h) if self.noise else np.zeros_like(y_expl)
            increments = (dW, *self.noise_history[::-1])[: len(alpha)]
            y_expl = y_expl + _combine(noise_weights(alpha)[: len(increments)], increments)
        if self.lag_interval > 0.0:
            ages = [-(a + h) for a, _ in self.lag_points]
            lag = _combine(tuple(_extrapolation_weights(ages, 0.0)),
                           tuple(v for _, v in self.lag_points))
        elif len(extrap) <= self.scheme.lag_order:
            lag = _combine(tuple(extrap), tuple(lag for _, lag in past[: len(extrap)]))
        else:  # the lag through fewer levels than the state (SBDF3: linear)
            m = self.scheme.lag_order
            lag = _combine(tuple(_extrapolation_weights(self._past_times(m), h)),
                           tuple(lag for _, lag in past[:m]))
        hg = gamma * h
        if self.prepare is not None:
            self.prepare(h)
        ydot, lag_new = self.problem.rate(y_star, y_expl, hg, lag)
        y_new = y_expl + hg * ydot
        if self.noise:
            y_new = self.problem.reflect(y_new)
        return y_new, (lag_new, lag), gamma, len(alpha), dW

    def _lag_due(self, h: float) -> bool:
        """Whether the lag is evaluated after an accepted step of size h (Eq. (8.4))."""
        if self.lag_interval == 0.0:
            return True
        points = self.lag_points
        return len(points) < self.scheme.lag_order or points[0][0] + h >= self.lag_next

    def _accept(self, h: float, y_new: np.ndarray, lags, dW=None) -> None:
        lag_new, lag_used = lags
        if dW is not None:
            history = _newest([*self.noise_history, dW], self.scheme.steps - 1)
            # a noiseless continuation forgets the noise once its increments have aged out
            self.noise_history = history if self.noise or any(v.any() for v in history) else []
        if self._lag_due(h):
            lag_new = lag_new() if callable(lag_new) else lag_new
            self.n_lag_evaluations += 1
            if self.lag_interval > 0.0:
                lag_new = np.require(lag_new, np.float64, "C")
                older = [(a + h, v) for a, v in self.lag_points]
                if self.lag_tol > 0.0 and len(older) == self.scheme.lag_order:
                    self._next_lag_interval(older[0][0], lag_new, lag_used)
                self.lag_points = [(0.0, lag_new), *older][: self.scheme.lag_order]
        else:
            lag_new = lag_used
            self.lag_points = [(a + h, v) for a, v in self.lag_points]
        self.history.append((y_new, np.require(lag_new, np.float64, "C")))
        self.step_sizes.append(h)
        keep = self.scheme.steps + 1
        del self.history[:-keep]
        del self.step_sizes[: max(len(self.step_sizes) - (len(self.history) - 1), 0)]

    def _next_lag_interval(self, interval: float, lag_new: np.ndarray,
                           lag_extrapolated: np.ndarray) -> None:
        """Eq. (8.5): the interval to the next evaluation of the lag from the error of
        the extrapolation through ``scheme.lag_order`` evaluations over ``interval``."""
        e = self.problem.lag_error_norm(lag_new, lag_extrapolated) / self.lag_tol
        factor = SAFETY * max(e, 1e-10) ** (-1.0 / self.scheme.lag_order)
        factor = min(LAG_GROW_MAX, max(LAG_SHRINK_MIN, factor))
        self.lag_next = min(self.lag_interval, interval * factor)

    def _past_times(self, levels: int) -> list[float]:
        """Times of the newest ``levels`` history levels, newest first, from t_n = 0."""
        times = [0.0]
        for size in self.step_sizes[::-1][: levels - 1]:
            times.append(times[-1] - size)
        return times

    def local_error(self, y_new: np.ndarray, h: float, gamma: float, order: int):
        """Milne's estimate (8.2) of the local error of a step to y_new; None without history."""
        if len(self.history) < order + 1:
            return None
        times = self._past_times(order + 1)
        ys = tuple(y for y, _ in self.history[::-1][: order + 1])
        r = gamma * h / (h - times[-1])
        return _milne(y_new, tuple(_extrapolation_weights(times, h)), ys, r / (1.0 + r))

    def step(self, h: float | None = None) -> np.ndarray:
        """One step of Eq. (8.1) of size h (default dt), always accepted; the new state."""
        h = self.dt if h is None else float(h)
        y_new, lag_new, _, _, dW = self._attempt(h)
        self._accept(h, y_new, lag_new, dW)
        return y_new

    def advance(self, h_max: float) -> float:
        """One accepted adaptive step of at most h_max (and dt); returns its size.

        Tries ``next_step``; rejects while the error norm (8.2) exceeds 1 (or is
        not finite), shrinking the step; sets ``next_step`` by the PI controller
        (8.3) from the accepted step's error and the previous one's, without
        growth right after a rejection. With tol = 0 this is :meth:`step` of
        min(h_max, dt). Raises StepSizeError below H_MIN_FRACTION dt.
        """
        proposal = self.proposal
        h = min(float(h_max), proposal)
        if self.tol == 0.0:
            self.step(h)
            return h
        clipped = h < proposal  # shortened to land on h_max
        rejected = False
        while True:
            y_new, lag_new, gamma, order, _ = self._attempt(h)  # no noise: tol > 0
            est = self.local_error(y_new, h, gamma, order)
            err = 0.0 if est is None else self.problem.error_norm(est, y_new) / self.tol
            if np.isfinite(err) and err <= 1.0:
                self._accept(h, y_new, lag_new)
                if est is None:
                    factor = 1.0
                else:
                    k = order + 1
                    e = max(err, 1e-10)
                    factor = SAFETY * e ** (-0.7 / k) * max(self.last_error, 1e-10) ** (0.4 / k)
                    self.last_error = e
                factor = min(1.0 if rejected else self.scheme.max_ratio, max(SHRINK_MIN, factor))
                candidate = h * factor
                # a step shortened to land on h_max says little about the next one
                self.next_step = min(self.dt, max(candidate, proposal) if clipped else candidate)
                return h
            self.n_rejected += 1
            clipped, rejected = False, True
            shrink = SHRINK_MIN if not np.isfinite(err) else SAFETY * err ** (-1.0 / (order + 1))
            h *= min(SAFETY, max(SHRINK_MIN, shrink))
            if h < H_MIN_FRACTION * self.dt:
                raise StepSizeError(
                    f"the adaptive step fell to {h:.3g} (< {H_MIN_FRACTION:g} dt) with error "
                    f"norm {err:.3g} x tol = {self.tol:g}: the solution is not smooth in time "
                    f"(a blow-up?)"
                )
