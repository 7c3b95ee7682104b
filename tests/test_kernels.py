"""Tests of the Stokeslet kernels (flowviz.stokes: stokeslet, sums, target_loops,
kernel_choice; docs/model.md §2).

References: a plain numpy evaluation written here from stokeslet_tensor and from the
gradient formula Eq. (2.3); fmm3dpy's Stokes FMM (a trusted peer); a fourth-order
finite difference of stokeslet_sum; exact identities (incompressibility, the
homogeneity G(s r) = G(r)/s, the symmetry G(r) = G(-r) = G(r)^T).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from flowviz.stokes.stokeslet import check_points, stokeslet_matrix, stokeslet_tensor
from flowviz.stokes.sums import (
    PackedPoints,
    stokeslet_gradient_sum,
    stokeslet_gradient_sum_segments,
    stokeslet_sum,
    stokeslet_sum3,
    stokeslet_sum_packed,
    stokeslet_sum_segments,
)

TOLERANCE = {"double": 1e-12, "single": 1e-5}
"""Required relative accuracy (norm-wise) of the kernels against the numpy reference."""


def pair_tensors(x, y):
    """G(x_i - y_j) as an (M, N, 3, 3) array, zero for coincident pairs."""
    r = x[:, None, :] - y[None, :, :]
    keep = np.linalg.norm(r, axis=-1) > 0
    g = np.zeros((*r.shape, 3))
    g[keep] = stokeslet_tensor(r[keep])
    return g


def reference_sum(x, y, f):
    """u_i = sum_j G(x_i - y_j) f_j in numpy, pairs with r = 0 left out."""
    return np.einsum("mnab,nb->ma", pair_tensors(x, y), f)


def reference_gradient(x, y, f):
    """[i, a, b] = d u_a / d x_b from Eq. (2.3), term by term, pairs with r = 0 left out."""
    r = x[:, None, :] - y[None, :, :]
    d = np.linalg.norm(r, axis=-1)
    keep = d > 0
    inv = np.zeros_like(d)
    inv[keep] = 1.0 / d[keep]
    rf = np.einsum("mnc,nc->mn", r, f)
    eye = np.eye(3)
    return (
        np.einsum("mna,nb,mn->mab", r, f, inv**3)
        - np.einsum("na,mnb,mn->mab", f, r, inv**3)
        + np.einsum("ab,mn->mab", eye, rf * inv**3)
        - 3.0 * np.einsum("mna,mnb,mn->mab", r, r, rf * inv**5)
    )


def relative_error(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def random_problem(rng, m=67, n=101, coincide=7):
    """Random sources in the unit cube; targets in and around it, ``coincide`` of them
    placed exactly on sources (those pairs must be skipped)."""
    y = rng.random((n, 3))
    f = rng.standard_normal((n, 3))
    x = 2.0 * rng.random((m, 3)) - 0.5
    x[:coincide] = y[:coincide]
    return x, y, f


@pytest.mark.parametrize("parallel", [False, True])
@pytest.mark.parametrize("precision", ["double", "single"])
def test_sum_matches_numpy_reference(rng, precision, parallel):
    x, y, f = random_problem(rng)
    u = stokeslet_sum(x, y, f, precision=precision, parallel=parallel)
    assert u.shape == (x.shape[0], 3)
    assert u.dtype == np.float64
    ref = reference_sum(x, y, f)
    assert relative_error(u, ref) < TOLERANCE[precision]
    # and component by component, relative to the sum of the magnitudes of the terms
    magnitude = np.einsum("mnab,nb->ma", np.abs(pair_tensors(x, y)), np.abs(f))
    assert np.max(np.abs(u - ref) / magnitude) < TOLERANCE[precision]


@pytest.mark.parametrize("precision", ["double", "single"])
def test_inverse_distance_to_rounding(rng, precision):
    """One source, force e_z, targets in the plane z = 0: u_z = 1/|r| exactly, over
    |r| from 1e-17 to 1e17 in double precision (the fast 1/|r| to about one ulp) and
    over two decades in single precision (its coordinates resolve ~1e-7 of the extent)."""
    decades = {"double": (-17, 17), "single": (-2, 0)}[precision]
    d = 10.0 ** rng.uniform(*decades, 20000)
    angle = rng.uniform(0, 2 * np.pi, d.size)
    x = np.column_stack([d * np.cos(angle), d * np.sin(angle), np.zeros(d.size)])
    u = stokeslet_sum(x, np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]), precision=precision)
    exact = 1.0 / np.sqrt(np.einsum("ij,ij->i", x, x))
    assert np.max(np.abs(u[:, 2] / exact - 1)) < {"double": 4e-16, "single": 1e-6}[precision]
    assert np.max(np.abs(u[:, :2]) * exact[:, None]) == 0.0


@pytest.mark.parametrize("parallel", [False, True])
@pytest.mark.parametrize("precision", ["double", "single"])
def test_gradient_matches_numpy_reference(rng, precision, parallel):
    x, y, f = random_problem(rng)
    g = stokeslet_gradient_sum(x, y, f, precision=precision, parallel=parallel)
    assert g.shape == (x.shape[0], 3, 3)
    assert relative_error(g, reference_gradient(x, y, f)) < TOLERANCE[precision]


def test_serial_and_parallel_agree(rng):
    x, y, f = random_problem(rng, m=300, n=257)
    for precision in ("double", "single"):
        a = stokeslet_sum(x, y, f, precision=precision, parallel=False)
        b = stokeslet_sum(x, y, f, precision=precision, parallel=True)
        assert relative_error(a, b) < 1e-15


def test_gradient_is_traceless_and_matches_fourth_order_difference(rng):
    """div u = 0 exactly; the analytic gradient against a fourth-order central
    difference of stokeslet_sum, whose error must fall as h^4."""
    y = rng.random((50, 3))
    f = rng.standard_normal((50, 3))
    direction = rng.standard_normal((20, 3))
    x = 0.5 + 2.5 * direction / np.linalg.norm(direction, axis=1, keepdims=True)
    g = stokeslet_gradient_sum(x, y, f)
    assert np.max(np.abs(np.trace(g, axis1=1, axis2=2))) < 1e-14 * np.max(np.abs(g))
    # vorticity = 2 sum_j f_j x r / |r|^3 (docs/model.md §2.2)
    vorticity = np.stack(
        [g[:, 2, 1] - g[:, 1, 2], g[:, 0, 2] - g[:, 2, 0], g[:, 1, 0] - g[:, 0, 1]], 1
    )
    r = x[:, None] - y[None]
    exact = 2 * np.sum(np.cross(f[None], r) / np.linalg.norm(r, axis=-1)[..., None] ** 3, axis=1)
    assert relative_error(vorticity, exact) < 1e-13
    steps = np.array([0.1, 0.05, 0.025])
    errors = []
    for h in steps:
        fd = np.empty_like(g)
        for b in range(3):
            e = np.zeros(3)
            e[b] = h

            def u(shift, e=e):
                return stokeslet_sum(x + shift * e, y, f)

            fd[:, :, b] = (-u(2) + 8 * u(1) - 8 * u(-1) + u(-2)) / (12 * h)
        errors.append(relative_error(fd, g))
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert 3.8 < slope < 4.2
    assert errors[-1] < 2e-7


@pytest.mark.parametrize("precision", ["double", "single"])
def test_agrees_with_fmm3dpy(rng, precision):
    """fmm3dpy.stfmm3d returns (1/(8 pi)) G sigma (unit viscosity) and
    gradtarg[b, a, i] = d u_a / d x_b; ours is G f, so ours = 8 pi fmm."""
    fmm3dpy = pytest.importorskip("fmm3dpy")
    eps = 1e-10
    y = rng.random((2000, 3))
    f = rng.standard_normal((2000, 3))
    x = 3.0 * rng.random((1000, 3)) - 1.0
    out = fmm3dpy.stfmm3d(
        eps=eps, sources=y.T.copy(), stoklet=f.T.copy(), targets=x.T.copy(), ifppregtarg=3
    )
    u_fmm = 8 * np.pi * out.pottarg.reshape(3, -1).T
    g_fmm = 8 * np.pi * np.transpose(out.gradtarg.reshape(3, 3, -1), (2, 1, 0))
    tol = max(eps, TOLERANCE[precision])
    assert relative_error(stokeslet_sum(x, y, f, precision=precision), u_fmm) < tol
    assert relative_error(stokeslet_gradient_sum(x, y, f, precision=precision), g_fmm) < tol


def test_matrix_blocks_and_symmetry(rng):
    x, y, f = random_problem(rng, m=13, n=17, coincide=3)
    a = stokeslet_matrix(x, y)
    assert a.shape == (39, 51)
    np.testing.assert_allclose(
        a @ f.ravel(),
        reference_sum(x, y, f).ravel(),
        rtol=1e-13,
        atol=1e-13 * np.abs(a @ f.ravel()).max(),
    )
    np.testing.assert_allclose(a[3:6, 6:9], stokeslet_tensor(x[1] - y[2]), rtol=1e-15)
    assert np.all(a[0:3, 0:3] == 0.0)  # x_0 = y_0: the coincident block is skipped
    # G(r) = G(-r) = G(r)^T: the matrix of (y, x) is the transpose of that of (x, y)
    np.testing.assert_allclose(stokeslet_matrix(y, x), a.T, rtol=1e-15)


@pytest.mark.parametrize("precision", ["double", "single"])
def test_homogeneity_and_extreme_separations(rng, precision):
    """G(s r) = G(r) / s with s a power of two (exact in floating point): scaled
    problems, including scales where |r|^2 leaves the range of the fast estimate
    (the exact fallback), give the same sums to the kernel's accuracy."""
    x, y, f = random_problem(rng, m=40, n=60)
    u = stokeslet_sum(x, y, f, precision=precision)
    g = stokeslet_gradient_sum(x, y, f, precision=precision)
    for s in (2.0**-80, 2.0**-30, 2.0**40, 2.0**90):
        us = stokeslet_sum(s * x, s * y, f, precision=precision)
        gs = stokeslet_gradient_sum(s * x, s * y, f, precision=precision)
        assert relative_error(s * us, u) < TOLERANCE[precision]
        assert relative_error(s**2 * gs, g) < TOLERANCE[precision]
    # a source at a tiny but nonzero distance (|r|^2 = 1e-40) is not skipped
    y0 = np.zeros((2, 3))
    y0[1] = [1.0, 0.0, 0.0]
    f0 = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    x0 = np.array([[1e-20, 0.0, 0.0]])
    np.testing.assert_allclose(stokeslet_sum(x0, y0, f0), reference_sum(x0, y0, f0), rtol=1e-12)


