"""Linear stability of the straight swimmer (sperm.analysis.stability, docs/model.md §9).

Trusted peers: the analytic beam modes (passive limits), and, for the active
problem with D = 0, the exact characteristic equation written here
independently: with nbar eliminated the collocated ODE has constant
coefficients, phi_ssss + chi(sigma) phi_ss + Sp^4 sigma phi = 0, so phi is a
sum of four exponentials and the boundary conditions give a 4 x 4 determinant
whose roots are the exact eigenvalues.
"""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from sperm import ParameterError, Params
from sperm.analysis import stability as st
from sperm.analysis.head_spec import HEAD_RADIUS, HeadSpec, head_friction_factors
from sperm.analysis.linearised import LinearisedSwimmer, chebyshev_collocation
from sperm.cli import main
from sperm.cli._args import parse_list


# -- exact solutions (independent of the package's discretisation) ----------
def beam_roots(equation: str, count: int) -> np.ndarray:
    """First ``count`` positive roots b of a beam's frequency equation."""
    f = {
        "free": lambda b: math.cosh(b) * math.cos(b) - 1.0,  # free-free
        "clamped": lambda b: math.cosh(b) * math.cos(b) + 1.0,  # clamped-free
        "hinged": lambda b: math.tan(b) - math.tanh(b),  # pinned-free
    }[equation]
    roots = []
    grid = np.linspace(0.5, 4.0 * count + 4.0, 4000)
    for lo, hi in itertools.pairwise(grid):
        if equation == "hinged" and math.cos(lo) * math.cos(hi) <= 0.0:
            continue  # a pole of tan, not a root
        if f(lo) * f(hi) < 0.0:
            roots.append(scipy.optimize.brentq(f, lo, hi, xtol=1e-15, rtol=1e-15))
        if len(roots) == count:
            break
    return np.array(roots)


def spheroid_factors(aspect: float, friction: str = "exact") -> tuple[float, float]:
    """(D^n, D^Omega) of a prolate spheroid of aspect ratio a1/a2, relative to the sphere a1.

    Exact: Y^A = (16/3) e^3 / (2e + (3e^2 - 1) L) and
    Y^C = (4/3) e^3 (2 - e^2) / ((1 + e^2) L - 2e), e = (1 - 1/R_h^2)^(1/2),
    L = ln((1 + e)/(1 - e)) (Kim & Karrila, *Microhydrodynamics*, Table 3.4).
    "article": D^Omega from the closed form (A11) of Li et al. (2023).
    """
    if aspect == 1.0:
        return 1.0, 1.0
    e = math.sqrt(1.0 - 1.0 / aspect**2)
    big_l = math.log((1.0 + e) / (1.0 - e))
    y_a = (16.0 / 3.0) * e**3 / (2.0 * e + (3.0 * e * e - 1.0) * big_l)
    y_c = (4.0 / 3.0) * e**3 * (2.0 - e * e) / ((1.0 + e * e) * big_l - 2.0 * e)
    if friction == "article":
        y_c = (3.0 * aspect**2 + 5.0 * aspect + 2.0) / (10.0 * aspect**3)
    return y_a, y_c


def article_a10(aspect: float) -> float:
    """D^n as printed in the article, Eq. (A10)."""
    root = math.sqrt(aspect**2 - 1.0)
    return (8.0 / (3.0 * aspect)) * (aspect**2 - 1.0) / (
        (2.0 * aspect**2 - 3.0) / root * math.log(aspect + root) + aspect
    )


