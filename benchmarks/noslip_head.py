"""No-slip of the head's single layer over its whole surface, by method.

    PYTHONPATH=. python benchmarks/noslip_head.py [--nh 80 320 1280] [--methods flat sub2 ...]

For rigid motions of the head (translation along e_x, e_y, rotation about e_z
through the junction, |Omega| a1 = 1) the BEM tractions are evaluated 1e-6
outside the true spheroid (along its normal) at the mesh vertices, the edge
midpoints projected on the spheroid and 2000 random spheroid points; errors
relative to the largest rigid speed on the head. Also the resistance against
the exact spheroid. Methods: "flat" (the inscribed polyhedron, the former
default), "subK" (each element replaced by its 4^K flat sub-triangles on the
spheroid, the same traction on all: the exact curved element in the limit K ->
inf), "curved" (SingleLayer with semi_axes: each triangle's radial projection on
the spheroid, docs/pending-issue14.md), "current" (the package's HeadModel as it
is). Results: docs/pending-issue14.md §3.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from flowviz.stokes.mesh import project_onto_spheroid, spheroid_mesh
from flowviz.stokes.quadrature import triangle_geometry
from flowviz.stokes.single_layer import SingleLayer
from sperm.hydro.exact import prolate_spheroid_resistance

AXES = (0.1, 0.05, 0.05)


def spheroid_normal(x, axes):
    a1, a2, _ = axes
    n = x / np.array([a1**2, a2**2, a2**2])
    return n / np.linalg.norm(n, axis=1)[:, None]


def surface_points(axes, vertices, triangles, rng, n_random=2000, offset=1e-6):
    edges = np.unique(np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]],
                                              triangles[:, [2, 0]]]), axis=1), axis=0)
    colloc = project_onto_spheroid(vertices[triangles].mean(axis=1), axes)
    mids = project_onto_spheroid(vertices[edges].mean(axis=1), axes)
    rand = project_onto_spheroid(rng.normal(size=(n_random, 3)), axes)
    sets = {"collocation": colloc, "vertices": vertices, "midpoints": mids, "random": rand}
    return {k: v + offset * spheroid_normal(v, axes) for k, v in sets.items()}


def subdivided(vertices, triangles, axes, level):
    """Every triangle into 4^level flat sub-triangles with vertices on the spheroid (radial
    projection of the flat parameter points), and the parent of every sub-triangle."""
    n = 2**level
    ij = [(i, j) for i in range(n + 1) for j in range(n + 1 - i)]
    index = {p: k for k, p in enumerate(ij)}
    bary = np.array([(1 - (i + j) / n, i / n, j / n) for i, j in ij])
    local = []
    for i in range(n):
        for j in range(n - i):
            local.append((index[i, j], index[i + 1, j], index[i, j + 1]))
            if i + j < n - 1:
                local.append((index[i + 1, j], index[i + 1, j + 1], index[i, j + 1]))
    local = np.array(local)
    pts = np.einsum("qk,ekd->eqd", bary, vertices[triangles])
    pts = project_onto_spheroid(pts.reshape(-1, 3), axes).reshape(len(triangles), -1, 3)
    nq = pts.shape[1]
    fine_t = (local[None] + nq * np.arange(len(triangles))[:, None, None]).reshape(-1, 3)
    parent = np.repeat(np.arange(len(triangles)), local.shape[0])
    return pts.reshape(-1, 3), fine_t, parent  # duplicated vertices: fine for the layer


class Flat:
    def __init__(self, axes, nh):
        self.v, self.t = spheroid_mesh(axes, nh)
        self.layer = SingleLayer(self.v, self.t)
        g = triangle_geometry(self.v, self.t)
        self.areas, self.arms = g["areas"], g["centroids"]
        self.normals = g["normals"]
        self.colloc = project_onto_spheroid(g["centroids"], axes)
        self.A = self.layer.matrix(self.colloc)

    def evaluate(self, x, f):
        return self.layer.evaluate(x, f)


class Curved(Flat):
    """Exact curved elements: SingleLayer(..., semi_axes), the elements' radial projections."""

    def __init__(self, axes, nh):
        self.v, self.t = spheroid_mesh(axes, nh)
        self.layer = SingleLayer(self.v, self.t, semi_axes=axes)
        self.areas, self.arms = self.layer.areas, self.layer.element_centroids
        self.normals = self.layer.element_normals
        self.colloc = project_onto_spheroid(self.layer.centroids, axes)
        self.A = self.layer.matrix(self.colloc)


