"""The published article's figures against the package's stored maps (issue 29).

Li et al., Phys. Rev. Fluids 8, 113102 (2023): Figs. 2, 6a-c, 7 and 10, digitised in
gallery/data/published_fig*.csv (gallery/data/digitise_article_maps.py, digitise_fig2.py),
against the sweeps stored as gallery/data/map_defaults.nc (the model as written) and
map_li2023.nc (``Params.preset("li2023")``), whose commands are in docs/validation.md (section 9).
Each test keeps the article's value as the bound; where the package falls short it is an
xfail with the measured value. The tests read stored summaries (and, for Fig. 2, solve
the linear problem at two sperm numbers); they run no simulation.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from sperm import Params
from sperm.analysis.stability import hopf_threshold

DATA = Path(__file__).resolve().parents[1] / "gallery" / "data"
#: Figs. 6b and 6c are in Hz and L/s at tau0 = 40 ms (the digitisation note)
TAU0_FIG6 = 0.04
#: Fig. 10's period T0 = 0.24 s is read at Table II's tau0 = 50 ms
TAU0_TABLE = 0.05
#: a map value reproduces the figure when within this fraction of it (plus twice the
#: digitised error): the reading of a colour map is good to a few per cent, the model's
#: discretisation at nf 61, nh 80 to about 1 % (docs/model.md §8.7)
REL = 0.15
#: the Fig. 7 reading of docs/notes/2026-12-24-calibration-li2023.md: figure = package x
#: (SP_REF / Sp)^4, C_f at one fixed viscosity while W_d scales with the run's Sp
SP_REF = 3.1


def figure(name: str) -> pd.DataFrame:
    return pd.read_csv(DATA / f"published_fig{name}.csv", comment="#")


@functools.cache
def stored_map(name: str) -> xr.Dataset:
    """The stored summary, read once into memory (its file closed)."""
    with xr.open_dataset(DATA / f"map_{name}.nc") as ds:
        return ds.load()


def measured(reason: str):
    return pytest.mark.xfail(strict=False, raises=AssertionError, reason=f"measured {reason}")


def along_mu_a(ds: xr.Dataset, fig: pd.DataFrame, column: str, variable: str, sp: float,
               scale: float = 1.0) -> list[tuple[float, float, float, float]]:
    """(mu_a, package, figure, err) at the map's mu_a where the figure beats."""
    out = []
    for mu in ds.mu_a.values:
        row = fig[(fig.Sp == sp) & (fig.mu_a == mu)]
        if row.empty or row[column].iloc[0] * scale <= 0:
            continue
        value = float(ds[variable].sel(Sp=sp, mu_a=mu))
        out.append((float(mu), value, float(row[column].iloc[0]) * scale,
                    float(row["err"].iloc[0]) * scale))
    return out


# -- Fig. 6a-c at Sp = 4 ---------------------------------------------------------------
FIG6 = {"A": ("6a", "A", "amplitude", 1.0), "f": ("6b", "f_Hz", "frequency", TAU0_FIG6),
        "v": ("6c", "v_h", "speed", TAU0_FIG6)}


@pytest.mark.parametrize("name", [
    pytest.param("defaults", marks=measured(
        "defaults: A at Sp = 4 peaks at 8000 (0.173) and is 0.163 at 10000, the figure's "
        "0.156 at 6000 and 0.090")),
    "li2023",
])
def test_fig6a_amplitude_peaks_near_6000_and_falls_40_percent_by_10000(name):
    ds = stored_map(name).sel(Sp=4.0)
    a = ds.amplitude.sel(mu_a=[4000.0, 6000.0, 8000.0, 10000.0]).values
    peak = [4000.0, 6000.0, 8000.0, 10000.0][int(np.nanargmax(a))]
    assert peak == 6000.0
    assert a[3] <= 0.7 * np.nanmax(a)  # the figure: 0.090 / 0.156 = 0.58


