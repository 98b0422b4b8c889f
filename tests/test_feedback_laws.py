"""Feedback laws of any shape for every actuator: the deployer's length acceleration (`FeedbackRateController`),
the reel's tension (`FeedbackTensionLaw`), the tether's current (`FeedbackCurrent`) and the end body's thrust
(`StateFeedback`) take any equinox module. Their affine special cases are exactly the fixed-form laws, their
limits are smooth and bounded, and gradients flow to the module's weights."""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jtether as jt
from helpers import OMEGA, assert_gradient_matches

TARGET, MASS = 100.0, 25.0


def linear(weights, bias):
    """eqx.nn.Linear(4 or 6, 'scalar') with the given weights and bias."""
    layer = eqx.nn.Linear(len(weights), "scalar", key=jax.random.key(0))
    return eqx.tree_at(lambda m: (m.weight, m.bias), layer,
                       (jnp.asarray(weights, float).reshape(1, -1), jnp.asarray(bias, float).reshape(1)))


def reel(torque):
    return jt.Reel(inertia=0.05, radius=0.15, stored_length=2000.0, min_length=50.0, initial_rate=-0.5, torque=torque)


def retrieval(deployer):
    return jt.Scene(jt.HillFrame(OMEGA), jt.Tether(1000.0, 1e-4, 1e4), jt.EndBody(MASS),
                    initial=jt.Equilibrium(0.1, theta_rate=0.2 * OMEGA), deployer=deployer)


def readings(n=5):
    """Random deployer readings around a 1 km line librating by up to 0.3 rad."""
    rng = np.random.default_rng(3)
    out = []
    for _ in range(n):
        theta = rng.uniform(-0.3, 0.3)
        length = rng.uniform(100.0, 1000.0)
        position = length * np.array([np.sin(theta), 0.0, np.cos(theta)])
        velocity = rng.normal(size=3) * OMEGA * length * 0.1
        out.append(jt.DeployerReading(jnp.asarray(0.0), jnp.asarray(length), jnp.asarray(rng.normal() * 0.5),
                                      jnp.asarray(position), jnp.asarray(velocity), jnp.zeros(3),
                                      jnp.asarray(rng.uniform(0.01, 0.1)), jnp.asarray(1e-6)))
    return out


@pytest.mark.slow
def test_the_affine_laws_are_the_fixed_form_laws():
    # Slow (42 s): the shaped laws' own gradient test stays in the default run.
    # T_c = mω²L_c·law(λ, ρ, (1 + λ)θ, (1 + λ)θ̇/ω) with weights (a, b, c, d) and bias 3 is TensionLaw(a, b, c, d),
    # and L̈ = −ω²L_c·law(λ, ρ, θ, θ̇/ω) with weights g, bias 0 is LinearRateController(g): the same commands at
    # random readings, and the same retrieval (rigid dumbbell, one tenth of an orbit) to round-off.
    gains = (4.0, 4.0, -1.5, 3.0)
    fixed = jt.TensionLaw(*gains[:2], TARGET, c=gains[2], d=gains[3])
    shaped = jt.FeedbackTensionLaw(linear(gains, 3.0), TARGET)
    rate_gains = (1.0, 2.0, -0.5, 0.3)
    fixed_rate = jt.LinearRateController(rate_gains, TARGET, 50.0, 2000.0, initial_rate=-0.5)
    shaped_rate = jt.FeedbackRateController(linear(rate_gains, 0.0), TARGET, 50.0, 2000.0, initial_rate=-0.5)
    scene = retrieval(reel(fixed))
    for reading in readings():
        assert np.isclose(float(shaped.commanded_tension(reading, scene)), float(fixed.commanded_tension(reading, scene)),
                          rtol=1e-14, atol=0)
        assert np.isclose(float(shaped_rate.acceleration(reading, scene)),
                          float(fixed_rate.acceleration(reading, scene)), rtol=1e-13, atol=0)
    t1 = 0.1 * 2 * np.pi / OMEGA
    for a, b in ((fixed, shaped), (fixed_rate, shaped_rate)):
        runs = [jt.simulate(retrieval(reel(law) if isinstance(law, jt.AbstractTorqueLaw) else law), "dumbbell",
                            t1=t1, n_saves=5, solver="tsit5", rtol=1e-10, atol=1e-10) for law in (a, b)]
        assert np.max(np.abs(np.asarray(runs[0].positions) - np.asarray(runs[1].positions))) < 1e-9
        assert np.max(np.abs(np.asarray(runs[0].length) - np.asarray(runs[0].length[0]))) > 1.0  # it moves


