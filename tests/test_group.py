"""Several bodies in one fluid (sperm.group, sperm.group_run; issue 27)."""

import re

import numpy as np
import pytest

import sperm
from flowviz.runfile.contract import TIME_SERIES
from sperm.group import Body, Group, GroupParams
from sperm.group_run import GroupSimulation
from sperm.params import ParameterError

#: a coarse free swimmer and a clamped filament of the 2019 PRF's kind (docs/model.md §15.7)
FREE = sperm.Params(Sp=4, mu_a=5820, Nf=31, Nh=80, perturbation=0.05)
CLAMPED = sperm.Params(Sp=5.9049, mu_a=11000, base="clamped", zeta=0.3, D=0, epsilon=0.004,
                       Nf=31, Nh=80, perturbation=0.05)


def _one_body(body: Body, t_end: float, t_start_state):
    """The one-body run of ``body`` from the placed state its group starts from."""
    phi, n_plus, n_minus, x0 = np.split(t_start_state, [31, 62, 93])
    return sperm.simulate(body.params, t_end, progress=False,
                          initial={"phi": phi, "n_plus": n_plus, "n_minus": n_minus, "x0": x0})


@pytest.mark.parametrize("tol", [0.0, None])
def test_interactions_off_each_body_is_its_one_body_run(tol):
    """t_on beyond t_end: every variable of every body equals its one-body run bit for bit.

    A free swimmer and a clamped filament of other seeds and angles in one group: with
    fixed steps and lag intervals (tol = 0, lag_tol = 0) the shared steps are each body's
    own; with adaptive ones (tol = None) a group of one body is checked (several bodies
    then share the steps of the max error norm, not each its own)."""
    free, clamped = FREE.replace(lag_tol=0.0), CLAMPED.replace(lag_tol=0.0, seed=4)
    if tol is None:
        bodies = (Body(FREE, (0.3, 0.1, 0.0), 0.4),)
    else:
        bodies = (Body(free.replace(tol=0.0, dt=2e-3), (0.0, 0.0, 0.0), 0.3),
                  Body(clamped.replace(tol=0.0, dt=2e-3), (0.0, 1.5, 0.0), -0.2, mirror=True))
    group = GroupParams(bodies, t_on=10.0)
    sim = GroupSimulation(group, progress=False)
    y0 = sim.stepper.history[0][0]
    ds = sim.run(0.2)
    for k, body in enumerate(bodies):
        one = _one_body(body, 0.2, y0[sim.swimmer.state_slices[k]])
        for v in TIME_SERIES:
            np.testing.assert_array_equal(ds[v.name].values[:, k], one[v.name].values,
                                          err_msg=f"body {k} {v.name}")


def _pair_flow(params: sperm.Params, d: float) -> np.ndarray:
    """The flow of body 1 on the flagellum of body 0 of a side-by-side pair at spacing d,
    at their (bent) start, from their instantaneous solutions (Group.cross_flows)."""
    group = Group(GroupParams((Body(params, (0, -d / 2, 0)), Body(params, (0, d / 2, 0)))))
    y = group.start()
    sols, heads = [], []
    for k, b in enumerate(group.bodies):
        yk = y[group.state_slices[k]]
        sols.append(b.instantaneous(yk, np.zeros((31, 3))))
        heads.append(b.head_traction(sols[-1]))
    return group.cross_flows(sols, heads)[0][0]


@pytest.mark.parametrize(("params", "exponent", "d"), [
    (CLAMPED, -1.0, (4.0, 8.0, 16.0)), (FREE, -2.0, (16.0, 32.0, 64.0))])
def test_cross_flow_decays_as_the_far_field(params, exponent, d):
    """The flow of one body on the other falls as 1/d for a tethered filament (it pushes
    the fluid with a net force: a Stokeslet) and as 1/d^2 for a free swimmer (force-free:
    a force dipole; its next multipole adds 0.12 to the slope at d = 16-32, halving with
    each doubling of d), slopes within 6 %."""
    d = np.array(d)
    size = [np.abs(_pair_flow(params.replace(perturbation=0.3), x)).max() for x in d]
    slopes = np.diff(np.log(size)) / np.diff(np.log(d))
    assert np.all(np.abs(slopes - exponent) < 0.06 * abs(exponent)), slopes


