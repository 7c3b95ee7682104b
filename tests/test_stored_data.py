"""The data files kept in the repository (gallery/data) record the command that remakes
them, and that command, rerun, reproduces what they hold (issue 28.3)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from test_cli_run import explicit_flags, parse_command

DATA = Path(__file__).resolve().parents[1] / "gallery" / "data"
#: the (Sp, mu_a) rerun: Sp_2019 = 9, mu_a = 8000, a regular retrograde beat
POINT = (4.8313, 8000.0)
#: metrics compared; a rerun on the same code agrees to round-off; the same command with
#: --scheme sbdf2 moves the period by 1e-4, with --lag-interval 0.005 by 1e-5
METRICS = ("period", "frequency", "frequency_hz", "wave_amplitude", "pca_variance",
           "energy_closure", "t_start", "t_end")
RTOL = 1e-7


def rerun_point(command: str, point, tmp_path):
    """sperm.sweeps.run_point of one (Sp, mu_a) with the parameters, t_end and tau0 of a
    stored ``sperm sweep`` command (parsed as the CLI parses it)."""
    from sperm.cli.run import params_fields, t_end_of, tau0_of
    from sperm.sweeps import run_point

    _, args = parse_command(command)
    fields = {**params_fields(args), "Sp": point[0], "mu_a": point[1]}
    return run_point(fields, str(tmp_path / "point.nc"), t_end_of(args), tau0=tau0_of(args))


def test_the_clamped_2019_sweep_is_remade_by_its_command(tmp_path):
    """gallery/data/clamped_2019.nc: its ``command`` gives every parameter explicitly
    (a change of the defaults cannot change what it makes), the file's parameter
    attributes are the command's, and one point rerun with it reproduces the stored
    metrics to round-off."""
    from sperm.cli.run import params_fields
    from sperm.params import Params

    ds = xr.load_dataset(DATA / "clamped_2019.nc")
    command = ds.attrs["command"]
    words, args = parse_command(command)
    assert words[1] == "sweep"
    assert explicit_flags(words) == set(), command
    given = Params.from_dict({**params_fields(args), "Sp": 1.0, "mu_a": 1.0}).to_dict()
    for key, value in given.items():
        if key not in ("Sp", "mu_a"):
            np.testing.assert_array_equal(ds.attrs[key], value, err_msg=key)
    assert float(args.t_end) == ds.attrs["t_end"]
    np.testing.assert_array_equal(ds.Sp.values, [float(v) for v in args.Sp.split(",")])
    np.testing.assert_array_equal(ds.mu_a.values, [float(v) for v in args.mu_a.split(",")])

    stored = ds.sel(Sp=POINT[0], mu_a=POINT[1])
    assert str(stored.reason.values) == "periodic"
    got = rerun_point(command, POINT, tmp_path)
    assert got["status"] == "ok", got["error"]
    for key in METRICS:
        assert math.isclose(got[key], float(stored[key]), rel_tol=RTOL), \
            (key, got[key], float(stored[key]))
    assert got["tau0"] == ds.frequency_hz.attrs["tau0"] == ds.attrs["tau0"]


@pytest.mark.parametrize("drop", ["--scheme", "--dt"])
def test_a_command_without_a_step_option_is_caught(drop):
    """The completeness check above fails for a command that leaves a parameter to
    its default (the stored file's command with one option removed)."""
    ds = xr.load_dataset(DATA / "clamped_2019.nc")
    words, _ = parse_command(ds.attrs["command"])
    i = words.index(drop)
    assert explicit_flags(words[:i] + words[i + 2:]) == {drop}


#: each stored file and the gallery script that draws it (and quotes its command)
STORED = {"sweep_rest.nc": "plot_mode_maps.py", "loop_Sp4.nc": "plot_hysteresis.py",
          "clamped_2019.nc": "plot_clamped_peer.py"}


def _words(text: str) -> list[str]:
    """The words of a shell command quoted in a docstring: line continuations (one or
    two backslashes) and the line breaks dropped."""
    return text.replace("\\\\\n", " ").replace("\\\n", " ").split()


@pytest.mark.parametrize("name", [*STORED, "loop_Sp2_6_8.nc", "map_defaults.nc", "map_li2023.nc",
                                  "line_Sp4_defaults.nc", "line_Sp4_li2023.nc"])
def test_every_stored_file_records_a_complete_command(name):
    """Every data file of gallery/data made by a command records that command with every
    parameter explicit, and its parameter attributes are the command's."""
    from sperm.cli.run import params_fields
    from sperm.params import Params

    ds = xr.load_dataset(DATA / name)
    words, args = parse_command(ds.attrs["command"])
    assert words[1] in ("sweep", "hysteresis")
    # a loop walks mu_a itself, point by point at constant activity: no ramp options
    ramp = {"--mu-a-rate", "--mu-a-t0"} if words[1] == "hysteresis" else set()
    assert explicit_flags(words) - ramp == set(), ds.attrs["command"]
    given = Params.from_dict({**params_fields(args), "Sp": 1.0, "mu_a": 1.0}).to_dict()
    for key, value in given.items():
        if key not in ("Sp", "mu_a") and f"--{key.replace('_', '-')}" not in ramp:
            np.testing.assert_array_equal(ds.attrs[key], value, err_msg=f"{name}: {key}")


@pytest.mark.parametrize(("name", "script"), STORED.items())
def test_the_gallery_quotes_the_stored_command(name, script):
    """The script that draws a stored file quotes the command the file records, word for
    word (so the docs cannot drift from the data)."""
    command = xr.load_dataset(DATA / name).attrs["command"].split()
    text = _words((DATA.parent / script).read_text())
    starts = [i for i in range(len(text)) if text[i:i + 2] == command[:2]]
    assert any(text[i:i + len(command)] == command for i in starts), (script, command)


def test_a_point_of_the_stored_map_is_remade_by_its_command(tmp_path):
    """gallery/data/sweep_rest.nc (the map sperm fit packages): one of its free swimmers,
    rerun with the file's command, has the stored metrics to round-off."""
    ds = xr.load_dataset(DATA / "sweep_rest.nc")
    point = (4.0, 6000.0)
    stored = ds.sel(Sp=point[0], mu_a=point[1])
    assert str(stored.status.values) == "ok"
    got = rerun_point(ds.attrs["command"], point, tmp_path)
    assert got["status"] == "ok", got["error"]
    for key in ("period", "amplitude", "speed", "efficiency"):
        assert math.isclose(got[key], float(stored[key]), rel_tol=RTOL), \
            (key, got[key], float(stored[key]))
