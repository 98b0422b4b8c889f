"""The strain and unit-tangent model (seed §2.4, `strain:N`) against the seed's printed equations, closed forms
(docs/references.md §3–§5), its own first integrals and energy balance, and the bead and Hermite models.

The seed's trapezoid discretisation is a chain with the mass at the segments' midpoints (docs/strain.md), a
second-order lumping: strains, heights and frequencies converge as h², and the tolerances below are set from that
rate and the values they quote.

Compiles are shared: the runs use `Strain(8)` with `N_SAVES` save times, Kvaerno5 and a Kelvin–Voigt law (α = 0 for
the undamped checks).
"""

from pathlib import Path

import diffrax as dfx
import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest

import jtether as jt
from helpers import (IN_PLANE_PERIOD, OMEGA, ORBIT, OUT_OF_PLANE_PERIOD, THETA_STAR, assert_gradient_matches,
                     axial_beta, check_case, convergence_order, eigenvalues_with_roundoff, exact_hooke,
                     exponential_deployment, exponential_deployment_t1, hanging_line, jacobian, libration_scene,
                     zero_crossing_period)

N_SAVES = 401
STRAIN = jt.Strain(8)


# -- inputs ---------------------------------------------------------------------------------------------------------


def test_bad_arguments_and_specs_raise():
    for n in (0, 2.0, True):
        with pytest.raises(ValueError, match="n_segments must be an integer ≥ 1"):
            jt.Strain(n)
    assert jt.model_from_spec("strain:6") == jt.Strain(6) and jt.Strain(6).spec == "strain:6"
    for spec in ("strain", "strain:x", "strain:0"):
        with pytest.raises(ValueError, match="strain:N"):
            jt.model_from_spec(spec)


def test_scenes_it_cannot_represent_raise_before_compiling():
    base = libration_scene()
    free = jt.Scene(base.field, base.tether, base.end_body, platform=jt.Platform(False, 1e4))
    with pytest.raises(ValueError, match="platform.kind = 'fixed'"):
        jt.simulate(free, "strain:4", t1=1.0)
    massless = jt.Scene(base.field, jt.Tether(1000.0, 0.0, 1e4, jt.Hooke()), base.end_body)
    with pytest.raises(ValueError, match="density must be > 0"):
        jt.simulate(massless, "strain:4", t1=1.0)
    with pytest.raises(ValueError, match=r"capacity 3 is too small.*needs capacity ≥ 8"):
        jt.simulate(jt.Scene(base.field, base.tether, base.end_body, deployer=jt.UniformRate(1.0, 2000.0)),
                    "strain:8", t1=1.0, capacity=3)
    rows = jt.Scene(base.field, base.tether, base.end_body, initial=jt.ExplicitNodes(np.zeros((5, 3)),
                                                                                      np.zeros((5, 3))))
    with pytest.raises(ValueError, match="6 points"):
        jt.simulate(rows, "strain:4", t1=1.0)


# -- the seed's equations as printed --------------------------------------------------------------------------------


def trapezoid_matrix(nodes, weights, end_over_rho):
    """The seed's matrix of Eqs. 2.38/2.46 discretised by the trapezoid rule: row i, column j is w_j Ĝ(s_i, s_j),
    Ĝ = M/ρ + L − max(s, σ), w the trapezoid weights of the nodes."""
    g_hat = end_over_rho + nodes[-1] - np.maximum.outer(nodes, nodes)
    return g_hat * weights[None, :]


