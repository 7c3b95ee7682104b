"""Slender-body operators: local L, resistive-force limit, non-local K (docs/model.md §6)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import fresnel

from sperm import Params
from sperm import flagellum as fl
from sperm.hydro import slender

PARAMS = Params(Sp=4.0, mu_a=0.0)
#: points common to every grid below (Nf - 1 divisible by 4)
S_CHECK = np.array([0.0, 0.25, 0.5, 0.75, 1.0])


def _order(sizes, errors):
    ds = 1.0 / (np.asarray(sizes) - 1.0)
    return np.polyfit(np.log(ds), np.log(errors), 1)[0]


class Arc:
    """phi = k s + p: a circular arc with exact x(s)."""

    k, p = 2.0, 0.3

    def phi(self, s):
        return self.k * s + self.p

    def x(self, s):
        k, p = self.k, self.p
        return np.stack([(np.sin(k * s + p) - np.sin(p)) / k,
                         (np.cos(p) - np.cos(k * s + p)) / k, 0 * s], -1)


class Clothoid:
    """phi = a s^2 + p: curvature 2 a s varies along s; x(s) from Fresnel integrals."""

    a, p = 2.5, -0.4

    def phi(self, s):
        return self.a * s**2 + self.p

    def x(self, s):
        scale = np.sqrt(np.pi / (2 * self.a))
        fs, fc = fresnel(np.asarray(s) / scale)  # int_0^s sin(a u^2) du = scale * S(s/scale)
        ic, is_ = scale * fc, scale * fs
        c, sn = np.cos(self.p), np.sin(self.p)
        return np.stack([c * ic - sn * is_, sn * ic + c * is_, 0 * ic], -1)


def _force(s):
    return np.stack([np.cos(2 * s) + s, np.sin(3 * s), 0.5 * s**2 - 0.2], -1)


def _reference_k(curve, s):
    """K[f](s) from its definition by adaptive quadrature, split at s' = s."""
    t = np.array([np.cos(curve.phi(s)), np.sin(curve.phi(s)), 0.0])
    eye_tt = np.eye(3) + np.outer(t, t)
    xs, fs = curve.x(np.array(s)), _force(np.array(s))

    def integrand(sp, a):
        r = xs - curve.x(np.array(sp))
        d = np.linalg.norm(r)
        g = (np.eye(3) + np.outer(r, r) / d**2) / d
        return (g @ _force(np.array(sp)) - eye_tt @ fs / abs(s - sp))[a]

    out = np.zeros(3)
    for a in range(3):
        for lo, hi in ((0.0, s), (s, 1.0)):
            if hi > lo:
                out[a] += quad(integrand, lo, hi, args=(a,), epsabs=1e-12, epsrel=1e-12,
                               limit=200)[0]
    return out


@pytest.mark.parametrize("curve", [Arc(), Clothoid()], ids=["arc", "clothoid"])
def test_nonlocal_operator_converges_at_second_order_to_its_definition(curve):
    reference = np.array([_reference_k(curve, s) for s in S_CHECK])
    sizes = (81, 161, 321)
    errors = []
    for nf in sizes:
        s = fl.grid(nf)
        k = slender.nonlocal_operator(curve.x(s), curve.phi(s), _force(s))
        rows = np.rint(S_CHECK * (nf - 1)).astype(int)
        errors.append(np.abs(k[rows] - reference).max(axis=1))
    errors = np.array(errors)
    for j, s in enumerate(S_CHECK):  # every checked point, the two ends included
        assert 1.9 < _order(sizes, errors[:, j]) < 2.1, f"order at s = {s}"
    assert errors[-1].max() < 2e-5 * np.abs(reference).max()


