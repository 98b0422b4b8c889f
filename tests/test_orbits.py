"""Eccentric reference orbits: the frame's equations against independent integrations (the rigid dumbbell's pitch
equation in the true anomaly; a free point integrated in inertial coordinates, the linearisation's error second
order in its distance), the energy budget with the frame's work in every model, and the scene files."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import jtether as jt
from helpers import budget_rates, convergence_order
from jtether import _run_report

MU = 3.986004418e14
ALTITUDE = 400e3  # m, perigee
ECCENTRICITY = 0.05


def eccentric(e=ECCENTRICITY, nu0=0.0):
    return jt.HillFrame.from_altitude(ALTITUDE, eccentricity=e, true_anomaly=nu0)


def true_anomaly_at(t, n, e, nu0):
    """ν(t) by the test's own Kepler solve (scipy's brentq on E − e sin E = M)."""
    e0 = 2 * np.arctan(np.sqrt((1 - e) / (1 + e)) * np.tan(nu0 / 2))
    mean = e0 - e * np.sin(e0) + n * t
    turns = np.floor((mean + np.pi) / (2 * np.pi))
    m = mean - 2 * np.pi * turns
    big_e = brentq(lambda x: x - e * np.sin(x) - m, -np.pi - 1, np.pi + 1, xtol=1e-15)
    return 2 * np.arctan2(np.sqrt(1 + e) * np.sin(big_e / 2), np.sqrt(1 - e) * np.cos(big_e / 2)) + 2 * np.pi * turns


def test_orbit_matches_keplers_laws():
    # The frame's orbit: a/R = (1 + e cos ν)/(1 − e²), θ̇ = ν̇ = h/R² and θ̈ = ν̈ (the test's ν(t) differentiated
    # by central differences), the perigee altitude as asked.
    field = eccentric(nu0=0.3)
    n, e = float(field.mean_motion), ECCENTRICITY
    a = (MU / n**2) ** (1 / 3)
    assert abs(a * (1 - e) - (6378137.0 + ALTITUDE)) < 1e-6
    for t in [0.0, 1234.5, 5000.0, 9876.0]:
        k, radial_rate, rate, accel, nu = (float(x) for x in field.orbit(jnp.asarray(t)))
        expected = true_anomaly_at(t, n, e, 0.3)
        assert abs(np.angle(np.exp(1j * (nu - expected)))) < 1e-12
        h = 1e-2
        rate_fd = (true_anomaly_at(t + h, n, e, 0.3) - true_anomaly_at(t - h, n, e, 0.3)) / (2 * h)
        h2 = 1.0  # the second difference: truncation (nh)² ~ 1e-6, round-off ~ 1e-8 of ν̈
        accel_fd = (true_anomaly_at(t + h2, n, e, 0.3) - 2 * expected + true_anomaly_at(t - h2, n, e, 0.3)) / h2**2
        assert abs(rate - rate_fd) < 1e-9 * rate
        assert abs(accel - accel_fd) < 1e-5 * abs(accel) + 1e-14
        assert abs(k - (1 + e * np.cos(expected)) / (1 - e**2)) < 1e-14
        radius = a / k
        assert abs(rate * radius**2 - np.sqrt(MU * a * (1 - e**2))) < 1e-9 * rate * radius**2  # h = R²ν̇
        assert abs(radial_rate * n * a - np.sqrt(MU / (a * (1 - e**2))) * e * np.sin(expected)) < 1e-9


def test_keplers_equation_is_solved_to_round_off_for_every_eccentricity():
    # Markley's fixed-cost solver: E − e sin E = M to a few ulps of π over a grid of M in [−π, π], from a circle to
    # e = 0.999 (near-parabolic, where a Newton start at M converges slowest), and dE/dM = 1/(1 − e cos E).
    from jtether._fields import eccentric_anomaly

    means = jnp.linspace(-np.pi, np.pi, 2001)
    for e in (0.0, 0.02, 0.3, 0.7, 0.95, 0.999):
        anomaly = jax.vmap(eccentric_anomaly, in_axes=(0, None))(means, e)
        assert float(jnp.max(jnp.abs(anomaly - e * jnp.sin(anomaly) - means))) < 2e-15, e
        slope = jax.vmap(jax.grad(eccentric_anomaly), in_axes=(0, None))(means, e)
        np.testing.assert_allclose(np.asarray(slope), 1.0 / (1.0 - e * np.cos(np.asarray(anomaly))), rtol=1e-14)


def pitch_in_true_anomaly(nu_span, theta0, theta_rate0, e, n, nus):
    """θ(ν) of the rigid dumbbell by the pitch equation of a rigid body in an elliptic orbit (Brereton and Modi),
    (1 + e cos ν) ψ'' − 2e sin ν (ψ' + 1) + 3 sin ψ cos ψ = 0, ′ = d/dν, for ψ = −θ (jtether's θ turns from nadir
    toward +x, against the orbital motion); integrated in ν by scipy's DOP853 at rtol 1e-12."""
    beta = np.sqrt(1 - e**2)
    nu_rate0 = n * (1 + e * np.cos(nu_span[0])) ** 2 / beta**3

    def rhs(nu, y):
        psi, dpsi = y
        return [dpsi, (2 * e * np.sin(nu) * (dpsi + 1) - 3 * np.sin(psi) * np.cos(psi)) / (1 + e * np.cos(nu))]

    sol = solve_ivp(rhs, nu_span, [-theta0, -theta_rate0 / nu_rate0], method="DOP853", rtol=1e-12, atol=1e-13,
                    t_eval=nus)
    return -sol.y[0]


