"""The Ritz model (seed §2.2) against closed forms (docs/references.md §3–§5), its own energy balance, the bead model, and
finite differences.

The Ritz basis spans polynomials of degree ≤ m in the natural coordinate, so on smooth solutions (the static
Hooke profile z = A sin ks, the axial modes, a straight librating line) its error falls faster than any power of
1/m (spectral convergence); the tolerances below are set from the errors measured at the order used, with the
measured values quoted.

Compiles are shared: every fixed-length run uses `Ritz(3)` with `N_SAVES` save times and a Kelvin–Voigt law
(α = 0 for the undamped checks), so they reuse one compiled solve.
"""

import equinox as eqx
import numpy as np
import pytest

import jtether as jt
from helpers import (IN_PLANE_PERIOD, KAPPA, OMEGA, ORBIT, OUT_OF_PLANE_PERIOD, THETA_STAR, assert_gradient_matches,
                     axial_beta, check_case, exact_hooke, exponential_deployment, exponential_deployment_t1,
                     eigenvalues_with_roundoff, hanging_line, jacobian, libration_scene, zero_crossing_period)

N_SAVES = 401
RITZ = jt.Ritz(3)


# -- inputs ------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs, match", [
    (dict(order=0), "order must be an integer ≥ 1"),
    (dict(order=2.0), "order must be an integer ≥ 1"),
    (dict(order=3, n_quad=3), "n_quad must be an integer ≥ order"),
    (dict(order=3, n_samples=0), "n_samples must be an integer ≥ 1"),
])
def test_bad_arguments_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jt.Ritz(**kwargs)


def test_spec_round_trip_and_bad_specs():
    assert jt.model_from_spec("ritz:4") == jt.Ritz(4)
    assert jt.Ritz(4).spec == "ritz:4"
    for spec in ("ritz", "ritz:x", "ritz:0"):
        with pytest.raises(ValueError, match="order"):
            jt.model_from_spec(spec)


def test_scenes_it_cannot_represent_raise_before_compiling():
    base = libration_scene()
    nodes = jt.ExplicitNodes(np.array([[0.0, 0.0, 1000.0], [0.0, 0.0, 0.0]]), np.zeros((2, 3)))
    explicit = jt.Scene(base.field, base.tether, base.end_body, initial=nodes)
    with pytest.raises(ValueError, match="no nodes"):
        jt.simulate(explicit, "ritz:3", t1=1.0)
    massless = jt.Scene(base.field, jt.Tether(1000.0, 0.0, 1e4, jt.Hooke()), base.end_body)
    with pytest.raises(ValueError, match="density must be > 0"):
        jt.simulate(massless, "ritz:3", t1=1.0)


# -- statics and axial vibration (docs/references.md §4, §5) ------------------------------------------------------------


def static_errors(model):
    """Relative errors of the Ritz equilibrium's end height and of its tension at 50 points along the line, on
    the docs/references.md §4 check case (ω = L = ρ = M = 1, EA = 30, strains ~0.1)."""
    scene = check_case()
    nodes = eqx.filter_jit(lambda sc: model.observe(0.0, model.initial_state(sc), sc))(scene)
    s_mid = 1.0 - (np.arange(model.n_samples) + 0.5) / model.n_samples
    z_exact, _ = exact_hooke(1.0)
    _, tension_exact = exact_hooke(s_mid)
    return (abs(float(nodes.positions[0, 2]) / z_exact - 1),
            float(np.max(np.abs(np.asarray(nodes.tensions) / tension_exact - 1))))


# Measured static errors (orders 1..6): tension 3.2e-1, 7.7e-2, 4.2e-4, 4.8e-5, 1.3e-7, 9.2e-9; end height 2.6e-4,
# 1.6e-5, 3.0e-10, 4.6e-12, ~1e-16. Odd and even Taylor terms of sin ks enter alternately, so the factor gained per
# order alternates (4–370). The bead model needs N = 50 for 1e-3.


def test_static_tension_profile_at_orders_3_and_6():
    t3, t6 = static_errors(jt.Ritz(3, n_samples=50)), static_errors(jt.Ritz(6, n_samples=50))
    assert t3[1] < 1e-3 and t3[0] < 1e-9, t3
    assert t6[1] < 1e-7 and t6[0] < 1e-12, t6