class Sub(Flat):
    def __init__(self, axes, nh, level):
        self.v, self.t = spheroid_mesh(axes, nh)
        fv, ft, parent = subdivided(self.v, self.t, axes, level)
        self.parent = parent
        self.layer = SingleLayer(fv, ft)
        g = triangle_geometry(fv, ft)
        self.areas = np.bincount(parent, g["areas"])
        self.arms = np.stack([np.bincount(parent, g["areas"] * g["centroids"][:, k])
                              for k in range(3)], axis=1) / self.areas[:, None]
        gc = triangle_geometry(self.v, self.t)
        self.normals = gc["normals"]
        self.colloc = project_onto_spheroid(gc["centroids"], axes)
        nfine = ft.shape[0]
        a = self.layer.matrix(self.colloc).reshape(-1, nfine, 3)
        self.A = np.stack([np.stack([np.bincount(parent, a[r, :, k], minlength=nh)
                                     for k in range(3)], axis=1) for r in range(a.shape[0])])
        self.A = self.A.reshape(3 * nh, 3 * nh)

    def evaluate(self, x, f):
        return self.layer.evaluate(x, f[self.parent])


class Current(Flat):
    """The package's HeadModel as it is."""

    def __init__(self, axes, nh):
        from sperm.hydro.head import HeadModel

        self.model = HeadModel(axes, nh)
        m = self.model
        self.v, self.t = m.vertices, m.triangles
        self.areas, self.arms, self.normals = m.areas, m.centroids, m.normals
        self.colloc, self.A = m.collocation, m.A

    def evaluate(self, x, f):
        return self.model.single_layer(x, f)


def measure(method, axes, rng):
    a1 = axes[0]
    nh = method.t.shape[0]
    deflated = method.A + np.outer(method.normals.ravel(),
                                   (method.areas[:, None] * method.normals).ravel())
    junction = np.array([a1, 0.0, 0.0])
    motions = {"x": ([1, 0, 0], [0, 0, 0], None), "y": ([0, 1, 0], [0, 0, 0], None),
               "rot": ([0, 0, 0], [0, 0, 1 / a1], junction)}
    points = surface_points(axes, method.v, method.t, rng)
    out = {}
    for name, (u, om, p) in motions.items():
        p = np.zeros(3) if p is None else p
        w = np.asarray(u, float) + np.cross(om, method.colloc - p)
        f = np.linalg.solve(deflated, w.ravel()).reshape(nh, 3)
        for key, x in points.items():
            rigid = np.asarray(u, float) + np.cross(om, x - p)
            speed = np.linalg.norm(rigid, axis=1).max()
            err = np.linalg.norm(method.evaluate(x, f) - rigid, axis=1) / speed
            out[name, key] = (float(np.max(err)), float(np.median(err)))
    # resistance about the centre
    exact = np.array(prolate_spheroid_resistance(axes[0], axes[1]).matrix().diagonal())
    diag = []
    for k in range(6):
        e = np.eye(6)[k]
        w = e[:3] + np.cross(e[3:], method.colloc)
        f = np.linalg.solve(deflated, w.ravel()).reshape(nh, 3)
        ft = np.concatenate([method.areas @ f, method.areas @ np.cross(method.arms, f)])
        diag.append(8 * np.pi * ft[k])
    out["resistance"] = np.array(diag)[[0, 1, 3, 4]] / exact[[0, 1, 3, 4]] - 1
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--nh", type=int, nargs="+", default=[80, 320, 1280])
    ap.add_argument("--methods", nargs="+", default=["flat", "sub2"])
    ap.add_argument("--axes", type=float, nargs=2, default=AXES[:2])
    args = ap.parse_args()
    axes = (args.axes[0], args.axes[1], args.axes[1])
    for name in args.methods:
        for nh in args.nh:
            rng = np.random.default_rng(1)
            t0 = time.perf_counter()
            if name == "flat":
                m = Flat(axes, nh)
            elif name == "curved":
                m = Curved(axes, nh)
            elif name == "current":
                m = Current(axes, nh)
            else:
                m = Sub(axes, nh, int(name[3:]))
            t1 = time.perf_counter()
            r = measure(m, axes, rng)
            print(f"{name} Nh={nh} (build {t1 - t0:.1f} s)")
            for key in ("collocation", "vertices", "midpoints", "random"):
                row = " ".join(f"{mot}: {100 * r[mot, key][0]:.3f}/{100 * r[mot, key][1]:.3f}"
                               for mot in ("x", "y", "rot"))
                print(f"  {key:12s} max/median % {row}")
            print("  resistance err % (Fax, Ftr, Tax, Ttr):",
                  " ".join(f"{100 * e:+.3f}" for e in r["resistance"]), flush=True)


if __name__ == "__main__":
    main()
