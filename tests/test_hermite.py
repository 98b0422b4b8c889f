"""The Hermite-cubic finite-element model (seed §2.5, `hermite:n`) against closed forms (docs/references.md §3–§5),
its own energy balance, and the Ritz model, which is the same Galerkin weak form in another basis (docs/hermite.md).

On smooth solutions cubic elements converge algebraically: positions as h⁴, the tension (a derivative) as h³, and
the nodal values faster (superconvergence). The tolerances below are set from those rates and the measured values
they quote.

Compiles are shared: the fixed-length runs use `Hermite(2)` with `N_SAVES` save times, Kvaerno5 and a Kelvin–Voigt
law (α = 0 for the undamped check).
"""

from types import SimpleNamespace

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import pytest

import jtether as jt
from jtether._newton import StageNewton
from jtether.cli import summary_lines
from helpers import (IN_PLANE_PERIOD, KAPPA, OMEGA, ORBIT, THETA_STAR, assert_gradient_matches, axial_beta,
                     check_case, convergence_order, eigenvalues_with_roundoff, exact_hooke, exponential_deployment, exponential_deployment_t1,
                     hanging_line, jacobian, libration_scene, zero_crossing_period)

N_SAVES = 401
HERMITE = jt.Hermite(2)


# -- inputs and the basis -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs, match", [
    (dict(elements=0), "elements must be an integer ≥ 1"),
    (dict(elements=2.0), "elements must be an integer ≥ 1"),
    (dict(elements=3, n_gauss=3), "n_gauss must be an integer ≥ 4"),
    (dict(elements=3, n_samples=0), "n_samples must be an integer ≥ 1"),
])
def test_bad_arguments_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jt.Hermite(**kwargs)


def test_spec_round_trip_and_bad_specs():
    assert jt.model_from_spec("hermite:4") == jt.Hermite(4) and jt.Hermite(4).spec == "hermite:4"
    assert jt.Hermite(3).n_samples == 21 and jt.Hermite(25).n_samples == 25  # every node is a row of `observe`
    for spec in ("hermite", "hermite:x", "hermite:0"):
        with pytest.raises(ValueError, match="hermite:n"):
            jt.model_from_spec(spec)


def test_scenes_it_cannot_represent_raise_before_compiling():
    base = libration_scene()
    # A free platform stores the tether it pays out: here 15 kg, more than the platform's 10.
    with pytest.raises(ValueError, match="platform.mass = 10 kg .* must exceed the 15 kg"):
        jt.simulate(free_platform_deployment(platform_mass=10.0), "hermite:2", t1=1.0)
    for spec in ("bead:4", "strain:4"):  # the chains pay out from the origin
        with pytest.raises(ValueError, match="deployment from a free platform .* needs 'hermite:n' or 'ritz:m'"):
            jt.simulate(free_platform_deployment(), spec, t1=1.0)
    # auto: the chains cannot, so a taut deployment from a free platform gets the fixed platform's hermite:n
    # (tests/test_default_model.py: an uncovered one hermite:4 with a warning).
    choice = jt.default_model(free_platform_deployment(), t1=1.0)
    assert choice == jt.default_model(free_platform_deployment(fixed=True), t1=1.0) and choice.spec.startswith("hermite")
    massless = jt.Scene(base.field, jt.Tether(1000.0, 0.0, 1e4, jt.Hooke()), base.end_body)
    with pytest.raises(ValueError, match="density must be > 0"):
        jt.simulate(massless, "hermite:2", t1=1.0)


def test_basis_is_c1_cubic_hermite():
    # Values, slopes and the line r = σ: φ_i(0) = 0 (the deployer), φ_i(1) = δ_i1 (the end body), the straight line
    # reproduced exactly, and value and slope continuous across every node (second derivatives jump there).
    model = jt.Hermite(4)
    nodes = np.arange(1, 4) / 4
    left, right = (model.basis(nodes + d) for d in (-1e-12, 1e-12))  # jumps ≤ 2e-12 × the next derivative (≤ 6n²)
    assert np.max(np.abs(left[0] - right[0])) < 1e-10 and np.max(np.abs(left[1] - right[1])) < 1e-9
    assert np.max(np.abs(left[2] - right[2])) > 1.0
    phi, dphi, _ = model.basis(np.array([0.0, 1.0]))
    assert np.all(phi[0] == 0.0) and np.array_equal(phi[1], np.eye(model.size)[0])
    sigma = np.linspace(0.0, 1.0, 37)
    phi, dphi, ddphi = model.basis(sigma)
    line = model.line_coefficients()
    assert np.allclose(phi @ line, sigma, atol=1e-15) and np.allclose(dphi @ line, 1.0, atol=1e-14)
    assert np.allclose(ddphi @ line, 0.0, atol=1e-12)
    # The mass matrix couples each node with its neighbours only (unknowns ordered from the end body, two a node).
    gram = np.asarray(model.gram())
    band = np.abs(np.subtract.outer(np.arange(model.size), np.arange(model.size))) > 3
    assert np.all(gram[band] == 0.0)


