"""
The hysteresis loop of the beat amplitude against mu_a
======================================================

The published article's Fig. 5: at Sp = 4 the activity mu_a is walked slowly up
from a mode-1 beat and back down from the top, each step starting from the final
state of the one before (``sperm hysteresis``, continued runs). The amplitude A
of the head path over a beat is drawn against mu_a on both branches, the markers
coloured by the swimming mode that sperm.analyze assigns (mode 1, mode 2, or
hollow where no whole beat was analysed), with arrows along the walking
direction. Where the two branches part, the two beats coexist (bistability).

The loop drawn is the one kept in the repository, gallery/data/loop_Sp4.nc, made by

    sperm hysteresis --Sp 4 \
        --mu-a 4000,5000,6000,7000,8000,9000,10000,11000,12000,13000,14000 --beats 4 \
        --transient 8 --max-time 40 --tau0 0.04 --out loop4/ --mu 100 --zeta 0.4 \
        --eta 0.14 --fbar 2 --D 0.00333 --Lambda 0 --epsilon 0.005 --nf 61 --nh 80 \
        --dt 0.0025 --tol 0.0004 --lag-interval 0.01 --lag-tol 0.2 --save-every 8 \
        --seed 0 --noise-seed 0 --perturbation 0.001 --base free \
        --hydrodynamics nonlocal --scheme sbdf3 --disturbance-rule strang3 \
        --head-semi-axes 0.1,0.05,0.05

(its attribute ``command``; 21 points, about 1.5 min on one core); with the
article's loop read off its Fig. 5 (gallery/data/published_fig5.csv) in grey.
Without that file the script runs a coarse loop itself (Nf = 31, mu_a =
6000..14000 in steps of 2000) into output/hysteresis/. Runtime: 2 s with the
stored loop; about 15 s with --tiny (3 short points, too short to beat: every
marker hollow).
"""

# %%
import itertools
import subprocess
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr
from _common import setup

run = setup(__doc__)
DATA = Path(__file__).resolve().parent / "data"
loop_dir = run.out / "hysteresis"
if run.tiny:
    mu_a, beats, transient, max_time = "5000,7000", "1", "0.1", "0.5"
else:
    mu_a, beats, transient, max_time = "6000:14000:2000", "4", "8", "40"
# sperm hysteresis in a child process: its dask workers are spawned, which needs a main
# module they can import, and a script of # %% cells is none
if not run.tiny and (DATA / "loop_Sp4.nc").exists():
    loop = xr.load_dataset(DATA / "loop_Sp4.nc")
else:
    subprocess.run([
        sys.executable, "-c", "import sys; from sperm.cli import main; sys.exit(main())",
        "hysteresis", "--Sp", "4", "--mu-a", mu_a, "--beats", beats, "--transient", transient,
        "--max-time", max_time, "--out", str(loop_dir), "--nf", str(21 if run.tiny else 31),
        "--nh", str(run.Nh), "--dt", f"{run.dt:g}", "--save-every", str(run.save_every),
    ], check=True)
    loop = xr.load_dataset(loop_dir / "loop.nc")
# the article's loop (its Fig. 5), read off the PDF
rows = [line.split(",") for line in (DATA / "published_fig5.csv").read_text().splitlines()
        if line and not line.startswith("#")][1:]
published = {b: np.array([(float(m), float(a)) for bb, m, a in rows if bb == b])
             for b in ("mode1", "up", "down")}

# %%
COLOURS = {1.0: "tab:blue", 2.0: "tab:red"}
STYLE = {"up": ("-", 1), "down": ("--", -1)}
fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
mu = loop.mu_a.values
for branch, (line, direction) in STYLE.items():
    amp = loop.amplitude.sel(branch=branch).values
    mode = loop["mode"].sel(branch=branch).values
    ax.plot(mu, amp, line, color="0.4", lw=1, label=f"{branch} branch")
    for m, a, k in zip(mu, amp, mode, strict=True):
        if np.isfinite(a):
            ax.plot(m, a, "o", ms=8, color=COLOURS.get(float(k), "0.5"), mec="k")
        else:  # no whole beat analysed: hollow, on the axis
            ax.plot(m, 0.0, "o", ms=8, mfc="none", mec="0.5")
    order = np.argsort(mu)[::direction]
    for i, j in itertools.pairwise(order):  # the walking direction
        if np.isfinite(amp[i]) and np.isfinite(amp[j]):
            ax.annotate("", xy=(0.5 * (mu[i] + mu[j]) + 0.05 * (mu[j] - mu[i]),
                                0.5 * (amp[i] + amp[j])),
                        xytext=(0.5 * (mu[i] + mu[j]) - 0.05 * (mu[j] - mu[i]),
                                0.5 * (amp[i] + amp[j])),
                        arrowprops={"arrowstyle": "->", "color": "0.2"})
for name, points in published.items():
    ax.plot(points[:, 0], points[:, 1], "s" if name == "down" else "^", ms=4, color="0.6",
            label="article, Fig. 5" if name == "mode1" else None)
for k, colour in COLOURS.items():
    ax.plot([], [], "o", color=colour, mec="k", label=f"mode {k:g}")
ax.plot([], [], "o", mfc="none", mec="0.5", label="no whole beat analysed")
ax.set_xlabel(r"activity $\mu_a$")
ax.set_ylabel("amplitude A / L")
ax.set_title(f"Sp = {float(loop.Sp):g}: mu_a walked up, then down")
ax.legend(fontsize="small")
run.save(fig, "hysteresis")
