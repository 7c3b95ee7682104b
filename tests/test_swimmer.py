"""The coupled system of one body (sperm.swimmer, sperm.system, sperm.disturbance).

docs/model.md sections 7 and 8: exact solutions (the clamped-free beam's decay
rates), discrete identities that hold to round-off (force- and torque-free swimmer,
no-slip of the deflated single layer), the energy budget, and the interface a layer
of several bodies uses (sources, targets, incident flows). The schemes on ODEs with
known solutions: tests/test_steppers.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from sperm import Params
from sperm.energy import bending_energy, energy_weight
from sperm.hydro import slender
from sperm.initial import project_tip
from sperm.record import record_state
from sperm.simulation import Simulation
from sperm.swimmer import Swimmer
from sperm.system import rotation

FREE = Params(Sp=4, mu_a=5820, Nf=31, Nh=80, dt=1e-3, save_every=25, perturbation=0.05)


# -- the passive clamped-free beam ------------------------------------------------------
def _beam_mode(b: float, s: np.ndarray) -> np.ndarray:
    """phi = Y'(s) of the clamped-free beam mode Y with cosh b cos b = -1."""
    sig = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
    return b * (np.sinh(b * s) + np.sin(b * s) - sig * (np.cosh(b * s) - np.cos(b * s)))


@pytest.mark.parametrize(
    ("b", "t_end", "tol"), [(1.8751040687, 4.0, 0.01), (4.6940911330, 0.1, 0.02)]
)
def test_passive_clamped_filament_decays_like_the_clamped_free_beam(b, t_end, tol):
    """mu_a = mu = 0, local drag, clamped base: Sp^4 y_t = -y_ssss, sigma = -b^4 / Sp^4."""
    sp = 2.0
    p = Params(Sp=sp, mu_a=0.0, mu=0.0, hydrodynamics="local", base="clamped", Nf=61,
               dt=2e-4 if b > 3 else 2e-3, save_every=10)
    s = np.linspace(0.0, 1.0, p.Nf)
    n = np.full(p.Nf, p.n0)
    phi = 1e-4 * _beam_mode(b, s)
    ds = Simulation(p, progress=False,
                    initial={"phi": phi, "n_plus": n, "n_minus": n, "x0": np.zeros(3)}).run(t_end)
    energy = ds.bending_energy.values
    t = ds.time.values
    late = t > 0.25 * t_end
    sigma = 0.5 * np.polyfit(t[late], np.log(energy[late]), 1)[0]
    exact = -(b**4) / sp**4
    assert abs(sigma / exact - 1.0) < tol, (sigma, exact)
    assert np.all(np.abs(ds.base_velocity.values) == 0.0)
    assert np.all(ds.phi.values[:, 0] == 0.0)


# -- discrete identities of the free swimmer ----------------------------------------------
@pytest.fixture(scope="module")
def free_run():
    sim = Simulation(FREE, progress=False)
    return sim, sim.run(0.5)


def test_free_swimmer_is_force_and_torque_free(free_run):
    """sum_i w_i f_f + sum_e a_e f_h = 0 and the torque, with the run's own weights; the
    head's torque arms are the centroids of its curved elements (the run's head_rule,
    flowviz.stokes.single_layer.SingleLayer.element_centroids, docs/model.md §3.3)."""
    from flowviz.sources import head_semi_axes
    from flowviz.stokes.single_layer import SingleLayer

    _, ds = free_run
    w, area = ds.s_weight.values, ds.head_area.values
    layer = SingleLayer(ds.head_vertices.values, ds.head_triangles.values,
                        ds.attrs["head_rule"], head_semi_axes(ds.attrs))
    np.testing.assert_allclose(layer.areas, area, rtol=1e-14)
    for k in range(ds.sizes["time"]):
        rec = ds.isel(time=k)
        f_f, f_h = rec.f_flagellum.values, rec.f_head.values
        x = rec.x.values
        theta = float(rec.head_angle)
        rot = np.array([[np.cos(theta), -np.sin(theta), 0], [np.sin(theta), np.cos(theta), 0],
                        [0, 0, 1]])
        centroids = rec.head_center.values + layer.element_centroids @ rot.T
        force = w @ f_f + area @ f_h
        torque = w @ np.cross(x, f_f) + area @ np.cross(centroids, f_h)
        scale = np.abs(w[:, None] * f_f).sum() + 1e-300
        assert np.abs(force).max() < 1e-11 * scale, (k, force, scale)
        arm = np.abs(x).max() + 1.0
        assert np.abs(torque).max() < 1e-11 * scale * arm, (k, torque)
    assert scale > 1e-3  # the forces are not trivially zero


