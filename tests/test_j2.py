"""J2 on the reference orbit and on the differential gravity: the frame's equations against a free point and the
reference point integrated in geocentric inertial coordinates under gravity to J2 (the test's own closed-form
acceleration), the frame without J2 reducing to the Keplerian one, the energy budget with the frame's work, a run
through the engine, and the scene files (docs/models.md §15)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import jtether as jt
from helpers import budget_rates, convergence_order
from jtether import _reference_orbit
from jtether._solve import for_span

MU, RE, J2 = 3.986004418e14, 6378137.0, 1.08262668e-3
ALTITUDE, ECCENTRICITY = 400e3, 0.01
INCLINATION, PERIGEE, ANOMALY = np.radians(51.6), np.radians(30.0), np.radians(20.0)


def j2_frame(**kwargs):
    orbit = dict(eccentricity=ECCENTRICITY, true_anomaly=ANOMALY, inclination=INCLINATION,
                 argument_of_perigee=PERIGEE, j2=True)
    return jt.HillFrame.from_altitude(ALTITUDE, **{**orbit, **kwargs})


def gravity(p):
    """−∇ of μ/r (1 − J2 (Rₑ/r)² P₂(Z/r)), written out."""
    r2 = p @ p
    r = np.sqrt(r2)
    k = 1.5 * J2 * RE**2 / r2
    z2 = p[2] ** 2 / r2
    return -MU * p / r**3 * np.array([1 + k * (1 - 5 * z2), 1 + k * (1 - 5 * z2), 1 + k * (3 - 5 * z2)])


def epoch(a, e, i, w, nu):
    """Geocentric (R, V) of the osculating orbit (Ω = 0) by rotation matrices R₃(0) R₁(i) R₃(ω) of the perifocal
    frame."""
    p = a * (1 - e**2)
    radius = p / (1 + e * np.cos(nu))
    perifocal_r = radius * np.array([np.cos(nu), np.sin(nu), 0.0])
    perifocal_v = np.sqrt(MU / p) * np.array([-np.sin(nu), e + np.cos(nu), 0.0])
    rot_w = np.array([[np.cos(w), -np.sin(w), 0], [np.sin(w), np.cos(w), 0], [0, 0, 1]])
    rot_i = np.array([[1, 0, 0], [0, np.cos(i), -np.sin(i)], [0, np.sin(i), np.cos(i)]])
    return rot_i @ rot_w @ perifocal_r, rot_i @ rot_w @ perifocal_v


def frame_of(position, velocity):
    """The orbit frame's axes (rows x, y, z) and angular velocity in its own axes: about the orbit normal at
    |H|/R², about the radial at R (A·Ĥ)/|H| (the normal turning under the out-of-plane pull of J2)."""
    h = np.cross(position, velocity)
    nadir = -position / np.linalg.norm(position)
    y = -h / np.linalg.norm(h)
    axes = np.stack([np.cross(y, nadir), y, nadir])
    radius = np.linalg.norm(position)
    omega_h = np.linalg.norm(h) / radius**2
    omega_r = radius * (gravity(position) @ (h / np.linalg.norm(h))) / np.linalg.norm(h)
    return axes, np.array([0.0, -omega_h, -omega_r])  # ĥ = −y, R̂ = −z


@pytest.mark.slow  # 30 s; the default run checks the J2 frame against an inertial integration (below)
def test_frame_without_j2_is_the_keplerian_frame():
    # The J2 machinery with the coefficient set to 0 (the reference orbit tabulated by RK4 and interpolated by
    # quintic Hermite) moves points as the eccentric frame's closed forms do, between knots and at them: to
    # 1e-8 relative, the RK4 drift of the reference point along its orbit being ~2e-10 of R an orbit.
    field = j2_frame()
    kepler = jt.HillFrame.from_altitude(ALTITUDE, eccentricity=ECCENTRICITY, true_anomaly=ANOMALY)
    t1 = 6000.0
    keplerian_gravity = _reference_orbit.Gravity(jnp.asarray(MU), jnp.asarray(RE), jnp.asarray(0.0))
    table = _reference_orbit.tabulate(keplerian_gravity, field._epoch_state(), 0.0, t1, field.span_size(0.0, t1))
    r = jnp.array([[100.0, 20.0, -300.0], [5.0, -7.0, 40.0]])
    v = jnp.array([[0.1, 0.2, -0.3], [1e-2, 3e-2, -2e-2]])

    @jax.jit
    def both(t):
        (w, gradient), (w_dot, _) = (_reference_orbit.unpack(q) for q in table.frame_and_rate(t))
        accel = r @ gradient - 2 * jnp.cross(w, v) - jnp.cross(w_dot, r) - jnp.cross(w, jnp.cross(w, r))
        k, _, rate, rate_dot, _ = kepler.orbit(t)
        return accel, kepler.acceleration(t, r, v), w, rate, w_dot, rate_dot

    for t in [0.0, 777.7, 3000.0, 5999.0]:
        accel, expected, omega, rate, omega_rate, rate_dot = both(jnp.asarray(t))
        assert np.max(np.abs(accel - expected)) < 1e-8 * np.max(np.abs(expected)), t
        assert abs(float(omega[1]) + float(rate)) < 1e-9 * float(rate)
        assert abs(float(omega_rate[1]) + float(rate_dot)) < 1e-6 * abs(float(rate_dot))
        assert abs(float(omega[0])) + abs(float(omega[2])) < 1e-15 * float(rate)


def test_free_point_follows_the_inertial_j2_motion_to_second_order():
    # A free point started d away from the reference point moves, in geocentric inertial coordinates, under
    # gravity to J2; so does the reference point (scipy DOP853, rtol 1e-13, the test's own J2 acceleration and
    # frame). The frame's linear equations under jtether's J2 field agree to the linearisation's error, second
    # order in d (d = 31.25 m … 250 m over one orbit at 51.6°, e = 0.01; measured 0.053 m … 3.4 m, order 2.00):
    # an error in the linear terms (the frame's rates, the J2 gradient) would be first order. The Keplerian frame,
    # which leaves J2 out, is first-order wrong: 3.45 m at d = 125 m (0.85 m with J2), ≥ 10× the J2 frame's error
    # at d = 31.25 m.
    field = j2_frame()
    kepler = jt.HillFrame.from_altitude(ALTITUDE, eccentricity=ECCENTRICITY, true_anomaly=ANOMALY)
    n = float(field.mean_motion)
    a = (MU / n**2) ** (1 / 3)
    t1 = 2 * np.pi / n
    times = np.linspace(0.0, t1, 9)
    prepared = field.over(0.0, t1, field.span_size(0.0, t1))
    accelerations = {name: jax.jit(lambda t, r, v, f=f: f.acceleration(t, r, v))
                     for name, f in (("j2", prepared), ("kepler", kepler))}
    position, velocity = epoch(a, ECCENTRICITY, INCLINATION, PERIGEE, ANOMALY)
    axes0, omega0 = frame_of(position, velocity)
    assert np.allclose(np.asarray(prepared.frame_motion(0.0)[0]), omega0, rtol=0, atol=1e-12 * n)

    def inertial(y0):
        def rhs(t, y):
            return np.concatenate([y[3:], gravity(y[:3])])
        return solve_ivp(rhs, (0.0, t1), y0, method="DOP853", rtol=1e-13, atol=1e-7, t_eval=times).y.T

    reference = inertial(np.concatenate([position, velocity]))

    def in_frame(name, r0, v0):
        accel = accelerations[name]

        def rhs(t, y):
            return np.concatenate([y[3:], np.asarray(accel(t, jnp.asarray(y[:3]), jnp.asarray(y[3:])))])
        d = np.linalg.norm(r0)
        return solve_ivp(rhs, (0.0, t1), np.concatenate([r0, v0]), method="DOP853", rtol=1e-12, atol=1e-9 * d,
                         t_eval=times).y[:3].T

    ds = [31.25, 62.5, 125.0, 250.0]
    errors = []
    for d in ds:
        r0 = d * np.array([0.6, 0.3, 0.74])
        v0 = d * n * np.array([0.1, 0.3, -0.2])
        p0 = position + axes0.T @ r0
        u0 = velocity + axes0.T @ (v0 + np.cross(omega0, r0))
        track = inertial(np.concatenate([p0, u0]))
        exact = np.array([frame_of(ref[:3], ref[3:])[0] @ (p[:3] - ref[:3]) for ref, p in zip(reference, track)])
        assert np.max(np.abs(exact)) > 10 * d  # it drifts along-track
        errors.append(np.max(np.abs(in_frame("j2", r0, v0) - exact)))
        if d == ds[0]:
            kepler_error = np.max(np.abs(in_frame("kepler", r0, v0) - exact))
        assert errors[-1] < 30 * (d / a) * np.max(np.abs(exact)), (d, errors[-1])
    order, residual = convergence_order(1 / np.asarray(ds), errors)
    assert 1.95 < order < 2.05 and residual < 0.05, (order, errors)
    assert kepler_error > 10 * errors[0], (kepler_error, errors)


# The default run books two models (the frame is the same field for all); the others under -m slow.
MODELS = ["dumbbell:elastic", "bead:3", *(pytest.param(spec, marks=pytest.mark.slow)
                                          for spec in ("dumbbell", "ritz:2", "hybrid:2,4"))]


def swinging(spec):
    """A damped 1 km line swinging in the J2 frame; the rigid dumbbell and the bead chain deploy."""
    deployer = jt.UniformRate(0.25, 1500.0) if spec in ("bead:3", "dumbbell") else jt.FixedLength()
    return jt.Scene(j2_frame(), jt.Tether(1000.0, 1e-3, 1e5, jt.KelvinVoigt(1.0)), jt.EndBody(50.0),
                    initial=jt.Equilibrium(0.05, 0.02, theta_rate=2e-3), deployer=deployer)


@pytest.mark.parametrize("spec", MODELS)
def test_every_model_books_the_j2_frames_work(spec):
    # Along the vector field, E + dissipated − deployer work − external work is constant (its rate below 1e-12 of
    # the frame's power): the frame's power is ∂U/∂t (Γ and ω change along the J2 orbit) plus the Euler force's
    # work.
    scene = swinging(spec)
    model = jt.model_from_spec(spec, scene).sized_for(scene)
    t = 700.0
    scene = for_span(scene, jnp.asarray(0.0), jnp.asarray(2000.0), scene.field.span_size(0.0, 2000.0))
    budget_rate, work_rate, _ = eqx.filter_jit(budget_rates)(model, scene, t)
    assert abs(float(work_rate)) > 1e-6
    assert abs(float(budget_rate)) < 1e-12 * abs(float(work_rate)), (float(budget_rate), float(work_rate))


def test_a_j2_run_closes_its_energy_budget_and_is_refused_unprepared():
    # Through the engine: a rigid dumbbell swinging out of plane over 2000 s in the J2 frame; the budget with
    # the frame's work closes to the solver's tolerance (below 1e-7 of (M + m)·3n²L² at rtol 1e-9), and the
    # frame's work is far above it. Evaluated at t ≠ 0 before its orbit is tabulated, a J2 frame says so.
    from jtether import _run_report
    scene = swinging("dumbbell:elastic")
    traj = jt.simulate(scene, "dumbbell", t1=2000.0, n_saves=11, rtol=1e-9, atol=1e-9, solver="tsit5")
    budget = _run_report.energy_budget(traj, scene)
    assert np.max(np.abs(np.asarray(traj.force_work))) > 1e-4 * budget["scale"]
    assert budget["relative_worst"] < 1e-7, budget
    with pytest.raises(Exception, match="before its reference orbit was tabulated"):
        jax.block_until_ready(scene.field.acceleration(10.0, jnp.zeros((1, 3)), jnp.zeros((1, 3))))


def test_j2_round_trips_through_a_scene_file():
    text = """
