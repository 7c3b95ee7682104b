"""
Beat-averaged flow and its far-field decay
==========================================

The paper's Fig. 9 for the run of plot_flow_instantaneous.py (Sp = 5,
mu_a = 8000): (a) streamlines of the flow averaged over the last two whole
beats in the co-moving frame over its magnitude normalised by its maximum
(flowviz.time_average), with the rays of (b) dotted; (b) the magnitude of the
mean flow against the distance from the flagellum tip along the axial and
transverse rays, log-log, with r^-1 and r^-2 guides and the exponents fitted
over 10..500 L (flowviz.decay): a free swimmer is a force dipole, ~ r^-2.
A run that does not beat (e.g. at --tiny) is averaged over its second half.

Runtime: about 6 s (with the run cached by plot_flow_instantaneous.py);
about 13 s with --tiny.
"""

# %%
import matplotlib.pyplot as plt
from _common import setup

from flowviz.decay import decay_profile
from flowviz.plot import DECAY_PROFILE_RANGE, plot_decay, plot_mean

run = setup(__doc__)
ds = run.run("Sp5_mu_a8000", Sp=5.0, mu_a=8000.0)
window = run.beat_window(ds, max_beats=2)

# %%
profile = decay_profile(ds, *DECAY_PROFILE_RANGE, 20 if run.tiny else 60, **window)
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.5), layout="constrained")
plot_mean(ds, resolution=run.grid, profile=profile, ax=ax1, **window)
plot_decay(profile=profile, ax=ax2)
ax1.set_title("(a) " + ax1.get_title())
ax2.set_title("(b) " + ax2.get_title())
run.save(fig, "flow_mean_decay")
