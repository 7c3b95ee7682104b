"""Force multipoles of a swimmer's tractions: dipole D and quadrupole K over time.

``flowviz.multipoles`` is the function ``multipoles`` of this module; the module is
``moments``, not ``multipoles``, so that importing it never shadows the function
(as ``sperm.sweeps`` and ``sperm.sweep``).

The published article's Eqs. 40-41 (docs/model.md §11.6): with
f_f the flagellum's force per length and f_h the head's traction, both exerted
ON the fluid (docs/model.md §1), and x_c the centre of volume of head plus
flagellum,

    D_ij  = int_0^1 (x_j - x_c,j) f_f,i ds + iint_head (y_j - x_c,j) f_h,i dS    (Eq. 40)
    K_ijk = int_0^1 (x_j - x_c,j)(x_k - x_c,k) f_f,i ds
            + iint_head (y_j - x_c,j)(y_k - x_c,k) f_h,i dS                         (Eq. 41)

force index first. The integrals are the flow sums' own rules
(docs/model.md §11.2): the run's weights ``s_weight`` at the grid points, and
the head's element rule ``head_rule`` (flowviz.stokes.quadrature.element_quadrature;
on the curved elements of the spheroid ``head_semi_axes`` for the swimmer's runs,
docs/model.md §3.3) on the piecewise-constant tractions, so that D and K are the
moments of exactly
the discrete sources whose far field flowviz.velocity sums. The head's element
moments are taken once in the body frame (area A_e, first moment M1_e = int_e p dS,
second moment M2_e = int_e p p^T dS) and rotated by R(head_angle) at each instant.

Parts (force index i, position indices j, k):

- stresslet D^S_ij = (D_ij + D_ji)/2 - delta_ij D_ll/3 (symmetric, traceless);
- rotlet D^A_ij = (D_ij - D_ji)/2 = -eps_ijk T_k / 2, T = int (x - x_c) x f the torque on the fluid
  (zero for the torque-free swimmer);
- K^S_ijk = (K_ijk + K_jik)/2 - delta_ij K_llk/3 (symmetrised in its first two
  indices and traceless in them, the stresslet dipole);
- K^A_ijk = (K_ijk - K_jik)/2 (the rotlet dipole);
  K = K^S + K^A + delta_ij K_llk/3.

Sign: with the force ON the fluid, a pusher (thrust from behind: the flagellum
pushes fluid backwards behind the centre, the head pushes it forwards ahead of
it) has D^S_11 > 0 in the body frame (e_x along the mean swimming direction),
and its far field 3 x (x.D^S.x)/r^5 flows outwards along the swimming axis.

Centre of volume: the head is the closed mesh (its polyhedral volume and
centroid), the flagellum a cylinder of radius epsilon L (the radius of the
slender-body coefficient c = ln(epsilon^2 e), docs/model.md §1) along the
centreline, volume pi epsilon^2 int ds and centroid int x ds / int ds (weights
``s_weight``). D does not depend on x_c for a force-free swimmer; K does
(K_ijk changes by D_ij d_k + D_ik d_j under a shift d of the centre).

Beat averages are over the whole beats of flowviz.grids.beat_window (the
package's one period detection, flowviz.runfile.periodic) with the weights of
flowviz.grids.window_weights (exact for the tensors linear in time between
saved instants), as the flow averages of flowviz.average. The body frame is the
co-moving frame of the same window (flowviz.grids.comoving_frame): e_x along
the mean swimming direction, tensors rotated by its fixed angle.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from flowviz.grids import beat_window, comoving_frame, window_weights
from flowviz.runfile import checks
from flowviz.runfile.contract import TIME_ATTRS, quantity, rotation_z
from flowviz.runfile.reader import FLOW_ATTRS, FLOW_VARIABLES, PERIOD_VARIABLES, open_run
from flowviz.sources import head_semi_axes
from flowviz.stokes.quadrature import element_quadrature

__all__ = [
    "MULTIPOLE_ATTRS",
    "dipole_velocity",
    "lab_moments",
    "multipole_summary",
    "multipoles",
    "parts",
    "pusher_fraction",
    "source_moments",
]

#: attributes a multipole needs besides those of a flow: the flagellum radius epsilon
MULTIPOLE_ATTRS = (*FLOW_ATTRS, "epsilon")
#: saved instants read from the file at a time
_CHUNK = 512
_AXES = ["x", "y", "z"]


def source_moments(points, forces, center) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Monopole, dipole and quadrupole of point forces about ``center`` (Eqs. 40-41).

    Parameters
    ----------
    points : (n, 3) positions y_n of the point forces
    forces : (n, 3) forces F_n on the fluid
    center : (3,) the centre x_c

    Returns
    -------
    F (3,) = sum_n F_n, D (3, 3) with D_ij = sum_n F_n,i (y_n - x_c)_j and
    K (3, 3, 3) with K_ijk = sum_n F_n,i (y_n - x_c)_j (y_n - x_c)_k.
    """
    y = np.asarray(points, dtype=float).reshape(-1, 3)
    f = np.asarray(forces, dtype=float).reshape(-1, 3)
    if y.shape != f.shape:
        raise ValueError(f"points {y.shape} and forces {f.shape} must both be (n, 3)")
    r = y - np.asarray(center, dtype=float).reshape(3)
    return f.sum(axis=0), f.T @ r, np.einsum("ni,nj,nk->ijk", f, r, r)


