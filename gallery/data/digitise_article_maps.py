"""Digitise Figs. 6, 7 and 10 of Li et al., Phys. Rev. Fluids 8, 113102 (2023).

Writes, next to this file, ``published_fig6a.csv`` (head amplitude A/L),
``published_fig6b.csv`` (beat frequency, Hz at tau0 = 40 ms),
``published_fig6c.csv`` (mean head speed v_h, unit not stated),
``published_fig7.csv`` (swimming efficiency, a fraction), the full maps
``published_fig6_7_maps.npz`` (on Sp = 1 ... 12.5 step 0.1, mu_a = 0 ... 16000
step 100; eta_swim as log10), ``published_fig10.csv`` (the dipole D^S of
Fig. 10a) and ``published_fig4a.csv`` (the two head trajectories of Fig. 4a).
Optionally, with a second argument, PNGs of each map next to its reading.

The PDF is not in the repository. It is ``papers/14.pdf`` of the public
repository github.com/bratochakra/bratochakra.github.io (with the agent's
``fetch`` tool: ``fetch github:bratochakra/bratochakra.github.io``, then
``git --git-dir=<mirror> show HEAD:papers/14.pdf > 14.pdf``).
Usage (poppler-utils' ``pdfimages`` and ``pdftoppm`` on the PATH)::

    python gallery/data/digitise_article_maps.py /path/to/14.pdf

Maps (Figs. 6a-c page 13, Fig. 7 page 14). Each panel is one embedded raster
(``pdfimages -png``), axes and colour bar included: Fig. 6's three are JPEG
(540 x 506, 542 x 514, 523 x 510 px), Fig. 7's is lossless (1001 x 882 px).
- Axes: the tick marks (grey, unsaturated pixels) along the bottom frame
  (Sp; majors 2, 4, ..., 12, minors every 0.5) and the right frame (mu_a;
  majors 5000, 10000, 15000, minors every 1000) are located as runs of
  pixels, and pixel -> data is the least-squares line through all of them
  (RMS residual below 0.3 px; Fig. 6: 35.9 px per unit Sp, 25.8 px per 1000
  mu_a; Fig. 7: 65.9 px per unit Sp, 47.2 px per 1000). The frames come out
  at Sp = 1 and 12.5, mu_a = 0 and 16000.
- Colour bar: its tick marks (the labels 0.05 ... 0.25 of 6a, 4 ... 20 Hz of
  6b, 0.05 ... 0.35 of 6c, 1e-5 ... 1e-1 of 7, the last LOGARITHMIC) are
  located the same way (the tick pixels differ from the bar's colour in
  their row), and row -> value is the line through them (through log10 of
  the labels for Fig. 7). The bar's ends extrapolate to 0 ... 0.254 (6a),
  3.66 ... 20 Hz (6b), 0 ... 0.383 (6c), 3.0e-6 ... 0.175 (7).
- Colour -> value: the bar's colour in each row (the median over a set of
  columns, a "sampling line") is converted to CIELAB (sRGB, D65) and every
  map pixel takes the value of the nearest point of that colour path (the
  nearest row, refined by projection onto the neighbouring segments).
  Pixels farther than ``DE_MAX`` from the path (the dashed lines, tick marks,
  frame) are invalid. Two sampling lines (left and middle thirds of the bar,
  away from its tick marks) give two independent readings.
- Sampling: a value at (Sp, mu_a) is the median of the valid pixels within
  ``RADIUS`` px (a 5 x 5 box at RADIUS = 2; the first columns only at
  Sp = 1, which is the frame), in log10 for Fig. 7.
- Accuracy, in the CSVs per point: ``err_bar`` the colour-bar quantisation,
  half the spread of bar values whose colour lies within the path's own
  colour noise (JPEG) of the best match; ``err_pos`` the change of the value
  over one pixel in Sp and in mu_a (half the central differences, in
  quadrature); ``d_lines`` the difference of the two sampling lines;
  ``err`` = the three in quadrature (plus the spread of the pixels in the box
  for the JPEG maps, ``err_box``: their median absolute deviation). For
  Fig. 7 the errors are in log10 units (decades: 0.01 = 2.3 %).

Fig. 10 (page 16) is vector art: the page is rendered at 600 dpi
(``pdftoppm -r 600``), the axes of panel (a) are calibrated through its
tick marks, and each of D^S_11 (blue), D^S_12 (orange), D^S_22 (yellow) is
the mean row of its coloured pixels per pixel column, over t/T0 = 0 ... 2.
One pixel is 0.0048 in t/T0 and 0.096 in D; the curves' line width (about
5 px) and their overlaps make the reading good to about +-0.3 in D.
T0 = 0.24 s is printed in the caption (x is t/T0, so the figure itself does
not give T0).

Fig. 4(a) (page 11, two embedded rasters): the amplitude A is the range of
the blue line's y less its width, the advance per beat the x period of the
crescents; axes through the printed ticks (see ``FIG4A``).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

DE_MAX = 8.0  # CIELAB distance beyond which a map pixel is not a bar colour
RADIUS = 2  # half-width (px) of the box a sampled value is the median of
HERE = Path(__file__).parent

# Panel layout in the embedded rasters, measured once by eye (frames at Sp = 1,
# 12.5 and mu_a = 0, 16000; colour-bar frame columns): everything inside is
# located from the pixels. name: (image index on its page, page, frame x0, x1,
# y0, y1, bar frame x0, x1, bar tick values, log bar)
PANELS = {
    "6a": (1, 13, 59, 473, 32, 446, 482, 500, [0.05, 0.10, 0.15, 0.20, 0.25], False),
    "6b": (2, 13, 58, 470, 31, 442, 479, 496, [4, 6, 8, 10, 12, 14, 16, 18, 20], False),
    "6c": (0, 13, 59, 471, 25, 438, 481, 498, [0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35], False),
    "7": (0, 14, 108, 863, 2, 757, 882, 918, [1e-5, 1e-4, 1e-3, 1e-2, 1e-1], True),
}
QUANTITY = {
    "6a": ("A", "head amplitude A/L (range of the head's transverse position over a beat)"),
    "6b": ("f_Hz", "beat frequency f in Hz at tau0 = 40 ms (f tau0 = 0.04 f_Hz)"),
    "6c": ("v_h", "mean head speed v_h (the article states no unit)"),
    "7": ("eta_swim", "swimming efficiency eta_swim = W_ideal / W_d, a fraction"),
}
SAMPLE_SP = (1.0, 2.0, 4.0, 5.0, 6.0, 8.0)
SAMPLE_MU = np.arange(1000.0, 16000.0 + 1, 250.0)
GRID_SP = np.round(np.arange(1.0, 12.5 + 1e-9, 0.1), 2)
GRID_MU = np.arange(0.0, 16000.0 + 1, 100.0)


# ---------------------------------------------------------------- colour
def to_lab(rgb: np.ndarray) -> np.ndarray:
    """CIELAB (D65) of 8-bit sRGB colours, shape (..., 3)."""
    c = np.asarray(rgb, float) / 255.0
    c = np.where(c > 0.04045, ((c + 0.055) / 1.055) ** 2.4, c / 12.92)
    m = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
    xyz = c @ m.T / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]),
                     200 * (f[..., 1] - f[..., 2])], axis=-1)


def _grey(im: np.ndarray) -> np.ndarray:
    """Dark unsaturated pixels: frames, ticks, labels."""
    return (im.mean(2) < 170) & (np.ptp(im, axis=2) < 40)


# ---------------------------------------------------------------- axes
def _runs(idx: np.ndarray) -> list[tuple[float, int]]:
    """(centre, length) of the runs of consecutive integers in idx."""
    if idx.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(idx) > 1)
    starts, ends = np.r_[idx[0], idx[cuts + 1]], np.r_[idx[cuts], idx[-1]]
    return [((a + b) / 2, int(b - a + 1)) for a, b in zip(starts, ends, strict=True)]


def _tick_lengths(grey: np.ndarray, line: int, span: range, step: int, along_rows: bool):
    """Length of the grey run leaving the frame ``line`` inwards (step -1 or +1)
    at each position of ``span``."""
    out = np.zeros(len(span), int)
    for k, p in enumerate(span):
        n, q = 0, line + step
        while n < 30 and (grey[q, p] if along_rows else grey[p, q]):
            n, q = n + 1, q + step
        out[k] = n
    return out


def _fit_ticks(pos, is_major, anchor: float, value0: float, major: float, minor: float):
    """value = a * pixel + b through all tick marks. The major ticks (every
    ``major``) are numbered from the pixel ``anchor`` of value ``value0`` by
    their spacing, the minors get the nearest multiple of ``minor``; returns
    a, b and the RMS residual in pixels."""
    pos, is_major = np.asarray(pos), np.asarray(is_major)
    pm = pos[is_major]
    spacing = np.median(np.abs(np.diff(pm)))
    sign = np.sign(pm.mean() - anchor) if pm.mean() != anchor else 1.0
    k = np.round(np.abs(pm - anchor) / spacing)
    a, b = np.polyfit(pm, value0 + major * k, 1) if len(pm) > 1 else (sign * major / spacing, 0.0)
    vals = np.round((a * pos + b) / minor) * minor
    a, b = np.polyfit(pos, vals, 1)
    return a, b, float(np.sqrt(np.mean(((a * pos + b) - vals) ** 2)) / abs(a))


def _frame_ticks(grey, line, span, along_rows):
    n = _tick_lengths(grey, line, span, -1, along_rows)
    runs = [(span[0] + c, int(n[round(c)])) for c, _ in _runs(np.flatnonzero(n >= 2))]
    big = max(length for _, length in runs)
    return [c for c, _ in runs], [length >= 0.75 * big for _, length in runs]


def axes(im: np.ndarray, x0: int, x1: int, y0: int, y1: int):
    """Pixel -> (Sp, mu_a) from the tick marks of the bottom and right frames:
    the first major tick from the left is Sp = 2 (its label), the bottom frame
    is mu_a = 0 (its label "0" sits on it)."""
    grey = _grey(im)
    pos, major = _frame_ticks(grey, y1, range(x0 + 2, x1 - 1), along_rows=True)
    sp = _fit_ticks(pos, major, pos[major.index(True)], 2.0, 2.0, 0.5)
    pos, major = _frame_ticks(grey, x1, range(y0 + 6, y1 - 1), along_rows=False)
    mu = _fit_ticks(pos, major, float(y1), 0.0, 5e3, 1e3)
    return sp, mu


# ---------------------------------------------------------------- colour bar
def colour_bar(im, bx0, bx1, y0, y1, labels, log):
    """Bar rows, their value, and the CIELAB colour path of two sampling lines.

    Returns (values per interior row, [lab_A, lab_B], noise, rms tick residual
    in rows)."""
    rows = np.arange(y0 + 2, y1 - 1)
    lab = to_lab(im[rows, bx0 + 2: bx1 - 1])  # interior columns
    width = lab.shape[1]
    line_a = np.median(lab[:, 1: width // 3], axis=1)
    line_b = np.median(lab[:, width // 3: 2 * width // 3], axis=1)
    # ticks: the rightmost interior columns differ from the row's colour
    d = np.linalg.norm(lab[:, -2:].mean(1) - line_a, axis=1)
    centres = [rows[0] + c for c, _ in _runs(np.flatnonzero(d > 12.0))]
    target = np.log10(labels) if log else np.asarray(labels, float)
    # the lowest tick found is the lowest label (it lies inside the bar); the
    # others are numbered up from it by the ticks' spacing
    centres = np.asarray(centres)
    spacing = np.median(np.diff(centres))
    k = np.round((centres[-1] - centres) / spacing).astype(int)
    ok = k < len(target)
    pos, val = centres[ok], target[k[ok]]
    a, b = np.polyfit(pos, val, 1)
    rms = float(np.sqrt(np.mean((a * pos + b - val) ** 2)) / abs(a))
    noise = float(np.median(np.linalg.norm(lab[:, 1: 2 * width // 3] - line_a[:, None], axis=2)))
    return a * rows + b, [line_a, line_b], noise, rms, int(ok.sum())


def decode(lab_map: np.ndarray, path: np.ndarray, values: np.ndarray):
    """Nearest point of the colour path for every pixel: (value, distance)."""
    flat = lab_map.reshape(-1, 3)
    val = np.empty(len(flat))
    dist = np.empty(len(flat))
    seg = np.diff(path, axis=0)
    seg2 = np.maximum((seg ** 2).sum(1), 1e-12)
    for s in range(0, len(flat), 4096):
        p = flat[s: s + 4096]
        d2 = ((p[:, None, :] - path[None, :, :]) ** 2).sum(2)
        j = np.clip(d2.argmin(1), 1, len(path) - 2)
        best_v = np.empty(len(p))
        best_d = np.full(len(p), np.inf)
        for i0 in (j - 1, j):  # the two segments around the nearest row
            t = np.clip(((p - path[i0]) * seg[i0]).sum(1) / seg2[i0], 0, 1)
            q = path[i0] + t[:, None] * seg[i0]
            dd = np.linalg.norm(p - q, axis=1)
            better = dd < best_d
            best_d[better] = dd[better]
            best_v[better] = (values[i0] + t * (values[i0 + 1] - values[i0]))[better]
        val[s: s + 4096], dist[s: s + 4096] = best_v, best_d
    return val.reshape(lab_map.shape[:2]), dist.reshape(lab_map.shape[:2])


def quantisation(lab_px: np.ndarray, path: np.ndarray, values: np.ndarray, noise: float) -> float:
    """Half the spread of the bar values whose colour is within ``noise`` of
    the best match to the colour ``lab_px``."""
    d = np.linalg.norm(path - lab_px, axis=1)
    near = values[d <= d.min() + noise]
    return float(np.ptp(near) / 2)


# ---------------------------------------------------------------- one map
def read_map(png: Path, name: str) -> dict:
    _, _, x0, x1, y0, y1, bx0, bx1, labels, log = PANELS[name]
    im = np.asarray(Image.open(png).convert("RGB")).astype(int)
    (sa, sb, srms), (ma, mb, mrms) = axes(im, x0, x1, y0, y1)
    values, lines, noise, brms, nticks = colour_bar(im, bx0, bx1, y0, y1, labels, log)
    cols, rows = np.arange(x0 + 1, x1), np.arange(y0 + 1, y1)
    lab_map = to_lab(im[y0 + 1: y1, x0 + 1: x1])
    readings = [decode(lab_map, line, values) for line in lines]
    valid = readings[0][1] <= DE_MAX
    return dict(name=name, im=im, cols=cols, rows=rows, sp=(sa, sb), mu=(ma, mb),
                values=values, lines=lines, noise=noise, lab=lab_map, readings=readings,
                valid=valid, log=log, rms=(srms, mrms, brms), nticks=nticks)


def _box(m: dict, sp: float, mu: float, radius: int):
    c = (sp - m["sp"][1]) / m["sp"][0] - m["cols"][0]
    r = (mu - m["mu"][1]) / m["mu"][0] - m["rows"][0]
    ci, ri = round(c), round(r)
    h, w = m["valid"].shape
    c_lo = max(ci - radius, 1)  # column 0 is the frame's antialiasing
    return slice(max(ri - radius, 0), min(ri + radius + 1, h)), \
        slice(c_lo, min(ci + radius + 1, w))


def sample(m: dict, sp: float, mu: float) -> dict:
    """Value at (Sp, mu_a) and its error budget (see the module docstring)."""
    for radius in (RADIUS, RADIUS + 2, RADIUS + 4):
        rs, cs = _box(m, sp, mu, radius)
        ok = m["valid"][rs, cs]
        if ok.sum() >= 3:
            break
    va = m["readings"][0][0][rs, cs][ok]
    vb = m["readings"][1][0][rs, cs][ok]
    value, value_b = float(np.median(va)), float(np.median(vb))
    lab_px = np.median(m["lab"][rs, cs][ok], axis=0)
    err_bar = quantisation(lab_px, m["lines"][0], m["values"], m["noise"])
    err_box = float(np.median(np.abs(va - value)))
    # one pixel in Sp and in mu_a: half the central differences of the box medians
    steps = []
    for dr, dc in ((0, 1), (1, 0)):
        pair = []
        for sgn in (-1, 1):
            rr = slice(max(rs.start + sgn * dr, 0), rs.stop + sgn * dr)
            cc = slice(max(cs.start + sgn * dc, 0), cs.stop + sgn * dc)
            okk = m["valid"][rr, cc]
            pair.append(np.median(m["readings"][0][0][rr, cc][okk]) if okk.any() else value)
        steps.append((pair[1] - pair[0]) / 2)
    err_pos = float(np.hypot(*steps))
    d_lines = value_b - value
    err = float(np.sqrt(err_bar ** 2 + err_pos ** 2 + d_lines ** 2 + err_box ** 2))
    de = float(np.median(m["readings"][0][1][rs, cs][ok]))
    return dict(value=value, err=err, err_bar=err_bar, err_pos=err_pos, d_lines=d_lines,
                err_box=err_box, dE=de, n=int(ok.sum()), radius=radius)


def grid(m: dict) -> np.ndarray:
    """The map on (GRID_MU, GRID_SP): median of the valid pixels within half a
    grid step (NaN where none); log10 for a logarithmic bar."""
    val, _ = m["readings"][0]
    sp = m["sp"][0] * m["cols"] + m["sp"][1]
    mu = m["mu"][0] * m["rows"] + m["mu"][1]
    out = np.full((len(GRID_MU), len(GRID_SP)), np.nan)
    for i, g_mu in enumerate(GRID_MU):
        rsel = np.abs(mu - g_mu) <= 50.0
        for j, g_sp in enumerate(GRID_SP):
            csel = np.abs(sp - g_sp) <= 0.05
            block = val[np.ix_(rsel, csel)][m["valid"][np.ix_(rsel, csel)]]
            if block.size:
                out[i, j] = np.median(block)
    return out


# ---------------------------------------------------------------- Fig. 10
# panel (a) on the 600 dpi page: frame x 597 .. 1331 (t/T0 = 0 .. 2),
# y 717 .. 1372 (D = 20 .. -20), located below from the grey pixels
FIG10_BOX = (560, 1370, 680, 1410)
FIG10_COLOURS = {"D11": (0, 114, 189), "D12": (217, 83, 25), "D22": (237, 177, 32)}
FIG10_BIN = 4  # pixel columns per output point


def _frame_lines(mask: np.ndarray, axis: int, frac: float = 0.4) -> list[float]:
    counts = mask.sum(axis)
    return [c for c, _ in _runs(np.flatnonzero(counts > frac * mask.shape[axis]))]


def read_fig10(png: Path):
    """(name, t/T0, D) of the three curves of Fig. 10(a), and the calibration."""
    xa, xb, ya, yb = FIG10_BOX
    im = np.asarray(Image.open(png).convert("RGB")).astype(int)[ya:yb, xa:xb]
    grey = (im.mean(2) < 100) & (np.ptp(im, axis=2) < 40)
    fx = _frame_lines(grey, 0)
    fy = _frame_lines(grey, 1)
    x0, x1, y0, y1 = fx[0], fx[-1], fy[0], fy[-1]
    # inward ticks of the bottom frame (t/T0 = 0.5, 1, 1.5) and the left frame
    # (D = 10, 0, -10; those hidden under a curve are not found), each given
    # the value of the nearest quarter of the frame, with the frame lines
    n = _tick_lengths(grey, round(y1), range(int(x0) + 4, int(x1) - 3), -1, along_rows=True)
    bt = [int(x0) + 4 + c for c, _ in _runs(np.flatnonzero(n >= 5))]
    n = _tick_lengths(grey, round(x0), range(int(y0) + 4, int(y1) - 3), +1, along_rows=False)
    lt = [int(y0) + 4 + c for c, _ in _runs(np.flatnonzero(n >= 5))]
    tx = np.array([x0, *bt, x1])
    ty = np.array([y0, *lt, y1])
    t_map = np.polyfit(tx, 0.5 * np.round((tx - x0) / ((x1 - x0) / 4)), 1)
    d_map = np.polyfit(ty, 20.0 - 10.0 * np.round((ty - y0) / ((y1 - y0) / 4)), 1)
    inside = np.zeros(grey.shape, bool)
    inside[int(y0) + 3: int(y1) - 2, int(x0) + 3: int(x1) - 2] = True
    out = []
    for name, rgb in FIG10_COLOURS.items():
        mask = (np.abs(im - np.array(rgb)).max(2) < 40) & inside
        for c0 in range(int(x0) + 3, int(x1) - 2, FIG10_BIN):
            rows, cols = [], []
            for c in range(c0, min(c0 + FIG10_BIN, int(x1) - 2)):
                r = np.flatnonzero(mask[:, c])
                if r.size and np.ptp(r) <= 40:  # one branch of the curve in this column
                    rows.append(r.mean())
                    cols.append(c)
            if rows:
                out.append((name, float(np.polyval(t_map, np.mean(cols))),
                            float(np.polyval(d_map, np.mean(rows)))))
    return out, (t_map, d_map, len(bt), len(lt))


# ---------------------------------------------------------------- Fig. 4(a)
# the two head trajectories (page 11 rasters 5 and 7 in pdfimages' order: (ii)
# mu_a = 11928, (i) mu_a = 1749, both Sp = 4). y: (i) ticks -2, 0, 2 (x 1e-2,
# printed in the raster); (ii) only the 0 tick is labelled in the raster, the
# page prints 5 and -5 (x 1e-2) at the frame lines. x: (i) -3, -2.5, -2 printed in
# the raster, with "(x 1e-2)" on the page; (ii) -0.65, -0.6, -0.55.
FIG4A = {  # name: (raster index on page 11, mu_a, y rows and values, x columns and values)
    "ii": (5, 11928, ([9.5, 98.5, 188.0], [0.05, 0.0, -0.05]),
           ([150.5, 242.5, 334.5], [-0.65, -0.60, -0.55])),
    "i": (7, 1749, ([19.0, 90.5, 161.5], [0.02, 0.0, -0.02]),
          ([59.5, 243.5, 428.0], [-0.03, -0.025, -0.02])),
}


def read_fig4a(png: Path, name: str) -> tuple[float, float]:
    """(A, advance per beat) of a trajectory: the range of y of the line's
    centre (its pixel extent less the line width) and the x period of the
    crescents (autocorrelation of the upper third's column counts)."""
    _, _, (yr, yv), (xc, xv) = FIG4A[name]
    im = np.asarray(Image.open(png).convert("RGB")).astype(int)
    blue = (im[..., 2] > 150) & (im[..., 0] < 80) & (im[..., 1] > 80) & (im[..., 1] < 160)
    rows = np.flatnonzero(blue.any(1))
    cols = np.flatnonzero(blue.any(0))
    width = np.median([_runs(np.flatnonzero(blue[:, c]))[0][1] for c in cols])  # line width
    dy = abs(np.polyfit(yr, yv, 1)[0])
    amplitude = (np.ptp(rows) + 1 - width) * dy
    prof = blue[: im.shape[0] // 3].sum(0).astype(float)
    prof -= prof.mean()
    ac = np.correlate(prof, prof, "full")[len(prof) - 1:]
    lag = int(np.argmax(ac[20:200]) + 20)
    a0, a1, a2 = ac[lag - 1: lag + 2]
    period = lag + 0.5 * (a0 - a2) / (a0 - 2 * a1 + a2)
    return float(amplitude), float(period * abs(np.polyfit(xc, xv, 1)[0]))


# ---------------------------------------------------------------- output
LOG_NOTE = """
# The value column is the fraction itself, its errors in decades. The raster is lossless and
# the bar uniform across its width, so the two sampling lines agree exactly (d_lines = 0)."""


def _header(name: str, m: dict) -> str:
    qty, what = QUANTITY[name]
    sa, ma = m["sp"][0], m["mu"][0]
    unit = "log10 units (decades)" if m["log"] else "units of the value"
    note = LOG_NOTE if m["log"] else ""
    lo, hi = (10 ** m["values"][-1], 10 ** m["values"][0]) if m["log"] else \
        (m["values"][-1], m["values"][0])
    return f"""\
# Fig. {name} of Li, Chakrabarti, Castilla, Mahajan & Saintillan, Phys. Rev. Fluids 8, 113102
# (2023): {what}, over (Sp, mu_a).
# Digitised by gallery/data/digitise_article_maps.py from the panel's embedded raster
# (pdfimages -png; {"lossless" if m["log"] else "JPEG"}): each pixel takes the value of the nearest
# colour (CIELAB) on the colour bar's sampled colour path; the bar's rows are calibrated through
# its {m["nticks"]} labelled ticks ({"log10-linear" if m["log"] else "linear"}, RMS residual
# {m["rms"][2]:.2f} px), bar range {lo:.3g} .. {hi:.3g}. Axes through the tick marks:
# {1 / sa:.2f} px per unit Sp, {1000 / abs(ma):.2f} px per 1000 mu_a (RMS residuals
# {m["rms"][0]:.2f}, {m["rms"][1]:.2f} px). A value is the median of the valid pixels (colour
# distance < {DE_MAX:g}) in a box of +-radius px; at Sp = 1 (the frame) only the columns inside it.
# Accuracy (columns, {unit}): err_bar = colour-bar quantisation (half the spread of
# bar values within the bar's colour noise, {m["noise"]:.2f} dE, of the match); err_pos = change of
# the value over one pixel in Sp and mu_a; d_lines = second reading (another column set of the
# bar) minus this one; err_box = median absolute deviation of the box's pixels; err = all four
# in quadrature. dE = median colour distance of the box's pixels to the bar; n = valid pixels.
# Points on a dashed line (few valid pixels, a larger radius) or across the mode-1/mode-2 jump
# (large err_pos) are the least reliable. Below the onset of oscillations the map is white, the
# bar's minimum ({lo:.3g}): there a value means "no beat", not a measurement.{note}
Sp,mu_a,{qty},err,err_bar,err_pos,d_lines,err_box,dE,n,radius
"""


def write_map_csv(name: str, m: dict, path: Path) -> None:
    with path.open("w") as f:
        f.write(_header(name, m))
        for sp in SAMPLE_SP:
            for mu in SAMPLE_MU:
                s = sample(m, sp, mu)
                v = 10 ** s["value"] if m["log"] else s["value"]
                f.write(f"{sp:g},{mu:g},{v:.4g},{s['err']:.2g},{s['err_bar']:.2g},"
                        f"{s['err_pos']:.2g},{s['d_lines']:.2g},{s['err_box']:.2g},"
                        f"{s['dE']:.2f},{s['n']},{s['radius']}\n")


FIG10_HEADER = """\
# Fig. 10(a) of Li, Chakrabarti, Castilla, Mahajan & Saintillan, Phys. Rev. Fluids 8, 113102
# (2023): the symmetric traceless force dipole D^S_ij over two periods, Sp = 5, mu_a = 8000
# (the caption: T0 = 0.24 s). Digitised by gallery/data/digitise_article_maps.py from page 16
# rendered at 600 dpi (pdftoppm -r 600): axes through the frame and tick marks ({nt} + {nd}
# inner ticks found; {px_t:.1f} px per unit t/T0, {px_d:.2f} px per unit D), a curve is the mean row
# of its colour's pixels (MATLAB's default blue, orange, yellow; markers included) in bins of
# {bin} columns, columns where it spans > 40 rows (crossings, steep parts) skipped. Accuracy about
# +-0.3 in D (the line and markers are ~5 px wide; overlaps of two curves shift the mean), 0.005
# in t/T0. D is in the article's units (dimensionless, not stated further).
component,t_over_T0,D
"""


FIG4A_HEADER = """\
# Fig. 4(a) of Li, Chakrabarti, Castilla, Mahajan & Saintillan, Phys. Rev. Fluids 8, 113102
# (2023): the head trajectories (i) Sp = 4, mu_a = 1749 and (ii) Sp = 4, mu_a = 11928, read by
# gallery/data/digitise_article_maps.py from their embedded rasters (page 11). A = range of the
# line centre's y (the article's definition of the amplitude, its Sec. III B), advance = x per
# beat (the crescents' period in x), both in L. Axes through the tick marks printed in the raster
# (x of (i): the page prints "(x 1e-2)" beside it; y of (ii): the raster labels only 0, the page
# prints 5 and -5 (x 1e-2) at the frame lines, which this reading takes). Accuracy: one pixel is
# 2.8e-4 L in y for (i), 5.6e-4 for (ii), about +-1 px from the line width; the advance +-1 %.
case,Sp,mu_a,A,advance
"""


def main(pdf: str, plots: str | None = None) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for page in (13, 14):
            subprocess.run(["pdfimages", "-f", str(page), "-l", str(page), "-png", pdf,
                            str(tmp / f"p{page}")], check=True)
        subprocess.run(["pdftoppm", "-f", "16", "-l", "16", "-r", "600", "-png", pdf,
                        str(tmp / "fig10")], check=True)
        maps = {}
        for name, spec in PANELS.items():
            png = tmp / f"p{spec[1]}-{spec[0]:03d}.png"
            maps[name] = m = read_map(png, name)
            write_map_csv(name, m, HERE / f"published_fig{name}.csv")
            print(f"Fig. {name}: bar {m['nticks']} ticks, axes RMS {m['rms'][0]:.2f} "
                  f"{m['rms'][1]:.2f} px, valid {m['valid'].mean():.3f}")
        arrays = {"Sp": GRID_SP, "mu_a": GRID_MU}
        for name, m in maps.items():
            arrays[QUANTITY[name][0] if not m["log"] else "log10_eta_swim"] = \
                grid(m).astype(np.float32)
        np.savez_compressed(HERE / "published_fig6_7_maps.npz", **arrays)
        rows, (t_map, d_map, nt, nd) = read_fig10(next(tmp.glob("fig10*.png")))
        with (HERE / "published_fig10.csv").open("w") as f:
            f.write(FIG10_HEADER.format(nt=nt, nd=nd, px_t=1 / t_map[0], px_d=abs(1 / d_map[0]),
                                        bin=FIG10_BIN))
            for name, t, d in rows:
                f.write(f"{name},{t:.4f},{d:.3f}\n")
        subprocess.run(["pdfimages", "-f", "11", "-l", "11", "-png", pdf, str(tmp / "p11")],
                       check=True)
        with (HERE / "published_fig4a.csv").open("w") as f:
            f.write(FIG4A_HEADER)
            for name, (index, mu_a, _, _) in FIG4A.items():
                amplitude, advance = read_fig4a(tmp / f"p11-{index:03d}.png", name)
                f.write(f"{name},4,{mu_a},{amplitude:.4f},{advance:.5f}\n")
        if plots:
            compare_plots(maps, Path(plots))


def compare_plots(maps: dict, out: Path) -> None:
    """The original panel next to the map rebuilt from the digitised values."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    for name, m in maps.items():
        x0, x1, y0, y1 = PANELS[name][2:6]
        val = np.where(m["valid"], m["readings"][0][0], np.nan)
        fig, ax = plt.subplots(1, 2, figsize=(6.4, 2.9), dpi=80)
        ax[0].imshow(m["im"][y0: y1 + 1, x0: x1 + 1],
                     extent=(1, 12.5, 0, 16), aspect="auto")
        ax[0].set_title(f"Fig. {name}, original", fontsize=9)
        img = ax[1].imshow(val, extent=(1, 12.5, 0, 16), aspect="auto", cmap="viridis")
        ax[1].set_title("digitised" + (" (log10)" if m["log"] else ""), fontsize=9)
        fig.colorbar(img, ax=ax[1])
        for a in ax:
            a.set_xlabel("Sp")
        ax[0].set_ylabel("mu_a / 1000")
        fig.tight_layout()
        fig.savefig(out / f"digitised_fig{name}.png")
        plt.close(fig)


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit("usage: python gallery/data/digitise_article_maps.py /path/to/14.pdf [plot_dir]")
    main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else None)
