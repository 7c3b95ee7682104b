"""``sperm stability``: linear stability of the straight swimmer (docs/model.md §9).

sperm stability --Sp 8 --mu-a 500:15000:100 [--json]
    dominant eigenvalue sigma per (Sp, mu_a): Sp, mu_a, sigma_real, sigma_imag
sperm stability --thresholds --Sp 1:12:1 [--json]
    Hopf and second thresholds per Sp: Sp, mua_hopf, mua_second, omega_hopf
    (null where not found in [0, --mu-a-max])

The head (free base) is the prolate spheroid of Params.head_semi_axes unless
--head-semi-axes a1,a2[,a2] or --head-radius R (a sphere; 0: no head) is given.
"""

from __future__ import annotations

import argparse
import json

from sperm.analysis import stability as linear
from sperm.analysis.head_spec import HEAD_SIZE_MAX, HeadSpec
from sperm.analysis.linearised import N_CHEB, LinearisedSwimmer
from sperm.cli._args import parse_float, parse_list
from sperm.params import ParameterError, Params

#: model options: (flag, Params field); defaults are those of sperm.Params
_MODEL_OPTIONS = (
    ("--mu", "mu"),
    ("--zeta", "zeta"),
    ("--eta", "eta"),
    ("--fbar", "fbar"),
    ("--D", "D"),
    ("--epsilon", "epsilon"),
)


def add_parser(subparsers) -> None:
    """Register ``sperm stability`` (see sperm.cli)."""
    p = subparsers.add_parser(
        "stability",
        help="linear stability of the straight swimmer (spectrum, Hopf thresholds)",
        description="Dominant eigenvalue of the straight swimmer linearised with local drag "
        "and a prolate spheroidal head attached at its pole (paper section III A and "
        "Appendix), or the Hopf and second thresholds in "
        "mu_a. Lists are a,b,c or start:stop:step (stop included when on the grid).",
    )
    p.add_argument("--Sp", required=True, help="sperm number(s), > 0")
    p.add_argument("--mu-a", dest="mu_a", help="activity value(s), >= 0 (not with --thresholds)")
    p.add_argument("--thresholds", action="store_true", help="find mua_hopf, mua_second per Sp")
    p.add_argument(
        "--mu-a-max",
        dest="mu_a_max",
        default=str(linear.MU_A_MAX),
        help=f"upper end of the threshold search (default {linear.MU_A_MAX:g})",
    )
    p.add_argument(
        "--head-radius",
        dest="head_radius",
        default=None,
        help="a spherical head of this radius in units of L, in [0, 1] (0: no head); "
        "free base only; not with --head-semi-axes",
    )
    p.add_argument(
        "--head-semi-axes",
        dest="head_semi_axes",
        default=None,
        help="prolate spheroidal head a1,a2[,a2] in units of L, 0 < a2 <= a1 <= "
        f"{HEAD_SIZE_MAX:g}, attached at its pole (default Params.head_semi_axes "
        f"= {','.join(f'{a:g}' for a in Params(Sp=1.0, mu_a=0.0).head_semi_axes)})",
    )
    p.add_argument(
        "--head-friction",
        dest="head_friction",
        default="exact",
        help="rotational friction of the head: exact | article (closed form, Eq. (A11)) "
        "(default exact)",
    )
    p.add_argument("--base", default="free", help="free | clamped | hinged (default free)")
    p.add_argument(
        "--n-cheb",
        dest="n_cheb",
        default=str(N_CHEB),
        help=f"Chebyshev collocation points (default {N_CHEB})",
    )
    for flag, field in _MODEL_OPTIONS:
        p.add_argument(flag, dest=field, default=None, help=f"model parameter {field} (Params)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)


def _integer(text: str, name: str) -> int:
    value = parse_float(text, name)
    if not value.is_integer():
        raise ParameterError(f"{name}: {text!r} must be an integer")
    return int(value)


def _head(args: argparse.Namespace) -> HeadSpec:
    """The HeadSpec of --base, --head-radius, --head-semi-axes and --head-friction."""
    if args.head_radius is not None:
        if args.head_semi_axes is not None:
            raise ParameterError("give --head-radius (a sphere) or --head-semi-axes, not both")
        radius = parse_float(args.head_radius, "--head-radius")
        return HeadSpec.sphere(radius, base=args.base, friction=args.head_friction)
    axes = None
    if args.head_semi_axes is not None:
        axes = parse_list(args.head_semi_axes, "--head-semi-axes")
        if len(axes) not in (2, 3):
            raise ParameterError(
                f"--head-semi-axes: {args.head_semi_axes!r} must be a1,a2 or a1,a2,a2"
            )
    return HeadSpec(args.base, axes, args.head_friction)


def run(args: argparse.Namespace) -> int:
    """Compute and print the dominant eigenvalues or the thresholds."""
    sp_values = parse_list(args.Sp, "--Sp")
    model = {
        field: parse_float(getattr(args, field), flag)
        for flag, field in _MODEL_OPTIONS
        if getattr(args, field) is not None
    }
    head = _head(args)
    n_cheb = _integer(args.n_cheb, "--n-cheb")
    if args.thresholds:
        if args.mu_a is not None:
            raise ParameterError("--mu-a is not used with --thresholds (see --mu-a-max)")
        mu_a_max = parse_float(args.mu_a_max, "--mu-a-max")
        rows = [
            linear.thresholds(
                Params(Sp=sp, mu_a=0.0, **model), head, n_cheb, mu_a_max
            ).to_dict()
            for sp in sp_values
        ]
        columns = ("Sp", "mua_hopf", "mua_second", "omega_hopf")
    else:
        if args.mu_a is None:
            raise ParameterError("--mu-a is required unless --thresholds is given")
        mu_values = parse_list(args.mu_a, "--mu-a")
        rows = []
        for sp in sp_values:
            problem = LinearisedSwimmer(Params(Sp=sp, mu_a=mu_values[0], **model), head, n_cheb)
            for mu_a in mu_values:
                sigma = problem.dominant(mu_a)
                rows.append(
                    {"Sp": sp, "mu_a": mu_a, "sigma_real": sigma.real, "sigma_imag": sigma.imag}
                )
        columns = ("Sp", "mu_a", "sigma_real", "sigma_imag")
    if args.json:
        print(json.dumps(rows))
    else:
        print("  ".join(f"{c:>14}" for c in columns))
        for row in rows:
            print(
                "  ".join(
                    "{:>14}".format("-" if row[c] is None else f"{row[c]:.8g}") for c in columns
                )
            )
    return 0