def parts(D: np.ndarray, K: np.ndarray) -> dict[str, np.ndarray]:
    """D^S, D^A, K^S and K^A (module docstring) of D (..., 3, 3) and K (..., 3, 3, 3)."""
    D = np.asarray(D, dtype=float)
    K = np.asarray(K, dtype=float)
    eye = np.eye(3)
    dt = np.swapaxes(D, -1, -2)
    kt = np.swapaxes(K, -2, -3)
    trace_d = np.trace(D, axis1=-2, axis2=-1)
    trace_k = np.einsum("...llk->...k", K)
    return {
        "D_S": 0.5 * (D + dt) - trace_d[..., None, None] * eye / 3.0,
        "D_A": 0.5 * (D - dt),
        "K_S": 0.5 * (K + kt) - eye[:, :, None] * trace_k[..., None, None, :] / 3.0,
        "K_A": 0.5 * (K - kt),
    }


def dipole_velocity(D, points, prefactor: float = 1.0) -> np.ndarray:
    """Far field of the force dipole D at ``points`` relative to its centre.

    The 1/r^2 term of the multipole expansion of u = prefactor sum_n G(x - y_n) F_n
    (G the Stokeslet of flowviz.stokes.stokeslet, no 1/(8 pi)): u_i = -prefactor D_jk d_k G_ij(x),

        u = prefactor [ 3 x (x.D^S.x)/r^5 + 2 D^A.x / r^3 ],

    (the isotropic part of D makes no flow); prefactor = xi_perp / Sp^4 for a run
    (docs/model.md Eq. (1.1)).

    Parameters
    ----------
    D : (3, 3) dipole, force index first
    points : (M, 3) positions relative to the dipole's centre, r > 0
    prefactor : the run's xi_perp / Sp^4

    Returns
    -------
    (M, 3) velocities.
    """
    D = np.asarray(D, dtype=float)
    checks.shape("D", D, (3, 3))
    x = np.asarray(points, dtype=float).reshape(-1, 3)
    r = np.linalg.norm(x, axis=1)
    if np.any(r == 0):
        raise ValueError("dipole_velocity needs points away from the dipole's centre (r > 0)")
    p = parts(D, np.zeros((3, 3, 3)))
    xdx = np.einsum("mi,ij,mj->m", x, p["D_S"], x)
    return prefactor * (3.0 * x * (xdx / r**5)[:, None] + 2.0 * (x @ p["D_A"].T) / r[:, None] ** 3)


def _head_geometry(vertices: np.ndarray, triangles: np.ndarray, rule: str, semi_axes=None):
    """Per-element area, first and second moments (body frame) of the head rule, and the
    head's volume and centroid: of the closed flat mesh (signed tetrahedra from the
    origin), or with ``semi_axes`` (curved elements, flowviz.sources.head_semi_axes) by
    the divergence theorem with the curved rule, V = int y.n dS / 3 and
    V c_a = int y_a^2 n_a dS / 2 (n the ellipsoid's normal)."""
    if triangles.shape[0] == 0:
        return np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3, 3)), 0.0, np.zeros(3)
    points, weights = element_quadrature(vertices, triangles, rule, semi_axes)
    nh = triangles.shape[0]
    p = points.reshape(nh, -1, 3)
    w = weights.reshape(nh, -1)
    area = w.sum(axis=1)
    m1 = np.einsum("eq,eqa->ea", w, p)
    m2 = np.einsum("eq,eqa,eqb->eab", w, p, p)
    if semi_axes is not None:
        grad = points / np.asarray(semi_axes, dtype=float) ** 2
        normal = grad / np.linalg.norm(grad, axis=1)[:, None]
        volume = float(weights @ np.einsum("qa,qa->q", points, normal)) / 3.0
        centroid = (weights @ (points**2 * normal)) / 2.0 / volume
        return area, m1, m2, volume, centroid
    a, b, c = (vertices[triangles[:, n]] for n in range(3))
    tet = np.einsum("ea,ea->e", a, np.cross(b, c)) / 6.0
    volume = float(tet.sum())
    centroid = (tet[:, None] * (a + b + c)).sum(axis=0) / 4.0 / volume
    return area, m1, m2, abs(volume), centroid