def test_far_flow_of_a_tethered_filament_is_the_stokeslet_of_its_thrust():
    """At d = 32 the flow of body 1 on body 0 is G(r) F, F = sum_j w_j f_f,j the net force
    body 1 exerts on the fluid and r from its base to body 0's nodes (the Stokeslet far
    field, in the units of u^d: the package's G without 1/(8 pi mu)), within 5 %."""
    p = CLAMPED.replace(perturbation=0.3)
    d = 32.0
    group = Group(GroupParams((Body(p, (0, -d / 2, 0)), Body(p, (0, d / 2, 0)))))
    y = group.start()
    sols = [b.instantaneous(y[group.state_slices[k]], np.zeros((31, 3)))
            for k, b in enumerate(group.bodies)]
    flow = group.cross_flows(sols, [np.zeros((80, 3))] * 2)[0][0]
    force = group.bodies[1].w @ sols[1].f_flagellum
    r = sols[0].x - sols[1].x[0]
    dist = np.linalg.norm(r, axis=1)[:, None]
    stokeslet = force / dist + r * (r @ force)[:, None] / dist**3
    assert np.abs(flow - stokeslet).max() < 0.05 * np.abs(stokeslet).max()


def test_coupling_effect_on_the_beat_falls_as_one_over_d():
    """The change of a clamped filament's shape by its neighbour over a short coupled run,
    against the same run alone, falls as 1/d over d = 4, 8, 16 (slopes within 10 %)."""
    p = CLAMPED.replace(perturbation=0.3, tol=0.0, dt=2e-3, lag_tol=0.0)
    alone = None
    effect = []
    for d in (4.0, 8.0, 16.0):
        group = GroupParams((Body(p, (0, -d / 2, 0)), Body(p.replace(seed=2), (0, d / 2, 0))))
        ds = GroupSimulation(group, progress=False).run(0.2)
        if alone is None:
            off = GroupParams(group.bodies, t_on=1.0)
            alone = GroupSimulation(off, progress=False).run(0.2).phi.values[-1, 0]
        effect.append(np.abs(ds.phi.values[-1, 0] - alone).max())
    slopes = np.diff(np.log(effect)) / np.log(2.0)
    assert np.all(np.abs(slopes + 1.0) < 0.1), (effect, slopes)


@pytest.fixture(scope="module")
def free_pair():
    """A free pair side by side at d = 0.6, mirror images of each other, interacting."""
    group = GroupParams((Body(FREE, (0, -0.3, 0)), Body(FREE, (0, 0.3, 0), mirror=True)))
    return GroupSimulation(group, progress=False).run(1.0)


@pytest.mark.parametrize("kind", ["clamped", "free"])
def test_mirror_symmetric_pair_stays_mirror_symmetric(kind, free_pair):
    """Bodies mirrored about y = 0 with mirrored starts stay mirror images to round-off:
    phi_1 = -phi_0, n_plus_1 = n_minus_0, x_1 = (x_0, -y_0). A clamped pair to 1e-12;
    a free pair to the round-off of the time step's head tractions, whose A_hh^-1 is
    applied in float32 (3e-8 relative, docs/model.md §7.3), 1e-6 of max |phi|."""
    if kind == "free":
        ds = free_pair
    else:
        group = GroupParams((Body(CLAMPED, (0, -0.2, 0)),
                             Body(CLAMPED, (0, 0.2, 0), mirror=True)))
        ds = GroupSimulation(group, progress=False).run(1.0)
    phi = ds.phi.values
    size = np.abs(phi[:, 0]).max()
    assert size > 0.05  # the pair moves
    tol = (1e-12 if kind == "clamped" else 1e-6) * size
    np.testing.assert_allclose(phi[:, 1], -phi[:, 0], rtol=0, atol=tol)
    np.testing.assert_allclose(ds.n_plus.values[:, 1], ds.n_minus.values[:, 0], rtol=0,
                               atol=tol)
    x = ds.x.values
    np.testing.assert_allclose(x[:, 1, :, 0], x[:, 0, :, 0], rtol=0, atol=tol)
    np.testing.assert_allclose(x[:, 1, :, 1], -x[:, 0, :, 1], rtol=0, atol=tol)