def test_no_slip_on_the_head(free_run):
    """A_hh f_h + A_hf f_f = S (v(0) + phidot(0) e_z x (x_h - x(0))) at the collocation points.

    With the deflated single layer (docs/model.md §3.4, §7.3) the residual is exactly a
    uniform normal velocity -lambda n, lambda = sum_e a_e n_e . f_e, and lambda is small.
    """
    sim, _ = free_run
    sw = sim.swimmer
    head = sw.head
    y, lag = sim.stepper.y, sim.stepper.lag
    phi, n_plus, n_minus, x0 = sw.unpack(y)
    sol = sw.solve(phi, n_plus, n_minus, x0, lag)
    f_h = sw.head_traction(sol)  # body frame
    xb = (sol.x - x0) @ sol.rotation + sw.junction
    from flowviz.stokes.stokeslet import stokeslet_matrix

    points, forces = sw.junction_rule.sources(xb, sol.f_flagellum @ sol.rotation)  # §7.3
    a_hf = stokeslet_matrix(head.collocation, points) @ forces.ravel()
    lhs = head.A @ f_h.ravel() + a_hf
    rigid = np.array([sol.v_t0, sol.v_n0, 0.0]) + sol.omega * np.cross(
        [0.0, 0.0, 1.0], head.collocation - sw.junction
    )
    rhs = sw.scale * rigid.ravel()
    lam = float(np.sum(head.areas[:, None] * head.normals * f_h))
    residual = lhs - rhs + lam * head.normals.ravel()
    assert np.abs(residual).max() < 1e-9 * np.abs(rhs).max()
    assert abs(lam) < 0.05 * np.abs(rhs).max()
    assert np.abs(sol.omega) + np.abs(sol.v_n0) > 0  # the head moves


def test_banded_system_matches_a_dense_solve():
    """The bordered banded LU equals a dense solve of the same (3 Nf + 3) equations."""
    p = FREE.replace(Nf=21)
    sw = Swimmer(p)
    s = sw.s
    phi = 0.4 * np.sin(2.0 * s) ** 2
    phi[-1] = (4 * phi[-2] - phi[-3]) / 3
    n_plus = p.n0 * (1 + 0.2 * np.cos(np.pi * s))
    n_minus = p.n0 * (1 - 0.1 * np.cos(2 * np.pi * s))
    u = 0.01 * np.stack([np.cos(3 * s), np.sin(s), 0 * s], axis=1)
    sol = sw.solve(phi, n_plus, n_minus, np.zeros(3), u)
    # residual of the tangential and normal balances (Eqs. (eq:tanbal), (eq:norbal))
    from sperm import flagellum

    d1, d2 = flagellum.d_ds, flagellum.d2_ds2
    T, N, pdot = sol.tension, sol.normal_force, sol.phi_dot
    ps, pss = d1(phi), d2(phi)
    xn, xp = p.xi_perp, p.xi_par
    tan_u, nor_u = slender.balance_projections(phi, u)
    tan = d2(T) - N * pss - (1 + xp / xn) * d1(N) * ps - xp / xn * T * ps**2 - xp * tan_u
    nor = (d2(N) + T * pss + (1 + xn / xp) * d1(T) * ps - xn / xp * N * ps**2
           - p.Sp**4 * pdot + xn * nor_u)
    mom = pss + p.mu_a * ((n_plus - n_minus) - p.zeta * (n_plus + n_minus) * (pdot - pdot[0])) \
        - p.mu * (phi - phi[0]) + N
    scale = np.abs(d2(N)).max()
    for r in (tan, nor, mom):
        assert np.abs(r[1:-1]).max() < 1e-9 * scale
    assert T[-1] == 0.0
    assert N[-1] == 0.0
    # base conditions (eq:bc01), (eq:bc02) and phi_s(1) = 0 kept
    t0, n0 = sol.t[0], sol.n[0]
    assert abs(sw.scale * sol.v_n0 - (d1(N)[0] + T[0] * ps[0]) / xn - u[0] @ n0) < 1e-9 * scale
    assert abs(sw.scale * sol.v_t0 - (d1(T)[0] - N[0] * ps[0]) / xp - u[0] @ t0) < 1e-9 * scale
    assert abs(d1(pdot)[-1]) < 1e-9 * np.abs(pdot).max()


