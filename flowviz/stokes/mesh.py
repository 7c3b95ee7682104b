"""Triangulated prolate-spheroid head (docs/model.md, section 3.1).

An icosahedron with a vertex at each pole (+-1, 0, 0) is subdivided k times
(each triangle into four at its edge midpoints, new vertices projected onto the
unit sphere: Nh = 20 4^k triangles) and mapped onto the spheroid
x^2/a1^2 + (y^2 + z^2)/a2^2 = 1 by an equal-area map of latitudes: a sphere
point at polar angle theta from +e_x goes to the spheroid point at parametric
angle psi (x = a1 cos psi, |(y, z)| = a2 sin psi, same azimuth) whose polar cap
holds the same fraction of the spheroid's area, (1 - cos theta)/2, as theta's
cap of the sphere. Element areas therefore stay as uniform as on the icosphere
(plain axis scaling would make equatorial elements a1/a2 times larger than
polar ones). The poles stay vertices: (+a1, 0, 0) is the junction with the
flagellum. The mesh is symmetric under z -> -z (the beat plane is z = 0), and
triangles are ordered so that (v1 - v0) x (v2 - v0) points outward.
"""

from __future__ import annotations

import math

import numpy as np

from flowviz.runfile import checks

__all__ = [
    "HEAD_MESH_SIZES",
    "JUNCTION_VERTEX",
    "icosphere",
    "project_onto_spheroid",
    "spheroid_mesh",
]

#: the mesh sizes Nh offered: an icosahedron subdivided k = 1..4 times (Nh = 20 4^k)
HEAD_MESH_SIZES = (80, 320, 1280, 5120)
#: index of the vertex at the +x pole (+a1, 0, 0), the junction with the flagellum
JUNCTION_VERTEX = 0
#: index of the vertex at the -x pole (-a1, 0, 0)
_REAR_VERTEX = 11


def _check_size(n_triangles) -> int:
    if not checks.is_integer(n_triangles):
        raise ValueError(f"n_triangles must be one of {HEAD_MESH_SIZES}, got {n_triangles!r}")
    return checks.choice("n_triangles", int(n_triangles), HEAD_MESH_SIZES)


def _icosahedron() -> tuple[np.ndarray, np.ndarray]:
    """Unit icosahedron with vertices at (+-1, 0, 0) and rings at x = +-1/sqrt 5."""
    x_ring = 1.0 / math.sqrt(5.0)
    r_ring = 2.0 / math.sqrt(5.0)
    upper = [(x_ring, r_ring * math.cos(0.4 * math.pi * k), r_ring * math.sin(0.4 * math.pi * k))
             for k in range(5)]
    lower = [(-x_ring, r_ring * math.cos(0.4 * math.pi * (k + 0.5)),
              r_ring * math.sin(0.4 * math.pi * (k + 0.5))) for k in range(5)]
    vertices = np.array([(1.0, 0.0, 0.0), *upper, *lower, (-1.0, 0.0, 0.0)])
    north, south = 0, 11
    faces = []
    for k in range(5):
        u0, u1 = 1 + k, 1 + (k + 1) % 5
        l0, l1 = 6 + k, 6 + (k + 1) % 5
        faces += [(north, u0, u1), (u0, l0, u1), (u1, l0, l1), (south, l1, l0)]
    return vertices, np.array(faces, dtype=np.int64)