def test_one_element_is_the_cubic_ritz_model():
    # hermite:1 and ritz:3 span the same space (cubics with r(0) = 0), so their Galerkin systems are one system in
    # two bases: with q_H = B q_R (B the change of basis, φ_R = φ_H B), dq_H/dt = B dq_R/dt to round-off, on a
    # deploying line (ℓ̇ ≠ 0, ℓ̈ ≠ 0: every transport term) with arbitrary velocities, and their energies, exit
    # powers and end tensions agree. The Ritz model is validated against closed forms in tests/test_ritz.py.
    hermite, ritz = jt.Hermite(1), jt.Ritz(3)
    sigma = np.linspace(0.0, 1.0, 9)
    change = np.linalg.lstsq(hermite.basis(sigma)[0], ritz.basis(sigma)[0], rcond=None)[0]
    assert np.allclose(hermite.basis(sigma)[0] @ change, ritz.basis(sigma)[0], atol=1e-14)
    scene = exponential_deployment(500.0)
    y = ritz.initial_state(scene)
    # 2 % of the deployed length (the state is in units of L_max): the line stays taut, where the two quadrature
    # rules would integrate a slack point's kink differently.
    perturbation = jax.random.normal(jax.random.PRNGKey(0), y[1].shape) * 0.02 * (500.0 / ritz.scales(scene)[0])
    y = (y[0] + 0.5 * perturbation[::-1], y[1] + perturbation, y[2] + 0.1)
    to_hermite = (jnp.asarray(change) @ y[0], jnp.asarray(change) @ y[1], y[2])
    t = 300.0
    dr, dh = ritz.vector_field(t, y, scene), hermite.vector_field(t, to_hermite, scene)
    for a, b in ((change @ np.asarray(dr[0]), dh[0]), (change @ np.asarray(dr[1]), dh[1]), (dr[2], dh[2])):
        assert np.allclose(a, np.asarray(b), rtol=1e-11, atol=1e-12 * np.max(np.abs(a))), (a, b)
    for name in ("energy", "end_tensions"):
        a, b = getattr(ritz, name)(t, y, scene), getattr(hermite, name)(t, to_hermite, scene)
        assert np.allclose(np.asarray(a), np.asarray(b), rtol=1e-12), (name, a, b)


# -- statics and axial vibration (docs/references.md §4, §5) ----------------------------------------------------------


def static_errors(n):
    """Errors of hermite:n's equilibrium on the docs/references.md §4 check case (ω = L = ρ = M = 1, EA = 30,
    strains ~0.1), over 16 points in every element: the largest height error [m], the end height's relative error,
    and the tension's largest relative error."""
    model = jt.Hermite(n)
    scene = check_case()
    y = model.initial_state(scene)
    q, qd = model._unscale(y, scene)
    sigma = ((np.arange(n)[:, None] + (np.arange(16) + 0.5) / 16) / n).ravel()
    points = model.at(q, qd, model._lengths(0.0, y, scene), scene, sigma)
    z_exact, tension_exact = exact_hooke(sigma)
    z_end, _ = exact_hooke(1.0)
    return (float(np.max(np.abs(np.asarray(points["r"][:, 2]) - z_exact))), abs(float(q[0, 2]) / z_end - 1),
            float(np.max(np.abs(np.asarray(points["tension"]) / tension_exact - 1))))


def test_static_solution_converges_as_h4():
    # Cubic elements: heights O(h⁴), tension O(h³) (one derivative), the end body (a node) superconvergent.
    # Measured over n = 4, 8, 16, 32: heights 3.6e-8, 2.8e-9, 2.0e-10, 1.4e-11 m (pairwise orders 3.66, 3.79,
    # 3.90, then 3.94 to n = 64: rising to 4 as the O(h⁵) term fades; fitted 3.79, residual 0.06), tension 1.0e-5 …
    # 2.4e-8 (orders 2.85, 2.93, 2.97, fitted 2.92), end height 2.1e-13 at n = 4 and 4e-15 at n = 8.
    sizes = (4, 8, 16, 32)
    heights, end, tension = np.array([static_errors(n) for n in sizes]).T
    order, residual = convergence_order(sizes, heights)
    assert 3.6 < order < 4.2 and residual < 0.1 and np.log2(heights[-2] / heights[-1]) > 3.85, (order, heights)
    order, residual = convergence_order(sizes, tension)
    assert 2.8 < order < 3.2 and residual < 0.1, (order, residual, tension)
    assert end[0] < 1e-12 and end[1] < 1e-13, end


def axial_error(n):
    """Relative error of hermite:n's first axial frequency (a line hanging in uniform gravity, ρL/M = 1, from the
    Jacobian of its own vector field), and that error's round-off bound."""
    model = jt.Hermite(n)
    scene, c_over_L = hanging_line(1.0)
    jac = jacobian(model, scene)
    z = np.arange(2, 3 * model.size, 3)  # z of q and of p: the axial motion decouples
    idx = np.concatenate([z, 3 * model.size + z])
    eig, roundoff = eigenvalues_with_roundoff(jac[np.ix_(idx, idx)])
    up = eig.imag > 0
    first = np.argmin(eig.imag[up])
    exact = axial_beta(1.0) * c_over_L
    return eig[up][first].imag / exact - 1, roundoff[up][first] / exact