class CharacteristicEquation:
    """det M(sigma) = 0 for the D = 0 linearised swimmer (docs/model.md §9.2).

    phi = sum_j c_j g_j(s) with g = exp(m s) and exp(m (1 - s)) for the two
    roots m (Re m <= 0 at the starting point) of m^2 = l2, l2 the roots of
    l2^2 + chi l2 + Sp^4 sigma = 0. Branches are continued from the starting
    point, so M is analytic in sigma near it.
    """

    def __init__(
        self,
        params: Params,
        base: str,
        radius: float,
        sigma0: complex,
        minor: float | None = None,
        friction: str = "exact",
    ):
        p = params
        self.p, self.base, self.radius = p, base, radius
        self.rate = p.eta + (1.0 - p.eta) * math.exp(p.fbar)
        self.gain = 2.0 * p.fbar * p.zeta * (1.0 - p.eta) * p.n0 * math.exp(p.fbar)
        sp4 = p.Sp**4
        # Stokes drag of the head, F = 6 pi nu a1 D^n U and T = 8 pi nu a1^3 D^Omega Omega
        # (a sphere of radius a1: D = 1), with 8 pi nu -> Sp^4 / xi_perp (docs/model.md,
        # Eq. (1.1)); article Eqs. (A7), (A8) with r = a1 = radius
        d_n, d_omega = (1.0, 1.0) if minor is None else spheroid_factors(radius / minor, friction)
        self.zeta_t = 6.0 * math.pi * radius * d_n * sp4 / (8.0 * math.pi * p.xi_perp)
        self.zeta_r = 8.0 * math.pi * radius**3 * d_omega * sp4 / (8.0 * math.pi * p.xi_perp)
        self.m_ref = self._roots(complex(sigma0), None)

    def chi(self, sigma: complex) -> complex:
        p = self.p
        return (
            p.mu_a * self.gain * sigma / (sigma + self.rate)
            - 2.0 * p.mu_a * p.zeta * p.n0 * sigma
            - p.mu
        )

    def _roots(self, sigma: complex, ref) -> np.ndarray:
        chi = self.chi(sigma)
        disc = np.sqrt(chi * chi - 4.0 * self.p.Sp**4 * sigma + 0j)
        l2 = np.array([(-chi + disc) / 2.0, (-chi - disc) / 2.0])
        m = -np.sqrt(l2)  # Re m <= 0
        if ref is None:
            return m
        if abs(m[0] - ref[0]) + abs(m[1] - ref[1]) > abs(m[1] - ref[0]) + abs(m[0] - ref[1]):
            m = m[::-1]
        return np.where(np.abs(m - ref) <= np.abs(-m - ref), m, -m)

    def matrix(self, sigma: complex) -> np.ndarray:
        chi = self.chi(sigma)
        m = self._roots(sigma, self.m_ref)
        lam = np.array([m[0], -m[0], m[1], -m[1]])  # g = exp(lam (s - ref))
        ref = np.array([0.0, 1.0, 0.0, 1.0])
        g0, g1 = np.exp(-lam * ref), np.exp(lam * (1.0 - ref))  # g(0), g(1)
        integral = (g1 - g0) / lam
        tip_slope = lam * g1
        tip_normal = lam**2 * g1 + chi * (g1 - g0)  # -N(1)
        normal0 = -(lam**2) * g0  # N(0)
        normal0_s = -(lam**3 + chi * lam) * g0  # N_s(0)
        normal_int = -(lam * g1 - lam * g0) - chi * (integral - g0)  # int N ds
        sp4 = self.p.Sp**4
        if self.base == "clamped":
            base = [g0, normal0_s]
        elif self.base == "hinged":
            base = [normal0_s, normal_int]
        else:
            r = self.radius
            base = [
                normal0 - self.zeta_t * (normal0_s / sp4 - r * sigma * g0),
                r * normal0 + normal_int - self.zeta_r * sigma * g0,
            ]
        rows = np.array([tip_slope, tip_normal, *base])
        return rows / np.abs(rows).max(axis=1, keepdims=True)

    def root(self, sigma0: complex) -> complex:
        return complex(
            scipy.optimize.newton(
                lambda z: np.linalg.det(self.matrix(z)), complex(sigma0), tol=1e-14, maxiter=100
            )
        )


def nearest(values: np.ndarray, target: complex) -> complex:
    return complex(values[np.argmin(np.abs(values - target))])


# -- collocation ------------------------------------------------------------
def test_chebyshev_collocation_is_exact_on_polynomials():
    n = 12
    s, d1, d2, w = chebyshev_collocation(n)
    assert s[0] == 0.0
    assert s[-1] == pytest.approx(1.0, abs=1e-15)
    poly = np.polynomial.Polynomial([0.3, -1.0, 2.0, 0.5, -0.7, 1.1, 0.2, -0.4, 0.9, 0.1, -0.3])
    assert np.allclose(d1 @ poly(s), poly.deriv(1)(s), rtol=0, atol=1e-10)
    assert np.allclose(d2 @ poly(s), poly.deriv(2)(s), rtol=0, atol=1e-8)
    exact = poly.integ()(1.0) - poly.integ()(0.0)
    assert w @ poly(s) == pytest.approx(exact, rel=1e-14)
    assert w @ np.exp(s) == pytest.approx(math.e - 1.0, rel=1e-13)


