"""No-slip on the head surface of a real run (docs/model.md §11.8).

    PYTHONPATH=. python benchmarks/noslip_run.py RUN.nc [--random 2000]

flowviz.velocity at points on the spheroid pushed 1e-6 outwards along its normal
(collocation points, mesh vertices, edge midpoints projected on the spheroid,
random spheroid points) against the head's rigid motion base_velocity +
Omega e_z x (y - x(0)), relative to the largest rigid speed on the head, at every
saved instant; points within 0.02 L of the junction reported apart. Prints the
median / max per set over all instants, and where the maximum away from the
junction sits (body frame).
"""

from __future__ import annotations

import argparse

import numpy as np
import xarray as xr

import flowviz
from flowviz.runfile.contract import rotation_z


def project(points, axes):
    a = np.asarray(axes)
    level = np.sqrt(np.sum((points / a) ** 2, axis=1))
    return points / level[:, None]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("--random", type=int, default=2000)
    ap.add_argument("--offset", type=float, default=1e-6)
    args = ap.parse_args()
    ds = xr.open_dataset(args.run).load()
    axes = np.array([float(a) for a in ds.attrs["head_semi_axes"]])
    v, tri = ds.head_vertices.values, ds.head_triangles.values
    edges = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]),
                              axis=1), axis=0)
    rng = np.random.default_rng(11)
    sets = {"collocation": project(v[tri].mean(axis=1), axes), "vertices": v,
            "midpoints": project(v[edges].mean(axis=1), axes),
            "random": project(rng.normal(size=(args.random, 3)), axes)}
    for name, y in sets.items():
        normal = y / axes**2
        sets[name] = y + args.offset * normal / np.linalg.norm(normal, axis=1)[:, None]
    errors = {name: [] for name in [*sets, "near junction"]}
    worst = (0.0, None)
    all_body = np.concatenate(list(sets.values()))
    for k in range(ds.sizes["time"]):
        rot = rotation_z(float(ds.head_angle[k]))
        junction = ds.x.values[k, 0]

        def rigid_motion(body, k=k, rot=rot, junction=junction):
            lab = ds.head_center.values[k] + body @ rot.T
            omega = float(ds.base_angular_velocity[k])
            return lab, ds.base_velocity.values[k] + omega * np.cross([0.0, 0.0, 1.0],
                                                                     lab - junction)

        speed = np.linalg.norm(rigid_motion(all_body)[1], axis=1).max()
        near = []
        for name, body in sets.items():
            lab, rigid = rigid_motion(body)
            u = flowviz.velocity(ds, lab, time=float(ds.time[k])).values
            err = np.linalg.norm(u - rigid, axis=1) / speed
            away = np.linalg.norm(lab - junction, axis=1) > 0.02
            errors[name].append(err[away])
            near.append(err[~away])
            if err[away].max() > worst[0]:
                worst = (err[away].max(), (name, body[away][np.argmax(err[away])]))
        errors["near junction"].append(np.concatenate(near))
    print(f"{args.run}: {ds.sizes['time']} instants, Nh = {tri.shape[0]}, "
          f"head_rule {ds.attrs['head_rule']}")
    for name, e in errors.items():
        e = np.concatenate(e)
        print(f"  {name:14s} median {100 * np.median(e):.3f} %  max {100 * e.max():.3f} %")
    print(f"  max away from the junction {100 * worst[0]:.3f} % at {worst[1][0]} "
          f"{np.round(worst[1][1], 4)}")


if __name__ == "__main__":
    main()