# -- the energy budget ------------------------------------------------------------------
def _energy_residual(p: Params, t_end: float):
    ds = Simulation(p.replace(save_every=1), progress=False).run(t_end)
    t = ds.time.values
    energy = ds.bending_energy.values
    de_dt = (energy[2:] - energy[:-2]) / (t[2:] - t[:-2])
    residual = de_dt + ds.dissipation.values[1:-1] - ds.active_power.values[1:-1]
    return t[1:-1], residual, ds


def test_energy_budget_residual_falls_with_dt():
    """dE/dt + P_d - P_a at t = 0.3 (centred differences of the saved E): the time part.

    The residual is r(dt) = r_space(ds) + O(dt^2) (SBDF2 and the centred difference);
    r(dt) - r(dt_min) must fall at order 2.
    """
    p = Params(Sp=4, mu_a=5820, Nf=31, Nh=80, perturbation=0.2, hydrodynamics="local", tol=0.0)
    values = {}
    for dt in (4e-3, 2e-3, 1e-3, 5e-4):
        t, r, _ = _energy_residual(p.replace(dt=dt), 0.4)
        values[dt] = np.interp(0.3, t, r)
    dts = np.array([4e-3, 2e-3, 1e-3])
    diffs = np.array([abs(values[dt] - values[5e-4]) for dt in dts])
    slope = np.polyfit(np.log(dts), np.log(diffs), 1)[0]
    assert 1.7 < slope < 2.5, (slope, values)


def test_step_powers_are_the_recorded_powers_at_the_same_state(free_run):
    """Swimmer.step_powers' reduced P_d (head part by the global balances) against the
    record's P_d with the head's surface integral, and P_a, at one solved state."""
    sim = Simulation(FREE, progress=False)
    sim.run(0.05)
    sw = sim.swimmer
    y, lag = sim.stepper.y, sim.stepper.lag
    phi, n_plus, n_minus, x0 = sw.unpack(y)
    sol = sw.solve(phi, n_plus, n_minus, x0, lag)
    p_a, p_d = sw.step_powers(sol, n_plus, n_minus, phi)
    record = record_state(sw, y, lag)
    assert p_a == pytest.approx(float(record["active_power"]), rel=1e-12)
    assert p_d == pytest.approx(float(record["dissipation"]), rel=1e-9)


# -- the discrete energy identity (docs/model.md §8b) ------------------------------------
def test_energy_terms_are_second_order_quadratures():
    """bending_energy -> 1/2 int phi_s^2 and energy_weight -> int ds at order 2.

    phi = s^2 - 2 s^3 / 3 (phi_s = 2 s (1 - s), phi_s(1) = 0): E = 1/15 exactly;
    g = sin 3s (g(0) = 0, g'(1) != 0): int g = (1 - cos 3) / 3.
    """
    sizes = np.array([21, 41, 81, 161])
    err_e, err_w = [], []
    for nf in sizes:
        s = np.linspace(0.0, 1.0, nf)
        err_e.append(abs(bending_energy(s**2 - 2.0 * s**3 / 3.0) - 1.0 / 15.0))
        err_w.append(abs(energy_weight(nf) @ np.sin(3.0 * s) - (1.0 - np.cos(3.0)) / 3.0))
    for err in (err_e, err_w):
        slope = np.polyfit(np.log(1.0 / (sizes - 1)), np.log(err), 1)[0]
        assert 1.9 < slope < 2.2, (slope, err)


