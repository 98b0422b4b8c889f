"""Hermite-cubic finite elements on the moving domain of seed §2.5 (Eqs. 2.79–2.97): the deployed tether mapped
onto s̄ = σ ∈ [0, 1] (σ = 0 at the deployer, σ = 1 at the end body), cut into n equal elements whose nodes carry
the position and the slope of the curve, so that the element count never changes while the line pays out or in.

The weak form, its moving-domain terms and the deployers are `AbstractGalerkin`'s (docs/ritz.md §1–§5); this file
gives the basis. The equations as implemented, and the seed's errata, are in docs/hermite.md.
"""

import math

import equinox as eqx
import numpy as np
from numpy.polynomial import legendre

from .._block_solve import BlockLayout
from ._base import Lumping
from ._chain import end_rows
from ._galerkin import AbstractGalerkin
from ._registry import integer_argument, register


def hermite_cubics(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The four cubic Hermite functions on the unit element x ∈ [0, 1] (value at 0, slope at 0, value at 1, slope
    at 1) and their first and second derivatives in x, each of shape (len(x), 4)."""
    x = np.asarray(x, float)[:, None]
    h = np.concatenate([1 - 3 * x**2 + 2 * x**3, x - 2 * x**2 + x**3, 3 * x**2 - 2 * x**3, x**3 - x**2], 1)
    dh = np.concatenate([-6 * x + 6 * x**2, 1 - 4 * x + 3 * x**2, 6 * x - 6 * x**2, 3 * x**2 - 2 * x], 1)
    ddh = np.concatenate([-6 + 12 * x, -4 + 6 * x, 6 - 12 * x, 6 * x - 2], 1)
    return h, dh, ddh


class Hermite(AbstractGalerkin):
    """`elements` equal Hermite-cubic elements on σ ∈ [0, 1] (seed §2.5, Eqs. 2.82–2.83), nodes σ_k = k/n.

    Per direction the unknowns are the positions r_k at the nodes k = 1..n (r_0 = 0 is the deployer: seed 2.8's
    fixed platform, so it is no unknown) and the slopes as h r_σ(σ_k) at k = 0..n (h = 1/n, so every unknown is a
    length): 2n + 1 coefficients, ordered from the end body, (r_n, h r'_n, r_{n−1}, h r'_{n−1}, …, r_1, h r'_1,
    h r'_0). The first is the end body, as `AbstractGalerkin` asks (φ_i(1) = δ_i1), and each element couples only
    its two nodes' four unknowns, so the mass matrix is banded (bandwidth 3).

    The integrals are `n_gauss`-point Gauss–Legendre sums on every element: from 4 points (the default) the mass,
    field and transport integrands (polynomials of degree ≤ 6 per element) are exact; the tension's is not (it
    reads 1/|r_σ|). A slack stretch is represented element by element, to the resolution of the mesh.

    **Arguments:**

    - `elements`: n ≥ 1, the number of elements (static).
    - `n_gauss`: Gauss points per element, ≥ 4 (default 4; static).
    - `n_samples`: segments of the sampled curve that `observe` returns (default: the least multiple of n that is
      at least 20, so that every node is a row; static).
    """

    elements: int = eqx.field(static=True)
    n_gauss: int = eqx.field(static=True)
    n_samples: int = eqx.field(static=True)

    def __init__(self, elements: int, *, n_gauss: int = 4, n_samples: int | None = None):
        if not isinstance(elements, int) or isinstance(elements, bool) or elements < 1:
            raise ValueError(f"Hermite model: elements must be an integer ≥ 1; got {elements!r}")
        if not isinstance(n_gauss, int) or isinstance(n_gauss, bool) or n_gauss < 4:
            raise ValueError(f"Hermite model: n_gauss must be an integer ≥ 4 (exact mass matrix); got {n_gauss!r}")
        n_samples = elements * math.ceil(20 / elements) if n_samples is None else n_samples
        if not isinstance(n_samples, int) or isinstance(n_samples, bool) or n_samples < 1:
            raise ValueError(f"Hermite model: n_samples must be an integer ≥ 1; got {n_samples!r}")
        self.elements, self.n_gauss, self.n_samples = elements, n_gauss, n_samples

    @property
    def spec(self):
        return f"hermite:{self.elements}"

    @property
    def size(self):
        return 2 * self.elements + 1

    @property
    def lumping(self):
        return Lumping("elements", self.elements)

    def _unknowns(self, element: np.ndarray) -> np.ndarray:
        """Indices of (r_k, h r'_k, r_{k+1}, h r'_{k+1}) for the elements [σ_k, σ_{k+1}], shape (len, 4); r_0's
        index is −1 (no unknown)."""
        n, k = self.elements, np.asarray(element)
        left_position = np.where(k == 0, -1, 2 * (n - k))
        left_slope = np.where(k == 0, 2 * n, 2 * (n - k) + 1)
        return np.stack([left_position, left_slope, 2 * (n - k - 1), 2 * (n - k - 1) + 1], -1)

    def basis(self, sigma):
        sigma = np.asarray(sigma, float)
        n = self.elements
        element = np.clip(np.floor(sigma * n).astype(int), 0, n - 1)
        h, dh, ddh = hermite_cubics(sigma * n - element)
        # The slope unknowns are h r_σ, so the unit element's functions serve as they are; d/dσ = n d/dx.
        rows = np.arange(len(sigma))[:, None].repeat(4, 1)
        columns = self._unknowns(element)
        tables = []
        for values in (h, dh * n, ddh * n**2):
            table = np.zeros((len(sigma), self.size + 1))  # column −1 (r_0) collects and is dropped
            np.add.at(table, (rows, columns), values)
            tables.append(table[:, : self.size])
        return tuple(tables)

    def quadrature_rule(self):
        x, w = legendre.leggauss(self.n_gauss)
        offsets = np.arange(self.elements)[:, None]
        return ((offsets + 0.5 * (x + 1.0)) / self.elements).ravel(), np.tile(0.5 * w / self.elements, self.elements)

    def exit_function(self, sigma):
        # r_0's own function: the first element's H₁, zero beyond it.
        x = np.asarray(sigma, float) * self.elements
        inside = x < 1.0
        h, dh, ddh = hermite_cubics(np.where(inside, x, 1.0))
        n = self.elements
        return tuple(np.where(inside, table[:, 0] * n**order, 0.0) for order, table in enumerate((h, dh, ddh)))

    def newmark_layout(self, scene):
        """Newmark's unknowns (p, w[, ℓ]) in the mass form (`rates_residual`), an element coupling the two rows
        (position, slope) of each of its nodes: a node's block is its two rows of p, the end body's first; the
        deployer's slope h r'_0 is the last row, with a free platform's the last block, else a border row. The
        end body's node and a free platform's block join the border where they couple beyond their element
        (`end_rows`: a tether current, forces reading both ends), with the accumulators and ℓ."""
        rows = self.rows(scene)
        coupled = end_rows(scene, rows)
        border = {2 * self.elements} if scene.platform.fixed else set()
        if 0 in coupled:
            border |= {0, 1}
        if rows - 1 in coupled and not scene.platform.fixed:
            border |= {rows - 2, rows - 1}
        return BlockLayout((0,), tuple(sorted(border)), rows_per_block=2)

    def line_coefficients(self):
        n = self.elements
        coefficients = np.full(self.size, 1.0 / n)  # every slope of r = σ is 1, as h r' = 1/n
        coefficients[0:2 * n:2] = np.arange(n, 0, -1) / n  # r_k = k/n
        return coefficients


register("hermite", "hermite:n", "n Hermite-cubic finite elements on the deployed length (seed §2.5), fixed "
         "or free platform",
         lambda argument, scene: Hermite(integer_argument("hermite:n", argument, "element count n")))
