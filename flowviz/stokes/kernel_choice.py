"""The double-precision kernel of this CPU: the refined single-precision estimate of
1/|r| or sqrt and divide (docs/model.md §2.3).

Where sqrt and divide are faster than the estimate (some AVX2 CPUs), the
double-precision sums use the exact kernel instead: :func:`double_kernel` measures both
once per CPU (:func:`measure_double_kernels`) and caches the choice in
$XDG_CACHE_HOME/flowviz/double_kernel.json; FLOWVIZ_DOUBLE_KERNEL pins it.
"""

from __future__ import annotations

import numpy as np

from flowviz.runfile import checks
from flowviz.stokes.pair_sums import PAD
from flowviz.stokes.target_loops import LOOPS, pack_sources

__all__ = [
    "DOUBLE_KERNELS",
    "KERNEL_ENV",
    "double_exact",
    "double_kernel",
    "measure_double_kernels",
]

DOUBLE_KERNELS = ("estimate", "exact")
"""The two double-precision kernels: 1/|r| from the float32 estimate refined in double
precision (fastest with 512-bit vectors), or from sqrt and divide (fastest on some
AVX2 CPUs). Both are ~1 ulp."""
KERNEL_ENV = "FLOWVIZ_DOUBLE_KERNEL"
"""Environment variable that pins the double-precision kernel (one of DOUBLE_KERNELS)."""
_chosen: dict[str, str] = {}


def _cpu_key() -> str:
    """What identifies this CPU's choice: model name, vector extensions, numba version."""
    import numba

    model, flags = "", ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "model name" and not model:
                    model = value.strip()
                elif key.strip() == "flags" and not flags:
                    flags = " ".join(x for x in value.split() if x.startswith(("avx", "fma")))
    except OSError:
        import platform

        model = platform.processor() or platform.machine()
    return f"{model} | {flags} | numba {numba.__version__}"


def _cache_file():
    import os
    from pathlib import Path

    root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(root) / "flowviz" / "double_kernel.json"


def measure_double_kernels(n_targets: int = 256, n_sources: int = 4096,
                           repeat: int = 9) -> dict[str, float]:
    """Thread CPU seconds of one serial Stokeslet sum (n_targets x n_sources) by each kernel.

    Best of ``repeat`` interleaved runs, after a first call that compiles (or loads)
    the loops; thread CPU time, so that other processes on the machine matter less.

    Returns
    -------
    dict
        {kernel name: seconds} for the names of DOUBLE_KERNELS.
    """
    import time

    rng = np.random.default_rng(0)
    t = rng.random((n_targets, 3))
    s64 = pack_sources(rng.random((n_sources, 3)), rng.standard_normal((n_sources, 3)),
                       PAD["double"])
    out = np.empty((n_targets, 3))
    loops = {name: LOOPS[False][("sum", name)] for name in DOUBLE_KERNELS}
    seconds = dict.fromkeys(DOUBLE_KERNELS, np.inf)
    for loop in loops.values():
        loop(t, s64, out)
    for _ in range(repeat):
        for name, loop in loops.items():
            start = time.thread_time()
            loop(t, s64, out)
            seconds[name] = min(seconds[name], time.thread_time() - start)
    return seconds


def double_kernel() -> str:
    """The double-precision kernel of this CPU, one of DOUBLE_KERNELS.

    Chosen once per process: the environment variable FLOWVIZ_DOUBLE_KERNEL if set;
    else the choice cached for this CPU (model, vector extensions, numba version) in
    $XDG_CACHE_HOME/flowviz/double_kernel.json (default ~/.cache); else measured
    (:func:`measure_double_kernels`): the faster,
    and "estimate" unless "exact" is at least 5 % faster; the measurement is cached.
    Bit-for-bit results (and an exact resume) need the same kernel: pin it with the
    environment variable when runs move between machines.

    Raises
    ------
    ValueError
        FLOWVIZ_DOUBLE_KERNEL holds a name that is not in DOUBLE_KERNELS.
    """
    if "double" in _chosen:
        return _chosen["double"]
    import json
    import os

    pinned = os.environ.get(KERNEL_ENV)
    if pinned is not None:
        checks.choice(KERNEL_ENV, pinned, DOUBLE_KERNELS)
        _chosen["double"] = pinned
        return pinned
    key, path = _cpu_key(), _cache_file()
    try:
        cached = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        cached = {}
    entry = cached.get(key) if isinstance(cached, dict) else None
    if isinstance(entry, dict) and entry.get("kernel") in DOUBLE_KERNELS:
        _chosen["double"] = entry["kernel"]
        return entry["kernel"]
    seconds = measure_double_kernels()
    name = "exact" if seconds["exact"] < 0.95 * seconds["estimate"] else "estimate"
    cached = cached if isinstance(cached, dict) else {}
    cached[key] = {"kernel": name, "seconds": seconds}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(cached, indent=1), encoding="utf-8")
        tmp.replace(path)
    except OSError:
        pass  # a read-only home: measured again by the next process
    _chosen["double"] = name
    return name


def double_exact() -> bool:
    """Whether :func:`double_kernel` is "exact": the ``exact`` flag of the serial entry
    points (flowviz.stokes.target_loops.serial_sum, ...)."""
    return double_kernel() == "exact"

