"""sperm fit: (Sp, mu_a) from a measured beat (sperm.analysis.fit, sperm.refine, docs/fit.md)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sperm.analysis.fit import (
    OBSERVABLES,
    Beat,
    BeatMap,
    fit_map,
    load_map,
    reduce_map,
    standard_errors,
)
from sperm.cli import main
from sperm.params import ParameterError

TAU0 = 0.04
#: a point between the map's nodes (Sp 4-6, mu_a 4000-6000)
TRUTH = (5.0, 5000.0)
#: observables linear in (Sp, ln mu_a): rows of (constant, d/dSp, d/dln mu_a), model units
LINEAR = np.array([[1.2, -0.05, -0.09], [-0.8, 0.004, 0.11], [0.05, -0.003, 0.0]])


def linear_map() -> BeatMap:
    Sp, mu_a = np.linspace(2, 12, 6), np.geomspace(2000, 14000, 7)
    S, M = np.meshgrid(Sp, np.log(mu_a), indexing="ij")
    values = {n: c[0] + c[1] * S + c[2] * M for n, c in zip(OBSERVABLES, LINEAR, strict=True)}
    return BeatMap(Sp, mu_a, values, {}, "linear")


def beat_at(values, **errors) -> Beat:
    """The Beat of model-unit values (1/tau0, L, L/tau0) measured with tau0 = TAU0."""
    f, a, v = values
    return Beat(frequency=f / TAU0, amplitude=a, speed=v / TAU0, tau0=TAU0, **errors)


def cli(*argv, capsys):
    rc = main(["fit", *argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_linear_map_recovered_exactly_with_the_analytic_standard_errors():
    """On observables linear in (Sp, ln mu_a) the interpolation is exact and the map's
    error zero: the fit is the truth and its errors are (J^T W J)^-1 of the known J."""
    bm = linear_map()
    assert np.allclose(bm.error(OBSERVABLES), 0.0, atol=1e-12)
    sp, mu = 6.3, 5300.0
    truth = LINEAR @ [1.0, sp, math.log(mu)]
    beat = beat_at(truth)
    r = fit_map(beat, bm)
    assert r.reachable
    assert r.verdict == "fit"
    assert r.Sp == pytest.approx(sp, rel=1e-5)
    assert r.mu_a == pytest.approx(mu, rel=1e-5)
    sigma = beat.to_model(beat.sigma)
    J = LINEAR[:, 1:]
    cov = np.linalg.inv((J / sigma[:, None]).T @ (J / sigma[:, None]))
    assert r.Sp_err == pytest.approx(math.sqrt(cov[0, 0]), rel=1e-3)
    assert r.mu_a_err == pytest.approx(mu * math.sqrt(cov[1, 1]), rel=1e-3)
    assert np.allclose(r.predicted, beat.measured, rtol=1e-6)


def test_standard_errors_match_the_scatter_of_noisy_fits(rng):
    """Measured values drawn with their sigma: the fits scatter by the reported errors and
    about 95 % of them lie within 2 of them of the truth (two observables, no dof)."""
    bm = linear_map()
    sp, mu = 7.0, 6000.0
    truth = LINEAR @ [1.0, sp, math.log(mu)]
    errs = {"frequency_err": 0.4, "amplitude_err": 0.01}
    fits = []
    for _ in range(200):
        f = truth[0] / TAU0 + rng.normal(0, errs["frequency_err"])
        a = truth[1] + rng.normal(0, errs["amplitude_err"])
        fits.append(fit_map(Beat(frequency=f, amplitude=a, tau0=TAU0, **errs), bm, grid=41))
    sps = np.array([r.Sp for r in fits])
    lnmu = np.log([r.mu_a for r in fits])
    assert np.std(sps) == pytest.approx(fits[0].Sp_err, rel=0.15)
    assert np.std(lnmu) == pytest.approx(fits[0].mu_a_err / fits[0].mu_a, rel=0.15)
    inside = np.abs(sps - sp) <= 2 * np.array([r.Sp_err for r in fits])
    assert 0.9 <= inside.mean() <= 0.99


def test_map_error_is_the_largest_error_of_linear_interpolation():
    """For Sp^2 on spacing h the leave-one-out error is h^2, the largest error inside a
    cell h^2 / 4 (at its middle), which is what BeatMap.error reports."""
    Sp = np.arange(2.0, 13.0, 2.0)
    mu_a = np.array([2000.0, 4000.0])
    values = {n: np.repeat(Sp[:, None] ** 2, 2, axis=1) for n in OBSERVABLES}
    bm = BeatMap(Sp, mu_a, values)
    mid = bm(["frequency"], Sp[:-1] + 1.0, 3000.0)[:, 0]
    assert np.max(mid - (Sp[:-1] + 1.0) ** 2) == pytest.approx(1.0)
    assert bm.error(["frequency"])[0] == pytest.approx(1.0)


def test_interpolation_reads_the_beating_cells_only():
    """A node next to a non-beating one, and the edge between two beating nodes, are
    interpolated; the inside of a cell with a non-beating corner is NaN."""
    values = {n: np.array([[1.0, 2.0, np.nan], [3.0, 4.0, 5.0]]) for n in OBSERVABLES}
    bm = BeatMap(np.array([2.0, 4.0]), np.array([1000.0, 2000.0, 4000.0]), values)
    got = bm(["frequency"], np.array([2.0, 4.0, 3.0, 3.0, 5.0]),
             np.array([2000.0, math.sqrt(8e6), 1000.0, 3000.0, 2000.0]))[:, 0]
    assert got[:3] == pytest.approx([2.0, 4.5, 2.0])
    assert np.isnan(got[3])
    assert np.isnan(got[4])


@pytest.fixture(scope="module")
def truth_run(tmp_path_factory):
    """The package's beat at TRUTH (between the map's nodes), run as the map's runs were."""
    from sperm.analysis import analyze
    from sperm.refine import map_params
    from sperm.sweeps import run_point

    fixed, t_end = map_params(load_map())
    path = tmp_path_factory.mktemp("fit") / "truth.nc"
    res = run_point({**fixed, "Sp": TRUTH[0], "mu_a": TRUTH[1]}, str(path), t_end)
    assert res["status"] == "ok", res
    assert res["oscillating"], res
    m = analyze(str(path))
    return path, np.array([m[n] for n in OBSERVABLES])


