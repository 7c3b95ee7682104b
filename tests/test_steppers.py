"""The time steppers (sperm.steppers, docs/model.md section 8) on ODEs with exact answers.

Every registered scheme at its order, with and without the lagged loop, at fixed and
varying steps; the multirate and adaptive lag; the Milne estimate and the adaptive
step controller.
"""

from __future__ import annotations

import numpy as np
import pytest

from sperm.steppers import SCHEMES, Stepper, get_scheme


# -- schemes on an ODE with an exact answer ---------------------------------------------
class _Riccati:
    """y' = -y^2 (y = 1/(1 + t)), split as implicit -lam y + explicit (lam y) + lagged loop.

    The lagged quantity z solves the algebraic loop z = g z + (1 - g) y^2 (so z = y^2)
    with gain g = 0.7, evaluated once per rate call from the previous z, like the
    swimmer's disturbance velocity (gains in [0, 0.8], docs/model.md §8.2):
    ydot = -lam y_new + lam y_star - z_lag.
    """

    lam, gain = 20.0, 0.7

    def rate(self, y_star, y_expl, h, lag):
        ydot = (-self.lam * y_expl + self.lam * y_star - lag) / (1.0 + h * self.lam)
        y_new = y_expl + h * ydot
        return ydot, self.gain * lag + (1.0 - self.gain) * y_new**2


def _riccati_error(name: str, dt: float, t_end: float = 2.0) -> float:
    y0 = np.array([1.0])
    stepper = Stepper(get_scheme(name), _Riccati(), dt, [(y0, y0**2)])
    for _ in range(round(t_end / dt)):
        stepper.step()
    return abs(stepper.y[0] - 1.0 / (1.0 + t_end))


@pytest.mark.parametrize("name", sorted(SCHEMES))
def test_every_scheme_has_its_order(name):
    """With the lagged loop: the order of the lag's extrapolation through lag_order
    levels, min(order, lag_order) (SBDF3 extrapolates the lag linearly: 2)."""
    dts = np.array([0.02, 0.01, 0.005, 0.0025])
    errors = np.array([_riccati_error(name, dt) for dt in dts])
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    scheme = get_scheme(name)
    order = min(scheme.order, scheme.lag_order)
    assert order - 0.15 < slope < order + 0.3, (name, slope, errors)


class _RiccatiSplit:
    """y' = -y^2 split as implicit -lam y + explicit (lam y - y^2), no lagged loop."""

    lam = 20.0

    def rate(self, y_star, y_expl, h, lag):
        return (-self.lam * y_expl + self.lam * y_star - y_star**2) / (1.0 + h * self.lam), lag


def _split_error(name: str, steps: np.ndarray, t_end: float = 2.0) -> float:
    """From the exact solution at the scheme's past levels (before t = 0, spaced as the
    first steps), so that the lower-order start steps do not enter."""
    scheme = get_scheme(name)
    past = steps[: scheme.steps][::-1]
    t = -np.concatenate([np.cumsum(past[::-1])[::-1], [0.0]])
    history = [(np.array([1.0 / (1.0 + tk)]), np.zeros(1)) for tk in t]
    stepper = Stepper(scheme, _RiccatiSplit(), steps.max(), history, step_sizes=list(past))
    for h in steps:
        stepper.step(h)
    return abs(stepper.y[0] - 1.0 / (1.0 + t_end))