# -- passive limits ---------------------------------------------------------
@pytest.mark.parametrize("base", ["free", "clamped", "hinged"])
def test_passive_beam_modes(base):
    """mu_a = mu = 0, no head: sigma = -b^4 / Sp^4 with the beam frequency equation."""
    sp = 6.0
    params = Params(D=0.0, Sp=sp, mu_a=0.0, mu=0.0)
    sigma = st.spectrum(params, HeadSpec.sphere(0.0, base=base)).sigma
    for b in beam_roots(base, 3):
        exact = -(b**4) / sp**4
        assert nearest(sigma, exact) == pytest.approx(exact, rel=1e-8)
    # the rigid rotation (free, hinged) and rigid translation are not in the list
    assert np.min(np.abs(sigma)) > 0.5 * beam_roots(base, 1)[0] ** 4 / sp**4


@pytest.mark.parametrize(
    ("base", "mu_a", "radius"),
    [
        ("free", 0.0, 0.05),
        ("free", 3000.0, 0.05),
        ("free", 9000.0, 0.1),
        ("clamped", 3000.0, 0.0),
        ("hinged", 4000.0, 0.0),
    ],
)
def test_eigenvalues_match_exact_characteristic_equation(base, mu_a, radius):
    params = Params(D=0.0, Sp=7.0, mu_a=mu_a)
    sigma = st.spectrum(params, HeadSpec.sphere(radius, base=base)).sigma
    rate = params.eta + (1.0 - params.eta) * math.exp(params.fbar)
    # the motor relaxation sigma = -rate (end-point modes when D = 0) has no phi
    upper = sigma[(sigma.imag >= 0.0) & (np.abs(sigma + rate) > 1e-6)][:4]
    for value in upper:
        exact = CharacteristicEquation(params, base, radius, value).root(value)
        assert value == pytest.approx(exact, rel=1e-9, abs=1e-9)


def test_exponential_convergence_in_collocation_points():
    params = Params(D=0.0, Sp=8.0, mu_a=4000.0)
    top = st.spectrum(params, HeadSpec.sphere(HEAD_RADIUS), n_cheb=48).dominant
    exact = CharacteristicEquation(params, "free", HEAD_RADIUS, top).root(top)
    errors = {}
    for n in (8, 16, 24):
        sigma, _ = LinearisedSwimmer(params, HeadSpec.sphere(HEAD_RADIUS), n_cheb=n).eigenvalues()
        errors[n] = abs(nearest(sigma, exact) - exact) / abs(exact)
    # measured: 1.0e-3, 2.1e-8, 4.7e-12 (round-off floor ~1e-11)
    assert errors[16] < 1e-4 * errors[8]
    assert errors[24] < 1e-10


def test_motor_diffusion_modes():
    """mu_a = 0: nbar decouples; sigma = -(eta + (1 - eta) e^fbar) - D (pi m)^2, no-flux ends."""
    params = Params(Sp=5.0, mu_a=0.0, D=0.02)
    sigma = st.spectrum(params, n_cheb=24).sigma
    rate = params.eta + (1.0 - params.eta) * math.exp(params.fbar)
    for m in range(4):
        exact = -rate - params.D * (math.pi * m) ** 2
        assert nearest(sigma, exact) == pytest.approx(exact, rel=1e-10)


def test_diffusive_motors_converge_exponentially():
    params = Params(Sp=8.0, mu_a=3000.0, D=1e-2)
    ref = st.dominant_eigenvalue(params, n_cheb=64)
    err = {
        n: abs(LinearisedSwimmer(params, n_cheb=n).eigenvalues()[0][0] - ref) for n in (12, 24)
    }
    assert err[24] < 1e-3 * err[12]
    assert err[24] < 1e-7 * abs(ref)


