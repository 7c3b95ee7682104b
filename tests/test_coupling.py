"""The head's mirror-reduced traction product (sperm.hydro.coupling.mirror_plan,
_mirror_matvec; docs/model.md §7.3) against the full product A^-1 u.

A planar swimmer's right-hand sides are mirror-symmetric about its plane z = 0,
u_a(e') = sigma_a u_a(e) with sigma = (1, 1, -1) and e' the mirror element of e,
and then u_z = 0 on the elements that are their own mirror images. The reduced
product keeps one element of each pair and only the x, y components of the
self-mirrored ones, so it must not be used for a field that is symmetric in pairs
but carries z components on the self-mirrored elements: such a field is routed to
the full product.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from sperm.hydro.coupling import MIRROR_SIGN, _matvec, _mirror_matvec, mirror_plan
from sperm.hydro.head import HeadModel

#: the package's default head (Params.head_semi_axes), coarse and fine
AXES = (0.0625, 0.0375, 0.0375)


@pytest.fixture(scope="module", params=[80, 320])
def head(request):
    model = HeadModel(AXES, request.param)
    plan = mirror_plan(model.collocation, model.A_inv)
    assert plan is not None
    _, mirror = cKDTree(model.collocation).query(model.collocation * MIRROR_SIGN)
    own = np.flatnonzero(mirror == np.arange(mirror.size))
    # the plan's zero indices are exactly the z components of the self-mirrored elements
    np.testing.assert_array_equal(plan[4], 3 * own + 2)
    assert own.size > 0
    return model, plan, mirror, own


def symmetric_field(mirror: np.ndarray, seed: int) -> np.ndarray:
    """A random (Nh, 3) field with u(e') = sigma u(e) for every pair (e, e')."""
    u = np.random.default_rng(seed).standard_normal((mirror.size, 3))
    return 0.5 * (u + u[mirror] * MIRROR_SIGN)


def test_symmetric_field_takes_the_reduced_product_and_equals_the_full_one(head):
    """u_z = 0 on the self-mirrored elements: the reduced product (its result exactly
    mirror-symmetric, f_z = 0 on those elements) equals A^-1 u to round-off."""
    model, plan, mirror, own = head
    u = symmetric_field(mirror, 1)
    assert np.abs(u[own, 2]).max() < 1e-15  # sigma_z = -1: zero on the self-mirrored
    u[own, 2] = 0.0
    full = model.A_inv @ u.ravel()
    reduced = _mirror_matvec(*plan, model.A_inv, u.ravel())
    np.testing.assert_allclose(reduced, full, rtol=0, atol=1e-12 * np.abs(full).max())
    f = reduced.reshape(-1, 3)
    np.testing.assert_array_equal(f[mirror], f * MIRROR_SIGN)  # built by E B R u
    np.testing.assert_array_equal(f[own, 2], 0.0)


@pytest.mark.parametrize("precision", ["double", "single"])
def test_z_components_on_self_mirrored_elements_take_the_full_product(head, precision):
    """Symmetric in pairs, but u_z != 0 on the self-mirrored elements (which the reduced
    product drops): the result is the full product A^-1 u, in double precision to
    round-off and in single precision (float32 A^-1, float64 sums) as the full float32
    product is, bit for bit; it is not mirror-symmetric and its f_z there is not zero."""
    model, plan, mirror, own = head
    u = symmetric_field(mirror, 2)
    u[own, 2] = np.linspace(0.5, 1.5, own.size)
    u = u.ravel()
    if precision == "double":
        a_inv, b = model.A_inv, plan[0]
    else:
        a_inv, b = model.A_inv32, plan[0].astype(np.float32)
    out = _mirror_matvec(b, *plan[1:], a_inv, u)
    np.testing.assert_array_equal(out, _matvec(a_inv, u))
    full = model.A_inv @ u
    tol = 1e-12 if precision == "double" else 1e-5
    np.testing.assert_allclose(out, full, rtol=0, atol=tol * np.abs(full).max())
    f = out.reshape(-1, 3)
    assert np.abs(f[own, 2]).max() > 1e-3 * np.abs(f).max()
    # the same field with those z components removed differs by A^-1 of them
    u0 = u.reshape(-1, 3).copy()
    u0[own, 2] = 0.0
    drop = _mirror_matvec(b, *plan[1:], a_inv, u0.ravel())
    assert np.abs(out - drop).max() > 1e-3 * np.abs(full).max()
