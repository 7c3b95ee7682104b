"""The sources of a run's flow at one saved instant, and their velocity and gradient.

The flow of the paper's section "Flow fields" (docs/model.md §11.1),

    u(x, t) = (xi_perp / Sp^4) [ int_0^1 G(x - x_f(s)) f_f(s) ds
                                 + int_head G(x - y) f_h(y) dS(y) ],

with G the Stokeslet of flowviz.stokes.stokeslet (no 1/(8 pi)), f_f the flagellum's
force per length and f_h the head's piecewise-constant tractions, both on the
fluid, in the lab frame. The head's lab vertices are head_center + R(head_angle)
head_vertices (R the rotation about e_z, head_vertices in the body frame).

Quadrature (docs/model.md §11.2):

- far from the body, the flagellum integral uses the run's own weights
  ``s_weight`` at the grid points, and the head integral the element rule
  ``head_rule`` of the run (flowviz.stokes.quadrature.element_quadrature), on the
  curved elements (the triangles' radial projections onto the spheroid
  ``head_semi_axes``) when head_rule ends in CURVED_SUFFIX, as the swimmer's
  runs do, and on the flat triangles otherwise;
- targets within FLAGELLUM_NEAR panel lengths of the centreline get the refined
  line rule of flowviz.near_rules (cubic splines through the grid points, Gauss-Legendre
  panels halved near the target, all its sources summed in one segmented kernel call);
- targets near the head (within NEAR_FACTOR longest edges of its bounding
  sphere) get the whole head term from flowviz.stokes.single_layer.SingleLayer.evaluate,
  the package's one near-surface single layer (polar-sinh rule for D <
  POLAR_FACTOR h, MID_RULE for D < NEAR_FACTOR h), velocity and gradient alike.
  One SingleLayer is built in the body frame per head mesh and shared by all
  instants (``body_layer``): targets x -> R^T (x - c), tractions f -> R^T f,
  velocities u -> R u and gradients G -> R G R^T (c = head_center,
  R = R(head_angle));
- targets strictly inside the head mesh (flowviz.near_rules.inside_mesh: winding
  number 1, farther than INSIDE_TOL head radii from its surface) are NaN; targets
  nearer the head centre than its distance to the mesh (less that tolerance) are
  inside without the winding-number sum when the centre is.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import xarray as xr
from scipy.interpolate import CubicSpline

from flowviz.near_rules import (
    FLAGELLUM_NEAR,
    HEAD_BALL,
    HEAD_CORE,
    INSIDE_TOL,
    LINE_RULE,
    MAX_LEVEL,
    NEAR_FLAGELLUM,
    NEAR_HEAD,
    base_rule,
    bounding_ball,
    classify_targets,
    inside_mesh,
    mesh_distance,
    polyline_balls,
)
from flowviz.runfile import checks
from flowviz.runfile.contract import rotation_z
from flowviz.stokes.blocks import kernel_frame
from flowviz.stokes.rules import head_rule_parts
from flowviz.stokes.single_layer import SingleLayer
from flowviz.stokes.stokeslet import check_points
from flowviz.stokes.sums import stokeslet_gradient_sum, stokeslet_sum

__all__ = [
    "Instant",
    "InstantFlow",
    "body_layer",
    "head_semi_axes",
    "instant",
]

#: kernel calls with fewer target-source pairs than this run serially
_PARALLEL_PAIRS = 1_000_000


@dataclass(frozen=True)
class Instant:
    """The sources of one saved instant, lab frame (docs/model.md §11.1).

    prefactor is xi_perp / Sp^4; the head arrays are empty for a run without a head.
    head_vertices are in the lab frame, head_body_vertices in the body frame
    (head_vertices = head_center + head_body_vertices R(head_angle)^T).
    """

    time: float
    prefactor: float
    s: np.ndarray
    s_weight: np.ndarray
    x: np.ndarray
    f_flagellum: np.ndarray
    head_center: np.ndarray
    head_vertices: np.ndarray
    head_triangles: np.ndarray
    f_head: np.ndarray
    head_rule: str
    head_angle: float
    head_body_vertices: np.ndarray
    head_semi_axes: tuple[float, float, float] | None = None


def instant(ds: xr.Dataset, index: int) -> Instant:
    """The sources of saved instant ``index`` of a run Dataset (checked by
    flowviz.runfile.reader.open_run).

    Only that instant's records are read, so a lazily opened file is never
    loaded whole.
    """
    if "s" not in ds.coords:
        raise ValueError("the run has no coordinate variable s (arc length of the grid points)")
    frame = ds.isel(time=index)
    angle = float(frame["head_angle"])
    center = np.asarray(frame["head_center"].values, dtype=float)
    body = np.asarray(ds["head_vertices"].values, dtype=float).reshape(-1, 3)
    out = Instant(
        time=float(frame["time"]),
        prefactor=float(ds.attrs["xi_perp"]) / float(ds.attrs["Sp"]) ** 4,
        s=np.asarray(ds["s"].values, dtype=float),
        s_weight=np.asarray(ds["s_weight"].values, dtype=float),
        x=np.asarray(frame["x"].values, dtype=float),
        f_flagellum=np.asarray(frame["f_flagellum"].values, dtype=float),
        head_center=center,
        head_vertices=center + body @ rotation_z(angle).T,
        head_triangles=np.asarray(ds["head_triangles"].values).astype(np.int64).reshape(-1, 3),
        f_head=np.asarray(frame["f_head"].values, dtype=float).reshape(-1, 3),
        head_rule=str(ds.attrs["head_rule"]),
        head_angle=angle,
        head_body_vertices=body,
        head_semi_axes=head_semi_axes(ds.attrs),
    )
    for name in ("s_weight", "x", "f_flagellum", "head_vertices", "f_head"):
        if not np.all(np.isfinite(getattr(out, name))):
            raise ValueError(f"run record {name} at time {out.time!r} holds NaN or inf")
    if out.s.size < 2 or np.any(np.diff(out.s) <= 0):
        raise ValueError("run coordinate s must hold at least 2 increasing arc lengths")
    return out


def head_semi_axes(attrs) -> tuple[float, float, float] | None:
    """The head's semi-axes (a1, a2, a3) for a run whose head_rule names curved elements
    (flowviz.stokes.rules.head_rule_parts: the elements are the triangles' radial
    projections onto that spheroid, docs/model.md §3.3), else None (flat triangles)."""
    if "head_rule" not in attrs or not head_rule_parts(str(attrs["head_rule"]))[1]:
        return None
    if "head_semi_axes" not in attrs:
        raise ValueError(f"run attribute head_rule = {attrs['head_rule']!r} (curved head "
                         "elements) needs the attribute head_semi_axes")
    return checks.semi_axes("run attribute head_semi_axes",
                            np.ravel(attrs["head_semi_axes"]))


@functools.lru_cache(maxsize=4)
def _layer_of(vertices: bytes, triangles: bytes, rule: str,
              semi_axes: tuple[float, float, float] | None) -> SingleLayer:
    return SingleLayer(np.frombuffer(vertices).reshape(-1, 3),
                       np.frombuffer(triangles, dtype=np.int64).reshape(-1, 3), rule, semi_axes)


def body_layer(inst: Instant) -> SingleLayer:
    """The flowviz.stokes.single_layer.SingleLayer of an instant's head in the body frame.

    Cached by mesh, rule and semi-axes, so that all instants of a run share one
    (its precomputed quadrature points); docs/model.md §11.2. Curved elements for
    a head_rule ending in CURVED_SUFFIX (the swimmer's runs), flat triangles else.
    """
    vertices = np.ascontiguousarray(inst.head_body_vertices, dtype=np.float64)
    triangles = np.ascontiguousarray(inst.head_triangles, dtype=np.int64)
    return _layer_of(vertices.tobytes(), triangles.tobytes(), inst.head_rule,
                     inst.head_semi_axes)


class InstantFlow:
    """Velocity and velocity gradient of the flow of one instant at any targets.

    Both are the lab-frame fluid velocity u of docs/model.md §11.1 (with its
    prefactor xi_perp / Sp^4) and its gradient [i, a, b] = d u_a / d x_b, the
    latter from flowviz.stokes.sums.stokeslet_gradient_sum (the analytic gradient
    of the Stokeslet). Quadrature as in the module docstring; NaN inside the head.
    """

    def __init__(self, inst: Instant):
        self.inst = inst
        s, x, f = inst.s, inst.x, inst.f_flagellum
        # flagellum, far rule: the run's own weights at the grid points
        self._far_flag = (x, f * inst.s_weight[:, None])
        self._nodes = np.ascontiguousarray(x)
        self._h = np.diff(s)
        # x_f and f_f interpolated together by cubic splines (columns x, y, z, f_x, f_y,
        # f_z), panel k's coefficients in self._coeffs[k] (_panel_points)
        spline = CubicSpline(s, np.concatenate([x, f], axis=1), axis=0)
        self._coeffs = np.ascontiguousarray(np.moveaxis(spline.c, 0, 1))
        # level 0: GAUSS_POINTS per panel, panel k owning columns k q .. k q + q - 1
        self._base_block = base_rule(self._coeffs, s)
        self._base = (np.ascontiguousarray(self._base_block[:3].T),
                      np.ascontiguousarray(self._base_block[3:].T))
        self._near_flag = FLAGELLUM_NEAR * float(self._h.max())
        self._balls = (*polyline_balls(self._nodes), *bounding_ball(self._nodes))
        # head: the body-frame single layer, its rotation and its regular rule in the lab
        self.has_head = inst.head_triangles.shape[0] > 0
        if self.has_head:
            self._layer = layer = body_layer(inst)
            self._rotation = rotation_z(inst.head_angle)
            far_points = inst.head_center + layer.points @ self._rotation.T
            q = layer.weights.size // layer.n_triangles
            self._far_head = (far_points,
                              np.repeat(inst.f_head, q, axis=0) * layer.weights[:, None])
            self._f_head_body = inst.f_head @ self._rotation
            self._radius = float(np.max(np.linalg.norm(inst.head_vertices - inst.head_center,
                                                       axis=1)))
            self._near_head = self._radius + layer.near.near_factor * float(layer.edges.max())
            # no surface point is nearer the centre than its distance to the mesh: if the
            # centre is inside, so is every target nearer it than that distance - tol
            tol = INSIDE_TOL * self._radius
            corners = np.ascontiguousarray(inst.head_vertices[inst.head_triangles])
            centre_inside = inside_mesh(inst.head_center[None], inst.head_vertices,
                                        inst.head_triangles, tol)[0]
            self._core = (mesh_distance(inst.head_center, corners) - tol if centre_inside
                          else -1.0)
        else:
            self._core = self._radius = self._near_head = -1.0

    # -- flagellum ---------------------------------------------------------------
    def _flagellum_near(self, x: np.ndarray, kernel, gradient: bool, precision: str) -> np.ndarray:
        """Refined line rule at targets x near the centreline (module docstring): the
        level-0 rule of all panels (one kernel call) plus every target's refinement
        sources (flowviz.near_rules: generated and summed target by target, LINE_RULE)."""
        out = kernel(x, *self._base)
        centre, scale = kernel_frame(x, self._base[0], precision)
        t = (x - centre) * scale
        velocity = np.empty((0 if gradient else x.shape[0], 3))
        grad = np.empty((x.shape[0] if gradient else 0, 3, 3))
        parallel = x.shape[0] * self._base[0].shape[0] > _PARALLEL_PAIRS
        LINE_RULE[parallel](precision == "single", x, t, self._nodes, self.inst.s, self._h,
                            self._coeffs, *self._balls[:2], 2.0**MAX_LEVEL, self._base_block,
                            centre, scale, gradient, velocity, grad)
        refinement = grad if gradient else velocity
        out += refinement if scale == 1.0 else scale ** (2 if gradient else 1) * refinement
        return out

    # -- head --------------------------------------------------------------------
    def _classes(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Masks of the targets near the flagellum and near the head (classify_targets),
        and of those strictly inside the head (excluded from both): inside_mesh for the
        targets in the head's bounding sphere but not in its core (__init__)."""
        codes = np.empty(x.shape[0], dtype=np.int8)
        classify_targets(x, self._nodes, *self._balls, self._near_flag, self.inst.head_center,
                  self._core, self._radius, self._near_head, codes)
        inside = (codes & HEAD_CORE) != 0
        if self.has_head:
            cand = np.flatnonzero((codes & (HEAD_BALL | HEAD_CORE)) == HEAD_BALL)
            inside[cand] = inside_mesh(
                x.take(cand, axis=0), self.inst.head_vertices, self.inst.head_triangles,
                INSIDE_TOL * self._radius,
            )
        near_f = ((codes & NEAR_FLAGELLUM) != 0) & ~inside
        near_h = ((codes & NEAR_HEAD) != 0) & ~inside
        return near_f, near_h, inside

    def _head_near(self, x: np.ndarray, gradient: bool, precision: str) -> np.ndarray:
        """Head term at targets near the head: SingleLayer.evaluate in the body frame
        (module docstring), rotated back to the lab frame."""
        layer, rot = self._layer, self._rotation
        parallel = x.shape[0] * layer.points.shape[0] > _PARALLEL_PAIRS
        out = layer.evaluate((x - self.inst.head_center) @ rot, self._f_head_body,
                             gradient=gradient, precision=precision, parallel=parallel)
        return rot @ out @ rot.T if gradient else out @ rot.T

    # -- public ------------------------------------------------------------------
    def _evaluate(self, targets, precision: str, gradient: bool) -> np.ndarray:
        x = check_points("targets", targets)
        checks.precision(precision)
        kernel_fn = stokeslet_gradient_sum if gradient else stokeslet_sum

        def kernel(t, p, f):
            # small sums run serially: a parallel launch costs more than it saves
            parallel = t.shape[0] * p.shape[0] > _PARALLEL_PAIRS
            return kernel_fn(t, p, f, precision=precision, parallel=parallel)

        shape = (x.shape[0], 3, 3) if gradient else (x.shape[0], 3)
        out = np.full(shape, np.nan)
        near_f, near_h, inside = self._classes(x)
        rest = np.flatnonzero(~(inside | near_f | near_h))
        far_sources = [self._far_flag] + ([self._far_head] if self.has_head else [])
        pts = np.concatenate([p for p, _ in far_sources])
        frc = np.concatenate([f for _, f in far_sources])
        if rest.size:
            out[rest] = kernel(x.take(rest, axis=0), pts, frc)
        for mask, flag_near in ((near_f, True), (near_h & ~near_f, False)):
            if not mask.any():
                continue
            xs = x[mask]
            flag = (self._flagellum_near(xs, kernel, gradient, precision) if flag_near
                    else kernel(xs, *self._far_flag))
            out[mask] = flag
        if self.has_head:
            head_far = near_f & ~near_h
            if head_far.any():
                out[head_far] += kernel(x[head_far], *self._far_head)
            if near_h.any():
                xs = x[near_h]
                out[near_h] += self._head_near(xs, gradient, precision)
        out *= self.inst.prefactor
        return out

    def velocity(self, targets, precision: str = "double") -> np.ndarray:
        """u at targets (M, 3): an (M, 3) array, NaN inside the head."""
        return self._evaluate(targets, precision, gradient=False)

    def gradient(self, targets, precision: str = "double") -> np.ndarray:
        """grad u at targets (M, 3): (M, 3, 3), [i, a, b] = d u_a / d x_b, NaN inside the head."""
        return self._evaluate(targets, precision, gradient=True)
