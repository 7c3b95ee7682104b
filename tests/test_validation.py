"""Cross-module validation on real simulation runs (docs/model.md §14).

Each check ties a full nonlinear run of sperm.simulate to an independent part of the
package: the linear stability of the straight swimmer (sperm.analysis.stability,
paper section III A), the beat metrics of sperm.analyze, the flow fields of flowviz
read from the run file, and the run file contract (flowviz.runfile.contract). The runs are
coarse (Nf = 41, Nh = 80 or 320); the shared beating runs are session fixtures of
tests/conftest.py, written once per session into a temporary directory.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import flowviz
import sperm
from flowviz.runfile.contract import check_run, rotation_z
from flowviz.stokes.mesh import project_onto_spheroid
from sperm import Params
from sperm.analysis import analyze_run
from sperm.analysis.head_spec import HeadSpec
from sperm.analysis.stability import dominant_eigenvalue, hopf_threshold

# -- 1. linear stability vs the nonlinear run (paper section III A) ---------------------------
#: spherical head of the linear stability problem (Stokes drag 6 pi R, 8 pi R^3)
R_SPHERE = 0.05
#: local hydrodynamics: the linearised problem of docs/model.md §9 uses resistive-force theory
LINEAR = Params(Sp=4.0, mu_a=1000.0, head_semi_axes=(R_SPHERE,) * 3, hydrodynamics="local",
                Nf=41, Nh=80, dt=1e-3, save_every=10)
LINEAR_T_END = 10.0
#: the fit starts after the initial (unresolved) transient; the pencil separates the rest
FIT_START = 1.0
#: poles kept by the matrix pencil: three complex pairs (the dominant and two decaying)
PENCIL_ORDER = 6


def pencil_eigenvalues(t: np.ndarray, y: np.ndarray, order: int = PENCIL_ORDER) -> np.ndarray:
    """Exponents sigma_k of y(t) ~ sum_k c_k e^{sigma_k t} (matrix pencil), largest Re first.

    The Hankel matrix of the equally spaced samples has rank ``order`` for such a
    sum; the shift invariance of its leading right singular vectors gives the
    poles z_k = e^{sigma_k h} (Hua and Sarkar's matrix pencil).
    """
    h = t[1] - t[0]
    hankel = np.lib.stride_tricks.sliding_window_view(y, y.size // 2 + 1)
    v = np.linalg.svd(hankel, full_matrices=False)[2][:order].T
    z = np.linalg.eigvals(np.linalg.pinv(v[:-1]) @ v[1:])
    sigma = np.log(z.astype(complex)) / h
    return sigma[np.argsort(-sigma.real)]


@pytest.fixture(scope="module", params=["free", "clamped"])
def threshold(request):
    """(base, mua_hopf, omega_hopf) of the straight swimmer with a sphere head of R_SPHERE."""
    base = request.param
    mua, omega = hopf_threshold(LINEAR, HeadSpec.sphere(R_SPHERE, base=base))
    return base, mua, omega


@pytest.mark.parametrize("factor", [0.9, 1.1])
def test_nonlinear_run_decays_below_and_grows_above_the_hopf_threshold(threshold, factor):
    """At 0.9 and 1.1 x mua_hopf the seeded run decays / grows at the eigenvalue's rate.

    The simulation's head is the BEM sphere (Nh = 80) and its tethered base phi(0) = 0,
    v(0) = 0 is the stability module's "clamped" base. Signal: the bend phi(1) - phi(0)
    (free of the neutral rigid rotation phi = const), its exponents from a matrix
    pencil. Measured (Nf = 41, dt = 1e-3): Im sigma to 0.1 % (free) and 0.2 % (clamped),
    Re sigma to 0.3 % (free) and 3-6 % (clamped).
    """
    base, mua, _ = threshold
    p = LINEAR.replace(mu_a=factor * mua, base=base)
    ds = sperm.simulate(p, LINEAR_T_END, progress=False)
    t = ds.time.values
    late = t >= FIT_START
    bend = ds.phi.values[:, -1] - ds.phi.values[:, 0]
    fitted = pencil_eigenvalues(t[late], bend[late])[0]
    growth, omega = fitted.real, abs(fitted.imag)
    sigma = dominant_eigenvalue(p, HeadSpec.sphere(R_SPHERE, base=base))
    assert np.sign(growth) == np.sign(factor - 1.0) == np.sign(sigma.real)
    assert abs(omega - sigma.imag) < 0.01 * sigma.imag, (omega, sigma)
    assert abs(growth - sigma.real) < 0.1 * abs(sigma.real), (growth, sigma)
    # still linear: the 1e-3 perturbation stays small over the run
    assert np.abs(ds.phi.values).max() < 0.1


# -- 2. beat metrics of real runs (sperm.analyze) ---------------------------------------------
@pytest.fixture(scope="module")
def free_beat(beating_free_run):
    ds = xr.open_dataset(beating_free_run)
    yield ds, sperm.analyze(ds)
    ds.close()


def _crossing_frequency(t: np.ndarray, y: np.ndarray) -> float:
    """Beat frequency (1/tau0) from the zero crossings of y - mean(y), interpolated linearly."""
    y = y - y.mean()
    k = np.nonzero(np.sign(y[1:]) != np.sign(y[:-1]))[0]
    crossings = t[k] - y[k] * (t[k + 1] - t[k]) / (y[k + 1] - y[k])
    return 0.5 * (crossings.size - 1) / (crossings[-1] - crossings[0])


def test_free_swimmer_beat_metrics(free_beat):
    """Sp = 4, mu_a = 5820: the analyses of a real run agree with measures made here.

    Frequency vs the zero crossings of the head angle over the analysed whole beats;
    speed vs the head's net displacement over them; the bending wave travels from
    base to tip (paper: always, for free swimmers).
    """
    ds, a = free_beat
    assert a["oscillating"], a
    assert a["n_beats"] >= 4, a
    t = ds.time.values
    window = (t >= a["t_start"]) & (t <= a["t_end"])
    f_cross = _crossing_frequency(t[window], ds.head_angle.values[window])
    assert abs(f_cross - a["frequency"]) < 0.005 * a["frequency"], (f_cross, a["frequency"])
    assert a["wave_direction"] == "base-to-tip"
    assert a["wave_number"] > 2.0  # rad/L: about one wavelength on the flagellum
    centre = ds.head_center.interp(time=[a["t_start"], a["t_end"]]).values
    net = np.linalg.norm(centre[1] - centre[0]) / (a["t_end"] - a["t_start"])
    assert a["speed"] > 0.01
    assert abs(net - a["speed"]) < 0.02 * a["speed"], (net, a["speed"])


def test_tethered_flagellum_beats_without_swimming(beating_tethered_run):
    """The clamped flagellum beats (base to tip) and its head/base does not move."""
    with xr.open_dataset(beating_tethered_run) as ds:
        a = sperm.analyze(ds)
        assert a["oscillating"], a
        assert a["wave_direction"] == "base-to-tip"
        t = ds.time.values
        window = (t >= a["t_start"]) & (t <= a["t_end"])
        tip = ds.x.values[window, -1]
        tip_speed = np.mean(np.linalg.norm(np.diff(tip, axis=0), axis=1) / np.diff(t[window]))
    assert tip_speed > 0.1  # measured 0.215 L/tau0
    assert a["speed"] < 1e-6 * tip_speed, (a["speed"], tip_speed)
    # its amplitude is the tip's (--track tip): the range of the tip's transverse
    # displacement, at most twice the wave amplitude (the envelope's widest half-range)
    assert a["amplitude"] < 1e-12
    at_tip = sperm.analyze(ds, track="tip")
    edges = analyze_run(ds).beat.beat_edges
    tip_y = ds.x.values[:, -1, 1]  # clamped along e_x at the origin: transverse = y
    ranges = [np.ptp(tip_y[(t >= a) & (t <= b)]) for a, b in itertools.pairwise(edges)]
    assert at_tip["amplitude"] == pytest.approx(np.mean(ranges), rel=0.01)
    assert at_tip["amplitude"] <= 2 * a["wave_amplitude"] * (1 + 1e-12)


def test_low_activity_beat_and_energy_budget(low_activity_run):
    """Sp = 4, mu_a = 1749 (just above the onset): a small mode-1 beat whose budget closes.

    Over whole beats W_a = W_d to < 1 % (measured 0.21 %), Eq. (eq:budget); the
    first two principal components carry > 90 % of the curvature variance (paper;
    measured 99.3 %).
    """
    a = sperm.analyze(low_activity_run)
    assert a["oscillating"], a
    assert a["n_beats"] >= 10, a
    assert a["wave_direction"] == "base-to-tip"
    assert abs(a["energy_residual"]) < 0.01, a["energy_residual"]
    assert abs(a["energy_closure"]) < 0.01, a["energy_closure"]
    assert a["pca_variance"] > 0.9, a["pca_variance"]
    assert a["speed"] > 0
    # the article's mode-1 example (Fig. 4a(i)): the junction's arcs bulge backward
    # (docs/model.md §10.5), significantly at 3 standard errors
    assert a["concavity"] < -3 * a["concavity_stderr"], a["concavity"]
    assert a["mode"] == 1.0, a


def test_two_modes_at_one_sperm_number(low_activity_run, mode_two_run):
    """The article's two modes at Sp = 4, each reached from rest as in its Fig. 4a.

    mu_a = 1749 (Nf = 41) and mu_a = 11928 (Nf = 61; the coarsest grid at which the
    mode-2 beat is reached, conftest.MODE_TWO) at the default D = 3.33e-3 and head
    (0.1, 0.05, 0.05). The junction's paths have opposite concavity, each
    significant at 3 standard errors (mode 1: arcs bulging backward); mode 2 has the
    shorter wavelength (larger wave number) and the much weaker head rotation
    (docs/model.md §15.2; measured at Nf = 61: C = +0.061, k = 7.0 rad/L, rotation
    0.72 rad against C = -0.03, k = 4.4, rotation 0.49 at 1749), and a lower
    frequency than mode 1 below it.
    """
    from conftest import MODE_TWO_TRANSIENT

    one = sperm.analyze(low_activity_run)
    two = sperm.analyze(mode_two_run, transient=MODE_TWO_TRANSIENT)
    assert one["oscillating"], one["reason"]
    assert two["oscillating"], two["reason"]
    assert two["n_beats"] >= 4, two
    assert one["concavity"] < -3 * one["concavity_stderr"], one
    assert two["concavity"] > 3 * two["concavity_stderr"], two
    assert (one["mode"], two["mode"]) == (1.0, 2.0)
    assert two["wave_number"] > one["wave_number"] + 1.0, (two["wave_number"], one["wave_number"])
    assert two["wave_direction"] == one["wave_direction"] == "base-to-tip"


def test_mode_two_rotates_the_head_less_than_mode_one(free_beat, mode_two_run):
    """The article: mode 1 "involves large rotations of the sperm head", mode 2 "much
    weaker rotations" (Sp = 4: mu_a = 5820 against 11928; measured 1.5 and 0.72 rad)."""
    from conftest import MODE_TWO_TRANSIENT

    _, one = free_beat
    two = sperm.analyze(mode_two_run, transient=MODE_TWO_TRANSIENT)
    assert one["mode"] == 1.0, one["mode"]
    assert two["mode"] == 2.0, two["mode"]
    assert two["head_rotation"] < 0.7 * one["head_rotation"], (two["head_rotation"],
                                                               one["head_rotation"])
    assert two["wave_number"] > one["wave_number"]


# -- 2b. the tethered filament against its peer (Chakrabarti & Saintillan 2019, Fig. 5) ------
#: the 2019 article's filament: a / L = 200 nm / 50 um, mu = 100, zeta = 0.3, eta = 0.14,
#: fbar = 2, no motor diffusion, clamped base, no head
PEER_2019 = Params(Sp=1.0, mu_a=1000.0, base="clamped", zeta=0.3, D=0.0, epsilon=0.004,
                   Nf=61, Nh=80)
#: its Fig. 5 digitised (gallery/data/published_2019_fig5.csv)
PEER_2019_CSV = Path(__file__).resolve().parents[1] / "gallery" / "data" / "published_2019_fig5.csv"


def sp_from_2019(sp_2019: float, params: Params) -> float:
    """The package's Sp of the 2019 article's Sp: its Sp^4 multiplies xi_perp in the normal
    force balance (its Eq. (29)), the package's includes it (docs/model.md §15.7)."""
    return sp_2019 * params.xi_perp ** 0.25


@pytest.fixture(scope="module")
def peer_2019_runs(tmp_path_factory):
    """Tethered runs at the 2019 Sp = 9, mu_a = 5000 (below its jump) and 8000 (above)."""
    out = tmp_path_factory.mktemp("peer2019")
    sp = sp_from_2019(9.0, PEER_2019)
    runs = {}
    for mu_a in (5000.0, 8000.0):
        path = out / f"clamped_{mu_a:.0f}.nc"
        sperm.simulate(PEER_2019.replace(Sp=sp, mu_a=mu_a), 30.0, path, progress=False)
        runs[mu_a] = sperm.analyze(path, transient=15.0, tau0=0.05)
    return runs


def test_tethered_filament_reproduces_the_2019_peer_and_its_jump(peer_2019_runs):
    """The authors' earlier code (Chakrabarti & Saintillan, Phys. Rev. Fluids 4, 043102,
    Fig. 5, Sp = 9): below the jump retrograde waves of large amplitude, above it
    anterograde waves of a smaller amplitude at a higher frequency. The package's
    tethered filament at the same parameters gives the frequency to 3 % and the wave
    amplitude (half the widest range of the transverse displacement along the
    filament, sperm.analysis.beat.wave_amplitude) to 10 % (the reading error of the
    figure is about 0.1 Hz and 0.004 L; measured at Nf = 61: 9.37 / 9.78 Hz against
    9.30 / 9.85, amplitude 0.170 / 0.114 against 0.180 / 0.107; docs/model.md §15.7).
    """
    import csv

    with open(PEER_2019_CSV) as fh:
        rows = [r for r in csv.DictReader(line for line in fh if not line.startswith("#"))
                if float(r["Sp_2019"]) == 9.0]
    peer = {float(r["mu_a"]): (float(r["A"]), float(r["f_Hz"]), r["branch"]) for r in rows}
    for mu_a, a in peer_2019_runs.items():
        amplitude, f_hz, branch = peer[mu_a]
        assert a["oscillating"], a["reason"]
        assert a["wave_direction"] == {"retrograde": "tip-to-base",
                                       "anterograde": "base-to-tip"}[branch], (mu_a, a)
        assert abs(a["frequency_hz"] / f_hz - 1) < 0.03, (mu_a, a["frequency_hz"], f_hz)
        assert abs(a["wave_amplitude"] / amplitude - 1) < 0.10, (mu_a, a["wave_amplitude"],
                                                                 amplitude)
    below, above = peer_2019_runs[5000.0], peer_2019_runs[8000.0]
    # the jump: the amplitude falls although mu_a grew, and the frequency rises
    assert above["wave_amplitude"] < 0.8 * below["wave_amplitude"]
    assert above["frequency_hz"] > below["frequency_hz"]


@pytest.mark.xfail(strict=False, raises=AssertionError,
                   reason="measured 0.878 (mu_a = 5820, Nf = 41; 0.885 at "
                   "Nf = 61..241) and 0.886 (mu_a = 11928, Nf = 61); the article: more than "
                   "90 % in all cases")
def test_two_principal_components_hold_90_percent_of_the_large_beats(free_beat, mode_two_run):
    """The article: "the first two principal values capture more than 90% of the
    spatiotemporal information" for all its cases. Holds at mu_a = 1749 (0.995,
    test_low_activity_beat_and_energy_budget); not for the large beats here."""
    from conftest import MODE_TWO_TRANSIENT

    _, one = free_beat
    two = sperm.analyze(mode_two_run, transient=MODE_TWO_TRANSIENT)
    assert one["pca_variance"] > 0.9, one["pca_variance"]
    assert two["pca_variance"] > 0.9, two["pca_variance"]


#: the large beat with adaptive steps (docs §8.6, §8b)
BUDGET = Params(Sp=4.0, mu_a=5820.0, Nf=61, Nh=80, dt=1e-3, tol=1e-4, save_every=20,
                perturbation=0.1)
BUDGET_T_END = 14.0


def test_energy_budget_closes_over_whole_beats_of_the_large_beat():
    """Eq. (eq:budget) over whole beats of the Sp = 4, mu_a = 5820 run: residual < 1 %.

    W_a, W_d are the works the run accumulates step by step (docs/model.md §8b), so
    the saved samples' quadrature does not enter; the instantaneous identity of the
    scheme is exact in space (P_N), what remains is the O(ds^2) gap between P_N and
    the power on the fluid P_d (0.52 % at Nf = 61, 1.11 % at Nf = 41, measured) and
    the time-stepping error, which the motors' fast switching makes large at fixed
    steps (time part 1.17 % at dt = 1e-3, Nf = 61) and the adaptive steps of
    tol = 1e-4 make small (0.07 %). The residual W_a - W_d also holds the change of the
    bending energy across the window, so the beats are those after the growth (t > 6,
    tests/conftest.py): the automatic transient may take in the last growing beat
    (from t = 5.2 at the default lag intervals: residual 1.55 %, closure 0.55 %).
    Measured here: residual 0.58 %, closure 0.55 % (and at the defaults Nf = 101,
    Nh = 320, tol = 4e-4: 0.33 % closure).
    """
    a = sperm.analyze(sperm.simulate(BUDGET, BUDGET_T_END, progress=False), transient=6.0)
    assert a["n_beats"] >= 2, a
    assert abs(a["energy_residual"]) < 0.01, a["energy_residual"]
    assert abs(a["energy_closure"]) < 0.01, a["energy_closure"]


# -- 3. flows from the run file (flowviz) -----------------------------------------------------
#: a bent free swimmer with the finer head mesh, a few saved steps
NO_SLIP = Params(Sp=4.0, mu_a=5820.0, Nf=41, Nh=320, dt=1e-3, save_every=20, perturbation=0.2)
NO_SLIP_T_END = 0.06


@pytest.fixture(scope="module")
def no_slip_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("runs") / "no_slip.nc"
    sperm.simulate(NO_SLIP, NO_SLIP_T_END, output=path, progress=False)
    with xr.open_dataset(path) as ds:
        yield ds.load()


def _head_surface_points(ds) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame points on the spheroid: element centroids (the collocation points of
    sperm.hydro.head) and edge midpoints, both projected onto the true surface."""
    axes = tuple(float(a) for a in ds.attrs["head_semi_axes"])
    v, tri = ds.head_vertices.values, ds.head_triangles.values
    edges = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]),
                              axis=1), axis=0)
    return (project_onto_spheroid(v[tri].mean(axis=1), axes),
            project_onto_spheroid(v[edges].mean(axis=1), axes))


def test_flow_satisfies_no_slip_on_the_head(no_slip_run):
    """flowviz.velocity on the head surface = the head's rigid motion, Eq. (eq:noslip).

    Rigid motion v(0) + Omega e_z x (y - x(0)) from base_velocity,
    base_angular_velocity and the junction x(s = 0); errors relative to the largest
    rigid speed on the head. Measured (Nf = 41, Nh = 320, 4 instants, default R_h = 2
    head (0.1, 0.05)) with the curved head elements (docs/model.md §3.3): collocation
    points 0.11 % and edge midpoints 0.18 % away from the junction (> 0.02 L), 0.40 %
    at the points next to it (where the flagellum's line of Stokeslets starts); with
    the former flat elements the edge midpoints reached 1.01 % (the polyhedron's
    geometric error, second order), now within the issue's 1 %.
    """
    ds = no_slip_run
    colloc, mids = _head_surface_points(ds)
    body = np.concatenate([colloc, mids])
    is_colloc = np.arange(body.shape[0]) < colloc.shape[0]
    assert ds.sizes["time"] == 4
    for k in range(ds.sizes["time"]):
        lab = ds.head_center.values[k] + body @ rotation_z(float(ds.head_angle[k])).T
        junction = ds.x.values[k, 0]
        rigid = ds.base_velocity.values[k] + float(ds.base_angular_velocity[k]) * np.cross(
            [0.0, 0.0, 1.0], lab - junction)
        u = flowviz.velocity(ds, lab, time=float(ds.time[k])).values
        error = np.linalg.norm(u - rigid, axis=1) / np.linalg.norm(rigid, axis=1).max()
        away = np.linalg.norm(lab - junction, axis=1) > 0.02
        assert error[away & is_colloc].max() < 0.002, error[away & is_colloc].max()
        assert error[away].max() < 0.01, error[away].max()
        assert error.max() < 0.02, error.max()


@pytest.mark.parametrize(("fixture", "exponent", "tolerance"),
                         [("beating_free_run", -2.0, 0.1), ("beating_tethered_run", -1.0, 0.05)])
def test_beat_averaged_far_field_decay(request, fixture, exponent, tolerance):
    """Beat-averaged |u| from 50 to 1000 L: r^-2 for the force-free swimmer (a force
    dipole), r^-1 for the tethered flagellum (the tether's net force, a Stokeslet),
    along the axial and transverse rays (flowviz.decay_fit, paper "Flow fields").
    Measured: free -1.993 (axial), -2.000 (transverse); tethered in the table of §14.
    """
    fits = flowviz.decay_fit(request.getfixturevalue(fixture), n_periods=2)
    for direction in ("axial", "transverse"):
        assert abs(fits[direction]["exponent"] - exponent) < tolerance, (direction, fits)


# -- 4. the run file ----------------------------------------------------------------------------
def test_run_file_opens_with_xarray_and_follows_the_contract(beating_free_run):
    """sperm.simulate(output=...) writes a file that xarray opens and check_run accepts,
    with every saved step: t = 0, save_every dt, ..., t_end."""
    from conftest import BEATING_FREE, BEATING_T_END

    with xr.open_dataset(beating_free_run) as ds:
        check_run(ds, source=str(beating_free_run))
        p = Params.from_attrs(ds.attrs)
        step = BEATING_FREE["dt"] * BEATING_FREE["save_every"]
        expected = np.arange(round(BEATING_T_END / step) + 1) * step
        np.testing.assert_allclose(ds.time.values, expected, rtol=0, atol=1e-9)
        assert ds.phi.shape == (expected.size, BEATING_FREE["Nf"])
        assert p == Params(**BEATING_FREE)