def test_discrete_shape_converges_as_ds2_log():
    """With x from the cumulative trapezoid of t (as in a run), K converges as ds^2 ln(1/ds).

    The discrete chords are shorter than the arc length by the relative O(ds^2)
    kappa^2 ds^2 / 12 at every separation, and the Stokeslet sum (of size ln Nf) feels
    it against the exact subtraction 1/|s - s'|: error C ds^2 ln(1/ds) (docs/model.md §6.3).
    """
    curve = Clothoid()
    reference = np.array([_reference_k(curve, s) for s in S_CHECK[[0, 2, 4]]])
    sizes = np.array((81, 161, 321))
    errors = []
    for nf in sizes:
        s = fl.grid(nf)
        phi = curve.phi(s)
        k = slender.nonlocal_operator(fl.shape(phi, curve.x(np.zeros(1))[0]), phi, _force(s))
        errors.append(np.abs(k[[0, (nf - 1) // 2, -1]] - reference).max())
    ds = 1.0 / (sizes - 1.0)
    slope = np.polyfit(np.log(ds**2 * np.log(1 / ds)), np.log(errors), 1)[0]
    assert 0.97 < slope < 1.03
    assert errors[-1] < 2e-4


@pytest.mark.parametrize("phi0", [0.0, 0.7])
def test_straight_filament_exact(phi0, rng):
    """Straight line: G(R) = (I + tt)/|s - s'|, so K[f] = (I + tt) int (f(s') - f(s))/|s - s'|.

    For f = f0 + f1 s + f2 s^2 this is (I + tt)[f1 (1 - 2 s) + f2 (1/2 + s - 3 s^2)],
    zero for uniform f; the discrete operator reproduces it to round-off.
    """
    nf = 33
    s = fl.grid(nf)
    phi = np.full(nf, phi0)
    x = fl.shape(phi, rng.normal(size=3))
    f0, f1, f2 = rng.normal(size=(3, 3))
    t = fl.tangent(phi)
    eye_tt = np.eye(3) + np.einsum("ia,ib->iab", t, t)
    np.testing.assert_allclose(slender.nonlocal_operator(x, phi, np.tile(f0, (nf, 1))), 0.0,
                               atol=1e-12)
    f = f0 + np.outer(s, f1) + np.outer(s**2, f2)
    exact = np.einsum("iab,ib->ia", eye_tt,
                      np.outer(1 - 2 * s, f1) + np.outer(0.5 + s - 3 * s**2, f2))
    np.testing.assert_allclose(slender.nonlocal_operator(x, phi, f), exact, atol=1e-11)
    np.testing.assert_allclose(slender.nonlocal_matrix(x, phi) @ f.ravel(), exact.ravel(),
                               atol=1e-11)


def test_matrix_is_the_operator_and_planar_block_decouples(rng):
    nf = 25
    s = fl.grid(nf)
    phi = 1.3 * np.sin(2 * s) + 0.2
    x = fl.shape(phi, rng.normal(size=3))
    f = rng.normal(size=(nf, 3))
    m = slender.nonlocal_matrix(x, phi)
    k = slender.nonlocal_operator(x, phi, f)
    np.testing.assert_allclose(m @ f.ravel(), k.ravel(), rtol=1e-12, atol=1e-12)
    mp = slender.nonlocal_matrix(x, phi, planar=True)
    assert mp.shape == (2 * nf, 2 * nf)
    np.testing.assert_allclose(mp @ f[:, :2].ravel(), k[:, :2].ravel(), rtol=1e-12, atol=1e-12)
    # z decouples from x, y for a planar curve
    mz = m.reshape(nf, 3, nf, 3)
    assert not np.any(mz[:, 2, :, :2])
    assert not np.any(mz[:, :2, :, 2])


def test_weighted_symmetry_holds_except_for_the_end_rows(rng):
    """diag(w) K is symmetric apart from the end-jump terms (rows s = 0 and s = 1)."""
    nf = 21
    s = fl.grid(nf)
    phi = 2.0 * s - 0.5 * s**3
    x = fl.shape(phi)
    wk = np.repeat(fl.s_weight(nf), 3)[:, None] * slender.nonlocal_matrix(x, phi)
    asym = (wk - wk.T).reshape(nf, 3, nf, 3)
    inner = slice(3, nf - 3)  # block rows and columns untouched by the end stencils
    np.testing.assert_allclose(asym[inner, :, inner, :], 0.0, atol=1e-13)
    np.testing.assert_allclose(asym[1:-1, :, 1:-1, :], 0.0, atol=1e-13)
    assert np.abs(asym[0]).max() > 1e-3  # the discrete K is not weighted-symmetric


def test_local_operator_straight_rod_and_resistive_force_limit(rng):
    p = PARAMS
    phi = np.full(5, 0.9)
    t, n = fl.tangent(phi), fl.normal(phi)
    np.testing.assert_allclose(slender.local_operator(phi, t, p), t / p.xi_par, rtol=1e-14)
    np.testing.assert_allclose(slender.local_operator(phi, n, p), n / p.xi_perp, rtol=1e-14)
    # resistive-force theory: unit tangential / normal motion needs xi_par / xi_perp per length
    np.testing.assert_allclose(slender.local_resistance(phi, t, p), p.xi_par * t, rtol=1e-14)
    np.testing.assert_allclose(slender.local_resistance(phi, n, p), p.xi_perp * n, rtol=1e-14)
    c = np.log(p.epsilon**2 * np.e)
    assert p.xi_perp == pytest.approx(1 / (2 - c))
    assert p.xi_par == pytest.approx(-1 / (2 * c))
    # L L^-1 is the in-plane identity on arbitrary curves
    phi = rng.normal(size=9)
    v = rng.normal(size=(9, 3))
    v[:, 2] = 0.0
    back = slender.local_operator(phi, slender.local_resistance(phi, v, p), p)
    np.testing.assert_allclose(back, v, rtol=1e-12, atol=1e-14)
    # the slender limit: normal drag tends to twice the tangential drag as epsilon -> 0
    ratios = [Params(Sp=1.0, mu_a=0.0, epsilon=e) for e in (1e-2, 1e-6, 1e-30)]
    ratios = [q.xi_perp / q.xi_par for q in ratios]
    assert ratios[0] < ratios[1] < ratios[2] < 2.0
    assert ratios[2] == pytest.approx(2.0, rel=0.02)


def test_balance_projections_converge_at_second_order():
    """phi_s u_n - du_t/ds = -t.u_s and u_t phi_s + du_n/ds = n.u_s, to second order."""
    curve = Clothoid()
    sizes = (21, 41, 81, 161)
    errors = []
    for nf in sizes:
        s = fl.grid(nf)
        phi = curve.phi(s)
        u = np.stack([s**2, np.sin(2 * s), np.cos(s)], -1)
        u_s = np.stack([2 * s, 2 * np.cos(2 * s), -np.sin(s)], -1)
        a_t, a_n = slender.balance_projections(phi, u)
        t, n = fl.tangent(phi), fl.normal(phi)
        e = max(np.abs(a_t + np.sum(t * u_s, 1)).max(), np.abs(a_n - np.sum(n * u_s, 1)).max())
        errors.append(e)
    assert 1.9 < _order(sizes, errors) < 2.1


def test_bad_shapes_raise():
    nf = 11
    s = fl.grid(nf)
    x = fl.shape(s)
    with pytest.raises(ValueError, match="f must have shape"):
        slender.nonlocal_operator(x, s, np.zeros((nf, 2)))
    with pytest.raises(ValueError, match="x must have shape"):
        slender.nonlocal_matrix(x[:-1], s)
    with pytest.raises(ValueError, match="phi"):
        slender.balance_projections(np.zeros((2, nf)), x)
    # K is one compiled call without checks: its arguments are checked before it
    bad = np.zeros((nf, 3))
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="f contains NaN"):
        slender.nonlocal_operator(x, s, bad)
    with pytest.raises(ValueError, match="x must be below 2\\^50"):
        slender.nonlocal_operator(x + 2.0**51, s, np.ones((nf, 3)))