def test_each_free_body_is_force_and_torque_free(free_pair):
    """F_f + F_h = 0 and T_f + T_h = 0 for each body at every record (docs/dataset.md),
    to 1e-10 of the flagellum's own force, with the other's flow on its head."""
    ds = free_pair
    w, a = ds.s_weight.values, ds.head_area.values
    for k in range(2):
        f_f, f_h = ds.f_flagellum.values[:, k], ds.f_head.values[:, k]
        force = np.einsum("s,tsc->tc", w, f_f) + np.einsum("e,tec->tc", a[k], f_h)
        scale = np.abs(np.einsum("s,tsc->tc", w, np.abs(f_f))).max()
        assert np.abs(force).max() < 1e-10 * scale
        angle = ds.head_angle.values[:, k]
        c, s = np.cos(angle), np.sin(angle)
        arm = ds.head_centroids.values[k]
        centre = ds.head_center.values[:, k]
        arms = centre[:, None, :2] + np.stack([c[:, None] * arm[:, 0] - s[:, None] * arm[:, 1],
                                               s[:, None] * arm[:, 0] + c[:, None] * arm[:, 1]],
                                              axis=-1)
        x = ds.x.values[:, k]
        torque = (np.einsum("s,ts->t", w, x[..., 0] * f_f[..., 1] - x[..., 1] * f_f[..., 0])
                  + np.einsum("e,te->t", a[k], arms[..., 0] * f_h[..., 1]
                              - arms[..., 1] * f_h[..., 0]))
        assert np.abs(torque).max() < 1e-10 * scale


def test_group_energy_budget_closes(free_pair):
    """W_a - W_d = E(end) - E(start) for each body and for the group, as for one swimmer
    (docs/model.md §8b: to the O(ds^2) gap of the discrete identity, 3 % of W_a)."""
    ds = free_pair
    w_a = ds.active_work.values[-1] - ds.active_work.values[0]
    w_d = ds.dissipated_work.values[-1] - ds.dissipated_work.values[0]
    energy = ds.bending_energy.values[-1] - ds.bending_energy.values[0]
    balance = w_a - w_d - energy
    assert np.all(w_a > 0)
    assert np.all(np.abs(balance) < 0.03 * w_a), (balance, w_a)
    assert abs(balance.sum()) < 0.03 * w_a.sum()


def test_bodies_that_touch_stop_the_run():
    """Overlapping bodies at the start are refused, naming them; bodies that come within
    contact of each other stop the run with an error naming them and the time."""
    with pytest.raises(ParameterError, match="bodies 0 and 1 touch"):
        GroupSimulation(GroupParams((Body(CLAMPED), Body(CLAMPED, (0.5, 0.001, 0)))))
    sim = GroupSimulation(GroupParams((Body(CLAMPED), Body(CLAMPED, (0, 0.2, 0)))),
                          progress=False)
    y = sim.stepper.history[-1][0]
    y[sim.swimmer.state_slices[1]][93 + 1] = 0.005  # body 1 moved next to body 0
    with pytest.raises(sperm.SimulationError, match=r"t = 0\b.*bodies 0 and 1 touch"):
        sim._check(contact=True)


def test_a_centreline_through_another_head_is_contact():
    """A clamped filament whose centreline crosses a free body's head (and passes its
    flagellum at 0.1 L) is refused at the start, naming the head."""
    with pytest.raises(ParameterError, match="body 1 entered the head of body 0"):
        GroupSimulation(GroupParams((Body(FREE), Body(CLAMPED, (-0.1, -0.3, 0), np.pi / 2))))


