"""Condition number of the Ritz mass matrix for the seed's monomial basis (s − ξ)^i and for the integrated Legendre
basis jtether uses (both span the same space), over tether lengths 10 m – 20 km and orders m = 1..6.

Mass matrix (seed Eq. 2.12 with the end body of Eq. 2.10 folded in, see docs/ritz.md):
    M_ij = ρ ∫_0^ℓ u_i u_j ds + M u_i(ℓ) u_j(ℓ).
For the monomials u_i = s^i this is M_ij = ρ ℓ^(i+j+1)/(i+j+1) + M ℓ^(i+j), whose condition number exceeds 1/eps
of float64 long before 20 km, so it is computed exactly: the matrix and its inverse in rational arithmetic
(fractions.Fraction), κ₂ = λ_max(M)·λ_max(M⁻¹) with each largest eigenvalue taken in float64 (a largest eigenvalue
is accurate to eps relative to the norm). For reference the scaled monomials σ^i (σ = s/ℓ) are listed too: they
remove the ℓ^i grading but keep the Hilbert-matrix growth with m.

Also listed: the tether part alone (the seed's M1 = [∫u_i u_j ds], no end mass).

Result (see the JSON): the seed's (s − ξ)^i grow like ℓ^(2(m−1)) times the Hilbert-matrix growth, 1.8e45 (tether
only 7e42) at 20 km and m = 6, beyond anything float64 can solve; the integrated Legendre tether part stays at
≤ 406 for m ≤ 6 at every length (it does not depend on ℓ). With the end mass the Legendre κ₂ is set by the
physical mass ratio M/(ρℓ) (2e4 at 10 m, 10 at 20 km) times ≤ 350: it is the same for any basis that keeps
the end body as one coefficient, and harmless (a 6 × 6 solve loses log10 κ ≤ 7 of 16 digits).

Run: PYTHONPATH=. python experiments/ritz_conditioning.py   (writes experiments/results/ritz_conditioning.json)
"""

import json
from fractions import Fraction
from pathlib import Path

import numpy as np

from jtether import Ritz  # public API (jt.Ritz)

RHO = Fraction(1, 2000)  # 5e-4 kg/m (docs/references.md §6)
END_MASS = Fraction(100)  # kg
LENGTHS = [10, 100, 1000, 10000, 20000]  # m
ORDERS = range(1, 7)


def exact_inverse(a):
    n = len(a)
    aug = [row[:] + [Fraction(int(i == j)) for j in range(n)] for i, row in enumerate(a)]
    for col in range(n):
        pivot = next(r for r in range(col, n) if aug[r][col] != 0)
        aug[col], aug[pivot] = aug[pivot], aug[col]
        p = aug[col][col]
        aug[col] = [x / p for x in aug[col]]
        for r in range(n):
            if r != col and aug[r][col] != 0:
                f = aug[r][col]
                aug[r] = [x - f * y for x, y in zip(aug[r], aug[col])]
    return [row[n:] for row in aug]


def kappa_exact(a):
    """2-norm condition number of a symmetric positive definite rational matrix."""
    inv = exact_inverse(a)
    lam_max = np.linalg.eigvalsh(np.array([[float(x) for x in row] for row in a])).max()
    inv_max = np.linalg.eigvalsh(np.array([[float(x) for x in row] for row in inv])).max()
    return float(lam_max * inv_max)


def monomial_mass(m, length, scaled, end_mass):
    ell = Fraction(length)
    g = ell if scaled else 1  # u_i = σ^i = (s/ℓ)^i or s^i
    return [[RHO * ell * (ell / g) ** (i + j) / (i + j + 1) + end_mass * (ell / g) ** (i + j)
             for j in range(1, m + 1)] for i in range(1, m + 1)]


def legendre_mass(m, length, end_mass):
    model = Ritz(m)
    mass = float(RHO) * length * np.asarray(model.gram())
    mass[0, 0] += float(end_mass)
    return float(np.linalg.cond(mass))


def main():
    rows = []
    for length in LENGTHS:
        for m in ORDERS:
            row = dict(length_m=length, order=m)
            for end_mass, tag in ((END_MASS, "with_end_mass"), (Fraction(0), "tether_only")):
                row[f"monomial_{tag}"] = kappa_exact(monomial_mass(m, length, False, end_mass))
                row[f"scaled_monomial_{tag}"] = kappa_exact(monomial_mass(m, length, True, end_mass))
                row[f"legendre_{tag}"] = legendre_mass(m, length, end_mass)
            rows.append(row)
    print(f"ρ = {float(RHO)} kg/m, M = {float(END_MASS)} kg; κ₂ of the mass matrix "
          "(with end mass | tether only ∫u_i u_j ds)")
    print(f"{'L [m]':>7} {'m':>2} | {'(s−ξ)^i':>9} {'σ^i':>9} {'Legendre':>9} | {'(s−ξ)^i':>9} {'σ^i':>9} "
          f"{'Legendre':>9}")
    for r in rows:
        print(f"{r['length_m']:>7} {r['order']:>2} | {r['monomial_with_end_mass']:9.2e} "
              f"{r['scaled_monomial_with_end_mass']:9.2e} {r['legendre_with_end_mass']:9.2e} | "
              f"{r['monomial_tether_only']:9.2e} {r['scaled_monomial_tether_only']:9.2e} "
              f"{r['legendre_tether_only']:9.2e}")
    out = Path(__file__).parent / "results" / "ritz_conditioning.json"
    out.write_text(json.dumps(dict(density_kg_per_m=float(RHO), end_mass_kg=float(END_MASS), rows=rows), indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