def _moments_chunk(frame: xr.Dataset, w_s, radius_volume, head):
    """x_c, F, D, K of the saved instants of ``frame`` (a slice of the run in time)."""
    area, m1, m2, v_head, centroid = head
    x = np.asarray(frame["x"].values, dtype=float)
    ff = np.asarray(frame["f_flagellum"].values, dtype=float) * w_s[None, :, None]
    fh = np.asarray(frame["f_head"].values, dtype=float).reshape(x.shape[0], -1, 3)
    c = np.asarray(frame["head_center"].values, dtype=float)
    rot = np.stack([rotation_z(float(a)) for a in np.atleast_1d(frame["head_angle"].values)])
    length = w_s.sum()
    v_flag = radius_volume * length
    xc = (v_head * (c + rot @ centroid) + v_flag * (w_s @ x) / length) / (v_head + v_flag)
    # flagellum: point forces f w at the grid points
    r = x - xc[:, None, :]
    force = ff.sum(axis=1)
    D = np.einsum("tni,tnj->tij", ff, r)
    K = np.einsum("tni,tnj,tnk->tijk", ff, r, r)
    if area.size:
        # head about its centre c, then shifted to x_c (d = c - x_c)
        fh_total = np.einsum("tei,e->ti", fh, area)
        dc = np.einsum("tei,ea,tja->tij", fh, m1, rot)
        kc = np.einsum("tei,eab,tja,tkb->tijk", fh, m2, rot, rot)
        d = c - xc
        force += fh_total
        D += dc + fh_total[:, :, None] * d[:, None, :]
        K += (kc + dc[:, :, :, None] * d[:, None, None, :] + dc[:, :, None, :] * d[:, None, :, None]
              + fh_total[:, :, None, None] * d[:, None, :, None] * d[:, None, None, :])
    return xc, force, D, K


def pusher_fraction(t: np.ndarray, value: np.ndarray, t0: float, t1: float) -> float:
    """Fraction of [t0, t1] where ``value`` (samples at the saved times t, linear between
    them) is positive: the fraction of the beat a cell spends as a pusher for
    value = D^S_11 in the body frame."""
    t = np.asarray(t, dtype=float)
    v = np.asarray(value, dtype=float)
    if not (t[0] <= t0 < t1 <= t[-1]):
        raise ValueError(f"window [{t0!r}, {t1!r}] must lie within the saved times "
                         f"[{t[0]!r}, {t[-1]!r}]")
    positive = 0.0
    for k in range(t.size - 1):
        lo, hi = max(t[k], t0), min(t[k + 1], t1)
        if hi <= lo:
            continue
        slope = (v[k + 1] - v[k]) / (t[k + 1] - t[k])
        a, b = v[k] + slope * (lo - t[k]), v[k] + slope * (hi - t[k])
        if a > 0 and b > 0:
            positive += hi - lo
        elif a > 0 or b > 0:
            # one sign change inside: the positive side's length
            positive += (hi - lo) * max(a, b) / abs(b - a)
    return positive / (t1 - t0)