def test_the_seeds_inverse_matrices_with_their_errata():
    # Station keeping: the printed M⁻¹ (tridiagonal: rows (2, −2), (−1, 2, −1), (−2, 2(a + 1)/a), over h², a =
    # M/(ρh)) is the inverse of the trapezoid matrix. Deployment: rows 0 and 1 of the printed M̂⁻¹ are right; row 2
    # is (−1, 2, −1), not (−1, 2/(η + h), −1), and the last row is (−2, 2(M + ρh)/M), as at station keeping (the
    # print scatters it over two rows). Both inverses are what turn 2.38 and 2.46 into 2.40–2.42 and 2.47–2.50.
    n, h, eta, rho, mass = 6, 0.5, 0.7, 2.0, 5.0
    a = mass / (rho * h)
    station = trapezoid_matrix(np.arange(n + 1) * h, np.r_[h / 2, np.full(n - 1, h), h / 2], mass / rho)
    printed = np.zeros((n + 1, n + 1))
    printed[0, :2] = 2, -2
    for j in range(1, n):
        printed[j, j - 1:j + 2] = -1, 2, -1
    printed[n, n - 1:] = -2, 2 * (a + 1) / a
    assert np.allclose(np.linalg.inv(station) * h**2, printed, atol=1e-12)
    nodes = np.r_[0.0, eta + np.arange(n) * h]
    deploying = trapezoid_matrix(nodes, np.r_[eta / 2, (h + eta) / 2, np.full(n - 2, h), h / 2], mass / rho)
    printed[0, :2] = 2 * h**2 / eta**2, -2 * h**2 / eta**2
    printed[1, :3] = -2 * h**2 / (eta * (eta + h)), 2 * h / eta, -2 * h / (eta + h)
    printed[n, n - 1:] = -2, 2 * (mass + rho * h) / mass
    assert np.allclose(np.linalg.inv(deploying) * h**2, printed, atol=1e-12)
    # y(0) of 2.46 needs (M/ρ + L − ξ)g, not the printed (M/ρ)g: only then is g's whole share (2/η)g in w_0
    # (Eq. 2.47) and none in the other rows.
    share = np.linalg.inv(deploying) @ (mass / rho + nodes[-1] - nodes)
    assert np.isclose(share[0], 2 / eta) and np.allclose(share[1:], 0.0, atol=1e-10)


def seed_accelerations(model, scene, y):
    """ε̈_j and τ̈_j from seed Eqs. 2.40–2.42 (no line loads, no end force) and the matrix of Eq. 2.43, nodes
    numbered from the exit as in the seed; q_j = p′(s_j) = −a(r′, ṙ′) for the linear Hill field a(r, ṙ)."""
    n = model.n_segments
    _, time = model.scales(scene)
    x, xd = np.asarray(y[0])[::-1], np.asarray(y[1])[::-1] / time  # node j = 0 at the exit
    tau, eps, tau_dot, eps_dot = x[:, :3], x[:, 3], xd[:, :3], xd[:, 3]
    rho, m_a, h = scene.tether.density, scene.end_body.mass, scene.tether.length / n
    tension = scene.tether.law.tension(eps, eps_dot, scene.tether.EA)
    nv = np.asarray(tension)[:, None] * tau
    u, u_dot = (1 + eps)[:, None] * tau, eps_dot[:, None] * tau + (1 + eps)[:, None] * tau_dot
    q = -np.asarray(scene.field.acceleration(0.0, jnp.asarray(u), jnp.asarray(u_dot)))
    w = np.empty_like(u)
    w[0] = 2 * (nv[1] - nv[0]) / (rho * h**2) - q[0]  # Eq. 2.40
    w[1:n] = (nv[2:] - 2 * nv[1:n] + nv[:n - 1]) / (rho * h**2) - q[1:n]  # Eq. 2.41
    w[n] = -2 * (nv[n] - nv[n - 1]) / (rho * h**2) - 2 * nv[n] / (m_a * h) - q[n]  # Eq. 2.42
    out = np.empty((n + 1, 4))
    for j in range(n + 1):  # Eq. 2.43
        t, e = tau[j], 1 + eps[j]
        matrix = np.block([[np.eye(3) - np.outer(t, t), (e * t)[:, None]], [(e * t)[None, :], -np.array([[e**2]])]])
        rhs = np.concatenate([w[j] - 2 * eps_dot[j] * tau_dot[j], [-tau_dot[j] @ tau_dot[j]]])
        out[j] = matrix @ rhs / e
    return out[::-1] * time  # d(ẋT)/dt, as the scaled state has it