@pytest.mark.parametrize("hydrodynamics", ["nonlocal", "local"])
def test_discrete_energy_identity_is_exact(rng, hydrodynamics):
    """dE/dt = P_a - P_N to round-off for the recorded E and P_a (docs/model.md §8b).

    dE/dt of the recorded bending energy along the solved rates (central difference
    of a quadratic: exact), P_a the recorded active power, P_N = -sum w' N dDelta/dt;
    a bent state with perturbed motors and an arbitrary disturbance velocity (the
    identity uses only the moment rows and the kinematics). P_N is the continuum
    P_d; the recorded P_d (power on the fluid) differs from it by O(ds^2).
    """
    p = FREE.replace(hydrodynamics=hydrodynamics)
    sw = Swimmer(p)
    s = sw.s
    phi = project_tip(0.8 * np.sin(2.0 * s) + 0.3 * s**2)
    n_plus = p.n0 * (1.0 + 0.5 * np.cos(3.0 * s))
    n_minus = p.n0 * (1.0 - 0.4 * np.cos(2.0 * s))
    u_d = 0.3 * rng.standard_normal((1, 3)) * np.sin(np.pi * s)[:, None]
    y = sw.pack(phi, n_plus, n_minus, np.zeros(3))
    record = record_state(sw, y, u_d)
    sol = sw.solve(phi, n_plus, n_minus, np.zeros(3), u_d)
    eps = 1e-3
    de_dt = (bending_energy(phi + eps * sol.phi_dot) - bending_energy(phi - eps * sol.phi_dot)) / (
        2.0 * eps
    )
    delta_dot = sol.phi_dot - sol.phi_dot[0]
    p_n = -energy_weight(p.Nf) @ (sol.normal_force * delta_dot)
    scale = abs(float(record["active_power"])) + abs(p_n)
    assert abs(de_dt - (float(record["active_power"]) - p_n)) < 1e-10 * scale
    assert abs(float(record["bending_energy"]) - bending_energy(phi)) == 0.0
    # the recorded dissipation is the same budget term up to the O(ds^2) force quadrature
    assert abs(float(record["dissipation"]) - p_n) < 0.05 * scale


def test_fine_head_mesh_starts_and_steps_with_a_coarse_flagellum():
    """Nf = 41, Nh = 1280: the lagged flagellum-head loop has gain < 1 (docs §7.3).

    With the first flagellum panel lumped at the junction (on the head) the gain was
    1.15 and neither the start nor the steps converged; with the graded panel rule it
    is 0.69 (measured). The start's u^d(0) is self-consistent and the run steps.
    """
    import warnings

    p = Params(Sp=4, mu_a=5820, Nf=41, Nh=1280, perturbation=0.2, dt=1e-3, save_every=10)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sim = Simulation(p, progress=False)
    sw = sim.swimmer
    phi, n_plus, n_minus, x0 = sw.unpack(sim.stepper.y)
    system = sw.system(phi, n_plus, n_minus, x0)

    def loop(u):
        sol = sw.solve_system(system, u, phi)
        return sw.disturbance(sol, sw.head_traction(sol))

    u0 = sw.split_lag(sim.stepper.lag)[0]
    assert np.abs(loop(u0) - u0).max() < 1e-9 * np.abs(u0).max()
    base = loop(np.zeros_like(u0))
    gain = np.empty((u0.size, u0.size))
    for j in range(u0.size):
        e = np.zeros(u0.size)
        e[j] = 1.0
        gain[:, j] = (loop(e.reshape(u0.shape)) - base).ravel()
    radius = np.abs(np.linalg.eigvals(gain)).max()
    assert radius < 0.8, radius
    ds = sim.run(0.05)
    assert np.all(np.isfinite(ds.phi.values))
    assert abs(float(ds.phi.values[-1, -1] - ds.phi.values[0, -1])) < 0.1


def test_disturbance_rule_converges_with_its_degree():
    """u^d at a beating shape (Nf = 101, Nh = 320) with the head's single layer at the
    flagellum by rules of degree 1, 2, 5 against degree 8 (dunavant16, the converged
    reference): the errors fall with the degree, the default strang3 within 1e-4 of
    max |u^d| and radon7 (the head's rule) within 2e-6; the near elements take the
    near rules whatever the regular rule (docs/model.md §7.4)."""
    p = Params(Sp=4, mu_a=5820, perturbation=0.0)
    sw = Swimmer(p)
    s = sw.s
    phi = project_tip(0.6 * np.sin(2 * np.pi * s - 0.4) * s)
    n_pm = p.n0 * np.ones(sw.nf)
    sol = sw.solve(phi, n_pm, n_pm, np.zeros(3), np.zeros((sw.nf, 3)))
    f_head = sw.head_traction(sol)
    u_flagellum = slender.nonlocal_operator(sol.x, sol.phi, sol.f_flagellum)
    xb = sw.coupling.body_points(sol)
    u = {rule: u_flagellum + sw.head.single_layer(xb, f_head, rule=rule) @ sol.rotation.T
         for rule in ("centroid", "strang3", "radon7", "dunavant16")}
    np.testing.assert_array_equal(sw.disturbance(sol, f_head), u["strang3"])  # the default
    scale = np.abs(u["dunavant16"]).max()
    err = {rule: np.abs(u[rule] - u["dunavant16"]).max() / scale for rule in u}
    assert err["centroid"] > err["strang3"] > err["radon7"]
    assert err["strang3"] < 1e-4, err
    assert err["radon7"] < 2e-6, err


