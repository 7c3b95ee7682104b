"""What the gallery scripts share: the --tiny switch, resolutions, the output folder, and
run files made once and reused (the scripts talk to the simulation through files).

Every script takes ``--tiny`` (or the environment variable SPERM_GALLERY_TINY=1):
very small grids and short runs, for the test suite; the pictures are then
coarse and may show a beat that has not settled. Without it the resolutions
are those of a laptop (a few minutes per script). Images go to
gallery/output/ (gitignored; ``--out`` to change), run files to
gallery/output/runs/ and the sweep to gallery/output/sweep/, where a later
script finds them: a run already brought to its end time is not run again
(sperm.sweeps.run_to, which also resumes an interrupted one).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

#: the default output folder, next to the scripts
OUTPUT = Path(__file__).resolve().parent / "output"
TINY_ENV = "SPERM_GALLERY_TINY"


@dataclass(frozen=True)
class Setup:
    """Resolution and places of one gallery script's run."""

    tiny: bool
    out: Path
    Nf: int
    Nh: int
    dt: float
    save_every: int
    t_end: float
    grid: int
    sweep_Sp: tuple[float, ...]
    sweep_mu_a: tuple[float, ...]
    sweep_t_end: float
    sweep_Nf: int
    n_cheb: int
    started: float

    def numerics(self) -> dict:
        """The numerical fields of sperm.Params of every gallery run."""
        return {"Nf": self.Nf, "Nh": self.Nh, "dt": self.dt, "save_every": self.save_every}

    def run(self, name: str, t_end: float | None = None, **model):
        """The run file gallery/output/runs/<name>.nc brought to t_end (default self.t_end),
        opened as an xarray Dataset; ``model`` are sperm.Params fields (Sp, mu_a, ...)."""
        from sperm import Params
        from sperm.io import open_run
        from sperm.sweeps import run_to

        params = Params(**model, **self.numerics())
        path = self.out / "runs" / f"{name}.nc"
        path.parent.mkdir(parents=True, exist_ok=True)
        what = run_to(params, path, self.t_end if t_end is None else t_end, progress=True)
        print(f"run {path.name}: {what}")
        return open_run(path)

    def sweep(self):
        """The (Sp, mu_a) sweep summary, computed once into output/sweep/ and reused.

        Runs ``sperm sweep`` (sperm.sweep on a dask LocalCluster of 2 worker
        processes) in a child process: the workers are spawned, which needs a
        main module they can import, and a script of ``# %%`` cells is none.
        """
        import xarray as xr

        out = self.out / "sweep"
        command = [
            sys.executable, "-c", "import sys; from sperm.cli import main; sys.exit(main())",
            "sweep", "--Sp", ",".join(f"{v:g}" for v in self.sweep_Sp),
            "--mu-a", ",".join(f"{v:g}" for v in self.sweep_mu_a),
            "--t-end", f"{self.sweep_t_end:g}", "--out", str(out), "--workers", "2",
            "--nf", str(self.sweep_Nf), "--nh", str(self.Nh), "--dt", f"{self.dt:g}",
            "--save-every", str(self.save_every),
        ]
        subprocess.run(command, check=True)
        return xr.load_dataset(out / "summary.nc")

    def beat_window(self, ds, max_beats: int | None = None) -> dict:
        """The period, n_periods and transient keywords of a beat average of run ``ds``:
        its last whole beats (sperm.analysis; at most ``max_beats``), or its second half
        as one "period" for a run that does not beat (e.g. at --tiny)."""
        from sperm.analysis import analyze_run

        beat = analyze_run(ds).beat
        if beat.oscillating:
            n = beat.n_beats if max_beats is None else min(max_beats, beat.n_beats)
            return {"period": beat.period, "n_periods": n, "transient": None}
        t = ds["time"].values
        return {"period": 0.5 * (t[-1] - t[0]), "n_periods": 1, "transient": None}

    def mark_failed(self, ax, summary) -> None:
        """Cross out the (mu_a, Sp) points of a sweep map whose run failed (e.g. blew up)."""
        failed = summary["status"] == "failed"
        mu, sp = xr_grid(summary)
        if bool(failed.any()):
            ax.plot(mu[failed.values], sp[failed.values], "kx", ms=9, mew=2,
                    label="run failed (blow-up)")
            ax.legend(loc="upper right", fontsize="small")
        ax.set_xticks(summary["mu_a"].values)
        ax.set_xticklabels([f"{v:g}" for v in summary["mu_a"].values], rotation=45)

    def save(self, fig, name: str) -> Path:
        """Write ``fig`` as output/<name>.png and report the script's runtime so far."""
        path = self.out / f"{name}.png"
        fig.savefig(path, dpi=80 if self.tiny else 150)
        print(f"wrote {path} ({time.perf_counter() - self.started:.1f} s)")
        return path


def xr_grid(summary):
    """(mu_a, Sp) arrays broadcast over a sweep summary's (Sp, mu_a) dimensions."""
    import numpy as np

    sp, mu = np.meshgrid(summary["Sp"].values, summary["mu_a"].values, indexing="ij")
    if summary["status"].dims != ("Sp", "mu_a"):
        sp, mu = sp.T, mu.T
    return mu, sp


def setup(doc: str) -> Setup:
    """Parse the script's command line (--tiny, --out) into its Setup."""
    parser = argparse.ArgumentParser(description=doc.strip().splitlines()[0])
    parser.add_argument("--tiny", action="store_true",
                        help=f"very small resolution for tests (or {TINY_ENV}=1)")
    parser.add_argument("--out", type=Path, default=OUTPUT, help="output folder")
    args = parser.parse_args()
    tiny = args.tiny or os.environ.get(TINY_ENV, "") not in ("", "0")
    args.out.mkdir(parents=True, exist_ok=True)
    if tiny:
        return Setup(True, args.out, Nf=21, Nh=80, dt=2e-3, save_every=10, t_end=1.0, grid=24,
                     sweep_Sp=(4.0, 8.0), sweep_mu_a=(4000.0, 12000.0), sweep_t_end=0.5,
                     sweep_Nf=21, n_cheb=24, started=time.perf_counter())
    # beats of period ~4 tau0 settle after ~10 tau0: runs of 20 tau0, saved every 0.1 tau0
    # (dt = 1e-3 blows up at mu_a ~ 1e4 on these grids; 5e-4 does not)
    return Setup(False, args.out, Nf=41, Nh=80, dt=5e-4, save_every=200, t_end=20.0, grid=120,
                 sweep_Sp=(2.0, 4.0, 6.0, 8.0), sweep_mu_a=(2000.0, 6000.0, 10000.0, 14000.0),
                 sweep_t_end=20.0, sweep_Nf=31, n_cheb=32, started=time.perf_counter())