def test_vector_field_is_the_seeds_equations_2_40_to_2_43():
    # A perturbed, damped, three-dimensional state with |τ| = 1 and τ·τ̇ = 0 (the manifold the seed's 2.43 assumes):
    # the model's accelerations, evaluated as bead accelerations differenced over each link, equal the seed's
    # tridiagonal second differences and its 4×4 split to round-off (its 2.43 holds on that manifold only).
    scene = libration_scene(theta_deg=10.0, phi_deg=5.0)
    model = jt.Strain(5)
    x, xd, w = model.initial_state(scene)
    key1, key2 = jax.random.split(jax.random.PRNGKey(1))
    tau = x[:, :3] + 0.05 * jax.random.normal(key1, (6, 3))
    tau = tau / jnp.linalg.norm(tau, axis=1, keepdims=True)
    rates = jax.random.normal(key2, (6, 4))
    tau_rate = rates[:, :3] - jnp.sum(rates[:, :3] * tau, 1, keepdims=True) * tau
    eps = x[:, 3] * (1 + 0.3 * rates[:, 3])
    y = (jnp.concatenate([tau, eps[:, None]], 1), jnp.concatenate([tau_rate, 0.01 * rates[:, 3:]], 1), w)
    ours = np.asarray(model.vector_field(0.0, y, scene)[1])
    seed = seed_accelerations(model, scene, y)
    assert np.allclose(ours, seed, rtol=1e-10, atol=1e-10 * np.max(np.abs(seed))), np.max(np.abs(ours - seed))


# -- statics and axial vibration (docs/references.md §4, §5) ----------------------------------------------------------


def static_errors(n):
    """Errors of strain:n's equilibrium on the docs/references.md §4 check case (ω = L = ρ = M = 1, EA = 30,
    strains ~0.1): strains at the nodes against T(s)/EA, the trapezoid heights r(s_j) [m], the end height
    (relative)."""
    model, scene = jt.Strain(n), check_case()
    y = model.initial_state(scene)
    s = (n - np.arange(n + 1)) / n  # row k is node n − k
    z, tension = exact_hooke(s)
    heights = np.asarray(model.node_positions(0.0, y, scene))[:, 2]
    return (np.max(np.abs(np.asarray(y[0][:, 3]) - tension / 30.0)), np.max(np.abs(heights - z)),
            abs(heights[0] / z[0] - 1))


def test_static_strain_converges_as_h2():
    # The midpoint lumping is second order. Measured over n = 4, 8, 16, 32: strains 6.5e-5 … 1.0e-6 (order 2.00),
    # end height 5.6e-4 … 8.8e-6 (2.00).
    sizes = (4, 8, 16, 32)
    for errors in np.array([static_errors(n) for n in sizes]).T:
        order, residual = convergence_order(sizes, errors)
        assert 1.95 < order < 2.05 and residual < 0.02, (order, errors)


def axial_error(n):
    """Relative error of strain:n's first axial frequency (a line hanging in uniform gravity, ρL/M = 1, from the
    Jacobian of its own vector field: the axial motion is the ε column alone), and its round-off bound."""
    model = jt.Strain(n)
    scene, c_over_L = hanging_line(1.0)
    jac = jacobian(model, scene)
    size = 4 * (n + 1)
    eps = np.arange(3, size, 4)
    idx = np.concatenate([eps, size + eps])
    eig, roundoff = eigenvalues_with_roundoff(jac[np.ix_(idx, idx)])
    up = eig.imag > 0
    first = np.argmin(eig.imag[up])
    exact = axial_beta(1.0) * c_over_L
    return eig[up][first].imag / exact - 1, roundoff[up][first] / exact


@pytest.mark.slow
def test_first_axial_frequency_at_rate_h2():
    # β tan β = ρL/M = 1. Measured: 8.9e-4, 2.2e-4, 5.5e-5, 1.4e-5 at n = 4, 8, 16, 32 (from above; order 2.00).
    # Slow (14 s, four Jacobian compiles): the default run keeps the strain model's h² through its statics.
    sizes = (4, 8, 16, 32)
    errors, roundoff = np.array([axial_error(n) for n in sizes]).T
    assert np.all(errors > 0) and np.all(roundoff < 1e-3 * errors), (errors, roundoff)
    order, residual = convergence_order(sizes, errors)
    assert 1.95 < order < 2.05 and residual < 0.02, (order, errors)


