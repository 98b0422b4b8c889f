"""Forces on the end body and on a free platform: applied where the body is, with the right sign and size (static
equilibria against closed forms, docs/references.md §9), their work in the energy budget, smooth saturation,
gradients through a feedback law, and a scene without forces left as it was."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jtether as jt
from helpers import OMEGA, assert_gradient_matches, convergence_order

G = 9.81
# A 100 m line hanging in uniform gravity with a horizontal pull on its end body: the elastic catenary.
LINE = dict(L=100.0, rho=0.05, M=10.0, EA=1e5, F=30.0)


def discrete_catenary(n, L, rho, M, EA, F, g=G):
    """Nodes (end body first, platform at the origin last) of the bead chain `bead:n` in static equilibrium under
    uniform gravity g (+z) and a force F along +x on the end body: link k carries the load of nodes 0..k, so its
    tension vector is −(F x̂ + g M_k ẑ), M_k = Σ_{i≤k} m_i, and its length ℓ(1 + T_k/EA)."""
    ell = L / n
    masses = np.full(n, rho * ell)
    masses[0] = M + rho * ell / 2
    loads = np.cumsum(masses) * g
    tension = np.hypot(F, loads)
    links = (ell * (1 + tension / EA) / tension)[:, None] * np.stack([np.full(n, F), np.zeros(n), loads], -1)
    r = np.zeros((n + 1, 3))
    for k in range(n - 1, -1, -1):
        r[k] = r[k + 1] + links[k]
    return r


def elastic_catenary_end(L, rho, M, EA, F, g=G):
    """End-body position (x, z) of the continuous elastic catenary (docs/references.md §9)."""
    v0, v1 = g * M, g * (M + rho * L)
    t0, t1 = np.hypot(F, v0), np.hypot(F, v1)
    x = F / (g * rho) * (np.arcsinh(v1 / F) - np.arcsinh(v0 / F)) + F * L / EA
    z = (t1 - t0) / (g * rho) + (g * M * L + g * rho * L**2 / 2) / EA
    return x, z


def pulled_line(n, force=None, law=None):
    p = LINE
    positions = discrete_catenary(n, p["L"], p["rho"], p["M"], p["EA"], p["F"])
    force = jt.ConstantForce([p["F"], 0.0, 0.0]) if force is None else force
    return jt.Scene(jt.UniformGravity(G), jt.Tether(p["L"], p["rho"], p["EA"], law or jt.Hooke()),
                    jt.EndBody(p["M"], force), initial=jt.ExplicitNodes(positions, np.zeros_like(positions)))


def without_end_force(scene):
    return eqx.tree_at(lambda s: s.end_body, scene, jt.EndBody(scene.end_body.mass))


def test_discrete_catenary_converges_to_the_elastic_catenary_at_second_order():
    # The closed forms the static tests use, against each other: the chain's link loads sit at the links'
    # midpoints, so its end position is the midpoint rule of the catenary's integrals, second order in ℓ.
    # Measured: errors 1.95e-4 … 3.06e-6 of L (n = 4 … 32), fitted order 1.9986, residual 1e-3 in log₂.
    p = LINE
    x, z = elastic_catenary_end(p["L"], p["rho"], p["M"], p["EA"], p["F"])
    sizes = (4, 8, 16, 32)
    errors = [np.hypot(*(discrete_catenary(n, p["L"], p["rho"], p["M"], p["EA"], p["F"])[0, [0, 2]] - (x, z)))
              / p["L"] for n in sizes]
    order, residual = convergence_order(sizes, errors)
    assert 1.95 < order < 2.05 and residual < 0.02, (order, residual, errors)


def test_end_force_holds_the_chain_at_its_static_equilibrium():
    # At the discrete catenary every node is in balance only if F acts on the end body's node with its sign and
    # size: the vector field there is round-off (measured 5e-12 of g; bound 1e-8 g), where a missing or misplaced
    # F gives F/m ~ 3 m/s².
    model = jt.Bead(6)
    length, time = model.scales(pulled_line(6))

    def accelerations(scene):
        return np.asarray(model.vector_field(0.0, model.initial_state(scene), scene)[1]) * length / time

    assert np.max(np.abs(accelerations(pulled_line(6)))) < 1e-8 * G
    # Without the force the same nodes are far from balance (the check can fail).
    assert np.max(np.abs(accelerations(without_end_force(pulled_line(6))))) > 0.1 * LINE["F"] / LINE["M"]


def test_ritz_statics_under_a_pull_converge_to_the_catenary():
    # The Ritz model's static end position under the same pull approaches the continuous catenary as its order
    # grows (its statics: q̈ = 0 at q̇ = 0, solved by Newton's method on its own vector field).
    p = LINE
    x, z = elastic_catenary_end(p["L"], p["rho"], p["M"], p["EA"], p["F"])
    errors = []
    for order in (2, 3, 4):
        model = jt.Ritz(order)
        scene = jt.Scene(jt.UniformGravity(G), jt.Tether(p["L"], p["rho"], p["EA"]),
                         jt.EndBody(p["M"], jt.ConstantForce([p["F"], 0.0, 0.0])),
                         initial=jt.StraightLine(jnp.array([0.28, 0.0, 0.96]), strain=1e-3))
        y0 = model.initial_state(scene)

        @jax.jit
        def residual(q):
            return model.vector_field(0.0, (q, jnp.zeros_like(q), y0[2]), scene)[1].ravel()

        q = y0[0]
        for _ in range(30):
            q = q - jnp.linalg.solve(jax.jacfwd(residual)(q).reshape(q.size, q.size), residual(q)).reshape(q.shape)
        assert np.max(np.abs(np.asarray(residual(q)))) < 1e-10
        end = np.asarray(q[0]) * model.scales(scene)[0]
        errors.append(np.hypot(end[0] - x, end[2] - z) / p["L"])
    # Measured: 4.7e-4, 1.6e-5, 3.2e-7 of L at orders 2, 3, 4 (30× and 49× a step: spectral).
    assert errors[-1] < 1e-6 and errors[0] > 10 * errors[1] > 100 * errors[2], errors


def test_free_platform_force_balances_the_end_force():
    # In free space, equal and opposite pulls on the two bodies along the chord hold the elastic dumbbell at rest
    # with the link stretched to T/EA: the vector field vanishes there, and only if the platform's force acts on
    # the platform.
    pull, EA, L = 2.0, 1e3, 50.0
    ends = np.array([[L * (1 + pull / EA), 0.0, 0.0], [0.0, 0.0, 0.0]])
    scene = jt.Scene(jt.FreeSpace(), jt.Tether(L, 0.0, EA), jt.EndBody(5.0, jt.ConstantForce([pull, 0.0, 0.0])),
                     jt.Platform(False, 50.0, jt.ConstantForce([-pull, 0.0, 0.0])),
                     initial=jt.ExplicitNodes(ends, np.zeros_like(ends)))
    model = jt.ElasticDumbbell()
    length, time = model.scales(scene)

    def accelerations(scene):
        return np.asarray(model.vector_field(0.0, model.initial_state(scene), scene)[1]) * length / time

    assert np.max(np.abs(accelerations(scene))) < 1e-12 * pull / 5.0
    # Without its force the platform is pulled by the link alone, at T/M_p toward the end body.
    one_sided = eqx.tree_at(lambda s: s.platform, scene, jt.Platform(False, 50.0))
    assert np.allclose(accelerations(one_sided), [[0.0, 0.0, 0.0], [pull / 50.0, 0.0, 0.0]], atol=1e-12)


def test_along_track_force_tilts_the_dumbbell_by_its_closed_form():
    # Rigid dumbbell in orbit, constant along-track force F on the end body: the balance across the link,
    # F cos θ = 3mω²L cos θ sin θ, gives sin θ* = F/(3mω²L) (docs/references.md §9). Started there, it stays
    # (θ within 1e-8 rad over one libration period at rtol 1e-10). Released at nadir it swings to where the
    # force's work FL sin θ equals the potential's rise (3/2)mω²L² sin²θ: sin θ_max = 2F/(3mω²L) (201 saves over
    # the period: the sampled maximum within ~1e-4 rad of the turning point).
    m, L = 100.0, 1000.0
    force = 0.2 * 3 * m * OMEGA**2 * L
    theta_star = float(np.arcsin(force / (3 * m * OMEGA**2 * L)))
    scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(L, 1e-4, 1e4), jt.EndBody(m, jt.ConstantForce([force, 0, 0])),
                     initial=jt.Equilibrium(theta_star))
    period = 2 * np.pi / (np.sqrt(3) * OMEGA)
    traj = jt.simulate(scene, "dumbbell", t1=period, n_saves=9, rtol=1e-10, atol=1e-10)
    assert np.max(np.abs(np.asarray(traj.theta) - theta_star)) < 1e-8
    released = eqx.tree_at(lambda s: s.initial, scene, jt.Equilibrium(0.0))
    traj = jt.simulate(released, "dumbbell", t1=period, n_saves=201, rtol=1e-10, atol=1e-10)
    theta_max = np.arcsin(2 * force / (3 * m * OMEGA**2 * L))
    assert abs(float(np.max(traj.theta)) - theta_max) < 1e-3, (float(np.max(traj.theta)), theta_max)


AIR = jt.ExponentialAtmosphere(density=5e-11, scale_height=5e4)  # kg/m³ at the orbit, m: ~250 km


def drag(r, v, drag_area, air=AIR, omega=OMEGA):
    """−½ρ_a C_dA |w| w (docs/references.md §9): w = v − (ω − ω_E)(z − R, 0, −x), ρ_a = ρ₀ exp(z/H)."""
    radius = (3.986004418e14 / omega**2) ** (1 / 3)
    w = v - (omega - 7.2921159e-5) * jnp.stack([r[2] - radius, 0.0 * r[0], -r[0]])
    return -0.5 * air.density * jnp.exp(r[2] / air.scale_height) * drag_area * jnp.linalg.norm(w) * w


def _forced(model_spec):
    """A scene per model where forces do work: a scheduled along-track push and a velocity feedback (saturated)
    on the end body of a damped orbiting line, and the end body's drag; a deployment for the remeshing and
    length-state models."""
    push = jt.ScheduledForce([0.0, 1000.0, 2000.0], [[0.0, 0.0, 0.0], [0.02, 0.0, 0.01], [0.0, 0.0, 0.0]])
    brake = jt.Saturated(jt.LinearFeedback(0.0, 5.0, of="position"), 0.002)
    force = jt.SumOfForces((push, brake))
    model_spec, _, reel = model_spec.partition("+")
    variable = model_spec in ("bead:3", "dumbbell")
    deployer = jt.UniformRate(0.25, 1500.0) if variable else jt.FixedLength()
    if reel:
        deployer = jt.Reel(inertia=0.02, radius=0.1, stored_length=5000.0, min_length=200.0, initial_rate=-0.2,
                           torque=jt.TensionLaw(a=4.0, b=2.0, target_length=600.0))
    return jt.Scene(jt.HillFrame(OMEGA), jt.Tether(1000.0, 1e-3, 1e5, jt.KelvinVoigt(1.0)),
                    jt.EndBody(50.0, force, drag_area=2.0), initial=jt.Equilibrium(0.05), deployer=deployer,
                    atmosphere=AIR)


MODELS = ["dumbbell", "dumbbell:elastic", "bead:3", "ritz:2", "hybrid:2,4"]
# Under a reel with the tension law the length is a state after the work entries, and the deployer reads the end
# body's acceleration with the force in it.
REELED = ["dumbbell+reel", "bead:3+reel"]


def _state_and_args(model, scene):
    state = model.initial_state(scene)
    return (state[0], (scene, state[1])) if model.remeshes(scene) else (state, scene)


@pytest.mark.parametrize("spec", MODELS + REELED)
def test_force_power_is_accumulated_and_a_zero_force_changes_nothing(spec):
    # No solve, one compile per model, at a moving state (θ̇ = 2e-3 rad/s):
    # - the work accumulator grows at F·v of the end body the model moves (read from its own node view), at a
    #   time when the push is on: the rate of `force_work` along the vector field;
    # - a force that is zero adds its work to the state but changes no motion: every node's acceleration (the
    #   rate of the node view's velocities along the vector field) equals the force-free scene's to round-off.
    pushed = eqx.tree_at(lambda s: s.initial, _forced(spec), jt.Equilibrium(0.05, theta_rate=2e-3))
    zero = eqx.tree_at(lambda s: s.end_body, pushed, jt.EndBody(50.0, jt.ConstantForce([0.0, 0.0, 0.0])))
    model = jt.model_from_spec(spec.partition("+")[0], pushed).sized_for(pushed)
    t = 700.0

    def rates(scene):
        y0, args = _state_and_args(model, scene)
        dy = model.vector_field(t, y0, args)
        work_rate = jax.jvp(lambda y: model.force_work(t, y, args), (y0,), (dy,))[1]
        accelerations = jax.jvp(lambda y: model.observe(t, y, args).velocities, (y0,), (dy,))[1]
        return work_rate, model.observe(t, y0, args), accelerations

    @eqx.filter_jit  # one compile rather than the model's ops one by one
    def all_rates(pushed, zero, free):
        return rates(pushed), rates(zero)[2], rates(free)[2]

    (rate, nodes, _), forced, free = all_rates(pushed, zero, without_end_force(zero))
    last = int(np.sum(np.asarray(nodes.active))) - 1
    r, v = nodes.positions[0], nodes.velocities[0]
    reading = jt.BodyReading(jnp.asarray(t), r, v, r - nodes.positions[last], v - nodes.velocities[last])
    power = float(jnp.dot(pushed.end_body.force(reading) + drag(r, v, 2.0), v))
    assert abs(power) > 1e-4  # the force works here
    assert abs(float(rate) - power) < 1e-12 * abs(power), (float(rate), power)
    forced, free = np.asarray(forced), np.asarray(free)
    assert np.max(np.abs(free)) > 0
    assert np.max(np.abs(forced - free)) < 1e-13 * np.max(np.abs(free))


@pytest.mark.slow  # 5 solves, 60 s of CPU; the default run checks each model's accumulated power above
@pytest.mark.parametrize("model", MODELS + REELED)
def test_force_work_closes_the_energy_budget(model):
    # E + dissipated − deployer work − force work is conserved: the forces' work (0.4–5 J here) is what closes it,
    # to the solver's tolerance (rtol 1e-9: drift below 1e-6 of the work; measured 2e-9–1e-8). The rigid dumbbell
    # and the bead chain deploy (their force work sits beside the deployer's in the state), or retrieve under a
    # reel; the others keep their length (the Ritz budget under a changing length is exact only to ~1e-4 of the
    # deployer's work, docs/ritz.md).
    scene = _forced(model)
    traj = jt.simulate(scene, model.partition("+")[0], t1=2000.0, n_saves=21, rtol=1e-9, atol=1e-9)
    work = np.asarray(traj.force_work)
    budget = np.asarray(traj.budget)
    assert np.max(np.abs(work)) > 0.1
    if model == "bead:3":
        assert traj.stats["inserted"] >= 1  # the work is carried across an insertion
    assert np.max(np.abs(budget - budget[0])) < 1e-6 * np.max(np.abs(work)), (budget - budget[0], work)
    without = budget + work  # the same run's budget with the forces' work left out does not close
    assert np.max(np.abs(without - without[0])) > 1e-2 * np.max(np.abs(work))


def test_drag_tilts_the_dumbbell_by_its_closed_form():
    # Rigid dumbbell in orbit, a drag plate on the end body (C_dA = 10 m² in an air density of 5e-11 kg/m³, ~250
    # km): at rest in the frame the body meets the wind w = (ω − ω_E)(R − z, 0, x), and the balance across the
    # link, 3mω²L sin θ cos θ = F·ê_θ = −½ρ_a(z)C_dA|w|(ω − ω_E)(R cos θ − L), puts it behind the vertical
    # (docs/references.md §9; solved for θ* by bisection). Started there it stays (1e-8 rad over a period), and
    # the line is taut.
    from scipy.optimize import brentq

    m, L, area = 50.0, 1000.0, 10.0
    radius = (3.986004418e14 / OMEGA**2) ** (1 / 3)

    w = OMEGA - 7.2921159e-5

    def balance(theta):  # the closed form: 3mω²L sin θ cos θ − F·ê_θ
        c, s = np.cos(theta), np.sin(theta)
        rho = AIR.density * np.exp(L * c / AIR.scale_height)
        return 3 * m * OMEGA**2 * L * s * c + 0.5 * rho * area * w**2 * np.hypot(radius - L * c, L * s) * (radius * c - L)

    theta_star = brentq(balance, -0.5, 0.0, xtol=1e-15)
    assert -0.2 < theta_star < -0.02  # the drag matters here, and the end body trails
    r = jnp.array([L * np.sin(theta_star), 0.0, L * np.cos(theta_star)])  # the test's drag agrees with the form
    tangential = float(jnp.dot(drag(r, jnp.zeros(3), area), jnp.array([np.cos(theta_star), 0.0, -np.sin(theta_star)])))
    assert abs(3 * m * OMEGA**2 * L * np.sin(theta_star) * np.cos(theta_star) - tangential) < 1e-12 * abs(tangential)
    scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(L, 1e-4, 1e4), jt.EndBody(m, drag_area=area),
                     initial=jt.Equilibrium(theta_star), atmosphere=AIR)
    period = 2 * np.pi / (np.sqrt(3) * OMEGA)
    traj = jt.simulate(scene, "dumbbell", t1=period, n_saves=9, rtol=1e-10, atol=1e-10)
    assert np.max(np.abs(np.asarray(traj.theta) - theta_star)) < 1e-8
    assert float(np.min(np.asarray(traj.tension_end_body))) > 0


def test_saturation_is_smooth_and_bounded():
    limit = 2.0
    sat = jt.Saturated(jt.LinearFeedback(1.0, 0.0, of="position"), limit)
    zero = jnp.zeros(3)

    def at(x):
        return sat(jt.BodyReading(0.0, x, zero, zero, zero))

    big, unit, small = at(jnp.array([-300.0, 400.0, 0.0])), at(jnp.array([-1.2, 1.6, 0.0])), at(jnp.array([1e-3, 0, 0]))
    assert 0.999 * limit < float(jnp.linalg.norm(big)) <= limit
    assert np.isclose(float(jnp.linalg.norm(unit)), limit * np.tanh(1.0))  # |F| = F_lim: F_lim·tanh(1)
    assert np.allclose(np.asarray(big) / np.linalg.norm(big), [0.6, -0.8, 0.0])  # −K x, kept in direction
    assert np.allclose(np.asarray(small), [-1e-3, 0.0, 0.0], rtol=1e-6)  # unchanged far below the limit
    jac = jax.jacfwd(at)(zero)  # finite at zero force: −K there
    assert np.allclose(np.asarray(jac), -np.eye(3))


@pytest.mark.parametrize("body", ["end_body", "platform"])
@pytest.mark.parametrize("force", [
    jt.ConstantForce([1.0, -2.0, 3.0]),
    jt.Saturated(jt.ScheduledForce([0.0, 5.0], [[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]), 0.5),
    jt.LinearFeedback(-0.5, [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]], reference=[0.0, 0.0, 10.0],
                      of="position"),
])
def test_forces_round_trip_through_a_scene_file(body, force):
    scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(10.0, 0.1, 1e3), jt.EndBody(1.0, drag_area=0.5),
                     jt.Platform(False, 20.0, drag_area=1.5), initial=jt.StraightLine(jnp.array([0.0, 0.0, 1.0])),
                     atmosphere=AIR)
    scene = eqx.tree_at(lambda s: getattr(s, body).force, scene, force, is_leaf=lambda x: x is None)
    back = jt.parse_scene(jt.dump_scene(scene)).scene
    leaves, structure = jax.tree_util.tree_flatten(back)
    expected, expected_structure = jax.tree_util.tree_flatten(scene)
    assert structure == expected_structure
    assert all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(leaves, expected))


def test_schedule_interpolates_and_holds():
    force = jt.ScheduledForce([10.0, 20.0], [[0.0, 0.0, 0.0], [2.0, -4.0, 6.0]])
    zero = jnp.zeros(3)
    assert np.allclose(np.asarray(force(jt.BodyReading(15.0, zero, zero, zero, zero))), [1.0, -2.0, 3.0])
    assert np.allclose(np.asarray(force(jt.BodyReading(0.0, zero, zero, zero, zero))), 0.0)
    assert np.allclose(np.asarray(force(jt.BodyReading(99.0, zero, zero, zero, zero))), [2.0, -4.0, 6.0])


@pytest.mark.slow
def test_gradient_through_a_feedback_law():
    # Slow (21 s; the default run is at its budget): tests/test_feedback_laws.py differentiates through a law too.
    # simulate is differentiable, through a feedback law too: d θ(t1)/d(θ0, k_p, k_d) for a libration damped by an
    # end-body thruster (K_p = k_p mω², K_d = k_d mω, saturated at 0.05 N), by reverse mode, equals central
    # differences to 1e-6 at rtol 1e-10 (the differences' truncation, h = 1e-4 relative: ~1e-8).
    m, L = 100.0, 1000.0
    period = 2 * np.pi / (np.sqrt(3) * OMEGA)

    def final_theta(p):
        gains = (p[1] * m * OMEGA**2, p[2] * m * OMEGA)
        law = jt.Saturated(jt.LinearFeedback(*gains, reference=jnp.array([0.0, 0.0, L])), 0.05)
        scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(L, 1e-4, 1e4), jt.EndBody(m, law),
                         initial=jt.Equilibrium(p[0]))
        return jt.simulate(scene, "dumbbell", solver="tsit5", t1=period, n_saves=2, rtol=1e-10, atol=1e-10,
                           max_steps=4096).theta[-1]

    p = np.array([0.1, 1.0, 0.2])
    assert_gradient_matches(final_theta, p, rtol=1e-6)


def test_forces_are_checked_before_anything_runs():
    with pytest.raises(ValueError, match="platform.force and platform.drag_area need platform.kind = 'free'"):
        jt.Platform(True, force=jt.ConstantForce([1.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="end_body.force must be a jtether body force"):
        jt.EndBody(1.0, force=lambda reading: jnp.zeros(3))
    with pytest.raises(ValueError, match="force.times must increase strictly"):
        jt.ScheduledForce([0.0, 0.0], [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="an atmosphere needs field.kind = 'hill'"):
        jt.Scene(jt.UniformGravity(), jt.Tether(10.0, 0.1, 1e3), jt.EndBody(1.0, drag_area=1.0), atmosphere=AIR)
    with pytest.raises(ValueError, match="end_body.drag_area must lie in"):
        jt.EndBody(1.0, drag_area=-1.0)
    with pytest.raises(ValueError, match="force.limit must lie in"):
        jt.Saturated(jt.ConstantForce([1.0, 0.0, 0.0]), 0.0)
    with pytest.raises(ValueError, match="must be a finite number"):
        jt.ConstantForce([np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="Saturated limits a jtether body force"):
        jt.Saturated(3.0, 1.0)
    with pytest.raises(ValueError, match="force.law must be a callable"):
        jt.StateFeedback("mlp", 1.0, 1.0, 1.0)