def test_fit_recovers_the_package_own_beat_between_nodes(truth_run):
    """Frequency, amplitude and speed of a run at a known (Sp, mu_a) that is no node of
    the packaged map: the first guess holds the truth within 3 standard errors, from
    all three observables and from each pair."""
    _, values = truth_run
    bm = load_map()
    for drop in (None, *OBSERVABLES):
        kw = {n: v for n, v in zip(OBSERVABLES, values, strict=True) if n != drop}
        scale = {"frequency": 1 / TAU0, "amplitude": 1.0, "speed": 1 / TAU0}
        r = fit_map(Beat(tau0=TAU0, **{n: v * scale[n] for n, v in kw.items()}), bm)
        assert r.reachable, (drop, r.table())
        if drop == "amplitude" or drop is None:  # frequency and speed fix mu_a poorly alone
            assert abs(r.Sp - TRUTH[0]) <= 3 * r.Sp_err, (drop, r.table())
            assert abs(r.mu_a - TRUTH[1]) <= 3 * r.mu_a_err, (drop, r.table())
        else:
            nearest = min([(r.Sp, r.mu_a)] + [a[:2] for a in r.alternatives],
                          key=lambda p: abs(p[0] - TRUTH[0]) + abs(math.log(p[1] / TRUTH[1])))
            assert abs(nearest[0] - TRUTH[0]) <= 3 * r.Sp_err, (drop, r.table())
    r = fit_map(beat_at(values), bm)
    assert r.Sp_err < 1.0
    assert r.mu_a_err < 1000.0


def test_unreachable_beat_gets_the_verdict_and_the_nearest_beat(capsys):
    """A frequency above every beating cell's: exit 1, 'not reachable', the nearest beat
    of the map with its misfit; not a fit."""
    bm = load_map()
    fmax = np.nanmax(bm.values["frequency"]) / TAU0
    r = fit_map(Beat(frequency=2 * fmax, amplitude=0.1, tau0=TAU0), bm)
    assert not r.reachable
    assert r.chi2 > r.threshold
    assert r.verdict == "not reachable"
    assert r.predicted[0] <= fmax * 1.0001
    rc, out, _ = cli("--frequency", f"{2 * fmax}", "--amplitude", "0.1", "--json", capsys=capsys)
    doc = json.loads(out)
    assert rc == 1
    assert doc["verdict"] == "not reachable"
    assert doc["chi2"] > doc["threshold"]
    rc, out, _ = cli("--frequency", f"{2 * fmax}", "--amplitude", "0.1", capsys=capsys)
    assert rc == 1
    assert "not reachable" in out
    assert "nearest beat" in out


