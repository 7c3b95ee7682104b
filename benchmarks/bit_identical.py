"""Compare the run files two source trees made with benchmarks/bit_identical.sh.

    python benchmarks/bit_identical.py OLD_DIR NEW_DIR

Every variable of OLD's demo/run.nc, free.nc and clamped.nc must be in NEW's with the same
shape and the same bits (NaN equal to NaN); variables only NEW has are listed (a new
variable of the layout), attributes are not compared (provenance differs). Exit status 1
if any variable differs.
"""

from __future__ import annotations

import sys

import numpy as np
import xarray as xr

FILES = ("demo/run.nc", "free.nc", "clamped.nc")


def differences(old: str, new: str) -> int:
    bad = 0
    for name in FILES:
        with xr.open_dataset(f"{old}/{name}") as a, xr.open_dataset(f"{new}/{name}") as b:
            for v in a.variables:
                if v not in b.variables:
                    print(f"{name}: {v} missing in {new}")
                    bad += 1
                    continue
                p, q = a[v].values, b[v].values
                nan = p.dtype.kind in "fc"
                if p.shape != q.shape or not np.array_equal(p, q, equal_nan=nan):
                    print(f"{name}: {v} differs")
                    bad += 1
            print(f"{name}: {len(a.variables)} variables, only in {new}: "
                  f"{sorted(set(b.variables) - set(a.variables))}")
    return bad


if __name__ == "__main__":
    n = differences(*sys.argv[1:3])
    print("BIT-IDENTICAL" if n == 0 else f"{n} differences")
    sys.exit(1 if n else 0)
