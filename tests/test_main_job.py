"""The README's main job, ``sperm demo``, end to end on a coarse grid, run as a user runs it:
the installed console script of this environment, in an empty directory, with the
checkout off sys.path (``python -I``). In .ci/run's fresh virtual environment that is
the package ``pip install .`` built, not the checkout the tests are collected from."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

CHECKOUT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
#: the coarse demo: Nf = 31, dt <= 2e-3, a record every 0.1 tau0; from rest it beats steadily
#: by t ~ 12, and t = 24 leaves 3 whole beats of period 3.84 (about 40 s here, 20 s of it
#: the simulation; the default demo: Nf = 61, dt <= 1e-3, t = 20)
COARSE_DEMO = ("--nf", "31", "--t-end", "24", "--dt", "2e-3", "--save-every", "50",
               "--resolution", "24", "--movie-beats", "0.5", "--no-progress")


def _installed(*args: str, cwd: Path, timeout: float) -> subprocess.CompletedProcess:
    """Run ``python -I <console script or -c> args`` in ``cwd``: no PYTHON* variables, no
    current or script directory on sys.path, so the imports are the installed package's."""
    if args[0] != "-c":
        script = BIN / args[0]
        if not script.is_file():
            pytest.skip(f"no {args[0]} console script next to {sys.executable}: "
                        "the package is not installed in this environment")
        args = (str(script), *args[1:])
    env = dict(os.environ, MPLBACKEND="Agg", PYVISTA_OFF_SCREEN="true")
    return subprocess.run([sys.executable, "-I", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout, check=False)


#: run with ``python -I -c``: where the installed sperm and flowviz are, and whether the
#: distribution is a development (editable) install, which imports the checkout
_WHERE = """
import importlib.metadata, json, flowviz, sperm
dist = importlib.metadata.distribution("sperm-swim")
url = json.loads(dist.read_text("direct_url.json") or "{}")
editable = bool(url.get("dir_info", {}).get("editable")) or any(
    str(f).startswith("__editable__") for f in dist.files or ())
print(json.dumps({"files": [sperm.__file__, flowviz.__file__], "editable": editable}))
"""


def test_installed_package_and_console_scripts(tmp_path):
    done = _installed("-c", _WHERE, cwd=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr
    where = json.loads(done.stdout)
    if not where["editable"]:  # .ci/run: the built package, not the checkout
        assert not any(Path(f).is_relative_to(CHECKOUT) for f in where["files"]), where
    for program, commands in (("sperm", ("run", "demo", "sweep", "hysteresis", "analyze")),
                              ("flowviz", ("field", "decay", "multipoles", "plot", "movie"))):
        done = _installed(program, "--help", cwd=tmp_path, timeout=120)
        assert done.returncode == 0, done.stderr
        assert all(c in done.stdout for c in commands), done.stdout


def test_demo_coarse_end_to_end(tmp_path):
    """The coarse demo beats (it stops with status 2 otherwise), writes every file, and its
    summary gives a beat in the article's frequency range (mode 1, base-to-tip) and a
    force-dipole far field: the beat-mean flow decays as r^-2 along both directions."""
    import matplotlib.image

    from sperm.cli.demo import OUTPUTS
    from sperm.io import open_run

    done = _installed("sperm", "demo", "--out", "out", *COARSE_DEMO, cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUTS)
    for name in ("instantaneous", "vorticity", "mean", "decay"):
        image = matplotlib.image.imread(out / f"{name}.png")
        assert min(image.shape[:2]) > 100
        assert image[..., :3].std() > 0.02  # not blank
    assert (out / "vorticity.mp4").stat().st_size > 1000
    ds = open_run(out / "run.nc")
    assert ds.attrs["Nf"] == 31
    assert float(ds["time"][-1]) == pytest.approx(24.0)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["files"]["run"] == "out/run.nc"
    m = summary["metrics"]
    assert m["n_beats"] >= 3
    # the article's frequencies bracket the beat: 0.17 / tau0 (its Fig. 10 at these
    # Sp = 5, mu_a = 8000) to 0.8 / tau0 (its text, 20 Hz at tau0 = 40 ms); measured 0.26
    assert 0.17 <= m["frequency"] <= 0.8, m["frequency"]
    assert m["frequency"] == pytest.approx(1.0 / m["period"])
    assert m["speed"] > 0.01
    assert 0.1 < m["amplitude"] < 0.3
    assert m["mode"] == 1.0
    assert m["wave_direction"] == "base-to-tip"
    for direction in ("axial", "transverse"):
        assert summary["decay_exponents"][direction]["exponent"] == pytest.approx(-2, abs=0.05)
    assert summary["multipoles"]["pusher"] is True
    assert "far-field decay" in done.stdout