[field]
kind = "hill"
altitude = 400000.0
eccentricity = 0.01
true_anomaly_deg = 20.0
j2 = true
inclination_deg = 51.6
argument_of_perigee_deg = 30.0
[tether]
length = 1000.0
density = 0.001
EA = 1e5
[end_body]
mass = 50.0
"""
    field = jt.parse_scene(text).scene.field
    assert field.j2 and abs(float(field.inclination) - INCLINATION) < 1e-15
    back = jt.parse_scene(jt.dump_scene(jt.parse_scene(text).scene)).scene.field
    assert back.j2
    for name in ("mean_motion", "eccentricity", "true_anomaly", "inclination", "argument_of_perigee"):
        assert np.isclose(float(getattr(back, name)), float(getattr(field, name)), rtol=1e-15, atol=0)
    with pytest.raises(ValueError, match="only under J2"):
        jt.parse_scene(text.replace("j2 = true", "j2 = false"))
    with pytest.raises(ValueError, match="field.inclination_deg"):
        jt.parse_scene(text.replace("51.6", "181.0"))


@pytest.mark.slow  # 24 s (the table's compile for three values)
def test_the_environment_sees_the_j2_orbit():
    # At t = 0 the J2 frame's reference point is on the osculating Keplerian orbit: the dipole it sees (through
    # the reference orbit's geocentric positions) is the one the Keplerian frame sees at the same inclination and
    # argument of latitude, and the air's density and wind are the eccentric frame's, to round-off.
    field = j2_frame()
    kepler = jt.HillFrame.from_altitude(ALTITUDE, eccentricity=ECCENTRICITY, true_anomaly=ANOMALY)
    dipole = jt.MagneticDipole(inclination=INCLINATION, tilt=0.17, argument_of_latitude=PERIGEE + ANOMALY)
    air = jt.ExponentialAtmosphere(5e-11, 5e4)
    r = jnp.array([[100.0, 20.0, -300.0], [5.0, -7.0, 4000.0]])
    v = jnp.array([[0.1, 0.2, -0.3], [1e-2, 3e-2, -2e-2]])
    b_j2, b_kepler = dipole.field(0.0, r, field), dipole.field(0.0, r, kepler)
    assert np.max(np.abs(b_j2 - b_kepler)) < 1e-12 * np.max(np.abs(b_kepler))
    assert np.allclose(air.air_density(0.0, r, field), air.air_density(0.0, r, kepler), rtol=1e-12, atol=0)
    assert np.allclose(air.wind(0.0, r, v, field), air.wind(0.0, r, v, kepler), rtol=1e-12, atol=1e-9)
    with pytest.raises(ValueError, match="seen from the frame's own reference orbit"):
        jt.Scene(field, jt.Tether(1000.0, 1e-3, 1e5, current=1.0), jt.EndBody(50.0),
                 magnetic_field=jt.MagneticDipole(inclination=0.5))


@pytest.mark.slow  # ~70 s: a reverse-mode gradient through the tabulated orbit; the default run checks its values
def test_gradient_through_the_j2_orbit():
    # simulate is differentiable through the J2 frame (the RK4 scan that tabulates the reference orbit, the nested
    # derivatives at its knots, the interpolation): d(θ + φ)(t1)/d(i, ω, e) for a rigid dumbbell started 0.1 rad
    # off nadir in plane, over one libration period (J2 turns the orbit plane, which drives φ), by reverse mode,
    # equals central differences to 1e-6 at rtol 1e-10.
    from helpers import assert_gradient_matches

    period = 2 * np.pi / (np.sqrt(3) * float(j2_frame().mean_motion))

    def final_angles(p):
        field = jt.HillFrame(j2_frame().mean_motion, eccentricity=p[2], true_anomaly=ANOMALY, inclination=p[0],
                             argument_of_perigee=p[1], j2=True)
        scene = jt.Scene(field, jt.Tether(2000.0, 1e-4, 1e5), jt.EndBody(100.0), initial=jt.Equilibrium(0.1))
        traj = jt.simulate(scene, "dumbbell", solver="tsit5", t1=period, n_saves=2, rtol=1e-10, atol=1e-10,
                           max_steps=4096)
        return traj.theta[-1] + traj.phi[-1]

    assert_gradient_matches(final_angles, np.array([INCLINATION, PERIGEE, ECCENTRICITY]), rtol=1e-6)
