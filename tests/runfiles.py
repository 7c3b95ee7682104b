"""Synthetic run files: contract Datasets (docs/dataset.md) made from analytic sources.

Used by flowviz's tests until real runs exist. ``run_dataset`` fills every
variable and attribute of the contract from the few that a flow needs; the
builders below make the sources whose flows are known exactly: a meshed sphere
with uniform traction, a point force and a force dipole at the tip of a
filament, a rigid head whose tractions solve its boundary-element problem, a
source pulsating in time and one moving at constant velocity.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from flowviz.runfile.contract import CONVENTIONS, VARIABLES, rotation_z
from flowviz.stokes.quadrature import element_quadrature, triangle_geometry
from flowviz.stokes.rules import HEAD_RULE


def trapezoid_weights(s: np.ndarray) -> np.ndarray:
    """Trapezoidal weights in s (the flagellum's s_weight)."""
    w = np.zeros_like(s)
    h = np.diff(s)
    w[:-1] += 0.5 * h
    w[1:] += 0.5 * h
    return w


def run_dataset(
    times,
    s,
    x,
    f_flagellum,
    *,
    head_center,
    head_angle,
    head_vertices,
    head_triangles,
    f_head,
    s_weight=None,
    phi=None,
    Sp: float = 1.0,
    xi_perp: float = 1.0,
    head_rule: str = HEAD_RULE,
    head_semi_axes=None,
    base: str = "free",
) -> xr.Dataset:
    """A complete contract Dataset from the sources of a flow.

    Shapes: times (nt,), s (Nf,), x and f_flagellum (nt, Nf, 3), head_center
    (nt, 3), head_angle (nt,), head_vertices (Nv, 3) body frame, head_triangles
    (Nh, 3), f_head (nt, Nh, 3) lab frame. phi defaults to the tangent angle
    of x; variables no flow needs (motor fractions, contact forces, energies)
    are zeros; s_weight defaults to the trapezoidal rule. A curved head_rule (the
    swimmer's, flowviz.stokes.rules.CURVED_HEAD_RULE) needs head_semi_axes; head_area is
    then the curved elements' areas.
    """
    t = np.asarray(times, dtype=float)
    s = np.asarray(s, dtype=float)
    x = np.asarray(x, dtype=float)
    nt, nf = t.size, s.size
    verts = np.asarray(head_vertices, dtype=float).reshape(-1, 3)
    tri = np.asarray(head_triangles, dtype=np.int32).reshape(-1, 3)
    if phi is None:
        dx = np.gradient(x, s, axis=1)
        phi = np.arctan2(dx[..., 1], dx[..., 0])
    area = triangle_geometry(verts, tri)["areas"] if tri.shape[0] else np.zeros(0)
    if head_semi_axes is not None and tri.shape[0]:
        area = element_quadrature(verts, tri, head_rule, head_semi_axes)[1].reshape(
            tri.shape[0], -1).sum(axis=1)
    ddt = (lambda a: np.gradient(a, t, axis=0)) if nt > 1 else np.zeros_like
    data = {
        "phi": phi,
        "n_plus": np.zeros((nt, nf)),
        "n_minus": np.zeros((nt, nf)),
        "tension": np.zeros((nt, nf)),
        "normal_force": np.zeros((nt, nf)),
        "x": x,
        "f_flagellum": np.asarray(f_flagellum, dtype=float),
        "f_head": np.asarray(f_head, dtype=float).reshape(nt, -1, 3),
        "head_center": np.asarray(head_center, dtype=float),
        "head_angle": np.asarray(head_angle, dtype=float),
        "base_velocity": ddt(x[:, 0]),
        "base_angular_velocity": ddt(np.asarray(phi)[:, 0]),
        "bending_energy": np.zeros(nt),
        "active_power": np.zeros(nt),
        "dissipation": np.zeros(nt),
        "s_weight": trapezoid_weights(s) if s_weight is None else np.asarray(s_weight),
        "head_vertices": verts,
        "head_triangles": tri,
        "head_area": area,
    }
    variables = {
        name: (VARIABLES[name].dims, value, VARIABLES[name].attrs)
        for name, value in data.items()
    }
    attrs = {
        "Sp": float(Sp),
        "mu_a": 0.0,
        "xi_perp": float(xi_perp),
        "xi_par": float(xi_perp) / 2,
        "Nf": nf,
        "Nh": tri.shape[0],
        "dt": float(np.diff(t).min()) if nt > 1 else 1.0,
        "base": base,
        "head_rule": head_rule,
        **({} if head_semi_axes is None else {"head_semi_axes": list(head_semi_axes)}),
        "Conventions": CONVENTIONS,
        "title": "synthetic run for flowviz tests",
    }
    coords = {"time": t, "s": s, "xyz": ["x", "y", "z"]}
    return xr.Dataset(variables, coords=coords, attrs=attrs)


def straight_filament(nf: int, origin=(0.0, 0.0, 0.0), angle: float = 0.0):
    """s (Nf,) and positions (Nf, 3) of a straight unit filament from ``origin`` at ``angle``."""
    s = np.linspace(0.0, 1.0, nf)
    e = np.array([math.cos(angle), math.sin(angle), 0.0])
    return s, np.asarray(origin, dtype=float) + s[:, None] * e


def _no_head(nt: int) -> dict:
    return {
        "head_center": np.zeros((nt, 3)),
        "head_angle": np.zeros(nt),
        "head_vertices": np.zeros((0, 3)),
        "head_triangles": np.zeros((0, 3), dtype=np.int32),
        "f_head": np.zeros((nt, 0, 3)),
    }


def tip_forces_run(forces, nf: int = 21, angle: float = 0.0, **kw) -> xr.Dataset:
    """A headless straight filament with point forces at its last len(forces) grid points.

    forces (k, 3): the point force at grid point nf - k + j (so forces[-1] sits
    at the tip); stored as f_flagellum = force / s_weight. One saved instant.
    """
    forces = np.atleast_2d(np.asarray(forces, dtype=float))
    s, x = straight_filament(nf, angle=angle)
    w = trapezoid_weights(s)
    f = np.zeros((nf, 3))
    f[nf - forces.shape[0] :] = forces / w[nf - forces.shape[0] :, None]
    return run_dataset([0.0], s, x[None], f[None], base="clamped", **_no_head(1), **kw)


def stokeslet_exact(targets, point, force) -> np.ndarray:
    """G(x - y) F at targets (M, 3), written out (no 1/(8 pi))."""
    r = np.asarray(targets, dtype=float) - np.asarray(point, dtype=float)
    d = np.linalg.norm(r, axis=1)
    return force / d[:, None] + r * ((r @ force) / d**3)[:, None]


def sphere_exact(targets, center, radius: float, traction) -> np.ndarray:
    """int_sphere G(x - y) t dS for uniform traction t, outside (r >= a) and inside.

    Outside: 4 pi a^2 [G(r) + (a^2/3)(I/r^3 - 3 r r/r^5)] t, the translating
    sphere (Stokeslet + source doublet); inside: (16 pi a / 3) t.
    """
    t = np.asarray(traction, dtype=float)
    r = np.asarray(targets, dtype=float) - np.asarray(center, dtype=float)
    d = np.linalg.norm(r, axis=1)
    rt = r @ t
    a = radius
    out = 4 * math.pi * a**2 * (
        t / d[:, None] + r * (rt / d**3)[:, None]
        + (a**2 / 3) * (t / d[:, None] ** 3 - 3 * r * (rt / d**5)[:, None])
    )
    inside = d < a
    out[inside] = 16 * math.pi * a / 3 * t
    return out


def head_run(vertices, triangles, tractions_body, *, center=(0.0, 0.0, 0.0), angle=0.0,
             nf: int = 21, **kw) -> xr.Dataset:
    """One instant of a head (body-frame mesh, tractions in the body frame) and a force-free
    filament attached at its +x pole along the head's axis."""
    verts = np.asarray(vertices, dtype=float)
    rot = rotation_z(angle)
    center = np.asarray(center, dtype=float)
    pole = center + rot @ np.array([verts[:, 0].max(), 0.0, 0.0])
    s, x = straight_filament(nf, origin=pole, angle=angle)
    f_lab = np.asarray(tractions_body, dtype=float) @ rot.T
    return run_dataset(
        [0.0], s, x[None], np.zeros((1, nf, 3)), head_center=center[None],
        head_angle=[angle], head_vertices=verts, head_triangles=triangles,
        f_head=f_lab[None], **kw,
    )


def pulsating_run(f0, f1, period: float, n_periods: float, samples: int, nf: int = 21):
    """A headless static straight filament with tip point forces f0 + f1 cos(2 pi t / T).

    f0, f1: (3,) or (k, 3), the point forces at the last k grid points (the last at
    the tip). phi carries a travelling wave of period T (so period detection sees
    the beat); the flow's beat average is that of f0 alone.
    """
    f0 = np.atleast_2d(np.asarray(f0, dtype=float))
    f1 = np.atleast_2d(np.asarray(f1, dtype=float))
    k = f0.shape[0]
    t = np.linspace(0.0, n_periods * period, samples)
    s, x = straight_filament(nf)
    w = trapezoid_weights(s)
    f = np.zeros((t.size, nf, 3))
    pulse = np.cos(2 * np.pi * t / period)[:, None, None]
    f[:, nf - k :] = (f0[None] + pulse * f1[None]) / w[nf - k :, None]
    phi = 0.3 * np.sin(2 * np.pi * (t[:, None] / period - s[None, :]))
    return run_dataset(t, s, np.repeat(x[None], t.size, 0), f, phi=phi, base="clamped",
                       **_no_head(t.size))


def moving_force_run(force, velocity, times, nf: int = 21, angle: float = 0.0):
    """A headless straight filament moving rigidly at ``velocity`` with a point force at s = 0.5.

    The flow in the frame moving with the filament is steady: G(x - y(t)) F.
    """
    t = np.asarray(times, dtype=float)
    s, x = straight_filament(nf, angle=angle)
    w = trapezoid_weights(s)
    mid = nf // 2
    xs = x[None] + t[:, None, None] * np.asarray(velocity, dtype=float)
    f = np.zeros((t.size, nf, 3))
    f[:, mid] = np.asarray(force, dtype=float) / w[mid]
    heads = _no_head(t.size)
    heads["head_center"] = xs[:, 0].copy()
    heads["head_angle"] = np.full(t.size, angle)
    return run_dataset(t, s, xs, f, base="clamped", **heads)


def rigid_head_run(head, translation, rotation, *, center=(0.0, 0.0, 0.0), angle=0.0,
                   force_free: bool = False, nf: int = 21, **kw) -> xr.Dataset:
    """A head moving rigidly (body-frame translation and rotation about its centre) with
    the tractions of its boundary-element problem, ``head`` a sperm.hydro.head.HeadModel,
    and a straight filament at its +x pole.

    force_free: the filament carries the uniform line force -F_head (lab frame), so the
    total force on the fluid vanishes (a force dipole far away); else it is force-free
    itself and the head's drag is a net force (a Stokeslet far away).
    """
    f_body = head.solve(head.rigid_velocity(np.asarray(translation, float),
                                            np.asarray(rotation, float)))
    kw = {"head_rule": head.head_rule,
          "head_semi_axes": head.semi_axes if head.curved else None, **kw}
    ds = head_run(head.vertices, head.triangles, f_body, center=center, angle=angle, nf=nf, **kw)
    if force_free:
        net = head.net_force(f_body) @ rotation_z(angle).T
        ds["f_flagellum"][:] = -net
    return ds
