"""The flow on one body: the disturbance velocity u^d at its flagellum and its head's tractions.

Paper Eq. (17), docs/model.md §7.3, §7.4. The disturbance velocity of one body at its
flagellum points is

    u^d = K[f_f] + H[f_h] + u_inc,

its own flagellum's nonlocal part K (sperm.hydro.slender), its head's single layer H
(zero for a clamped filament) and a velocity incident from outside the body u_inc;
its head's tractions solve the no-slip condition with the flow incident on the head,
A_hh f_h = S (rigid velocity) - A_hf f_f - u_ext (sperm.hydro.coupling.HeadCoupling).
For one body in the fluid both incident flows are zero (``incident=None``, every
number as without them); a layer of several bodies passes the flow of the other
bodies' point forces (sperm.swimmer.Swimmer.sources) at this body's targets
(Swimmer.targets). Velocities in the units of the Stokeslet sums (those of u^d).
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit

from flowviz.stokes.kernel_choice import double_exact
from flowviz.stokes.near_field import velocity_serial
from sperm.hydro import slender
from sperm.hydro.coupling import body_points
from sperm.hydro.slender import nonlocal_core

__all__ = ["Disturbance"]


@njit(cache=True)
def _disturbance_core(x, phi, f, nonlocal_args, exact, x0, R, f_head_body, junction, plan):
    """u^d = K[f_f] + H[f_h] (Nf, 3), lab frame, of a free swimmer in one compiled call
    (:meth:`Disturbance.velocity`, docs/model.md §7.4): K by sperm.hydro.slender's
    nonlocal_core (``nonlocal_args`` its (w, S, D1 weights)), H at the body-frame points
    R^T (x - x0) + x_junction by the head's serial single layer
    (flowviz.stokes.near_field.velocity_serial with the layer's ``plan``,
    SingleLayer.serial_plan), rotated to the lab frame, H R^T."""
    w, self_sum, d1w = nonlocal_args
    u = nonlocal_core(x, phi, f, w, self_sum, d1w, exact)
    xb = body_points(x, x0, R, junction)
    h = np.empty(xb.shape)
    velocity_serial(xb, f_head_body, exact, h, *plan)
    for j in range(u.shape[0]):
        for a in range(3):
            u[j, a] += h[j, 0] * R[a, 0] + h[j, 1] * R[a, 1] + h[j, 2] * R[a, 2]
    return u


class Disturbance:
    """The disturbance velocity of one body and its head's tractions (module docstring).

    Parameters
    ----------
    nf : int
        Grid points of the flagellum.
    nonlocal_ : bool
        False (hydrodynamics "local"): u^d = 0 and A_hf = 0, H = 0.
    head : sperm.hydro.head.HeadModel or None
        The free head's mesh and single layer (None: a clamped filament, H = 0).
    coupling : sperm.hydro.coupling.HeadCoupling or None
        Its coupling to the flagellum (None with ``head``).
    rule : str
        The regular rule of H on the elements not near a point (Params.disturbance_rule).
    n_head : int
        Elements of the head's mesh (the shape of a clamped filament's zero tractions).
    """

    def __init__(self, nf: int, nonlocal_: bool, head, coupling, rule: str,
                 n_head: int) -> None:
        self.nf = nf
        self.nonlocal_ = nonlocal_
        self.head = head
        self.coupling = coupling
        self.rule = rule
        self.n_head = n_head
        self._nonlocal_args = slender.nonlocal_args(nf)  # (w, S, D1 weights) of K

    @functools.cached_property
    def _plan(self) -> tuple:
        """The serial plan of the head's single layer with the rule of H (built on first use)."""
        return self.head.layer_of(self.rule).serial_plan()

    def head_traction(self, sol, precision: str = "double", incident=None) -> np.ndarray:
        """Head tractions on the fluid in the BODY frame, (Nh, 3) (zeros if clamped).

        f_h = A_hh^-1 [S (v(0) + dphi/dt(0) e_z x (x_h - x(0))) - A_hf f_f - u_ext]
        (sperm.hydro.coupling.HeadCoupling.traction; ``precision`` "single" applies
        A_hh^-1 in float32, as the time step's u^d does; ``incident`` u_ext (Nh, 3) at
        the collocation points, lab frame, or None: zero). Rotate to the lab frame with
        ``f @ sol.rotation.T``.
        """
        if self.coupling is None:
            return np.zeros((self.n_head, 3))
        return self.coupling.traction(sol, precision, incident)

    def velocity(self, sol, f_head_body: np.ndarray, incident=None) -> np.ndarray:
        """u^d = K[f_f] + H[f_h] + u_inc at the grid points, (Nf, 3), lab frame (paper Eq. (17)).

        H by the head's single layer with the regular rule ``rule`` on the elements not
        near a point (docs/model.md §7.4), f_head_body (Nh, 3) body frame as
        :meth:`head_traction` gives it; K + H in one compiled call. Zero for
        hydrodynamics "local" (no flow reaches a body: ``incident`` is not taken); H = 0
        for a clamped filament. ``incident`` u_inc (Nf, 3) at the flagellum's nodes, lab
        frame, or None: zero.
        """
        if not self.nonlocal_:
            return np.zeros((self.nf, 3))
        if self.coupling is None:
            u = nonlocal_core(sol.x, sol.phi, sol.f_flagellum, *self._nonlocal_args,
                              double_exact())
        else:
            f_hb = np.ascontiguousarray(f_head_body, dtype=np.float64)
            if f_hb.shape != (self.n_head, 3):
                raise ValueError(f"f_head_body must have shape ({self.n_head}, 3), "
                                 f"got {f_hb.shape}")
            u = _disturbance_core(sol.x, sol.phi, sol.f_flagellum, self._nonlocal_args,
                                  double_exact(), sol.x0, sol.rotation, f_hb,
                                  self.coupling.junction, self._plan)
        if incident is not None:
            incident = np.asarray(incident, dtype=np.float64)
            if incident.shape != (self.nf, 3):
                raise ValueError(f"incident must have shape ({self.nf}, 3), got "
                                 f"{incident.shape}")
            u = u + incident
        return u