# -- the neutral mode -------------------------------------------------------
@pytest.mark.parametrize(("base", "radius"), [("free", 0.05), ("hinged", 0.0)])
def test_neutral_rigid_rotation_is_recognised_and_excluded(base, radius):
    head = HeadSpec.sphere(radius, base=base)
    problem = LinearisedSwimmer(Params(D=0.0, Sp=8.0, mu_a=2000.0), head)
    assert problem.has_neutral_mode
    a, b = problem.pencil()
    q0 = problem.rigid_rotation()
    assert np.abs(a @ q0).max() < 1e-9 * np.abs(a).max()  # exact eigenvector, sigma = 0
    full, vectors = scipy.linalg.eig(a, b)
    zero = np.argmin(np.abs(full))
    assert abs(full[zero]) < 1e-8
    shape = vectors[:, zero] / vectors[0, zero]
    assert np.allclose(shape, q0, atol=1e-8)
    deflated = problem.spectrum().sigma
    assert np.min(np.abs(deflated)) > 0.1
    for value in deflated[:10]:
        assert nearest(full, value) == pytest.approx(value, rel=1e-8)
    clamped = LinearisedSwimmer(Params(D=0.0, Sp=8.0, mu_a=2000.0), HeadSpec("clamped"))
    assert not clamped.has_neutral_mode


def test_mode_shapes_solve_the_pencil():
    problem = LinearisedSwimmer(Params(D=0.0, Sp=8.0, mu_a=3000.0))
    result = problem.spectrum(modes=True)
    assert result.modes.shape == (problem.n, result.sigma.size)
    assert np.max(np.abs(result.modes[:, 0])) == pytest.approx(1.0)
    # the collocated Phi of the dominant mode matches the full pencil's eigenvector
    a, b = problem.pencil()
    full, vectors = scipy.linalg.eig(a, b)
    j = np.argmin(np.abs(full - result.dominant))
    phi = vectors[: problem.n, j]
    phi = phi / phi[np.argmax(np.abs(phi))]
    assert np.allclose(phi, result.modes[:, 0], atol=1e-8)


# -- thresholds -------------------------------------------------------------
def test_thresholds_are_sign_changes_and_grow_with_Sp():
    found = [st.thresholds(Params(D=0.0, Sp=sp, mu_a=0.0), mu_a_max=20000.0)
             for sp in (4.0, 8.0, 12.0)]
    for t in found:
        params = Params(D=0.0, Sp=t.Sp, mu_a=0.0)
        problem = LinearisedSwimmer(params)
        assert (
            problem.dominant(0.99 * t.mua_hopf).real
            < 0.0
            < problem.dominant(1.01 * t.mua_hopf).real
        )
        assert t.omega_hopf > 0.5
        assert problem.dominant(t.mua_hopf).imag == pytest.approx(t.omega_hopf)
        assert problem.dominant(0.99 * t.mua_second).imag > 0.0
        assert problem.dominant(1.01 * t.mua_second).imag == 0.0
        assert t.mua_hopf < t.mua_second
    assert found[0].mua_hopf < found[1].mua_hopf < found[2].mua_hopf
    assert found[0].mua_second < found[1].mua_second < found[2].mua_second
    # paper Fig. 3a (Sp = 8): both bifurcations within mu_a ~ 0..15000
    assert found[1].mua_second < 15000.0


def test_hopf_threshold_matches_exact_characteristic_equation():
    params = Params(D=0.0, Sp=8.0, mu_a=0.0)
    mua, omega = st.hopf_threshold(params, HeadSpec.sphere(HEAD_RADIUS))

    def residual(x):
        eq = CharacteristicEquation(params.replace(mu_a=x[0]), "free", HEAD_RADIUS, 1j * x[1])
        eq.m_ref = reference.m_ref
        d = np.linalg.det(eq.matrix(1j * x[1]))
        return [d.real, d.imag]

    reference = CharacteristicEquation(params.replace(mu_a=mua), "free", HEAD_RADIUS, 1j * omega)
    exact = scipy.optimize.fsolve(residual, [mua, omega], xtol=1e-13)
    assert mua == pytest.approx(exact[0], rel=1e-8)
    assert omega == pytest.approx(exact[1], rel=1e-8)


def test_no_threshold_in_range_is_none():
    t = st.thresholds(Params(D=0.0, Sp=8.0, mu_a=0.0), mu_a_max=500.0, n_scan=4)
    assert t.mua_hopf is None
    assert t.mua_second is None
    assert t.omega_hopf is None
    with pytest.raises(ValueError, match="no Hopf bifurcation"):
        st.hopf_threshold(Params(D=0.0, Sp=8.0, mu_a=0.0), mu_a_max=500.0)


def test_stability_convenience_broadcasts():
    out = st.stability([4.0, 8.0], [[1000.0], [3000.0]], mu=80.0)
    assert out.shape == (2, 2)
    assert out[1, 1] == st.dominant_eigenvalue(Params(Sp=8.0, mu_a=3000.0, mu=80.0))