@pytest.mark.parametrize("name", sorted(SCHEMES))
@pytest.mark.parametrize("variable", [False, True])
def test_without_a_lag_every_scheme_has_its_full_order(name, variable):
    """The state's own dynamics at the scheme's order (SBDF3: 3), at fixed steps and at
    steps varying smoothly, h_max / h_min = 4 with ratios within max_ratio. (From rest
    a k-step scheme starts with SBDF1: at fixed steps its O(h^2) local error limits
    SBDF3 to order 2; the adaptive runs take their first steps at dt min(0.1, tol^1/2).)"""
    counts = np.array([100, 200, 400, 800])
    errors = []
    for n in counts:
        weights = 1.0 + 0.6 * np.sin(6.0 * np.pi * np.arange(n) / n) * variable
        steps = 2.0 * weights / np.sum(weights)
        assert np.max(steps[1:] / steps[:-1]) < get_scheme(name).max_ratio
        errors.append(_split_error(name, steps))
    slope = np.polyfit(np.log(1.0 / counts), np.log(errors), 1)[0]
    order = get_scheme(name).order
    assert order - 0.15 < slope < order + 0.3, (name, slope, errors)


def test_sbdf3_coefficients_are_exact_for_cubics_at_any_step_ratios(rng):
    """BDF3 is p(t_{n+1}) = sum_j alpha_j p(t_{n+1-j}) + gamma h_n p'(t_{n+1}) for every
    cubic p, its extrapolation exact for every quadratic, at any step ratios."""
    scheme = get_scheme("sbdf3")
    for w1, w0 in rng.uniform(0.2, 1.5, size=(20, 2)):
        alpha, gamma, extrap = scheme.coefficients((w1, w0))
        h = 0.3
        t = np.array([0.0, -h / w1, -h / w1 - h / (w1 * w0)])  # t_n, t_{n-1}, t_{n-2}
        for degree in range(4):
            p = np.polynomial.Polynomial(rng.normal(size=degree + 1))
            assert sum(a * p(tj) for a, tj in zip(alpha, t, strict=True)) \
                + gamma * h * p.deriv()(h) == pytest.approx(p(h), rel=1e-11, abs=1e-11)
            if degree <= 2:
                assert sum(e * p(tj) for e, tj in zip(extrap, t, strict=True)) \
                    == pytest.approx(p(h), rel=1e-11, abs=1e-11)


def test_sbdf3_coefficients_at_equal_steps_and_its_zero_stability_bound():
    """BDF3 at equal steps, (18 y^n - 9 y^{n-1} + 2 y^{n-2})/11 + 6/11 h ydot with the
    extrapolation 3 y^n - 3 y^{n-1} + y^{n-2}; at constant ratios omega the spurious
    roots of z^3 = sum_j alpha_j z^{2-j} stay inside the unit circle up to (1 + sqrt 5)/2
    and leave it beyond, so the controller's max_ratio = 1.5 keeps the steps stable."""
    scheme = get_scheme("sbdf3")
    alpha, gamma, extrap = scheme.coefficients((1.0, 1.0))
    np.testing.assert_allclose(alpha, (18 / 11, -9 / 11, 2 / 11), rtol=1e-14)
    assert gamma == pytest.approx(6 / 11, rel=1e-14)
    np.testing.assert_allclose(extrap, (3.0, -3.0, 1.0), rtol=1e-14)

    def spurious(omega):
        a = scheme.coefficients((omega, omega))[0]
        return np.sort(np.abs(np.roots([1.0, -a[0], -a[1], -a[2]])))[:2].max()

    golden = (1.0 + np.sqrt(5.0)) / 2.0
    assert spurious(scheme.max_ratio) < 0.9
    assert spurious(golden - 1e-3) < 1.0 < spurious(golden + 1e-2)


def _riccati_multirate(lag_interval: float, dt: float = 1e-3, t_end: float = 2.0):
    y0 = np.array([1.0])
    stepper = Stepper(get_scheme("sbdf2"), _Riccati(), dt, [(y0, y0**2)],
                      lag_interval=lag_interval)
    for _ in range(round(t_end / dt)):
        stepper.step()
    return abs(stepper.y[0] - 1.0 / (1.0 + t_end)), stepper.n_lag_evaluations