def test_first_axial_frequency_from_above_at_rate_h6():
    # Rayleigh–Ritz: the discrete frequency bounds the exact one (β tan β = ρL/M) from above; for cubic elements
    # the eigenvalue error falls as h^(2·3) = h⁶. Measured: 4.4e-7 (n = 1, the cubic Ritz value of tests/
    # test_ritz.py), 1.3e-8, 3.1e-10 (n = 2, 4), 5.8e-12 (n = 8): factors 33, 43, 53, rising to 2⁶ = 64.
    errors = [axial_error(n) for n in (1, 2, 4)]
    (e1, _), (e2, _), (e4, r4) = errors
    assert r4 < 1e-2 * e4 and 0 < e4 < e2 < e1 < 1e-6, errors
    assert 30 < e1 / e2 < e2 / e4 < 64, errors


# -- libration and energy (docs/references.md §2, §3) -----------------------------------------------------------------


def test_small_amplitude_libration_frequency():
    # As for the bead and Ritz models: 1° gives a nonlinear shift sin²(1°)/4 = 8e-5 and the axial coupling ~4e-5
    # (ρL/M = 1e-3). Measured: 1.0e-4.
    traj = jt.simulate(libration_scene(theta_deg=1.0), HERMITE, t1=2.2 * IN_PLANE_PERIOD, n_saves=N_SAVES,
                       solver="kvaerno5", rtol=1e-8, atol=1e-8)
    assert abs(zero_crossing_period(traj.t, traj.theta) / IN_PLANE_PERIOD - 1) < 1e-3


@pytest.fixture(scope="module")
def undamped_libration():
    # 5° of libration on a soft line (EA = 100 N), Hooke while taut, one orbit: Kvaerno5 at rtol 1e-11.
    scene = libration_scene(theta_deg=5.0, EA=1e2, alpha=0.0)
    return scene, jt.simulate(scene, HERMITE, t1=ORBIT, n_saves=N_SAVES, solver="kvaerno5", rtol=1e-11, atol=1e-11)


def test_jacobi_energy_conserved_without_damping(undamped_libration):
    # Fixed length: the material velocity r_t lies in the test space, so the Galerkin equations conserve the
    # discrete Jacobi energy exactly and the drift measures the integrator (rtol 1e-11). Measured: 1.5e-11.
    _, traj = undamped_libration
    assert float(np.min(np.asarray(traj.tensions))) > 0.0
    energy = np.asarray(traj.energy)
    assert np.max(np.abs(energy - energy[0])) / abs(energy[0]) < 1e-8


def test_energy_budget_closes_with_damping():
    # Kelvin–Voigt α = 20 s: the Jacobi energy lost equals the integrated damping power (a state of the model).
    # Measured: loss 4.7e-4 of E, budget 1.3e-9 (rtol 1e-10).
    traj = jt.simulate(libration_scene(theta_deg=20.0, EA=1e2, alpha=20.0), HERMITE, t1=ORBIT, n_saves=N_SAVES,
                       solver="kvaerno5", rtol=1e-10, atol=1e-10)
    energy, dissipated = np.asarray(traj.energy), np.asarray(traj.dissipated)
    scale = abs(energy[0])
    loss = (energy[0] - energy[-1]) / scale
    budget = np.max(np.abs(energy + dissipated - energy[0])) / scale
    assert loss > 1e-5 and budget < 1e-3 * loss and budget < 1e-8, (budget, loss)


# -- deployment --------------------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_deployment_and_retrieval_close_the_energy_budget():
    # The budget E − E(0) + dissipated − deployer work, the Carnot term in the deployer work (docs/hermite.md §4),
    # with the exit force as the weak form's reaction, closes to the solver tolerance. Deployment 500 m → 2 km at
    # L̇/L = 0.3ω from the dumbbell's steady angle (tests/test_ritz.py's scene; the angle holds θ* to the
    # tether-mass effect, ρL/M ≤ 2e-3: ≤ 4e-4 rad, measured 7.65e-5 rad for every n, as ritz:3); retrieval
    # 2 km → 500 m at −0.3ω, ρL/M = 0.04 (tests/test_hybrid.py's scene). Measured: 4e-15 of max |E| (n = 2, 4) on the
    # deployment at rtol 1e-9, 3.2e-10 of the work on the retrieval at 1e-8 (with the exit force read from the
    # curve's slope the deployment's were 5.0e-6 and 7.8e-7). Slow: 15–40 s a run.
    from test_hybrid import RETRIEVAL_T1, retrieval_scene

    scene, t1 = exponential_deployment(500.0), exponential_deployment_t1(500.0)
    for n in (2, 4):
        traj = jt.simulate(scene, jt.Hermite(n), t1=t1, n_saves=101, solver="kvaerno5", rtol=1e-9, atol=1e-9)
        energy, work, lost = (np.asarray(a) for a in (traj.energy, traj.deployer_work, traj.dissipated))
        scale = np.max(np.abs(energy))
        assert np.max(np.abs(work)) > 0.5 * scale
        assert np.allclose(np.asarray(traj.length)[-1], 2000.0, rtol=1e-2)
        assert np.max(np.abs(np.asarray(traj.theta) - THETA_STAR)) < 2e-3 * THETA_STAR
        assert np.max(np.abs(energy - energy[0] + lost - work)) < 1e-9 * scale
    traj = jt.simulate(retrieval_scene(), HERMITE, t1=RETRIEVAL_T1, solver="kvaerno5", rtol=1e-8, atol=1e-8,
                       n_saves=41)
    energy, work, lost = (np.asarray(a) for a in (traj.energy, traj.deployer_work, traj.dissipated))
    assert np.max(np.abs(energy - energy[0] + lost - work)) < 1e-8 * np.max(np.abs(work))


