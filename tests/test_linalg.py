"""The linear algebra of the coupled system (sperm.linalg): the banded LU and its solves
against LAPACK's dgbtrf and dgbtrs, and the 3 x 3 inverse of the Schur complement
(docs/model.md §7.2)."""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from sperm import Params
from sperm.initial import project_tip
from sperm.linalg import band_lu, band_solve, inverse3
from sperm.swimmer import Swimmer
from sperm.system import banded_system

FREE = Params(Sp=4, mu_a=5820, Nf=31, Nh=80, dt=1e-3, save_every=25, perturbation=0.05)


def test_inverse3_inverts_badly_scaled_matrices(rng):
    """The Schur complement's 3 x 3 inverse (linalg.inverse3) against LAPACK, with
    rows and columns of very different sizes (the border's units)."""
    for _ in range(20):
        scale = 10.0 ** rng.uniform(-4, 4, size=3)
        m = scale[:, None] * rng.normal(size=(3, 3)) * scale[None, ::-1]
        np.testing.assert_allclose(inverse3(m) @ m, np.eye(3), rtol=0, atol=1e-9)
        np.testing.assert_allclose(inverse3(m), np.linalg.inv(m), rtol=1e-9,
                                   atol=1e-12 * np.abs(np.linalg.inv(m)).max())


def test_band_lu_is_lapacks_dgbtrf(rng):
    """linalg.band_lu (LAPACK's dgbtf2 compiled, which dgbtrf calls at these bandwidths)
    gives dgbtrf's pivots and its factors to round-off (to the last bit where the BLAS
    does not fuse dger's multiply-adds), for the swimmer's own banded matrix and for
    random banded ones with row interchanges (square, one column, fewer columns than the
    band), and LAPACK's info for a zero pivot (docs/model.md §7.2)."""
    sw = Swimmer(FREE)
    phi = project_tip(0.4 * np.sin(3.0 * sw.s))
    n_pm = FREE.n0 * np.ones(sw.nf)
    assembled = banded_system(phi, np.zeros(3), n_pm, n_pm, 1e-3, sw.model.assembly)
    kl_sw, ku_sw = sw.band.kl, sw.band.ku
    cases = []
    for n, kl, ku in ((60, kl_sw, ku_sw), (9, 3, 2), (1, 2, 2), (4, 6, 7)):
        ab = np.zeros((2 * kl + ku + 1, n), order="F")
        ab[kl:] = rng.normal(size=(kl + ku + 1, n))
        cases.append((ab, kl, ku))
    singular = cases[1][0].copy(order="F")
    singular[3 + 2 :, 0] = 0.0  # A[r, 0] = ab[kl + ku + r, 0]: column 0 of A is zero, info 1
    cases.append((singular, 3, 2))
    sys_ = sw.system(phi, n_pm, n_pm, np.zeros(3), gamma=1e-3)
    for ab, kl, ku in cases:
        lu_ref, piv_ref, info_ref = lapack.dgbtrf(ab.copy(order="F"), kl, ku)
        lu, piv = ab.copy(order="F"), np.empty(ab.shape[1], dtype=np.int32)
        info = band_lu(lu, kl, ku, piv)
        assert info == info_ref
        np.testing.assert_array_equal(piv, piv_ref)
        np.testing.assert_allclose(lu, lu_ref, rtol=0, atol=1e-14 * np.abs(lu_ref).max())
    assert info_ref == 1  # the singular case, the last
    assert any(np.any(lapack.dgbtrf(ab.copy(order="F"), kl, ku)[1] != np.arange(ab.shape[1]))
               for ab, kl, ku in cases[:-1])
    # the swimmer's system: its factors are dgbtrf's of the assembled matrix
    lu_ref, piv_ref, _ = lapack.dgbtrf(assembled[4].copy(order="F"), kl_sw, ku_sw)
    np.testing.assert_array_equal(sys_.piv, piv_ref)
    np.testing.assert_allclose(sys_.lu, lu_ref, rtol=0, atol=1e-14 * np.abs(lu_ref).max())


def test_band_solve_is_lapacks_dgbtrs(rng):
    """linalg.band_solve on dgbtrf's LU equals LAPACK dgbtrs to round-off, for the
    swimmer's own banded matrix (pivoting included) and for a random banded one with
    row interchanges, one or several right-hand sides (docs/model.md §8.7)."""
    sw = Swimmer(FREE)
    phi = project_tip(0.4 * np.sin(3.0 * sw.s))
    sys_ = sw.system(phi, *(FREE.n0 * np.ones((2, sw.nf))), np.zeros(3), gamma=1e-3)
    n, kl, ku = sys_.lu.shape[1], sw.band.kl, sw.band.ku
    rand = np.zeros((2 * kl + ku + 1, 60))
    rand[kl:] = rng.normal(size=(kl + ku + 1, 60))  # a banded matrix in dgbtrf storage
    lu_r, piv_r, info = lapack.dgbtrf(rand, kl, ku)
    assert info == 0
    assert np.any(piv_r != np.arange(60))
    for lu, piv, size in ((sys_.lu, sys_.piv, n), (lu_r, piv_r, 60)):
        for m in (1, 4):
            b = rng.normal(size=(size, m))
            ref, _ = lapack.dgbtrs(lu, kl, ku, b, piv)
            np.testing.assert_allclose(band_solve(lu, kl, ku, piv, b), ref, rtol=0,
                                       atol=1e-13 * np.abs(ref).max())