# -- libration and energy (docs/references.md §2, §3) -----------------------------------------------------------------


def run(scene, t1, rtol=1e-8, solver="kvaerno5", model=STRAIN):
    return jt.simulate(scene, model, t1=t1, n_saves=N_SAVES, solver=solver, rtol=rtol, atol=rtol)


@pytest.mark.parametrize("angles, period", [((1.0, 0.0), IN_PLANE_PERIOD), ((0.0, 1.0), OUT_OF_PLANE_PERIOD)],
                         ids=["in_plane", "out_of_plane"])
def test_small_amplitude_libration_frequencies(angles, period):
    # √3ω in plane and 2ω out of plane; 1° gives a nonlinear shift sin²(1°)/4 = 8e-5 and the axial coupling ~4e-5
    # (ρL/M = 1e-3), as for the other models.
    theta, phi = angles
    traj = run(libration_scene(theta_deg=theta, phi_deg=phi), 2.2 * period)
    angle = traj.theta if theta else traj.phi
    assert abs(zero_crossing_period(traj.t, angle) / period - 1) < 1e-3


@pytest.fixture(scope="module")
def undamped_libration():
    # 5° of libration on a soft line (EA = 100 N), Hooke while taut, one orbit: Kvaerno5 at rtol 1e-11.
    scene = libration_scene(theta_deg=5.0, EA=1e2, alpha=0.0)
    return scene, run(scene, ORBIT, rtol=1e-11)


def test_jacobi_energy_conserved_without_damping(undamped_libration):
    # The discrete system is a chain in other coordinates: it conserves the Jacobi energy exactly, so the drift
    # measures the integrator (rtol 1e-11).
    _, traj = undamped_libration
    assert float(np.min(np.asarray(traj.tensions))) > 0.0
    energy = np.asarray(traj.energy)
    assert np.max(np.abs(energy - energy[0])) / abs(energy[0]) < 1e-8


def test_unit_tangent_drift_stays_at_the_tolerance(undamped_libration):
    # |τ| = 1 and τ·τ̇ = 0 are first integrals of the vector field; the integrator carries the state off them by its
    # local errors only (measured: 3e-12 and 2e-13 over an orbit at rtol 1e-11), and the forces read τ/|τ|.
    scene, _ = undamped_libration
    y0 = STRAIN.initial_state(scene)
    assert np.max(np.abs(np.linalg.norm(np.asarray(y0[0][:, :3]), axis=1) - 1)) < 1e-15
    controller = dfx.PIDController(rtol=1e-11, atol=1e-11)
    sol = dfx.diffeqsolve(dfx.ODETerm(STRAIN.vector_field), dfx.Kvaerno5(), 0.0, ORBIT, 1.0, y0, args=scene,
                          stepsize_controller=controller, max_steps=100_000)
    final = jax.tree_util.tree_map(lambda leaf: leaf[-1], sol.ys)
    size, rate = (float(v) for v in STRAIN.unit_tangent_drift(final))
    assert size < 1e-9 and rate < 1e-9, (size, rate)


def test_energy_budget_closes_with_damping():
    # Kelvin–Voigt α = 20 s: the Jacobi energy lost equals the integrated damping power (a state of the model).
    # Measured: loss 4.7e-4 of E, budget 3.6e-8, 1.0e-8, 9.5e-10 at rtol 1e-9, 1e-10, 1e-11 (the integrator's).
    traj = run(libration_scene(theta_deg=20.0, EA=1e2, alpha=20.0), ORBIT, rtol=1e-11)
    energy, dissipated = np.asarray(traj.energy), np.asarray(traj.dissipated)
    scale = abs(energy[0])
    loss = (energy[0] - energy[-1]) / scale
    budget = np.max(np.abs(energy + dissipated - energy[0])) / scale
    assert loss > 1e-5 and budget < 1e-3 * loss and budget < 1e-8, (budget, loss)


