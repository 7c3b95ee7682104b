"""The coupling of the head to the flagellum: the junction rule, the head's force and
torque functionals, the head tractions and the head rows of the border.

docs/model.md section 7.3 (the paper's boundary integral of the head with the
flagellum's flow, its discretisation and the head traction). The head is a rigid
spheroid clamped to the flagellum at its +x pole, the junction x(0); in its body
frame (centre at the origin, major axis along e_x) its single layer A_hh is built
once (sperm.hydro.head.HeadModel). The flagellum acts on the head through the
flagellum-to-head operator A_hf f_f = sum_j w_j G(x_h - x_j) f_f,j, whose line rule
(:class:`JunctionRule`) grades the first panel towards the junction; the head acts
on the flagellum's balances through the three border rows of the coupled system
(:meth:`HeadCoupling.border_weights`, :attr:`HeadCoupling.resistance`), and its
tractions follow from the solution (:meth:`HeadCoupling.traction`).
sperm.system assembles the coupled system with them (sperm.swimmer.Swimmer solves it).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from flowviz.runfile import checks
from flowviz.stokes.kernel_choice import double_exact
from flowviz.stokes.pair_sums import PAD
from flowviz.stokes.sums import Sources3
from flowviz.stokes.target_loops import pack_sources, serial_sum, serial_sum3

__all__ = [
    "JUNCTION_GAUSS",
    "JUNCTION_LEVELS",
    "MIRROR_SIGN",
    "MIRROR_TOL",
    "HeadCoupling",
    "Junction",
    "JunctionRule",
    "body_points",
    "border_weights",
    "ez_cross",
    "mirror_plan",
]

#: first panel of the flagellum-to-head rule: Gauss points per sub-panel, grading levels
JUNCTION_GAUSS = 4
JUNCTION_LEVELS = 8
_PAD = PAD["double"]  # the padding of the packed sources of the compiled sums


def ez_cross(v: np.ndarray) -> np.ndarray:
    """e_z x v = (-v_y, v_x, 0) for (..., 3) arrays v: np.cross(e_z, v) exactly, at a
    tenth of its cost (the torque arms and rotation fields of the planar motion)."""
    out = np.zeros(v.shape)
    out[..., 0] = -v[..., 1]
    out[..., 1] = v[..., 0]
    return out


@njit(cache=True, fastmath={"reassoc", "contract"})
def _matvec(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """a @ x for a float64 or float32 matrix a and a float64 x, summed in float64; serial
    (the time step must not start BLAS threads on a shared machine).

    'reassoc' lets LLVM vectorise the row sums (the sums change at round-off, 7e-16
    relative; its speed-up is in benchmarks/README.md). The product is
    memory-bound: a float32 a halves its traffic (docs/model.md section 7.3).
    """
    m, n = a.shape
    out = np.zeros(m)
    for i in range(m):
        acc = 0.0
        for j in range(n):
            acc += a[i, j] * x[j]
        out[i] = acc
    return out


#: z -> -z, the head's mirror plane (the swimmer's plane): the signs of the mirrored
#: components of a vector field
MIRROR_SIGN = np.array([1.0, 1.0, -1.0])
#: the largest relative mirror defect of A_hh^-1 and of a right-hand side for which
#: the mirror-reduced product is used (round-off is 1e-15; docs/model.md §7.3)
MIRROR_TOL = 1e-10


def mirror_plan(collocation: np.ndarray, a_inv: np.ndarray):
    """The z -> -z mirror symmetry of the head's elements, for the reduced product, or None.

    Element e's mirror is the element whose collocation point is e's reflected one.
    A planar swimmer's right-hand sides u are mirror-symmetric, u_a(e') = sigma_a u_a(e)
    (sigma = MIRROR_SIGN), and so are their tractions A^-1 u; an element that is its
    own mirror has u_z = f_z = 0. Keeping one element of each pair (all three
    components) and the x, y components of the self-mirrored ones gives n ~ 3 Nh / 2
    unknowns and the (n, n) matrix B = R A^-1 E (E expands a reduced field, R restricts
    to the kept components): f = E B R u, a quarter of the product's memory traffic.

    Returns (B, keep, partner, sign, zero): keep (n,) the kept full indices, partner
    (n,) their mirror components (-1 for a self-mirrored element's x, y), sign (n,)
    sigma of each, zero the full indices of the self-mirrored z components. None if
    the points are not mirror-symmetric to 1e-12 of their extent or A^-1 is not to
    MIRROR_TOL (then the full product serves).
    """
    from scipy.spatial import cKDTree

    nh = collocation.shape[0]
    distance, mirror = cKDTree(collocation).query(collocation * MIRROR_SIGN)
    if (distance.max() > 1e-12 * np.abs(collocation).max()
            or not np.array_equal(mirror[mirror], np.arange(nh))):
        return None
    # A^-1 maps mirror-symmetric fields to mirror-symmetric ones (two random probes)
    rng = np.random.default_rng(0)
    for _ in range(2):
        u = rng.standard_normal((nh, 3))
        u = 0.5 * (u + u[mirror] * MIRROR_SIGN)
        f = (a_inv @ u.ravel()).reshape(nh, 3)
        if np.abs(f[mirror] * MIRROR_SIGN - f).max() > MIRROR_TOL * np.abs(f).max():
            return None
    keep, partner, sign, zero = [], [], [], []
    for e in range(nh):
        if mirror[e] < e:
            continue
        for a in range(3):
            if mirror[e] == e and a == 2:
                zero.append(3 * e + 2)
                continue
            keep.append(3 * e + a)
            partner.append(-1 if mirror[e] == e else 3 * mirror[e] + a)
            sign.append(MIRROR_SIGN[a])
    keep, partner = np.array(keep), np.array(partner)
    sign = np.array(sign)
    B = a_inv[np.ix_(keep, keep)].copy()
    paired = partner >= 0
    B[:, paired] += a_inv[np.ix_(keep, partner[paired])] * sign[paired]
    return B, keep, partner, sign, np.array(zero, dtype=np.int64)


@njit(cache=True)
def _mirror_matvec(b, keep, partner, sign, zero, a_inv, u):
    """A^-1 u (3 Nh,) by the mirror-reduced product E B R u of :func:`mirror_plan` if u is
    mirror-symmetric to MIRROR_TOL of max |u|, else by the full product (:func:`_matvec`);
    b and a_inv of one precision (float32 or float64), sums in float64. An empty
    ``keep`` (no plan) takes the full product."""
    if keep.shape[0] == 0:
        return _matvec(a_inv, u)
    size = 0.0
    defect = 0.0
    for k in range(keep.shape[0]):
        size = max(size, abs(u[keep[k]]))
        if partner[k] >= 0:
            defect = max(defect, abs(u[partner[k]] - sign[k] * u[keep[k]]))
    for k in range(zero.shape[0]):
        defect = max(defect, abs(u[zero[k]]))
    if defect > MIRROR_TOL * size:
        return _matvec(a_inv, u)
    reduced = np.empty(keep.shape[0])
    for k in range(keep.shape[0]):
        reduced[k] = u[keep[k]]
    fr = _matvec(b, reduced)
    out = np.zeros(u.shape[0])
    for k in range(keep.shape[0]):
        out[keep[k]] = fr[k]
        if partner[k] >= 0:
            out[partner[k]] = sign[k] * fr[k]
    return out


@njit(cache=True)
def _slip(scale, v_t0, v_n0, omega, spin, incident, external):
    """S (v(0) + dphi/dt(0) e_z x (x_h - x(0))) - A_hf f_f - u_ext at the collocation
    points, raveled (3 Nh,): the right-hand side of the head's tractions, paper Eqs. (27),
    (29); spin (Nh, 3) the rotation field e_z x (x_h - x(0)), incident (Nh, 3) A_hf f_f,
    external (Nh, 3) the flow incident from outside the body, u_ext (zero for one body;
    zeros leave every number as without it)."""
    nh = spin.shape[0]
    u = np.empty(3 * nh)
    for e in range(nh):
        u[3 * e] = scale * (v_t0 + omega * spin[e, 0]) - incident[e, 0] - external[e, 0]
        u[3 * e + 1] = scale * (v_n0 + omega * spin[e, 1]) - incident[e, 1] - external[e, 1]
        u[3 * e + 2] = scale * (omega * spin[e, 2]) - incident[e, 2] - external[e, 2]
    return u


class JunctionRule:
    """The flagellum-to-head line rule of A_hf (docs/model.md section 7.3).

    The trapezoid weights s_weight at the grid points, except on the first
    panel [x_0, x_1], which starts ON the head (x_0 is its pole vertex): there
    f_f is interpolated linearly along the chord and integrated by Gauss-Legendre
    points on sub-panels graded geometrically towards s = 0 ([0, 2^-m], ...,
    [1/4, 1/2], [1/2, 1] of the panel). Lumped at x_0 by the trapezoid, the
    panel's point force ds/2 f_f(0) sits next to the collocation points around
    the pole (distance ~ the element size) and the lagged flagellum-head loop
    u^d(0) -> f_f(0) -> f_h -> u^d(0) gets a gain ~ ds / (element size): measured
    1.15 at Nf = 41, Nh = 1280 (the scheme diverges for a gain > 1), 0.58 with
    the graded panel rule.

    Parameters
    ----------
    s_weight : (Nf,) float array
        The trapezoid weights of the flagellum's grid (sperm.flagellum.s_weight).
    """

    def __init__(self, s_weight: np.ndarray) -> None:
        nf = s_weight.shape[0]
        self.nf = nf
        nodes, weights = np.polynomial.legendre.leggauss(JUNCTION_GAUSS)
        edges = np.concatenate([[0.0], 2.0 ** -np.arange(JUNCTION_LEVELS, -1, -1)])
        lo, hi = edges[:-1, None], edges[1:, None]
        #: (Q,) the first panel's graded Gauss points, as fractions of the panel
        self.panel_sigma = (0.5 * (lo + hi) + 0.5 * (hi - lo) * nodes).ravel()
        #: (Q,) their weights (in s)
        self.panel_weight = (0.5 * (hi - lo) * weights).ravel() / (nf - 1)
        #: (2, Q) the weights of f_f(0) and f_f(1) at them: the panel weights times the
        #: chord's linear interpolation (1 - sigma, sigma)
        self.panel_split = self.panel_weight * np.stack([1.0 - self.panel_sigma,
                                                         self.panel_sigma])
        #: (Nf,) node weights of A_hf without the first panel
        self.node_weight = s_weight.copy()
        self.node_weight[0] -= 0.5 / (nf - 1)
        self.node_weight[1] -= 0.5 / (nf - 1)

    def sources(self, xb: np.ndarray, fb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Source points and point forces of A_hf f_f, body frame (docs/model.md §7.3).

        Parameters
        ----------
        xb, fb : (Nf, 3) float arrays
            The flagellum's nodes and f_f in the body frame.

        Returns
        -------
        points, forces : (Nf + Q, 3) float arrays
            The grid points with the trapezoid weights but the first panel's, then
            the first panel's Q graded Gauss points.
        """
        fb = np.ascontiguousarray(fb, dtype=np.float64)
        return self.points(xb), _rule_forces(fb, self.node_weight, self.panel_split)

    def points(self, xb: np.ndarray) -> np.ndarray:
        """The points of :meth:`sources`, (Nf + Q, 3): the nodes, then the first panel's."""
        return _rule_points(np.ascontiguousarray(xb, dtype=np.float64), self.panel_sigma)


@njit(cache=True)
def _rule_points(xb, sigma):
    """:meth:`JunctionRule.points`: xb (Nf, 3), then xb_0 + sigma_q (xb_1 - xb_0)."""
    nf, q = xb.shape[0], sigma.shape[0]
    out = np.empty((nf + q, 3))
    out[:nf] = xb
    for j in range(q):
        for c in range(3):
            out[nf + j, c] = xb[0, c] + sigma[j] * (xb[1, c] - xb[0, c])
    return out


@njit(cache=True)
def _rule_forces(fb, node_weight, panel_split):
    """The forces of :meth:`JunctionRule.sources`, (Nf + Q, 3): node_weight_j fb_j, then
    the first panel's split of fb_0 and fb_1 at its Q points."""
    nf, q = fb.shape[0], panel_split.shape[1]
    out = np.empty((nf + q, 3))
    for j in range(nf):
        for c in range(3):
            out[j, c] = node_weight[j] * fb[j, c]
    for j in range(q):
        for c in range(3):
            out[nf + j, c] = panel_split[0, j] * fb[0, c] + panel_split[1, j] * fb[1, c]
    return out


@njit(cache=True)
def _to_body(v, R):
    """Vectors v (N, 3) in the body frame, v R = (R^T v_j)_j."""
    out = np.empty(v.shape)
    for j in range(v.shape[0]):
        for c in range(3):
            out[j, c] = v[j, 0] * R[0, c] + v[j, 1] * R[1, c] + v[j, 2] * R[2, c]
    return out


class Junction(NamedTuple):
    """The head's constants of the compiled tractions (:func:`_traction_core`): the
    junction x(0) (3,), the collocation points (Nh, 3) and their rotation field e_z x
    (x_h - x(0)) (``spin``), all body frame, S (``scale``), whether A_hf is kept
    (``nonlocal_``) and the :class:`JunctionRule`'s node_weight, panel_split and
    panel_sigma."""

    junction: np.ndarray
    collocation: np.ndarray
    spin: np.ndarray
    scale: float
    nonlocal_: bool
    node_weight: np.ndarray
    panel_split: np.ndarray
    panel_sigma: np.ndarray


@njit(cache=True)
def _traction_core(x, x0, R, f, motion, external, head, a_inv, mirror, exact):
    """:meth:`HeadCoupling.traction` in one compiled call: the body-frame sources of
    A_hf f_f (:meth:`JunctionRule.sources`), their Stokeslet sum at the collocation
    points (flowviz.stokes.target_loops.serial_sum, ``exact`` its double kernel; zero if not
    ``head.nonlocal_``), the slip (:func:`_slip`, with the external incident flow
    ``external`` (Nh, 3), body frame) and the product with A_hh^-1 (``a_inv``, or its
    float32 copy; mirror-reduced by ``mirror``, the (B, keep, partner, sign, zero) of
    :func:`mirror_plan` in the same precision, :func:`_mirror_matvec`); (Nh, 3), body
    frame. x, f (Nf, 3) lab frame, R = R(phi(0)), motion = (v_t0, v_n0, dphi/dt(0)),
    ``head`` the :class:`Junction`."""
    nh = head.collocation.shape[0]
    incident = np.zeros((nh, 3))
    if head.nonlocal_:
        points = _rule_points(body_points(x, x0, R, head.junction), head.panel_sigma)
        forces = _rule_forces(_to_body(f, R), head.node_weight, head.panel_split)
        serial_sum(head.collocation, pack_sources(points, forces, _PAD), incident, exact)
    u = _slip(head.scale, motion[0], motion[1], motion[2], head.spin, incident, external)
    b, keep, partner, sign, zero = mirror
    return _mirror_matvec(b, keep, partner, sign, zero, a_inv, u).reshape((nh, 3))


@njit(cache=True)
def _border_sums_core(x, x0, R, junction, panel_sigma, packed, exact):
    """:meth:`HeadCoupling.border_sums` (A_hf nonlocal) in one compiled call: the rule's
    points in the body frame and the three sums at the packed q_k sources
    (flowviz.stokes.target_loops.serial_sum3), (3, Nf + Q, 3)."""
    points = _rule_points(body_points(x, x0, R, junction), panel_sigma)
    out = np.zeros((3, points.shape[0], 3))
    serial_sum3(points, packed, out, exact)
    return out


@njit(cache=True)
def body_points(x, x0, R, junction):
    """Points x (Nf, 3) in the head's body frame, R^T (x - x0) + x_junction (docs §7.3):
    :func:`_to_body` of x - x0, plus the junction."""
    out = _to_body(x - x0, R)
    for j in range(x.shape[0]):
        for c in range(3):
            out[j, c] += junction[c]
    return out


@njit(cache=True)
def border_weights(p, t0, n0, x, x0, s_weight, node_weight, panel_split, R):
    """w_j g_k(x_j) (3, Nf, 3) of :meth:`HeadCoupling.border_weights` from the sums
    P_k (3, Nf + Q, 3) at the points of :meth:`JunctionRule.sources` (body frame).

    g_0 = t(0), g_1 = n(0), g_2 = e_z x (x_j - x0), times w_j, minus R applied to the
    adjoint of the rule's forces: node_weight_j P_k,j, plus on the first panel's two
    nodes sum_q panel_split[j, q] P_k,Nf+q (the chord's linear interpolation).
    """
    nf, q = x.shape[0], panel_split.shape[1]
    g = np.empty((3, nf, 3))
    v = np.empty(3)
    for j in range(nf):
        w = s_weight[j]
        for c in range(3):
            g[0, j, c] = w * t0[c]
            g[1, j, c] = w * n0[c]
        g[2, j, 0] = -w * (x[j, 1] - x0[1])
        g[2, j, 1] = w * (x[j, 0] - x0[0])
        g[2, j, 2] = 0.0
    for k in range(3):
        for j in range(nf):
            for c in range(3):
                v[c] = node_weight[j] * p[k, j, c]
            if j < 2:
                for m in range(q):
                    for c in range(3):
                        v[c] += panel_split[j, m] * p[k, nf + m, c]
            for c in range(3):
                g[k, j, c] -= R[c, 0] * v[0] + R[c, 1] * v[1] + R[c, 2] * v[2]
    return g


class HeadCoupling:
    """The free head's coupling to the flagellum (docs/model.md section 7.3).

    Precomputed in the body frame: the rows q_k = w_k^T A_hh^-1 of the force (along
    t(0), n(0)) and torque (about the junction, along e_z) functionals, and the
    3 x 3 resistance of the unit motions (v_t(0), v_n(0), dphi/dt(0)).

    Parameters
    ----------
    head : sperm.hydro.head.HeadModel
        The head's mesh and single layer, body frame.
    rule : JunctionRule
        The flagellum-to-head line rule.
    scale : float
        S = Sp^4 / xi_perp, the velocity scale of the head's boundary integral
        (docs/model.md Eq. (1.1)).
    nonlocal_ : bool
        False drops the flagellum-head interaction (A_hf = 0; hydrodynamics "local").
    """

    def __init__(self, head, rule: JunctionRule, scale: float, nonlocal_: bool) -> None:
        self.head = head
        self.rule = rule
        self.scale = scale
        self.nonlocal_ = nonlocal_
        self.junction = head.junction.copy()
        self.collocation = head.collocation  # where the no-slip A f = w holds
        #: flat centroids - x(0), body frame (the torque arms)
        self.arm = head.centroids - self.junction
        # inverse of the deflated single layer (docs §3.4, §7.3), C order for _matvec
        self.A_inv = np.ascontiguousarray(head.A_inv)
        #: its float32 copy, which the per-step tractions apply (:meth:`traction`)
        self.A_inv32 = np.ascontiguousarray(head.A_inv32)
        #: the mirror-reduced products (:func:`mirror_plan`): {precision: (B, keep,
        #: partner, sign, zero)}, empty arrays if the head is not mirror-symmetric
        plan = mirror_plan(self.collocation, self.A_inv)
        none = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64))
        self.mirror = {
            "double": (np.zeros((0, 0)), *none) if plan is None else plan,
            "single": ((np.zeros((0, 0), np.float32), *none) if plan is None
                       else (plan[0].astype(np.float32), *plan[1:])),
        }
        nh = head.n_triangles
        functionals = np.zeros((3, nh, 3))
        functionals[0, :, 0] = head.areas
        functionals[1, :, 1] = head.areas
        functionals[2] = head.areas[:, None] * ez_cross(self.arm)
        self.q = (functionals.reshape(3, -1) @ self.A_inv).reshape(3, nh, 3)
        #: the q_k at the collocation points, packed once for the border rows' sums
        self.q_sources = Sources3(self.collocation, self.q)
        #: e_z x (x_c - x(0)) at the collocation points: the rigid field of dphi/dt(0) = 1
        self.spin = ez_cross(self.collocation - self.junction)
        unit = np.zeros((3, nh, 3))  # rigid fields of v_t0, v_n0, dphi/dt(0), body frame
        unit[0, :, 0] = 1.0
        unit[1, :, 1] = 1.0
        unit[2] = self.spin
        #: (3, 3) S times the functionals of the unit motions: the border block D
        self.resistance = scale * (self.q.reshape(3, -1) @ unit.reshape(3, -1).T)
        #: the constants of the compiled tractions
        self.constants = Junction(self.junction, self.collocation, self.spin, float(scale),
                                  bool(nonlocal_), rule.node_weight, rule.panel_split,
                                  rule.panel_sigma)
        self._no_incident = np.zeros((nh, 3))  # u_ext of one body

    def body_points(self, sol) -> np.ndarray:
        """Flagellum points of a solution in the head's body frame, R^T (x - x0) + x_junction,
        (Nf, 3)."""
        return body_points(sol.x, sol.x0, sol.rotation, self.junction)

    def border_sums(self, R, x, x0) -> np.ndarray:
        """The sums P_k (3, Nf + Q, 3) of the border rows at the points of
        :meth:`JunctionRule.sources`, body frame (docs §7.3; zeros for A_hf = 0).

        P_k(x_j) = sum_e G(x_j - x_e) q_k,e is the transpose of the flagellum-to-head
        operator A_hf applied to the functional rows q_k = w_k^T A_hh^-1: the three
        sums at the same pairs in one pass (flowviz.stokes.sums.stokeslet_sum3), at
        the sources packed once (:attr:`q_sources`). R, x, x0 as in :meth:`border_weights`.
        """
        if not self.nonlocal_:
            return np.zeros((3, x.shape[0] + self.rule.panel_sigma.shape[0], 3))
        return _border_sums_core(x, x0, R, self.junction, self.rule.panel_sigma,
                                 self.q_sources.packed, double_exact())

    def border_weights(self, R, t, n, x, x0, s_weight) -> np.ndarray:
        """The weights g of the global force (along t(0), n(0)) and torque balances, docs §7.3.

        sum_j w_j g_k(x_j) . f_f,j + S (R_k . (v_t0, v_n0, phidot_0)) = 0 with
        g_0 = t(0) - P_0, g_1 = n(0) - P_1, g_2 = e_z x (x - x0) - P_2, where
        P_k are the sums of :meth:`border_sums` (the adjoint of A_hf applied to q_k;
        sperm.system.border_rows builds the border rows from the same two steps in one
        compiled call after the sums).

        Parameters
        ----------
        R : (3, 3) float array
            R(phi(0)), the head's orientation (body frame -> lab frame).
        t, n, x : (Nf, 3) float arrays
            Its tangents, normals and points, lab frame.
        x0 : (3,) float array
            The junction x(0).
        s_weight : (Nf,) float array
            The quadrature weights w_j in s.

        Returns
        -------
        (3, Nf, 3) float array
            w_j g_k(x_j), lab frame; S R is :attr:`resistance`.
        """
        return border_weights(self.border_sums(R, x, x0), t[0], n[0], x, x0, s_weight,
                               self.rule.node_weight, self.rule.panel_split, R)

    def traction(self, sol, precision: str = "double", incident=None) -> np.ndarray:
        """Head tractions on the fluid in the BODY frame, (Nh, 3).

        f_h = A_hh^-1 [S (v(0) + dphi/dt(0) e_z x (x_h - x(0))) - A_hf f_f - u_ext],
        paper Eqs. (27), (29);
        A_hf f_f = sum_j w_j G(x_h - x_j) f_f,j. Rotate to the lab frame with
        ``f @ sol.rotation.T``. ``incident`` : None (one body: u_ext = 0) or the flow
        incident on the head from outside the body, u_ext (Nh, 3) at the collocation
        points (:meth:`collocation_points`), lab frame, in the units of the Stokeslet sums
        (those of A_hf f_f and of u^d: the sums of other bodies' point forces). With it
        the head's force and torque balances gain the known terms q_k . u_ext (body
        frame) on the right-hand side of the border rows (docs/model.md §7.3), which a
        layer of several bodies adds. ``precision`` "single" applies A_hh^-1 in its
        float32 copy, summed in float64: about 3e-8 relative to the float64 product
        (entries rounded to 2^-24, errors of random sign) at half the memory traffic of
        this memory-bound product, for the time step's disturbance velocity; "double"
        (the records) keeps the cell force- and torque-free to round-off. A planar
        swimmer's right-hand side is mirror-symmetric in its plane, so the product is
        the mirror-reduced one (:func:`mirror_plan`, a quarter of the traffic) where the
        head's mesh is symmetric, the full one otherwise (docs/model.md §7.3).
        """
        precision = checks.precision(precision)
        a_inv = self.A_inv if precision == "double" else self.A_inv32
        R = sol.rotation
        if incident is None:
            external = self._no_incident
        else:
            external = np.asarray(incident, dtype=np.float64)
            if external.shape != self.collocation.shape:
                raise ValueError(f"incident must have shape {self.collocation.shape}, got "
                                 f"{external.shape}")
            external = _to_body(np.ascontiguousarray(external), R)
        motion = (float(sol.v_t0), float(sol.v_n0), float(sol.omega))
        return _traction_core(sol.x, sol.x0, R, sol.f_flagellum, motion, external,
                              self.constants, a_inv, self.mirror[precision], double_exact())

    def collocation_points(self, R, x0) -> np.ndarray:
        """The collocation points in the lab frame, x0 + R (x_h - x_junction), (Nh, 3):
        where the head's no-slip holds (the targets of an incident flow u_ext)."""
        return x0 + (self.collocation - self.junction) @ R.T