@pytest.mark.parametrize("parallel", [False, True])
def test_three_field_sum_matches_numpy_and_the_single_sums(rng, parallel):
    """stokeslet_sum3: each of its three fields is the numpy reference (1e-12) and
    stokeslet_sum of that field to rounding, also in the exact fallback (a pair at
    |r|^2 = 1e-40) and for coordinates scaled beyond 2^50."""
    x, y, f = random_problem(rng)
    fields = np.stack([f, rng.standard_normal(f.shape), rng.standard_normal(f.shape)])
    u3 = stokeslet_sum3(x, y, fields, parallel=parallel)
    assert u3.shape == (3, x.shape[0], 3)
    for k in range(3):
        assert relative_error(u3[k], reference_sum(x, y, fields[k])) < TOLERANCE["double"]
        single = stokeslet_sum(x, y, fields[k], parallel=parallel)
        assert relative_error(u3[k], single) < 1e-15
    big = 2.0**60
    assert relative_error(big * stokeslet_sum3(big * x, big * y, fields, parallel=parallel),
                          u3) < TOLERANCE["double"]
    x0 = np.array([[1e-20, 0.0, 0.0], [0.3, 0.2, 0.1]])
    y0 = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    u0 = stokeslet_sum3(x0, y0, fields[:, :2], parallel=parallel)
    for k in range(3):
        np.testing.assert_allclose(u0[k], reference_sum(x0, y0, fields[k, :2]), rtol=1e-12)
    assert np.array_equal(stokeslet_sum3(x, y[:0], fields[:, :0]), np.zeros((3, x.shape[0], 3)))
    with pytest.raises(ValueError, match="forces"):
        stokeslet_sum3(x, y, fields[:2])
    with pytest.raises(ValueError, match="forces"):
        stokeslet_sum3(x, y, fields[:, :-1])