def test_max_frequency_bounds_the_jacobian():
    # The leapfrog and the explicit solvers size their steps by `max_frequency`: it must bound the vector field's
    # fastest rate (the top axial mode; damping off) and not overstate it by much (the step count follows). The
    # bound is attained here (the top mode's own frequency), so the two agree to the eigensolver's round-off:
    # measured 1 − 1.4e-15 on an AMD EPYC, above 1 elsewhere.
    scene, _ = hanging_line(1.0)
    model = jt.Strain(6)
    fastest = np.max(np.abs(np.linalg.eigvals(jacobian(model, scene)).imag))
    assert 1.0 - 1e-12 <= model.max_frequency(scene) / fastest < 1.01, (model.max_frequency(scene), fastest)


# -- deployment and retrieval (seed Eqs. 2.44–2.52) -----------------------------------------------------------------


def test_remeshing_keeps_the_other_points_in_place():
    # A split of the exit cell and a merge of it with its neighbour change the exit cell's beads only: every other
    # point keeps its position and velocity to round-off (docs/strain.md §4), on a perturbed state of a deployment
    # (three cells) and of a retrieval (ten). The merge's two new links take the old strains averaged over the
    # material they cover, so the line's total stretch Σ ℓ0·ε is unchanged to round-off (keeping a link's (1 + ε)τ
    # instead, the first version, changed it by 2 % here: the chords' O(δ²) across the bends between links).
    from test_deployment import retrieval_scene

    def stretch(model, t, y, n, scene):
        length, _, _ = model.kinematics(t, y, scene)
        cells, _, _ = model.cells(n, length - (n - 1) * model.segment_length, 0.0, 0.0)
        return float(jnp.sum(model.links(cells)[: n + 1] * y[0][: n + 1, 3]))

    for scene in (exponential_deployment(500.0), retrieval_scene()):
        model = jt.Strain(10).sized_for(scene)
        (x, xd, energies), n = model.initial_state(scene)
        noise = 0.01 * jax.random.normal(jax.random.PRNGKey(n), (2, n + 1, 4))
        x = x.at[: n + 1].add(noise[0])
        x = x.at[:, :3].divide(jnp.linalg.norm(x[:, :3], axis=1, keepdims=True))
        y = (x, xd.at[: n + 1].add(noise[1]), energies)
        t = 100.0
        before = model.observe(t, y, (scene, n))
        changes = [(model.remove, n - 1)] + ([(model.insert, n)] if n < model.max_active else [])
        for remesh, kept in changes:
            y_new, n_new = remesh(t, y, n, scene)
            after = model.observe(t, y_new, (scene, n_new))
            assert abs(n_new - n) == 1 and int(after.active.sum()) == n_new + 2
            for name in ("positions", "velocities"):
                old, new = np.asarray(getattr(before, name))[:kept], np.asarray(getattr(after, name))[:kept]
                assert np.max(np.abs(new - old)) < 1e-12 * np.max(np.abs(old)), (remesh.__name__, name)
            unit = np.linalg.norm(np.asarray(y_new[0][: n_new + 1, :3]), axis=1)
            assert np.max(np.abs(unit - 1.0)) < 1e-14
            if remesh == model.remove:
                total, total_new = stretch(model, t, y, n, scene), stretch(model, t, y_new, n_new, scene)
                assert abs(total_new - total) < 1e-12 * abs(total), (total, total_new)


@pytest.fixture(scope="module")
def deployment():
    # 500 m → 2 km at L̇/L = 0.3ω from the dumbbell's steady angle (tests/test_hermite.py's scene), cells of 200 m.
    # KenCarp4 (the model's own solver) at rtol 1e-9: 20 531 steps, 3.0 s after its compile (1e-10: 61 513, 9.0 s).
    scene, t1 = exponential_deployment(500.0), exponential_deployment_t1(500.0)
    return scene, jt.simulate(scene, "strain:10", t1=t1, n_saves=101, solver="kencarp4", rtol=1e-9, atol=1e-9)


