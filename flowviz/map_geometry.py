"""The swimmer in a flow map (docs/model.md §13.1): its outline and drawing, the mask of
the head, the harmonic fill under it and the map's refinement near the flagellum.

The head's outline in a plane is the convex hull of its surface points projected there
(``head_outline``; the spheroid's for curved elements, ``head_points``), its union over
instants the region it covers (``head_rings``, ``draw_region``); a map shows the grid
points outside it (``shown_points``) and fills the others by the discrete harmonic
extension of the shown values (``fill_hidden``), so that smooth shading blends into a
continuation of the field; the snapshot maps add a finer grid near the centreline
(``band_points``). matplotlib and scipy are imported inside the functions.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from flowviz.grids import PLANES, ComovingFrame, swimmer_geometry
from flowviz.runfile.contract import rotation_z
from flowviz.sources import head_semi_axes

__all__ = [
    "BAND_CELLS",
    "REFINE",
    "SURFACE_SAMPLES",
    "band_points",
    "draw_region",
    "draw_swimmer",
    "fill_hidden",
    "head_outline",
    "head_points",
    "head_rings",
    "shown_points",
]

#: the snapshot maps' refinement: REFINE times finer within BAND_CELLS grid spacings of
#: the flagellum (band_points)
REFINE = 4
BAND_CELLS = 2.5
#: (polar angles, azimuths) of the spheroid's surface points whose hull is the head's outline
SURFACE_SAMPLES = (97, 64)


def head_outline(vertices: np.ndarray, plane: str = "xy") -> np.ndarray:
    """Closed outline (k + 1, 2) of the head seen along the plane's normal.

    The head is a convex spheroid, so its silhouette is the convex hull of its
    vertices projected on the plane (scipy.spatial.ConvexHull). Empty (0, 2)
    for a run without a head.
    """
    from scipy.spatial import ConvexHull

    a, b, _ = PLANES[plane]
    v = np.asarray(vertices, dtype=float)
    if v.shape[0] < 3:
        return np.zeros((0, 2))
    p = v[:, [a, b]]
    hull = ConvexHull(p)
    ring = p[hull.vertices]
    return np.vstack([ring, ring[:1]])


def _spheroid_points(semi_axes) -> np.ndarray:
    """SURFACE_SAMPLES points (body frame) of the spheroid x^2/a1^2 + y^2/a2^2 + z^2/a3^2 = 1,
    at equal steps of the polar angle about e_x and of the azimuth."""
    polar = np.linspace(0.0, math.pi, SURFACE_SAMPLES[0])[:, None]
    azimuth = np.linspace(0.0, 2 * math.pi, SURFACE_SAMPLES[1], endpoint=False)[None, :]
    a1, a2, a3 = semi_axes
    return np.stack([a1 * np.cos(polar) + 0 * azimuth, a2 * np.sin(polar) * np.cos(azimuth),
                     a3 * np.sin(polar) * np.sin(azimuth)], axis=-1).reshape(-1, 3)


def head_points(ds: xr.Dataset, index: int, frame: ComovingFrame | None = None) -> np.ndarray:
    """Points on the head's surface at saved instant ``index`` whose convex hull in a plane
    is the head's outline there: the spheroid's (``_spheroid_points``) for a run with curved
    elements (the head is then the spheroid, flowviz.sources.head_semi_axes), else the mesh
    vertices; lab positions, or coordinates of the co-moving ``frame``. (0, 3) without a head.
    """
    _, verts, _ = swimmer_geometry(ds, index, frame)
    axes = head_semi_axes(ds.attrs)
    if axes is None or verts.size == 0:
        return verts
    center = np.asarray(ds["head_center"].values[index], dtype=float)
    rotation = rotation_z(float(ds["head_angle"].values[index]))
    points = center + _spheroid_points(axes) @ rotation.T
    if frame is not None:
        points = frame.to_frame(points, float(ds["time"].values[index]))
    return points


def draw_swimmer(ax, ds: xr.Dataset, index: int, frame: ComovingFrame | None = None,
                 plane: str = "xy", color: str = "k") -> None:
    """Draw the flagellum centreline and the filled head outline of instant ``index`` on ax."""
    a, b, _ = PLANES[plane]
    x, _, _ = swimmer_geometry(ds, index, frame)
    ax.plot(x[:, a], x[:, b], color=color, lw=2.0, solid_capstyle="round", zorder=4)
    ring = head_outline(head_points(ds, index, frame), plane)
    if ring.size:
        ax.fill(ring[:, 0], ring[:, 1], facecolor="0.85", edgecolor=color, lw=1.2, zorder=5)


def head_rings(ds: xr.Dataset, indices, frame: ComovingFrame | None = None,
               plane: str = "xy") -> list[np.ndarray]:
    """The head outlines (``head_outline``) at the saved ``indices``: their union is the
    region the head covers over those instants (empty for a run without a head)."""
    rings = []
    for k in indices:
        ring = head_outline(head_points(ds, int(k), frame), plane)
        if ring.size:
            rings.append(ring)
    return rings


def shown_points(first, second, rings) -> np.ndarray:
    """(n2, n1) boolean over a map's grid: True at the points outside every outline of
    ``rings`` (matplotlib.path.Path.contains_points), the points a map shows."""
    from matplotlib.path import Path

    g1, g2 = np.meshgrid(first, second)
    points = np.column_stack([g1.ravel(), g2.ravel()])
    covered = np.zeros(points.shape[0], dtype=bool)
    for ring in rings:
        covered |= Path(ring).contains_points(points)
    return ~covered.reshape(g1.shape)


def fill_hidden(values: np.ndarray, shown: np.ndarray) -> np.ndarray:
    """``values`` (n2, n1) with the entries that are not shown (or not finite) replaced by
    the discrete harmonic extension of the shown ones.

    The hidden entries solve the five-point Laplace equation with the shown values as
    boundary data (scipy.sparse.linalg.spsolve), so that smooth (Gouraud) shading of a
    cell on a mask's edge blends the field into a continuation of itself rather than a
    hole; the mask is drawn over the hidden region. Zeros where no shown value is
    connected (a map with nothing shown).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.linalg import spsolve

    v = np.asarray(values, dtype=float)
    known = np.asarray(shown, dtype=bool) & np.isfinite(v)
    out = np.where(known, v, 0.0)
    if known.all() or not known.any():
        return out
    hidden = np.argwhere(~known)
    number = np.full(v.shape, -1)
    number[~known] = np.arange(hidden.shape[0])
    own = np.arange(hidden.shape[0])
    rows, cols, data = [], [], []
    rhs = np.zeros(hidden.shape[0])
    for step in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        j, k = (hidden + step).T
        inside = (j >= 0) & (j < v.shape[0]) & (k >= 0) & (k < v.shape[1])
        i, j, k = own[inside], j[inside], k[inside]
        rows += [i]
        cols += [i]
        data += [np.ones(i.size)]
        edge = known[j, k]
        np.add.at(rhs, i[edge], v[j[edge], k[edge]])
        rows += [i[~edge]]
        cols += [number[j[~edge], k[~edge]]]
        data += [-np.ones(int((~edge).sum()))]
    matrix = coo_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))),
                        shape=(rhs.size, rhs.size)).tocsc()
    out[~known] = spsolve(matrix, rhs)
    return out


