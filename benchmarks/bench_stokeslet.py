"""Benchmark of the Stokeslet sums of flowviz.stokes.sums (docs/model.md §2.3).

One process, one set of inputs: N = 2000 point forces in the unit cube and M targets
on a square grid in the plane z = 0.5 through them (M = 40,000, 250,000, 1,000,000;
``--quick``: 4,000 and 40,000). For each M it times

- the vectorised numpy reference (chunks of targets; the baseline),
- stokeslet_sum in double and in single precision (numba, all threads),
- the exact double-precision kernel (sqrt and divide; the kernels' fallback),
- fmm3dpy.stfmm3d at requested accuracy 1e-6 (serial Fortran),

and prints pair interactions per second, the ratios, the accuracy of each against
the double-precision kernel, 1- versus 2-thread scaling, and the fraction of this
machine's limit for each kernel's instruction mix. The limits come from numba
micro-kernels run here on one thread over an L1-resident array:

- exact double: the throughput of 1/sqrt(x) as sqrt and divide (the divider), in
  parallel with the kernel's other floating-point operations on the FMA ports;
- fast double: the throughput of the kernel's own 1/sqrt (single-precision estimate
  plus one fourth-order refinement step, flowviz.stokes.pair_sums._rsqrt_f64) plus the other
  operations;
- single: the throughput of the single-precision estimate with one Newton step plus
  the other operations in single precision;

where "the other operations" are the OTHER_OPS vector floating-point operations per
pair that the kernels execute besides 1/|r| (counted in their source and compiled
code) at the measured throughput of independent fused multiply-adds. The limit of
T threads is T times that of one (the machine has one thread per core). The
micro-kernels are timed in thread CPU time; the kernels in wall time (the targets)
and also in process CPU time, whose fraction of the limit does not depend on what
else runs on the machine.

Numba compilation is done before any timing (and cached, so a second run loads it);
the compile or cache-load time is printed separately. Results are also written as
JSON to benchmarks/results/ (gitignored).

    /work/venv/bin/python benchmarks/bench_stokeslet.py [--quick] [--no-fmm]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from datetime import UTC, datetime
from pathlib import Path

import numba
import numpy as np
from numba import float32, njit, prange

from flowviz.stokes.kernel_choice import double_kernel, measure_double_kernels
from flowviz.stokes.pair_sums import (
    _raw_rsqrt_estimate,
    _rsqrt_f32,
    _rsqrt_f64,
    _wide_vectors,
    target_sum_exact,
)
from flowviz.stokes.sums import stokeslet_sum

N_SOURCES = 2000
SIZES = (40_000, 250_000, 1_000_000)
QUICK_SIZES = (4_000, 40_000)
FMM_EPS = 1e-6
OTHER_OPS = {"exact double": 19, "double": 23, "single": 23}
"""Vector FP operations per pair besides 1/|r|, counted in the kernels' compiled loops:
r (3), |r|^2 (3), r.f (3), 1/|r|^3 and its product with r.f (3), the three
accumulations (6), the r = 0 mask (1 compare in the exact kernel; compare and two
blends in the fast ones) and, in the fast kernels, the check |r|^2 < 1e-36 (2)."""


# --------------------------------------------------------------------------------------
# Baselines
# --------------------------------------------------------------------------------------


def numpy_reference(x, y, f, chunk=128):
    """u_i = sum_j G(x_i - y_j) f_j, vectorised over (chunk, N) blocks of pairs (the
    baseline): one array per Cartesian component, in-place arithmetic, and the sum
    sum_j (r.f) r_j / r^3 = x_i sum_j q_ij - (q y)_i with q = (r.f)/r^3 as products
    with BLAS."""
    out = np.empty_like(x)
    m = min(chunk, x.shape[0])
    r = np.empty((3, m, y.shape[0]))
    d2, inv, q, tmp = (np.empty((m, y.shape[0])) for _ in range(4))
    for start in range(0, x.shape[0], chunk):
        xc = x[start : start + chunk]
        k = xc.shape[0]
        rk, d2k, invk, qk, tk = r[:, :k], d2[:k], inv[:k], q[:k], tmp[:k]
        for c in range(3):
            np.subtract(xc[:, c, None], y[None, :, c], out=rk[c])
        np.multiply(rk[0], rk[0], out=d2k)
        for c in (1, 2):
            np.multiply(rk[c], rk[c], out=tk)
            d2k += tk
        np.sqrt(d2k, out=tk)
        invk[:] = 0.0
        np.divide(1.0, tk, out=invk, where=d2k > 0.0)
        np.multiply(rk[0], f[:, 0], out=qk)
        for c in (1, 2):
            np.multiply(rk[c], f[:, c], out=tk)
            qk += tk
        np.multiply(invk, invk, out=tk)
        tk *= invk
        qk *= tk
        out[start : start + k] = invk @ f + xc * qk.sum(axis=1)[:, None] - qk @ y
    return out


@njit(cache=True, error_model="numpy", parallel=True)
def _exact_sum(t, s, out):
    """The exact double-precision kernel of flowviz.stokes.pair_sums over all targets."""
    for i in prange(t.shape[0]):
        u = target_sum_exact(t[i, 0], t[i, 1], t[i, 2], s)
        out[i, 0], out[i, 1], out[i, 2] = u


def exact_sum(x, y, f):
    out = np.empty_like(x)
    _exact_sum(x, np.ascontiguousarray(np.concatenate([y, f], axis=1).T), out)
    return out


def fmm_sum(x, y, f):
    """fmm3dpy's Stokes FMM, scaled to our normalisation (it returns G f / (8 pi))."""
    import fmm3dpy

    out = fmm3dpy.stfmm3d(
        eps=FMM_EPS, sources=y.T.copy(), stoklet=f.T.copy(), targets=x.T.copy(), ifppregtarg=1
    )
    return 8 * np.pi * out.pottarg.reshape(3, -1).T


