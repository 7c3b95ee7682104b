"""
The two swimming modes over the (Sp, mu_a) plane
================================================

The published article's Figs. 4b, 6 and 7 from the package's own runs: (a) the
phase diagram, each run from rest marked by the swimming mode that
sperm.analyze finds (docs/model.md §10.5: the concavity of the junction's path),
with the linear Hopf and second-bifurcation curves of the same swimmer
(sperm.analysis.stability, local drag) and the article's curves of its Fig. 2
(gallery/data/published_fig2.csv, grey); (b) the amplitude A of the junction's
transverse excursion, (c) the beat frequency in Hz for tau0 = 40 ms, (d) the
mean swimming speed and (e) the swimming efficiency. Blank where the cell does
not beat; a cross where the run stopped (the flagellum entered the head).

The sweep drawn is the one kept in the repository, gallery/data/sweep_rest.nc,
the summary that

    sperm sweep --Sp 2,4,6,8,10,12 --mu-a 2000,4000,6000,8000,10000,12000,14000 \\
        --t-end 32 --tau0 0.04 --out sweep/ --mu 100 --zeta 0.4 --eta 0.14 --fbar 2 \\
        --D 0.00333 --Lambda 0 --epsilon 0.005 --nf 61 --nh 80 --dt 0.0025 \\
        --tol 0.0004 --lag-interval 0.01 --lag-tol 0.2 --save-every 8 --seed 0 \\
        --noise-seed 0 --perturbation 0.001 --mu-a-rate 0 --mu-a-t0 0 --base free \\
        --hydrodynamics nonlocal --scheme sbdf3 --disturbance-rule strang3 \\
        --head-semi-axes 0.1,0.05,0.05

wrote (its attribute ``command``; 42 runs, 3 of which stop by contact, about 3 min on
one core). With --tiny the script draws the gallery's own tiny sweep
instead (output/sweep/, 4 runs). Runtime: about 20 s (the linear curves).
"""

# %%
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr
from _common import setup

from sperm import Params
from sperm.analysis.beat import mode_from_concavity
from sperm.analysis.stability import thresholds

run = setup(__doc__)
DATA = Path(__file__).resolve().parent / "data"
summary = run.sweep() if run.tiny else xr.load_dataset(DATA / "sweep_rest.nc")

# %%
# the linear thresholds of the package's swimmer, and the article's (digitised Fig. 2b)
sp_line = np.linspace(float(summary.Sp.min()), float(summary.Sp.max()), 3 if run.tiny else 11)
found = [thresholds(Params(Sp=float(sp), mu_a=1.0), n_cheb=run.n_cheb, mu_a_max=25000.0,
                    n_scan=20) for sp in sp_line]
hopf = np.array([np.nan if t.mua_hopf is None else t.mua_hopf for t in found])
second = np.array([np.nan if t.mua_second is None else t.mua_second for t in found])
rows = [line.split(",") for line in (DATA / "published_fig2.csv").read_text().splitlines()
        if line and not line.startswith("#")][1:]
article = {curve: np.array([(float(x), float(y)) for panel, c, x, y in rows
                            if panel == "b" and c == curve])
           for curve in ("hopf", "second")}

# %%
fig, axes = plt.subplots(1, 5, figsize=(24, 4.4), layout="constrained")
ax = axes[0]
mu, sp = np.meshgrid(summary.mu_a.values, summary.Sp.values)
# the mode by the analysis' present rule, from the stored concavity and head rotation
mode = np.vectorize(mode_from_concavity)(summary["concavity"].values,
                                         summary["concavity_stderr"].values,
                                         summary["head_rotation"].values)
failed = (summary["status"] == "failed").values
beating = np.asarray(summary["oscillating"].values, dtype=bool) & ~failed
styles = {1.0: ("o", "tab:blue", "mode 1"), 2.0: ("s", "tab:red", "mode 2")}
for value, (marker, colour, label) in styles.items():
    sel = beating & (mode == value)
    ax.scatter(mu[sel], sp[sel], marker=marker, s=60, color=colour, edgecolor="k", label=label)
sel = beating & ~np.isfinite(mode)
ax.scatter(mu[sel], sp[sel], marker="o", s=60, facecolor="none", edgecolor="0.3",
           label="beats, mode undefined")
sel = ~beating & ~failed
ax.scatter(mu[sel], sp[sel], marker=".", s=40, color="0.5", label="no steady beat")
ax.scatter(mu[failed], sp[failed], marker="x", s=60, color="k", label="stopped (contact)")
ax.plot(hopf, sp_line, "-", color="tab:red", lw=1.5, label="Hopf (linear)")
ax.plot(second, sp_line, "-", color="tab:green", lw=1.5, label="second bifurcation (linear)")
for curve, style in (("hopf", ":"), ("second", "--")):
    if article[curve].size:
        ax.plot(article[curve][:, 1], article[curve][:, 0], style, color="0.5", lw=1)
ax.plot([], [], ":", color="0.5", label="article, Fig. 2b")
ax.set_xlim(0, 1.05 * float(summary.mu_a.max()))
ax.set_xlabel(r"activity $\mu_a$")
ax.set_ylabel("sperm number Sp")
ax.set_title("(a) swimming mode, runs from rest")
ax.legend(fontsize="x-small", loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)
panels = (("amplitude", "amplitude A / L"), ("frequency_hz", "frequency f / Hz"),
          ("speed", r"mean speed $v_h$ / (L/$\tau_0$)"), ("efficiency", "efficiency"))
for ax, (name, label), letter in zip(axes[1:], panels, "bcde", strict=True):
    summary[name].where(xr.DataArray(beating, dims=("Sp", "mu_a"))).plot(
        ax=ax, x="mu_a", y="Sp", cmap="viridis", cbar_kwargs={"label": label})
    ax.set_xlabel(r"activity $\mu_a$")
    ax.set_ylabel("sperm number Sp")
    ax.set_title(f"({letter}) {label.split(' /')[0]}")
    run.mark_failed(ax, summary)
run.save(fig, "mode_maps")
