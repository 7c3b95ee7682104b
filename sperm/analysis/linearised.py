"""The linearised straight swimmer: operator and spectrum (paper III A; docs/model.md §9).

About the straight, quiescent state phi = 0, n_pm = n0 (``Params.n0``),
T = N = 0, with local drag (resistive force theory) and a prolate spheroidal
head of semi-axes (a1, a2, a2), its major axis along the flagellum and attached
at its pole (centre a distance a1 behind the junction, along -t; the sphere is
a1 = a2; article Appendix, Eqs. (A7)-(A11)), perturbations phi = Phi(s) e^{sigma t},
N, nbar = n+ - n- obey the linearised paper Eqs. (13), (14), (15) and (16)
(the tension decouples at this order; docs/model.md §9.1):

    N_ss                                    = Sp^4 sigma phi,
    phi_ss + mu_a nbar - mu Delta + N       = 2 mu_a zeta n0 sigma Delta,
    -k nbar + D nbar_ss                     = sigma (nbar - a Delta),

with Delta = phi - phi(0), k = eta + (1 - eta) e^fbar the unbinding rate and
a = 2 fbar zeta (1 - eta) n0 e^fbar the sensitivity of nbar to the sliding
rate (both from :func:`sperm.dynein.reaction_derivatives` at the quiescent
state). Keeping nbar as an unknown is the companion (linear) form of the
problem: eliminating it (D = 0: nbar = a sigma Delta / (sigma + k)) gives the
quadratic eigenproblem of docs/model.md §9.2 in (phi, N).

Boundary conditions (docs/model.md §9.3): at the tip N(1) = 0 and
M(1) = phi_s(1) = 0; at the base

- ``"clamped"``: phi(0) = 0 and v_n(0) = N_s(0)/Sp^4 = 0;
- ``"hinged"``:  N_s(0) = 0 and M(0) = int_0^1 N ds = 0;
- ``"free"``:    the head's normal force and torque balances, paper Eqs. (18),
  (19) with Stokes drag (article Eqs. (A7), (A8) with r = a1),
  N(0) = zeta_t (N_s(0)/Sp^4 - a1 sigma phi(0)) and
  a1 N(0) + int_0^1 N ds = zeta_r sigma phi(0),
  zeta_t = 3 a1 Sp^4 D^n / (4 xi_perp), zeta_r = a1^3 Sp^4 D^Omega / xi_perp,
  with D^n, D^Omega the spheroid's friction factors for translation normal to
  its axis and rotation about a minor axis, relative to the sphere of radius a1
  (6 pi a1 and 8 pi a1^3; :func:`head_friction_factors`: Eq. (A10), which is
  exact, and the exact D^Omega or the article's closed form (A11));

and, if D > 0, nbar_s = 0 at both ends. The fields are collocated at n Chebyshev
points of [0, 1]; the boundary conditions replace the end-point rows of the
first two equations (and of the third if D > 0). The pencil A q = sigma B q is
solved by the QZ algorithm (scipy.linalg.eig). The free and hinged filaments
have the exact neutral mode phi = const, N = nbar = 0, sigma = 0 (a rigid
rotation); it is deflated exactly before the QZ step. The spectrum reported
keeps the eigenvalues that agree with a second solve at n + N_CHECK_EXTRA points
(Boyd's drift test), which removes unresolved modes and the infinite eigenvalues
of the boundary rows and of the algebraic unknown N. The threshold searches in mu_a
are in :mod:`sperm.analysis.stability`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.linalg

from flowviz.runfile import checks
from sperm import dynein
from sperm.analysis.head_spec import HeadSpec, head_friction_factors
from sperm.params import ParameterError, Params

__all__ = [
    "N_CHEB",
    "N_CHECK_EXTRA",
    "RESOLVED_TOL",
    "LinearisedSwimmer",
    "Spectrum",
    "chebyshev_collocation",
]

#: default number of Chebyshev collocation points (eigenvalues converged to ~1e-10)
N_CHEB = 32
#: extra collocation points of the resolution check (docs/model.md §9.4)
N_CHECK_EXTRA = 8
#: an eigenvalue is resolved if it moves by less than this (relative to max(1, |sigma|))
#: between n_cheb and n_cheb + N_CHECK_EXTRA points
RESOLVED_TOL = 1e-6


@lru_cache(maxsize=16)
def chebyshev_collocation(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Chebyshev-Gauss-Lobatto points of [0, 1] with differentiation and quadrature.

    Returns (s, D1, D2, w): s_j = (1 - cos(pi j / (n - 1))) / 2, j = 0..n-1
    (s_0 = 0 at the base, s_{n-1} = 1 at the tip); D1, D2 the collocation
    first- and second-derivative matrices (Trefethen, *Spectral Methods in
    MATLAB*, cheb.m, mapped from [-1, 1]); w the Clenshaw-Curtis weights, so
    that w @ f integrates the interpolant of f over [0, 1]. Arrays are read-only.
    """
    n = checks.integer("n_cheb", n, 4, error=ParameterError)
    j = np.arange(n)
    m = n - 1
    x = np.cos(np.pi * j / m)
    c = np.where((j == 0) | (j == m), 2.0, 1.0) * (-1.0) ** j
    dx = x[:, None] - x[None, :]
    d = np.outer(c, 1.0 / c) / (dx + np.eye(n))
    d -= np.diag(d.sum(axis=1))
    d1 = -2.0 * d  # ds = -dx / 2
    d2 = d1 @ d1
    # Clenshaw-Curtis weights on [-1, 1] (Trefethen, clencurt.m), halved for [0, 1]
    theta = np.pi * j / m
    w = np.zeros(n)
    v = np.ones(m - 1)
    if m % 2 == 0:
        w[0] = w[m] = 1.0 / (m * m - 1)
        for kk in range(1, m // 2):
            v -= 2.0 * np.cos(2 * kk * theta[1:-1]) / (4 * kk * kk - 1)
        v -= np.cos(m * theta[1:-1]) / (m * m - 1)
    else:
        w[0] = w[m] = 1.0 / (m * m)
        for kk in range(1, (m - 1) // 2 + 1):
            v -= 2.0 * np.cos(2 * kk * theta[1:-1]) / (4 * kk * kk - 1)
    w[1:-1] = 2.0 * v / m
    s = (1.0 - x) / 2.0
    out = (s, d1, d2, w / 2.0)
    for a in out:
        a.setflags(write=False)
    return out


@dataclass(frozen=True)
class Spectrum:
    """Eigenvalues (and optionally mode shapes) of the linearised swimmer.

    sigma : complex array
        The finite eigenvalues, the neutral rigid rotation excluded, sorted by
        decreasing real part (for a complex pair, positive imaginary part first).
        Units 1/tau0.
    s : array
        The Chebyshev collocation points of [0, 1].
    modes : complex array (len(s), len(sigma)) or None
        Phi(s) of each eigenvalue, scaled to max |Phi| = 1 with Phi real at its
        largest point (if requested).
    neutral_excluded : bool
        True if the base admits the neutral rigid rotation (free, hinged) and it
        was deflated from the spectrum.
    drift : array
        |sigma(n_cheb) - sigma(n_cheb + N_CHECK_EXTRA)| / max(1, |sigma|) of each
        eigenvalue (all below RESOLVED_TOL; unresolved eigenvalues are dropped).
    """

    sigma: np.ndarray
    s: np.ndarray
    modes: np.ndarray | None
    neutral_excluded: bool
    drift: np.ndarray

    @property
    def dominant(self) -> complex:
        """The resolved eigenvalue of largest real part (Im >= 0 for a complex pair)."""
        if self.sigma.size == 0:
            raise ValueError(
                f"no eigenvalue is resolved to {RESOLVED_TOL:g} at n_cheb = {len(self.s)}: "
                "increase n_cheb"
            )
        return complex(self.sigma[0])


class LinearisedSwimmer:
    """The collocated eigenproblem A(mu_a) q = sigma B(mu_a) q (docs/model.md §9).

    q = (phi_0..phi_{n-1}, N_0..N_{n-1}, nbar_0..nbar_{n-1}) at the points of
    :func:`chebyshev_collocation`. A and B are affine in mu_a and are assembled
    from parts built once, so that scans in mu_a cost one QZ step each.
    ``params.mu_a`` is the default activity; every other field of ``params``
    that enters the linear problem is used (Sp, mu, zeta, eta, fbar, D, epsilon).

    Parameters
    ----------
    params : Params
    head : HeadSpec, optional
        The base condition and the head (:class:`sperm.analysis.head_spec.HeadSpec`).
        Default ``HeadSpec()``: the free base with the swimmer's own head,
        ``params.head_semi_axes``. Stored resolved (``head.semi_axes`` set).
    n_cheb : int
        Number of collocation points, in [8, 512]. Default 32.
    """

    def __init__(self, params: Params, head: HeadSpec | None = None, n_cheb: int = N_CHEB) -> None:
        if not isinstance(params, Params):
            raise ParameterError(f"params must be a sperm.Params, got {type(params).__name__}")
        head = HeadSpec() if head is None else head
        if not isinstance(head, HeadSpec):
            raise ParameterError(f"head must be a HeadSpec, got {type(head).__name__}")
        checks.integer("n_cheb", n_cheb, 8, 512, error=ParameterError)
        self.params = params
        self.head = head.of(params)
        self.n = n = int(n_cheb)
        s, d1, d2, w = chebyshev_collocation(n)
        self.s = s
        p = params
        sp4 = p.Sp**4
        eye = np.eye(n)
        zero = np.zeros((n, n))
        delta = eye.copy()
        delta[:, 0] -= 1.0  # Delta = phi - phi(0)
        # linearised kinetics of nbar at the quiescent state (paper Eq. (16))
        rate_plus, gain_plus = dynein.reaction_derivatives(p.n0, 1, 0.0, p)
        _, gain_minus = dynein.reaction_derivatives(p.n0, -1, 0.0, p)
        rate = -float(rate_plus)  # k = eta + (1 - eta) e^fbar
        gain = float(gain_plus - gain_minus)  # a = 2 fbar zeta (1 - eta) n0 e^fbar
        ntilde0 = 2.0 * p.n0

        # rows: [normal balance; moment balance; kinetics of nbar]
        self._a0 = np.block(
            [
                [zero, d2, zero],
                [d2 - p.mu * delta, eye, zero],
                [zero, zero, -rate * eye + p.D * d2],
            ]
        )
        self._a1 = np.block([[zero, zero, zero], [zero, zero, eye], [zero, zero, zero]])
        self._b0 = np.block(
            [[sp4 * eye, zero, zero], [zero, zero, zero], [-gain * delta, zero, eye]]
        )
        self._b1 = np.block(
            [[zero, zero, zero], [p.zeta * ntilde0 * delta, zero, zero], [zero, zero, zero]]
        )

        def row(phi=None, normal=None, nbar=None) -> np.ndarray:
            r = np.zeros(3 * n)
            for k, part in enumerate((phi, normal, nbar)):
                if part is not None:
                    r[k * n : (k + 1) * n] = part
            return r

        e0 = eye[0]
        e1 = eye[-1]
        none = row()
        # boundary rows replace: normal balance at s = 0 (row 0) and s = 1 (row n-1),
        # moment balance at s = 0 (row n) and s = 1 (row 2n-1)
        bc = {n - 1: (row(normal=e1), none), 2 * n - 1: (row(phi=d1[-1]), none)}
        base = self.head.base
        if base == "clamped":
            bc[0] = (row(normal=d1[0]), none)
            bc[n] = (row(phi=e0), none)
        elif base == "hinged":
            bc[0] = (row(normal=d1[0]), none)
            bc[n] = (row(normal=w), none)
        else:
            zeta_t, zeta_r = self.head_drag()
            r = self.head.semi_axes[0]  # junction -> centre (Eqs. (A7), (A8))
            bc[0] = (row(normal=e0 - (zeta_t / sp4) * d1[0]), row(phi=-zeta_t * r * e0))
            bc[n] = (row(normal=r * e0 + w), row(phi=zeta_r * e0))
        if p.D > 0.0:
            bc[2 * n] = (row(nbar=d1[0]), none)
            bc[3 * n - 1] = (row(nbar=d1[-1]), none)
        for i, (ra, rb) in bc.items():
            self._a0[i], self._b0[i] = ra, rb
            self._a1[i] = self._b1[i] = 0.0
        self.has_neutral_mode = self.head.has_neutral_mode
        self._check: LinearisedSwimmer | None = None

    # -- the pencil -----------------------------------------------------
    def head_drag(self) -> tuple[float, float]:
        """(zeta_t, zeta_r): Stokes drag of the head in the swimmer's units.

        The head's force on the fluid is zeta_t V normal to its axis and its
        torque about its centre zeta_r Omega, with (article Eqs. (A7), (A8),
        8 pi nu -> Sp^4/xi_perp as in docs/model.md §1)

            zeta_t = (Sp^4/xi_perp) 6 pi a1 D^n / (8 pi) = 3 a1 Sp^4 D^n / (4 xi_perp),
            zeta_r = (Sp^4/xi_perp) 8 pi a1^3 D^Omega / (8 pi) = a1^3 Sp^4 D^Omega / xi_perp,

        D^n, D^Omega from :func:`head_friction_factors` (both 1 for a sphere).
        Zero without a head (a1 = 0).
        """
        a1, a2 = self.head.semi_axes
        if a1 == 0.0:
            return 0.0, 0.0
        d_n, d_omega = head_friction_factors(a1, a2, self.head.friction)
        scale = self.params.Sp**4 / self.params.xi_perp
        return 0.75 * a1 * d_n * scale, a1**3 * d_omega * scale

    def rigid_rotation(self) -> np.ndarray:
        """The neutral mode q0: phi = 1, N = nbar = 0 (free and hinged bases only)."""
        q0 = np.zeros(3 * self.n)
        q0[: self.n] = 1.0
        return q0

    def pencil(self, mu_a: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The full (undeflated) matrices (A, B) at activity mu_a (default params.mu_a)."""
        mu_a = self._mu_a(mu_a)
        return self._a0 + mu_a * self._a1, self._b0 + mu_a * self._b1

    def _mu_a(self, mu_a: float | None) -> float:
        if mu_a is None:
            return self.params.mu_a
        return checks.number("mu_a", mu_a, 0.0, error=ParameterError)

    # -- eigenvalues ----------------------------------------------------
    def eigenvalues(
        self, mu_a: float | None = None, modes: bool = False
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """All finite eigenvalues of the collocated pencil, the neutral rotation deflated.

        Returns (sigma, shapes): sigma sorted by decreasing real part (a complex
        pair with Im > 0 first), shapes the Phi(s) columns (``modes=True``) or None.
        Unlike :meth:`spectrum` nothing is filtered, so unresolved (high) modes and
        any infinite eigenvalue that QZ returns as a huge finite number are kept.

        Deflation (free, hinged; docs/model.md §9.4): with orthogonal Q = [q0, Q2]
        and Z = [B q0, Z2] (Householder), Z^T A Q and Z^T B Q are block upper
        triangular with leading entries (0, beta) because A q0 = 0: the eigenvalue
        0 of the rigid rotation is removed exactly, the others are those of the
        trailing blocks.
        """
        mu_a = self._mu_a(mu_a)
        a, b = self.pencil(mu_a)
        if self.has_neutral_mode:
            q0 = self.rigid_rotation()
            q = _householder_basis(q0)
            z = _householder_basis(b @ q0)
            a, b = z.T @ a @ q, z.T @ b @ q
            result = scipy.linalg.eig(a[1:, 1:], b[1:, 1:], right=modes)
        else:
            result = scipy.linalg.eig(a, b, right=modes)
        sigma, vectors = (result[0], result[1]) if modes else (result, None)
        # finite eigenvalues; the spectrum of the real pencil is made exactly
        # symmetric (QZ computes the two members of a pair with separate roundings)
        keep = np.flatnonzero(np.isfinite(sigma) & (sigma.imag >= 0.0))
        pairs = keep[sigma[keep].imag > 0.0]
        sigma = np.concatenate([sigma[keep], sigma[pairs].conj()])
        order = np.lexsort((-sigma.imag, -sigma.real))
        sigma = sigma[order]
        if not modes:
            return sigma, None
        vectors = np.hstack([vectors[:, keep], vectors[:, pairs].conj()])[:, order]
        if self.has_neutral_mode:
            # back-substitute the q0 component: row 0 of (Z^T A Q - sigma Z^T B Q) x = 0
            coupling = a[0, 1:] @ vectors - sigma * (b[0, 1:] @ vectors)
            first = coupling / (sigma * b[0, 0])
            vectors = q @ np.vstack([first, vectors])
        shapes = vectors[: self.n]
        peak = shapes[np.argmax(np.abs(shapes), axis=0), np.arange(shapes.shape[1])]
        # modes without a shape (the end-point motor modes sigma = -k when D = 0)
        # are returned as zeros
        return sigma, shapes / np.where(peak == 0.0, 1.0, peak)

    def spectrum(self, mu_a: float | None = None, modes: bool = False) -> Spectrum:
        """The resolved spectrum at activity mu_a (default params.mu_a).

        The eigenvalues of :meth:`eigenvalues` at n_cheb points that reappear at
        n_cheb + N_CHECK_EXTRA points within RESOLVED_TOL (relative to
        max(1, |sigma|)): the nearest-drift test of Boyd (*Chebyshev and Fourier
        Spectral Methods*, section 7.5). It drops the unresolved high modes and
        the infinite eigenvalues of the boundary rows and of the algebraic
        variable N, which QZ may return as huge finite numbers of either sign.
        """
        sigma, shapes = self.eigenvalues(mu_a, modes)
        if self._check is None:
            self._check = LinearisedSwimmer(self.params, self.head, self.n + N_CHECK_EXTRA)
        reference, _ = self._check.eigenvalues(mu_a)
        drift = np.abs(sigma[:, None] - reference[None, :]).min(axis=1, initial=np.inf)
        drift = drift / np.maximum(1.0, np.abs(sigma))
        resolved = drift <= RESOLVED_TOL
        return Spectrum(
            sigma=sigma[resolved],
            s=self.s,
            modes=None if shapes is None else shapes[:, resolved],
            neutral_excluded=self.has_neutral_mode,
            drift=drift[resolved],
        )

    def dominant(self, mu_a: float | None = None) -> complex:
        """The eigenvalue of largest real part at mu_a (Im >= 0 for a complex pair)."""
        return self.spectrum(mu_a).dominant


def _householder_basis(v: np.ndarray) -> np.ndarray:
    """An orthogonal (symmetric) matrix whose first column is v / |v|."""
    u = v / np.linalg.norm(v)
    alpha = 1.0 if u[0] >= 0.0 else -1.0  # h = u + sign(u0) e0: no cancellation
    h = u.copy()
    h[0] += alpha
    h /= np.linalg.norm(h)
    basis = np.eye(len(v)) - 2.0 * np.outer(h, h)
    return basis * (-alpha)