def test_tolerances_are_fractions_of_the_longest_length():
    # One solve covers the changing length, its state scaled by L_max (docs/hermite.md §7): rtol = atol = tol bounds
    # the end body's error by ~tol of L_max, not of the initial 100 m, and a loose tolerance must not stall the
    # short start (the implicit stages' Newton iterations are held to atol at the initial length: with atol in
    # units of L_max, S2-taut at 1e-4 took 100 000 steps). Measured on 100 m → 2 km (hermite:2, Kvaerno5): 5.0e-6
    # of L_max in 146 steps at 1e-4, 1.2e-7 in 152 at 1e-6; with the Newton tolerance in units of L_max 793 and
    # 785 steps. The reference at 1e-8 (3 075 steps) is 5.9e-11 of L_max from one at 1e-9 (10 972 steps).
    scene, t1 = exponential_deployment(100.0), exponential_deployment_t1(100.0)
    assert float(HERMITE.scales(scene)[0]) == 2000.0

    def run(tol):
        return jt.simulate(scene, HERMITE, t1=t1, n_saves=41, solver="kvaerno5", rtol=tol, atol=tol)

    reference = np.asarray(run(1e-8).end_position)
    for tol in (1e-4, 1e-6):
        traj = run(tol)
        error = np.max(np.linalg.norm(np.asarray(traj.end_position) - reference, axis=-1)) / 2000.0
        assert error < tol and traj.stats["num_steps"] < 400, (tol, error, traj.stats["num_steps"])


# -- Newmark's method (seed 2.99–2.103) ---------------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs, match", [(dict(gamma=0.4), "gamma must be ≥ 1/2"),
                                           (dict(gamma=0.6, beta=0.25), "beta must be ≥")])
def test_newmark_rejects_unstable_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jt.Newmark(HERMITE.drift, **kwargs)


def test_newmark_is_second_order_at_fixed_step():
    # Average acceleration (γ = ½, β = ¼) at constant steps T/800 … T/6400 over one in-plane libration period T of
    # the 5° soft line (its axial mode, period ~200 s, needs T/800 ≈ 4 s steps to be in the asymptotic range), the
    # Newton solve converged to 1e-10; the end-body error against Kvaerno5 at rtol 1e-11 (the executable of
    # `undamped_libration`) falls as h². Measured: 5.2e-3, 1.3e-3, 3.2e-4, 8.1e-5 m, orders 1.995, 1.9996, 1.9999.
    scene = libration_scene(theta_deg=5.0, EA=1e2, alpha=0.0)
    reference = jt.simulate(scene, HERMITE, t1=IN_PLANE_PERIOD, n_saves=N_SAVES, solver="kvaerno5", rtol=1e-11,
                            atol=1e-11)
    newton = StageNewton(rtol=1e-10, atol=1e-10, linear_solver=lx.AutoLinearSolver(well_posed=None))
    solver = jt.Newmark(HERMITE.drift, root_finder=newton)
    y0 = HERMITE.initial_state(scene)

    @eqx.filter_jit
    def end_body(dt):
        sol = dfx.diffeqsolve(dfx.ODETerm(HERMITE.vector_field), solver, 0.0, IN_PLANE_PERIOD, dt, y0, args=scene,
                              stepsize_controller=dfx.ConstantStepSize(), saveat=dfx.SaveAt(t1=True),
                              max_steps=10000)
        return HERMITE.observe(IN_PLANE_PERIOD, jax.tree_util.tree_map(lambda a: a[-1], sol.ys), scene).positions[0]

    steps = (800, 1600, 3200, 6400)
    errors = [float(jnp.linalg.norm(end_body(IN_PLANE_PERIOD / k) - reference.end_position[-1])) for k in steps]
    order, residual = convergence_order(steps, errors)
    assert 1.95 < order < 2.05 and residual < 0.02, (order, errors)


