"""sperm.Params: validation names every parameter and its range, TOML and attribute
round trips, and the dimensionless groups from the paper's Table I values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sperm import HEAD_MESH_SIZES, ParameterError, Params

BASE = {"Sp": 4.0, "mu_a": 5820.0}

# (field, a value outside its range, the range as the message prints it)
OUT_OF_RANGE = [
    ("Sp", 0.0, "(0, inf)"),
    ("Sp", -1.0, "(0, inf)"),
    ("mu_a", -1e-9, "[0, inf)"),
    ("mu", -1.0, "[0, inf)"),
    ("zeta", 0.0, "(0, inf)"),
    ("eta", 0.0, "(0, 1)"),
    ("eta", 1.0, "(0, 1)"),
    ("fbar", -0.5, "[0, inf)"),
    ("D", -1e-6, "[0, inf)"),
    ("epsilon", 0.0, "(0, 0.1]"),
    ("epsilon", 0.11, "(0, 0.1]"),
    ("dt", 0.0, "(0, 0.1]"),
    ("dt", 0.2, "(0, 0.1]"),
    ("tol", -1e-4, "[0, 0.1]"),
    ("tol", 0.2, "[0, 0.1]"),
    ("perturbation", -1e-3, "[0, inf)"),
    ("Nf", 10, "[11, inf)"),
    ("save_every", 0, "[1, inf)"),
    ("seed", -1, "[0, inf)"),
]


@pytest.mark.parametrize(("name", "value", "interval"), OUT_OF_RANGE)
def test_out_of_range_names_parameter_and_range(name, value, interval):
    with pytest.raises(ParameterError) as err:
        Params(**{**BASE, name: value})
    message = str(err.value)
    assert message.startswith(f"{name} = ")
    assert interval in message


@pytest.mark.parametrize(("name", "value", "interval"), OUT_OF_RANGE)
def test_range_ends_inside_are_accepted(name, value, interval):
    """The closed ends of each range are valid values."""
    lo, hi = interval[1:-1].split(", ")
    for end, closed in ((lo, interval[0] == "["), (hi, interval[-1] == "]")):
        if closed:
            p = Params(**{**BASE, name: type(value)(float(end))})
            assert getattr(p, name) == float(end)


@pytest.mark.parametrize(
    ("changes", "pattern"),
    [
        ({"Sp": math.nan}, "Sp must be finite"),
        ({"mu": math.inf}, "mu must be finite"),
        ({"zeta": "0.4"}, "zeta must be a number"),
        ({"eta": True}, "eta must be a number"),
        ({"Nf": 21.5}, "Nf must be an integer"),
        ({"Nf": True}, "Nf must be an integer"),
        ({"Nh": 100}, "Nh = 100 is not an offered head mesh size"),
        ({"head_semi_axes": (0.05, 0.06, 0.06)}, "prolate"),
        ({"head_semi_axes": (0.06, 0.04, 0.03)}, "prolate"),
        ({"head_semi_axes": (0.06, 0.04)}, "three positive"),
        ({"head_semi_axes": (0.06, -0.04, -0.04)}, "three positive"),
        ({"head_semi_axes": 0.05}, "head_semi_axes = 0.05 must be three"),
        ({"base": "hinged"}, "base = 'hinged' is not one of"),
        ({"hydrodynamics": "full"}, "hydrodynamics = 'full' is not one of"),
        ({"scheme": ""}, "scheme"),
    ],
)
def test_bad_values_name_the_parameter(changes, pattern):
    with pytest.raises(ParameterError, match=pattern):
        Params(**{**BASE, **changes})


def test_every_offered_head_mesh_is_valid_and_types_are_normalised():
    for n in HEAD_MESH_SIZES:
        assert Params(**BASE, Nh=n).Nh == n
    p = Params(Sp=np.float32(4), mu_a=1, Nf=np.int64(21), save_every=10.0, seed=np.int32(3))
    assert (type(p.Sp), type(p.mu_a), type(p.Nf), type(p.save_every), type(p.seed)) == (
        float, float, int, int, int)
    assert p.head_semi_axes == (0.1, 0.05, 0.05)  # R_h = 2, l_h = 0.2 L (docs/model.md §15)
    assert p.D == 3.33e-3


def test_derived_groups_follow_the_paper():
    p = Params(**BASE, epsilon=0.005, eta=0.14, fbar=2.0)
    c = 2 * math.log(0.005) + 1  # ln(eps^2 e)
    assert p.c == pytest.approx(c, rel=1e-15)
    assert p.c == pytest.approx(-9.596634733096073, rel=1e-14)
    assert p.xi_perp == pytest.approx(1 / (2 - c), rel=1e-15)
    assert p.xi_par == pytest.approx(-1 / (2 * c), rel=1e-15)
    assert p.n0 == pytest.approx(0.14 / (0.14 + 0.86 * math.e**2), rel=1e-15)
    assert p.ds == 0.01


def test_toml_round_trip(tmp_path):
    p = Params(Sp=6.5, mu_a=1.2e4, mu=80.0, D=1e-6, head_semi_axes=(0.07, 0.04, 0.04),
               Nf=51, Nh=1280, dt=5e-4, base="clamped", hydrodynamics="local", seed=9)
    path = tmp_path / "run.toml"
    text = p.to_toml(path)
    assert path.read_text() == text
    assert Params.from_toml(path) == p
    assert Params.from_toml(str(path)) == p
    assert Params.from_toml(text) == p  # TOML text longer than a file name may be
    assert Params.from_toml("Sp = 3\nmu_a = 10") == Params(Sp=3.0, mu_a=10.0)
    with pytest.raises(FileNotFoundError):
        Params.from_toml(tmp_path / "missing.toml")


def test_unknown_and_missing_keys_are_rejected(tmp_path):
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) \['Spp'\]"):
        Params.from_dict({"Spp": 4.0, "mu_a": 1.0})
    with pytest.raises(ParameterError, match=r"missing required parameter\(s\) \['mu_a'\]"):
        Params.from_dict({"Sp": 4.0})
    path = tmp_path / "bad.toml"
    path.write_text("[params]\nSp = 4.0\nmu_a = 1.0\nviscosity = 1e-3\n")
    with pytest.raises(ParameterError, match="viscosity"):
        Params.from_toml(path)


def test_attrs_round_trip_through_netcdf(tmp_path):
    import xarray as xr

    p = Params(Sp=3.25, mu_a=7777.0, head_semi_axes=(0.06, 0.03, 0.03), Nf=31, Nh=80,
               save_every=7, base="clamped", seed=4, perturbation=0.0)
    attrs = p.to_attrs()
    assert attrs["xi_perp"] == p.xi_perp
    assert attrs["n0"] == p.n0
    path = tmp_path / "a.nc"
    xr.Dataset(attrs=attrs).to_netcdf(path)
    with xr.open_dataset(path) as ds:
        assert Params.from_attrs(ds.attrs) == p


def test_files_of_older_versions_read_as_they_were_computed():
    """A file without lag_interval (before the multirate lag) read as u^d after every
    step; one without lag_tol (before the adaptive lag intervals) as fixed intervals;
    one without disturbance_rule with the head's rule radon7 in u^d."""
    attrs = Params(**BASE).to_attrs()
    del attrs["lag_tol"]
    p = Params.from_attrs(attrs)
    assert (p.lag_interval, p.lag_tol) == (Params(**BASE).lag_interval, 0.0)
    del attrs["lag_interval"]
    assert Params.from_attrs(attrs).lag_interval == 0.0
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ParameterError, match="lag_tol"):
            Params(**BASE, lag_tol=bad)
    # before disturbance_rule, u^d took the head's own rule
    assert Params(**BASE).disturbance_rule == "strang3"
    assert Params.from_attrs(Params(**BASE).to_attrs()).disturbance_rule == "strang3"
    del attrs["disturbance_rule"]
    assert Params.from_attrs(attrs).disturbance_rule == "radon7"
    for bad in ("gauss", "", 3):
        with pytest.raises(ParameterError, match="disturbance_rule"):
            Params(**BASE, disturbance_rule=bad)


