"""``sperm run``: simulate one swimmer and write its run file as it goes.

    sperm run --Sp 4 --mu-a 5820 --t-end 20 -o run.nc [--config run.toml]
              [--base clamped] [--hydrodynamics local] [--nf 51] [--nh 80] [--dt 2e-3]
              [--save-every 10] [--seed 0] [--mu 100] ... [--Lambda 1e-6 --tol 0]
              [--overwrite]
              [--flush-every 50] [--no-progress]

Values on the command line override those of ``--config`` (a TOML file with a
[params] table, sperm.Params.from_toml).

    sperm run --from origin.nc[:TIME] --mu-a 7000 --t-end 60 -o continued.nc

starts from the record at TIME (default: the last) of another run file, whose
parameters are then the defaults (``--config`` and the options override them;
Nf must stay); the clock continues from TIME, and the new file records the
start in its ``continued_from`` attributes (sperm.io.state_at, docs/dataset.md).
With ``--mu-a-rate`` a new ramp of mu_a starts at TIME from the activity in
force there (unless ``--mu-a`` and ``--mu-a-t0`` say otherwise);
``--mu-a-rate 0`` freezes it.

Ctrl-C or SIGTERM flush and close the file and print the ``sperm resume``
command that continues the run (docs/model.md §12.3); the exit status is then
128 + the signal number.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import shlex
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sperm.cli._args import parse_float, parse_origin
from sperm.params import PRESETS, ParameterError, Params

#: (flag, Params field, help) of the options shared by ``run`` and ``sweep``
PARAM_OPTIONS = (
    ("--mu", "mu", "nexin stiffness mu, >= 0"),
    ("--zeta", "zeta", "zeta = a / (v0 tau0), > 0"),
    ("--eta", "eta", "duty ratio eta, in (0, 1)"),
    ("--fbar", "fbar", "fbar = f0 / fc, >= 0"),
    ("--D", "D", "motor diffusivity (L^2 / tau0), >= 0"),
    ("--Lambda", "Lambda", "motor noise, the PRL's Eq. (6) (L / tau0), >= 0; > 0 needs --tol 0"),
    ("--epsilon", "epsilon", "slenderness a / L, in (0, 0.1]"),
    ("--nf", "Nf", "flagellum grid points, >= 11"),
    ("--nh", "Nh", "head elements: 80, 320, 1280 or 5120"),
    ("--dt", "dt", "time step, or largest step when --tol > 0 (tau0), in (0, 0.1]"),
    ("--tol", "tol", "local error tolerance of the adaptive steps, in [0, 0.1]; 0: fixed dt"),
    ("--lag-interval", "lag_interval", "largest time between evaluations of the disturbance "
     "velocity u^d and the head's border sums (tau0), in [0, 0.1]; 0: every step"),
    ("--lag-tol", "lag_tol", "tolerance of the adaptive intervals between evaluations of "
     "u^d (relative extrapolation error), in [0, 1]; 0: every interval --lag-interval"),
    ("--save-every", "save_every", "a record every save_every * dt of time, >= 1"),
    ("--seed", "seed", "seed of the initial perturbation, >= 0"),
    ("--noise-seed", "noise_seed", "seed of the motors' noise (--Lambda > 0), >= 0"),
    ("--perturbation", "perturbation", "amplitude of the initial perturbation, >= 0"),
    ("--mu-a-rate", "mu_a_rate", "ramp d mu_a/dt (per tau0) from --mu-a-t0 on; 0: constant"),
    ("--mu-a-end", "mu_a_end", "the activity at which the ramp stops, >= 0 (with --mu-a-rate)"),
    ("--mu-a-t0", "mu_a_t0", "time at which the ramp starts (tau0), >= 0; default 0, or the "
     "--from time"),
)
#: options taking a name rather than a number
CHOICE_OPTIONS = (
    ("--base", "base", "free (swimming cell) or clamped (tethered filament)"),
    ("--hydrodynamics", "hydrodynamics", "nonlocal or local (resistive force theory)"),
    ("--scheme", "scheme", "time-stepping scheme (sperm.steppers)"),
    ("--disturbance-rule", "disturbance_rule", "triangle rule of the head's single layer at "
     "the flagellum in u^d (flowviz.stokes.rules.RULE_DEGREES)"),
)


@contextlib.contextmanager
def interruptible():
    """While inside, SIGINT and SIGTERM stop the run at the end of the current step:
    yields ``stop()``, the signal number received (0 if none), which Simulation.run
    checks after every step (raising KeyboardInterrupt there, so the file is
    flushed and closed).

    The handlers only record the signal: an exception raised from a signal handler
    lands wherever the interpreter happens to be, and inside numba's dispatcher it
    is lost or turns into a SystemError (seen about once in ten Ctrl-C's). Both
    handlers are installed explicitly, also for a process that inherited SIGINT
    ignored (a background job of a script).
    """
    received = []

    def handler(signum, frame):
        received.append(signum)

    def stop() -> int:
        return received[0] if received else 0

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def add_param_options(parser: argparse.ArgumentParser) -> None:
    """The options of the sperm.Params fields other than Sp and mu_a."""
    parser.add_argument("--preset", default=None,
                        help=f"a named reading of an article's unstated choices "
                        f"({', '.join(sorted(PRESETS))}; Params.preset): its fields replace the "
                        f"defaults, --config and the options override it")
    parser.add_argument("--config", help="TOML file with a [params] table (Params.from_toml), "
                        "or with [[body]] tables for several bodies (sperm.config)")
    parser.add_argument("--head-semi-axes", dest="head_semi_axes", metavar="A1,A2,A3",
                        help="semi-axes of the prolate head (units of L), a1 >= a2 = a3")
    defaults = {f.name: f.default for f in dataclasses.fields(Params)}
    for flag, field, text in PARAM_OPTIONS + CHOICE_OPTIONS:
        default = defaults[field]
        if default is not None and field != "mu_a_t0":  # mu_a_t0 says its own default
            text = f"{text} (default {default:g})" if isinstance(default, float) else \
                f"{text} (default {default})"
        parser.add_argument(flag, dest=field, default=None, help=text)


def add_run_options(parser: argparse.ArgumentParser) -> None:
    """Options of the run loop shared by ``run``, ``resume`` and ``sweep``."""
    parser.add_argument("--flush-every", dest="flush_every", default=None,
                        help="records between flushes of the run file to disk")
    parser.add_argument("--no-progress", dest="progress", action="store_false",
                        help="no progress bar")


def option_value(value: Any) -> str:
    """A number or name as a command-line value that parses back to exactly ``value``:
    the shortest form (``0.004``, ``61``, ``sbdf3``), 17 digits only where needed."""
    if isinstance(value, bool | str):
        return str(value)
    if isinstance(value, int) or (float(value).is_integer() and abs(value) < 1e15):
        return str(int(value))
    short = f"{value:g}"
    return short if float(short) == value else repr(float(value))


def option_list(values: Sequence[float]) -> str:
    """Numbers as an explicit ``a,b,c`` list (:func:`option_value` each)."""
    return ",".join(map(option_value, values))


def command_line(program: str, options: Sequence[tuple[str, Any]], params: Params | None,
                 *, skip: Sequence[str] = ()) -> str:
    """The command that remakes a file: ``sperm <program>``, the command's own
    ``options`` ((flag, value), None values left out), then every sperm.Params field but
    Sp, mu_a and ``skip`` as its option (PARAM_OPTIONS, CHOICE_OPTIONS,
    --head-semi-axes), explicit, so that a change of the defaults cannot change what the
    command makes. Stored as the ``command`` attribute of run files, sweep summaries and
    hysteresis loops (docs/dataset.md)."""
    words = ["sperm", program]

    def add(flag: str, value: str) -> None:  # "--mu-a=-1,5820": a value argparse takes
        words.extend([f"{flag}={value}"] if value.startswith("-") else [flag, value])

    for flag, value in options:
        if value is not None:
            add(flag, value if isinstance(value, str) else option_value(value))
    if params is not None:
        fields = params.to_dict()
        for flag, field, _ in PARAM_OPTIONS + CHOICE_OPTIONS:
            if field not in skip and fields.get(field) is not None:
                add(flag, option_value(fields[field]))
        if "head_semi_axes" not in skip:
            add("--head-semi-axes", option_list(params.head_semi_axes))
    return shlex.join(words)


def params_fields(args: argparse.Namespace) -> dict[str, Any]:
    """The Params fields given by ``--preset``, ``--config`` and the options (in
    rising precedence: options win)."""
    from sperm.cli._args import parse_list
    from sperm.config import is_group_config

    fields: dict[str, Any] = {}
    preset = getattr(args, "preset", None)
    if preset is not None:
        if preset not in PRESETS:
            raise ParameterError(f"--preset: {preset!r} is not a known preset; valid names: "
                                 f"{sorted(PRESETS)}")
        fields.update(PRESETS[preset])
    if args.config is not None and not is_group_config(args.config):
        import tomllib

        config = Path(args.config)
        table = tomllib.loads(config.read_text())
        table = table.get("params", table)
        # validated whole, but only the fields the file names replace the preset's
        stored = Params.from_toml(config).to_dict()
        fields.update({name: stored[name] for name in table if name in stored})
    for flag, field, _ in PARAM_OPTIONS:
        value = getattr(args, field, None)
        if value is not None:
            fields[field] = parse_float(value, flag)
    for _, field, _ in CHOICE_OPTIONS:
        value = getattr(args, field, None)
        if value is not None:
            fields[field] = value
    if args.head_semi_axes is not None:
        fields["head_semi_axes"] = parse_list(args.head_semi_axes, "--head-semi-axes")
    return fields


def parse_count(text: str, name: str, lo: int) -> int:
    """An integer >= ``lo`` given on the command line; ValueError naming ``name``."""
    value = parse_float(text, name)
    if not value.is_integer() or value < lo:
        raise ValueError(f"{name} = {text} must be an integer >= {lo}")
    return int(value)


def add_cluster_options(p: argparse.ArgumentParser) -> None:
    """--workers, --scheduler and --retries of the commands that run on dask."""
    p.add_argument("--workers", default="2", help="worker processes of the local cluster")
    p.add_argument("--scheduler", default=None, help="address of a running dask scheduler")
    p.add_argument("--retries", default="2", help="extra attempts of a task that raises")


def cluster_options(args: argparse.Namespace) -> dict:
    """The workers, scheduler and retries keywords of sperm.sweep and hysteresis."""
    return {"workers": parse_count(args.workers, "--workers", 1), "scheduler": args.scheduler,
            "retries": parse_count(args.retries, "--retries", 0)}


def flush_every(args: argparse.Namespace) -> int | None:
    """--flush-every as an int >= 1 (None: the Simulation's default)."""
    return None if args.flush_every is None else parse_count(args.flush_every, "--flush-every", 1)


def add_tau0_option(p: argparse.ArgumentParser) -> None:
    """--tau0: the motor correlation time of the frequencies in Hz (sperm.analyze)."""
    from sperm.analysis.metrics import DEFAULT_TAU0

    p.add_argument("--tau0", default=str(DEFAULT_TAU0),
                   help=f"motor correlation time tau0 in seconds, > 0, of the frequencies in "
                   f"Hz (default {DEFAULT_TAU0}, the article's; the 2019 article: 0.05)")


def tau0_of(args: argparse.Namespace) -> float:
    tau0 = parse_float(args.tau0, "--tau0")
    if tau0 <= 0:
        raise ParameterError(f"--tau0 = {args.tau0} must be > 0 (seconds)")
    return tau0


def t_end_of(args: argparse.Namespace) -> float:
    t_end = parse_float(args.t_end, "--t-end")
    if t_end <= 0:
        raise ValueError(f"--t-end = {args.t_end} must be > 0 (units of tau0)")
    return t_end


def resume_hint(path: Path, t_end: float) -> str:
    """The exact command that continues the run file ``path`` to ``t_end``."""
    return f"sperm resume {shlex.quote(str(path))} --t-end {t_end:.17g}"


def run_guarded(command: str, path: Path, t_end: float, go) -> int:
    """Call ``go(stop)`` (which runs the simulation, checking ``stop`` after every
    step); report interruption and blow-up.

    Ctrl-C / SIGTERM: the run loop has flushed and closed the file; print what it
    holds and the resume command, return 128 + signal. SimulationError (NaN
    guard): print it and what was saved, return 1.
    """
    from sperm.io import run_progress
    from sperm.simulation import SimulationError

    def holds() -> str:
        try:
            n, t = run_progress(path)
        except (OSError, ValueError):
            return f"{path} could not be read"
        return f"{path} holds {n} records" + (f" up to t = {t:g}" if n else "")

    start = time.perf_counter()
    try:
        with interruptible() as stop:
            go(stop)
    except KeyboardInterrupt:
        signum = stop() or signal.SIGINT
        print(f"sperm {command}: interrupted by {signal.Signals(signum).name}; {holds()}.\n"
              f"continue it with:\n  {resume_hint(path, t_end)}", file=sys.stderr)
        return 128 + signum
    except SimulationError as err:
        print(f"sperm {command}: error: {err}; {holds()}", file=sys.stderr)
        return 1
    wall = time.perf_counter() - start
    print(f"{holds()} (run of {wall:.1f} s)")
    return 0


def add_parser(subparsers) -> None:
    """Register ``sperm run`` (see sperm.cli)."""
    p = subparsers.add_parser(
        "run", help="simulate one swimmer, writing its run file",
        description="Simulate the swimmer (docs/model.md) and write the run file (netCDF, "
        "docs/dataset.md) as it goes. Ctrl-C stops cleanly; sperm resume continues.",
    )
    p.add_argument("--Sp", default=None, help="sperm number Sp, > 0")
    p.add_argument("--mu-a", dest="mu_a", default=None, help="activity mu_a, >= 0")
    p.add_argument("--t-end", dest="t_end", required=True, help="end time (units of tau0)")
    p.add_argument("-o", "--output", required=True, help="run file to write (netCDF)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    p.add_argument("--from", dest="origin", default=None, metavar="FILE[:TIME]",
                   help="start from the record at TIME (default: the last) of a run file, "
                   "whose parameters are then the defaults (in place of those shown below); "
                   "the clock continues from TIME")
    several = p.add_argument_group(
        "several bodies in one fluid (docs/model.md §16): --config with [[body]] tables "
        "(sperm.config), or --pair; the parameter options are every body's")
    several.add_argument("--pair", default=None, metavar="D",
                         help="two bodies side by side, bases at y = -D/2 and +D/2, D > 0")
    several.add_argument("--mirror", action="store_true",
                         help="with --pair: the second body the mirror image of the first "
                         "(an antiphase start)")
    several.add_argument("--t-on", dest="t_on", default=None,
                         help="with --pair or --config: the interactions start at T_ON >= 0 "
                         "(each body beats alone before; default 0, or the file's)")
    add_param_options(p)
    add_run_options(p)
    p.set_defaults(func=run)


def group_of(args: argparse.Namespace, fields: dict[str, Any]):
    """The GroupParams of --config or --pair (with --mirror, --t-on), or None for one body."""
    from sperm.config import group_from_config, is_group_config, pair

    config = args.config if args.config is not None and is_group_config(args.config) else None
    if config is not None and args.pair is not None:
        raise ValueError("give --config with [[body]] tables or --pair, not both")
    if config is None and args.pair is None:
        for flag, given in (("--mirror", args.mirror), ("--t-on", args.t_on is not None)):
            if given:
                raise ValueError(f"{flag} needs --pair or --config")
        return None
    if args.origin is not None:
        raise ValueError("--from starts one body; a body of --config starts from a record "
                         "with its own from = FILE, time = TIME")
    t_on = None if args.t_on is None else parse_float(args.t_on, "--t-on")
    if args.pair is not None:
        return pair(Params.from_dict(fields), parse_float(args.pair, "--pair"),
                    mirror=args.mirror, t_on=0.0 if t_on is None else t_on)
    if args.mirror:
        raise ValueError("--mirror is for --pair; in --config give mirror = true to a body")
    group = group_from_config(config, fields)
    if t_on is not None:
        from sperm.group import GroupParams

        group = GroupParams(group.bodies, t_on, group.contact)
    return group


def run(args: argparse.Namespace) -> int:
    """Check everything, then run; the file is created only once the input is valid."""
    from sperm.io import check_disk_space, state_at

    state = None
    fields: dict[str, Any] = {}
    if args.origin is not None:
        state = state_at(*parse_origin(args.origin))
        fields.update(state.params.to_dict())
    given = params_fields(args)
    fields.update(given)
    if state is not None and "mu_a_rate" in given:
        # a new time law of mu_a from the record on starts at its time and activity
        fields["mu_a"] = state.params.mu_a_at(state.time)
        fields["mu_a_t0"] = given.get("mu_a_t0", state.time)
    if fields.get("mu_a_rate", 0.0) == 0.0:  # no ramp (--mu-a-rate 0 ends one of --from)
        for name in ("mu_a_end", "mu_a_t0"):
            if name not in given:
                fields.pop(name, None)
    for flag, field in (("--Sp", "Sp"), ("--mu-a", "mu_a")):
        if getattr(args, field) is not None:
            fields[field] = parse_float(getattr(args, field), flag)
    group = group_of(args, fields)
    params = Params.from_dict(fields) if group is None else group
    t_end = t_end_of(args)
    start = 0.0 if state is None else state.time
    if t_end <= start:
        raise ValueError(f"--t-end = {args.t_end} must be after the start t = {start:.12g} "
                         f"of --from {args.origin}")
    every = flush_every(args)
    path = Path(args.output)
    if path.exists() and not args.overwrite:
        raise FileExistsError(f"{path} exists; pass --overwrite to replace it")
    if state is not None and path.resolve() == state.path.resolve():
        raise ValueError(f"-o {path} is the --from file; continue a run in place with "
                         f"sperm resume, or write elsewhere")
    kw = {} if every is None else {"flush_every": every}
    if group is None:
        check_disk_space(path, params, t_end - start)
        from sperm.simulation import Simulation

        origin = None if state is None else f"{state.path}:{option_value(state.time)}"
        command = command_line("run", [("--from", origin), ("--Sp", params.Sp),
                                       ("--mu-a", params.mu_a), ("--t-end", t_end),
                                       ("-o", str(path))], params)
        sim = Simulation(params, output=path, overwrite=args.overwrite, progress=args.progress,
                         initial=state, attrs={"command": command}, **kw)
    else:
        for body in group.bodies:
            check_disk_space(path, body.params, t_end - start)
        from sperm.group_run import GroupSimulation

        sim = GroupSimulation(group, output=path, overwrite=args.overwrite,
                              progress=args.progress, **kw)
    return run_guarded("run", path, t_end, lambda stop: sim.run(t_end, stop).close())
