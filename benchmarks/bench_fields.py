"""Speed of flowviz's flow fields against the raw Stokeslet kernel (docs/model.md §11).

One process, one input: a swimmer-like instant at the default resolution (a
curved flagellum of Nf = 101 grid points with smooth forces, attached to the
head of Nh = 320 triangles whose tractions solve its boundary-element problem
for a rigid motion, sperm.hydro.head.HeadModel), on a 400 x 400 grid of the
plane of the beat around the cell. Measured:

1. the raw kernel: flowviz.stokes.sums.stokeslet_sum of all far-field sources
   (Nf + q Nh point forces) at all grid points;
2. the velocity field of one instant (flowviz.velocity: near-field refinement,
   inside-head mask and bookkeeping included), its pair rate M (Nf + q Nh) / time
   as a fraction of the raw kernel's rate (target >= 75%, i.e. overhead <= 25%);
3. the vorticity field of one instant;
4. a beat average (flowviz.time_average) of 50 frames on the same grid.

Numba compilation is kept out of the figures (a warm-up call first). Prints a
table and writes benchmarks/results/bench_fields.json. ``--quick``: a 100 x 100
grid and 10 frames.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import numpy as np
import xarray as xr

import flowviz
from flowviz.grids import run_extent
from flowviz.runfile.contract import rotation_z
from flowviz.sources import InstantFlow, body_layer, instant
from flowviz.stokes.sums import stokeslet_sum


def swimmer_like_run(n_frames: int, nf: int = 101, nh: int = 320) -> xr.Dataset:
    """The flow variables of a beating swimmer-like run (module docstring), period 1."""
    from sperm.hydro.head import HeadModel

    head = HeadModel((0.0625, 0.0375, 0.0375), nh)
    s = np.linspace(0.0, 1.0, nf)
    w = np.full(nf, s[1])
    w[[0, -1]] *= 0.5
    t = np.linspace(0.0, 1.0, n_frames)
    x = np.empty((t.size, nf, 3))
    f = np.empty((t.size, nf, 3))
    f_head = np.empty((t.size, nh, 3))
    phi = np.empty((t.size, nf))
    for k, tk in enumerate(t):
        angle = 0.3 * math.sin(2 * math.pi * tk)
        phi[k] = angle + 0.8 * np.sin(2 * math.pi * (s - tk)) * s
        dx = np.stack([np.cos(phi[k]), np.sin(phi[k]), 0 * s], -1)
        rot = rotation_z(angle)
        center = np.array([-0.1 * tk, 0.0, 0.0])
        pole = center + rot @ head.junction
        x[k] = pole + _integrate(dx, s[1])
        f[k] = 50 * np.stack([np.cos(3 * s + tk), np.sin(2 * s - tk) + 0.5, 0 * s], -1)
        f_body = head.solve(head.rigid_velocity([1.0, 0.3 * math.cos(2 * math.pi * tk), 0.0],
                                                [0.0, 0.0, 2.0]))
        f_head[k] = f_body @ rot.T
    head_center = np.stack([[-0.1 * tk, 0.0, 0.0] for tk in t])
    head_angle = 0.3 * np.sin(2 * math.pi * t)
    return xr.Dataset(
        {
            "x": (("time", "s", "xyz"), x),
            "f_flagellum": (("time", "s", "xyz"), f),
            "f_head": (("time", "element", "xyz"), f_head),
            "head_center": (("time", "xyz"), head_center),
            "head_angle": (("time",), head_angle),
            "phi": (("time", "s"), phi),
            "s_weight": (("s",), w),
            "head_vertices": (("vertex", "xyz"), head.vertices),
            "head_triangles": (("element", "corner"), head.triangles),
        },
        coords={"time": t, "s": s},
        attrs={"Sp": 4.0, "xi_perp": 0.3, "head_rule": head.head_rule,
               "head_semi_axes": list(head.semi_axes)},
    )


def _integrate(tangent: np.ndarray, ds: float) -> np.ndarray:
    """Positions from unit tangents by the trapezoidal rule, starting at 0."""
    steps = 0.5 * (tangent[1:] + tangent[:-1]) * ds
    return np.concatenate([np.zeros((1, 3)), np.cumsum(steps, axis=0)])


def _best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="100 x 100 grid, 10 frames")
    parser.add_argument("--repeat", type=int, default=3, help="timings are the best of REPEAT")
    args = parser.parse_args()
    n_grid, n_frames = (100, 10) if args.quick else (400, 50)

    ds = swimmer_like_run(n_frames)
    extent = run_extent(ds, margin=0.25)
    grid = flowviz.plane_grid(extent, n_grid)
    points = np.stack([*np.meshgrid(grid["x"], grid["y"]), np.zeros((n_grid, n_grid))],
                      -1).reshape(-1, 3)
    inst = instant(ds, 0)
    flow = InstantFlow(inst)
    layer = body_layer(inst)  # the head's element rule (curved elements), lab frame
    q_pts = inst.head_center + layer.points @ rotation_z(inst.head_angle).T
    q_w = layer.weights
    q = q_w.size // inst.head_triangles.shape[0]
    src = np.concatenate([inst.x, q_pts])
    frc = np.concatenate([inst.f_flagellum * inst.s_weight[:, None],
                          np.repeat(inst.f_head, q, axis=0) * q_w[:, None]])
    n_src = src.shape[0]
    pairs = points.shape[0] * n_src

    # warm-up (numba compilation, caches)
    stokeslet_sum(points[:100], src, frc)
    flow.velocity(points[::50])
    flow.gradient(points[::50])

    t_raw = _best(lambda: stokeslet_sum(points, src, frc), args.repeat)
    t_vel = _best(lambda: flowviz.velocity(ds, grid, time=0.0), args.repeat)
    t_vort = _best(lambda: flowviz.vorticity(ds, grid, time=0.0), 1)
    t_avg = _best(lambda: flowviz.time_average(ds, grid, period=1.0, n_periods=1), 1)
    u = flowviz.velocity(ds, grid, time=0.0)
    nan = int(np.isnan(u.values[..., 0]).sum())
    results = {
        "grid": f"{n_grid} x {n_grid}",
        "targets": int(points.shape[0]),
        "sources": int(n_src),
        "Nf": int(inst.s.size),
        "Nh": int(inst.head_triangles.shape[0]),
        "raw_kernel_s": t_raw,
        "raw_pairs_per_s": pairs / t_raw,
        "velocity_s": t_vel,
        "velocity_pairs_per_s": pairs / t_vel,
        "velocity_fraction_of_raw": t_raw / t_vel,
        "vorticity_s": t_vort,
        "beat_average_frames": n_frames,
        "beat_average_s": t_avg,
        "inside_head_targets": nan,
        "load_average": os.getloadavg()[0],
    }
    print(f"flow field benchmark: {results['grid']} grid, {n_src} sources "
          f"(Nf = {results['Nf']}, Nh = {results['Nh']} x {q} points), "
          f"load average {results['load_average']:.1f}")
    print(f"  raw kernel (stokeslet_sum)    {t_raw:8.3f} s   {pairs / t_raw:.3e} pairs/s")
    print(f"  velocity of one instant       {t_vel:8.3f} s   {pairs / t_vel:.3e} pairs/s "
          f"= {100 * t_raw / t_vel:.0f}% of raw (target >= 75%)")
    print(f"  vorticity of one instant      {t_vort:8.3f} s")
    print(f"  beat average of {n_frames} frames     {t_avg:8.3f} s")
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    (out / "bench_fields.json").write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
