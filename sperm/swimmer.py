"""One body in the fluid: the swimmer's state, its rate and the flow it exchanges.

The problem the time stepper sees (sperm.steppers.Problem, docs/model.md section 8):
the state y = (phi, n_plus, n_minus, x0), its rate dy/dt from the coupled system
(sperm.system, solved by sperm.linalg), the motors (sperm.dynein) and the energy
identity (sperm.energy), the lagged disturbance velocity (sperm.disturbance) and the
error norms. One :class:`Swimmer` is one body: a layer of several bodies in one fluid
steps several of them, passing each the flow of the others through the ``incident``
arguments of :meth:`Swimmer.disturbance` and :meth:`Swimmer.head_traction`, from the
point forces of :meth:`Swimmer.sources` at the points of :meth:`Swimmer.targets`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from flowviz.stokes.mesh import spheroid_mesh
from flowviz.stokes.rules import HEAD_RULE
from flowviz.stokes.single_layer import SingleLayer
from sperm import dynein, flagellum, system
from sperm.disturbance import Disturbance
from sperm.dynein import Kinetics, implicit_rates
from sperm.energy import energy_weight, step_powers
from sperm.hydro.coupling import HeadCoupling, JunctionRule
from sperm.linalg import SINGULAR, band_solve, max_abs
from sperm.params import Params
from sperm.system import (
    Assembly,
    Border,
    Solution,
    System,
    border_rows,
    factorised_system,
    frame,
    right_hand_side,
    rotation,
    unknowns,
)

__all__ = ["RateModel", "Swimmer"]


class RateModel(NamedTuple):
    """The constants of the compiled rate of one body (:func:`_rate_core`): its
    sperm.system.Assembly and Border, its dynein.Kinetics and the weights w' of the
    energy identity (sperm.energy.energy_weight)."""

    assembly: Assembly
    border: Border
    kinetics: Kinetics
    energy_weight: np.ndarray


@njit(cache=True)
def _rate_tail(y_expl, phi_dot, v0, n_plus, n_minus, n, f, h, model):
    """The rest of :meth:`Swimmer.rate` after the solve (docs/model.md sections 5.2, 8, 8b):
    the motors' dn_pm/dt of sperm.dynein.implicit_rates from the explicit fractions in
    y_expl and dDelta/dt = phidot - phidot(0), the step's (P_a, P_d) of
    sperm.energy.step_powers on phi_new = phi_expl + h phidot, and dy/dt = (phidot,
    dn_plus/dt, dn_minus/dt, v(0)) packed as :meth:`Swimmer.pack` does; ``model`` the
    :class:`RateModel`. Returns (dy/dt, P_a, P_d)."""
    coef = model.assembly.coefficients
    nf = phi_dot.shape[0]
    delta_dot = np.empty(nf)
    phi_new = np.empty(nf)
    for i in range(nf):
        delta_dot[i] = phi_dot[i] - phi_dot[0]
        phi_new[i] = y_expl[i] + h * phi_dot[i]
    ndot = implicit_rates(y_expl[nf : 2 * nf], y_expl[2 * nf : 3 * nf], delta_dot, h,
                          model.kinetics)
    p_a, p_d = step_powers(phi_dot, n_plus, n_minus, phi_new, n, f, coef.mu_a,
                           model.kinetics.zeta, coef.mu, model.energy_weight,
                           model.assembly.s_weight)
    ydot = np.empty(3 * nf + 3)
    for i in range(nf):
        ydot[i] = phi_dot[i]
        ydot[nf + i] = ndot[0, i]
        ydot[2 * nf + i] = ndot[1, i]
    for c in range(3):
        ydot[3 * nf + c] = v0[c]
    return ydot, p_a, p_d


@njit(cache=True)
def _rate_core(y_star, y_expl, h, u_d, P, load, R, model):
    """:meth:`Swimmer.rate` in one compiled call (docs/model.md sections 7, 8): at the state
    y_star = (phi, n_plus, n_minus, x0) the banded system with gamma = h, LU-factorised
    (sperm.system.factorised_system), the right-hand side (sperm.system.right_hand_side,
    the disturbance u_d and the shape phi_expl = y_expl[:Nf]) solved with the border
    columns B (sperm.linalg.band_solve), the border rows of the sums P
    (sperm.system.border_rows; none for the clamp) with the right-hand side ``load`` (3,)
    (:meth:`Swimmer.head_load`; zero for one body), the unknowns (sperm.system.unknowns)
    and the motors, powers and dy/dt (:func:`_rate_tail`), as :meth:`Swimmer.system`,
    :meth:`Swimmer.solve_system` and the tail do them one by one; R = R(phi(0)),
    ``model`` the :class:`RateModel`. Returns (info, phi_s, t, n, x, dy/dt, P_a, P_d, T, N,
    phidot, border, f_f, v(0)); info is the LU's (sperm.linalg.band_lu): if it is not 0
    the system is singular and the rest after x is empty."""
    assembly = model.assembly
    nf = (y_star.shape[0] - 3) // 3
    phi, n_plus, n_minus, x0 = (y_star[:nf], y_star[nf : 2 * nf], y_star[2 * nf : 3 * nf],
                                y_star[3 * nf :])
    phi_s, t, n, x, lu, piv, info, B, active = factorised_system(phi, x0, n_plus, n_minus, h,
                                                                 assembly)
    if info != 0:
        empty = np.empty(0)
        return (info, phi_s, t, n, x, empty, 0.0, 0.0, empty, empty, empty, empty,
                np.empty((0, 3)), empty)
    rhs = right_hand_side(u_d, t, n, phi_s, y_expl[:nf], active, assembly)
    m, k = B.shape
    columns = np.empty((m, k + 1))
    for i in range(m):
        for c in range(k):
            columns[i, c] = B[i, c]
        columns[i, k] = rhs[i]
    solved = band_solve(lu, assembly.band.kl, assembly.band.ku, piv, columns)
    Z = np.ascontiguousarray(solved[:, :k])
    z = solved[:, k].copy()
    C, schur = border_rows(P, t, n, x, x0, phi_s, R, assembly, model.border, Z)
    tension, normal_force, phi_dot, border, f, v0 = unknowns(z, Z, C, schur, load, t, n,
                                                             phi_s, assembly.d1w)
    ydot, p_a, p_d = _rate_tail(y_expl, phi_dot, v0, n_plus, n_minus, n, f, h, model)
    return info, phi_s, t, n, x, ydot, p_a, p_d, tension, normal_force, phi_dot, border, f, v0


@njit(cache=True)
def _inside_head(phi, x0, d1w, junction, axes):
    """Whether each flagellum node lies inside the head's spheroid (Swimmer.head_contact):
    x of sperm.system.frame, body frame R^T (x - x0) + x_junction with R = rotation(phi(0)),
    then (x/a1)^2 + (y/a2)^2 + (z/a3)^2 < 1; the junction node (on the surface) excluded."""
    x = frame(phi, x0, d1w)[3]
    c, s = np.cos(phi[0]), np.sin(phi[0])
    inside = np.zeros(phi.shape[0], dtype=np.bool_)
    for i in range(1, phi.shape[0]):
        dx, dy, dz = x[i, 0] - x0[0], x[i, 1] - x0[1], x[i, 2] - x0[2]
        b0 = (dx * c + dy * s + junction[0]) / axes[0]
        b1 = (-dx * s + dy * c + junction[1]) / axes[1]
        b2 = (dz + junction[2]) / axes[2]
        inside[i] = b0 * b0 + b1 * b1 + b2 * b2 < 1.0
    return inside


class Swimmer:
    """The discretised swimmer of Params: flagellum, head and their coupled system.

    Parameters
    ----------
    params : sperm.Params
        Model and numerical parameters; ``base`` = "free" couples the head
        (boundary elements, sperm.hydro.head.HeadModel), "clamped" tethers the
        base (phi(0) fixed, v(0) = 0, no head in the hydrodynamics);
        ``hydrodynamics`` = "local" drops the disturbance velocity u^d and the
        flagellum-head interaction (A_hf = 0, H = 0).

    The state of the swimmer is a flat vector y = (phi, n_plus, n_minus, x0) of
    length 3 Nf + 3 (:meth:`pack`, :meth:`unpack`); x0 is the position of the
    junction x(s = 0), the head is clamped to the flagellum with its major axis
    along t(0) (head angle phi(0)), its centre at x0 - a1 t(0).

    The activity in force is ``mu_a`` (params.mu_a_at of the time last given to
    :meth:`set_time`; params.mu_a until then): the system, the motor force, the
    powers and the records all use it.
    """

    def __init__(self, params: Params) -> None:
        self.params = params
        #: the activity in force and the parameters with it frozen (Params.at_time)
        self.mu_a = params.mu_a
        self.current_params = params.at_time(params.mu_a_t0)
        nf = params.Nf
        self.nf = nf
        self.s = flagellum.grid(nf)
        self.w = flagellum.s_weight(nf)
        self._d1 = flagellum.first_derivative(nf)
        self._d2 = flagellum.second_derivative(nf)
        self.energy_weight = energy_weight(nf)
        #: the flagellum-to-head line rule of A_hf (sperm.hydro.coupling, docs §7.3)
        self.junction_rule = JunctionRule(self.w)
        self.scale = params.Sp**4 / params.xi_perp  # S = Sp^4/xi_perp, docs/model.md Eq. (1.1)
        self._semi_axes = np.array(params.head_semi_axes, dtype=np.float64)
        self.free = params.base == "free"
        self.nonlocal_ = params.hydrodynamics == "nonlocal"
        self._init_head()
        #: the flow on this body (u^d and the head's tractions)
        self.flow = Disturbance(nf, self.nonlocal_, self.head, self.coupling,
                                params.disturbance_rule, self.head_area.shape[0])
        #: the index map of the banded storage (sperm.system.band_layout)
        self.band = system.band_layout(self._d1.weights)
        c = self.coupling
        border = (Border(True, self.junction_rule.node_weight, self.junction_rule.panel_split,
                         c.resistance) if self.free else system.clamp(nf))
        assembly = Assembly(self._d1.weights, self._d2.weights, self.w, self.band,
                            system.coefficients(params, self.mu_a))
        #: the constants of the compiled rate (:class:`RateModel`)
        self.model = RateModel(assembly, border, dynein.kinetics(params), self.energy_weight)
        #: the border sums of a clamped filament, which has no border rows: empty
        self._no_sums = np.zeros((3, 0, 3))
        #: the border rows' right-hand side of one body in the fluid (:meth:`head_load`)
        self._no_load = np.zeros(3)
        self.last_solution: Solution | None = None
        #: whether the lagged quantity of the time step carries the border sums P_k too,
        #: extrapolated in time between evaluations as u^d is (docs/model.md §8.7); set
        #: by sperm.simulation.Simulation for the multirate lag of a free nonlocal swimmer
        self.border_lag = False
        #: the generator of the motors' noise (numpy Generator, PCG64), set by
        #: sperm.simulation.Simulation when params.Lambda > 0; None without noise
        self.rng: np.random.Generator | None = None

    def set_time(self, t: float) -> None:
        """Use the activity of time t, params.mu_a_at(t), from now on (a ramp of mu_a)."""
        mu_a = self.params.mu_a_at(t)
        if mu_a != self.mu_a:
            self.mu_a = mu_a
            self.current_params = self.params.at_time(t)
            assembly = self.model.assembly._replace(
                coefficients=system.coefficients(self.params, mu_a))
            self.model = self.model._replace(assembly=assembly)

    # -- the head ----------------------------------------------------------------
    def _init_head(self) -> None:
        """Head mesh (always, for the run file) and, for a free swimmer, its coupling to the
        flagellum (sperm.hydro.coupling.HeadCoupling: the BEM operators, docs/model.md
        section 7.3)."""
        p = self.params
        a1 = p.head_semi_axes[0]
        self.junction = np.array([a1, 0.0, 0.0])
        if self.free:
            from sperm.hydro.head import HeadModel

            head = HeadModel(p.head_semi_axes, p.Nh)
            self.head = head
            self.coupling = HeadCoupling(head, self.junction_rule, self.scale, self.nonlocal_)
            self.head_vertices, self.head_triangles = head.vertices, head.triangles
            self.head_area, self.head_centroids = head.areas, head.centroids
            self.junction = self.coupling.junction
            self.arm = self.coupling.arm
        else:
            self.head = None
            self.coupling = None
            self.head_vertices, self.head_triangles = spheroid_mesh(p.head_semi_axes, p.Nh)
            # the curved elements' areas and centroids, as for the free swimmer (HeadModel)
            layer = SingleLayer(self.head_vertices, self.head_triangles, HEAD_RULE,
                                p.head_semi_axes)
            self.head_area, self.head_centroids = layer.areas, layer.element_centroids
            self.arm = self.head_centroids - self.junction  # the torque arms, body frame

    def error_norm(self, est: np.ndarray, y: np.ndarray) -> float:
        """Size of a step's local error estimate (stepper protocol): max |est| over the state.

        The state's blocks phi (rad), n_pm (fractions in [0, 1]) and x0 (units of L)
        are all O(1) quantities, so one absolute tolerance serves them
        (docs/model.md section 8.6).
        """
        return max_abs(est)

    def lag_error_norm(self, new: np.ndarray, extrapolated: np.ndarray) -> float:
        """Relative error of an extrapolated lag (stepper protocol, Eq. (8.5) of
        sperm.steppers): max |new - extrapolated| / max |new| of u^d and, with
        :attr:`border_lag`, of the border sums, whichever is larger (docs/model.md §8.7).
        """
        parts = (slice(0, self.nf), slice(self.nf, None)) if self.border_lag else (slice(None),)
        return max(max_abs((new[part] - extrapolated[part]).ravel())
                   / max(max_abs(new[part].ravel()), 1e-300) for part in parts)

    def head_contact(self, y: np.ndarray) -> np.ndarray:
        """Indices of the flagellum nodes inside the head (free swimmer), else empty.

        The model has no contact forces: a flagellum that folds back onto its head
        puts nodes inside the spheroid (x/a1)^2 + (y/a2)^2 + (z/a3)^2 < 1 (body frame,
        centred), where u^d = H[f_h] is meaningless and the run blows up
        (docs/model.md section 8.5). The junction node (on the surface) is excluded.
        """
        if not self.free:
            return np.zeros(0, dtype=np.intp)
        phi, _, _, x0 = self.unpack(np.asarray(y, dtype=np.float64))
        return np.nonzero(_inside_head(phi, x0, self._d1.weights, self.junction,
                                       self._semi_axes))[0]

    def inside_head(self, points: np.ndarray, phi: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """Whether each of the points (M, 3), lab frame, lies inside the head's spheroid
        at the shape phi with junction x0 (the body frame of :meth:`head_contact`)."""
        body = (np.asarray(points, dtype=np.float64) - x0) @ rotation(phi[0]) + self.junction
        return np.sum((body / self._semi_axes) ** 2, axis=1) < 1.0

    def head_center(self, phi: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """Centre of the head x0 - a1 t(0), lab frame (3,)."""
        return x0 - self.junction[0] * flagellum.tangent(phi[0])

    # -- state -------------------------------------------------------------------
    def pack(self, phi, n_plus, n_minus, x0) -> np.ndarray:
        """The state vector y = (phi, n_plus, n_minus, x0), length 3 Nf + 3."""
        return np.concatenate([phi, n_plus, n_minus, np.asarray(x0, dtype=np.float64)])

    def unpack(self, y: np.ndarray):
        """(phi, n_plus, n_minus, x0) views of the state vector y."""
        nf = self.nf
        return y[:nf], y[nf : 2 * nf], y[2 * nf : 3 * nf], y[3 * nf :]

    # -- the coupled system --------------------------------------------------------
    def system(
        self,
        phi: np.ndarray,
        n_plus: np.ndarray,
        n_minus: np.ndarray,
        x0: np.ndarray,
        gamma: float = 0.0,
        border: np.ndarray | None = None,
    ) -> System:
        """Assemble and factorise the coupled system at one state (docs/model.md section 7).

        phi, n_plus, n_minus : (Nf,) shape and motor fractions (the coefficients);
        x0 : (3,) base position; gamma : weight of phidot in the new shape on which
        the moment balance is imposed (0: the instantaneous rates); border : the
        border sums P_k (3, Nf + Q, 3) of the border rows, or None (default) to
        evaluate them at this state (HeadCoupling.border_sums; the time step passes
        its extrapolated ones with :attr:`border_lag`, §8.7). The banded part
        is LU-factorised (sperm.linalg.band_lu) and the 3 x 3 Schur complement of the
        border unknowns (v_t0, v_n0, phidot_0) formed, so that :meth:`solve_system`
        costs two triangular sweeps per right-hand side.
        """
        phi = np.array(phi, dtype=np.float64)
        x0 = np.array(x0, dtype=np.float64)
        assembly = self.model.assembly
        phi_s, t, n, x, lu, piv, info, B, active = factorised_system(
            phi, x0, np.asarray(n_plus, dtype=np.float64), np.asarray(n_minus, dtype=np.float64),
            float(gamma), assembly)
        if info != 0:
            raise np.linalg.LinAlgError(SINGULAR.format(info - 1))
        Z = band_solve(lu, self.band.kl, self.band.ku, piv, B)
        R = rotation(phi[0])
        P = self._border_sums(R, x, x0) if border is None else border
        C, schur = border_rows(P, t, n, x, x0, phi_s, R, assembly, self.model.border, Z)
        return System(phi=phi, x0=x0, x=x, t=t, n=n, phi_s=phi_s, active=active, lu=lu,
                      piv=piv, Z=Z, C=C, schur=schur)

    def _border_sums(self, R, x, x0) -> np.ndarray:
        """The head's sums P_k at the points x (HeadCoupling.border_sums); empty if clamped."""
        return self.coupling.border_sums(R, x, x0) if self.free else self._no_sums

    def solve_system(self, sys_: System, u_d: np.ndarray, phi_expl: np.ndarray) -> Solution:
        """Solve a factorised system for the disturbance u_d (Nf, 3) and the shape phi_expl.

        The right-hand side of docs/model.md section 7.1: the u^d terms of the
        force balances and base conditions, and the moment balance's
        phi_expl_ss + mu_a nbar - mu (phi_expl - phi_expl(0)).
        """
        t, n, phi_s = sys_.t, sys_.n, sys_.phi_s
        rhs = right_hand_side(np.asarray(u_d, dtype=np.float64), t, n, phi_s,
                              np.asarray(phi_expl, dtype=np.float64), sys_.active,
                              self.model.assembly)
        z = band_solve(sys_.lu, self.band.kl, self.band.ku, sys_.piv, rhs[:, None]).ravel()
        tension, normal_force, phi_dot, border, f_flagellum, base_velocity = unknowns(
            z, sys_.Z, sys_.C, sys_.schur, self._no_load, t, n, phi_s, self._d1.weights)
        return Solution(phi=sys_.phi, x0=sys_.x0, x=sys_.x, t=t, n=n, phi_s=phi_s,
                        tension=tension, normal_force=normal_force, phi_dot=phi_dot,
                        v_t0=float(border[0]), v_n0=float(border[1]),
                        base_velocity=base_velocity, f_flagellum=f_flagellum)

    def solve(
        self,
        phi: np.ndarray,
        n_plus: np.ndarray,
        n_minus: np.ndarray,
        x0: np.ndarray,
        u_d: np.ndarray,
        phi_expl: np.ndarray | None = None,
        gamma: float = 0.0,
    ) -> Solution:
        """:meth:`system` then :meth:`solve_system` (phi_expl defaults to phi), the border
        rows evaluated at this state; u_d may be a lagged quantity (:meth:`split_lag`)."""
        sys_ = self.system(phi, n_plus, n_minus, x0, gamma)
        return self.solve_system(sys_, self.split_lag(u_d)[0],
                                 sys_.phi if phi_expl is None else phi_expl)

    # -- the flow on this body and the flow it makes (sperm.disturbance) -----------------
    def head_traction(self, sol: Solution, precision: str = "double",
                      incident=None) -> np.ndarray:
        """Head tractions on the fluid in the BODY frame, (Nh, 3) (zeros if clamped):
        sperm.disturbance.Disturbance.head_traction, ``incident`` the flow incident on the
        head at its collocation points (:meth:`targets`; None for one body)."""
        return self.flow.head_traction(sol, precision, incident)

    def disturbance(self, sol: Solution, f_head_body: np.ndarray, incident=None) -> np.ndarray:
        """u^d = K[f_f] + H[f_h] + u_inc at the grid points, (Nf, 3), lab frame (paper
        Eq. (17), docs/model.md §7.4): sperm.disturbance.Disturbance.velocity, f_head_body
        (Nh, 3) body frame as :meth:`head_traction` gives it, ``incident`` u_inc at the
        flagellum's nodes (None for one body)."""
        return self.flow.velocity(sol, f_head_body, incident)

    def sources(self, sol: Solution, f_head_body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The point forces by which this body acts on the fluid elsewhere, lab frame:
        (points, forces), (Nf + Nh q, 3) each.

        The flagellum's nodes x_j with w_j f_f,j (the grid's trapezoid weights), then for
        a free head the points of the head's own rule (HeadModel.layer, q per element,
        whose weights give the head's areas and torque arms) with their weights times
        the element's traction f_h (f_head_body (Nh, 3) body frame, :meth:`head_traction`):
        force- and torque-free as the cell is; the Stokeslet sum of these forces is this
        body's flow away from it (units of u^d).
        """
        points, forces = sol.x, self.w[:, None] * sol.f_flagellum
        if not self.free:
            return points, forces
        layer = self.head.layer
        R = sol.rotation
        q = layer.weights.shape[0] // self.head.n_triangles
        head_points = sol.x0 + (layer.points - self.junction) @ R.T
        head_forces = layer.weights[:, None] * np.repeat(f_head_body @ R.T, q, axis=0)
        return np.concatenate([points, head_points]), np.concatenate([forces, head_forces])

    def targets(self, sol: Solution) -> tuple[np.ndarray, np.ndarray]:
        """Where the flow incident on this body enters, lab frame: the flagellum's nodes
        (Nf, 3) (``incident`` of :meth:`disturbance`) and the head's collocation points
        (Nh, 3; (0, 3) if clamped) (``incident`` of :meth:`head_traction`)."""
        if not self.free:
            return sol.x, np.zeros((0, 3))
        return sol.x, self.coupling.collocation_points(sol.rotation, sol.x0)

    # -- the lagged quantity of the time step (docs/model.md §8.7) ---------------------
    @property
    def lag_rows(self) -> int:
        """Rows (of 3) of the lagged quantity: u^d (Nf), then with :attr:`border_lag` the
        border sums P_k, 3 (Nf + Q) rows (:attr:`border_lag_rows` in all)."""
        return self.border_lag_rows if self.border_lag else self.nf

    @property
    def border_lag_rows(self) -> int:
        """Rows of the lagged quantity with the border sums: Nf + 3 (Nf + Q)."""
        return self.nf + 3 * (self.nf + self.junction_rule.panel_sigma.shape[0])

    def split_lag(self, lag: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(u^d (Nf, 3), the border sums (3, Nf + Q, 3) or None) of a lagged quantity."""
        lag = np.asarray(lag, dtype=np.float64)
        if not self.border_lag:
            return lag[: self.nf], None
        return lag[: self.nf], lag[self.nf :].reshape(3, -1, 3)

    def lag_of(self, sol: Solution, u_d: np.ndarray) -> np.ndarray:
        """The lagged quantity of a solution: u_d and, with :attr:`border_lag`, the border
        sums P_k at its geometry (HeadCoupling.border_sums), (lag_rows, 3)."""
        if not self.border_lag:
            return u_d
        P = self.coupling.border_sums(sol.rotation, sol.x, sol.x0)
        return np.concatenate([u_d, P.reshape(-1, 3)])

    # -- the rate of the state (stepper protocol, sperm.steppers) ---------------------
    def rate(self, y_star, y_expl, h, lag):
        """dy/dt for the linearly implicit step y_new = y_expl + h dy/dt (docs/model.md §8).

        The coupled system is built on the extrapolated state y_star with the
        extrapolated disturbance ``lag`` and the moment balance imposed on
        phi_expl + h phidot; the motor kinetics then use the new sliding rate and
        treat the (linear in n) reaction and diffusion implicitly. With
        :attr:`border_lag` the lag also carries the border rows' sums P_k (§8.7).
        Returns (dy/dt, a function giving the lagged quantity of the new forces,
        :meth:`lag_of`, which the stepper calls for accepted steps only; its head
        tractions apply A_hh^-1 in float32, 3e-8 relative, docs/model.md section 7.3)
        and keeps the solution in ``last_solution`` and its powers in ``last_powers``.
        """
        u_d, border = self.split_lag(lag)
        sol, ydot, p_a, p_d = self.solved(y_star, y_expl, float(h), u_d, border)
        self.last_solution = sol
        self.last_powers = (p_a, p_d)
        return ydot, lambda: self.lag_of(sol, self.disturbance(sol, self.head_traction(sol,
                                                                                       "single")))

    def noise_increment(self, h: float) -> np.ndarray:
        """The Wiener increment of the state over a step of size h (stepper protocol,
        docs/model.md §5.4, §8.8): zero on phi and x0, sperm.dynein.wiener_increment of
        params.Lambda on n_plus and n_minus, drawn from :attr:`rng`."""
        nf = self.nf
        dW = np.zeros(3 * nf + 3)
        dW[nf : 3 * nf] = dynein.wiener_increment(self.rng, self.params.Lambda, self.w,
                                                  h).ravel()
        return dW

    def reflect(self, y: np.ndarray) -> np.ndarray:
        """The state with its motor fractions reflected into [0, 1] (stepper protocol,
        sperm.dynein.reflect, docs/model.md §5.4); phi and x0 as they are."""
        nf = self.nf
        y = np.array(y, dtype=np.float64)
        y[nf : 3 * nf] = dynein.reflect(y[nf : 3 * nf])
        return y

    def instantaneous(self, y: np.ndarray, u_d: np.ndarray, load=None) -> Solution:
        """The instantaneous solve (gamma = 0) at the state y with the disturbance u_d (or a
        lagged quantity, :meth:`split_lag`), the border rows evaluated at y, ``load`` as
        in :meth:`solved`: the solution that sperm.record records."""
        y = np.ascontiguousarray(y, dtype=np.float64)
        return self.solved(y, y, 0.0, self.split_lag(u_d)[0], None, load)[0]

    def head_load(self, phi0: float, incident) -> np.ndarray:
        """The border rows' right-hand side of a flow incident on the head, (3,).

        With u_ext at the collocation points (:meth:`targets`, lab frame) the head's
        tractions f_h = A_hh^-1 [S (rigid) - A_hf f_f - u_ext] exert the force and
        torque q_k . (S (rigid) - A_hf f_f) - q_k . u_ext, so that the cell's force
        and torque balances (docs/model.md §7.3) gain q_k . R^T u_ext on their
        right-hand side, R = R(phi0) the head's orientation (the functionals q_k of
        HeadCoupling, body frame). Zero for a clamped filament (no border rows) and
        for ``incident`` None (one body in the fluid).
        """
        if incident is None or not self.free:
            return self._no_load
        body = np.asarray(incident, dtype=np.float64) @ rotation(phi0)
        return np.einsum("kij,ij->k", self.coupling.q, body)

    def solved(self, y_star, y_expl, h: float, u_d, border, load=None):
        """(Solution, dy/dt, P_a, P_d) of the linearly implicit step at y_star with u_d
        (Nf, 3) and the border sums ``border`` (None: evaluated at y_star), in one
        compiled call (:func:`_rate_core`); h = 0 and y_expl = y_star give the
        instantaneous solve of :meth:`solve` (gamma = 0). ``load`` (3,) the border
        rows' right-hand side of :meth:`head_load` (None: zero, one body)."""
        phi, _, _, x0 = self.unpack(y_star)
        R = rotation(phi[0])
        if border is None:  # the sums at this state: its points x first
            border = (self.coupling.border_sums(R, frame(phi, x0, self._d1.weights)[3], x0)
                      if self.free else self._no_sums)
        info, phi_s, t, n, x, ydot, p_a, p_d, tension, normal_force, phi_dot, v, f, v0 = \
            _rate_core(y_star, y_expl, h, u_d, border, self._no_load if load is None else load,
                       R, self.model)
        if info != 0:
            raise np.linalg.LinAlgError(SINGULAR.format(info - 1))
        sol = Solution(phi=phi, x0=x0, x=x, t=t, n=n, phi_s=phi_s, tension=tension,
                       normal_force=normal_force, phi_dot=phi_dot, v_t0=float(v[0]),
                       v_n0=float(v[1]), base_velocity=v0, f_flagellum=f)
        return sol, ydot, p_a, p_d

    def step_powers(self, sol: Solution, n_plus, n_minus, phi_new) -> tuple[float, float]:
        """(P_a, P_d) of a step's solution, as its balances hold them (docs/model.md §8b).

        The step solves the moment balance on phi_new with the motor fractions
        n_pm (the extrapolated state): P_a = sum w' mu_a f_m dDelta/dt with that
        f_m, so that P_a - P_N = dE/dt(phi_new) for the step's rates exactly;
        P_d = sum_i w_i f_f,i . (v_i - v(0) - dphi/dt(0) e_z x (x_i - x(0))), the
        power on the fluid of flagellum and head, the head's part reduced to the
        flagellum's by the global force and torque balances (the head moves
        rigidly and the cell is force- and torque-free; clamped: v(0) = 0 =
        dphi/dt(0)). With x and v the same cumulative trapezoid of t and phidot n
        (sperm.flagellum), v - v(0) - dphi/dt(0) e_z x (x - x(0)) is exactly the
        cumulative trapezoid of dDelta/dt n. Their step-by-step time integrals are
        the run's active and dissipated work (sperm.energy.step_powers).
        """
        a = self.current_params
        p_a, p_d = step_powers(sol.phi_dot, np.asarray(n_plus, dtype=np.float64),
                               np.asarray(n_minus, dtype=np.float64),
                               np.asarray(phi_new, dtype=np.float64), sol.n, sol.f_flagellum,
                               a.mu_a, a.zeta, a.mu, self.energy_weight, self.w)
        return float(p_a), float(p_d)

    def motor_rates(self, n_expl: np.ndarray, delta_dot: np.ndarray, h: float) -> np.ndarray:
        """dn_pm/dt (2, Nf) with n_new = n_expl + h dn/dt in the (linear) reaction and
        diffusion, n_expl = (n_plus, n_minus) (2, Nf) (docs/model.md section 5.2):

        (1 - h dR/dn - h D L) dn/dt = R(n_expl) + D L n_expl, L the no-flux Laplacian,
        a tridiagonal system per filament (compiled, sperm.dynein.implicit_rates).
        """
        n_expl = np.asarray(n_expl, dtype=np.float64)
        return implicit_rates(n_expl[0], n_expl[1], np.asarray(delta_dot, dtype=np.float64),
                              float(h), self.model.kinetics)
