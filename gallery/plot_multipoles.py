"""
Force multipoles over the beat
==============================

The published article's Fig. 10 for the run of plot_flow_instantaneous.py
(Sp = 5, mu_a = 8000): the force dipole and quadrupole of the tractions about
the centre of volume of head and flagellum (flowviz.multipoles, the article's
Eqs. 40-41), body frame (x along the mean swimming direction), over the last
two beats with their beat means dashed: (a) the stresslet D^S, whose D^S_11
changes sign within the beat (the cell is a pusher, D^S_11 > 0, and a puller in
turn, a pusher on average); (b) the quadrupole K^S symmetrised in its first two
indices and traceless; (c) its antisymmetric part K^A (the rotlet dipole). The
means are much smaller than the peaks. The antisymmetric dipole D^A is zero
(torque-free) and not drawn. A run that does not beat (e.g. at --tiny) is
averaged over its second half.

Runtime: about 3 s (with the run cached by plot_flow_instantaneous.py);
about 13 s with --tiny.
"""

# %%
from _common import setup

from flowviz.moments import multipole_summary, multipoles
from flowviz.plot import plot_multipoles

run = setup(__doc__)
ds = run.run("Sp5_mu_a8000", Sp=5.0, mu_a=8000.0)
window = run.beat_window(ds)

# %%
m = multipoles(ds, **window)
summary = multipole_summary(m)
print(f"beat-mean D^S_11 = {summary['D_S_mean'][0][0]:+.4g} "
      f"({'pusher' if summary['pusher'] else 'puller'}), peak D_11 = "
      f"{summary['D_peak'][0][0]:+.4g}, pusher {100 * summary['pusher_fraction']:.0f} % "
      f"of the beat, max |D^A| / max |D| = {summary['D_antisymmetric_relative']:.1e}")
fig = plot_multipoles(multipoles=m, n_beats=min(2.0, window["n_periods"]))
for ax, letter in zip(fig.axes, "abc", strict=True):
    ax.set_title(f"({letter}) " + ax.get_title(), loc="left", fontsize="medium")
run.save(fig, "multipoles")