@pytest.mark.slow
def test_static_error_falls_with_every_order():
    # Each order must cut the tension error by > 3 (measured factors 4–370).
    errors = np.array([static_errors(jt.Ritz(m, n_samples=50)) for m in range(1, 7)])
    assert np.all(errors[:-1, 1] / errors[1:, 1] > 3.0), errors
    assert np.all(errors[:-2, 0] > errors[1:-1, 0]), errors  # end height, until it reaches round-off at m = 6


def test_quadrature_order_is_converged():
    # The default 2m + 2 Gauss points against twice as many: the tension integrand (through 1/|r_σ|) is analytic
    # on the taut line, so the difference must be at round-off, far below the discretisation error (4e-4). The
    # bound is what the static Newton solve's stopping tolerance (1e-13 of the scaled state, jtether/_models/
    # _ritz.py) allows in the tension at strains ~0.1: ~1e-12 relative. Measured: 7.5e-15.
    m = 3
    _, t_default = static_errors(jt.Ritz(m, n_samples=50))
    _, t_fine = static_errors(jt.Ritz(m, n_quad=4 * m + 4, n_samples=50))
    assert abs(t_default - t_fine) < 1e-12, (t_default, t_fine)


def axial_frequencies(model, rho_L_over_M):
    """Axial eigenvalues of the Ritz tether hanging in uniform gravity, from the Jacobian of its own vector field
    at its equilibrium (the z-motion decouples; see tests/test_static.py)."""
    scene, c_over_L = hanging_line(rho_L_over_M)
    jac = jacobian(model, scene)
    m = model.order
    idx = np.concatenate([np.arange(2, 3 * m, 3), 3 * m + np.arange(2, 3 * m, 3)])  # z of q and of p
    eig, roundoff = eigenvalues_with_roundoff(jac[np.ix_(idx, idx)])
    up = eig.imag > 0
    order = np.argsort(eig.imag[up])
    return eig[up][order], c_over_L, roundoff[up][order]


# Rayleigh–Ritz: the discrete frequency is an upper bound that falls with the order. Measured relative errors for
# ρL/M = 1, orders 1..5: 6.6e-3, 3.8e-4, 4.4e-7, 6.1e-9, 2.4e-12.
BETA_1 = axial_beta(1.0)


def axial_error(m):
    """Relative error of the first axial frequency, and the round-off bound of that relative error."""
    eig, c_over_L, roundoff = axial_frequencies(jt.Ritz(m), 1.0)
    exact = BETA_1 * c_over_L
    return eig[0].imag / exact - 1, roundoff[0] / exact


def test_first_axial_frequency_from_the_jacobian():
    # From above (Rayleigh–Ritz), to the eigenvalue's round-off (helpers.eigenvalues_with_roundoff: 8.6e-15 and
    # 1.7e-14 relative at orders 3 and 5, against errors of 4.4e-7 and 2.4e-12; without geev's balancing the bound
    # would be 2e-11, ‖J‖ ~ 7e4 s⁻¹ from the high Ritz modes against |λ₁| = 8.6 s⁻¹).
    (e3, r3), (e5, r5) = axial_error(3), axial_error(5)
    assert r3 < 1e-3 * e3 and 0 < e3 < 1e-6 and -r5 < e5 < 1e-10 and e5 < e3, (e3, e5, r5)


@pytest.mark.slow
def test_axial_frequency_falls_from_above_with_every_order():
    errors, roundoff = np.array([axial_error(m) for m in range(1, 6)]).T
    assert np.all(errors > -roundoff) and np.all(np.diff(errors) < 0), (errors, roundoff)


# -- libration and energy (docs/references.md §2, §3) -------------------------------------------------------------------


@pytest.mark.parametrize("angle", ["theta", "phi"])
def test_small_amplitude_libration_frequencies(angle):
    # As for the bead model (tests/test_libration.py): 1° gives a nonlinear shift sin²(1°)/4 = 8e-5 and the axial
    # coupling ~4e-5; the Ritz discretisation adds nothing visible (ρL/M = 1e-3). Measured: 1.0e-4 in plane.
    scene = libration_scene(**{f"{angle}_deg": 1.0})
    period = IN_PLANE_PERIOD if angle == "theta" else OUT_OF_PLANE_PERIOD
    traj = jt.simulate(scene, RITZ, t1=2.2 * period, n_saves=N_SAVES, solver="kvaerno5", rtol=1e-8, atol=1e-8)
    measured = zero_crossing_period(traj.t, getattr(traj, angle))
    assert abs(measured / period - 1) < 1e-3


