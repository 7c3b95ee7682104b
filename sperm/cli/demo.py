"""``sperm demo [--out DIR]``: a swimmer at the paper's flow-field parameters and its pictures.

Runs the coupled swimmer at Sp = 5, mu_a = 8000 (the paper's flow figures) on a
coarse grid until it beats steadily, analyses the beat (sperm.analyze), and
draws the instantaneous flow, the vorticity, the beat-averaged flow, its
far-field decay and a vorticity movie (flowviz.plot, flowviz.render) into DIR
(default ./demo-output), then prints a summary: frequency, speed, decay
exponents, the beat-mean stresslet (flowviz.multipoles: pusher or puller, and
the fraction of the beat spent as a pusher) and where the files are
(docs/model.md §13.4).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

from sperm.params import DT_DEFAULT

#: the paper's flow-field parameters (section "Flow fields")
DEMO_SP = 5.0
DEMO_MU_A = 8000.0
#: time between the demo's records (units tau0): the frames of its movie
DEMO_RECORD_INTERVAL = 0.1
#: files the demo writes into its output directory
OUTPUTS = ("run.nc", "instantaneous.png", "vorticity.png", "mean.png", "decay.png",
           "vorticity.mp4", "summary.json")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "demo",
        help="simulate a swimmer at Sp = 5, mu_a = 8000 and draw its flows (a few minutes)",
        description=__doc__.splitlines()[0].split(": ", 1)[1],
    )
    p.add_argument("--out", default="demo-output", help="output directory (default demo-output)")
    p.add_argument("--t-end", type=float, default=20.0,
                   help="simulated time in units of tau0 (default 20: 3 steady beats of "
                        "period 3.8 after the transient)")
    p.add_argument("--nf", type=int, default=61, help="flagellum grid points (default 61)")
    p.add_argument("--nh", type=int, default=80, help="head boundary elements (default 80)")
    p.add_argument("--dt", type=float, default=DT_DEFAULT,
                   help=f"largest time step of the adaptive steps, tau0 (default {DT_DEFAULT:g})")
    save_every = round(DEMO_RECORD_INTERVAL / DT_DEFAULT)
    p.add_argument("--save-every", type=int, default=save_every,
                   help=f"a record every save_every * dt (default {save_every}: every "
                        f"{DEMO_RECORD_INTERVAL:g} tau0, about 38 frames per beat)")
    p.add_argument("--resolution", type=int, default=100,
                   help="grid points along each axis of the flow maps (default 100)")
    p.add_argument("--average-beats", type=int, default=2,
                   help="beats of the beat-averaged flow (default 2, the last ones)")
    p.add_argument("--movie-beats", type=float, default=2.0,
                   help="beats shown in the movie (default 2, the last ones; 0: no movie)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the files of an earlier demo in the output directory")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def _check(args) -> None:
    for name in ("t_end", "dt"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"--{name.replace('_', '-')} = {value!r} must be > 0")
    if args.resolution < 8:
        raise ValueError(f"--resolution = {args.resolution} must be >= 8")
    if args.average_beats < 1:
        raise ValueError(f"--average-beats = {args.average_beats} must be >= 1")
    if not (math.isfinite(args.movie_beats) and args.movie_beats >= 0):
        raise ValueError(f"--movie-beats = {args.movie_beats!r} must be >= 0")


def _step(n: int, text: str) -> float:
    print(f"[{n}/5] {text}", flush=True)
    return time.perf_counter()


def run(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from sperm import Params, analyze, simulate

    _check(args)
    params = Params(Sp=DEMO_SP, mu_a=DEMO_MU_A, Nf=args.nf, Nh=args.nh, dt=args.dt,
                    save_every=args.save_every)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    existing = [name for name in OUTPUTS if (out / name).exists()]
    if existing and not args.overwrite:
        raise FileExistsError(f"{out} holds an earlier demo ({', '.join(existing)}); "
                              "pass --overwrite to replace it or --out DIR")
    progress = not args.no_progress
    start = time.perf_counter()
    timings = {}

    t0 = _step(1, f"simulating Sp = {DEMO_SP:g}, mu_a = {DEMO_MU_A:g} to t = {args.t_end:g} "
                  f"(Nf = {args.nf}, Nh = {args.nh}, dt = {args.dt:g})")
    ds = simulate(params, args.t_end, output=out / "run.nc", overwrite=args.overwrite,
                  progress=progress)
    timings["simulation"] = time.perf_counter() - t0

    t0 = _step(2, "analysing the beat (sperm.analyze)")
    metrics = analyze(ds)
    timings["analysis"] = time.perf_counter() - t0
    if not metrics["oscillating"]:
        raise ValueError(f"the demo run does not beat ({metrics['reason']}); "
                         "try a longer --t-end")
    files = _pictures(ds, out, metrics, args, progress, timings)
    metrics["multipoles"] = _stresslet(ds, float(metrics["period"]), args.average_beats)
    summary = _summary(params, args, metrics, files, timings, time.perf_counter() - start)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(_summary_text(summary))
    return 0


def _pictures(ds, out: Path, metrics: dict, args, progress: bool, timings: dict) -> dict:
    """The figures and the movie of the demo run; returns {name: path} and fills timings."""
    import matplotlib.pyplot as plt

    from flowviz.decay import decay_profile, fit_power_law
    from flowviz.plot import DECAY_FIT_RANGE, DECAY_PROFILE_RANGE, plot_decay, plot_flow
    from flowviz.render import render_movie

    period = float(metrics["period"])
    files = {}
    t0 = _step(3, "instantaneous flow and vorticity at the last saved time")
    for kind in ("instantaneous", "vorticity"):
        fig = plot_flow(ds, kind, resolution=args.resolution)
        files[kind] = out / f"{kind}.png"
        fig.savefig(files[kind], dpi=150)
        plt.close(fig)
    timings["instantaneous maps"] = time.perf_counter() - t0

    t0 = _step(4, f"beat-averaged flow over the last {args.average_beats} beat(s) and its decay")
    beats = dict(period=period, n_periods=args.average_beats, transient=None)
    profile = decay_profile(ds, *DECAY_PROFILE_RANGE, 60, **beats)
    fig = plot_flow(ds, "mean", resolution=args.resolution, profile=profile, progress=progress,
                    **beats)
    files["mean"] = out / "mean.png"
    fig.savefig(files["mean"], dpi=150)
    plt.close(fig)
    fig = plot_decay(profile=profile)
    files["decay"] = out / "decay.png"
    fig.savefig(files["decay"], dpi=150)
    plt.close(fig)
    r = profile["r"].values
    far = (r >= DECAY_FIT_RANGE[0]) & (r <= DECAY_FIT_RANGE[1])
    metrics["decay"] = {d: fit_power_law(r[far], profile.sel(direction=d).values[far])
                        for d in ("axial", "transverse")}
    timings["mean flow and decay"] = time.perf_counter() - t0

    if args.movie_beats > 0:
        t_last = float(ds["time"].values[-1])
        t0 = _step(5, f"vorticity movie of the last {args.movie_beats:g} beat(s)")
        files["movie"] = out / "vorticity.mp4"
        render_movie(ds, files["movie"], quantity="vorticity", fps=20,
                     time=slice(t_last - args.movie_beats * period, t_last),
                     resolution=args.resolution, window_size=(960, 540), progress=progress,
                     overwrite=True)
        timings["movie"] = time.perf_counter() - t0
    else:
        _step(5, "no movie (--movie-beats 0)")
    return files


def _stresslet(ds, period: float, beats: int) -> dict:
    """The beat-mean stresslet D^S (body frame) over the beats of the mean flow, whether the
    cell is a pusher on average (D^S_11 > 0) and the fraction of the beat it is one."""
    from flowviz.moments import multipole_summary, multipoles

    summary = multipole_summary(multipoles(ds, period=period, n_periods=beats))
    return {k: summary[k] for k in ("D_S_mean", "pusher", "pusher_fraction",
                                    "D_antisymmetric_relative")}


def _summary(params, args, metrics: dict, files: dict, timings: dict, total: float) -> dict:
    def clean(v):
        return None if isinstance(v, float) and not math.isfinite(v) else v

    keep = ("period", "frequency", "frequency_hz", "tau0", "amplitude", "speed",
            "wave_direction", "mode", "efficiency", "n_beats")
    return {
        "parameters": {"Sp": params.Sp, "mu_a": params.mu_a, "Nf": params.Nf, "Nh": params.Nh,
                       "dt": params.dt, "save_every": params.save_every, "t_end": args.t_end},
        "metrics": {k: clean(metrics[k]) for k in keep},
        "decay_exponents": {d: {k: clean(v) for k, v in fit.items()}
                            for d, fit in metrics["decay"].items()},
        "multipoles": metrics["multipoles"],
        "files": {k: str(v) for k, v in files.items()} | {"run": str(Path(args.out) / "run.nc")},
        "timings_s": {k: round(v, 2) for k, v in timings.items()} | {"total": round(total, 2)},
    }


def _summary_text(summary: dict) -> str:
    m, d = summary["metrics"], summary["decay_exponents"]
    mp = summary["multipoles"]
    s = mp["D_S_mean"]

    def fmt(v, spec):
        return "undefined" if v is None else format(v, spec)

    lines = [
        "",
        f"sperm demo: Sp = {summary['parameters']['Sp']:g}, mu_a = "
        f"{summary['parameters']['mu_a']:g} ({summary['timings_s']['total']:.0f} s)",
        f"  beat frequency     {fmt(m['frequency'], '.4g')} / tau0 = "
        f"{fmt(m['frequency_hz'], '.3g')} Hz (tau0 = {m['tau0'] * 1e3:g} ms)",
        f"  mean speed         {fmt(m['speed'], '.4g')} L / tau0",
        f"  amplitude          {fmt(m['amplitude'], '.4g')} L",
        f"  wave               {m['wave_direction']}, mode {fmt(m['mode'], '.0f')}",
        f"  far-field decay    axial r^{d['axial']['exponent']:.2f}, transverse "
        f"r^{d['transverse']['exponent']:.2f} (fitted over r = {d['axial']['r_min']:g}.."
        f"{d['axial']['r_max']:g} L; a force dipole gives -2)",
        f"  mean stresslet     D^S_11 = {s[0][0]:+.3g}, D^S_12 = {s[0][1]:+.3g}, D^S_22 = "
        f"{s[1][1]:+.3g} (body frame, force index first): a "
        f"{'pusher' if mp['pusher'] else 'puller'} on average, a pusher (D^S_11 > 0) "
        f"{100 * mp['pusher_fraction']:.0f} % of the beat",
        "  files:",
    ]
    lines += [f"    {name:<14} {path}" for name, path in summary["files"].items()]
    return "\n".join(lines)
