"""``sperm analyze run.nc [--json] [--tau0 S] [--transient T] [--track P]``: a run's metrics.

Prints the paper's beat metrics (docs/model.md §10) of a run file: a readable
summary, or with ``--json`` one JSON object (NaN written as null).
"""

from __future__ import annotations

import json
import math

from sperm.analysis.beat import TRACKED_POINTS
from sperm.analysis.metrics import DEFAULT_TAU0, analyze
from sperm.cli._args import jsonable, report

#: (key, label, format) of the readable summary
_LINES = (
    ("period", "period T", "{:.6g} tau0"),
    ("frequency", "frequency f", "{:.6g} / tau0"),
    ("frequency_hz", "frequency", "{:.4g} Hz"),
    ("dominant_frequency_hz", "fast beat", "{:.4g} Hz"),
    ("n_beats", "whole beats analysed", "{:d}"),
    ("t_start", "from time", "{:.6g} tau0"),
    ("amplitude", "amplitude A", "{:.5g} L"),
    ("speed", "mean speed v_h", "{:.5g} L / tau0"),
    ("wave_direction", "wave", "{}"),
    ("wave_number", "wave number", "{:.4g} rad / L"),
    ("mode", "swimming mode", "{:.0f}"),
    ("concavity", "concavity", "{:.4g}"),
    ("head_rotation", "head rotation", "{:.4g} rad"),
    ("pca_variance", "PCA variance (2 modes)", "{:.4f}"),
    ("efficiency", "efficiency eta_swim", "{:.4g}"),
    ("energy_residual", "energy residual", "{:.3g}"),
)


def to_json(metrics: dict) -> str:
    """The metrics as one JSON object: NaN -> null, the mode as an integer."""
    out = jsonable(metrics)
    if out.get("mode") is not None:
        out["mode"] = int(out["mode"])
    return json.dumps(out, indent=2)


def summary_text(path: str, metrics: dict) -> str:
    """A readable summary of the metrics."""
    lines = [f"{path}: tau0 = {metrics['tau0'] * 1e3:g} ms for Hz, path of the "
             f"{metrics.get('track', TRACKED_POINTS[0])}"]
    if not math.isfinite(metrics["period"]):
        lines.append(f"  not oscillating ({metrics['reason']})")
        return "\n".join(lines)
    lines.append(f"  {'beat':<24} {metrics['reason']}")
    for key, label, fmt in _LINES:
        value = metrics[key]
        undefined = isinstance(value, float) and not math.isfinite(value)
        text = "undefined" if undefined else fmt.format(value)
        lines.append(f"  {label:<24} {text}")
    return "\n".join(lines)


def _run(args) -> int:
    metrics = analyze(args.run, tau0=args.tau0, transient=args.transient, track=args.track)
    return report(args, metrics, to_json, summary_text)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "analyze",
        help="beat metrics of a run: period, amplitude, speed, mode, PCA, efficiency",
        description="The paper's metrics of a run file over whole beats after the "
        "transient (docs/model.md section 10).",
    )
    p.add_argument("run", help="run file (netCDF)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--tau0", type=float, default=DEFAULT_TAU0,
        help=f"motor correlation time in seconds for the frequency in Hz (default {DEFAULT_TAU0})",
    )
    p.add_argument(
        "--transient", type=float, default=None,
        help="time (units of tau0) discarded at the start (default: automatic, when the "
        "amplitude envelope has settled)",
    )
    p.add_argument(
        "--track", choices=TRACKED_POINTS, default=TRACKED_POINTS[0],
        help="point whose path gives amplitude, speed and concavity (default junction, the "
        "article's head trajectory; tip for a tethered filament, whose junction does not "
        "move; the mode is always read from the junction)",
    )
    p.set_defaults(func=_run)
