"""The flowviz command line: field files (netCDF, one time per chunk), decay exponents
as JSON, and one-line errors with exit status 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from runfiles import moving_force_run, stokeslet_exact, tip_forces_run

from flowviz.cli import main

FORCE = np.array([0.3, 1.0, 0.0])


@pytest.fixture
def run_file(tmp_path):
    path = tmp_path / "run.nc"
    tip_forces_run([FORCE]).to_netcdf(path)
    return path


def test_field_file_holds_exact_velocity_and_vorticity(run_file, tmp_path, capsys):
    out = tmp_path / "field.nc"
    status = main(["field", str(run_file), "-o", str(out), "--extent", "1.5", "2.5", "0.5", "1.0",
                   "--resolution", "6", "4", "--precision", "double", "--no-progress"])
    assert status == 0
    assert "wrote" in capsys.readouterr().out
    with xr.open_dataset(out) as f:
        assert f["velocity"].dims == ("time", "y", "x", "component")
        assert f["velocity"].encoding["chunksizes"] == (1, 4, 6, 3)
        assert f.attrs["frame"] == "lab"
        x, y = np.meshgrid(f["x"].values, f["y"].values)
        pts = np.stack([x, y, np.zeros_like(x)], -1).reshape(-1, 3)
        u = f["velocity"].isel(time=0).values.reshape(-1, 3)
        np.testing.assert_allclose(u, stokeslet_exact(pts, [1.0, 0.0, 0.0], FORCE), rtol=1e-12)
        r = pts - [1.0, 0.0, 0.0]
        omega = 2 * np.cross(FORCE, r) / np.linalg.norm(r, axis=1)[:, None] ** 3
        w = f["vorticity"].isel(time=0).values.reshape(-1, 3)
        np.testing.assert_allclose(w, omega, rtol=1e-10, atol=1e-14)


def test_field_body_frame_time_selection_and_single_precision(tmp_path):
    run = tmp_path / "moving.nc"
    moving_force_run([0.0, 1.0, 0.0], [0.2, 0.0, 0.0], np.linspace(0, 2, 21),
                     angle=np.pi).to_netcdf(run)
    out = tmp_path / "field.nc"
    assert main(["field", str(run), "-o", str(out), "--frame", "body", "--time", "0.5", "1.5",
                 "--stride", "2", "--resolution", "5", "--quantities", "velocity",
                 "--no-progress"]) == 0
    with xr.open_dataset(out) as f:
        np.testing.assert_allclose(f["time"].values, [0.5, 0.7, 0.9, 1.1, 1.3, 1.5])
        assert f["velocity"].dtype == np.float32
        assert "vorticity" not in f
        assert f.attrs["frame"] == "body"
        # steady in the co-moving frame (single precision)
        u = f["velocity"].values
        finite = np.isfinite(u[0])
        assert np.max(np.abs(u - u[:1])[:, finite]) < 1e-4 * np.nanmax(np.abs(u))


def test_decay_json(run_file, capsys):
    assert main(["decay", str(run_file), "--json", "--time", "0"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"axial", "transverse"}
    for fit in out.values():
        assert {"exponent", "stderr", "r_min", "r_max", "amplitude", "predicted_amplitude",
                "amplitude_ratio"} <= set(fit)
        assert fit["exponent"] == pytest.approx(-1.0, abs=1e-10)
        # the file holds no epsilon: no centre of volume, no dipole prediction
        assert fit["predicted_amplitude"] is None
    assert main(["decay", str(run_file), "--time", "0", "--r-min", "20"]) == 0
    text = capsys.readouterr().out
    assert "axial" in text
    assert "-1.0000" in text
    assert "[20, 1000]" in text
    assert "no dipole prediction" in text


def test_errors_are_one_line_with_status_2(run_file, tmp_path, capsys):
    out = tmp_path / "field.nc"
    out.write_text("existing")
    assert main(["field", str(run_file), "-o", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "--overwrite" in err
    broken = tmp_path / "broken.nc"
    xr.open_dataset(run_file).drop_vars("f_head").to_netcdf(broken)
    assert main(["decay", str(broken), "--time", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "f_head" in err
    assert main(["decay", str(tmp_path / "nothing.nc")]) == 2
    assert "no such run file" in capsys.readouterr().err
    assert main(["decay", str(out)]) == 2
    assert "not a netCDF" in capsys.readouterr().err


def test_console_entry_point_exit_status(tmp_path):
    """The installed ``flowviz`` script (pyproject [project.scripts])."""
    script = Path(sys.executable).parent / "flowviz"
    proc = subprocess.run([str(script), "decay", str(tmp_path / "x.nc")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert "x.nc" in proc.stderr