def test_jacobi_energy_conserved_without_damping():
    # Fixed length: the material velocity lies in the test space, so the Galerkin equations conserve the discrete
    # Jacobi energy exactly; drift measures the integrator (rtol 1e-11). Kelvin–Voigt with α = 0 is Hooke while
    # taut (and shares the compiled solve); the line stays taut. The solver is pinned: the test is about the
    # Galerkin equations, and 'auto' would now pick rk4 (undamped, ratio 5.7e3), whose own compile of the Ritz
    # field costs ~35 s here against ~1 s for this run sharing the Kvaerno5 executable of the damped test below.
    scene = libration_scene(theta_deg=5.0, EA=1e2, alpha=0.0)
    traj = jt.simulate(scene, RITZ, t1=ORBIT, n_saves=N_SAVES, solver="kvaerno5", rtol=1e-11, atol=1e-11)
    assert float(np.min(np.asarray(traj.tensions))) > 0.0
    energy = np.asarray(traj.energy)
    drift = np.max(np.abs(energy - energy[0])) / abs(energy[0])
    assert drift < 1e-8, drift
    assert np.max(np.abs(np.asarray(traj.dissipated))) < 1e-20 * abs(energy[0])  # α = 0: round-off only


def test_energy_budget_closes_with_damping():
    # Kelvin–Voigt α = 20 s: the Jacobi energy lost equals the integrated damping power (a state of the model).
    scene = libration_scene(theta_deg=20.0, EA=1e2, alpha=20.0)
    traj = jt.simulate(scene, RITZ, t1=ORBIT, n_saves=N_SAVES, rtol=1e-10, atol=1e-10)
    energy, dissipated = np.asarray(traj.energy), np.asarray(traj.dissipated)
    scale = abs(energy[0])
    loss = (energy[0] - energy[-1]) / scale
    budget = np.max(np.abs(energy + dissipated - energy[0])) / scale
    assert loss > 1e-5, loss
    assert budget < 1e-3 * loss and budget < 1e-8, (budget, loss)


# -- cross-model agreement, station keeping ---------------------------------------------------------------------


def heavy_tether_scene():
    # ρL/M = 1, so the tether's own inertia shapes the motion (with ρL/M = 1e-3 every model is a dumbbell).
    return libration_scene(theta_deg=10.0, density=0.1)


@pytest.mark.slow
def test_station_keeping_agrees_with_bead_model():
    # One orbit, 10° libration, ρL/M = 1. The bead model converges at second order in 1/N; if it converges to the
    # Ritz solution, |bead:20 − ritz| ≈ |bead:10 − ritz|/4, and since the Ritz error is spectral (ritz:3 vs
    # ritz:6: 3.8e-6 m and 8e-7 in tension, against 2.4e-5 m and 2.1e-4 for bead:20) the remaining difference is
    # the bead's own. Checked: the ratio of the bead:10 and bead:20 differences from ritz:3 lies in [3, 5] for both
    # end-body position and platform tension, and bead:20 is within 5e-4 of the Ritz platform tension and 1e-7 L
    # of its end-body position (measured 2.1e-4 and 2.4e-5 m). Ritz n_samples = N puts its segment midpoints where
    # the bead's segments are, so the tensions compared are those of the platform-side segment (the Ritz N at its
    # midpoint; the bead's platform tension is that segment's own, N(σ = 0) only to O(ℓ)). (bead:40 costs ~8×
    # bead:20 per implicit step: see experiments/ritz_vs_bead.py.)
    scene = heavy_tether_scene()
    kw = dict(t1=ORBIT, n_saves=201, rtol=1e-9, atol=1e-9)
    diffs = {}
    for n in (10, 20):
        ritz = jt.simulate(scene, jt.Ritz(3, n_samples=n), **kw)
        bead = jt.simulate(scene, jt.Bead(n), **kw)
        position = np.max(np.linalg.norm(np.asarray(bead.end_position - ritz.end_position), axis=-1))
        tension = np.max(np.abs(np.asarray(bead.tensions[:, -1] / ritz.tensions[:, -1]) - 1))
        diffs[n] = (position, tension)
    ratios = np.array(diffs[10]) / np.array(diffs[20])
    assert np.all((ratios > 3.0) & (ratios < 5.0)), (diffs, ratios)
    assert diffs[20][0] < 1e-7 * float(scene.tether.length) and diffs[20][1] < 5e-4, diffs


# -- deployment -------------------------------------------------------------------------------------------------