# --------------------------------------------------------------------------------------
# Micro-kernels: the machine's limits for each instruction mix (one thread)
# --------------------------------------------------------------------------------------

_MK = {"cache": True, "error_model": "numpy", "fastmath": {"reassoc", "contract"}}


@njit(**_MK)
def _mk_sqrt_divide(a, reps):
    s = 0.0
    for _ in range(reps):
        for j in range(a.shape[0]):
            s += 1.0 / np.sqrt(a[j])
    return s


@njit(**_MK)
def _mk_rsqrt_f64(a, reps):
    _wide_vectors()
    _raw_rsqrt_estimate()
    s = 0.0
    for _ in range(reps):
        for j in range(a.shape[0]):
            s += _rsqrt_f64(a[j])
    return s


@njit(**_MK)
def _mk_rsqrt_f32(a, reps):
    _wide_vectors()
    s = float32(0.0)
    for _ in range(reps):
        for j in range(a.shape[0]):
            s += _rsqrt_f32(a[j])
    return s


def _fma_kernel(dtype):
    c = [dtype(1.0 + 1e-3 * k) for k in range(8)]
    c0, c1, c2, c3, c4, c5, c6, c7 = c

    def fma(a, reps):
        _wide_vectors()
        z = a[0] - a[0]
        s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = z
        for _ in range(reps):
            for j in range(a.shape[0]):
                x = a[j]
                s0 += x * c0
                s1 += x * c1
                s2 += x * c2
                s3 += x * c3
                s4 += x * c4
                s5 += x * c5
                s6 += x * c6
                s7 += x * c7
        return s0 + s1 + s2 + s3 + s4 + s5 + s6 + s7

    return njit(**_MK)(fma)


_mk_fma_f64 = _fma_kernel(np.float64)
_mk_fma_f32 = _fma_kernel(np.float32)


def _per_element(kernel, a, ops_per_element=1, seconds=0.3):
    """Seconds per element-operation of ``kernel(a, reps)``, best of 5 runs."""
    kernel(a, 1)
    reps = 1
    while True:
        t0 = time.perf_counter()
        kernel(a, reps)
        dt = time.perf_counter() - t0
        if dt > seconds / 5:
            break
        reps *= 4
    best = min(_timed(kernel, a, reps) for _ in range(5))
    return best / (reps * a.size * ops_per_element)


def _timed(kernel, *args):
    """CPU time of this thread: insensitive to other processes sharing the core."""
    t0 = time.thread_time()
    kernel(*args)
    return time.thread_time() - t0


def machine_limits():
    """Pairs per second of one thread for each kernel's instruction mix (see module doc)."""
    numba.set_num_threads(1)
    a64 = 0.5 + np.random.default_rng(0).random(2048)
    a32 = a64.astype(np.float32)
    t = {
        "sqrt+divide f64": _per_element(_mk_sqrt_divide, a64),
        "rsqrt estimate+4th-order step f64": _per_element(_mk_rsqrt_f64, a64),
        "rsqrt estimate+1 step f32": _per_element(_mk_rsqrt_f32, a32),
        "fma f64": _per_element(_mk_fma_f64, a64, 8),
        "fma f32": _per_element(_mk_fma_f32, a32, 8),
    }
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    limits = {
        "exact double": 1.0 / max(t["sqrt+divide f64"], OTHER_OPS["exact double"] * t["fma f64"]),
        "double": 1.0
        / (t["rsqrt estimate+4th-order step f64"] + OTHER_OPS["double"] * t["fma f64"]),
        "single": 1.0 / (t["rsqrt estimate+1 step f32"] + OTHER_OPS["single"] * t["fma f32"]),
    }
    return {k: v * 1e9 for k, v in t.items()}, limits