@pytest.mark.parametrize("parallel", [False, True])
def test_packed_points_sum_matches_numpy_and_stokeslet_sum(rng, parallel):
    """stokeslet_sum_packed at PackedPoints is the numpy reference (1e-12) and
    stokeslet_sum to rounding, for two force fields at the same packed points (the
    packing keeps no forces), coordinates beyond 2^50 and a coincident pair; bad
    forces are named errors."""
    x, y, f = random_problem(rng)
    packed = PackedPoints(y)
    for forces in (f, rng.standard_normal(f.shape)):
        u = stokeslet_sum_packed(x, packed, forces, parallel=parallel)
        assert relative_error(u, reference_sum(x, y, forces)) < TOLERANCE["double"]
        assert relative_error(u, stokeslet_sum(x, y, forces, parallel=parallel)) < 1e-15
    big = 2.0**60
    assert relative_error(big * stokeslet_sum_packed(big * x, PackedPoints(big * y), f),
                          reference_sum(x, y, f)) < TOLERANCE["double"]
    assert np.array_equal(stokeslet_sum_packed(x[:0], packed, f), np.zeros((0, 3)))
    assert np.array_equal(stokeslet_sum_packed(x, PackedPoints(y[:0]), f[:0]),
                          np.zeros((x.shape[0], 3)))
    bad = f.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="forces contains NaN"):
        stokeslet_sum_packed(x, packed, bad)
    with pytest.raises(ValueError, match="forces must"):
        stokeslet_sum_packed(x, packed, f[:-1])
    with pytest.raises(ValueError, match="targets"):
        stokeslet_sum_packed(x[:, :2], packed, f)
    with pytest.raises(ValueError, match="points"):
        PackedPoints(np.where(y > 0.5, np.inf, y))