def test_deployment_holds_the_steady_angle_and_closes_the_budget(deployment):
    # The angle holds θ* to the tether-mass effect (ρL/M ≤ 2e-3: measured 7.6e-5 rad, as bead:10 and hermite:2);
    # E − E(0) + dissipated − deployer work − remesh jumps closes to the solver tolerance (measured 1.9e-10 of max
    # |E| under KenCarp4 at 1e-9, 1.8e-11 at 1e-10: the deployer power is the model's exact energy balance,
    # docs/strain.md §4); the beads carry ρL(t); cells are split at L = (n − 1 + 1.5)h, so 500 m → 2 km splits 3
    # cells into 10.
    scene, traj = deployment
    assert np.max(np.abs(np.asarray(traj.theta) - THETA_STAR)) < 4e-4
    energy, budget = np.asarray(traj.energy), np.asarray(traj.budget)
    assert np.max(np.abs(budget - budget[0])) < 1e-9 * np.max(np.abs(energy))
    assert np.max(np.abs(np.asarray(traj.deployer_work))) > 0.5 * np.max(np.abs(energy))
    rho_l = float(scene.tether.density) * np.asarray(traj.length)
    assert np.max(np.abs(np.asarray(traj.tether_mass) - rho_l)) < 1e-13 * rho_l.max()
    assert (traj.stats["inserted"], traj.stats["removed"]) == (7, 0)
    assert int(traj.active[-1].sum()) == 12  # end body, 10 beads, exit
    assert float(np.min(np.where(np.asarray(traj.active[:, 1:]), np.asarray(traj.tensions), np.inf))) > 0


@pytest.mark.slow
def test_uniform_retrieval_libration_grows_as_one_over_length():
    # tests/test_deployment.py's retrieval, 2 km → 800 m at 0.1 m/s (six merges): the linearised dumbbell's
    # u = θL − 2L̇/(3ω) keeps its amplitude (measured ratio 1.00583, the dumbbell's 1.00589) and θ follows the
    # dumbbell's to its tether-mass effect (measured 6.0e-4 of max |θ|; bead:10 is asked within 0.05); the budget
    # closes across the merges (measured 3.4e-13 of the work; the merges' own jumps 1.3e-6 of it). Slow: ~90 s.
    from test_deployment import RETRIEVAL_RATE, RETRIEVE_T1, retrieval_scene

    scene = retrieval_scene()
    kw = dict(t1=RETRIEVE_T1, n_saves=401, rtol=1e-9, atol=1e-9)
    strain, dumbbell = jt.simulate(scene, "strain:10", solver="kvaerno5", **kw), jt.simulate(scene, "dumbbell", **kw)
    assert (strain.stats["inserted"], strain.stats["removed"]) == (0, 6)
    u = np.asarray(strain.theta) * np.asarray(strain.length) - 2 * RETRIEVAL_RATE / (3 * OMEGA)
    half = len(u) // 2
    assert abs(np.max(np.abs(u[half:])) / np.max(np.abs(u[:half])) - 1) < 0.01
    assert np.max(np.abs(np.asarray(strain.theta - dumbbell.theta))) < 5e-3 * np.max(np.abs(np.asarray(dumbbell.theta)))
    budget, work = np.asarray(strain.budget), np.max(np.abs(np.asarray(strain.deployer_work)))
    assert np.max(np.abs(budget - budget[0])) < 1e-10 * work and abs(float(strain.remesh_energy[-1])) < 1e-4 * work
    assert float(np.min(np.asarray(strain.tension_platform))) > 0.0


