"""The package's files follow CF 1.10 (docs/dataset.md "Units"): the IOOS compliance
checker's cf:1.10 suite, run offline through its Python API, finds no error in a run
file, a sweep summary, a hysteresis loop or a flow field, and the scales of the numbers
(``nondimensional_units``) are consistent with the quantities' relations."""

from __future__ import annotations

import re
from collections import Counter

import pytest
import xarray as xr
from compliance_checker.suite import CheckSuite  # the test extra compliance-checker

import sperm
from flowviz.runfile.contract import SCALE_ATTR, SCALES, VARIABLES
from sperm.analysis.metrics import METRIC_ATTRS

FIXED = {"Nf": 21, "Nh": 80, "dt": 2e-3, "save_every": 5, "perturbation": 0.05}
T_END = 0.1

#: errors of the checker that are not CF's: it takes a dimension named ``time`` for a
#: time axis and wants its coordinate to have standard_name = "time" (check
#: check_spatiotemporal_dims_have_coordinate_vars, ioos/compliance-checker#1245). CF's
#: time coordinate needs units of time since a reference date (CF 4.4), which a time
#: in units of tau0 has not; the contract names the dimension ``time``, and giving the
#: coordinate a time unit would state tau0 = 1 s. So ``time`` is a dimensionless
#: coordinate (units "1", nondimensional_units "tau0") and this one error stays.
NOT_CF = {("§5.1 Independent Latitude, Longitude, Vertical, and Time Axes",
           "Coordinate variable 'time' should have standard_name='time', found: 'None'")}


def cf_report(path) -> dict[str, list[tuple[str, str]]]:
    """The checker's cf:1.10 failures of ``path`` by level: {"errors": [(section,
    message), ...], "warnings": [...], "suggestions": [...], "exceptions": [...]}."""
    suite = CheckSuite()
    suite.load_all_available_checkers()
    ds = suite.load_dataset(str(path))
    try:
        groups, raised = suite.run_all(ds, ["cf:1.10"], skip_checks=[])["cf:1.10"]
    finally:
        ds.close()
    out = {"errors": [], "warnings": [], "suggestions": [],
           "exceptions": [f"{name}: {err[0]}" for name, err in raised.items()]}
    levels = {3: "errors", 2: "warnings", 1: "suggestions"}
    for g in groups:
        if g.value[0] != g.value[1]:
            failed = [c for c in g.children if c.value[0] != c.value[1]] if g.children else [g]
            out[levels[g.weight]] += [(g.name, m) for c in failed for m in c.msgs]
    return out


def assert_cf(path) -> None:
    """No checker error other than NOT_CF, no warning, no suggestion, no check that failed
    to run (a string-valued coordinate variable made one raise)."""
    report = cf_report(path)
    assert report["exceptions"] == []
    assert sorted(set(report["errors"]) - NOT_CF) == []
    assert report["warnings"] == []
    assert report["suggestions"] == []


@pytest.fixture(autouse=True)
def _offline(monkeypatch):
    """The checker must not reach the network (it would fetch a standard-name table)."""
    import requests

    def refuse(*args, **kwargs):
        raise AssertionError(f"the CF checker tried the network: {args}")

    monkeypatch.setattr(requests, "get", refuse)


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("cf") / "run.nc"
    sperm.simulate(sperm.Params(Sp=4.0, mu_a=5820.0, **FIXED), T_END, output=path,
                   progress=False)
    return path


def test_checker_runs_offline_with_its_own_standard_name_table(run_file):
    # the checker downloads a standard-name table only when a file's
    # standard_name_vocabulary names a version other than the one it ships; the
    # package's files have none (and no standard_name), so it reads the packaged table
    with xr.open_dataset(run_file) as ds:
        assert "standard_name_vocabulary" not in ds.attrs
        assert all("standard_name" not in v.attrs for v in ds.variables.values())


def test_run_file_follows_cf(run_file):
    assert_cf(run_file)
    with xr.open_dataset(run_file) as ds:
        assert list(ds.xyz.values) == ["x", "y", "z"]  # the character array reads as strings
        assert ds.time.attrs == {"long_name": "time", "units": "1", SCALE_ATTR: "tau0"}
        assert ds.tension.attrs[SCALE_ATTR] == "B L-2"
        assert ds.base_angular_velocity.attrs["units"] == "rad"


def test_sweep_summary_follows_cf(tmp_path):
    summary = sperm.sweep([4.0], [5820.0], t_end=T_END, out=tmp_path, params=FIXED,
                          workers=1, progress=False)
    assert list(summary.status.values.ravel()) == ["ok"]
    assert_cf(tmp_path / "summary.nc")