def test_dumbbell_librates_as_the_pitch_equation_in_the_true_anomaly():
    # A 2 km rigid dumbbell released 10° off nadir at perigee of an e = 0.05 orbit, for two orbits: the forced
    # pitch (the eccentricity drives 2e sin ν) follows the literature's equation in ν to 1e-8 rad (both solved at
    # tight tolerances; the map t → ν by the test's own Kepler solve).
    field = eccentric()
    n, e = float(field.mean_motion), ECCENTRICITY
    scene = jt.Scene(field, jt.Tether(2000.0, 1e-4, 1e5), jt.EndBody(100.0),
                     initial=jt.Equilibrium(np.radians(10.0)))
    t1 = 2 * 2 * np.pi / n
    traj = jt.simulate(scene, "dumbbell", t1=t1, n_saves=41, rtol=1e-11, atol=1e-11)
    t = np.asarray(traj.t)
    nus = np.array([true_anomaly_at(ti, n, e, 0.0) for ti in t])
    expected = pitch_in_true_anomaly((nus[0], nus[-1]), np.radians(10.0), 0.0, e, n, nus)
    theta = np.asarray(traj.theta)
    assert np.max(np.abs(theta - expected)) < 1e-8, np.max(np.abs(theta - expected))
    circular = pitch_in_true_anomaly((nus[0], nus[-1]), np.radians(10.0), 0.0, 0.0, n, nus)
    assert np.max(np.abs(expected - circular)) > 1e-2  # the eccentricity matters here


def frame_axes(nu, e, a):
    """Geocentric position and velocity of the reference point, and the frame's axes (x transverse, y = −normal,
    z nadir) with its rate, in the orbit plane's inertial axes (X to perigee)."""
    p = a * (1 - e**2)
    radius = p / (1 + e * np.cos(nu))
    rhat = np.array([np.cos(nu), np.sin(nu), 0.0])
    that = np.array([-np.sin(nu), np.cos(nu), 0.0])
    h = np.sqrt(MU * p)
    position = radius * rhat
    velocity = np.sqrt(MU / p) * (e * np.sin(nu) * rhat + (1 + e * np.cos(nu)) * that)
    axes = np.stack([that, np.array([0.0, 0.0, -1.0]), -rhat])  # rows: x, y, z of the frame
    return position, velocity, axes, h / radius**2