def test_newmark_adapts_its_step(undamped_libration):
    # `solver="newmark"`: the step-size controller holds Newmark's position error estimate (Zienkiewicz–Xie) to
    # rtol; the global error of a second-order method under a local control falls as rtol^(2/3). Against the
    # Kvaerno5 run at rtol 1e-11 (one orbit): measured 3.5e-5 and 1.9e-6 of L at rtol 1e-8 and 1e-10 (a factor 18;
    # 21.5 expected), with 833 and 3200 steps, and the undamped Jacobi energy held to 3.5e-8 and 1.7e-9.
    scene, reference = undamped_libration
    errors, drifts = [], []
    for rtol in (1e-8, 1e-10):
        traj = jt.simulate(scene, HERMITE, t1=ORBIT, n_saves=N_SAVES, solver="newmark", rtol=rtol, atol=rtol)
        assert traj.settings["solver"] == "newmark"
        errors.append(np.max(np.linalg.norm(np.asarray(traj.end_position - reference.end_position), axis=-1)) / 1e3)
        energy = np.asarray(traj.energy)
        drifts.append(np.max(np.abs(energy - energy[0])) / abs(energy[0]))
    assert errors[1] < 1e-5 and 10 < errors[0] / errors[1] < 40, errors
    assert drifts[1] < 1e-8 and drifts[0] < 1e-6, drifts


def test_newmark_rejects_a_step_whose_newton_solve_fails():
    # S2-taut's first 300 s (hermite:2 paying out from 100 m at L̇/L = 0.3ω) at rtol 1e-7: some of Newmark's
    # Newton solves do not converge in their 10 iterations. Such a step is rejected and retried smaller (an
    # infinite error estimate); passing the failure on ended the run at t = 102 s. Measured: 27 steps, 3 rejected,
    # 1.6e-9 of L_max from Kvaerno5 at 1e-10; the energy budget closes to 2.6e-6 of max |E| (Newmark's energy
    # error is rtol^(2/3)-sized, 2e-5), the end body at d/L − 1 ∈ [1.4e-7, 4.8e-7] (taut, the strain's size).
    scene = jt.load_scene("examples/scenes/s2_taut.toml").scene
    traj = jt.simulate(scene, HERMITE, solver="newmark", t1=300.0, n_saves=11, rtol=1e-7, atol=1e-7)
    assert float(traj.t[-1]) == 300.0 and traj.stats["num_rejected_steps"] > 0
    energy, work = np.asarray(traj.energy), np.asarray(traj.deployer_work)
    budget = energy - energy[0] - (work - work[0]) + np.asarray(traj.dissipated)
    assert np.max(np.abs(budget)) < 1e-5 * np.max(np.abs(energy)), budget
    stretch = np.linalg.norm(np.asarray(traj.end_position), axis=-1) / np.asarray(traj.length) - 1.0
    assert np.all((stretch > 0.0) & (stretch < 1e-5)), stretch


def test_leapfrog_runs_the_elements_at_fixed_length(undamped_libration):
    # The drift split q̇ = p/T lets the fixed-step leapfrog (stability-bound step, second order) run the Galerkin
    # models. One orbit of the 5° soft-line libration against Kvaerno5 at rtol 1e-11: measured 1.33e-9 of L.
    scene, reference = undamped_libration
    traj = jt.simulate(scene, HERMITE, t1=ORBIT, n_saves=N_SAVES, solver="leapfrog", rtol=1e-8, atol=1e-8)
    assert traj.settings["solver"] == "leapfrog"
    error = np.max(np.linalg.norm(np.asarray(traj.end_position - reference.end_position), axis=-1)) / 1e3
    assert error < 1e-8, error


@pytest.mark.slow
@pytest.mark.parametrize("solver, retrieval", [("kvaerno5", False), ("newmark", False), ("kvaerno5", True)])
def test_gradient_through_a_deployment(solver, retrieval):
    # d(θ(1500 s))/d(κ, θ0) for hermite:2 paying out 500 m at L̇/L = κ (or reeling 2 km in at −κ): no remeshing,
    # the state smooth in the length. Reverse mode through Kvaerno5 (40 s) or Newmark (31 s: its Newton root
    # differentiated by the implicit function theorem) against central differences at rtol 1e-9. Measured: 3e-9
    # and 7e-9 relative (deployment); 3.0e-8 and 2.9e-10 (retrieval, Kvaerno5, 52 s).
    def final_theta(p):
        start, deployer = ((2000.0, jt.Exponential(-p[0], 500.0)) if retrieval
                           else (500.0, jt.Exponential(p[0], 2000.0)))
        scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(start, 1e-4, 1e4, jt.KelvinVoigt(1.0)), jt.EndBody(100.0),
                         initial=jt.Equilibrium(p[1]), deployer=deployer)
        return jt.simulate(scene, HERMITE, solver=solver, t1=1500.0, n_saves=3, rtol=1e-9, atol=1e-9,
                           max_steps=16384).theta[-1]

    assert_gradient_matches(final_theta, np.array([KAPPA, 0.1]), rtol=1e-6, elementwise=True)


# -- a deployment from a free platform (seed Eq. 2.81's δr̄(0) row; docs/hermite.md §8) -----------------------------------


PLATFORM_MASS = 300.0
FREE_DENSITY = 0.01  # 15 kg paid out: the platform and the end body feel the line