@pytest.mark.parametrize(("name", "quantity"), [
    pytest.param("defaults", "A", marks=measured(
        "defaults: 0.102 / 0.173 / 0.164 / 0.123 at 4000 / 8000 / 10000 / 12000 against "
        "0.140 / 0.125 / 0.090 / 0.096")),
    ("li2023", "A"),
    pytest.param("defaults", "f", marks=measured(
        "defaults: 25-40 % high at 2000-6000 (0.691, 0.421, 0.335 against 0.554, 0.322, "
        "0.239 per tau0)")),
    pytest.param("li2023", "f", marks=measured(
        "li2023: no jump up across the transition, 0.230 / 0.212 at 10000 / 12000 against "
        "0.293 / 0.278 per tau0")),
    pytest.param("defaults", "v", marks=measured(
        "defaults: 1.4-2.3x at 4000-12000 (0.0279 against 0.0124 L/tau0 at 8000)")),
    pytest.param("li2023", "v", marks=measured(
        "li2023: 0.0043 / 0.0166 / 0.0122 at 2000 / 8000 / 12000 against 0.0022 / 0.0124 / "
        "0.0091 L/tau0")),
])
def test_fig6_values_at_Sp4_within_REL_of_the_figure(name, quantity):
    fig_name, column, variable, scale = FIG6[quantity]
    rows = along_mu_a(stored_map(name), figure(fig_name), column, variable, 4.0, scale)
    rows = [r for r in rows if 2000.0 <= r[0] <= 12000.0]
    assert len(rows) >= 5
    bad = [(mu, round(p, 4), round(f, 4)) for mu, p, f, e in rows
           if not (abs(p - f) <= REL * f + 2 * e)]
    assert not bad, f"(mu_a, package, figure) outside {REL:.0%}: {bad}"


def speed_maxima(mu_a: np.ndarray, v: np.ndarray, prominence: float = 0.03) -> list[float]:
    """The mu_a of the local maxima of v(mu_a) that stand at least ``prominence`` (a fraction
    of max v) above the lowest point between them and the next maximum or the ends."""
    ok = np.isfinite(v)
    mu_a, v = mu_a[ok], v[ok]
    peaks = [i for i in range(1, len(v) - 1) if v[i] >= v[i - 1] and v[i] > v[i + 1]]
    tall = prominence * v.max()
    out = []
    for i in peaks:
        left = v[: i + 1].min() if not out else v[np.searchsorted(mu_a, out[-1]) : i + 1].min()
        right = v[i:].min()
        if v[i] - max(left, right) >= tall:
            out.append(float(mu_a[i]))
    return out


def test_the_digitised_fig6c_has_two_speed_maxima_at_Sp4():
    """The reading itself (gallery/data/published_fig6c.csv): two maxima along mu_a at Sp = 4,
    near 5600 and 8500, with a dip where the mode changes (about 7750)."""
    fig = figure("6c")
    line = fig[(fig.Sp == 4) & (fig.mu_a >= 4000) & (fig.mu_a <= 12000)]
    found = speed_maxima(line.mu_a.to_numpy(float), line.v_h.to_numpy(float))
    assert len(found) == 2
    assert 5000 <= found[0] <= 6250
    assert 8000 <= found[1] <= 9000


def test_speed_maxima_counts_humps_not_wiggles():
    """Two humps are two maxima, one hump with a wiggle below the prominence is one."""
    mu = np.arange(10.0)
    assert speed_maxima(mu, np.array([0, 1, 2, 3, 2, 1, 2, 3, 2, 1.0])) == [3.0, 7.0]
    assert speed_maxima(mu, np.array([0, 1, 2, 3, 4, 5, 4, 3, 2, 1.0])) == [5.0]
    assert len(speed_maxima(mu, np.array([0, 1, 2, 3, 2.99, 3.0, 2, 1, 0, 0.0]))) == 1


@pytest.mark.parametrize("name", [
    pytest.param("defaults", marks=measured(
        "defaults: one maximum, 0.0282 L/tau0 at mu_a = 7250-7500 (Sp = 4, mu_a 4000-12000 in "
        "steps of 250), the speed continuous across the mode change at 10750")),
    pytest.param("li2023", marks=measured(
        "li2023: one maximum, 0.0170 L/tau0 at 6750-7000, the speed falling smoothly across "
        "the mode change at 7500")),
])
def test_fig6c_two_speed_maxima_at_Sp4(name):
    """Fig. 6c: at Sp = 4 the speed has two maxima along mu_a (near 5600 and 8750, with a dip
    just below the transition). The lines gallery/data/line_Sp4_*.nc: Sp = 4, mu_a =
    4000..12000 in steps of 250 (their command attributes)."""
    with xr.open_dataset(DATA / f"line_Sp4_{name}.nc") as ds:
        line = ds.sel(Sp=4.0).load()
    found = speed_maxima(line.mu_a.values, line.speed.values)
    assert len(found) == 2, found


# -- Fig. 7 ----------------------------------------------------------------------------
def column_max(ds: xr.Dataset, sp: float) -> float:
    return float(ds.efficiency.sel(Sp=sp).max(skipna=True))