def test_empty_inputs_give_zeros(rng):
    x, y, f = random_problem(rng, m=5, n=4, coincide=0)
    assert np.array_equal(stokeslet_sum(x, y[:0], f[:0]), np.zeros((5, 3)))
    assert np.array_equal(stokeslet_gradient_sum(x, y[:0], f[:0]), np.zeros((5, 3, 3)))
    assert stokeslet_sum(x[:0], y, f).shape == (0, 3)
    assert stokeslet_matrix(x[:0], y).shape == (0, 12)


def test_bad_input_raises_value_error_naming_the_argument(rng):
    x, y, f = random_problem(rng, m=5, n=4, coincide=0)
    bad_nan = y.copy()
    bad_nan[1, 2] = np.nan
    bad_inf = f.copy()
    bad_inf[0, 0] = np.inf
    for func in (stokeslet_sum, stokeslet_gradient_sum):
        with pytest.raises(ValueError, match="targets"):
            func(x[:, :2], y, f)
        with pytest.raises(ValueError, match="points"):
            func(x, bad_nan, f)
        with pytest.raises(ValueError, match="forces"):
            func(x, y, bad_inf)
        with pytest.raises(ValueError, match="forces"):
            func(x, y, f[:3])
        with pytest.raises(ValueError, match="precision"):
            func(x, y, f, precision="half")
        with pytest.raises(ValueError, match="parallel"):
            func(x, y, f, parallel="yes")
        with pytest.raises(ValueError, match="targets"):
            func(x.astype(complex), y, f)
    with pytest.raises(ValueError, match="points"):
        stokeslet_matrix(x, y.ravel())
    with pytest.raises(ValueError, match="targets"):
        check_points("targets", [["a", "b", "c"]])
    with pytest.raises(ValueError, match="r must"):
        stokeslet_tensor(np.ones((4, 2)))


