"""The strain and unit-tangent model (seed §2.4, `strain:N`) against the seed's printed equations, closed forms
(docs/references.md §3–§5), its own first integrals and energy balance, and the bead and Hermite models.

The seed's trapezoid discretisation is a chain with the mass at the segments' midpoints (docs/strain.md), a
second-order lumping: strains, heights and frequencies converge as h², and the tolerances below are set from that
rate and the values they quote.

Compiles are shared: the runs use `Strain(8)` with `N_SAVES` save times, Kvaerno5 and a Kelvin–Voigt law (α = 0 for
the undamped checks).
"""

import diffrax as dfx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jtether as jt
from helpers import (IN_PLANE_PERIOD, OMEGA, ORBIT, OUT_OF_PLANE_PERIOD, assert_gradient_matches, axial_beta,
                     check_case, convergence_order, eigenvalues_with_roundoff, exact_hooke, hanging_line, jacobian,
                     libration_scene, zero_crossing_period)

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
    deploying = jt.Scene(base.field, base.tether, base.end_body, deployer=jt.UniformRate(1.0, 2000.0))
    with pytest.raises(ValueError, match="fixed length"):
        jt.simulate(deploying, "strain:4", t1=1.0)
    rows = jt.Scene(base.field, base.tether, base.end_body, initial=jt.ExplicitNodes(np.zeros((5, 3)),
                                                                                      np.zeros((5, 3))))
    with pytest.raises(ValueError, match="6 points"):
        jt.simulate(rows, "strain:4", t1=1.0)


# -- the seed's equations as printed --------------------------------------------------------------------------------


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


def test_first_axial_frequency_at_rate_h2():
    # β tan β = ρL/M = 1. Measured: 8.9e-4, 2.2e-4, 5.5e-5, 1.4e-5 at n = 4, 8, 16, 32 (from above; order 2.00).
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
    # fastest rate (the top axial mode; damping off) and not overstate it by much (the step count follows).
    scene, _ = hanging_line(1.0)
    model = jt.Strain(6)
    fastest = np.max(np.abs(np.linalg.eigvals(jacobian(model, scene)).imag))
    assert 1.0 <= model.max_frequency(scene) / fastest < 1.01, (model.max_frequency(scene), fastest)