def test_replace_validates():
    p = Params(**BASE)
    assert p.replace(Sp=5.0).Sp == 5.0
    with pytest.raises(ParameterError, match="Sp"):
        p.replace(Sp=-5.0)


TABLE_I = {  # paper Table I (SI units): L = 40 um, a = 200 nm, B = 1.28e-21 N m^2, ...
    "L": 40e-6, "a": 200e-9, "B": 1.28e-21, "K": 2e3, "f0": 2e-12, "fc": 1e-12,
    "v0": 5e-6, "tau0": 0.1, "rho": 1e9,
}


def test_from_dimensional_against_hand_computed_groups():
    # drag_perp = Sp^4 B tau0 / L^4 = 256 * 1.28e-21 * 0.1 / 2.56e-18 = 1.28e-2 Pa s -> Sp = 4
    p = Params.from_dimensional(**TABLE_I, drag_perp=1.28e-2,
                                head_semi_axes=(2.5e-6, 1.5e-6, 1.5e-6), Nf=51)
    assert p.Sp == pytest.approx(4.0, rel=1e-14)
    # mu = K a^2 L^2 / B = 2e3 * 4e-14 * 1.6e-9 / 1.28e-21 = 100
    assert p.mu == pytest.approx(100.0, rel=1e-14)
    # mu_a = a rho f0 L^2 / B = 2e-7 * 1e9 * 2e-12 * 1.6e-9 / 1.28e-21 = 500
    assert p.mu_a == pytest.approx(500.0, rel=1e-14)
    # zeta = a / (v0 tau0) = 2e-7 / 5e-7 = 0.4;  fbar = f0 / fc = 2;  epsilon = a / L
    assert p.zeta == pytest.approx(0.4, rel=1e-14)
    assert p.fbar == pytest.approx(2.0, rel=1e-14)
    assert p.epsilon == pytest.approx(0.005, rel=1e-14)
    assert p.head_semi_axes == pytest.approx((0.0625, 0.0375, 0.0375), rel=1e-14)
    assert p.Nf == 51