def free_platform_deployment(platform_mass=PLATFORM_MASS, fixed=False):
    """tests/helpers.py's exponential deployment (500 m → 2 km at L̇/L = κ) on a heavier line, ρ = 0.01 kg/m, from
    a free platform of `platform_mass` (with the tether it stores) or a fixed one."""
    scene = exponential_deployment(500.0)
    tether = jt.Tether(500.0, FREE_DENSITY, scene.tether.EA, scene.tether.law)
    platform = jt.Platform() if fixed else jt.Platform(False, platform_mass)
    return jt.Scene(scene.field, tether, scene.end_body, platform, scene.initial, scene.deployer)


def centre_of_mass(traj, platform_mass=PLATFORM_MASS):
    """The system's centre of mass [m] at every save: the deployed line's ρℓ∫r dσ by Simpson's rule on the sampled
    curve (exact: cubic on every element, with an even number of samples per element), the end body and the
    platform with what it stores, m_P − ρ(ℓ − ℓ0)."""
    r = np.asarray(traj.positions)[:, ::-1]  # σ = 0 (the platform) … 1 (the end body)
    n = r.shape[1] - 1
    weights = np.ones(n + 1)
    weights[1:-1:2], weights[2:-1:2] = 4.0, 2.0
    length = np.asarray(traj.length)
    line = FREE_DENSITY * length[:, None] * np.tensordot(r, weights / (3.0 * n), axes=([1], [0]))
    platform = platform_mass - FREE_DENSITY * (length - length[0])
    end = 100.0
    return (line + end * r[:, -1] + platform[:, None] * r[:, 0]) / (FREE_DENSITY * length + end + platform)[:, None]


def test_free_platform_deployment_keeps_the_centre_of_mass_on_the_orbit():
    # Linear momentum is exact in the semi-discrete system (the constant function is in the span with the
    # platform's, and the platform row carries the thrust −ρL̇u of the line it pays out), and the Hill field is
    # linear, so the centre of mass, started at the origin and at rest, stays there to the solver's error. Without
    # the thrust term it drifts 7e-3 of L_max (14 m) on this run. Measured: 8e-12 of L_max (rtol 1e-9) while the
    # platform climbs 540 m. The energy budget closes to the elements' own error, not to round-off (§8: the
    # transport velocity is not in the Hermite space): measured 5.4e-8 of max |E| at n = 2 (2.2e-9 at n = 4,
    # about h^4.6; the slow test below).
    scene = free_platform_deployment()
    traj = jt.simulate(scene, jt.Hermite(2, n_samples=20), t1=exponential_deployment_t1(500.0), n_saves=41,
                       solver="kvaerno5", rtol=1e-9, atol=1e-9)
    platform = np.asarray(traj.positions)[:, -1]
    assert np.linalg.norm(platform[-1] - platform[0]) > 300.0
    # The command line's summary says how far the platform went.
    line = next(line for line in summary_lines(traj, SimpleNamespace(scene=scene)) if line.startswith("platform"))
    assert f"{np.linalg.norm(platform[-1]):.6g} m at the end" in line, line
    assert np.max(np.linalg.norm(centre_of_mass(traj), axis=-1)) < 1e-9 * 2000.0
    energy, work, lost = (np.asarray(a) for a in (traj.energy, traj.deployer_work, traj.dissipated))
    scale = np.max(np.abs(energy))
    assert np.max(np.abs(work)) > 0.5 * scale
    assert np.max(np.abs(energy - energy[0] + lost - work)) < 2e-7 * scale


def test_deployer_reads_the_end_body_relative_to_a_free_platform():
    # The Hill field is affine in position and velocity, so moving the whole system by D at velocity V adds the same
    # acceleration f(D, V) − f(0, 0) to every point and leaves the motion relative to the platform as it was. The
    # deployer reads the end body relative to the platform (a rate controller with libration feedback, g₂ and g₃
    # ≠ 0), so L̈ is unchanged, and so are the damping and the deployer's power, which reads the line's speed
    # relative to the platform. One vector-field evaluation each, no solve: equal to round-off.
    controller = jt.LinearRateController([1.0, 2.0, -0.5, 0.3], 1500.0, min_length=100.0, max_length=3000.0,
                                         initial_rate=0.5)
    scene = free_platform_deployment()
    scene = jt.Scene(scene.field, scene.tether, scene.end_body, scene.platform, jt.Equilibrium(0.3), controller)
    model = jt.Hermite(2)
    q, p, energies, lengths = model.initial_state(scene)
    p = p + 1e-3 * np.sin(np.arange(p.size)).reshape(p.shape)  # strain rates and a libration rate ≠ 0
    length_scale, time = model.scales(scene)
    sigma = np.linspace(0.0, 1.0, 7)
    constant = np.linalg.lstsq(model.tables(sigma, q.shape[0])[0], np.ones(7), rcond=None)[0][:, None]
    shift, boost = np.array([30.0, -20.0, 50.0]), np.array([0.02, 0.01, -0.03])
    moved = (q + constant * shift / length_scale, p + constant * boost * time / length_scale, energies, lengths)
    before, after = (model.vector_field(0.0, y, scene) for y in ((q, p, energies, lengths), moved))
    uniform = scene.field.acceleration(0.0, shift[None], boost[None])[0] * time / length_scale  # d/dt of q̇T/L_s
    np.testing.assert_allclose(after[1], before[1] + constant * uniform, atol=1e-12 * np.max(np.abs(before[1])))
    np.testing.assert_allclose(after[3], before[3], rtol=1e-12)  # (L̇, L̈): the deployer's reading
    np.testing.assert_allclose(after[2], before[2], rtol=1e-10)  # damping loss and deployer power
    assert abs(float(before[3][1])) > 1e-3 * abs(float(before[3][0]))  # the controller acts