@pytest.mark.slow
def test_libration_agrees_with_ritz_and_bead_on_s1():
    # S1-soft, one orbit, 10° libration: ritz:6 (its Galerkin modes converge fast here: within 4e-11 of L of
    # hermite:8 over the orbit, measured) is the continuum; strain:8 and bead:8 differ from it by their lumping,
    # strain:8's about half of bead:8's (measured 8.3e-8 and 1.8e-7: the midpoint rule against the trapezoid, as on
    # the 8 calibration scenes of experiments/strain_niche.py) and within its own estimate. Slow: three one-orbit
    # runs at rtol 1e-11.
    loaded = Path(__file__).parents[1] / "examples" / "scenes" / "s1_soft.toml"
    scene = jt.load_scene(str(loaded)).scene
    t1, length = 2 * np.pi / float(scene.field.mean_motion), float(scene.tether.length)
    run = dict(t1=t1, n_saves=101, rtol=1e-11, atol=1e-11)
    ritz, strain, bead = (np.asarray(jt.simulate(scene, spec, solver=solver, **run).end_position)
                          for spec, solver in (("ritz:6", "auto"), ("strain:8", "rk4"), ("bead:8", "rk4")))
    strain_error, bead_error = (np.max(np.linalg.norm(x - ritz, axis=1)) / length for x in (strain, bead))
    assert 0.35 < strain_error / bead_error < 0.6, (strain_error, bead_error)
    at_t1 = np.linalg.norm(strain[-1] - ritz[-1]) / length  # what the estimate is for
    assert at_t1 < jt.model_error_estimate(scene, "strain:8", t1), at_t1


@pytest.mark.slow
def test_deployment_agrees_with_bead_and_hermite(deployment):
    # The same deployment with hermite:2 (errors ~1e-9 of L, docs/benchmark.md) as the reference: strain:N and
    # bead:N are second-order lumpings with errors of the same size (measured at N = 10: 1.7e-6 and 1.6e-6 of L on
    # the end body, deployer work within 2e-5 of hermite's for both), and strain:20 is ~4× closer. Slow: ~90 s.
    scene, strain = deployment
    t1 = exponential_deployment_t1(500.0)
    kw = dict(t1=t1, n_saves=101, solver="kvaerno5", rtol=1e-9, atol=1e-9)
    reference, bead, fine = (jt.simulate(scene, spec, **kw) for spec in ("hermite:2", "bead:10", "strain:20"))

    def distance(traj):
        return np.max(np.linalg.norm(np.asarray(traj.end_position - reference.end_position), axis=1)) / 2000.0

    coarse_error, bead_error, fine_error = distance(strain), distance(bead), distance(fine)
    assert coarse_error < 3e-6 and coarse_error < 2 * bead_error, (coarse_error, bead_error)
    assert 3.0 < coarse_error / fine_error < 5.0, (coarse_error, fine_error)
    work = float(reference.deployer_work[-1])
    for traj in (strain, bead):
        assert abs(float(traj.deployer_work[-1]) / work - 1) < 5e-5


@pytest.mark.slow
def test_gradient_through_insertions_and_a_removal():
    # tests/test_gradients.py's out-and-back profile (100 m → 382 m → 300 m over 10⁴ s), strain:3 sized for the
    # peak (h = 127 m: two splits out, one merge back), d(final θ)/d(profile coefficients, end mass) against central
    # differences to 1e-4. Slow: the reverse-mode compile through the remeshing scan.
    def scene_of(p):
        return jt.Scene(jt.HillFrame(OMEGA), jt.Tether(100.0, 1e-4, 1e4, jt.KelvinVoigt(1.0)), jt.EndBody(p[2]),
                        initial=jt.Equilibrium(0.05), deployer=jt.SmoothProfile(1e4, 300.0, p[:2]))

    p0 = np.array([2.0, 2.0, 100.0])
    model = jt.DeployingStrain.for_scene(scene_of(jnp.asarray(p0)), 3)

    def run(p):
        return jt.simulate(scene_of(p), model, solver="kvaerno5", t1=10500.0, n_saves=101, rtol=1e-9, atol=1e-9,
                           max_steps=8192)

    forward = run(p0)
    assert (forward.stats["inserted"], forward.stats["removed"]) == (2, 1)
    assert float(np.min(forward.tension_platform)) > 0.0
    assert_gradient_matches(lambda p: run(p).theta[-1], p0)