SEGMENT_TOLERANCE = {"double": 1e-13, "single": 1e-5}
"""Required agreement (per target, relative) of the segmented sums with stokeslet_sum."""


def segmented_problem(rng, m=40, n=700):
    """Random sources cut into m segments of 0 to ~40 points (some empty), targets
    placed on sources of their own segment (coincident pairs) and around them."""
    x, y, f = random_problem(rng, m=m, n=n, coincide=0)
    cuts = np.sort(rng.integers(0, n + 1, size=m - 1))
    cuts[3] = cuts[4]  # an empty segment
    offsets = np.r_[0, cuts, n]
    for i in range(0, m, 5):
        if offsets[i + 1] > offsets[i]:
            x[i] = y[offsets[i]]
    return x, y, f, offsets


@pytest.mark.parametrize("parallel", [False, True])
@pytest.mark.parametrize("precision", ["double", "single"])
def test_segmented_sums_equal_per_segment_sums(rng, precision, parallel):
    """Target i of stokeslet_sum_segments sums exactly over offsets[i]:offsets[i + 1]
    (and over offsets[k]:offsets[k + 1] for segment[i] = k): the same as one
    stokeslet_sum per segment, velocity and gradient, coincident pairs skipped."""
    x, y, f, offsets = segmented_problem(rng)
    kwargs = {"precision": precision, "parallel": parallel}
    u = stokeslet_sum_segments(x, y, f, offsets, **kwargs)
    g = stokeslet_gradient_sum_segments(x, y, f, offsets, **kwargs)
    segment = rng.integers(0, offsets.size - 1, size=x.shape[0])
    u_shared = stokeslet_sum_segments(x, y, f, offsets, segment, **kwargs)
    g_shared = stokeslet_gradient_sum_segments(x, y, f, offsets, segment, **kwargs)
    tol = SEGMENT_TOLERANCE[precision]
    for i in range(x.shape[0]):
        for k, ui, gi in ((i, u[i], g[i]), (segment[i], u_shared[i], g_shared[i])):
            sl = slice(offsets[k], offsets[k + 1])
            if sl.stop == sl.start:
                assert np.array_equal(ui, np.zeros(3))
                assert np.array_equal(gi, np.zeros((3, 3)))
                continue
            ref = stokeslet_sum(x[i : i + 1], y[sl], f[sl], precision="double")[0]
            gref = stokeslet_gradient_sum(x[i : i + 1], y[sl], f[sl], precision="double")[0]
            assert relative_error(ui, ref) < tol, (i, k)
            assert relative_error(gi, gref) < tol, (i, k)
            # and the independent numpy reference
            np.testing.assert_allclose(ui, reference_sum(x[i : i + 1], y[sl], f[sl])[0],
                                       rtol=0, atol=10 * tol * np.linalg.norm(ref))


def test_segmented_sums_bad_offsets_raise(rng):
    x, y, f, offsets = segmented_problem(rng, m=6, n=30)
    for func in (stokeslet_sum_segments, stokeslet_gradient_sum_segments):
        for bad in (offsets[:-1], offsets[::-1], offsets + 1, offsets.astype(float),
                    offsets[:, None], np.r_[offsets[:-1], 31]):
            with pytest.raises(ValueError, match="offsets"):
                func(x, y, f, bad)
        for bad in (np.full(6, 6), np.full(6, -1), np.zeros(5, int), np.zeros(6)):
            with pytest.raises(ValueError, match="segment"):
                func(x, y, f, offsets, bad)
        with pytest.raises(ValueError, match="points"):
            func(x, y[:, :2], f, offsets)


