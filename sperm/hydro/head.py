"""The head: a rigid prolate spheroid by a single-layer boundary-element method.

The velocity of the head surface is the single layer of its tractions plus the
flagellum's contribution (paper Eq. (21)); discretised with one traction
vector f_j per element e_j (paper Eq. (27); docs/model.md section 3):

    sum_j A_ij f_j = w_i,     A_ij = int_{e_j} G(x_i - y) dS(y)   (3 x 3 blocks),

where G is the Stokeslet without 1/(8 pi mu) (flowviz.stokes.stokeslet) and w the
velocity scaled as in docs/model.md Eq. (1.1): w = (Sp^4/xi_perp) u in the
swimmer's units, w = 8 pi mu u in a resistance problem (section 3.1).

Curved elements (default; docs/model.md §3.3, Eqs. (3.3b)-(3.3d)):
e_j is the radial projection P(T_j) of the mesh's flat triangle T_j onto the
spheroid, so the elements tile the true surface exactly and the traction is
constant on each; the integrals use the flat triangle as parameter plane
(flowviz.stokes.single_layer.SingleLayer with ``semi_axes``). Collocation: x_i = P(c_i),
the image of the flat centroid (``collocation``). Traction integrals (force,
torque) are over the curved elements: areas a_j = int_{e_j} dS and torque arms
the element centroids int_{e_j} y dS / a_j, by the head rule (the run file's
``head_area`` and head_rule HEAD_RULE + CURVED_SUFFIX). Against the flat
elements (``curved=False``, the inscribed polyhedron, collocation on the
spheroid), the largest no-slip error between collocation points falls from
4.5 % to 0.6 % of the head speed at Nh = 320 on the default head (second
order in h), and the resistance errors by 6-40x (torques) and 24-6500x
(forces), now third order, for the same unknowns and the same step cost.

A (3Nh x 3Nh, body frame: centre at the origin, major axis along e_x, junction
at the +x pole vertex) is assembled once per mesh by
flowviz.stokes.single_layer.SingleLayer.matrix. A uniform normal traction makes no flow
on a closed surface, so A n ~ 0: A is deflated to A + n (a n)^T (a the areas,
n the elements' mean unit normals; section 3.4), which is well
conditioned and has the same solutions for velocities in the range of A up to
the pressure-like part c n (no force, no torque). Its LU factors are kept, and
its explicit inverse (the swimmer applies it once per step) is formed on first use.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
import scipy.linalg

from flowviz.runfile import checks
from flowviz.stokes.mesh import (
    JUNCTION_VERTEX,
    project_onto_spheroid,
    spheroid_mesh,
)
from flowviz.stokes.rules import CURVED_SUFFIX, HEAD_RULE
from flowviz.stokes.single_layer import SingleLayer

__all__ = ["HeadModel", "UnitResponses", "head_resistance"]


class UnitResponses(NamedTuple):
    """Tractions of the six unit rigid motions and their net forces and torques.

    tractions : (6, Nh, 3); entry k solves A f = w_k with w_k the rigid velocity
        of unit motion k at the collocation points: k = 0, 1, 2 translation along e_x,
        e_y, e_z; k = 3, 4, 5 rotation about e_x, e_y, e_z through ``point``.
    force_torque : (6, 6); column k is (F, T) = (sum_j a_j f_j,
        sum_j a_j (c_j - point) x f_j) of response k (c_j the element centroids).
    point : (3,) the centre of rotation and of the torques.

    Scaled units: physical tractions are (w/u) f, i.e. 8 pi mu f for a resistance
    problem (so 8 pi force_torque is the resistance matrix for mu = 1) and
    (Sp^4/xi_perp) f in the swimmer's units.
    """

    tractions: np.ndarray
    force_torque: np.ndarray
    point: np.ndarray


class HeadModel:
    """Boundary elements of the head in the body frame (docs/model.md section 3).

    Parameters
    ----------
    semi_axes : (a1, a2, a3), a1 >= a2 = a3 > 0, major axis along e_x
    n_triangles : Nh, one of flowviz.stokes.mesh.HEAD_MESH_SIZES
    curved : True (default): the elements are the flat triangles' radial projections
        onto the spheroid; False: the flat triangles (the inscribed polyhedron, kept
        for comparison)

    Attributes
    ----------
    semi_axes : tuple of 3 floats
    vertices : (Nv, 3) float64, triangles : (Nh, 3) int32  (flowviz.stokes.mesh)
    centroids : (Nh, 3) element centroids int_e y dS / a_e, the torque arms (the flat
        centroids if not curved)
    normals : (Nh, 3) the elements' mean outward unit normals (flat normals if not curved)
    collocation : (Nh, 3) flat centroids projected radially onto the spheroid, where A f = w
    areas : (Nh,) element areas, the weights of head integrals
    junction : (3,) the +x pole vertex (a1, 0, 0), where the flagellum starts
    A : (3Nh, 3Nh) single-layer matrix (nearly singular: A n ~ 0, section 3.4)
    A_deflated : A + n (a n)^T, invertible; lu its LU factors (scipy.linalg.lu_factor);
        A_inv its explicit inverse and A_inv32 in float32 (formed on first use)
    rule : name of the regular triangle rule (flowviz.stokes.rules.HEAD_RULE)
    head_rule : the run file's head_rule, rule + CURVED_SUFFIX if curved
    layer : the flowviz.stokes.single_layer.SingleLayer of the mesh
    """

    def __init__(self, semi_axes, n_triangles: int, curved: bool = True) -> None:
        self.semi_axes = checks.semi_axes("semi_axes", semi_axes, prolate=True)
        self.curved = checks.boolean("curved", curved)
        self.vertices, self.triangles = spheroid_mesh(self.semi_axes, n_triangles)
        self.layer = SingleLayer(self.vertices, self.triangles, HEAD_RULE,
                                 self.semi_axes if self.curved else None)
        self.rule = self.layer.rule
        #: the mesh's SingleLayer for each regular rule asked for (:meth:`single_layer`)
        self._layers = {self.rule: self.layer}
        self.head_rule = self.rule + CURVED_SUFFIX if self.curved else self.rule
        self.centroids = self.layer.element_centroids
        self.areas = self.layer.areas
        self.normals = self.layer.element_normals
        self.collocation = project_onto_spheroid(self.layer.centroids, self.semi_axes)
        self.junction = self.vertices[JUNCTION_VERTEX].copy()
        self.A = self.layer.matrix(self.collocation)
        normals = self.normals.ravel()
        self.A_deflated = self.A + np.outer(normals, (self.areas[:, None] * self.normals).ravel())
        self.lu = scipy.linalg.lu_factor(self.A_deflated)

    @functools.cached_property
    def A_inv(self) -> np.ndarray:
        """Explicit inverse of A_deflated (3Nh x 3Nh), formed on first use (the time step
        applies it once per step): A_inv w solves A f = w for w in the range of A (see solve)."""
        return scipy.linalg.lu_solve(self.lu, np.eye(self.A.shape[0]))

    @functools.cached_property
    def A_inv32(self) -> np.ndarray:
        """A_inv in float32 (half the memory traffic of the per-step product)."""
        return self.A_inv.astype(np.float32)

    @property
    def n_triangles(self) -> int:
        """Number of elements Nh."""
        return int(self.triangles.shape[0])

    def _field(self, name: str, values) -> np.ndarray:
        """A per-element vector field as a finite (Nh, 3) float64 array, else ValueError."""
        arr = np.asarray(values, dtype=np.float64)
        nh = self.n_triangles
        if arr.shape == (3 * nh,):
            arr = arr.reshape(nh, 3)
        if arr.shape != (nh, 3):
            raise ValueError(f"{name} must have shape ({nh}, 3) or ({3 * nh},), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or infinite values")
        return arr

    def _point(self, point) -> np.ndarray:
        p = np.zeros(3) if point is None else np.asarray(point, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"point must be a finite 3-vector, got {point!r}")
        return p

    def solve(self, velocity, precision: str = "double") -> np.ndarray:
        """Tractions f (Nh, 3) with A f = w, w (Nh, 3) scaled velocities at the collocation points.

        Solves the deflated system A_deflated f = A f + n (sum_e a_e n_e . f_e) = w
        (docs/model.md section 3.4): for w in the range of A (rigid motions, the flow
        of outside forces, up to their discretisation error) this is A f = w with zero
        mean normal traction sum_e a_e n_e . f_e = 0. precision "double" uses the LU
        factors, "single" applies A_inv32 (float32 product, float64 result).
        """
        w = self._field("velocity", velocity).reshape(-1)
        if checks.precision(precision) == "double":
            return scipy.linalg.lu_solve(self.lu, w).reshape(-1, 3)
        return (self.A_inv32 @ w.astype(np.float32)).astype(np.float64).reshape(-1, 3)

    def rigid_velocity(self, translation, rotation, point=None) -> np.ndarray:
        """U + Omega x (x_i - point) at the collocation points, (Nh, 3); point defaults to 0."""
        u = np.asarray(translation, dtype=np.float64)
        omega = np.asarray(rotation, dtype=np.float64)
        for name, vec in (("translation", u), ("rotation", omega)):
            if vec.shape != (3,) or not np.all(np.isfinite(vec)):
                raise ValueError(f"{name} must be a finite 3-vector, got {vec!r}")
        return u + np.cross(omega, self.collocation - self._point(point))

    def net_force(self, tractions) -> np.ndarray:
        """F = int f dS = sum_j a_j f_j, exact for piecewise-constant tractions (a_j the
        element areas, by the head rule on curved elements)."""
        return self.areas @ self._field("tractions", tractions)

    def net_torque(self, tractions, point=None) -> np.ndarray:
        """T = int (y - point) x f dS = sum_j a_j (c_j - point) x f_j, c_j the element
        centroids (exact for piecewise-constant tractions, to the head rule's accuracy)."""
        f = self._field("tractions", tractions)
        return self.areas @ np.cross(self.centroids - self._point(point), f)

    def unit_responses(self, point=None) -> UnitResponses:
        """Tractions, forces and torques of the six unit rigid motions about ``point``.

        ``point`` defaults to the centre; the swimmer uses the junction
        (docs/model.md section 3.7).
        """
        p = self._point(point)
        eye = np.eye(3)
        rhs = [self.rigid_velocity(eye[k], np.zeros(3), p) for k in range(3)]
        rhs += [self.rigid_velocity(np.zeros(3), eye[k], p) for k in range(3)]
        w = np.stack([r.reshape(-1) for r in rhs], axis=1)
        tractions = scipy.linalg.lu_solve(self.lu, w).T.reshape(6, -1, 3)
        force_torque = np.empty((6, 6))
        for k in range(6):
            force_torque[:3, k] = self.net_force(tractions[k])
            force_torque[3:, k] = self.net_torque(tractions[k], p)
        return UnitResponses(tractions, force_torque, p)

    def single_layer(self, targets, tractions, parallel: bool = True,
                     rule: str | None = None) -> np.ndarray:
        """int_head G(x - y) f(y) dS(y) at body-frame targets (M, 3), no 1/(8 pi mu).

        Accurate on the surface (collocation points, edges, vertices including the
        junction), near it and far from it: flowviz.stokes.single_layer.SingleLayer.evaluate,
        the package's one near-surface single layer (docs/model.md section 3.5);
        ``parallel=False`` for the serial kernel inside a time step. ``rule`` names
        the regular rule of the elements that are not near a target (default
        :attr:`rule`; the swimmer's u^d takes Params.disturbance_rule, docs §7.4);
        the layer of each rule is built once.
        """
        f = self._field("tractions", tractions)
        return self.layer_of(self.rule if rule is None else rule).evaluate(targets, f,
                                                                           parallel=parallel)

    def layer_of(self, rule: str) -> SingleLayer:
        """The SingleLayer of this mesh with regular rule ``rule``, built on first use."""
        if rule not in self._layers:
            self._layers[rule] = SingleLayer(self.vertices, self.triangles, rule,
                                             self.semi_axes if self.curved else None)
        return self._layers[rule]


def head_resistance(semi_axes, n_triangles: int, curved: bool = True) -> np.ndarray:
    """6x6 resistance R of the head, (F, T) = R (U, Omega), for unit viscosity.

    Body frame (major axis along e_x), torque and rotation about the centre,
    F and T the force and torque exerted by the head on the fluid. With
    u = A f / (8 pi) (docs/model.md section 3), R = 8 pi UnitResponses.force_torque.
    """
    return 8.0 * np.pi * HeadModel(semi_axes, n_triangles, curved).unit_responses().force_torque