def test_limits_are_smooth_and_bounded():
    # A limit F_lim·tanh(x/F_lim): far below it the command passes, far above it is held at the limit, and the
    # law's gradient is finite everywhere.
    law = jt.FeedbackTensionLaw(linear((4.0, 4.0, 0.0, 0.0), 3.0), TARGET, limit=0.02)
    scene = retrieval(reel(law))
    mechanism = scene.deployer
    torques = [float(law(r, mechanism, scene)) for r in readings()]
    assert all(abs(t) < 0.02 for t in torques)
    big = float(jt.FeedbackTensionLaw(linear((4.0, 4.0, 0.0, 0.0), 3e3), TARGET, limit=0.02)(
        readings(1)[0], mechanism, scene))
    assert 0.02 * (1 - 1e-12) < big <= 0.02
    free = jt.FeedbackTensionLaw(linear((4.0, 4.0, 0.0, 0.0), 3.0), TARGET, limit=1e6)
    reading = readings(1)[0]
    assert np.isclose(float(free(reading, mechanism, scene)), float(mechanism.radius * free.commanded_tension(
        reading, scene)), rtol=1e-9)
    current = jt.FeedbackCurrent(linear(np.ones(6), 0.0), 100.0, 1 / OMEGA, 1.0, limit=2.0)
    zero = jnp.zeros(3)
    far = jt.BodyReading(0.0, zero, zero, jnp.array([1e6, 0.0, 0.0]), zero)
    assert 2.0 * (1 - 1e-12) < float(current(far)) <= 2.0
    near = jt.BodyReading(0.0, zero, zero, jnp.array([1.0, 0.0, 2.0]), jnp.array([0.0, 0.0, OMEGA * 100.0]))
    assert np.isclose(float(current(near)), 2.0 * np.tanh((0.01 + 0.02 + 1.0) / 2.0), rtol=1e-14)


def final_theta(p, adjoint=None):
    """θ(t1) of the reel retrieval over a tenth of an orbit under a tension law given as eqx.nn.Linear(p[:4], p[4]),
    through the rigid dumbbell (rtol 1e-10)."""
    law = jt.FeedbackTensionLaw(linear(p[:4], p[4]), TARGET)
    return jt.simulate(retrieval(reel(law)), "dumbbell", t1=0.1 * 2 * np.pi / OMEGA, n_saves=2, solver="tsit5",
                       rtol=1e-10, atol=1e-10, max_steps=4096, adjoint=adjoint).theta[-1]


WEIGHTS = np.array([4.0, 4.0, -1.0, 3.0, 3.0])


def test_directional_derivative_reaches_the_modules_weights():
    # Forward mode along a direction that moves every weight and the bias equals the central difference along it to
    # 1e-6 (the default run's check; reverse mode, the full gradient, is `-m slow` below: its compile is ~30 s of
    # the default run on the slowed 2-core machine).
    direction = np.array([0.3, -0.5, 0.2, 0.7, -0.4])
    forward = lambda p: final_theta(p, dfx.ForwardMode())  # noqa: E731
    _, derivative = eqx.filter_jit(lambda p, d: jax.jvp(forward, (p,), (d,)))(jnp.asarray(WEIGHTS),
                                                                              jnp.asarray(direction))
    h = 1e-4
    fd = (float(final_theta(jnp.asarray(WEIGHTS + h * direction)))
          - float(final_theta(jnp.asarray(WEIGHTS - h * direction)))) / (2 * h)
    assert abs(float(derivative) - fd) < 1e-6 * abs(fd), (float(derivative), fd)


@pytest.mark.slow
def test_gradient_reaches_the_modules_weights():
    # d θ(t1)/d(weights, bias) by reverse mode equals central differences to 1e-6.
    assert_gradient_matches(final_theta, WEIGHTS, rtol=1e-6)


def test_feedback_laws_are_checked_and_left_out_of_scene_files():
    with pytest.raises(ValueError, match="deployment.law must be a callable"):
        jt.FeedbackTensionLaw("mlp", TARGET)
    with pytest.raises(ValueError, match="deployment.limit must"):
        jt.FeedbackRateController(linear(np.ones(4), 0.0), TARGET, 50.0, 2000.0, limit=0.0)
    with pytest.raises(ValueError, match="tether.current.length_scale must"):
        jt.FeedbackCurrent(linear(np.ones(6), 0.0), -1.0, 1.0, 1.0)
    vector_law = jt.FeedbackTensionLaw(eqx.nn.Linear(4, 2, key=jax.random.key(0)), TARGET)
    with pytest.raises(ValueError, match="must return one number"):
        vector_law.commanded_tension(readings(1)[0], retrieval(reel(vector_law)))
    text = jt.dump_scene(retrieval(reel(jt.FeedbackTensionLaw(linear(np.ones(4), 3.0), TARGET))))
    assert "# [deployment]: a reel driven by FeedbackTensionLaw" in text
    assert jt.parse_scene(text).scene.deployer == jt.FixedLength()
