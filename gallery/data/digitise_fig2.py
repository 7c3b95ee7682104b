"""Digitise Fig. 2 of Li et al., Phys. Rev. Fluids 8, 113102 (2023), page 10.

Writes published_fig2.csv next to this file. Method (documented in the CSV
header): the page is rendered at 600 dpi,

    pdftoppm -f 10 -l 10 -r 600 -png 14.pdf fig2x      # -> fig2x-10.png

the axis frames and tick marks are located as runs of dark pixels
(R, G, B < 80), the curves as pixels of their colour, and pixels map to data
linearly through the tick marks (least squares through all major ticks).
Each curve is the mean row of its pixels in every pixel column, averaged in
bins of ``BIN`` columns; the labels printed in a curve's colour are masked out.
Usage: python gallery/data/digitise_fig2.py /path/to/fig2x-10.png
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from PIL import Image

BIN = 6  # pixel columns per output point


def _runs(mask: np.ndarray, offset: int) -> list[tuple[float, int]]:
    """Centres and lengths of the runs of True in a 1-D mask."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(idx) > 1)
    starts = np.r_[idx[0], idx[cuts + 1]]
    ends = np.r_[idx[cuts], idx[-1]]
    return [((a + b) / 2 + offset, int(b - a + 1)) for a, b in zip(starts, ends, strict=True)]


def _axis(pixels: list[float], values: list[float]) -> tuple[float, float]:
    """(slope, intercept) of value = slope * pixel + intercept, least squares."""
    slope, intercept = np.polyfit(pixels, values, 1)
    return float(slope), float(intercept)


def _curve(mask, x_map, y_map, x_lo, x_hi, max_run=60):
    """Binned (x, y) of a curve mask; columns whose pixels span more than
    ``max_run`` rows (vertical jumps drawn as thin lines) are skipped."""
    xs, ys = [], []
    for c0 in range(x_lo, x_hi, BIN):
        rows, cols = [], []
        for c in range(c0, min(c0 + BIN, x_hi)):
            r = np.flatnonzero(mask[:, c])
            if r.size and r.max() - r.min() <= max_run:
                rows.append(r.mean())
                cols.append(c)
        if rows:
            xs.append(x_map[0] * np.mean(cols) + x_map[1])
            ys.append(y_map[0] * np.mean(rows) + y_map[1])
    return np.array(xs), np.array(ys)


def digitise(png: str) -> list[tuple[str, str, float, float]]:
    im = np.asarray(Image.open(png).convert("RGB")).astype(int)
    r, g, b = im[..., 0], im[..., 1], im[..., 2]
    out = []

    # ---- panel (b): frame x 2356.5..3647, y 742..2031.5 (600 dpi page) ----
    # major ticks: Sp = 3, 6, 9 at x = 2590.5, 2943, 3295 and the right frame
    # (Sp = 12) at 3647; mu_a = 15e3, 10e3, 5e3 at y = 823, 1225, 1628 and the
    # bottom frame (0) at 2031.5 -- measured below from the dark pixels
    dark = (r < 80) & (g < 80) & (b < 80)
    bt = [c for c, n in _runs(dark[2005:2026, 2360:3643].sum(0) > 10, 2360) if n < 10]
    lt = [c for c, n in _runs(dark[746:2028, 2361:2385].sum(1) > 10, 746) if n < 10]
    x_map = _axis([*bt, 3647.0], [3.0, 6.0, 9.0, 12.0])
    y_map = _axis([*lt, 2031.5], [15e3, 10e3, 5e3, 0.0])
    red = (r > 225) & (g < 20) & (b < 20)  # the curve; the label is (224, 32..70, 0)
    olive = (r > 90) & (r < 150) & (g > 150) & (g < 190) & (b < 80)  # label is (0, 112, 0)
    box = np.zeros_like(red)
    box[746:2028, 2362:3642] = True
    for name, mask in (("hopf", red & box), ("second", olive & box)):
        xs, ys = _curve(mask, x_map, y_map, 2362, 3642)
        out += [("b", name, x, y) for x, y in zip(xs, ys, strict=True)]

    # ---- panel (a): frame x 636.5..1928, y 742..2033 ----
    bt = [c for c, n in _runs(dark[2008:2028, 640:1924].sum(0) > 10, 640) if n < 10]
    x_map = _axis([636.5, *bt, 1928.0], [0.0, 5e3, 10e3, 15e3])
    # sigma ticks 4, 2 (and 0, hidden by the dashed zero line) and the frame at -2
    lt = [c for c, n in _runs(dark[746:1500, 640:665].sum(1) > 10, 746) if n < 10]
    y_map = _axis([*lt, 2033.0], [4.0, 2.0, -2.0])
    blue = (r < 120) & (g > 160) & (g < 210) & (b > 210)
    gold = (r > 200) & (g > 150) & (g < 200) & (b < 60)
    box = np.zeros_like(blue)
    box[746:2029, 640:1924] = True
    # labels "Im[sigma]" and "Re[sigma]" are drawn in the curves' colours
    for y_a, y_b in ((1000, 1110), (1285, 1385)):
        box[y_a:y_b, 1040:1260] = False
    for name, mask in (("re", blue & box), ("im", gold & box)):
        xs, ys = _curve(mask, x_map, y_map, 640, 1924)
        out += [("a", name, x, y) for x, y in zip(xs, ys, strict=True)]
    # the dashed vertical lines (Hopf, second bifurcation): mean column
    red_a = (r > 200) & (g < 70) & (b < 50)
    green_a = (r < 60) & (g > 150) & (b < 40)
    for name, mask in (("hopf_line", red_a), ("second_line", green_a)):
        part = mask[760:1700, 640:1924]
        cols = np.flatnonzero(part.sum(0) > 100) + 640
        out.append(("a", name, x_map[0] * cols.mean() + x_map[1], float("nan")))
    return out


HEADER = """\
# Fig. 2 of Li, Chakrabarti, Castilla, Mahajan & Saintillan, Phys. Rev. Fluids 8, 113102 (2023),
# digitised by gallery/data/digitise_fig2.py from the page rendered at 600 dpi
# (pdftoppm -f 10 -l 10 -r 600 -png). Pixel -> data: linear maps fitted through the major
# tick marks and frame lines (located as runs of dark pixels); a curve is the mean row of its
# coloured pixels per pixel column, averaged over {bin} columns; labels drawn in a curve's colour
# masked out; columns where a curve spans > 60 rows (vertical jumps) skipped.
# Resolution: panel (b) 117.4 px per unit Sp and 80.5 px per 1e3 mu_a; panel (a) 86.0 px per
# 1e3 mu_a and 208 px per unit sigma. Dashes have gaps: interpolate between points.
# columns:
#   panel  a = Fig. 2(a) (Sp = 8), b = Fig. 2(b)
#   curve  b: hopf (red, onset of oscillations), second (green, second bifurcation);
#          a: re, im (Re and Im of the dominant sigma, units 1/tau0),
#             hopf_line, second_line (x of the dashed vertical lines; y = nan)
#   x      b: Sp;   a: mu_a
#   y      b: mu_a; a: sigma
panel,curve,x,y
"""


def main(png: str) -> None:
    rows = digitise(png)
    path = Path(__file__).with_name("published_fig2.csv")
    with path.open("w") as f:
        f.write(HEADER.format(bin=BIN))
        for panel, curve, x, y in rows:
            f.write(f"{panel},{curve},{x:.6g},{y:.6g}\n")
    print(f"wrote {len(rows)} points to {path}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "/tmp/pub/fig2x-10.png")