@pytest.mark.slow
def test_free_platform_budget_converges_and_a_heavy_platform_is_a_fixed_one():
    # (a) The energy budget's error is the elements' (R(v − Πv), docs/hermite.md §8): it falls faster than h⁴ from
    # n = 2 to 4 (measured 5.4e-8 → 2.2e-9 of max |E|), while ritz:3, whose space holds the transport velocity,
    # closes it to the solver's error. (b) A platform of 1e7 kg runs as the fixed one: the end body relative to the
    # platform agrees to the platform's share of the motion, (ρL + M)/m_P ≈ 1.2e-5 of L_max. Measured at rtol 1e-10:
    # 5.5e-8, 2.3e-9 (hermite:2, 4), 2.0e-11 (ritz:3); 2.6e-4 m against the bound's 0.024 m. Slow: 7 runs, 2 min.
    t1 = exponential_deployment_t1(500.0)

    def budget(model, platform_mass=PLATFORM_MASS):
        traj = jt.simulate(free_platform_deployment(platform_mass), model, t1=t1, n_saves=41, solver="kvaerno5",
                           rtol=1e-10, atol=1e-10)
        energy, work, lost = (np.asarray(a) for a in (traj.energy, traj.deployer_work, traj.dissipated))
        return np.max(np.abs(energy - energy[0] + lost - work)) / np.max(np.abs(energy)), traj

    coarse, fine = budget(jt.Hermite(2))[0], budget(jt.Hermite(4))[0]
    assert fine < coarse / 16.0 and fine < 1e-8, (coarse, fine)
    assert budget(jt.Ritz(3))[0] < 1e-9
    # (c) With thrust on the platform and on the end body, in an eccentric orbit (e = 0.02), the forces' work and
    # the changing field's power enter the budget too: ritz:3 closes it to the integrator's error (measured
    # 1.3e-11 of max |E|; the forces' work 1.4e-2 of it).
    scene = free_platform_deployment()
    forced = jt.Scene(jt.HillFrame(OMEGA, eccentricity=0.02), scene.tether,
                      jt.EndBody(100.0, force=jt.ConstantForce(np.array([0.0, 0.0, 2e-3]))),
                      jt.Platform(False, PLATFORM_MASS, force=jt.ConstantForce(np.array([1e-3, 0.0, -3e-3]))),
                      scene.initial, scene.deployer)
    traj = jt.simulate(forced, jt.Ritz(3), t1=t1, n_saves=41, solver="kvaerno5", rtol=1e-10, atol=1e-10)
    energy, balance = np.asarray(traj.energy), np.asarray(traj.budget)
    assert abs(float(traj.force_work[-1])) > 1e-3 * np.max(np.abs(energy))
    assert np.max(np.abs(balance - balance[0])) < 1e-9 * np.max(np.abs(energy))
    heavy = budget(HERMITE, 1e7)[1]
    fixed = jt.simulate(free_platform_deployment(fixed=True), HERMITE, t1=t1, n_saves=41, solver="kvaerno5",
                        rtol=1e-10, atol=1e-10)
    gap = np.max(np.linalg.norm(np.asarray(heavy.relative_end) - np.asarray(fixed.relative_end), axis=-1))
    assert gap < (FREE_DENSITY * 2000.0 + 100.0) / 1e7 * 2000.0, gap


@pytest.mark.slow
def test_gradient_through_a_free_platform_deployment():
    # d(θ(1500 s))/d(κ, platform mass) for hermite:2 deploying 500 m at L̇/L = κ from the free 300 kg platform:
    # the platform's mass enters the mass matrix, the stored tether's share and the static start. Reverse mode
    # through Kvaerno5 against central differences at rtol 1e-9. Measured: 3.5e-9 and 1.3e-8 relative (65 s).
    def final_theta(p):
        scene = free_platform_deployment(p[1])
        scene = jt.Scene(scene.field, scene.tether, scene.end_body, scene.platform, scene.initial,
                         jt.Exponential(p[0], 2000.0))
        return jt.simulate(scene, HERMITE, solver="kvaerno5", t1=1500.0, n_saves=3, rtol=1e-9, atol=1e-9,
                           max_steps=16384).theta[-1]

    assert_gradient_matches(final_theta, np.array([KAPPA, PLATFORM_MASS]), rtol=1e-6, elementwise=True)