def test_free_point_follows_the_inertial_two_body_motion_to_second_order():
    # A free point started d away from the reference point (d along z and x, with a velocity offset) moves, in
    # inertial coordinates, under the full −μP/|P|³ (scipy DOP853, rtol 1e-13). The frame's linear equations
    # integrated by jtether's field agree to the linearisation's error, second order in d (d = 250 m … 2 km over
    # one orbit of e = 0.05; measured 5.2 m … 331 m, order 2.00: any error in the linear terms would be first
    # order).
    field = eccentric()
    n, e = float(field.mean_motion), ECCENTRICITY
    a = (MU / n**2) ** (1 / 3)
    t1 = 2 * np.pi / n
    times = np.linspace(0.0, t1, 9)
    accel = jax.jit(lambda t, r, v: field.acceleration(t, r, v))

    def in_frame(d):
        r0 = d * np.array([0.6, 0.0, 0.8])
        v0 = d * n * np.array([0.1, 0.3, -0.2])

        def rhs(t, y):
            return np.concatenate([y[3:], np.asarray(accel(t, jnp.asarray(y[:3]), jnp.asarray(y[3:])))])

        return solve_ivp(rhs, (0.0, t1), np.concatenate([r0, v0]), method="DOP853", rtol=1e-12, atol=1e-9 * d,
                         t_eval=times).y[:3].T, r0, v0

    def inertial(r0, v0):
        position, velocity, axes, rate = frame_axes(0.0, e, a)
        omega = rate * np.array([0.0, 0.0, 1.0])
        p0 = position + axes.T @ r0
        u0 = velocity + axes.T @ v0 + np.cross(omega, axes.T @ r0)

        def rhs(t, y):
            return np.concatenate([y[3:], -MU * y[:3] / np.linalg.norm(y[:3]) ** 3])

        track = solve_ivp(rhs, (0.0, t1), np.concatenate([p0, u0]), method="DOP853", rtol=1e-13, atol=1e-6,
                          t_eval=times).y[:3].T
        out = []
        for t, p in zip(times, track):
            position, _, axes, _ = frame_axes(true_anomaly_at(t, n, e, 0.0), e, a)
            out.append(axes @ (p - position))
        return np.array(out)

    ds = [250.0, 500.0, 1000.0, 2000.0]
    errors = []
    for d in ds:
        linear, r0, v0 = in_frame(d)
        exact = inertial(r0, v0)
        assert np.max(np.abs(exact)) > 10 * d  # it drifts along-track (~32 d in the orbit)
        errors.append(np.max(np.abs(linear - exact)))
        # The neglected terms are O(d/R) of the kept ones, here amplified by that drift.
        assert errors[-1] < 30 * (d / a) * np.max(np.abs(exact)), (d, errors[-1], np.max(np.abs(exact)))
    order, residual = convergence_order(1 / np.asarray(ds), errors)  # errors ∝ d²: order 2 in 1/d
    assert 1.95 < order < 2.05 and residual < 0.05, (order, errors)


MODELS = ["dumbbell", "dumbbell:elastic", "bead:3", "ritz:2", "hybrid:2,4"]
REELED = ["dumbbell+reel", "bead:3+reel"]
# The local balance of the hybrid (13–20 s of compile) under -m slow; its parts are the bead and Ritz models'.
LOCAL = [pytest.param(spec, marks=pytest.mark.slow) if spec.startswith("hybrid") else spec for spec in MODELS + REELED]


def swinging(spec, e=ECCENTRICITY):
    """A damped 1 km line swinging at 2e-3 rad/s in an eccentric orbit, started past perigee (ν₀ = 1 rad, where
    the frame's rate changes fastest); the rigid dumbbell and the bead chain deploy (or retrieve under a reel)."""
    spec, _, reel = spec.partition("+")
    deployer = jt.UniformRate(0.25, 1500.0) if spec in ("bead:3", "dumbbell") else jt.FixedLength()
    if reel:
        deployer = jt.Reel(inertia=0.02, radius=0.1, stored_length=5000.0, min_length=100.0, initial_rate=-0.2,
                           torque=jt.TensionLaw(a=4.0, b=2.0, target_length=600.0))
    return jt.Scene(eccentric(e, 1.0), jt.Tether(1000.0, 1e-3, 1e5, jt.KelvinVoigt(1.0)), jt.EndBody(50.0),
                    initial=jt.Equilibrium(0.05, theta_rate=2e-3), deployer=deployer)


@pytest.mark.parametrize("spec", LOCAL)
def test_every_model_books_the_frames_work(spec):
    # No solve, one compile per model: along the vector field, E + dissipated − deployer work − external work is
    # constant (its rate below 1e-12 of the frame's power), the frame's power being the change of the potential
    # and the Euler force's work; an eccentricity of 0 moves every node as the circular frame does (to round-off).
    scene = swinging(spec)
    model = jt.model_from_spec(spec.partition("+")[0], scene).sized_for(scene)
    round_orbit = eqx.tree_at(lambda s: s.field, scene, eccentric(0.0, 1.0))
    circular = eqx.tree_at(lambda s: s.field, scene, jt.HillFrame(round_orbit.field.mean_motion))
    t = 700.0

    @eqx.filter_jit
    def all_rates(scene, round_orbit, circular):
        # The circular frame's true anomaly starts at 0 and ν₀ = 1 in `round_orbit`: compare at the same phase,
        # which the circular frame has no use for.
        return (budget_rates(model, scene, t), budget_rates(model, round_orbit, t)[2],
                budget_rates(model, circular, t)[2])

    (budget_rate, work_rate, _), round_accel, circular_accel = all_rates(scene, round_orbit, circular)
    assert abs(float(work_rate)) > 1e-5  # the frame works here
    assert abs(float(budget_rate)) < 1e-12 * abs(float(work_rate)), (float(budget_rate), float(work_rate))
    round_accel, circular_accel = np.asarray(round_accel), np.asarray(circular_accel)
    assert np.max(np.abs(round_accel - circular_accel)) < 1e-12 * np.max(np.abs(circular_accel))


