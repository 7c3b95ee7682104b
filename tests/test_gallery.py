"""The gallery: every script is listed, documented (title, paragraph, runtime, # %% cells),
and runs at --tiny resolution, writing a non-blank image; the full set behind --runslow."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

GALLERY = Path(__file__).resolve().parents[1] / "gallery"
SCRIPTS = sorted(p.name for p in GALLERY.glob("plot_*.py"))
#: scripts whose --tiny run is quick enough for the default test run (no simulation)
FAST = {"plot_linear_stability.py": "linear_stability"}
#: script -> image it writes
IMAGES = {
    "plot_linear_stability.py": "linear_stability",
    "plot_waveforms.py": "waveforms",
    "plot_trajectories_pca.py": "trajectories_modes_pca",
    "plot_sweep_maps.py": "amplitude_frequency_speed",
    "plot_mode_maps.py": "mode_maps",
    "plot_efficiency.py": "efficiency",
    "plot_flow_instantaneous.py": "flow_instantaneous",
    "plot_flow_mean_decay.py": "flow_mean_decay",
    "plot_multipoles.py": "multipoles",
    "plot_hysteresis.py": "hysteresis",
    "plot_clamped_peer.py": "clamped_peer",
}


def _run_all_scripts() -> tuple[str, ...]:
    tree = ast.parse((GALLERY / "run_all.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and node.targets[0].id == "SCRIPTS":
            return ast.literal_eval(node.value)
    raise AssertionError("run_all.py defines no SCRIPTS")


def test_every_script_is_run_documented_and_has_cells():
    assert sorted(_run_all_scripts()) == SCRIPTS
    assert set(IMAGES) == set(SCRIPTS)
    readme = (GALLERY / "README.md").read_text()
    for name in SCRIPTS:
        text = (GALLERY / name).read_text()
        doc = ast.get_docstring(ast.parse(text))
        assert doc, name
        title, underline, *rest = doc.strip().splitlines()
        assert len(underline) == len(title), f"{name}: a title, underlined"
        assert set(underline) == {"="}, name
        assert len(" ".join(rest).split()) > 30, f"{name}: a paragraph on what it shows"
        assert "Runtime:" in doc, name
        assert "RUNTIME_" not in doc, f"{name}: runtime placeholder left in the docstring"
        assert text.count("# %%") >= 2, name
        assert "setup(__doc__)" in text, f"{name} takes --tiny through gallery/_common.setup"
        assert name in readme


def _run(script: str, out: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, str(GALLERY / script), "--tiny", "--out", str(out)],
                          capture_output=True, text=True, env=env, cwd=out, timeout=900,
                          check=False)


def _check_image(path: Path) -> None:
    import matplotlib.image

    image = matplotlib.image.imread(path)
    assert image.shape[0] > 100
    assert image.shape[1] > 100
    assert image[..., :3].std() > 0.02  # not blank


@pytest.mark.parametrize("script", sorted(FAST))
def test_fast_script_tiny(script, tmp_path):
    done = _run(script, tmp_path)
    assert done.returncode == 0, done.stderr
    _check_image(tmp_path / f"{IMAGES[script]}.png")


@pytest.mark.slow
@pytest.mark.parametrize("script", [s for s in SCRIPTS if s not in FAST])
def test_simulation_script_tiny(script, tmp_path_factory):
    out = tmp_path_factory.getbasetemp() / "gallery-tiny"  # shared: runs and sweep reused
    out.mkdir(exist_ok=True)
    done = _run(script, out)
    assert done.returncode == 0, done.stderr[-3000:]
    _check_image(out / f"{IMAGES[script]}.png")


def test_demo_bad_input_and_existing_output(tmp_path, capsys):
    from sperm.cli import main as sperm_main

    assert sperm_main(["demo", "--out", str(tmp_path), "--t-end", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "--t-end" in err[0]
    (tmp_path / "run.nc").write_text("an earlier demo")
    assert sperm_main(["demo", "--out", str(tmp_path)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert (tmp_path / "run.nc").read_text() == "an earlier demo"  # nothing destroyed


@pytest.mark.slow
def test_demo_small(tmp_path):
    """A coarse demo (Nf = 41; about 3 min): every file written, a steady beat, and the free
    swimmer's mean flow has no Stokeslet part: |<u>| ~ r^-2 along the axis (force dipole) and
    at least as fast transversally (the dipole's transverse coefficient is small for this
    planar beat, docs/model.md §13.4)."""
    import json

    from sperm.cli import main as sperm_main

    out = tmp_path / "demo"
    assert sperm_main(["demo", "--out", str(out), "--nf", "41", "--t-end", "20",
                       "--resolution", "32", "--movie-beats", "0.5", "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    for name in ("instantaneous", "vorticity", "mean", "decay"):
        _check_image(out / f"{name}.png")
    assert (out / "vorticity.mp4").stat().st_size > 1000
    assert summary["metrics"]["frequency"] > 0
    decay = summary["decay_exponents"]
    assert decay["axial"]["exponent"] == pytest.approx(-2, abs=0.05)
    assert decay["transverse"]["exponent"] < -1.9


def test_stored_figures_are_the_scripts_that_read_gallery_data():
    tree = ast.parse((GALLERY / "run_all.py").read_text())
    stored = next(ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.Assign)
                  and n.targets[0].id == "STORED")
    reads = {name for name in SCRIPTS if re.search(r'DATA / "\w+\.nc"',
                                                   (GALLERY / name).read_text())}
    assert set(stored) == reads


@pytest.mark.parametrize("script", ["plot_hysteresis.py", "plot_clamped_peer.py"])
def test_stored_figure_draws_the_committed_runs(script, tmp_path):
    """Without --tiny, the figure is drawn from gallery/data/ in seconds and nothing is
    simulated: the output folder holds the image only (plot_mode_maps.py reads its sweep
    the same way, but computes its linear curves: minutes, behind --runslow's gallery)."""
    env = dict(os.environ, MPLBACKEND="Agg")
    done = subprocess.run([sys.executable, str(GALLERY / script), "--out", str(tmp_path)],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300,
                          check=False)
    assert done.returncode == 0, done.stderr
    assert [p.name for p in tmp_path.iterdir()] == [f"{IMAGES[script]}.png"]
    _check_image(tmp_path / f"{IMAGES[script]}.png")