def draw_region(ax, rings, *, facecolor: str = "0.93", edgecolor: str = "0.45",
                zorder: float = 3.6) -> None:
    """Fill the union of the closed outlines ``rings`` with its boundary drawn: every
    outline's edge first, then every face over the edges, so that only the edges on the
    union's boundary stay visible (the region the head sweeps over a beat window)."""
    for ring in rings:
        ax.fill(ring[:, 0], ring[:, 1], facecolor="none", edgecolor=edgecolor, lw=1.6,
                zorder=zorder)
    for ring in rings:
        ax.fill(ring[:, 0], ring[:, 1], facecolor=facecolor, edgecolor="none", zorder=zorder)


def band_points(first, second, centreline: np.ndarray) -> np.ndarray:
    """(M, 2) in-plane points of the map's grid refined REFINE times within BAND_CELLS grid
    spacings of the flagellum's centreline (its in-plane coordinates (Nf, 2)), where |u|
    and omega vary on the scale of the distance to the line forces; the points of the
    coarse grid itself are left out."""
    from scipy.spatial import cKDTree

    h = max(first[1] - first[0], second[1] - second[0])
    fine1 = np.linspace(first[0], first[-1], (first.size - 1) * REFINE + 1)
    fine2 = np.linspace(second[0], second[-1], (second.size - 1) * REFINE + 1)
    g1, g2 = np.meshgrid(fine1, fine2)
    coarse = (np.arange(fine2.size)[:, None] % REFINE == 0) & (
        np.arange(fine1.size)[None, :] % REFINE == 0)
    # the centreline resampled at a tenth of the fine spacing, then the distance to it
    step = np.linalg.norm(np.diff(centreline, axis=0), axis=1)
    pieces = np.maximum(1, np.ceil(step / (h / REFINE / 10)).astype(int))
    line = np.vstack([centreline[i] + np.linspace(0, 1, m, endpoint=False)[:, None]
                      * (centreline[i + 1] - centreline[i]) for i, m in enumerate(pieces)]
                     + [centreline[-1:]])
    distance, _ = cKDTree(line).query(np.column_stack([g1.ravel(), g2.ravel()]))
    near = (distance.reshape(g1.shape) <= BAND_CELLS * h) & ~coarse
    return np.column_stack([g1[near], g2[near]])