# --------------------------------------------------------------------------------------
# The benchmark
# --------------------------------------------------------------------------------------


def plane_targets(m):
    side = math.isqrt(m)
    g = np.linspace(-0.5, 1.5, side)
    gx, gy = np.meshgrid(g, g, indexing="ij")
    return np.column_stack([gx.ravel(), gy.ravel(), np.full(side * side, 0.5)])


def best_time(func, repeats):
    """(wall seconds, CPU seconds of the process over all threads, result), best of
    ``repeats`` runs."""
    best, best_cpu = np.inf, np.inf
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        result = func()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return best, best_cpu, result


def relative_error(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="small M (smoke run)")
    parser.add_argument("--no-fmm", action="store_true", help="skip fmm3dpy")
    parser.add_argument("--output", type=Path, default=Path(__file__).parent / "results")
    args = parser.parse_args(argv)
    sizes = QUICK_SIZES if args.quick else SIZES
    threads = numba.config.NUMBA_NUM_THREADS

    rng = np.random.default_rng(2023)
    y = rng.random((N_SOURCES, 3))
    f = rng.standard_normal((N_SOURCES, 3))
    load_start = os.getloadavg()

    t0 = time.perf_counter()
    small = plane_targets(16)
    for precision in ("double", "single"):
        for parallel in (False, True):
            stokeslet_sum(small, y, f, precision=precision, parallel=parallel)
    exact_sum(small, y, f)
    compile_s = time.perf_counter() - t0
    op_ns, limits = machine_limits()
    choice = {name: 4096 * 256 / sec / 1e9 for name, sec in measure_double_kernels().items()}
    print(f"double-precision kernel of this CPU: {double_kernel()} (serial, 256 x 4096 "
          f"pairs: " + ", ".join(f"{k} {v:.2f} Gpairs/s" for k, v in choice.items()) + ")")

    kernels = {
        "numpy": lambda x: numpy_reference(x, y, f),
        "double": lambda x: stokeslet_sum(x, y, f, precision="double"),
        "single": lambda x: stokeslet_sum(x, y, f, precision="single"),
        "exact double": lambda x: exact_sum(x, y, f),
    }
    if not args.no_fmm:
        kernels["fmm3dpy 1e-6"] = lambda x: fmm_sum(x, y, f)

    rows = []
    for m in sizes:
        x = plane_targets(m)
        pairs = x.shape[0] * N_SOURCES
        times, cpu, results = {}, {}, {}
        for name, func in kernels.items():
            slow = name in ("numpy", "fmm3dpy 1e-6")
            times[name], cpu[name], results[name] = best_time(
                lambda func=func, x=x: func(x), 1 if slow else 3
            )
        for name in kernels:
            rows.append(
                {
                    "M": x.shape[0],
                    "kernel": name,
                    "seconds": times[name],
                    "cpu_seconds": cpu[name],
                    "pairs_per_s": pairs / times[name],
                    "speedup_vs_numpy": times["numpy"] / times[name],
                    "speedup_vs_fmm": (
                        times["fmm3dpy 1e-6"] / times[name] if "fmm3dpy 1e-6" in times else None
                    ),
                    "rel_error_vs_double": relative_error(results[name], results["double"]),
                    "fraction_of_limit": (
                        pairs / times[name] / (threads * limits[name]) if name in limits else None
                    ),
                    "fraction_of_limit_cpu": (
                        pairs / cpu[name] / limits[name] if name in limits else None
                    ),
                }
            )

    # 1 versus all threads at the largest M
    x = plane_targets(sizes[-1])
    pairs = x.shape[0] * N_SOURCES
    scaling = {}
    for precision in ("double", "single"):
        per_threads = {}
        for n in sorted({1, threads}):
            numba.set_num_threads(n)
            per_threads[n], _, _ = best_time(lambda p=precision: stokeslet_sum(x, y, f, p), 3)
        numba.set_num_threads(threads)
        scaling[precision] = {
            "seconds": {str(n): s for n, s in per_threads.items()},
            "speedup": per_threads[1] / per_threads[threads],
            "fraction_of_limit_1_thread": pairs / per_threads[1] / limits[precision],
        }
    load_end = os.getloadavg()

    largest = [r for r in rows if r["M"] == x.shape[0]]
    by_name = {r["kernel"]: r for r in largest}
    summary = {
        "double_vs_numpy": by_name["double"]["speedup_vs_numpy"],
        "double_vs_fmm": by_name["double"]["speedup_vs_fmm"],
        "single_vs_double": by_name["double"]["seconds"] / by_name["single"]["seconds"],
        "double_fraction_of_limit": by_name["double"]["fraction_of_limit"],
        "single_fraction_of_limit": by_name["single"]["fraction_of_limit"],
        "double_thread_speedup": scaling["double"]["speedup"],
        "single_thread_speedup": scaling["single"]["speedup"],
    }
    targets = {
        "double_vs_numpy": 25,
        "double_vs_fmm": 30,
        "single_vs_double": 2,
        "double_fraction_of_limit": 0.6,
        "single_fraction_of_limit": 0.6,
        "double_thread_speedup": 1.7,
        "single_thread_speedup": 1.7,
    }

    print(f"Stokeslet sums, N = {N_SOURCES} sources, targets on a plane; {threads} threads")
    print(
        f"CPU: {platform.processor() or platform.machine()}, numba {numba.__version__}, "
        f"threading layer {numba.threading_layer()}"
    )
    print(
        f"load average at start {load_start[0]:.2f}, at end {load_end[0]:.2f} "
        "(above ~0.5 the machine was busy and the numbers are noisy)"
    )
    print(f"compile or cache load of the kernels: {compile_s:.2f} s (not in the figures)")
    print("\nMicro-kernels (one thread), ns per element-operation:")
    for k, v in op_ns.items():
        print(f"  {k:34s} {v:8.4f}")
    print(
        "Limits (one thread), Gpairs/s: "
        + ", ".join(f"{k} {v / 1e9:.3f}" for k, v in limits.items())
    )
    header = (
        f"\n{'M':>9} {'kernel':>13} {'seconds':>9} {'cpu s':>8} {'Gpairs/s':>9} {'x numpy':>8} "
        f"{'x fmm':>7} {'rel.err':>9} {'of limit':>8} {'(cpu)':>6}"
    )
    print(header)
    for r in rows:
        fmm = f"{r['speedup_vs_fmm']:7.2f}" if r["speedup_vs_fmm"] is not None else f"{'':7}"
        lim = f"{'':8} {'':6}"
        if r["fraction_of_limit"] is not None:
            lim = f"{r['fraction_of_limit']:8.0%} {r['fraction_of_limit_cpu']:6.0%}"
        print(
            f"{r['M']:9d} {r['kernel']:>13} {r['seconds']:9.3f} {r['cpu_seconds']:8.3f} "
            f"{r['pairs_per_s'] / 1e9:9.3f} {r['speedup_vs_numpy']:8.1f} {fmm} "
            f"{r['rel_error_vs_double']:9.1e} {lim}"
        )
    print(
        "(seconds: wall clock, best of 3, numpy and fmm3dpy one run; cpu s: CPU time of "
        "all threads; of limit: pairs/s over the limit of all threads; (cpu): pairs per "
        "CPU-second over the limit of one thread, insensitive to other processes)"
    )
    print(f"\nThread scaling at M = {x.shape[0]}:")
    for precision, sc in scaling.items():
        secs = ", ".join(f"{n} thread(s) {s:.3f} s" for n, s in sc["seconds"].items())
        print(
            f"  {precision:6s}: {secs}; speedup {sc['speedup']:.2f}; "
            f"1 thread at {sc['fraction_of_limit_1_thread']:.0%} of its limit"
        )
    print(f"\nTargets at M = {x.shape[0]}:")
    for k, v in summary.items():
        if v is None:
            continue
        print(
            f"  {k:26s} {v:7.2f}  (target >= {targets[k]})  "
            f"{'met' if v >= targets[k] else 'NOT met'}"
        )

    args.output.mkdir(parents=True, exist_ok=True)
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    path = args.output / f"bench_stokeslet_{stamp}{'_quick' if args.quick else ''}.json"
    record = {
        "date": stamp,
        "quick": args.quick,
        "machine": {
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "numba_threads": threads,
            "numba": numba.__version__,
            "load_average_start": load_start,
            "load_average_end": load_end,
        },
        "n_sources": N_SOURCES,
        "compile_or_cache_load_s": compile_s,
        "micro_kernel_ns": op_ns,
        "limits_pairs_per_s_one_thread": limits,
        "rows": rows,
        "thread_scaling": scaling,
        "summary": summary,
        "targets": targets,
    }
    path.write_text(json.dumps(record, indent=2))
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