@pytest.mark.slow  # 7 solves, ~80 s of CPU; the default run checks each model's local balance above
@pytest.mark.parametrize("spec", MODELS + REELED)
def test_frames_work_closes_the_energy_budget_over_a_run(spec):
    # Over 2000 s in the e = 0.05 orbit the Jacobi energy is not conserved (the frame works on the line: ~0.9 J,
    # 5e-3 of the energy scale (M + m)·3n²L²) and the budget with the frame's work closes to the solver's
    # tolerance: below 1e-7 of that scale at rtol 1e-9 with Tsit5 (measured 4e-12–6e-9), where leaving the work
    # out leaves an error 1e5–1e9 times larger. The hybrid's short links need Kvaerno5, whose error estimate is
    # weaker (the solvers issue: 9.1e-8 at rtol 1e-9), so it runs at rtol 1e-10 (1.3e-8).
    scene = swinging(spec)
    hybrid = spec.startswith("hybrid")
    traj = jt.simulate(scene, spec.partition("+")[0], t1=2000.0, n_saves=21, rtol=1e-10 if hybrid else 1e-9,
                       atol=1e-10 if hybrid else 1e-9, solver="auto" if hybrid else "tsit5")
    budget = _run_report.energy_budget(traj, scene)
    work = np.asarray(traj.force_work)
    assert np.max(np.abs(work)) > 1e-3 * budget["scale"]
    assert budget["relative_worst"] < 1e-7, budget
    without = np.asarray(traj.budget) + work
    assert np.max(np.abs(without - without[0])) > 1e3 * budget["worst"]


def test_orbit_round_trips_through_a_scene_file_and_altitude_is_the_perigees():
    text = """
[field]
kind = "hill"
altitude = 400000.0
eccentricity = 0.05
true_anomaly_deg = 30.0
[tether]
length = 1000.0
density = 0.001
EA = 1e5
[end_body]
mass = 50.0
"""
    field = jt.parse_scene(text).scene.field
    a = (MU / float(field.mean_motion) ** 2) ** (1 / 3)
    assert abs(a * (1 - 0.05) - (6378137.0 + 400e3)) < 1e-6
    assert abs(float(field.true_anomaly) - np.radians(30.0)) < 1e-15
    back = jt.parse_scene(jt.dump_scene(jt.parse_scene(text).scene)).scene.field
    for name in ("mean_motion", "eccentricity", "true_anomaly"):
        assert np.isclose(float(getattr(back, name)), float(getattr(field, name)), rtol=1e-15, atol=0)
    by_axis = jt.parse_scene(text.replace("altitude = 400000.0", f"semi_major_axis = {a!r}")).scene.field
    assert np.isclose(float(by_axis.mean_motion), float(field.mean_motion), rtol=1e-14)


@pytest.mark.slow  # 57 s, the reverse-mode compile; the default run checks the frame's values and a body-force gradient
def test_gradient_through_the_orbit_and_the_current():
    # simulate is differentiable through the eccentric frame (Kepler's equation by Markley's fixed-cost solver)
    # and through the loads along the line: d θ(t1)/d(e, ν₀, I) for a rigid dumbbell carrying a current, over one
    # libration period, by reverse mode, equals central differences to 1e-6 at rtol 1e-10 (the differences'
    # truncation at h = 1e-4 relative: ~1e-8).
    from helpers import assert_gradient_matches

    period = 2 * np.pi / (np.sqrt(3) * float(eccentric().mean_motion))

    def final_theta(p):
        field = jt.HillFrame(eccentric().mean_motion, eccentricity=p[0], true_anomaly=p[1])
        scene = jt.Scene(field, jt.Tether(2000.0, 1e-4, 1e5, current=p[2]), jt.EndBody(100.0),
                         initial=jt.Equilibrium(0.1), magnetic_field=jt.MagneticDipole())
        return jt.simulate(scene, "dumbbell", solver="tsit5", t1=period, n_saves=2, rtol=1e-10, atol=1e-10,
                           max_steps=4096).theta[-1]

    assert_gradient_matches(final_theta, np.array([0.05, 0.7, 2.0]), rtol=1e-6)