def test_loop_table_follows_cf(tmp_path):
    # the table of sperm.hysteresis from made-up points (a loop runs beats at every
    # point, too dear here): its variables and the string coordinate ``branch``
    from sperm.hysteresis import LOOP_METRICS, _loop_dataset
    from sperm.sweeps import write_atomic

    mu = [5000.0, 6000.0]
    results = {(4.0, b, m): {**dict.fromkeys(LOOP_METRICS, 0.5), "t_start": 0.0,
                             "t_reached": 10.0, "status": "ok", "error": "", "action": "ran",
                             "file": f"{b}_{m:g}.nc"}
               for b in ("up", "down") for m in mu}
    attrs = {"title": "loop", "history": sperm.io.history_line("written"),
             "Conventions": "CF-1.10", "tau0": 0.04}
    write_atomic(_loop_dataset([4.0], mu, results, attrs), tmp_path / "loop.nc")
    assert_cf(tmp_path / "loop.nc")
    with xr.open_dataset(tmp_path / "loop.nc") as ds:
        assert list(ds.branch.values) == ["up", "down"]


def test_field_file_follows_cf(run_file, tmp_path):
    from flowviz.cli import main

    out = tmp_path / "field.nc"
    assert main(["field", str(run_file), "-o", str(out), "--resolution", "6", "--stride", "5",
                 "--no-progress"]) == 0
    assert_cf(out)
    with xr.open_dataset(out) as ds:
        assert list(ds.component.values) == ["x", "y", "z"]
        assert ds.velocity.attrs[SCALE_ATTR] == "L tau0-1"


def _dimension(attrs) -> Counter:
    """The exponents of L, tau0, B of a quantity's scale (empty for a pure number)."""
    out = Counter()
    for factor in attrs.get(SCALE_ATTR, "").split():
        name, power = re.fullmatch(rf"({'|'.join(SCALES)})\^?(-?\d+)?", factor).groups()
        out[name] += int(power or 1)
    return out


def _product(*terms) -> Counter:
    total = Counter()
    for sign, attrs in terms:
        for name, power in _dimension(attrs).items():
            total[name] += sign * power
    return Counter({k: v for k, v in total.items() if v})


def test_scales_are_consistent_with_the_quantities_relations():
    v = {name: var.attrs for name, var in VARIABLES.items()}
    t, s, b = {SCALE_ATTR: "tau0"}, {SCALE_ATTR: "L"}, {SCALE_ATTR: "B"}
    relations = {  # each product is a pure number
        "f = dF/ds": [(1, v["f_flagellum"]), (-1, v["tension"]), (1, s)],
        "traction = force / area": [(1, v["f_head"]), (1, v["head_area"]), (-1, v["tension"])],
        "velocity = dx/dt": [(1, v["base_velocity"]), (-1, v["x"]), (1, t)],
        "E = B/2 int phi_s^2 ds": [(1, v["bending_energy"]), (-1, b), (1, s)],
        "P = dE/dt": [(1, v["active_power"]), (-1, v["bending_energy"]), (1, t)],
        "P_d = int f . u ds": [(1, v["dissipation"]), (-1, v["f_flagellum"]), (-1, s),
                               (-1, v["base_velocity"])],
        "W = int P dt": [(1, v["active_work"]), (-1, v["active_power"]), (-1, t)],
        "area = L^2": [(1, v["head_area"]), (-2, s)],
        "omega = dphi/dt": [(1, v["base_angular_velocity"]), (1, t)],
        "frequency = 1/T": [(1, METRIC_ATTRS["frequency"]), (1, METRIC_ATTRS["period"])],
        "speed = A / T": [(1, METRIC_ATTRS["speed"]), (-1, METRIC_ATTRS["amplitude"]),
                          (1, METRIC_ATTRS["period"])],
        "efficiency = C_f v^2 T / W_d": [
            (1, METRIC_ATTRS["head_drag"]), (2, METRIC_ATTRS["speed"]),
            (1, METRIC_ATTRS["period"]), (-1, METRIC_ATTRS["dissipated_work"]),
            (-1, METRIC_ATTRS["efficiency"])],
    }
    wrong = {k: dict(p) for k, terms in relations.items() if (p := _product(*terms))}
    assert wrong == {}
    # the frequency in Hz is 1/T over tau0 in seconds: a physical unit, no scale
    assert METRIC_ATTRS["frequency_hz"]["units"] == "Hz"
    assert SCALE_ATTR not in METRIC_ATTRS["frequency_hz"]