def deployment_scene():
    # Light and stiff, heavy end mass (ρL/M ≤ 2e-3), 500 m → 2 km at L̇/L = 0.3ω, started at the dumbbell's
    # steady angle.
    return exponential_deployment(500.0)


DEPLOY_T1 = exponential_deployment_t1(500.0)  # just before the kink where the deployment stops
DEPLOY_TOL = dict(rtol=1e-7, atol=1e-7)


@pytest.fixture(scope="module")
def deployment_run():
    return jt.simulate(deployment_scene(), RITZ, t1=DEPLOY_T1, n_saves=101, **DEPLOY_TOL)


def test_deployment_holds_the_dumbbell_steady_angle(deployment_run):
    # sin 2θ* = 4κ/(3ω) for the massless rigid dumbbell; the tether mass changes the angle by a relative amount
    # of order ρL/M ≤ 2e-3, i.e. ≤ 4e-4 rad. Measured: 7.6e-5 rad (the same, to 4e-7, as bead:10), at rtol 1e-9
    # as at 1e-7.
    ritz = deployment_run
    assert np.allclose(np.asarray(ritz.length)[-1], 2000.0, rtol=1e-2)
    assert np.max(np.abs(np.asarray(ritz.theta) - THETA_STAR)) < 2e-3 * THETA_STAR


@pytest.mark.slow
def test_deployment_agrees_with_bead_model(deployment_run):
    # bead:10 (ℓ = 200 m) lumps the tether mass with a second-order error ~(ℓ/L)² on a tether-mass effect of
    # relative size ρL/M ≤ 2e-3: ~1e-4 × 2e-3 ≈ 2e-7 rad and ~2e-5 L_max = 4 cm in end position. The platform
    # tensions are read at different points (bead: mid deployer segment, η/2 ∈ [40, 140] m; Ritz: σ = 1/40),
    # and the tension varies by less than ρL/M ≈ 2e-3 along the whole line: tolerance 1e-3.
    # Measured: 3.6e-6 rad, 3.2 mm, 3e-5.
    ritz = deployment_run
    bead = jt.simulate(deployment_scene(), "bead:10", t1=DEPLOY_T1, n_saves=101, **DEPLOY_TOL)
    assert np.max(np.abs(np.asarray(ritz.theta - bead.theta))) < 2e-5
    assert np.max(np.linalg.norm(np.asarray(ritz.end_position - bead.end_position), axis=-1)) < 0.04
    assert np.max(np.abs(np.asarray(ritz.tension_platform / bead.tension_platform) - 1)) < 1e-3


def test_deployment_energy_budget(deployment_run):
    # E(t) − E(0) + dissipated − deployer work = 0. The material velocity v = r_t + c r_σ lies in the basis plus
    # the exit's test function ψ = 1 − σ, for which the Galerkin equations and the exit force (the weak form's
    # reaction, docs/ritz.md §4) hold together, so the budget is exact up to the integrator (rtol 1e-7 on states
    # scaled by L0 and M(L0/T)²). Measured: 1.7e-11 of max |E| (2.5e-5 with the exit force read from the curve's
    # slope); the deployer work itself is ~|E|, so the check bites.
    ritz = deployment_run
    energy, work, lost = (np.asarray(a) for a in (ritz.energy, ritz.deployer_work, ritz.dissipated))
    scale = np.max(np.abs(energy))
    assert np.max(np.abs(work)) > 0.5 * scale
    assert np.max(np.abs(energy - energy[0] + lost - work)) < 1e-8 * scale


# -- gradients --------------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_gradient_matches_finite_differences_on_deployment():
    # d(final in-plane angle)/d(κ, θ0) through the deployment solve, against central differences (step 1e-4
    # relative). At rtol = atol = 1e-9 the solver noise in the difference is ~1e-9/1e-4 = 1e-5, below the 1e-4
    # asked (the reverse-mode gradient through Kvaerno5 was trusted at rtol ≥ 1e-9 in tests/test_gradients.py).
    def final_theta(p):
        scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(500.0, 1e-4, 1e4, jt.KelvinVoigt(1.0)), jt.EndBody(100.0),
                         initial=jt.Equilibrium(p[1]), deployer=jt.Exponential(p[0], 2000.0))
        traj = jt.simulate(scene, RITZ, solver="kvaerno5", t1=2000.0, n_saves=3, rtol=1e-9, atol=1e-9,
                           max_steps=8192)
        return traj.theta[-1]

    assert_gradient_matches(final_theta, np.array([KAPPA, 0.1]), elementwise=True)
