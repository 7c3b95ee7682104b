"""Thresholds of the straight swimmer's linear stability (paper section III A; docs/model.md §9).

The linearised problem, its collocation and spectrum are in
:mod:`sperm.analysis.linearised`; the base end and the head in
:mod:`sperm.analysis.head_spec`. This module searches the activity mu_a for
the Hopf bifurcation (the dominant Re sigma crosses 0) and the second
bifurcation (the dominant complex pair reaches the real axis), docs/model.md
§9.5, and gives the functional interface: :func:`spectrum`,
:func:`dominant_eigenvalue`, :func:`thresholds`, :func:`hopf_threshold` and
:func:`stability` on a grid of (Sp, mu_a). Each takes the base and head as one
:class:`~sperm.analysis.head_spec.HeadSpec` (default: the free base with the
swimmer's own head, ``Params.head_semi_axes``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from flowviz.runfile import checks
from sperm.analysis.head_spec import HeadSpec
from sperm.analysis.linearised import N_CHEB, LinearisedSwimmer, Spectrum
from sperm.params import ParameterError, Params

__all__ = [
    "MU_A_MAX",
    "N_SCAN",
    "Thresholds",
    "dominant_eigenvalue",
    "hopf_threshold",
    "spectrum",
    "stability",
    "thresholds",
]

#: default upper end of the mu_a range searched for thresholds
MU_A_MAX = 30000.0
#: default number of scan points (geometric in mu_a) that bracket the thresholds
N_SCAN = 40


@dataclass(frozen=True)
class Thresholds:
    """Bifurcations of the straight swimmer at one sperm number.

    Sp : float
    mua_hopf : float or None
        Activity where the dominant Re sigma crosses 0 (onset of oscillation).
    mua_second : float or None
        Activity above mua_hopf where Im sigma of the dominant mode reaches 0.
    omega_hopf : float or None
        Im sigma at the Hopf point (angular frequency, units 1/tau0).
    """

    Sp: float
    mua_hopf: float | None
    mua_second: float | None
    omega_hopf: float | None

    def to_dict(self) -> dict[str, float | None]:
        """Plain dict (JSON-ready; None for a threshold not found)."""
        return {
            "Sp": self.Sp,
            "mua_hopf": self.mua_hopf,
            "mua_second": self.mua_second,
            "omega_hopf": self.omega_hopf,
        }


def _second_indicator(problem: LinearisedSwimmer, mu_a: float) -> float:
    """(Im sigma)^2 if the dominant mode is complex, else -((sigma1 - sigma2)/2)^2.

    sigma2 is the real eigenvalue nearest the (real) dominant sigma1. The
    function is continuous where a complex pair collides on the real axis
    and splits, and changes sign there (the second bifurcation).
    """
    sigma = problem.spectrum(mu_a).sigma
    top = sigma[0]
    if top.imag != 0.0:
        return top.imag**2
    real = sigma[1:][sigma[1:].imag == 0.0].real
    if real.size == 0:
        return -math.inf
    gap = np.min(np.abs(real - top.real))
    return -((gap / 2.0) ** 2)


def thresholds(
    params: Params,
    head: HeadSpec | None = None,
    n_cheb: int = N_CHEB,
    mu_a_max: float = MU_A_MAX,
    n_scan: int = N_SCAN,
) -> Thresholds:
    """The Hopf and second bifurcations for mu_a in [0, mu_a_max] at ``params.Sp`` (§9.5).

    The dominant Re sigma is evaluated at mu_a = 0 and at ``n_scan`` points
    geometrically spaced from mu_a_max/1000 to mu_a_max; the first interval
    where it changes sign from negative to positive is refined by brentq
    (the Hopf threshold; omega_hopf = Im sigma there). Above it the first
    scan point where the dominant mode is real brackets the second
    bifurcation, refined by brentq on :func:`_second_indicator`. A
    threshold not bracketed in the range is None. ``params.mu_a`` is not used;
    ``head`` and ``n_cheb`` as in :class:`LinearisedSwimmer`.
    """
    problem = LinearisedSwimmer(params, head, n_cheb)
    checks.positive("mu_a_max", mu_a_max, error=ParameterError)
    checks.integer("n_scan", n_scan, 2, error=ParameterError)
    grid = np.concatenate([[0.0], np.geomspace(mu_a_max / 1000.0, mu_a_max, n_scan)])
    sp = params.Sp
    growth = [problem.dominant(grid[0])]
    hopf = None
    for i in range(1, len(grid)):
        growth.append(problem.dominant(grid[i]))
        if growth[i - 1].real < 0.0 <= growth[i].real:
            hopf = i
            break
    if hopf is None:
        return Thresholds(Sp=sp, mua_hopf=None, mua_second=None, omega_hopf=None)
    mua_hopf = scipy.optimize.brentq(
        lambda m: problem.dominant(m).real, grid[hopf - 1], grid[hopf], xtol=1e-10, rtol=1e-12
    )
    omega_hopf = abs(problem.dominant(mua_hopf).imag)
    mua_second = None
    if omega_hopf > 0.0:
        lower = mua_hopf
        for upper in grid[hopf:]:
            if _second_indicator(problem, upper) < 0.0:
                mua_second = scipy.optimize.brentq(
                    lambda m: _second_indicator(problem, m), lower, upper, xtol=1e-10, rtol=1e-12
                )
                break
            lower = upper
    return Thresholds(Sp=sp, mua_hopf=mua_hopf, mua_second=mua_second, omega_hopf=omega_hopf)


def spectrum(
    params: Params, head: HeadSpec | None = None, n_cheb: int = N_CHEB, modes: bool = False
) -> Spectrum:
    """Spectrum of the straight swimmer at ``params`` (:meth:`LinearisedSwimmer.spectrum`)."""
    return LinearisedSwimmer(params, head, n_cheb).spectrum(modes=modes)


def dominant_eigenvalue(
    params: Params, head: HeadSpec | None = None, n_cheb: int = N_CHEB
) -> complex:
    """The eigenvalue of largest real part at ``params`` (Im >= 0 for a complex pair)."""
    return LinearisedSwimmer(params, head, n_cheb).dominant()


def hopf_threshold(
    params: Params,
    head: HeadSpec | None = None,
    n_cheb: int = N_CHEB,
    mu_a_max: float = MU_A_MAX,
) -> tuple[float, float]:
    """(mua_hopf, omega_hopf) at ``params`` (its mu_a not used); ValueError if none.

    The straight state is linearly stable for mu_a < mua_hopf and oscillates with
    angular frequency omega_hopf (units 1/tau0) just above it.
    """
    found = thresholds(params, head, n_cheb, mu_a_max)
    if found.mua_hopf is None:
        raise ValueError(
            f"no Hopf bifurcation for mu_a in [0, mu_a_max = {mu_a_max:g}] at Sp = {params.Sp:g}"
        )
    return found.mua_hopf, found.omega_hopf


def stability(
    Sp: float | np.ndarray,
    mu_a: float | np.ndarray,
    *,
    head: HeadSpec | None = None,
    n_cheb: int = N_CHEB,
    **model: float,
) -> np.ndarray:
    """Dominant eigenvalue sigma(Sp, mu_a) of the straight swimmer on a grid of Sp, mu_a.

    The linear stability of docs/model.md §9: the eigenvalue of largest real part of
    the linearised problem (Chebyshev collocation), Re sigma > 0 above the Hopf
    threshold.

    Parameters
    ----------
    Sp, mu_a : float or float array
        Sperm numbers and activities, broadcast against each other.
    head : HeadSpec, optional
        The base condition and the head; default the free base with the
        ``head_semi_axes`` of ``Params(**model)``.
    n_cheb : int, optional
        Chebyshev collocation points.
    **model : float
        Other fields of sperm.Params (mu, zeta, eta, fbar, D, epsilon).

    Returns
    -------
    complex array
        sigma, of the broadcast shape of ``Sp`` and ``mu_a`` (Im >= 0 for a complex
        pair), units 1/tau0.
    """
    sp_b, mu_b = np.broadcast_arrays(np.asarray(Sp, dtype=float), np.asarray(mu_a, dtype=float))
    out = np.empty(sp_b.shape, dtype=complex)
    problems: dict[float, LinearisedSwimmer] = {}
    for index in np.ndindex(sp_b.shape):
        sp = float(sp_b[index])
        if sp not in problems:
            params = Params(Sp=sp, mu_a=float(mu_b[index]), **model)
            problems[sp] = LinearisedSwimmer(params, head, n_cheb)
        out[index] = problems[sp].dominant(float(mu_b[index]))
    return out