def test_multirate_lag_is_second_order_in_its_interval():
    """Eq. (8.4): the loop evaluated every H only, in between extrapolated linearly in
    time from its last two evaluations; at a small fixed step the error is the lag's,
    O(H^2), and the loop (gain 0.7) is evaluated about t_end / H times."""
    intervals = np.array([0.08, 0.04, 0.02])
    runs = [_riccati_multirate(H) for H in intervals]
    errors = np.array([e for e, _ in runs])
    slope = np.polyfit(np.log(intervals), np.log(errors), 1)[0]
    assert 1.8 < slope < 2.3, (slope, errors)
    for H, (_, n) in zip(intervals, runs, strict=True):
        assert abs(n - 2.0 / H) <= 2, (H, n)
    every_step, n = _riccati_multirate(0.0)
    assert n == 2000
    assert every_step < errors[-1] / 10.0


class _RiccatiLag(_Riccati):
    def lag_error_norm(self, new, extrapolated):
        return float(np.max(np.abs(new - extrapolated)) / np.max(np.abs(new)))


def _riccati_adaptive_lag(lag_tol: float, dt: float = 1e-3, t_end: float = 2.0):
    """(error, evaluations, the evaluations' times) with adaptive lag intervals up to 0.1."""
    y0 = np.array([1.0])
    stepper = Stepper(get_scheme("sbdf2"), _RiccatiLag(), dt, [(y0, y0**2)],
                      lag_interval=0.1, lag_tol=lag_tol)
    times = []
    for k in range(round(t_end / dt)):
        n = stepper.n_lag_evaluations
        stepper.step()
        if stepper.n_lag_evaluations > n:
            times.append((k + 1) * dt)
    return abs(stepper.y[0] - 1.0 / (1.0 + t_end)), stepper.n_lag_evaluations, np.array(times)


def test_adaptive_lag_intervals_follow_their_tolerance():
    """Eq. (8.5): the lag's relative extrapolation error held near lag_tol. The lag's
    error is O(H^2) with H ~ lag_tol^(1/2), so the run's error falls about as lag_tol
    (measured slope 0.86 over 1e-2..1e-5) and the evaluations grow (0.38); the intervals
    start at the step, lengthen as the lag z = 1/(1 + t)^2 slows down (z'' = 6/(1 + t)^4)
    and never exceed lag_interval."""
    tols = np.array([1e-2, 1e-3, 1e-4, 1e-5])
    runs = [_riccati_adaptive_lag(tol) for tol in tols]
    errors = np.array([e for e, _, _ in runs])
    counts = np.array([n for _, n, _ in runs])
    assert np.all(np.diff(errors) < 0), errors
    assert np.all(np.diff(counts) > 0), counts
    slope = np.polyfit(np.log(tols), np.log(errors), 1)[0]
    assert 0.7 < slope < 1.2, (slope, errors)
    growth = np.polyfit(np.log(tols), np.log(counts), 1)[0]
    assert -0.6 < growth < -0.3, (growth, counts)
    intervals = np.diff(runs[2][2])
    assert intervals[0] == pytest.approx(1e-3)
    assert intervals[-5:].mean() > 4.0 * intervals[5:10].mean(), intervals
    assert intervals.max() <= 0.1 + 1e-3


def _riccati_variable_error(n_steps: int, t_end: float = 2.0) -> float:
    """SBDF2 on the Riccati problem, steps h_k proportional to 1 + 0.6 sin(6 pi k / n)."""
    weights = 1.0 + 0.6 * np.sin(6.0 * np.pi * np.arange(n_steps) / n_steps)
    steps = t_end * weights / weights.sum()
    y0 = np.array([1.0])
    stepper = Stepper(get_scheme("sbdf2"), _Riccati(), steps.max(), [(y0, y0**2)])
    for h in steps:
        stepper.step(h)
    return abs(stepper.y[0] - 1.0 / (1.0 + t_end))


def test_variable_step_sbdf2_keeps_order_2():
    """Smoothly varying steps, h_max / h_min = 4 (Wang & Ruuth coefficients, docs §8.6)."""
    counts = np.array([100, 200, 400, 800])
    errors = np.array([_riccati_variable_error(n) for n in counts])
    slope = np.polyfit(np.log(1.0 / counts), np.log(errors), 1)[0]
    assert 1.85 < slope < 2.3, (slope, errors)