def test_reference_comparison_without_jit():
    """The kernels' Python source, run with NUMBA_DISABLE_JIT=1 (small sizes), agrees
    with the numpy reference: the numba code paths are plain Python that is correct."""
    script = textwrap.dedent(
        """
        import numpy as np
        import numba
        assert numba.config.DISABLE_JIT
        from flowviz.stokes.stokeslet import stokeslet_matrix
        from flowviz.stokes.sums import stokeslet_gradient_sum, stokeslet_sum, stokeslet_sum3
        from tests.test_kernels import (TOLERANCE, random_problem, reference_gradient,
                                        reference_sum, relative_error)
        rng = np.random.default_rng(7)
        x, y, f = random_problem(rng, m=6, n=9, coincide=2)
        ref, gref = reference_sum(x, y, f), reference_gradient(x, y, f)
        for precision in ("double", "single"):
            for parallel in (False, True):
                u = stokeslet_sum(x, y, f, precision=precision, parallel=parallel)
                g = stokeslet_gradient_sum(x, y, f, precision=precision, parallel=parallel)
                assert relative_error(u, ref) < TOLERANCE[precision], (precision, parallel)
                assert relative_error(g, gref) < TOLERANCE[precision], (precision, parallel)
        assert relative_error(stokeslet_matrix(x, y) @ f.ravel(), ref.ravel()) < 1e-13
        for parallel in (False, True):
            u3 = stokeslet_sum3(x, y, np.stack([f, 2 * f, -f]), parallel=parallel)
            assert relative_error(u3, np.stack([ref, 2 * ref, -ref])) < 1e-12
        x0 = np.array([[1e-20, 0.0, 0.0]])
        assert relative_error(stokeslet_sum(x0, y, f), reference_sum(x0, y, f)) < 1e-12
        print("ok")
        """
    )
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    done = subprocess.run(
        [sys.executable, "-c", script],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"


# -- the double-precision kernel of this CPU (docs/model.md §2.3) ---------------------------
@pytest.fixture
def fresh_choice(monkeypatch, tmp_path):
    """A process that has not chosen its double kernel yet, with an empty cache."""
    from flowviz.stokes import kernel_choice

    monkeypatch.setattr(kernel_choice, "_chosen", {})
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv(kernel_choice.KERNEL_ENV, raising=False)
    return kernel_choice


@pytest.mark.parametrize("kernel", ["estimate", "exact"])
def test_both_double_kernels_match_the_reference(rng, fresh_choice, monkeypatch, kernel):
    """Sums, gradients and segmented sums by either kernel agree with numpy (1e-12)."""
    monkeypatch.setenv(fresh_choice.KERNEL_ENV, kernel)
    assert fresh_choice.double_kernel() == kernel
    for parallel in (False, True):
        x, y, f = random_problem(rng)
        assert relative_error(stokeslet_sum(x, y, f, parallel=parallel),
                              reference_sum(x, y, f)) < TOLERANCE["double"]
        assert relative_error(stokeslet_gradient_sum(x, y, f, parallel=parallel),
                              reference_gradient(x, y, f)) < TOLERANCE["double"]
        fields = np.stack([f, rng.standard_normal(f.shape), rng.standard_normal(f.shape)])
        u3 = stokeslet_sum3(x, y, fields, parallel=parallel)
        for k in range(3):
            assert relative_error(u3[k], reference_sum(x, y, fields[k])) < TOLERANCE["double"]
        x, y, f, offsets = segmented_problem(rng)
        u = stokeslet_sum_segments(x, y, f, offsets, parallel=parallel)
        for i in range(0, x.shape[0], 7):
            sl = slice(offsets[i], offsets[i + 1])
            if sl.stop > sl.start:
                ref = reference_sum(x[i : i + 1], y[sl], f[sl])[0]
                assert relative_error(u[i], ref) < TOLERANCE["double"], i


@pytest.mark.parametrize("kernel", ["estimate", "exact"])
def test_compiled_entry_points_are_the_serial_sums(rng, fresh_choice, monkeypatch, kernel):
    """serial_sum, serial_sum3 and serial_segments_sum (the sums that compiled callers, the
    swimmer's time step, run) give stokeslet_sum, stokeslet_sum3 and stokeslet_sum_segments
    of the kernel that double_exact names (the same loops, to round-off), and numpy's."""
    from flowviz.stokes.kernel_choice import double_exact
    from flowviz.stokes.pair_sums import PAD
    from flowviz.stokes.sums import Sources3
    from flowviz.stokes.target_loops import (
        pack_segments,
        pack_sources,
        serial_segments_sum,
        serial_sum,
        serial_sum3,
    )

    monkeypatch.setenv(fresh_choice.KERNEL_ENV, kernel)
    assert double_exact() == (kernel == "exact")
    x, y, f = random_problem(rng)
    out = np.empty((x.shape[0], 3))
    serial_sum(x, pack_sources(y, f, PAD["double"]), out, double_exact())
    np.testing.assert_allclose(out, stokeslet_sum(x, y, f, parallel=False), rtol=1e-14,
                               atol=1e-14 * np.abs(out).max())
    assert relative_error(out, reference_sum(x, y, f)) < TOLERANCE["double"]
    fields = np.stack([f, rng.standard_normal(f.shape), rng.standard_normal(f.shape)])
    out3 = np.zeros((3, x.shape[0], 3))
    serial_sum3(x, Sources3(y, fields).packed, out3, double_exact())
    np.testing.assert_allclose(out3, stokeslet_sum3(x, y, fields, parallel=False),
                               rtol=1e-14, atol=1e-14 * np.abs(out3).max())
    x, y, f, offsets = segmented_problem(rng)
    b, packed = pack_segments(y, f, offsets, PAD["double"], np.zeros(3), 1.0)
    out = np.zeros((x.shape[0], 3))
    serial_segments_sum(x, b, packed, np.arange(x.shape[0]), out, double_exact())
    np.testing.assert_allclose(out, stokeslet_sum_segments(x, y, f, offsets, parallel=False),
                               rtol=1e-14, atol=1e-14 * np.abs(out).max())


def test_the_double_kernel_is_measured_once_and_cached(fresh_choice, monkeypatch):
    """No pin: measured (the faster, 'estimate' unless 'exact' is 5 % faster), written
    to the cache under this CPU's key; the next process reads the cache and measures
    nothing."""
    import json

    calls = []

    def fake_measure():
        calls.append(1)
        return {"estimate": 1.0, "exact": 0.5}

    monkeypatch.setattr(fresh_choice, "measure_double_kernels", fake_measure)
    assert fresh_choice.double_kernel() == "exact"
    assert fresh_choice.double_kernel() == "exact"
    assert len(calls) == 1
    cached = json.loads(fresh_choice._cache_file().read_text())
    assert cached[fresh_choice._cpu_key()]["kernel"] == "exact"
    monkeypatch.setattr(fresh_choice, "_chosen", {})
    monkeypatch.setattr(fresh_choice, "measure_double_kernels",
                        lambda: pytest.fail("measured although cached"))
    assert fresh_choice.double_kernel() == "exact"


def test_a_near_tie_keeps_the_estimate(fresh_choice, monkeypatch):
    monkeypatch.setattr(fresh_choice, "measure_double_kernels",
                        lambda: {"estimate": 1.0, "exact": 0.97})
    assert fresh_choice.double_kernel() == "estimate"


def test_a_bad_pinned_kernel_is_a_named_error(fresh_choice, monkeypatch):
    monkeypatch.setenv(fresh_choice.KERNEL_ENV, "fastest")
    with pytest.raises(ValueError, match="FLOWVIZ_DOUBLE_KERNEL"):
        fresh_choice.double_kernel()


def test_measurement_times_both_kernels(fresh_choice):
    seconds = fresh_choice.measure_double_kernels(n_targets=16, n_sources=256, repeat=2)
    assert set(seconds) == set(fresh_choice.DOUBLE_KERNELS)
    assert all(0.0 < v < 1.0 for v in seconds.values())
