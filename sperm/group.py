"""Several bodies in one fluid: the layer above one body (issue 27; docs/model.md §16).

N bodies in the plane z = 0, each a sperm.swimmer.Swimmer (a free swimmer with its
head, or a filament clamped at its base) with its own Params, base point, angle and
start. They interact only through the fluid: the disturbance velocity on the flagellum
of body i and the no-slip condition on its head gain the flow of every other body's
point forces (Swimmer.sources: the flagellum's w_j f_f,j and the head's tractions),

    u^d_i = K_i[f_f^i] + H_i[f_h^i] + sum_{j != i} G * (f_f^j, f_h^j) (x_i),

the 2019 PRL's Eq. (5) extended to the heads, and the head's force and torque balances
gain the known term q_k . u_ext,i (Swimmer.head_load). The cross sums run in one
compiled call over all sources and targets, each target skipping its own body's
sources (flowviz.stokes.target_loops.serial_cross_sum): the pairs within a body are its own
operators K, H and A_hf, so no pair is counted twice.

The cross flows are part of the lagged quantity (sperm.steppers, docs/model.md §8.7):
each body's block of the group's lag is its own (u^d, with the border sums P_k when
the body carries them) followed, for a free body in a group, by the incident flow
u_ext at its head's collocation points; all are evaluated together at the lag's steps
(the heads' tractions with the extrapolated u_ext the step used) and extrapolated
with it. The interactions switch on at ``t_on``: before it no cross sum is taken and
each body is stepped exactly as it is alone (the same arithmetic; bit for bit its
one-body run when the steps are the same, i.e. fixed steps, or one body).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from flowviz.stokes.kernel_choice import double_exact
from flowviz.stokes.pair_sums import PAD
from flowviz.stokes.target_loops import pack_segments, serial_cross_sum
from sperm import flagellum
from sperm.initial import initial_state, project_tip
from sperm.io.continuation import RunState
from sperm.linalg import max_abs
from sperm.params import ParameterError, Params
from sperm.record import record_state
from sperm.swimmer import Swimmer
from sperm.system import rotation

__all__ = ["KINDS", "NUMERICS", "Body", "Group", "GroupParams", "place"]

#: the kinds of body: a free swimmer with its head, or a filament clamped at its base
KINDS = ("free", "clamped")
#: the parameters every body of a group shares: the grid and the time step of the one
#: stepper that advances them all
NUMERICS = ("Nf", "Nh", "dt", "tol", "lag_interval", "lag_tol", "save_every", "scheme",
            "hydrodynamics", "disturbance_rule")


@dataclass(frozen=True)
class Body:
    """One body of a group: its Params (``params.base`` its kind), where and how it starts.

    origin : (x, y, z) its base point x(s = 0) at the start, z = 0 (the plane of the beat);
    angle : the angle of its tangent t(0) at the start with e_x (rad);
    mirror : start from the mirror image of its state (phi -> -phi, n_plus <-> n_minus,
        a reflection about its base line) before rotating it by ``angle``;
    initial : None (the seeded start of sperm.initial with its params' seed and
        perturbation), a sperm.io.RunState (the state of a record of another run, as
        ``--from``) or a dict with phi, n_plus, n_minus (Nf,) in the body's own frame
        (phi(0) the angle to add ``angle`` to); not compared (a resumed group has it in
        its checkpoint).
    """

    params: Params
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angle: float = 0.0
    mirror: bool = False
    initial: Any = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.params, Params):
            raise TypeError(f"body params must be a sperm.Params, got "
                            f"{type(self.params).__name__}")
        origin = tuple(float(c) for c in np.ravel(self.origin))
        if len(origin) == 2:
            origin = (*origin, 0.0)
        if len(origin) != 3 or not all(math.isfinite(c) for c in origin):
            raise ParameterError(f"origin = {self.origin!r} must be 2 or 3 finite numbers")
        if origin[2] != 0.0:
            raise ParameterError(f"origin z = {origin[2]!r}: a body lies in the plane z = 0")
        object.__setattr__(self, "origin", origin)
        if not math.isfinite(float(self.angle)):
            raise ParameterError(f"angle = {self.angle!r} must be finite")
        object.__setattr__(self, "angle", float(self.angle))
        object.__setattr__(self, "mirror", bool(self.mirror))


@dataclass(frozen=True)
class GroupParams:
    """The bodies of one fluid and what they share (sperm.group.Group steps them).

    bodies : one :class:`Body` each, N >= 1, sharing the :data:`NUMERICS`;
    t_on : the time from which they interact (before it each beats alone);
    contact : bodies closer than ``contact`` (epsilon_i + epsilon_j) between their
        centrelines, or a centreline or head inside another's head, touch: the run stops.

    The shared numerics read as attributes (``group.dt``, ``group.Nf``, ...), so that the
    run loop (sperm.simulation) takes a GroupParams where it takes a Params.
    """

    bodies: tuple[Body, ...]
    t_on: float = 0.0
    contact: float = 1.0

    def __post_init__(self) -> None:
        bodies = tuple(self.bodies)
        object.__setattr__(self, "bodies", bodies)
        if not bodies:
            raise ParameterError("a group needs at least one body (N = 0 given)")
        for k, b in enumerate(bodies):
            if not isinstance(b, Body):
                raise TypeError(f"body {k} must be a sperm.group.Body, got {type(b).__name__}")
        first = bodies[0].params
        for k, b in enumerate(bodies[1:], start=1):
            for name in NUMERICS:
                if getattr(b.params, name) != getattr(first, name):
                    raise ParameterError(
                        f"body {k}: {name} = {getattr(b.params, name)!r} differs from body 0's "
                        f"{getattr(first, name)!r}; the bodies of one fluid share {NUMERICS}")
        for k, b in enumerate(bodies):
            if b.params.Lambda > 0.0:
                raise ParameterError(
                    f"body {k}: Lambda = {b.params.Lambda:g}: the motors' noise (docs/model.md "
                    f"§5.4) is not built for several bodies yet; Lambda must be 0 in a group")
        if not math.isfinite(float(self.t_on)) or self.t_on < 0.0:
            raise ParameterError(f"t_on = {self.t_on!r} must be finite and >= 0")
        object.__setattr__(self, "t_on", float(self.t_on))
        if not (math.isfinite(float(self.contact)) and self.contact > 0.0):
            raise ParameterError(f"contact = {self.contact!r} must be finite and > 0")
        object.__setattr__(self, "contact", float(self.contact))

    #: the motors' noise: none in a group (checked above)
    Lambda = 0.0

    def __getattr__(self, name: str):
        if name in NUMERICS:
            return getattr(self.bodies[0].params, name)
        raise AttributeError(name)

    @property
    def n_bodies(self) -> int:
        """N, the number of bodies."""
        return len(self.bodies)

    def to_attrs(self) -> dict[str, Any]:
        """netCDF-safe global attributes of a run of several bodies (docs/dataset.md,
        "Several bodies"): every key of Params.to_attrs as a per-body array (numbers) or
        list (strings), head_semi_axes flattened body by body (3 N), NaN where a body
        lacks the key (mu_a_end without a ramp); the placement body_origin (3 N),
        body_angle, body_mirror (N); t_on, contact and n_bodies."""
        per_body = [b.params.to_attrs() for b in self.bodies]
        keys = list(dict.fromkeys(k for attrs in per_body for k in attrs))
        out: dict[str, Any] = {"n_bodies": self.n_bodies}
        for key in keys:
            values = [attrs.get(key, math.nan) for attrs in per_body]
            if all(isinstance(v, str) for v in values):
                out[key] = values
            else:
                out[key] = np.array(values, dtype=np.float64).ravel()
        out["body_origin"] = np.array([b.origin for b in self.bodies]).ravel()
        out["body_angle"] = np.array([b.angle for b in self.bodies])
        out["body_mirror"] = np.array([int(b.mirror) for b in self.bodies], dtype=np.int32)
        out["t_on"] = self.t_on
        out["contact"] = self.contact
        return out

    @classmethod
    def from_attrs(cls, attrs) -> GroupParams:
        """Inverse of :meth:`to_attrs` (the bodies' starts are not in the attributes)."""
        n = int(attrs["n_bodies"])
        fields_ = set(Params.__dataclass_fields__)
        bodies = []
        origin = np.asarray(attrs["body_origin"], dtype=np.float64).reshape(n, 3)
        for k in range(n):
            data: dict[str, Any] = {}
            for key in fields_ & set(attrs):
                value = attrs[key]
                if isinstance(value, str):
                    value = [value]
                if key == "head_semi_axes":
                    data[key] = np.asarray(value, dtype=np.float64).reshape(n, 3)[k].tolist()
                    continue
                item = value[k] if isinstance(value, list) else np.ravel(value)[k]
                if not isinstance(item, str) and math.isnan(float(item)):
                    continue
                data[key] = item.item() if hasattr(item, "item") else item
            bodies.append(Body(Params.from_attrs(data), tuple(origin[k]),
                               float(np.ravel(attrs["body_angle"])[k]),
                               bool(np.ravel(attrs["body_mirror"])[k])))
        return cls(tuple(bodies), float(attrs["t_on"]), float(attrs["contact"]))


def place(body: Body, phi, n_plus, n_minus) -> np.ndarray:
    """The state (phi, n_plus, n_minus, x0) of ``body`` from a state in its own frame: mirrored
    if body.mirror (phi -> -phi, n_plus <-> n_minus), rotated by body.angle (phi + angle),
    its base at body.origin; phi's tip projected (sperm.initial.project_tip)."""
    phi = np.asarray(phi, dtype=np.float64)
    n_plus, n_minus = (np.asarray(n, dtype=np.float64) for n in (n_plus, n_minus))
    if body.mirror:
        phi, n_plus, n_minus = -phi, n_minus, n_plus
    return np.concatenate([project_tip(phi + body.angle), n_plus, n_minus,
                           np.array(body.origin)])


@njit(cache=True)
def _segment_gap(p0, p1, q0, q1):
    """The distance between the segments [p0, p1] and [q0, q1] of the plane (z ignored):
    0 if they cross, else the least of the four end-to-segment distances."""
    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def to_segment(x, a, b):
        d0, d1 = b[0] - a[0], b[1] - a[1]
        den = d0 * d0 + d1 * d1
        u = 0.0 if den == 0.0 else ((x[0] - a[0]) * d0 + (x[1] - a[1]) * d1) / den
        u = min(1.0, max(0.0, u))
        e0, e1 = x[0] - a[0] - u * d0, x[1] - a[1] - u * d1
        return math.sqrt(e0 * e0 + e1 * e1)

    c1, c2 = cross(p0, p1, q0), cross(p0, p1, q1)
    c3, c4 = cross(q0, q1, p0), cross(q0, q1, p1)
    if c1 * c2 < 0.0 and c3 * c4 < 0.0:
        return 0.0
    return min(to_segment(p0, q0, q1), to_segment(p1, q0, q1), to_segment(q0, p0, p1),
               to_segment(q1, p0, p1))


@njit(cache=True)
def centreline_gap(x, y):
    """The least distance between the polylines x (n, 3) and y (m, 3) (:func:`_segment_gap`)."""
    gap = np.inf
    for i in range(x.shape[0] - 1):
        for j in range(y.shape[0] - 1):
            gap = min(gap, _segment_gap(x[i], x[i + 1], y[j], y[j + 1]))
    return gap


class Group:
    """The stepper's problem (sperm.steppers.Problem) of several bodies in one fluid.

    The state is the bodies' states one after the other (Swimmer.pack each), the lag
    their lag blocks (module docstring); one step size for all, the error norm the max
    over the whole state (the max over bodies of each body's norm).

    Parameters
    ----------
    group : GroupParams
    """

    def __init__(self, group: GroupParams) -> None:
        self.group = group
        self.bodies = [Swimmer(b.params) for b in group.bodies]
        self.nf = group.Nf
        self.n = len(self.bodies)
        self.nonlocal_ = self.bodies[0].nonlocal_
        #: whether the cross flows are on (:meth:`set_time`)
        self.interacting = False
        self.t_on = group.t_on
        self.last_powers = (np.zeros(self.n), np.zeros(self.n))
        size = 3 * self.nf + 3
        self.state_slices = [slice(k * size, (k + 1) * size) for k in range(self.n)]
        self.set_border_lag(False)

    # -- layout ------------------------------------------------------------------
    def head_rows(self, k: int) -> int:
        """Rows of body k's incident head flow in its lag block: its collocation points if it
        is a free body of a group of several in a nonlocal fluid, else 0."""
        b = self.bodies[k]
        return b.head_area.shape[0] if (self.n > 1 and b.free and self.nonlocal_) else 0

    def set_border_lag(self, wanted: bool) -> None:
        """Each body's Swimmer.border_lag (wanted, free and nonlocal) and the lag's layout."""
        rows, start = [], 0
        for k, b in enumerate(self.bodies):
            b.border_lag = wanted and b.free and b.nonlocal_
            stop = start + b.lag_rows + self.head_rows(k)
            rows.append(slice(start, stop))
            start = stop
        self.lag_slices = rows
        self.lag_rows = start

    def split(self, y: np.ndarray, lag: np.ndarray, k: int):
        """(y_k, the body's own lag (Swimmer.lag_rows, 3), the incident head flow or None)
        of body k in the group's state and lag."""
        block = lag[self.lag_slices[k]]
        own = self.bodies[k].lag_rows
        head = block[own:] if block.shape[0] > own else None
        return y[self.state_slices[k]], block[:own], (head if head is not None and head.any()
                                                      else None)

    def set_time(self, t: float) -> None:
        """Each body's activity at t (Swimmer.set_time) and whether the bodies interact."""
        for b in self.bodies:
            b.set_time(t)
        self.interacting = self.n > 1 and self.nonlocal_ and t >= self.t_on

    # -- the start ------------------------------------------------------------------
    def start(self) -> np.ndarray:
        """y(0) of the group: each body's start (:class:`Body`) placed (:func:`place`)."""
        states = []
        for spec, sw in zip(self.group.bodies, self.bodies, strict=True):
            init = spec.initial
            if init is None:
                phi, n_plus, n_minus, _ = sw.unpack(initial_state(spec.params, sw))
            else:
                data = vars(init) if isinstance(init, RunState) else init
                phi, n_plus, n_minus = (np.asarray(data[k], dtype=np.float64)
                                        for k in ("phi", "n_plus", "n_minus"))
                if isinstance(init, RunState):
                    phi = phi - phi[0]  # the record's shape, rotated to the body's angle
                if any(a.shape != (self.nf,) for a in (phi, n_plus, n_minus)):
                    raise ParameterError(f"the initial state of a body must have Nf = "
                                         f"{self.nf} points (got {phi.shape[0]})")
            states.append(place(spec, phi, n_plus, n_minus))
        return np.concatenate(states)

    # -- the stepper's protocol --------------------------------------------------------
    def rate(self, y_star, y_expl, h, lag):
        """dy/dt of every body (Swimmer.solved with its lag block and, for a free body, the
        border load of its lagged incident head flow, Swimmer.head_load); returns (dy/dt,
        the function giving the new lag, :meth:`lag_of`)."""
        ydot = np.empty(y_star.shape[0])
        sols, heads = [], []
        p_a, p_d = np.empty(self.n), np.empty(self.n)
        for k, b in enumerate(self.bodies):
            ys, own, head = self.split(y_star, lag, k)
            u_d, border = b.split_lag(own)
            sol, ydot[self.state_slices[k]], p_a[k], p_d[k] = b.solved(
                ys, y_expl[self.state_slices[k]], float(h), u_d, border,
                b.head_load(ys[0], head))
            b.last_solution = sol
            sols.append(sol)
            heads.append(head)
        self.last_powers = (p_a, p_d)
        return ydot, lambda: self.lag_of(sols, heads, "single")

    def lag_of(self, sols, heads, precision: str = "single") -> np.ndarray:
        """The group's lag of the bodies' solutions: each body's tractions (with the incident
        head flow ``heads[k]`` the solution was computed with), its own u^d, and while
        the bodies interact the cross flows of all bodies' sources at all targets
        (:meth:`cross_flows`) added to u^d and stored as the next incident head flows."""
        f_heads = [b.head_traction(sol, precision, head)
                   for b, sol, head in zip(self.bodies, sols, heads, strict=True)]
        flows = [b.disturbance(sol, f) for b, sol, f in zip(self.bodies, sols, f_heads,
                                                             strict=True)]
        cross = self.cross_flows(sols, f_heads) if self.interacting else None
        blocks = []
        for k, b in enumerate(self.bodies):
            u_d = flows[k] if cross is None else flows[k] + cross[k][0]
            blocks.append(b.lag_of(sols[k], u_d))
            if self.head_rows(k):
                blocks.append(np.zeros((self.head_rows(k), 3)) if cross is None
                              else cross[k][1])
        return np.concatenate(blocks)

    def cross_flows(self, sols, f_heads) -> list[tuple[np.ndarray, np.ndarray]]:
        """For each body (flow at its flagellum nodes (Nf, 3), at its head's collocation
        points (Nh or 0, 3)) of every other body's sources (Swimmer.sources at its
        tractions f_heads, body frame), lab frame: one compiled call
        (flowviz.stokes.target_loops.serial_cross_sum) over the sources packed body by body."""
        points, forces, offsets = [], [], [0]
        targets, owner, counts = [], [], []
        for k, (b, sol, f) in enumerate(zip(self.bodies, sols, f_heads, strict=True)):
            y, g = b.sources(sol, f)
            points.append(y)
            forces.append(g)
            offsets.append(offsets[-1] + y.shape[0])
            flag, head = b.targets(sol)
            head = head[: self.head_rows(k)]
            targets += [flag, head]
            owner.append(np.full(flag.shape[0] + head.shape[0], k, dtype=np.int64))
            counts.append((flag.shape[0], head.shape[0]))
        b_packed, packed = pack_segments(np.concatenate(points), np.concatenate(forces),
                                         np.array(offsets, dtype=np.int64), PAD["double"],
                                         np.zeros(3), 1.0)
        t = np.ascontiguousarray(np.concatenate(targets))
        out = np.empty(t.shape)
        serial_cross_sum(t, np.concatenate(owner), b_packed, packed, out, double_exact())
        flows, start = [], 0
        for nflag, nhead in counts:
            flows.append((out[start:start + nflag], out[start + nflag:start + nflag + nhead]))
            start += nflag + nhead
        return flows

    def error_norm(self, est: np.ndarray, y: np.ndarray) -> float:
        """max |est| over the whole state: the max over bodies of Swimmer.error_norm."""
        return max_abs(est)

    def lag_error_norm(self, new: np.ndarray, extrapolated: np.ndarray) -> float:
        """The max over bodies of Swimmer.lag_error_norm of their own blocks and of the
        relative error of their incident head flows."""
        worst = 0.0
        for k, b in enumerate(self.bodies):
            block = self.lag_slices[k]
            a, e = new[block], extrapolated[block]
            own = b.lag_rows
            worst = max(worst, b.lag_error_norm(a[:own], e[:own]))
            if a.shape[0] > own:
                worst = max(worst, max_abs((a[own:] - e[own:]).ravel())
                            / max(max_abs(a[own:].ravel()), 1e-300))
        return worst

    # -- records ------------------------------------------------------------------------
    def records(self, y: np.ndarray, lag: np.ndarray) -> list[dict[str, np.ndarray]]:
        """sperm.record.record_state of every body at the group's state y and lag (double
        precision tractions, with the incident head flows of the lag)."""
        out = []
        for k, b in enumerate(self.bodies):
            yk, own, head = self.split(y, lag, k)
            out.append(record_state(b, yk, own, head))
        return out

    # -- contact ------------------------------------------------------------------------
    def contact(self, y: np.ndarray) -> str | None:
        """What touches at the state y, else None: a flagellum inside its own head
        (Swimmer.head_contact), two centrelines closer than contact (epsilon_i +
        epsilon_j) (:func:`centreline_gap`), or a centreline node or head vertex of one
        body inside another's head (free bodies). The model has no contact forces."""
        shapes = []
        for k, b in enumerate(self.bodies):
            yk = y[self.state_slices[k]]
            inside = b.head_contact(yk)
            if inside.size:
                return (f"the flagellum of body {k} entered its head ({inside.size} nodes, "
                        f"s = {b.s[inside].min():.3g}..{b.s[inside].max():.3g})")
            phi, _, _, x0 = b.unpack(yk)
            shapes.append((phi, x0, flagellum.shape(phi, x0) if phi.size else None))
        boxes = [self._box(k, shapes[k]) for k in range(self.n)]
        for i in range(self.n):
            for j in range(i + 1, self.n):
                limit = self.group.contact * (self.bodies[i].params.epsilon
                                              + self.bodies[j].params.epsilon)
                gap = np.max(np.maximum(boxes[i][0] - boxes[j][1], boxes[j][0] - boxes[i][1]))
                if gap > limit:  # nothing of one within the limit of the other: no contact
                    continue
                what = self._touch(i, j, shapes)
                if what is not None:
                    return f"bodies {i} and {j} touch: {what}"
        return None

    def _box(self, k: int, shape) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) corners of a box holding body k at its shape: its centreline and,
        for a free body, the sphere of radius a1 about its head's centre (which holds the
        spheroid and its mesh). Two bodies whose boxes are farther apart than the contact
        limit cannot touch, so the pair's tests (:meth:`_touch`) are skipped."""
        phi, x0, x = shape
        lo, hi = x.min(axis=0), x.max(axis=0)
        body = self.bodies[k]
        if body.free:
            a1 = float(body.params.head_semi_axes[0])
            c = body.head_center(phi, x0)
            lo, hi = np.minimum(lo, c - a1), np.maximum(hi, c + a1)
        return lo, hi

    def _touch(self, i: int, j: int, shapes) -> str | None:
        bi, bj = self.bodies[i], self.bodies[j]
        xi, xj = shapes[i][2], shapes[j][2]
        gap = centreline_gap(xi, xj)
        limit = self.group.contact * (bi.params.epsilon + bj.params.epsilon)
        if gap < limit:
            return f"their centrelines are {gap:.3g} apart (< {limit:.3g})"
        for a, b in ((i, j), (j, i)):
            body = self.bodies[b]
            if not body.free:
                continue
            phi, x0, _ = shapes[b]
            points = [shapes[a][2]]
            if self.bodies[a].free:
                pa, xa, _ = shapes[a]
                R = rotation(pa[0])
                points.append(xa + (self.bodies[a].head_vertices - self.bodies[a].junction)
                              @ R.T)
            for p, what in zip(points, ("centreline", "head"), strict=False):
                if body.inside_head(p, phi, x0).any():
                    return f"the {what} of body {a} entered the head of body {b}"
        return None