# -- the compiled rows of the step against the package's primitives ----------------------
def test_compiled_frame_is_the_flagellum_frame(rng):
    """system.frame's phi_s, t, n, x are sperm.flagellum's d_ds, tangent, normal, shape."""
    from sperm import flagellum
    from sperm.system import frame

    nf = 37
    phi = np.cumsum(rng.normal(scale=0.3, size=nf))
    x0 = rng.normal(size=3)
    phi_s, t, n, x = frame(phi, x0, flagellum.first_derivative(nf).weights)
    np.testing.assert_allclose(phi_s, flagellum.d_ds(phi), rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(t, flagellum.tangent(phi), rtol=0, atol=1e-15)
    np.testing.assert_allclose(n, flagellum.normal(phi), rtol=0, atol=1e-15)
    np.testing.assert_allclose(x, flagellum.shape(phi, x0), rtol=0, atol=1e-14)


@pytest.mark.parametrize("D", [0.0, 0.02])
def test_motor_rates_solve_the_linearly_implicit_kinetics(rng, D):
    """(1 - h dR/dn - h D L) ndot = R(n) + D L n for both filaments (docs/model.md §5.2),
    with R, dR/dn of sperm.dynein and its no-flux Laplacian L."""
    from sperm import dynein

    p = FREE.replace(D=D)
    sw = Swimmer(p)
    nf = sw.nf
    n_expl = p.n0 * (1.0 + 0.3 * rng.random((2, nf)))
    delta_dot = rng.normal(scale=2.0, size=nf)
    delta_dot[0] = 0.0
    h = 3e-3
    ndot = sw.motor_rates(n_expl, delta_dot, h)
    lap = dynein.diffusion_operator(nf)
    for row, filament in ((0, 1), (1, -1)):
        react, slope = dynein.reaction_and_slope(n_expl[row], filament, delta_dot, p)
        lhs = ndot[row] - h * slope * ndot[row] - h * D * lap(ndot[row])
        rhs = react + D * lap(n_expl[row])
        np.testing.assert_allclose(lhs, rhs, rtol=1e-12, atol=1e-12 * np.abs(rhs).max())


def test_border_weights_are_the_adjoint_of_the_flagellum_to_head_rule(rng):
    """sum_j g_k,j . f_j = sum_j w_j b_k,j . f_j - q_k . (A_hf f) for any f (docs §7.3):
    the border rows apply the transpose of the junction rule's sources (A_hf)."""
    from flowviz.stokes.sums import stokeslet_sum
    from sperm import flagellum
    from sperm.hydro.coupling import ez_cross

    sw = Swimmer(FREE)
    c = sw.coupling
    nf = sw.nf
    phi = 0.5 * np.sin(3.0 * sw.s) + 0.3
    x0 = np.array([0.2, -0.1, 0.0])
    t, n, x = flagellum.tangent(phi), flagellum.normal(phi), flagellum.shape(phi, x0)
    R = rotation(phi[0])
    g = c.border_weights(R, t, n, x, x0, sw.w)
    f = rng.normal(size=(nf, 3))
    f[:, 2] = 0.0
    points, fb = c.rule.sources((x - x0) @ R + c.junction, f @ R)
    a_hf = stokeslet_sum(c.collocation, points, fb, parallel=False)  # body frame
    base = [np.broadcast_to(t[0], (nf, 3)), np.broadcast_to(n[0], (nf, 3)), ez_cross(x - x0)]
    for k in range(3):
        expected = sw.w @ np.sum(base[k] * f, axis=1) - np.sum(c.q[k] * a_hf)
        assert abs(np.sum(g[k] * f) - expected) < 1e-12 * np.abs(g[k]).sum() * np.abs(f).max()


def test_head_traction_in_float32_is_the_double_product(free_run):
    """HeadCoupling.traction applies A_hh^-1 in float32 with float64 sums: within 1e-6
    of the float64 product (the per-step tractions, docs/model.md §7.3)."""
    from sperm.hydro.coupling import _matvec

    sim, _ = free_run
    sw = sim.swimmer
    phi, n_plus, n_minus, x0 = sw.unpack(sim.stepper.y)
    sol = sw.solve(phi, n_plus, n_minus, x0, sim.stepper.lag)
    f32 = sw.head_traction(sol, "single").ravel()
    f64 = sw.head_traction(sol).ravel()
    c = sw.coupling
    assert c.A_inv32.dtype == np.float32
    incident = np.linalg.solve(c.A_inv, f64)  # the field both were applied to
    np.testing.assert_allclose(_matvec(c.A_inv, incident), f64, rtol=0,
                               atol=1e-12 * np.abs(f64).max())
    assert 0.0 < np.abs(f32 - f64).max() < 1e-6 * np.abs(f64).max()


@pytest.mark.parametrize("nh", [80, 320])
def test_mirror_reduced_product_is_the_full_product(nh, rng):
    """The head's mesh is symmetric under z -> -z, the swimmer's plane (mirror_plan):
    for a mirror-symmetric right-hand side the reduced product E B R u (a quarter of
    the entries) is A_hh^-1 u to round-off in float64 and to the float32 copy's rounding
    in float32, and the tractions are exactly mirror-symmetric; any other right-hand
    side takes the full product, bit for bit (docs/model.md §7.3)."""
    from sperm.hydro.coupling import MIRROR_SIGN, _matvec, _mirror_matvec, mirror_plan
    from sperm.hydro.head import HeadModel

    c = Swimmer(FREE.replace(Nh=nh)).coupling
    b, keep, partner, sign, zero = c.mirror["double"]
    self_mirrored = zero.size
    assert keep.size == 3 * (nh - self_mirrored) // 2 + 2 * self_mirrored
    assert b.shape == (keep.size, keep.size)
    assert b.size < 0.3 * c.A_inv.size
    np.testing.assert_array_equal(sign, np.where(keep % 3 == 2, -1.0, 1.0))
    assert c.mirror["single"][0].dtype == np.float32
    mirror = np.arange(nh)
    mirror[keep[partner >= 0] // 3] = partner[partner >= 0] // 3
    mirror[partner[partner >= 0] // 3] = keep[partner >= 0] // 3
    u = rng.standard_normal((nh, 3))
    u = (0.5 * (u + u[mirror] * MIRROR_SIGN)).ravel()
    full = _matvec(c.A_inv, u)
    reduced = _mirror_matvec(*c.mirror["double"], c.A_inv, u)
    np.testing.assert_allclose(reduced, full, rtol=0, atol=1e-13 * np.abs(full).max())
    f = reduced.reshape(nh, 3)
    np.testing.assert_array_equal(f[mirror] * MIRROR_SIGN, f)
    single = _mirror_matvec(*c.mirror["single"], c.A_inv32, u)
    assert 0.0 < np.abs(single - full).max() < 1e-5 * np.abs(full).max()
    # not symmetric: the full product
    v = rng.standard_normal(3 * nh)
    np.testing.assert_array_equal(_mirror_matvec(*c.mirror["double"], c.A_inv, v),
                                  _matvec(c.A_inv, v))
    # a mesh that is not symmetric has no plan
    head = HeadModel(FREE.head_semi_axes, nh)
    moved = head.collocation.copy()
    moved[0] += 1e-6
    assert mirror_plan(moved, head.A_inv) is None


def test_rate_is_its_primitives_packed(rng):
    """Swimmer.rate's compiled tail (swimmer._rate_tail) equals motor_rates, step_powers
    and pack of the same solve (docs/model.md §5.2, §8, §8b), bit for bit."""
    from sperm import dynein

    p = FREE.replace(D=0.02)
    sw = Swimmer(p)
    nf = sw.nf
    phi = project_tip(0.3 * np.sin(2.0 * sw.s))
    n_plus, n_minus = p.n0 * (1 + 0.2 * rng.random((2, nf)))
    y_star = sw.pack(phi, n_plus, n_minus, rng.normal(size=3))
    y_expl = y_star + 1e-3 * rng.normal(size=y_star.shape)
    lag = 0.01 * rng.normal(size=(nf, 3))
    h = 2e-3
    ydot, _ = sw.rate(y_star, y_expl, h, lag)
    sol = sw.last_solution
    phi_e, np_e, nm_e, _ = sw.unpack(y_expl)
    ndot = sw.motor_rates(np.stack((np_e, nm_e)), dynein.sliding_rate(sol.phi_dot), h)
    np.testing.assert_array_equal(ydot, sw.pack(sol.phi_dot, ndot[0], ndot[1],
                                                sol.base_velocity))
    assert sw.last_powers == sw.step_powers(sol, n_plus, n_minus, phi_e + h * sol.phi_dot)


@pytest.mark.parametrize(("base", "border_lag"), [("free", False), ("free", True),
                                                  ("clamped", False)])
def test_rate_solves_the_system_of_its_state(rng, base, border_lag):
    """Swimmer.rate's compiled core (swimmer._rate_core) gives the solution of system and
    solve_system at the extrapolated state with gamma = h and the shape phi_expl, bit for
    bit: free (border sums at the state, or from the lag as the multirate lag passes
    them) and clamped (no border rows)."""
    sw = Swimmer(FREE.replace(base=base))
    sw.border_lag = border_lag
    nf = sw.nf
    phi = project_tip(0.3 * np.sin(2.0 * sw.s))
    y_star = sw.pack(phi, *(FREE.n0 * (1 + 0.2 * rng.random((2, nf)))), rng.normal(size=3))
    y_expl = y_star + 1e-3 * rng.normal(size=y_star.shape)
    phi_s, n_plus, n_minus, x0 = sw.unpack(y_star)
    u_d = 0.01 * rng.normal(size=(nf, 3))
    lag = u_d
    if border_lag:
        x = sw.system(phi_s, n_plus, n_minus, x0).x
        lag = np.concatenate([u_d, sw.coupling.border_sums(rotation(phi_s[0]), x, x0)
                              .reshape(-1, 3)])
    h = 2e-3
    sw.rate(y_star, y_expl, h, lag)
    got = sw.last_solution
    want = sw.solve(phi_s, n_plus, n_minus, x0, u_d, phi_expl=y_expl[:nf], gamma=h)
    for field in ("x", "t", "n", "phi_s", "tension", "normal_force", "phi_dot", "v_t0", "v_n0",
                  "base_velocity", "f_flagellum"):
        np.testing.assert_array_equal(getattr(got, field), getattr(want, field), err_msg=field)


def test_compiled_combinations_are_the_numpy_expressions(rng):
    """steppers._combine and _milne (Eqs. (8.1), (8.2), (8.4)) and the error norm
    (linalg.max_abs) equal their numpy expressions bit for bit, NaN included."""
    from sperm.linalg import max_abs
    from sperm.steppers import _combine, _milne

    for shape in ((7,), (5, 3)):
        values = tuple(rng.normal(size=shape) for _ in range(3))
        weights = tuple(rng.normal(size=3))
        expected = weights[0] * values[0] + weights[1] * values[1] + weights[2] * values[2]
        np.testing.assert_array_equal(_combine(weights, values), expected)
    y_new, ys, c = rng.normal(size=7), tuple(rng.normal(size=(3, 7))), 0.4
    pred = _combine((1.5, -0.7, 0.2), ys)
    np.testing.assert_array_equal(_milne(y_new, (1.5, -0.7, 0.2), ys, c), c * (y_new - pred))
    v = rng.normal(size=9)
    assert max_abs(v) == np.max(np.abs(v))
    v[4] = np.nan
    assert np.isnan(max_abs(v))
    v[4] = -np.inf
    assert max_abs(v) == np.inf


def test_state_summary_is_the_checks_numpy_form(rng):
    """simulation._state_summary: finiteness of y and lag, and the motor fractions' extremes."""
    from sperm.simulation import _state_summary

    y, lag = rng.normal(size=12), rng.normal(size=(3, 3))
    assert _state_summary(y, lag, 3, 9) == (True, y[3:9].min(), y[3:9].max())
    for bad in (np.nan, np.inf):
        y2, lag2 = y.copy(), lag.copy()
        y2[10] = bad
        lag2[1, 2] = bad
        assert not _state_summary(y2, lag, 3, 9)[0]
        assert not _state_summary(y, lag2, 3, 9)[0]


# -- one body among others: its sources, targets and incident flows -----------------------
def test_sources_are_the_bodys_force_and_torque_free_point_forces(free_run):
    """Swimmer.sources: the flagellum's w_j f_f,j and the head's own rule's points with
    weights times f_h, lab frame, sum to zero force and torque (the cell is force- and
    torque-free); and their Stokeslet sum at the flagellum nodes far from the head is the
    head's single layer there, rotated to the lab frame (docs/model.md §7.4)."""
    from flowviz.stokes.sums import stokeslet_sum

    sim, _ = free_run
    sw = sim.swimmer
    sol = sw.instantaneous(sim.stepper.y, sim.stepper.lag)
    f_h = sw.head_traction(sol)
    points, forces = sw.sources(sol, f_h)
    layer = sw.head.layer
    assert points.shape == forces.shape == (sw.nf + layer.weights.shape[0], 3)
    scale = np.abs(forces).sum()
    assert np.abs(forces.sum(axis=0)).max() < 1e-11 * scale
    torque = np.cross(points - sol.x0, forces).sum(axis=0)
    assert np.abs(torque).max() < 1e-11 * scale * (np.abs(points - sol.x0).max())
    xb = sw.coupling.body_points(sol)
    far = np.linalg.norm(xb[:, None] - layer.centroids[None], axis=2).min(axis=1) \
        > layer.near.near_factor * layer.edges.max()
    assert far.sum() > sw.nf // 2
    u_layer = layer.evaluate(xb[far], f_h) @ sol.rotation.T
    head = slice(sw.nf, None)
    u_far = stokeslet_sum(sol.x[far], points[head], forces[head], parallel=False)
    np.testing.assert_allclose(u_far, u_layer, rtol=0, atol=1e-12 * np.abs(u_layer).max())


def test_incident_flows_enter_the_disturbance_and_the_heads_no_slip(free_run, rng):
    """The flow incident from other bodies (None: zero, bit for bit): u^d gains it at the
    flagellum's nodes, and at the head's collocation points (Swimmer.targets) it enters
    the no-slip as the head's own motion does: an incident S (v(0) + dphi/dt(0) e_z x
    (x_h - x(0))) gives the tractions of the head held still (paper Eqs. (27), (29))."""
    import dataclasses

    sim, _ = free_run
    sw = sim.swimmer
    sol = sw.instantaneous(sim.stepper.y, sim.stepper.lag)
    f_h = sw.head_traction(sol)
    nodes, collocation = sw.targets(sol)
    np.testing.assert_array_equal(nodes, sol.x)
    np.testing.assert_allclose((collocation - sol.x0) @ sol.rotation + sw.junction,
                               sw.coupling.collocation, rtol=0, atol=1e-15)
    u_inc = rng.normal(size=(sw.nf, 3))
    np.testing.assert_array_equal(sw.disturbance(sol, f_h, np.zeros((sw.nf, 3))),
                                  sw.disturbance(sol, f_h))
    np.testing.assert_allclose(sw.disturbance(sol, f_h, u_inc) - sw.disturbance(sol, f_h),
                               u_inc, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(sw.head_traction(sol, incident=np.zeros_like(collocation)),
                                  f_h)
    rigid = sw.scale * (sol.base_velocity + sol.omega * np.cross([0.0, 0.0, 1.0],
                                                                 collocation - sol.x0))
    phi_dot = sol.phi_dot.copy()
    phi_dot[0] = 0.0
    still = dataclasses.replace(sol, v_t0=0.0, v_n0=0.0, phi_dot=phi_dot)
    np.testing.assert_allclose(sw.head_traction(sol, incident=rigid), sw.head_traction(still),
                               rtol=0, atol=1e-12 * np.abs(f_h).max())
    assert np.abs(sw.head_traction(still) - f_h).max() > 1e-3 * np.abs(f_h).max()
    clamped = Swimmer(FREE.replace(base="clamped"))
    assert clamped.targets(sol)[1].shape == (0, 3)
    assert clamped.sources(sol, np.zeros((0, 3)))[0].shape == (sw.nf, 3)