@pytest.mark.parametrize(
    ("build", "name"),
    [
        (lambda p: LinearisedSwimmer(p, HeadSpec.sphere(-0.1)), "head_radius"),
        (lambda p: LinearisedSwimmer(p, HeadSpec("wobbly")), "base"),
        (lambda p: LinearisedSwimmer(p, n_cheb=3), "n_cheb"),
        (lambda p: LinearisedSwimmer(p, (0.1, 0.05)), "head"),
    ],
)
def test_bad_input_raises(build, name):
    with pytest.raises(ParameterError, match=name):
        build(Params(D=0.0, Sp=8.0, mu_a=1.0))


# -- the spheroidal head (article Appendix, Eqs. (A7)-(A11)) ---------------
#: the head recommended from the fit to the published Fig. 2 (benchmarks/fit_head_fig2.py)
FIG2_HEAD = (0.16, 0.08)
FAST = {"n_cheb": 24, "mu_a_max": 20000.0, "n_scan": 16}


@pytest.mark.parametrize("aspect", [1.0, 1.5, 2.0, 3.0, 6.0])
def test_head_friction_is_the_exact_prolate_spheroid_and_eq_a10(aspect):
    from sperm.hydro.exact import prolate_spheroid_resistance

    a1 = 0.16
    a2 = a1 / aspect
    d_n, d_omega = head_friction_factors(a1, a2)
    exact = prolate_spheroid_resistance(a1, a2)
    assert d_n == pytest.approx(exact.transverse_force / (6.0 * math.pi * a1), rel=1e-14)
    assert d_omega == pytest.approx(exact.transverse_torque / (8.0 * math.pi * a1**3), rel=1e-14)
    # independent closed forms: Kim & Karrila Y^A, Y^C, and the article's Eq. (A10)
    y_a, y_c = spheroid_factors(aspect)
    assert d_n == pytest.approx(y_a, rel=1e-9)
    assert d_omega == pytest.approx(y_c, rel=1e-9)
    if aspect > 1.0:
        assert d_n == pytest.approx(article_a10(aspect), rel=1e-12)
    # the article's rotational factor (A11), (3 R^2 + 5 R + 2) / (10 R^3), is offered as an
    # option; it is not the exact resistance (0.300 vs 0.376 at R_h = 2)
    _, d_article = head_friction_factors(a1, a2, "article")
    assert d_article == pytest.approx((3 * aspect**2 + 5 * aspect + 2) / (10 * aspect**3))
    if aspect == 2.0:
        assert d_article == pytest.approx(0.3)
        assert d_omega == pytest.approx(0.37623, abs=1e-5)
    # the drag entering the boundary rows, Eqs. (A7), (A8)
    params = Params(D=0.0, Sp=6.0, mu_a=0.0)
    zeta_t, zeta_r = LinearisedSwimmer(params, HeadSpec(semi_axes=(a1, a2))).head_drag()
    sp4 = params.Sp**4 / params.xi_perp
    assert zeta_t == pytest.approx(3.0 * a1 * sp4 * y_a / 4.0, rel=1e-9)
    assert zeta_r == pytest.approx(a1**3 * sp4 * y_c, rel=1e-9)


@pytest.mark.parametrize(
    ("mu_a", "axes", "friction"),
    [
        (3000.0, (0.16, 0.08), "exact"),
        (9000.0, (0.3, 0.1), "exact"),
        (5000.0, (0.16, 0.08), "article"),
    ],
)
def test_spheroid_eigenvalues_match_exact_characteristic_equation(mu_a, axes, friction):
    params = Params(D=0.0, Sp=7.0, mu_a=mu_a)
    sigma = st.spectrum(params, HeadSpec(semi_axes=axes, friction=friction)).sigma
    rate = params.eta + (1.0 - params.eta) * math.exp(params.fbar)
    upper = sigma[(sigma.imag >= 0.0) & (np.abs(sigma + rate) > 1e-6)][:4]
    for value in upper:
        eq = CharacteristicEquation(params, "free", axes[0], value, axes[1], friction)
        exact = eq.root(value)
        assert value == pytest.approx(exact, rel=1e-9, abs=1e-9)