def test_cli_table_and_json(truth_run, capsys):
    _, (f, a, v) = truth_run
    args = ("--frequency", f"{f / TAU0}", "--amplitude-um", f"{a * 50}", "--speed-um",
            f"{v / TAU0 * 50}", "--length-um", "50", "--tau0", f"{TAU0}")
    rc, out, _ = cli(*args, "--json", capsys=capsys)
    doc = json.loads(out)
    assert rc == 0
    assert doc["verdict"] == "fit"
    assert doc["map"].endswith("sweep_rest.nc")
    assert doc["observables"]["amplitude"]["measured"] == pytest.approx(a)
    assert set(doc) >= {"Sp", "Sp_err", "mu_a", "mu_a_err", "chi2", "dof", "tau0"}
    rc, out, _ = cli(*args, capsys=capsys)
    assert rc == 0
    assert "Sp   =" in out
    assert "residual" in out
    assert "tau0 = 0.04 s" in out


@pytest.mark.parametrize(("argv", "names"), [
    (("--frequency", "-3", "--amplitude", "0.1"), "--frequency"),
    (("--frequency", "8", "--speed", "0.3", "--speed-err", "0"), "--speed-err"),
    (("--frequency", "8",), "at least two"),
    (("--frequency", "8", "--amplitude", "0.1", "--map", "/no/such/summary.nc"),
     "/no/such/summary.nc"),
    (("--frequency", "8", "--amplitude-um", "6"), "--length-um"),
    (("--frequency", "8", "--amplitude", "0.1", "--tau0", "0"), "--tau0"),
])
def test_bad_input_names_the_parameter(argv, names, capsys):
    rc, _, err = cli(*argv, capsys=capsys)
    assert rc == 2
    assert names in err


def test_beat_checks_its_values():
    with pytest.raises(ParameterError, match="frequency"):
        Beat(frequency=-1.0, amplitude=0.1)
    with pytest.raises(ParameterError, match="speed = 0 has no default"):
        Beat(frequency=8.0, speed=0.0)
    assert np.all(np.isinf(standard_errors(np.ones((2, 2)), np.ones(2))[0]))  # degenerate


def test_packaged_map_is_the_gallery_rest_map_reduced(tmp_path):
    """The map an installed package finds (sperm/data, package data) is the gallery's
    rest sweep as reduce_map writes it."""
    bm = load_map()
    assert bm.source == "sperm/data/sweep_rest.nc"
    assert bm.attrs["Nf"] == 61
    assert bm.attrs["Nh"] == 80
    assert "t_end" in bm.attrs
    gallery = Path(__file__).parents[1] / "gallery" / "data" / "sweep_rest.nc"
    if not gallery.exists():
        pytest.skip("gallery/data/sweep_rest.nc is not in this checkout")
    reduce_map(gallery, tmp_path / "m.nc")
    again = load_map(tmp_path / "m.nc")
    for n in OBSERVABLES:
        assert np.array_equal(again.values[n], bm.values[n], equal_nan=True)


@pytest.mark.slow
def test_refine_recovers_the_truth_with_runs(truth_run, tmp_path):
    """Least squares on runs from the map's first guess: the truth within 3 of the refined
    standard errors, which are those of the measured sigma alone."""
    from sperm.refine import refine

    _, values = truth_run
    bm = load_map()
    beat = beat_at(values)
    first = fit_map(beat, bm)
    r = refine(beat, first, bm, out=tmp_path, workers=1)
    assert r.stage == "refine"
    assert r.reachable
    assert r.runs
    assert abs(r.Sp - TRUTH[0]) <= 3 * r.Sp_err, r.table()
    assert abs(r.mu_a - TRUTH[1]) <= 3 * r.mu_a_err, r.table()
    assert abs(r.Sp - TRUTH[0]) < abs(first.Sp - TRUTH[0]) + 0.05