def test_from_dimensional_with_water_viscosity():
    # nu = 1e-3 Pa s: 8 pi nu xi_perp = 8 pi 1e-3 / 11.596634733 = 2.16724e-3 Pa s, and
    # Sp = 40e-6 (2.16724e-3 / (1.28e-21 * 0.1))^(1/4) = 2.56587 (Sp = 4 at 1.28e-2 Pa s)
    p = Params.from_dimensional(**TABLE_I, viscosity=1e-3)
    drag = 8 * math.pi * 1e-3 / 11.596634733096073
    assert drag == pytest.approx(2.16724e-3, rel=1e-5)
    assert p.Sp == pytest.approx(4.0 * (drag / 1.28e-2) ** 0.25, rel=1e-12)
    assert p.Sp == pytest.approx(2.56587, rel=1e-5)


@pytest.mark.parametrize(
    ("changes", "pattern"),
    [
        ({"B": 0.0}, "B = 0.0 must be a positive"),
        ({"L": -1.0}, "L = -1.0 must be a positive"),
        ({"viscosity": 1e-3, "drag_perp": 1e-2}, "exactly one"),
        ({}, "exactly one"),
    ],
)
def test_from_dimensional_rejects_bad_input(changes, pattern):
    kwargs = {**TABLE_I, **changes}
    with pytest.raises(ParameterError, match=pattern):
        Params.from_dimensional(**kwargs)