def _orient_outward(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Reorder corners so that (v1 - v0) x (v2 - v0) points away from the origin (star-shaped)."""
    c = vertices[triangles]
    normal = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    inward = np.einsum("ij,ij->i", normal, c.mean(axis=1)) < 0
    out = triangles.copy()
    out[inward] = out[inward][:, [0, 2, 1]]
    return out


def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere subdivided ``level`` times: (vertices (Nv, 3), triangles (20 4^level, 3))."""
    vertices, faces = _icosahedron()
    verts = [tuple(v) for v in vertices]
    for _ in range(level):
        midpoint: dict[tuple[int, int], int] = {}

        def middle(i: int, j: int, midpoint=midpoint) -> int:
            key = (min(i, j), max(i, j))
            if key not in midpoint:
                m = np.add(verts[i], verts[j])
                verts.append(tuple(m / np.linalg.norm(m)))
                midpoint[key] = len(verts) - 1
            return midpoint[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = middle(a, b), middle(b, c), middle(c, a)
            new += [(a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca)]
        faces = np.array(new, dtype=np.int64)
    vertices = np.array(verts)
    return vertices, _orient_outward(vertices, faces)


def _cap_fraction(cos_psi: np.ndarray, a1: float, a2: float) -> np.ndarray:
    """Fraction of the spheroid's area with parametric angle below psi (cap around +e_x).

    dA = 2 pi a2 sqrt(a1^2 - (a1^2 - a2^2) c^2) dc with c = cos psi, integrated by
    32-point Gauss-Legendre (the integrand is smooth and positive).
    """
    nodes, weights = np.polynomial.legendre.leggauss(32)
    k2 = a1 * a1 - a2 * a2

    def integral(lo: np.ndarray) -> np.ndarray:
        half = 0.5 * (1.0 - lo)
        c = lo[..., None] + half[..., None] * (nodes + 1.0)
        return half * np.sum(weights * np.sqrt(a1 * a1 - k2 * c * c), axis=-1)

    return integral(cos_psi) / integral(np.array(-1.0))


def spheroid_mesh(semi_axes, n_triangles: int) -> tuple[np.ndarray, np.ndarray]:
    """Triangulated prolate spheroid: (vertices (Nv, 3) float64, triangles (Nh, 3) int32).

    Parameters
    ----------
    semi_axes : (a1, a2, a3) with a1 >= a2 = a3 > 0; major axis along e_x
    n_triangles : Nh, one of HEAD_MESH_SIZES (20 4^k, k = 1..4)

    Body frame: centre at the origin, vertex JUNCTION_VERTEX = 0 at the pole
    (+a1, 0, 0) (the junction with the flagellum) and vertex 11 at (-a1, 0, 0);
    vertices lie on the spheroid; outward-oriented triangles; equal-area latitude
    map (module docstring).
    """
    a1, a2, _ = checks.semi_axes("semi_axes", semi_axes, prolate=True)
    level = round(math.log(_check_size(n_triangles) / 20, 4))
    sphere, triangles = icosphere(level)
    cos_theta = np.clip(sphere[:, 0], -1.0, 1.0)
    target = 0.5 * (1.0 - cos_theta)
    # invert the monotone cap fraction by bisection in c = cos psi (to round-off)
    lo, hi = -np.ones_like(target), np.ones_like(target)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        too_far = _cap_fraction(mid, a1, a2) > target
        lo = np.where(too_far, mid, lo)
        hi = np.where(too_far, hi, mid)
    cos_psi = 0.5 * (lo + hi)
    cos_psi[JUNCTION_VERTEX], cos_psi[_REAR_VERTEX] = 1.0, -1.0
    sin_psi = np.sqrt(np.clip(1.0 - cos_psi**2, 0.0, None))
    radial = np.hypot(sphere[:, 1], sphere[:, 2])
    scale = np.divide(sin_psi, radial, out=np.zeros_like(radial), where=radial > 0)
    vertices = np.column_stack([a1 * cos_psi, a2 * scale * sphere[:, 1], a2 * scale * sphere[:, 2]])
    return vertices, _orient_outward(vertices, triangles).astype(np.int32)


def project_onto_spheroid(points, semi_axes) -> np.ndarray:
    """Radial projection x / sqrt(x^2/a1^2 + (y^2 + z^2)/a2^2) of points (n, 3) on the spheroid."""
    a1, a2, _ = checks.semi_axes("semi_axes", semi_axes, prolate=True)
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or not np.all(np.isfinite(p)):
        raise ValueError(f"points must be a finite (n, 3) array, got shape {p.shape}")
    level = np.sqrt((p[:, 0] / a1) ** 2 + (p[:, 1] ** 2 + p[:, 2] ** 2) / a2**2)
    if np.any(level == 0):
        raise ValueError("points contains the centre, which has no radial projection")
    return p / level[:, None]
