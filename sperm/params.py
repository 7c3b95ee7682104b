"""Model and numerical parameters of a run: one frozen dataclass.

Every quantity is dimensionless as in the paper (docs/model.md, section 1):
lengths by the flagellum length L, time by the motor correlation time
tau0 = 1/(eps0 + pi0), contact forces by B/L^2. The defaults and why they were
chosen are in docs/model.md (§1 and, for D and the head, §15); every field is
written into the attributes
of each run file, and a run can be reproduced from them alone.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from flowviz.runfile import checks
from flowviz.stokes.mesh import HEAD_MESH_SIZES
from flowviz.stokes.rules import HEAD_RULE, RULE_DEGREES

BASE_CONDITIONS = ("free", "clamped")
#: default local error tolerance of the adaptive time steps (docs/model.md §8.6)
TOL_DEFAULT = 4e-4
#: default time-stepping scheme and largest step (units tau0): SBDF3 at the cap
#: 2.5e-3 keeps period, amplitude and speed within 0.5 % of tol / 10 (docs/model.md §8.7;
#: the studies: docs/notes/2026-12-23-sbdf3.md, 2026-12-23-cap-2.5e-3-and-compiled-calls.md)
SCHEME_DEFAULT = "sbdf3"
DT_DEFAULT = 2.5e-3
#: default regular triangle rule (flowviz.stokes.rules.RULE_DEGREES) of the head's single
#: layer at the flagellum in the time step's disturbance velocity u^d (docs/model.md §7.4):
#: 3 points of degree 2 instead of HEAD_RULE's 7, within 4e-5 of max |u^d| of it at a
#: beating shape; a beat 3-7 % cheaper (measured side by side)
DISTURBANCE_RULE_DEFAULT = "strang3"
#: default steps dt between records: a record every 0.02 tau0, about 150 per beat
SAVE_EVERY_DEFAULT = 8
#: default largest time between evaluations of the disturbance velocity u^d (units
#: tau0): the multirate lag of docs/model.md §8.7 (0 evaluates it after every step)
LAG_INTERVAL_DEFAULT = 1e-2
#: default tolerance of the adaptive lag intervals (relative extrapolation error of u^d,
#: docs/model.md §8.7; 0: every interval lag_interval)
LAG_TOL_DEFAULT = 0.2
#: default motor diffusivity (units L^2 / tau0): a third of the 1e-2 that removes the
#: second swimming mode, the largest of the values studied that keeps it (docs/model.md §15)
D_DEFAULT = 3.33e-3
#: default head semi-axes (units of L): R_h = 2 and l_h = 0.2 L, the head the published
#: article draws (its Fig. 3) and a 6 um head on a 30 um flagellum (docs/model.md §15)
HEAD_SEMI_AXES_DEFAULT = (0.1, 0.05, 0.05)
HYDRODYNAMICS = ("nonlocal", "local")
#: named readings of what an article leaves unstated: model fields that replace the
#: defaults (:meth:`Params.preset`); the evidence for each in docs/validation.md and
#: docs/notes/2026-12-24-calibration-li2023.md
PRESETS: dict[str, dict[str, Any]] = {
    # Li et al., Phys. Rev. Fluids 8, 113102 (2023): the duty ratio (unstated), nexin
    # stiffness, zeta and head that bring the package's beats at Sp = 4 closest to the
    # article's Figs. 6a-c (amplitude, frequency, speed), a least-squares fit in (eta, mu,
    # zeta) with the head 0.3 x 0.15 L (standard errors 0.013, 11, 0.039): RMS errors
    # 0.19 / 0.15 / 0.39 against the defaults' 0.40 / 0.25 / 0.75 (docs/validation.md)
    "li2023": {"eta": 0.126, "mu": 87.0, "zeta": 0.644,
               "head_semi_axes": (0.15, 0.075, 0.075)},
}


_FLOAT_FIELDS = ("Sp", "mu_a", "mu", "zeta", "eta", "fbar", "D", "Lambda", "epsilon", "dt", "tol",
                 "lag_interval", "lag_tol",
                 "perturbation", "mu_a_rate", "mu_a_t0")

_INT_FIELDS = ("Nf", "Nh", "save_every", "seed", "noise_seed")


class ParameterError(ValueError):
    """A parameter outside its valid range. The message names the parameter."""


@dataclass(frozen=True)
class Params:
    """Every model and numerical parameter of a swimmer run.

    Frozen and validated (ParameterError names a bad field and its range); TOML in and
    out (:meth:`to_toml`, :meth:`from_toml`) and written into every run file's
    attributes. The fields are, in order: the model (the article's dimensionless
    governing equations; docs/model.md §1, §4-§7) from Sp to head_semi_axes, the
    numerics (docs/model.md, section 5) from Nf to perturbation, and a slow ramp of the
    activity in time (:meth:`mu_a_at`; off by default) from mu_a_rate to mu_a_t0.

    Parameters
    ----------
    Sp : float
        Sperm number Sp = L (8 pi nu xi_perp / (B tau0))^(1/4), > 0. Required.
    mu_a : float
        Activity mu_a = a rho f0 L^2 / B, >= 0. Required. With a ramp, the
        activity until mu_a_t0 (see :meth:`mu_a_at`).
    mu : float
        Nexin stiffness mu = K a^2 L^2 / B, >= 0. Default 100.
    zeta : float
        zeta = a / (v0 tau0), > 0. Default 0.4.
    eta : float
        Duty ratio eta = pi0 / (eps0 + pi0), in (0, 1). Default 0.14.
    fbar : float
        fbar = f0 / fc, >= 0. Default 2.
    D : float
        Motor diffusivity in units of L^2 / tau0, >= 0. Default D_DEFAULT = 3.33e-3
        (docs/model.md §15: it regularises the motor fronts and keeps both
        swimming modes; 0 is the paper's Eq. (16) without diffusion).
    Lambda : float
        Strength of the biochemical noise in the motor kinetics (units of L / tau0),
        >= 0: each n_pm gains an independent white noise xi_pm(s, t) with <xi xi'> =
        2 Lambda delta(s - s') delta(t - t') (Chakrabarti & Saintillan, PRL 123,
        208101 (2019), Eq. (6); docs/model.md §5.4). Default 0, the deterministic
        kinetics. Lambda > 0 needs fixed steps, tol = 0 (docs/model.md §8.8).
    epsilon : float
        Slenderness a / L, in (0, 0.1]. Sets c = ln(eps^2 e), xi_perp = 1/(2 - c),
        xi_par = -1/(2 c). Default 0.005.
    head_semi_axes : tuple of 3 floats
        Semi-axes (a1 >= a2 = a3) of the prolate spheroidal head, in units of L,
        major axis along the flagellum. Default HEAD_SEMI_AXES_DEFAULT =
        (0.1, 0.05, 0.05): aspect ratio R_h = 2 (published table), length 0.2 L.
    Nf : int
        Flagellum grid points, ds = 1/(Nf - 1), >= 11. Default 101.
    Nh : int
        Head boundary elements, one of HEAD_MESH_SIZES (flowviz.stokes.mesh). Default 320.
    dt : float
        Time step in units of tau0, in (0, 0.1]: the step (tol = 0) or the
        largest step (tol > 0). Default DT_DEFAULT = 2.5e-3.
    tol : float
        Local error tolerance of the adaptive steps (docs/model.md §8.6), in
        [0, 0.1]; 0 for fixed steps dt. Default TOL_DEFAULT.
    lag_interval : float
        Largest time between evaluations of the disturbance velocity u^d = K[f] +
        H[f_h] and of the head's border-row sums (units of tau0), in [0, 0.1]: in
        between, the steps extrapolate both in time from their last evaluations
        (docs/model.md §8.7); 0 evaluates u^d after every step, the paper's lag,
        and the border sums at every step. Default LAG_INTERVAL_DEFAULT.
    lag_tol : float
        Tolerance of the adaptive lag intervals, in [0, 1]: each evaluation of u^d
        sets the time to the next one so that the extrapolation's relative error,
        max |u^d - extrapolated| / max |u^d|, stays near lag_tol (docs/model.md
        §8.7, Eq. (8.5) of sperm.steppers); 0 for fixed intervals lag_interval.
        Default LAG_TOL_DEFAULT.
    save_every : int
        Records are saved every save_every * dt of time (every save_every
        steps when tol = 0), >= 1. Default SAVE_EVERY_DEFAULT = 8 (with dt
        = DT_DEFAULT, a record every 0.02 tau0).
    base : str
        "free" (swimming cell with head) or "clamped" (tethered filament, no
        head). Default "free".
    hydrodynamics : str
        "nonlocal" (slender-body operator K and head disturbance H) or "local"
        (resistive force theory only). Default "nonlocal".
    scheme : str
        Time-stepping scheme, a name registered in sperm.steppers ("sbdf1",
        "sbdf2", "sbdf3"). Default SCHEME_DEFAULT = "sbdf3".
    disturbance_rule : str
        Regular triangle rule of the head's single layer at the flagellum in the
        disturbance velocity u^d, a name of flowviz.stokes.rules.RULE_DEGREES (the near
        elements take the near rules whatever it is; docs/model.md §7.4). Default
        DISTURBANCE_RULE_DEFAULT = "strang3"; "radon7" is the head's own rule
        (flowviz.stokes.rules.HEAD_RULE); a file without the field reads as "radon7".
    seed : int
        Seed of the initial random perturbation, >= 0. Default 0.
    noise_seed : int
        Seed of the generator of the motors' noise (Lambda > 0), >= 0; its own stream,
        so that the noise can be varied with the start kept. Default 0.
    perturbation : float
        Amplitude of the initial perturbation of phi and n_pm, >= 0. Default 1e-3.
    mu_a_rate : float
        d mu_a / dt from mu_a_t0 on, per tau0, finite; 0 (default) for a constant mu_a.
    mu_a_end : float or None
        The activity at which the ramp stops and stays, >= 0, on the side of mu_a
        the rate goes to; required with mu_a_rate != 0, None (default) without.
    mu_a_t0 : float
        Time at which the ramp starts (units of tau0), >= 0. Default 0.

    Examples
    --------
    The paper's instantaneous-flow case on a coarse grid, and a field changed:

    >>> import sperm
    >>> p = sperm.Params(Sp=5, mu_a=8000, Nf=21, Nh=80)
    >>> p.Nf, p.head_semi_axes
    (21, (0.1, 0.05, 0.05))
    >>> p.replace(mu_a=9000).mu_a
    9000.0
    >>> sperm.Params(Sp=-1, mu_a=8000)
    Traceback (most recent call last):
    ...
    sperm.params.ParameterError: Sp = -1.0 is outside its valid range (0, inf)
    """

    Sp: float
    mu_a: float
    mu: float = 100.0
    zeta: float = 0.4
    eta: float = 0.14
    fbar: float = 2.0
    D: float = D_DEFAULT
    Lambda: float = 0.0
    epsilon: float = 0.005
    head_semi_axes: tuple[float, float, float] = HEAD_SEMI_AXES_DEFAULT
    Nf: int = 101
    Nh: int = 320
    dt: float = DT_DEFAULT
    tol: float = TOL_DEFAULT
    lag_interval: float = LAG_INTERVAL_DEFAULT
    lag_tol: float = LAG_TOL_DEFAULT
    save_every: int = SAVE_EVERY_DEFAULT
    base: str = "free"
    hydrodynamics: str = "nonlocal"
    scheme: str = SCHEME_DEFAULT
    disturbance_rule: str = DISTURBANCE_RULE_DEFAULT
    seed: int = 0
    noise_seed: int = 0
    perturbation: float = 1e-3
    mu_a_rate: float = 0.0
    mu_a_end: float | None = None
    mu_a_t0: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "head_semi_axes", checks.semi_axes(
            "head_semi_axes", self.head_semi_axes, prolate=True, error=ParameterError))
        for name in _INT_FIELDS:
            value = getattr(self, name)
            if checks.is_integer(value):
                object.__setattr__(self, name, int(value))  # numpy integers too
            elif isinstance(value, float) and value.is_integer():
                object.__setattr__(self, name, int(value))
        for name in _FLOAT_FIELDS:
            value = getattr(self, name)
            if checks.is_number(value):
                object.__setattr__(self, name, float(value))  # ints, numpy floats
        if checks.is_number(self.mu_a_end):
            object.__setattr__(self, "mu_a_end", float(self.mu_a_end))
        self.validate()

    # -- validation -----------------------------------------------------
    def validate(self) -> None:
        """Raise ParameterError naming the first parameter outside its range."""

        def number(name: str, lo: float, hi: float, lo_open: bool, hi_open: bool = False):
            checks.number(name, getattr(self, name), lo, hi, lo_open=lo_open, hi_open=hi_open,
                          error=ParameterError)

        inf = math.inf
        number("Sp", 0.0, inf, lo_open=True, hi_open=True)
        number("mu_a", 0.0, inf, lo_open=False, hi_open=True)
        number("mu", 0.0, inf, lo_open=False, hi_open=True)
        number("zeta", 0.0, inf, lo_open=True, hi_open=True)
        number("eta", 0.0, 1.0, lo_open=True, hi_open=True)
        number("fbar", 0.0, inf, lo_open=False, hi_open=True)
        number("D", 0.0, inf, lo_open=False, hi_open=True)
        number("Lambda", 0.0, inf, lo_open=False, hi_open=True)
        number("epsilon", 0.0, 0.1, lo_open=True)
        number("dt", 0.0, 0.1, lo_open=True)
        number("tol", 0.0, 0.1, lo_open=False)
        number("lag_interval", 0.0, 0.1, lo_open=False)
        number("lag_tol", 0.0, 1.0, lo_open=False)
        number("perturbation", 0.0, inf, lo_open=False, hi_open=True)
        for name, lo in (("Nf", 11), ("save_every", 1), ("seed", 0), ("noise_seed", 0)):
            checks.integer(name, getattr(self, name), lo, error=ParameterError)
        if self.Lambda > 0.0 and self.tol > 0.0:
            raise ParameterError(
                f"Lambda = {self.Lambda!r} > 0 needs fixed steps, tol = 0 (got tol = "
                f"{self.tol!r}): the adaptive steps' error estimate and rejections are not "
                f"defined for the noise's increments (docs/model.md §8.8)"
            )
        if self.Nh not in HEAD_MESH_SIZES:
            raise ParameterError(
                f"Nh = {self.Nh!r} is not an offered head mesh size {HEAD_MESH_SIZES}"
            )
        checks.semi_axes("head_semi_axes", self.head_semi_axes, prolate=True,
                         error=ParameterError)
        checks.choice("base", self.base, BASE_CONDITIONS, error=ParameterError)
        checks.choice("hydrodynamics", self.hydrodynamics, HYDRODYNAMICS, error=ParameterError)
        if not isinstance(self.scheme, str) or not self.scheme:
            raise ParameterError(f"scheme = {self.scheme!r} must be a scheme name")
        checks.choice("disturbance_rule", self.disturbance_rule, tuple(RULE_DEGREES),
                      error=ParameterError)
        self._validate_ramp()

    def _validate_ramp(self) -> None:
        """The ramp fields: a finite rate, an end on its side, a start time >= 0."""
        rate, end = self.mu_a_rate, self.mu_a_end
        checks.number("mu_a_rate", rate, error=ParameterError)
        checks.number("mu_a_t0", self.mu_a_t0, 0.0, error=ParameterError)
        if rate == 0.0:
            if end is not None:
                raise ParameterError(
                    f"mu_a_end = {end!r} needs a ramp: give mu_a_rate != 0 (d mu_a/dt per "
                    f"tau0), or leave mu_a_end unset"
                )
            return
        if end is None:
            raise ParameterError(
                f"mu_a_rate = {rate!r} needs mu_a_end, the activity at which the ramp stops"
            )
        checks.number("mu_a_end", end, 0.0, error=ParameterError)
        if (end - self.mu_a) * rate <= 0.0:
            side = "above" if rate > 0 else "below"
            raise ParameterError(
                f"mu_a_end = {end!r} must lie {side} mu_a = {self.mu_a!r} for mu_a_rate = "
                f"{rate!r} (the ramp goes from mu_a to mu_a_end)"
            )

    # -- the activity in time ---------------------------------------------
    def mu_a_at(self, t: float) -> float:
        """The activity in force at time t (units of tau0).

        mu_a(t) = mu_a + mu_a_rate max(t - mu_a_t0, 0), clipped at mu_a_end:
        mu_a until mu_a_t0, then linear in time until it reaches mu_a_end, then
        mu_a_end. Exactly mu_a when mu_a_rate = 0.
        """
        rate = self.mu_a_rate
        if rate == 0.0:
            return self.mu_a
        value = self.mu_a + rate * max(float(t) - self.mu_a_t0, 0.0)
        return min(value, self.mu_a_end) if rate > 0.0 else max(value, self.mu_a_end)

    def at_time(self, t: float) -> Params:
        """These parameters with the activity frozen at mu_a_at(t) (no ramp): ``self``
        itself without a ramp."""
        if self.mu_a_rate == 0.0:
            return self
        return self.replace(mu_a=self.mu_a_at(t), mu_a_rate=0.0, mu_a_end=None, mu_a_t0=0.0)

    # -- derived quantities ----------------------------------------------
    @property
    def c(self) -> float:
        """c = ln(epsilon^2 e) < 0 (paper, after the local operator L)."""
        return math.log(self.epsilon**2 * math.e)

    @property
    def xi_perp(self) -> float:
        """Normal resistance coefficient xi_perp = 1/(2 - c) (dimensionless)."""
        return 1.0 / (2.0 - self.c)

    @property
    def xi_par(self) -> float:
        """Tangential resistance coefficient xi_par = -1/(2 c) (dimensionless)."""
        return -1.0 / (2.0 * self.c)

    @property
    def ds(self) -> float:
        """Grid spacing 1/(Nf - 1)."""
        return 1.0 / (self.Nf - 1)

    @property
    def n0(self) -> float:
        """Bound fraction of the quiescent state, n0 = eta / (eta + (1 - eta) e^fbar)."""
        return self.eta / (self.eta + (1.0 - self.eta) * math.exp(self.fbar))

    # -- presets ----------------------------------------------------------
    @classmethod
    def preset(cls, name: str, **fields: Any) -> Params:
        """Params of the named reading ``name`` (a key of PRESETS), ``fields`` overriding it.

        ``Params.preset("li2023", Sp=4, mu_a=6000)`` is Params(Sp=4, mu_a=6000) with
        the model fields the published article's figures imply (PRESETS["li2023"]);
        any field given explicitly wins over the preset's. Raises ParameterError for
        an unknown name.

        >>> p = Params.preset("li2023", Sp=4, mu_a=6000)
        >>> p.eta, p.mu, p.zeta, p.head_semi_axes
        (0.126, 87.0, 0.644, (0.15, 0.075, 0.075))
        >>> Params.preset("li2023", Sp=4, mu_a=6000, eta=0.14).eta
        0.14
        """
        if name not in PRESETS:
            raise ParameterError(
                f"preset = {name!r} is not a known preset; valid names: {sorted(PRESETS)}"
            )
        return cls.from_dict({**PRESETS[name], **fields})

    # -- conversion -------------------------------------------------------
    def replace(self, **changes: Any) -> Params:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of the fields (tuples as lists), for TOML and attributes; a field
        that is None (mu_a_end without a ramp) is left out, as TOML and netCDF have no
        null (from_dict gives it its default back)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if value is not None:
                out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Params:
        """Build from a dict; unknown keys raise ParameterError naming them."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ParameterError(f"unknown parameter(s) {unknown}; valid names: {sorted(names)}")
        missing = [n for n in ("Sp", "mu_a") if n not in data]
        if missing:
            raise ParameterError(f"missing required parameter(s) {missing}")
        kwargs = dict(data)
        if "head_semi_axes" in kwargs:
            kwargs["head_semi_axes"] = tuple(kwargs["head_semi_axes"])
        return cls(**kwargs)

    def to_toml(self, path: str | Path | None = None) -> str:
        """TOML text of the parameters; written to ``path`` if given."""
        import tomli_w

        text = tomli_w.dumps({"params": self.to_dict()})
        if path is not None:
            Path(path).write_text(text)
        return text

    @classmethod
    def from_toml(cls, path_or_text: str | Path) -> Params:
        """Read parameters from a TOML file (or TOML text) with a [params] table."""
        given = str(path_or_text)
        # TOML text has a newline or no .toml file behind it; os.path.isfile (unlike
        # Path.exists) is False, not an OSError, for a long text
        is_path = isinstance(path_or_text, Path) or (
            "\n" not in given and (given.endswith(".toml") or os.path.isfile(given))
        )
        text = Path(given).read_text() if is_path else given
        data = tomllib.loads(text)
        return cls.from_dict(data.get("params", data))

    def to_attrs(self) -> dict[str, Any]:
        """netCDF-safe attributes: every field plus xi_perp, xi_par, n0."""
        attrs = self.to_dict()
        attrs.update(xi_perp=self.xi_perp, xi_par=self.xi_par, c=self.c, n0=self.n0)
        return attrs

    @classmethod
    def from_attrs(cls, attrs: dict[str, Any]) -> Params:
        """Inverse of to_attrs (derived entries ignored)."""
        names = {f.name for f in fields(cls)}
        data: dict[str, Any] = {}
        for key in names & set(attrs):
            value = attrs[key]
            if hasattr(value, "tolist"):
                value = value.tolist()
            data[key] = value
        for key in _INT_FIELDS:
            if key in data:
                data[key] = int(data[key])
        if "tol" in data and "lag_interval" not in data:
            data["lag_interval"] = 0.0  # a file written before the multirate lag
        if "lag_interval" in data and "lag_tol" not in data:
            data["lag_tol"] = 0.0  # a file written before the adaptive lag intervals
        if "tol" in data and "disturbance_rule" not in data:
            data["disturbance_rule"] = HEAD_RULE  # a file written before the field
        return cls.from_dict(data)

    @classmethod
    def from_dimensional(
        cls,
        *,
        L: float,
        a: float,
        B: float,
        K: float,
        f0: float,
        fc: float,
        v0: float,
        tau0: float,
        rho: float,
        drag_perp: float | None = None,
        viscosity: float | None = None,
        head_semi_axes: tuple[float, float, float] | None = None,
        **numerics: Any,
    ) -> Params:
        """Dimensionless groups from the paper's table of dimensional values (SI units).

        Parameters (paper, Table I): L flagellum length [m]; a axoneme diameter [m];
        B bending rigidity [N m^2]; K nexin stiffness [N m^-2]; f0 stall force [N];
        fc unbinding force [N]; v0 motor speed [m s^-1]; tau0 motor correlation
        time [s]; rho motor line density [m^-1]. The normal drag is given either as
        ``drag_perp`` = 8 pi nu xi_perp [Pa s] (the paper's "coefficient of normal
        drag") or as the fluid ``viscosity`` nu [Pa s], from which
        8 pi nu xi_perp(epsilon = a/L) is formed. ``head_semi_axes`` in metres.
        Remaining keyword arguments are numerical fields (Nf, dt, ...).

        Returns Params with Sp = L (drag_perp / (B tau0))^(1/4), mu_a = a rho f0 L^2/B,
        mu = K a^2 L^2 / B, zeta = a / (v0 tau0), fbar = f0 / fc, epsilon = a / L.
        """
        values = dict(L=L, a=a, B=B, K=K, f0=f0, fc=fc, v0=v0, tau0=tau0, rho=rho)
        for name, value in values.items():
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ParameterError(
                    f"{name} = {value!r} must be a positive finite number (SI units)"
                )
        if (drag_perp is None) == (viscosity is None):
            raise ParameterError("give exactly one of drag_perp [Pa s] or viscosity [Pa s]")
        epsilon = a / L
        if drag_perp is None:
            if not (math.isfinite(viscosity) and viscosity > 0):
                raise ParameterError(f"viscosity = {viscosity!r} must be positive")
            c = math.log(epsilon**2 * math.e)
            drag_perp = 8.0 * math.pi * viscosity / (2.0 - c)
        if not (math.isfinite(drag_perp) and drag_perp > 0):
            raise ParameterError(f"drag_perp = {drag_perp!r} must be positive")
        kwargs: dict[str, Any] = dict(
            Sp=L * (drag_perp / (B * tau0)) ** 0.25,
            mu_a=a * rho * f0 * L**2 / B,
            mu=K * a**2 * L**2 / B,
            zeta=a / (v0 * tau0),
            fbar=f0 / fc,
            epsilon=epsilon,
        )
        if head_semi_axes is not None:
            kwargs["head_semi_axes"] = tuple(h / L for h in head_semi_axes)
        kwargs.update(numerics)
        return cls(**kwargs)