# -- the implicit–explicit split (docs/strain.md §7) -----------------------------------------------------------------


def s1_stiff():
    return jt.load_scene(str(Path(__file__).parents[1] / "examples" / "scenes" / "s1_stiff.toml")).scene


def test_the_stiff_part_carries_the_axial_modes_and_the_rest_is_slow():
    # On S1-stiff (20 km, EA 2e6 N) the stiff part's Jacobian has the full vector field's fastest rate (the top
    # axial mode, = max_frequency), and what is left for the explicit stages is ~1000× slower: the lateral modes
    # (measured at N = 6: 38.0 rad/s against 0.040 rad/s).
    scene, model = s1_stiff(), jt.Strain(6)
    y = model.initial_state(scene)
    full = jacobian(model, scene)
    flat, unravel = jax.flatten_util.ravel_pytree(y)
    stiff = np.asarray(jax.jacfwd(lambda f: jax.flatten_util.ravel_pytree(
        model.stiff_part(0.0, unravel(f), scene))[0])(flat))
    fastest, stiffest, rest = (np.max(np.abs(np.linalg.eigvals(a))) for a in (full, stiff, full - stiff))
    assert abs(stiffest / fastest - 1) < 1e-6 and abs(fastest / model.max_frequency(scene) - 1) < 1e-3
    assert rest < 2e-3 * fastest, (rest, fastest)


@pytest.mark.slow
def test_kencarp_meets_the_tolerance_on_a_stiff_line():
    # Slow (20 s, mostly the Kvaerno5 reference's compile): the default run keeps the automatic KenCarp4 rule
    # (test_solvers.py) and the strain model's own checks. Half an orbit of S1-stiff on strain:6: KenCarp4 (axial implicit, lateral explicit) at rtol 1e-5 stays within
    # rtol of Kvaerno5 at 1e-11, in tether lengths (measured 2.3e-7 in 97 steps), where Kvaerno5 itself at 1e-5 is
    # 2.0e-4 off, 20× the tolerance (docs/strain.md §7). The bead model has no such split and is refused.
    scene = s1_stiff()
    t1 = np.pi / float(scene.field.mean_motion)
    model = jt.Strain(6)
    kw = dict(t1=t1, n_saves=11)
    reference = jt.simulate(scene, model, solver="kvaerno5", rtol=1e-11, atol=1e-11, **kw)
    imex = jt.simulate(scene, model, solver="kencarp4", rtol=1e-5, atol=1e-5, **kw)
    error = np.max(np.linalg.norm(np.asarray(imex.end_position - reference.end_position), axis=1)) / 2e4
    assert error < 1e-5 and imex.stats["num_steps"] < 300, (error, imex.stats["num_steps"])
    with pytest.raises(ValueError, match="declares no such split"):
        jt.simulate(scene, "bead:4", solver="kencarp4", t1=10.0)


@pytest.mark.slow
def test_gradient_through_kencarp_equals_central_differences():
    # Reverse mode through the implicit–explicit solve (the stage roots differentiated by the implicit function
    # theorem): d θ(t1)/d(θ0, EA) over a tenth of an orbit of S1-stiff on strain:4 at rtol 1e-9, against central
    # differences to 1e-4 (their truncation at a 1e-4 relative step: ~1e-8; the solver noise 1e-9/1e-4 = 1e-5).
    base = s1_stiff()
    t1 = 0.2 * np.pi / float(base.field.mean_motion)

    def final_theta(p):
        tether = jt.Tether(base.tether.length, base.tether.density, p[1], base.tether.law)
        scene = jt.Scene(base.field, tether, base.end_body, initial=jt.Equilibrium(p[0]))
        return jt.simulate(scene, jt.Strain(4), solver="kencarp4", t1=t1, n_saves=3, rtol=1e-9, atol=1e-9).theta[-1]

    assert_gradient_matches(final_theta, np.array([np.radians(10.0), 2e6]))
