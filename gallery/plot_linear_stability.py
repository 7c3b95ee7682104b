"""
Linear stability of the straight swimmer and its phase diagram
==============================================================

The published article's Fig. 2 (Li et al., Phys. Rev. Fluids 8, 113102 (2023),
section III A and Appendix). (a) The real and imaginary parts of the dominant
eigenvalue sigma of the swimmer linearised about the straight state (local
drag; sperm.analysis.stability) against the activity mu_a at Sp = 8, with
dashed lines at the Hopf bifurcation (Re sigma crosses 0: spontaneous
oscillations) and at the second bifurcation (Im sigma reaches 0). (b) Both
thresholds against the sperm number: the phase diagram in the (Sp, mu_a) plane.

The head is the prolate spheroid of aspect ratio R_h = 2 fitted to the
published figure, semi-axes (0.16, 0.08, 0.08) L (benchmarks/fit_head_fig2.py;
docs/model.md §9.8; the simulations' default head is smaller, §15.3), with the
default motor diffusion D = 3.33e-3; the grey lines are the clamped base, the limit of a
very large head. Points: the published Fig. 2 digitised from the PDF
(gallery/data/published_fig2.csv, gallery/data/digitise_fig2.py).

Runtime: about 30 s at the default resolution (32 Chebyshev points, 150
values of mu_a, thresholds at 12 sperm numbers searched up to mu_a = 25000);
about 3 s with --tiny.
"""

# %%
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from _common import setup

from sperm import Params
from sperm.analysis.head_spec import HeadSpec
from sperm.analysis.stability import stability, thresholds

run = setup(__doc__)
#: the R_h = 2 head fitted to the published Fig. 2, semi-axes in units of L
HEAD = HeadSpec(semi_axes=(0.16, 0.08))
n_mu = 30 if run.tiny else 150
sp_values = np.array([4.0, 8.0]) if run.tiny else np.arange(1.0, 12.01, 1.0)
search = {"n_cheb": run.n_cheb, "mu_a_max": 25000.0, "n_scan": 20}

# %%
# the digitised published figure: (panel, curve) -> array of (x, y)
published: dict[tuple[str, str], list[tuple[float, float]]] = {}
csv = Path(__file__).resolve().parent / "data" / "published_fig2.csv"
lines = [line for line in csv.read_text().splitlines() if line and not line.startswith("#")]
for line in lines[1:]:
    panel, curve, x, y = line.split(",")
    published.setdefault((panel, curve), []).append((float(x), float(y)))
published = {key: np.array(value) for key, value in published.items()}

# %%
# (a) the dominant eigenvalue against mu_a at Sp = 8
mu_a = np.linspace(100.0, 15000.0, n_mu)
sigma = stability(8.0, mu_a, n_cheb=run.n_cheb, head=HEAD)
at8 = thresholds(Params(Sp=8.0, mu_a=1.0), HEAD, **search)

# %%
# (b) the thresholds against Sp, with the fitted head and with a clamped base
found = [thresholds(Params(Sp=float(sp), mu_a=1.0), HEAD, **search)
         for sp in sp_values]
clamped = [thresholds(Params(Sp=float(sp), mu_a=1.0), HeadSpec("clamped"), **search)
           for sp in sp_values]


def curve(results, name):
    return np.array([np.nan if getattr(f, name) is None else getattr(f, name) for f in results])


# %%
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
ax1.plot(mu_a, sigma.real, color="C0", label=r"Re $\sigma$ (package)")
ax1.plot(mu_a, sigma.imag, color="C1", label=r"Im $\sigma$ (package)")
for name, color in (("re", "C0"), ("im", "C1")):
    xy = published[("a", name)]
    ax1.plot(xy[::3, 0], xy[::3, 1], ".", ms=3, color=color, alpha=0.6)
ax1.plot([], [], ".", color="0.3", label="published (digitised)")
ax1.axhline(0.0, color="0.5", lw=0.8)
for value, name, color in ((at8.mua_hopf, "Hopf", "C3"), (at8.mua_second, "second", "C2")):
    if value is not None:
        ax1.axvline(value, color=color, ls="--", lw=1)
        ax1.annotate(name, (value, ax1.get_ylim()[1]), ha="right", va="top", rotation=90)
for name, color in (("hopf_line", "C3"), ("second_line", "C2")):
    ax1.axvline(published[("a", name)][0, 0], color=color, ls=":", lw=1)
ax1.set_xlabel(r"activity $\mu_a$")
ax1.set_ylabel(r"dominant eigenvalue $\sigma$ / (1/$\tau_0$)")
ax1.set_title("(a) Sp = 8, head ({:g}, {:g}) L".format(*HEAD.semi_axes))
ax1.legend(fontsize=8)
ax2.plot(sp_values, curve(found, "mua_hopf"), "o-", color="C3", label="Hopf (package)")
ax2.plot(sp_values, curve(found, "mua_second"), "s-", color="C2", label="second (package)")
ax2.plot(sp_values, curve(clamped, "mua_hopf"), "-", color="0.6", lw=1, label="clamped base")
ax2.plot(sp_values, curve(clamped, "mua_second"), "-", color="0.6", lw=1)
for name, color in (("hopf", "C3"), ("second", "C2")):
    xy = published[("b", name)]
    ax2.plot(xy[:, 0], xy[:, 1], ".", ms=3, color=color, alpha=0.5)
ax2.plot([], [], ".", color="0.3", label="published (digitised)")
ax2.set_xlabel("sperm number Sp")
ax2.set_ylabel(r"activity $\mu_a$")
ax2.set_ylim(0.0, 20000.0)
ax2.set_title("(b) phase diagram")
ax2.legend(fontsize=8)
run.save(fig, "linear_stability")
print(f"Sp = 8: Hopf at mu_a = {at8.mua_hopf:.1f} (omega = {at8.omega_hopf:.3f} / tau0), "
      f"second bifurcation at mu_a = {at8.mua_second}")