def test_sphere_is_the_equal_axes_spheroid():
    params = Params(D=0.0, Sp=8.0, mu_a=4000.0)
    sphere = st.spectrum(params, HeadSpec.sphere(0.05)).sigma
    for axes in ((0.05, 0.05), (0.05, 0.05, 0.05)):
        spheroid = st.spectrum(params, HeadSpec(semi_axes=axes)).sigma
        assert np.array_equal(spheroid, sphere)
    # the former default sphere's thresholds (docs/model.md §9.5, Sp = 8)
    found = st.thresholds(Params(D=0.0, Sp=8.0, mu_a=0.0), HeadSpec(semi_axes=(0.05, 0.05)))
    assert found.mua_hopf == pytest.approx(1637.2, abs=0.1)
    assert found.mua_second == pytest.approx(7429.0, abs=0.1)
    assert found.omega_hopf == pytest.approx(4.576, abs=1e-3)


def test_default_head_is_the_swimmers():
    params = Params(D=0.0, Sp=8.0, mu_a=3000.0)
    assert LinearisedSwimmer(params).head.semi_axes == params.head_semi_axes[:2]
    other = params.replace(head_semi_axes=(0.2, 0.1, 0.1))
    assert LinearisedSwimmer(other).head.semi_axes == (0.2, 0.1)
    same = st.dominant_eigenvalue(params, HeadSpec(semi_axes=(0.2, 0.1)))
    assert st.dominant_eigenvalue(other) == same


def test_large_head_approaches_the_clamped_base():
    clamped = st.thresholds(Params(D=0.0, Sp=8.0, mu_a=0.0), HeadSpec("clamped"), **FAST)
    gaps = []
    for a1 in (0.1, 0.5, 2.0, 8.0):
        head = HeadSpec(semi_axes=(a1, a1 / 2.0))
        t = st.thresholds(Params(D=0.0, Sp=8.0, mu_a=0.0), head, **FAST)
        gaps.append(
            max(
                abs(t.mua_hopf / clamped.mua_hopf - 1.0),
                abs(t.mua_second / clamped.mua_second - 1.0),
                abs(t.omega_hopf / clamped.omega_hopf - 1.0),
            )
        )
    # measured: 0.24, 1.4e-3, 4.5e-4, 1.2e-4 (omega_hopf: the gap falls like 1 / a1)
    assert gaps[0] > gaps[1] > gaps[2] > gaps[3]
    assert gaps[3] < 0.35 * gaps[2]
    assert gaps[3] < 2e-4


@pytest.mark.parametrize(
    ("sp", "hopf", "second"),
    [
        (8.0, 3.3e3, 1.1e4),
        pytest.param(
            12.0,
            8.5e3,
            None,
            marks=pytest.mark.xfail(
                strict=False,
                raises=AssertionError,
                reason="measured Hopf 6.1e3 at Sp = 12 with the fitted head (-30 %); no head "
                "size reaches it: the clamped limit is 6.0e3 (docs/model.md §9.8)",
            ),
        ),
    ],
)
def test_published_fig2_thresholds_at_the_fitted_head(sp, hopf, second):
    """Li et al. (2023), Fig. 2: Hopf near 3.3e3 and second near 1.1e4 at Sp = 8 (Fig. 2a);
    onset near 8.5e3 at Sp = 12 (Fig. 2b); R_h = 2 head of FIG2_HEAD."""
    t = st.thresholds(Params(D=0.0, Sp=sp, mu_a=0.0), HeadSpec(semi_axes=FIG2_HEAD), **FAST)
    assert t.mua_hopf == pytest.approx(hopf, rel=0.10)
    if second is not None:
        assert t.mua_second == pytest.approx(second, rel=0.10)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"semi_axes": (0.05, 0.1)}, "head_semi_axes"),
        ({"semi_axes": (0.1, -0.05)}, "head_semi_axes"),
        ({"semi_axes": (0.1, 0.0)}, "head_semi_axes"),
        ({"semi_axes": (0.1,)}, "head_semi_axes"),
        ({"semi_axes": (0.1, 0.05, 0.04)}, "head_semi_axes"),
        ({"semi_axes": (20.0, 5.0)}, "head_semi_axes"),
        ({"semi_axes": "big"}, "head_semi_axes"),
        ({"friction": "guess"}, "head_friction"),
    ],
)
def test_bad_head_raises(kwargs, name):
    with pytest.raises(ParameterError, match=name):
        HeadSpec(**kwargs)


