"""The Ritz (global shape function) model of seed §2.2, Eqs. 2.5–2.12, for fixed and prescribed variable length.

The tether is a continuum r(s, t) on its deployed part, written on the moving natural domain σ ∈ [0, 1]
(σ = 0 at the deployer, σ = 1 at the end body, σ = natural distance from the deployer / deployed length ℓ(t)):

    r(σ, t) = Σ_{i=1}^m φ_i(σ) q_i(t),   φ_i(0) = 0,

with φ_1 = σ and, for i ≥ 2, the integrated Legendre polynomials φ_i(σ) = √(2i−1) ∫_0^σ P_{i−1}(2τ−1) dτ, which
vanish at both ends. They span the same space as the seed's monomials (s − ξ)^i = (ℓσ)^i, i = 1..m, so the
semi-discrete system is the same (seed Eq. 2.12 with its errata corrected, see docs/ritz.md); they are orthonormal
in the energy inner product ∫φ_i'φ_j' dσ = δ_ij and keep the mass matrix well conditioned at any length
(experiments/ritz_conditioning.py). The end body is r(1, t) = q_1.
"""

import equinox as eqx
import numpy as np
from numpy.polynomial import legendre

from ._galerkin import AbstractGalerkin
from ._registry import integer_argument, register


def legendre_basis(order: int, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """φ_i(σ), φ_i'(σ), φ_i''(σ) (derivatives in σ) of the integrated Legendre basis, i = 1..`order`, at the
    points `sigma` ∈ [0, 1]; each array has shape (len(sigma), order)."""
    x = 2.0 * np.asarray(sigma, float) - 1.0
    phi, dphi, ddphi = [], [], []
    for i in range(1, order + 1):
        scale = np.sqrt(2 * i - 1)
        p_prev = legendre.Legendre.basis(i - 1)  # φ_i' = √(2i−1) P_{i−1}(x), dx/dσ = 2
        dphi.append(scale * p_prev(x))
        ddphi.append(2.0 * scale * p_prev.deriv()(x))
        if i == 1:
            phi.append(0.5 * (x + 1.0))
        else:  # ∫_{−1}^x P_{i−1} = (P_i − P_{i−2})/(2i − 1), and dσ = dx/2
            phi.append(scale * (legendre.Legendre.basis(i)(x) - legendre.Legendre.basis(i - 2)(x)) / (2 * (2 * i - 1)))
    return np.stack(phi, -1), np.stack(dphi, -1), np.stack(ddphi, -1)


class Ritz(AbstractGalerkin):
    """The Ritz model of seed §2.2 (Eqs. 2.5–2.12): r(σ, t) = Σ φ_i(σ) q_i(t), i = 1..`order`, on the deployed
    natural domain, r = 0 at the deployer (seed 2.8, a fixed platform), and the end body's equation (seed 2.10)
    as the natural boundary condition: its mass M enters the mass matrix through φ_i(1)φ_j(1).

    The weak form, the moving-domain terms, the state and the node view are `AbstractGalerkin`'s. The integrals
    are Gauss–Legendre sums of `n_quad` points: the mass, field and transport integrands are polynomials of
    degree ≤ 2·order, exact from order + 1 points; the tension integrand (through 1/|r_σ|) is not, and the default
    2·order + 2 points leave its error below 1e-12 of the tension on the test scenes (tests/test_ritz.py). A global
    polynomial cannot represent a slack loop: use `Smoothed` for slack-prone runs.

    **Arguments:**

    - `order`: m ≥ 1, the number of shape functions (static).
    - `n_quad`: Gauss–Legendre points, ≥ order + 1 (default 2·order + 2; static).
    - `n_samples`: segments of the sampled curve that `observe` returns, ≥ 1 (default 20; static).
    """

    order: int = eqx.field(static=True)
    n_quad: int = eqx.field(static=True)
    n_samples: int = eqx.field(static=True)

    def __init__(self, order: int, *, n_quad: int | None = None, n_samples: int = 20):
        if not isinstance(order, int) or isinstance(order, bool) or order < 1:
            raise ValueError(f"Ritz model: order must be an integer ≥ 1; got {order!r}")
        n_quad = 2 * order + 2 if n_quad is None else n_quad
        if not isinstance(n_quad, int) or isinstance(n_quad, bool) or n_quad < order + 1:
            raise ValueError(f"Ritz model: n_quad must be an integer ≥ order + 1 = {order + 1}; got {n_quad!r}")
        if not isinstance(n_samples, int) or isinstance(n_samples, bool) or n_samples < 1:
            raise ValueError(f"Ritz model: n_samples must be an integer ≥ 1; got {n_samples!r}")
        self.order, self.n_quad, self.n_samples = order, n_quad, n_samples

    @property
    def spec(self):
        return f"ritz:{self.order}"

    @property
    def size(self):
        return self.order

    def basis(self, sigma):
        return legendre_basis(self.order, sigma)

    def quadrature_rule(self):
        x, w = legendre.leggauss(self.n_quad)
        return 0.5 * (x + 1.0), 0.5 * w

    def line_coefficients(self):
        return np.eye(self.order)[0]  # φ_1 = σ

    def exit_function(self, sigma):
        sigma = np.asarray(sigma, float)
        return 1.0 - sigma, -np.ones_like(sigma), np.zeros_like(sigma)


register("ritz", "ritz:m", "m global shape functions (integrated Legendre) on the deployed length, fixed "
         "or free platform", lambda argument, scene: Ritz(integer_argument("ritz:m", argument, "order m")))
