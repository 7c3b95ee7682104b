"""Run every gallery script (``python gallery/run_all.py [--tiny | --stored] [--out DIR]``).

Each plot_*.py runs in its own process, in the order below (the sweep and the
runs they share are computed by the first script that needs them and reused
by the others through output/); the build stops at the first script that
fails, as a gallery build should, and prints each script's runtime. The
figures of STORED read the runs kept in gallery/data/ (without --tiny; with
--tiny they run tiny ones of their own); ``--stored`` draws only them, from
those files, with nothing simulated.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: the scripts, in the order of the paper's figures
SCRIPTS = (
    "plot_linear_stability.py",
    "plot_waveforms.py",
    "plot_trajectories_pca.py",
    "plot_hysteresis.py",
    "plot_sweep_maps.py",
    "plot_mode_maps.py",
    "plot_efficiency.py",
    "plot_flow_instantaneous.py",
    "plot_flow_mean_decay.py",
    "plot_multipoles.py",
    "plot_clamped_peer.py",
)

#: the scripts that draw the runs kept in gallery/data/
STORED = ("plot_hysteresis.py", "plot_mode_maps.py", "plot_clamped_peer.py")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--tiny", action="store_true", help="very small resolution (tests)")
    mode.add_argument("--stored", action="store_true",
                      help="only the figures of the runs kept in gallery/data/")
    parser.add_argument("--out", type=Path, help="output folder (default gallery/output)")
    args = parser.parse_args(argv)
    extra = (["--tiny"] if args.tiny else []) + ([] if args.out is None else ["--out",
                                                                             str(args.out)])
    times = {}
    for name in STORED if args.stored else SCRIPTS:
        print(f"== {name}", flush=True)
        start = time.perf_counter()
        done = subprocess.run([sys.executable, str(HERE / name), *extra], check=False)
        times[name] = time.perf_counter() - start
        if done.returncode != 0:
            print(f"{name} failed (exit status {done.returncode})", file=sys.stderr)
            return 1
    print("\nruntimes:")
    for name, seconds in times.items():
        print(f"  {name:<30} {seconds:7.1f} s")
    print(f"  {'total':<30} {sum(times.values()):7.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