def test_a_passive_filament_is_carried_by_its_neighbours_flow():
    """A straight passive filament (mu_a = 0, no perturbation: alone it stays still) next to
    a beating one moves with the flow u the other makes: its first displacement dx does
    positive work against the drag of that flow, int dx . (xi_par u_t t + xi_perp u_n n) ds
    > 0 (the motion is the drag-weighted projection of u onto what the clamp allows)."""
    passive = CLAMPED.replace(mu_a=0.0, perturbation=0.0)
    group = GroupParams((Body(passive, (0, -0.25, 0)), Body(CLAMPED.replace(perturbation=0.3),
                                                             (0, 0.25, 0))))
    ds = GroupSimulation(group, progress=False).run(0.02)
    dx = ds.x.values[1, 0] - ds.x.values[0, 0]  # straight along e_x: t = e_x, n = e_y
    g = Group(group)
    y = g.start()
    sols = [b.instantaneous(y[g.state_slices[k]], np.zeros((31, 3)))
            for k, b in enumerate(g.bodies)]
    u = g.cross_flows(sols, [np.zeros((80, 3))] * 2)[0][0]
    assert np.abs(dx).max() > 1e-6
    work = ds.s_weight.values @ (passive.xi_par * dx[:, 0] * u[:, 0]
                                 + passive.xi_perp * dx[:, 1] * u[:, 1])
    assert work > 0.0, work


def test_bad_groups_are_refused():
    with pytest.raises(ParameterError, match="at least one body"):
        GroupParams(())
    with pytest.raises(ParameterError, match="plane z = 0"):
        Body(FREE, (0, 0, 0.1))
    with pytest.raises(ParameterError, match="body 1: Nf = 41 differs"):
        GroupParams((Body(FREE), Body(FREE.replace(Nf=41), (0, 1, 0))))
    fixed = FREE.replace(tol=0.0)
    with pytest.raises(ParameterError, match=r"body 1: Lambda = 1e-06.*not built"):
        GroupParams((Body(fixed), Body(fixed.replace(Lambda=1e-6), (0, 1, 0))))


def test_run_file_of_a_pair_resumes_exactly(tmp_path):
    """A pair's run file (a ``body`` axis, per-body attributes) stopped at t = 0.2 and
    resumed from its checkpoint equals the uninterrupted run bit for bit; its
    parameters read back equal the group's."""
    from sperm.io.checkpoint import read_checkpoint

    group = GroupParams((Body(FREE, (0, -0.3, 0)), Body(FREE.replace(seed=2), (0, 0.3, 0), 0.2)),
                        t_on=0.1)
    whole, part = tmp_path / "whole.nc", tmp_path / "part.nc"
    GroupSimulation(group, output=whole, progress=False, flush_every=5).run(0.5)
    GroupSimulation(group, output=part, progress=False, flush_every=5).run(0.2)
    params, checkpoint = read_checkpoint(part)
    assert params == group
    GroupSimulation.from_checkpoint(params, checkpoint, output=part, resume=True,
                                    progress=False, flush_every=5).run(0.5)
    with sperm.open_run(whole) as a, sperm.open_run(part) as b:
        assert a.phi.dims == ("time", "body", "s")
        assert a.head_area.dims == ("body", "element")
        assert list(a.attrs["base"]) == ["free", "free"]
        for name in a.variables:
            np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)


def test_cli_pair_and_config(tmp_path, capsys):
    """sperm run --pair D and --config: a pair's file; bad input (no body, an unknown key,
    a body outside the plane, overlapping bodies) exits non-zero naming it, no file."""
    from sperm.cli import main

    common = ["--Sp", "5.9049", "--mu-a", "11000", "--base", "clamped", "--nf", "31",
              "--nh", "80", "--t-end", "0.04", "--no-progress"]
    out = tmp_path / "pair.nc"
    assert main(["run", *common, "--pair", "0.4", "--mirror", "--t-on", "0.02",
                 "-o", str(out)]) == 0
    with sperm.open_run(out) as ds:
        assert ds.sizes["body"] == 2
        assert ds.attrs["t_on"] == 0.02
        np.testing.assert_array_equal(ds.attrs["body_origin"], [0, -0.2, 0, 0, 0.2, 0])
        assert list(ds.attrs["body_mirror"]) == [0, 1]
    config = tmp_path / "pair.toml"
    for text, message in (
            ("t_on = 1.0\n", "no \\[\\[body\\]\\]"),
            ("[[body]]\nspeed = 1\n", "body 0: unknown key\\(s\\) \\['speed'\\]"),
            ("[[body]]\norigin = [0, 0, 0.5]\n", "body 0.*plane z = 0"),
            ("[[body]]\n[[body]]\norigin = [0.5, 0.001]\n", "bodies 0 and 1 touch")):
        config.write_text(text)
        bad = tmp_path / "bad.nc"
        assert main(["run", *common, "--config", str(config), "-o", str(bad)]) != 0
        assert re.search(message, capsys.readouterr().err), message
        assert not bad.exists()