class _Decay:
    """y' = -y, all implicit: SBDF2 is plain variable-step BDF2 here."""

    def rate(self, y_star, y_expl, h, lag):
        return -y_expl / (1.0 + h), lag

    def error_norm(self, est, y):
        return float(np.max(np.abs(est)))


@pytest.mark.parametrize(("name", "ratios"),
                         [("sbdf2", (1.0, 1.0)), ("sbdf2", (1.7, 0.6)), ("sbdf2", (0.5, 1.3)),
                          ("sbdf3", (1.0, 1.0, 1.0)), ("sbdf3", (1.4, 0.6, 1.2)),
                          ("sbdf3", (0.5, 1.3, 0.8))])
def test_milne_estimate_is_the_local_error_of_bdf(name, ratios):
    """Eq. (8.2) against the true local error: from exact past values y = e^-t, one step.

    The estimate r/(1 + r) (y_new - y_pred) must equal y_new - e^-t_new to leading
    order in h for any step ratios (here within 3 % at h = 0.01), for BDF2 and BDF3.
    """
    h = 0.01
    sizes = [h]
    for w in ratios:  # h_n / h_{n-1}, h_{n-1} / h_{n-2}, ...
        sizes.append(sizes[-1] / w)
    past = sizes[1:][::-1]  # oldest first
    t = np.concatenate([[0.0], np.cumsum(past)])
    history = [(np.exp(-tk) * np.ones(1), np.zeros(1)) for tk in t]
    stepper = Stepper(get_scheme(name), _Decay(), 1.0, history, step_sizes=past)
    y_new, _, gamma, order, _ = stepper._attempt(h)
    est = stepper.local_error(y_new, h, gamma, order)
    true = y_new - np.exp(-(t[-1] + h))
    assert order == get_scheme(name).order
    assert abs(est[0] / true[0] - 1.0) < 0.03, (est, true)


def _riccati_adaptive(tol: float, t_end: float = 2.0):
    y0 = np.array([1.0])
    stepper = Stepper(get_scheme("sbdf2"), _RiccatiAdaptive(), 0.2, [(y0, y0**2)], tol=tol)
    t, n = 0.0, 0
    while t < t_end - 1e-12:
        t += stepper.advance(t_end - t)
        n += 1
    return abs(stepper.y[0] - 1.0 / (1.0 + t_end)), n, stepper


class _RiccatiAdaptive(_Riccati):
    def error_norm(self, est, y):
        return float(np.max(np.abs(est)))


def test_adaptive_steps_follow_the_tolerance():
    """Error per step ~ tol: the global error falls with tol, the steps grow as tol^(-1/3)."""
    err_loose, n_loose, _ = _riccati_adaptive(1e-5)
    err_tight, n_tight, tight = _riccati_adaptive(1e-8)
    assert err_tight < err_loose / 100.0, (err_loose, err_tight)
    assert 5.0 < n_tight / n_loose < 20.0, (n_loose, n_tight)  # 1000^(1/3) = 10
    assert all(h <= 0.2 for h in tight.step_sizes)


def test_adaptive_step_gives_up_on_a_non_finite_rate():
    class Broken(_RiccatiAdaptive):
        def rate(self, y_star, y_expl, h, lag):
            return np.full_like(y_expl, np.nan), lag

    from sperm.steppers import StepSizeError

    y0 = np.array([1.0])
    stepper = Stepper(get_scheme("sbdf2"), Broken(), 0.1, [(y0, y0), (y0, y0), (y0, y0)],
                      tol=1e-6)
    with pytest.raises(StepSizeError, match="adaptive step fell"):
        stepper.advance(0.1)


def test_unknown_scheme_is_rejected():
    from sperm import ParameterError

    with pytest.raises(ParameterError, match="scheme"):
        get_scheme("rk4")
