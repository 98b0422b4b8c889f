"""Static equilibrium and axial vibration of the bead model against closed forms (docs/references.md §4, §5)."""

import jax.numpy as jnp
import numpy as np
import pytest

import jtether as jt
from helpers import axial_beta, check_case, convergence_order, exact_hooke, hanging_line, jacobian

# docs/references.md §4 check case (helpers.check_case): ω = L = ρ = M = 1, EA = 30.
CHECK = dict(z_end=1.15414494, T_platform=5.20822476, T_end=3.46243481)


def bead_static_errors(n):
    """Relative errors of the bead model's static end position and segment tensions (at segment midpoints)."""
    model = jt.Bead(n)
    scene = check_case()
    z = np.asarray(model.vertical_equilibrium(scene))
    r = jnp.zeros((n + 1, 3)).at[:, 2].set(z)
    tensions = np.asarray(model.observe(0.0, (r[:-1], jnp.zeros((n, 3))), scene).tensions)
    ell = 1.0 / n
    s_mid = 1.0 - (np.arange(n) + 0.5) * ell  # segment k spans s ∈ [1 − (k+1)ℓ, 1 − kℓ]
    _, T_exact = exact_hooke(s_mid)
    z_exact, _ = exact_hooke(1.0)
    return abs(z[0] / z_exact - 1), np.max(np.abs(tensions / T_exact - 1))


def test_reference_check_case_is_what_we_think():
    z, T = exact_hooke(np.array([0.0, 1.0]))
    assert np.allclose([z[1], T[0], T[1]], [CHECK["z_end"], CHECK["T_platform"], CHECK["T_end"]], rtol=1e-8)


def test_bead_static_tension_profile_n50():
    z_err, t_err = bead_static_errors(50)
    assert z_err < 1e-3 and t_err < 1e-3, (z_err, t_err)


def test_bead_static_error_is_second_order():
    # Lumping ρℓ at each bead is a midpoint rule on the tension ODE: errors fall as ℓ². Four refinements: the fitted
    # order within 0.1 of 2 and no refinement off the fitted line by more than 0.05 in log₂ (the next term, O(ℓ⁴),
    # is (1/8)² ≈ 2 % of the leading one at the coarsest: 0.02 in log₂). Measured: 2.0002 and 1.980 (end height,
    # tension), residuals 1e-4 and 7e-3; pairwise orders 1.97–2.00.
    sizes = (8, 16, 32, 64)
    errors = np.array([bead_static_errors(n) for n in sizes])
    for e in errors.T:
        order, residual = convergence_order(sizes, e)
        assert 1.9 < order < 2.1 and residual < 0.05, (order, residual, e)
    orders = np.log2(errors[:-1] / errors[1:])
    assert np.all((orders > 1.8) & (orders < 2.2)), orders


def test_equilibrium_run_stays_at_rest():
    # The initial condition solves the discretised model's own statics, so an undisturbed run moves only by the
    # solver's error: node displacement must stay at the tolerance level (1e-10 of L), not the ~1e-1 of a
    # continuum-equilibrium start.
    scene = check_case(jt.KelvinVoigt(0.01))
    traj = jt.simulate(scene, "bead:8", t1=2.0, n_saves=11, rtol=1e-10, atol=1e-10)
    drift = np.max(np.abs(np.asarray(traj.positions - traj.positions[0])))
    assert drift < 1e-8, drift


def _axial_frequencies(n, rho_L_over_M, damping=0.0):
    """Axial eigenfrequencies of the bead chain hanging in uniform gravity, from the Jacobian of its own vector
    field at the equilibrium: gravity is uniform, so the z-motion decouples and obeys the taut-rod equation
    exactly (the linear law's stiffness does not depend on the pretension)."""
    scene, c_over_L = hanging_line(rho_L_over_M, damping)
    jac = jacobian(jt.Bead(n), scene)
    # z rows/cols of positions and velocities only.
    idx = np.concatenate([np.arange(2, 3 * n, 3), 3 * n + np.arange(2, 3 * n, 3)])
    eig = np.linalg.eigvals(jac[np.ix_(idx, idx)])
    eig = eig[eig.imag > 0]
    order = np.argsort(eig.imag)
    return eig[order], c_over_L


@pytest.mark.parametrize("rho_L_over_M", [1.0, 0.1])
def test_first_axial_frequency(rho_L_over_M):
    beta = axial_beta(rho_L_over_M)
    # The scaled state (q = r/L, p = vT/L) is a similarity transform: eigenvalues stay in rad/s.
    eig, c_over_L = _axial_frequencies(20, rho_L_over_M)
    assert abs(eig[0].imag / (beta * c_over_L) - 1) < 5e-3


def test_kelvin_voigt_modal_damping():
    # T = EA(ε + αε̇) keeps the mode shapes and gives ζ_n = αΩ_n/2 (docs/references.md §5, with C = EAα).
    alpha = 1e-3
    eig, c_over_L = _axial_frequencies(20, 1.0, damping=alpha)
    omega_n = np.abs(eig[0])
    zeta = -eig[0].real / omega_n
    assert abs(zeta / (alpha * omega_n / 2) - 1) < 1e-6


def test_axial_frequency_error_is_second_order():
    # Four refinements; measured errors 2.1e-3 … 3.3e-5, fitted order 1.9992, residual 6e-4 in log₂, pairwise
    # orders 1.998–1.9999.
    beta = axial_beta(1.0)
    sizes = (5, 10, 20, 40)
    errors = []
    for n in sizes:
        eig, c_over_L = _axial_frequencies(n, 1.0)
        errors.append(abs(eig[0].imag / (beta * c_over_L) - 1))
    order, residual = convergence_order(sizes, errors)
    assert 1.95 < order < 2.05 and residual < 0.02, (order, residual, errors)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 1.9) & (orders < 2.1)), orders
