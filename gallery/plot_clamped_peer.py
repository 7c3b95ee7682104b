"""
The tethered filament against the authors' earlier code
=======================================================

A check of the flagellum and its motors against a trusted peer: the clamped active
filament of Chakrabarti & Saintillan, Phys. Rev. Fluids 4, 043102 (2019), the model
the sperm article builds on, run by its authors' code (its Fig. 5: mu = 100,
zeta = 0.3, eta = 0.14, fbar = 2, no motor diffusion, a / L = 200 nm / 50 um). The
package's tethered filament (base = "clamped", no head) at the same parameters is
drawn against the article's curves (grey, gallery/data/published_2019_fig5.csv):
the wave amplitude a (half the widest range of the transverse displacement along
the filament) and the beat frequency in Hz at tau0 = 50 ms, against mu_a, at the
article's Sp = 9 and 11 (the package's Sp = xi_perp^(1/4) Sp_2019, docs/model.md
§15.7). Filled markers: tip-to-base (retrograde) waves; hollow: base-to-tip
(anterograde). Both codes jump from large retrograde beats to smaller anterograde
ones at a higher frequency.

The package's points are the sweep kept in the repository,
gallery/data/clamped_2019.nc, made by its stored ``command`` attribute (every
parameter explicit; tests/test_stored_data.py reruns one point of it):

    sperm sweep --Sp 4.8313,5.9049 \\
        --mu-a 3000,4000,5000,6000,7000,8000,9000,10000,11000,12000,13000,14000 \\
        --t-end 40 --tau0 0.05 --out clamped/ --mu 100 --zeta 0.3 --eta 0.14 --fbar 2 \\
        --D 0 --Lambda 0 --epsilon 0.004 --nf 61 --nh 320 --dt 0.0025 --tol 0.0004 \\
        --lag-interval 0.01 --lag-tol 0.2 --save-every 8 --seed 0 --noise-seed 0 \\
        --perturbation 0.001 --mu-a-rate 0 --mu-a-t0 0 --base clamped \\
        --hydrodynamics nonlocal --scheme sbdf3 --disturbance-rule strang3 \\
        --head-semi-axes 0.1,0.05,0.05 --workers 1

(24 runs, about 3 min on one core; --workers does not change the result). Without
that file, and with --tiny, the script runs a coarse sweep itself into
output/clamped_2019/. Runtime: 2 s with the stored sweep; about 20 s with --tiny (2
short runs, too short to beat: no markers).
"""

# %%
import subprocess
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr
from _common import setup

from sperm import Params

run = setup(__doc__)
DATA = Path(__file__).resolve().parent / "data"
#: the 2019 article's motor correlation time (its Fig. 5), seconds
TAU0_2019 = 0.05
if not run.tiny and (DATA / "clamped_2019.nc").exists():
    sweep = xr.load_dataset(DATA / "clamped_2019.nc")
else:
    out = run.out / "clamped_2019"
    # sperm sweep in a child process: its dask workers are spawned, which needs a main
    # module they can import, and a script of # %% cells is none
    subprocess.run([
        sys.executable, "-c", "import sys; from sperm.cli import main; sys.exit(main())",
        "sweep", "--Sp", "4.8313", "--mu-a", "5000,8000", "--base", "clamped",
        "--zeta", "0.3", "--D", "0", "--epsilon", "0.004", "--nf", "21",
        "--t-end", "0.5" if run.tiny else "40", "--dt", f"{run.dt:g}",
        "--tau0", f"{TAU0_2019:g}", "--workers", "1", "--out", str(out), "--no-progress",
    ], check=True)
    sweep = xr.load_dataset(out / "summary.nc")
assert sweep.frequency_hz.attrs["tau0"] == TAU0_2019, "the sweep's Hz are at another tau0"
rows = [line.split(",") for line in (DATA / "published_2019_fig5.csv").read_text().splitlines()
        if line and not line.startswith("#")][1:]

# %%
fig, (ax_a, ax_f) = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
# Sp = xi_perp^(1/4) Sp_2019 (docs/model.md §15.7), xi_perp of the sweep's slenderness
xi_quarter = Params(Sp=1.0, mu_a=1.0, epsilon=float(sweep.attrs["epsilon"])).xi_perp ** 0.25
#: (package marker, article curve) colours of the two sperm numbers
COLOURS = (("k", "0.65"), ("tab:red", "lightcoral"))
for sp, (colour, light) in zip(sweep.Sp.values, COLOURS, strict=False):
    sp_2019 = round(float(sp) / xi_quarter)
    for branch in ("retrograde", "anterograde"):
        peer = np.array([(float(m), float(a), float(f)) for s, b, m, a, f in rows
                         if float(s) == sp_2019 and b == branch])
        if peer.size:
            label = f"2019 article, Sp = {sp_2019}" if branch == "retrograde" else None
            ax_a.plot(peer[:, 0], peer[:, 1], "-", color=light, lw=3)
            ax_f.plot(peer[:, 0], peer[:, 2], "-", color=light, lw=3, label=label)
    row = sweep.sel(Sp=sp)
    mu = row.mu_a.values
    amp = row.wave_amplitude.values
    f_hz = row.frequency_hz.values
    direction = row.wave_direction.values.astype(str)
    for m, a, f, d in zip(mu, amp, f_hz, direction, strict=True):
        if not (np.isfinite(a) and np.isfinite(f)):
            continue
        face = colour if d == "tip-to-base" else "none"
        ax_a.plot(m, a, "o", mfc=face, mec=colour, ms=6)
        ax_f.plot(m, f, "o", mfc=face, mec=colour, ms=6)
    ax_f.plot([], [], "o", color=colour, label=f"package, Sp = {float(sp):.3f} (2019: {sp_2019})")
ax_a.set_ylabel("wave amplitude a / L")
ax_f.set_ylabel(f"frequency (Hz at tau0 = {TAU0_2019 * 1e3:.0f} ms)")
for ax in (ax_a, ax_f):
    ax.set_xlabel(r"activity $\mu_a$")
ax_f.legend(fontsize="small")
ax_a.set_title("filled: tip-to-base waves, hollow: base-to-tip")
fig.suptitle("Tethered filament (no head): the package against Chakrabarti & Saintillan 2019")
run.save(fig, "clamped_peer")