def lab_moments(ds, index=None) -> dict[str, np.ndarray]:
    """Centre, net force, dipole and quadrupole of saved instants, lab frame (Eqs. 40-41).

    Parameters
    ----------
    ds : run file path or contract Dataset (tractions, geometry, attributes Sp,
        xi_perp, head_rule and epsilon)
    index : None (every saved instant) or a sequence of saved-instant indices

    Returns
    -------
    dict of time (nt,), x_c (nt, 3) the centre of volume, F (nt, 3) the net
    force on the fluid, D (nt, 3, 3) and K (nt, 3, 3, 3), force index first.

    Raises
    ------
    flowviz.runfile.contract.RunFileError
        if the run lacks the tractions, the geometry or the attribute epsilon (naming them).
    """
    ds = open_run(ds, attrs=MULTIPOLE_ATTRS)
    epsilon = float(ds.attrs["epsilon"])
    if not (math.isfinite(epsilon) and epsilon > 0):
        raise ValueError(f"run attribute epsilon = {epsilon!r} (flagellum radius / L) must be > 0")
    nt = ds.sizes["time"]
    idx = np.arange(nt) if index is None else np.asarray(index, dtype=np.int64).reshape(-1)
    if idx.size == 0 or idx.min() < 0 or idx.max() >= nt:
        raise ValueError(f"index must select saved instants in [0, {nt}), got {index!r}")
    w_s = np.asarray(ds["s_weight"].values, dtype=float)
    head = _head_geometry(np.asarray(ds["head_vertices"].values, dtype=float).reshape(-1, 3),
                          np.asarray(ds["head_triangles"].values).astype(np.int64).reshape(-1, 3),
                          str(ds.attrs["head_rule"]), head_semi_axes(ds.attrs))
    chunks = [_moments_chunk(ds.isel(time=idx[k : k + _CHUNK]), w_s, math.pi * epsilon**2, head)
              for k in range(0, idx.size, _CHUNK)]
    xc, force, D, K = (np.concatenate(a) for a in zip(*chunks, strict=True))
    for name, value in (("D", D), ("K", K)):
        if not np.all(np.isfinite(value)):
            raise ValueError(f"run tractions give a non-finite {name} (NaN or inf in the records)")
    t = np.asarray(ds["time"].values, dtype=float)[idx]
    return {"time": t, "x_c": xc, "F": force, "D": D, "K": K}


def multipoles(
    ds,
    *,
    period: float | None = None,
    n_periods: int | None = None,
    transient: float | None = None,
) -> xr.Dataset:
    """Force dipole and quadrupole of a run over time, their parts and beat means.

    D_ij = int (x_j - x_c,j) f_i (flagellum and head), K_ijk with a second factor
    (x_k - x_c,k), x_c the centre of volume (the published article's Eqs. 40-41;
    module docstring).

    Parameters
    ----------
    ds : str, path-like or xarray.Dataset
        A run file or a contract Dataset (tractions, geometry, attributes Sp,
        xi_perp, head_rule and epsilon).
    period : float or None, optional
        The beat period (units of tau0); None detects it (flowviz.grids.beat_window).
    n_periods : int or None, optional
        Whole beats of the window; None takes every whole beat after the transient.
    transient : float or None, optional
        Time left out at the start; None finds it.

    Returns
    -------
    xarray.Dataset
        Over time (T), lab frame: ``x_c`` (T, 3) the centre of volume, ``F`` (T, 3)
        the net force, ``D`` (T, 3, 3), ``K`` (T, 3, 3, 3) and their parts ``D_S``,
        ``D_A``, ``K_S``, ``K_A``; the same six in the body frame as ``<name>_body``;
        the beat means ``<name>_mean`` ((3, 3) or (3, 3, 3)) of all twelve;
        ``beat_weight`` (T,), the normalised window weights of the means (zero
        outside the window). Attributes: t_start, t_end, period, n_periods,
        frame_angle (the body frame's e_x from the lab's, rad), pusher_fraction
        (fraction of the window with D^S_11 > 0 in the body frame), prefactor
        (xi_perp / Sp^4).

    Raises
    ------
    flowviz.runfile.contract.RunFileError
        If the run lacks the tractions or geometry (naming them).
    ValueError
        If the run does not oscillate and no period is given.

    Examples
    --------
    A short run with a given window (a run this short does not beat yet):

    >>> import sperm, flowviz
    >>> ds = sperm.simulate(sperm.Params(Sp=5, mu_a=8000, Nf=21, Nh=80, save_every=10),
    ...                     t_end=0.05, progress=False)
    >>> m = flowviz.multipoles(ds, period=0.02, n_periods=2, transient=0.0)
    >>> m.D.dims, m.D_mean.shape
    (('time', 'i', 'j'), (3, 3))
    >>> float(abs(m.F).max()) < 1e-12  # force-free
    True
    """
    need = FLOW_VARIABLES + (PERIOD_VARIABLES if period is None else ())
    ds = open_run(ds, need=need, attrs=MULTIPOLE_ATTRS)
    window = beat_window(ds, period=period, n_periods=n_periods, transient=transient)
    frame = comoving_frame(ds, window)
    moments = lab_moments(ds)
    t, xc, force, D, K = (moments[n] for n in ("time", "x_c", "F", "D", "K"))
    weight = window_weights(t, window.t_start, window.t_end) / (window.t_end - window.t_start)
    rot = rotation_z(frame.angle)
    lab = {"D": D, "K": K, **parts(D, K)}
    body = {f"{n}_body": np.einsum("ai,bj,tab->tij", rot, rot, v) if v.ndim == 3
            else np.einsum("ai,bj,ck,tabc->tijk", rot, rot, rot, v) for n, v in lab.items()}
    tensors = {**lab, **body}
    dims = {3: ("time", "i", "j"), 4: ("time", "i", "j", "k")}
    what = {"D": "force dipole (Eq. 40)", "K": "force quadrupole (Eq. 41)",
            "D_S": "stresslet, symmetric traceless part of D", "D_A": "antisymmetric part of D",
            "K_S": "K symmetrised in its first two indices, traceless in them",
            "K_A": "K antisymmetric in its first two indices"}
    # a force is measured in B L-2 (docs/dataset.md), a dipole in force x length
    scale = {"D": "B L-1", "K": "B"}
    data = {
        "x_c": (("time", "i"), xc, quantity("centre of volume of head and flagellum, lab", "L")),
        "F": (("time", "i"), force, quantity("net force on the fluid, lab", "B L-2")),
        "beat_weight": (("time",), weight, quantity("weights of the beat means")),
    }
    for name, value in tensors.items():
        base = name.removesuffix("_body")
        frame_name = "body frame" if name.endswith("_body") else "lab frame"
        attrs = quantity(f"{what[base]}, {frame_name}", scale[base[0]])
        data[name] = (dims[value.ndim], value, attrs)
        data[f"{name}_mean"] = (dims[value.ndim][1:], np.tensordot(weight, value, axes=1),
                                {**attrs, "long_name": f"beat mean of the {attrs['long_name']}"})
    fraction = pusher_fraction(t, body["D_S_body"][:, 0, 0], window.t_start, window.t_end)
    return xr.Dataset(
        data,
        coords={"time": ("time", t, TIME_ATTRS), "i": _AXES, "j": _AXES, "k": _AXES},
        attrs={
            "t_start": window.t_start,
            "t_end": window.t_end,
            "period": window.period,
            "n_periods": window.n_periods,
            "frame_angle": frame.angle,
            "pusher_fraction": fraction,
            "prefactor": float(ds.attrs["xi_perp"]) / float(ds.attrs["Sp"]) ** 4,
            "centre": "centre of volume: head mesh + flagellum cylinder of radius epsilon",
            "index_order": "force index first: D[i, j] = int (x_j - x_c,j) f_i",
        },
    )