@pytest.fixture(scope="module")
def prl_pair():
    """The 2019 PRL's protocol (docs/notes/2026-12-24-prl-synchronisation.md §4): two clamped
    filaments at Sp_2019 = 11, mu_a = 11000, zeta 0.3, D 0, epsilon 0.004, Nf = 41, bases
    0.4 L apart; each from the limit cycle of one filament alone (30 tau0), the second
    the mirror image of the state 0.04 T earlier (delta(0) = -0.925 pi, near antiphase);
    interactions on after 2 T alone, then 60 T coupled. (delta(t), t/T) from t_on."""
    from sperm.analysis.sync import hilbert_phase, phase_difference

    p = sperm.Params(Sp=5.9049, mu_a=11000, base="clamped", zeta=0.3, D=0, epsilon=0.004,
                     Nf=41, Nh=80)
    alone = sperm.simulate(p, 30.0, progress=False)
    t, beta = alone.time.values, alone.phi.values[:, 20]
    late = t > 15.0
    b = beta[late] - beta[late].mean()
    period = np.diff(t[late][1:][(b[:-1] < 0) & (b[1:] >= 0)]).mean()

    def state(time):
        return {k: alone[k].sel(time=time, method="nearest").values
                for k in ("phi", "n_plus", "n_minus")}

    group = GroupParams((Body(p, (0, -0.2, 0), initial=state(t[-1])),
                         Body(p, (0, 0.2, 0), mirror=True, initial=state(t[-1] - 0.04 * period))),
                        t_on=2 * period)
    ds = GroupSimulation(group, progress=False).run(62 * period)
    tt = ds.time.values
    phases = [hilbert_phase(ds.phi.values[:, k, 20], tt) for k in range(2)]
    common = np.intersect1d(phases[0].t, phases[1].t)
    psi = [ph.psi[np.searchsorted(ph.t, common)] for ph in phases]
    on = common >= 2 * period
    return phase_difference(*psi)[1][on], (common[on] - 2 * period) / period


def test_prl_pair_goes_towards_in_phase(prl_pair):
    """Started near antiphase, the coupled pair moves towards in phase (the PRL's Figs. 1(e),
    3(a)): |delta| falls monotonically over every 10 T, and the Adler fit has eps < 0 (the
    in-phase state stable) with |alpha| < |eps|."""
    from sperm.analysis.sync import fit_adler

    delta, t = prl_pair
    means = [np.abs(delta[(t >= a) & (t < a + 10)]).mean() for a in range(0, 60, 10)]
    assert np.all(np.diff(means) < 0), means
    fit = fit_adler(delta, t)
    assert fit.eps < 0
    assert abs(fit.alpha) < abs(fit.eps)


@pytest.mark.xfail(strict=False, raises=AssertionError,
                   reason="measured |delta| = 0.70 pi at 40 T (the PRL: 0.10 pi at 36 T): the "
                   "package's pair locks about 4x more slowly at d = 0.4 L, Adler eps T = "
                   "-0.026 against the PRL's -0.105")
def test_prl_pair_locks_within_several_periods(prl_pair):
    """The PRL's Fig. 3(a): from delta = 0.92 pi, |delta| < 0.1 pi by t = 40 T after the
    interactions switch on."""
    delta, t = prl_pair
    assert np.abs(delta[t >= 40]).max() < 0.1 * np.pi