# -- command line -----------------------------------------------------------
def test_parse_list():
    assert parse_list("0:1:0.25", "--x") == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert parse_list("0:1:0.3", "--x") == [0.0, 0.3, 0.6, 0.9]
    assert parse_list("0:1:0.1", "--x")[3] == 0.3
    assert parse_list("1, 2.5,3", "--x") == [1.0, 2.5, 3.0]
    assert parse_list("8", "--x") == [8.0]
    for bad in ("", "1:2", "1:x:1", "3:1:1", "0:1:0", "1,,2", "nan"):
        with pytest.raises(ParameterError, match="--x"):
            parse_list(bad, "--x")


def test_cli_dominant_json(capsys):
    assert main(["stability", "--Sp", "8", "--mu-a", "500:15000:100", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 146
    assert set(rows[0]) == {"Sp", "mu_a", "sigma_real", "sigma_imag"}
    assert rows[0]["mu_a"] == 500.0
    assert rows[-1]["mu_a"] == 15000.0
    value = st.dominant_eigenvalue(Params(Sp=8.0, mu_a=rows[25]["mu_a"]))
    assert complex(rows[25]["sigma_real"], rows[25]["sigma_imag"]) == value


def test_cli_thresholds_json_and_table(capsys):
    args = ["stability", "--thresholds", "--Sp", "4,8", "--base", "clamped", "--mu-a-max", "20000"]
    assert main([*args, "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [set(r) for r in rows] == [{"Sp", "mua_hopf", "mua_second", "omega_hopf"}] * 2
    expected = st.thresholds(Params(Sp=8.0, mu_a=0.0), HeadSpec("clamped"), mu_a_max=20000.0)
    assert rows[1] == expected.to_dict()
    assert main(["stability", "--thresholds", "--Sp", "2", "--mu-a-max", "100"]) == 0
    table = capsys.readouterr().out.splitlines()
    assert table[0].split() == ["Sp", "mua_hopf", "mua_second", "omega_hopf"]
    assert table[1].split() == ["2", "-", "-", "-"]


@pytest.mark.parametrize(
    ("args", "word"),
    [
        (["--Sp", "0", "--mu-a", "100"], "Sp"),
        (["--Sp", "8", "--mu-a", "100", "--base", "wobbly"], "base"),
        (["--Sp", "8", "--mu-a", "1:2"], "--mu-a"),
        (["--Sp", "8,x", "--mu-a", "100"], "--Sp"),
        (["--Sp", "8", "--mu-a", "100", "--eta", "1.5"], "eta"),
        (["--Sp", "8"], "--mu-a"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(capsys, args, word):
    assert main(["stability", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("sperm stability: error:")
    assert word in err[0]


def test_cli_head_semi_axes(capsys):
    args = ["stability", "--Sp", "8", "--mu-a", "3000", "--json"]
    assert main([*args, "--head-semi-axes", "0.16,0.08"]) == 0
    row = json.loads(capsys.readouterr().out)[0]
    value = st.dominant_eigenvalue(Params(Sp=8.0, mu_a=3000.0), HeadSpec(semi_axes=(0.16, 0.08)))
    assert complex(row["sigma_real"], row["sigma_imag"]) == value
    assert main([*args, "--head-radius", "0.05"]) == 0
    row = json.loads(capsys.readouterr().out)[0]
    value = st.dominant_eigenvalue(Params(Sp=8.0, mu_a=3000.0), HeadSpec.sphere(0.05))
    assert complex(row["sigma_real"], row["sigma_imag"]) == value
    assert main([*args]) == 0  # default: the swimmer's head
    row = json.loads(capsys.readouterr().out)[0]
    value = st.dominant_eigenvalue(Params(Sp=8.0, mu_a=3000.0))
    assert complex(row["sigma_real"], row["sigma_imag"]) == value


@pytest.mark.parametrize(
    ("extra", "word"),
    [
        (["--head-semi-axes", "0.05,0.1"], "head_semi_axes"),
        (["--head-semi-axes", "0.1"], "--head-semi-axes"),
        (["--head-semi-axes", "0.1,x"], "--head-semi-axes"),
        (["--head-semi-axes", "0.1,0.05", "--head-radius", "0.1"], "--head-radius"),
        (["--head-radius", "2"], "head_radius"),
        (["--head-friction", "guess"], "head_friction"),
    ],
)
def test_cli_bad_head_exits_2(capsys, extra, word):
    assert main(["stability", "--Sp", "8", "--mu-a", "100", *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert word in err[0]