def _peak(value: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Per component, the value of largest magnitude within the beat window (signed)."""
    inside = value[weight > 0]
    pick = np.abs(inside).argmax(axis=0)
    return np.take_along_axis(inside, pick[None], axis=0)[0]


def multipole_summary(m: xr.Dataset) -> dict:
    """The body-frame summary of ``multipoles(ds)`` (the keys of ``flowviz multipoles --json``).

    D_mean, D_S_mean, D_peak (3 x 3, D[i][j] = int (x_j - x_c,j) f_i; the peak of a
    component is its value of largest magnitude within the beat window, with its
    sign), K_mean, K_S_mean, K_A_mean (3 x 3 x 3), D_antisymmetric_max (max over the
    window of |D^A_ij|), D_antisymmetric_relative (that over the largest |D_ij|),
    pusher_fraction, pusher (mean D^S_11 > 0), period, n_beats, t_start, t_end.
    """
    w = m["beat_weight"].values
    da = _peak(m["D_A_body"].values, w)
    peak = _peak(m["D_body"].values, w)
    return {
        "frame": "body (x along the mean swimming direction)",
        "D_mean": m["D_body_mean"].values.tolist(),
        "D_S_mean": m["D_S_body_mean"].values.tolist(),
        "D_peak": peak.tolist(),
        "K_mean": m["K_body_mean"].values.tolist(),
        "K_S_mean": m["K_S_body_mean"].values.tolist(),
        "K_A_mean": m["K_A_body_mean"].values.tolist(),
        "D_antisymmetric_max": float(np.abs(da).max()),
        "D_antisymmetric_relative": float(np.abs(da).max() / np.abs(peak).max()),
        "pusher_fraction": float(m.attrs["pusher_fraction"]),
        "pusher": bool(m["D_S_body_mean"].values[0, 0] > 0),
        "period": float(m.attrs["period"]),
        "n_beats": int(m.attrs["n_periods"]),
        "t_start": float(m.attrs["t_start"]),
        "t_end": float(m.attrs["t_end"]),
    }