@pytest.mark.parametrize("name", [
    pytest.param("defaults", marks=measured("defaults: 0.0064 / 0.0055 = 1.2")),
    pytest.param("li2023", marks=measured("li2023: 0.0066 / 0.0068 = 0.97")),
])
def test_fig7_efficiency_falls_tenfold_from_Sp2_to_Sp4(name):
    """The figure's column maxima: 0.0112 (Sp 2) / 9.3e-4 (Sp 4) = 12."""
    ds = stored_map(name)
    assert column_max(ds, 2.0) / column_max(ds, 4.0) >= 8.0


@pytest.mark.parametrize("name", [
    pytest.param("defaults", marks=measured(
        "defaults: 0.0064 at Sp 1-2 (flat), largest 0.0064 at Sp 1, mu_a 6000")),
    pytest.param("li2023", marks=measured(
        "li2023: flat over Sp 1-4, largest 0.0068 at Sp 4, mu_a 8000")),
])
def test_fig7_largest_efficiency_of_order_10_percent_at_Sp1(name):
    """The figure: 0.15 at the Sp = 1 edge, the map's maximum."""
    ds = stored_map(name)
    best = ds.efficiency.where(np.isfinite(ds.efficiency)).max()
    sp_best = float(ds.Sp[ds.efficiency.fillna(-1).max("mu_a").argmax()])
    assert sp_best == 1.0
    assert float(best) >= 0.05


@pytest.mark.parametrize("name", [
    pytest.param("defaults", marks=measured(
        "defaults: 16 of 25 points outside, figure / reading 0.18-0.48 at Sp 2-5 (the "
        "package swims 1.5-2x faster), 3.8-10 at Sp 6-8")),
    pytest.param("li2023", marks=measured(
        "li2023: 19 of 24 points outside, figure / reading 0.09-0.47 at Sp 2-6")),
])
def test_fig7_is_the_package_efficiency_at_a_fixed_viscosity(name):
    """figure = package (SP_REF / Sp)^4 to a factor 2 wherever both beat (Sp 2-8)."""
    ds = stored_map(name)
    fig = figure("7")
    ratios = []
    for sp in (2.0, 3.0, 4.0, 5.0, 6.0, 8.0):
        for mu, p, f, _ in along_mu_a(ds, fig, "eta_swim", "efficiency", sp):
            if f > 1e-5 and math.isfinite(p) and p > 0:
                ratios.append((sp, mu, f / (p * (SP_REF / sp) ** 4)))
    assert len(ratios) >= 15
    off = [(sp, mu, round(r, 2)) for sp, mu, r in ratios if not (0.5 <= r <= 2.0)]
    assert len(off) <= len(ratios) // 5, f"figure / reading outside [0.5, 2]: {off}"


# -- Fig. 10 ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", [
    pytest.param("defaults", marks=measured("defaults: 3.77 tau0 = 0.188 s")),
    "li2023",
])
def test_fig10_period_at_Sp5_mu_a8000(name):
    """T0 = 0.24 s at Table II's tau0 = 50 ms, i.e. 4.8 tau0 (Fig. 6b's 5.19 Hz: 4.82)."""
    period = float(stored_map(name).period.sel(Sp=5.0, mu_a=8000.0))
    assert abs(period * TAU0_TABLE - 0.24) <= 0.1 * 0.24


# -- Fig. 2 ----------------------------------------------------------------------------
@pytest.mark.parametrize(("name", "sp"), [
    ("defaults", 2.0), ("defaults", 4.0),
    pytest.param("li2023", 2.0, marks=measured(
        "li2023: 588 against 1002 (the linear problem sees mu_a zeta only)")),
    pytest.param("li2023", 4.0, marks=measured("li2023: 810 against 1241")),
])
def test_fig2_onset(name, sp):
    """The Hopf threshold within 10 % of the digitised Fig. 2(b) (1002 at Sp 2, 1241 at 4)."""
    fig = figure("2")
    hopf = fig[(fig.panel == "b") & (fig.curve == "hopf")].sort_values("x")
    published = float(np.interp(sp, hopf.x, hopf.y))
    params = Params(Sp=sp, mu_a=0.0) if name == "defaults" else \
        Params.preset(name, Sp=sp, mu_a=0.0)
    mua, _ = hopf_threshold(params, n_cheb=24)
    assert abs(mua / published - 1.0) <= 0.10
