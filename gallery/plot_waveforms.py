"""
Waveforms over one beat in the two modes of swimming
====================================================

The paper's Fig. 4: superimposed flagellar shapes over one period of the beat
at Sp = 4 for (a) mu_a = 5820 (the article's mode 1) and (b) mu_a = 10910 (its
mode 2), each titled with the mode that sperm.analysis finds (docs/model.md §10.5:
from the concavity of the junction's path; "mode ?" where it is undefined), drawn in
the co-moving frame (translating with the cell's mean velocity, x along the
mean swimming direction; flowviz.grids.comoving_frame), coloured by the phase
of the beat, with the head at the first instant. The period is that found by
sperm.analysis (flowviz.runfile.periodic); a run that does not beat (e.g. at --tiny)
shows its last saved instants instead.

Runtime: about 2.5 min (two runs of 20 tau0 at Nf = 41, Nh = 80, cached in
output/runs/); about 7 s with --tiny.
"""

# %%
import matplotlib.pyplot as plt
import numpy as np
from _common import setup

from flowviz.grids import comoving_frame, swimmer_geometry
from flowviz.map_geometry import draw_swimmer
from sperm.analysis import analyze_run

run = setup(__doc__)
cases = {"a": 5820.0, "b": 10910.0}
runs = {name: run.run(f"Sp4_mu_a{mu:.0f}", Sp=4.0, mu_a=mu) for name, mu in cases.items()}

# %%
fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
for ax, (name, ds) in zip(axes, runs.items(), strict=True):
    analysis = analyze_run(ds)
    beat = analysis.beat
    t = ds["time"].values
    mode = analysis.mode
    label = f"mode {mode:.0f}" if np.isfinite(mode) else "mode ?"
    if beat.oscillating:
        t0 = t[-1] - beat.period
        title = f"period {beat.period:.3f} $\\tau_0$"
    else:
        t0 = t[-1] - 0.2 * (t[-1] - t[0])
        title = f"no steady beat ({beat.reason}): last instants"
    idx = np.nonzero(t >= t0)[0]
    idx = idx[np.linspace(0, idx.size - 1, min(12, idx.size)).round().astype(int)]
    frame = comoving_frame(ds)
    colors = plt.cm.viridis(np.linspace(0, 1, idx.size))
    for k, color in zip(idx, colors, strict=True):
        x, _, _ = swimmer_geometry(ds, int(k), frame)
        ax.plot(x[:, 0], x[:, 1], color=color, lw=1.4)
    draw_swimmer(ax, ds, int(idx[0]), frame)
    ax.set_aspect("equal")
    ax.set_xlabel("x / L (co-moving frame)")
    ax.set_ylabel("y / L")
    ax.set_title(f"({name}) Sp = 4, $\\mu_a$ = {cases[name]:g} ({label}): {title}")
run.save(fig, "waveforms")