@pytest.mark.slow
def test_free_platform_libration_agrees_with_the_bead_chains():
    # At fixed length the free platform is the chains' too: a 20° libration over one orbit of a 20 kg line between
    # a 200 kg platform and a 100 kg end body (Kelvin–Voigt α = 4 s), hermite:4 against bead:16 and bead:32, whose
    # lumping error falls as N⁻² toward it. The free platform moves the end body 4.2e-5 of L from the fixed
    # platform's path, far above the agreement. Measured: 1.4e-8 and 3.4e-9 of L (ratio 4.1); slow: 3 runs, 14 s each.
    base = libration_scene(theta_deg=20.0, density=0.02)
    free = jt.Scene(base.field, base.tether, base.end_body, jt.Platform(False, 200.0), base.initial)

    def relative_end(model):
        traj = jt.simulate(free, model, t1=ORBIT, n_saves=21, solver="kvaerno5", rtol=1e-9, atol=1e-9)
        return np.asarray(traj.relative_end)

    elements = relative_end(jt.Hermite(4))
    coarse, fine = (np.max(np.linalg.norm(relative_end(jt.Bead(n)) - elements, axis=-1)) / 1000.0 for n in (16, 32))
    assert 3.0 < coarse / fine < 5.0 and fine < 1e-8, (coarse, fine)


# -- the taut deployment and retrieval scenes (examples/scenes/s2_taut.toml, s3_taut.toml) ------------------------------


@pytest.mark.xdist_group("taut_scenes")
@pytest.mark.parametrize("name", ["s2_taut", "s3_taut"])
def test_taut_scenes_stay_taut(name):
    # Issue 14 item 0: platform tension > 0 after the first minute, the end body at ≥ 0.98 of the deployed length,
    # no tumble. bead:4 at rtol 1e-7 (the files' headers quote bead:10 at 1e-8). Measured: least platform tension
    # 6.9e-3 N (S2-taut) and 0.90 N (S3-taut), d/L ≥ 0.99995, |θ| ≤ 12.2° and 11.95°.
    scene_file = jt.load_scene(f"examples/scenes/{name}.toml")
    traj = jt.simulate(scene_file, "bead:4", t1=scene_file.run.t1, n_saves=121, rtol=1e-7, atol=1e-7)
    t, tension = np.asarray(traj.t), np.asarray(traj.tension_platform)
    reach = np.linalg.norm(np.asarray(traj.end_position), axis=-1) / np.asarray(traj.length)
    assert np.min(tension[t > 60.0]) > 0.0 and np.min(reach) > 0.98, (np.min(tension[t > 60.0]), np.min(reach))
    assert np.max(np.abs(np.degrees(np.asarray(traj.theta)))) < 20.0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["s2_taut", "s3_taut"])
def test_taut_scenes_agree_with_ritz_and_close_the_budget(name):
    # Issue 14 item 5: the same Galerkin system in two bases (hermite:4's elements, ritz:6's global polynomials),
    # Kvaerno5 at rtol 1e-9, agree to 1e-6 of L_max over 31 saves, each energy budget (the Carnot term included)
    # closed to the solver tolerance. Measured: 3.5e-9 (S2-taut) and 3.5e-8 (S3-taut) of L_max; budgets 9.4e-10 and
    # 2.3e-9 (S2-taut), 8.8e-11 and 5.4e-12 (S3-taut) of max |E|. (The bead chains approach them: on S3-taut
    # 4.1e-6, 1.9e-6, 1.1e-6 of L_max at bead:16, 32, 64; docs/hermite.md §7.) Slow: 45 s a scene.
    scene_file = jt.load_scene(f"examples/scenes/{name}.toml")
    runs = [jt.simulate(scene_file, spec, t1=scene_file.run.t1, n_saves=31, solver="kvaerno5", rtol=1e-9, atol=1e-9,
                        max_steps=400_000) for spec in ("hermite:4", "ritz:6")]
    longest = float(np.max(np.asarray(runs[0].length)))
    gap = np.linalg.norm(np.asarray(runs[0].end_position) - np.asarray(runs[1].end_position), axis=-1)
    assert np.max(gap) < 1e-6 * longest, np.max(gap) / longest
    # Issue 14 item 6: model="auto" at accuracy 1e-6, its solver and tolerance automatic too (hermite:4 at the rtol
    # jt.default_rtol sets, 1.1e-7 and 4.4e-7), ends within it of ritz:6 (measured 7.9e-9 and 3.5e-9 of L_max
    # against hermite:4, experiments/taut_convergence.py).
    auto = jt.simulate(scene_file, t1=scene_file.run.t1, n_saves=31, accuracy=1e-6)
    assert auto.settings["model"] == "hermite:4" and "tolerance_rule" in auto.settings
    gap = np.linalg.norm(np.asarray(auto.end_position) - np.asarray(runs[1].end_position), axis=-1)
    assert np.max(gap) < 1e-6 * longest, np.max(gap) / longest
    for traj in runs:
        energy, budget = np.asarray(traj.energy), np.asarray(traj.budget)
        assert np.max(np.abs(budget - budget[0])) < 1e-8 * np.max(np.abs(energy))
