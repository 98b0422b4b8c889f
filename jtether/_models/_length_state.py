"""The deployed length, shared by every model: fixed, a prescribed profile L(t), or a deployer with length
dynamics, whose (L, L̇) are the last component of the model's state, scaled by the state's length and time.

A model asks `kinematics` for (L, L̇, L̈) and, under length dynamics, builds a `DeployerReading` and asks
`acceleration` for L̈ = α + β·T_exit; the state component's derivative is `derivative`."""

import jax.numpy as jnp

from .._controllers import AbstractLengthDynamics, DeployerReading
from .._custom_types import Scalar
from .._scene import Scene


def has_length_dynamics(scene: Scene) -> bool:
    """Whether L and L̇ are states (a rate controller, a reel, the tension law), not a profile or a constant."""
    return isinstance(scene.deployer, AbstractLengthDynamics)


def initial_rates(scene: Scene) -> tuple[Scalar, Scalar]:
    """(L, L̇) [m, m/s] at t = 0."""
    if has_length_dynamics(scene):
        return scene.tether.length, scene.deployer.initial_rate
    if scene.variable_length:
        length, rate, _ = scene.deployer.rates(jnp.asarray(0.0), scene.tether.length)
        return length, rate
    return scene.tether.length, jnp.asarray(0.0)


def initial_entry(scene: Scene, length_scale: Scalar, time_scale: Scalar) -> tuple:
    """The state component at t = 0: `((L, L̇T)/L_s,)` under length dynamics, else `()` (append it to the
    state tuple)."""
    if not has_length_dynamics(scene):
        return ()
    length, rate = initial_rates(scene)
    return (jnp.stack([length / length_scale, rate * time_scale / length_scale]),)


def kinematics(t: Scalar, y, scene: Scene, length_scale: Scalar, time_scale: Scalar) -> tuple[Scalar, Scalar,
                                                                                              Scalar]:
    """(L, L̇, L̈) [m, m/s, m/s²] at time `t` for the state `y` (a tuple whose last entry is the length component
    under length dynamics). Under length dynamics L̈ is returned as 0: it depends on the model's exit tension,
    so the model computes it with `acceleration`."""
    if has_length_dynamics(scene):
        entry = y[-1]
        return entry[0] * length_scale, entry[1] * (length_scale / time_scale), jnp.asarray(0.0)
    if scene.variable_length:
        return scene.deployer.rates(t, scene.tether.length)
    return scene.tether.length, jnp.asarray(0.0), jnp.asarray(0.0)


def acceleration_law(reading: DeployerReading, scene: Scene) -> tuple[Scalar, Scalar]:
    """(α [m/s²], β [m/(s² N)]) with L̈ = α + β·T_exit, from the deployer reading the system."""
    return scene.deployer.length_acceleration(reading, scene)


def acceleration(reading: DeployerReading, scene: Scene) -> Scalar:
    """L̈ [m/s²] for a model whose exit tension is `reading.exit_tension` (it does not depend on L̈)."""
    alpha, beta = acceleration_law(reading, scene)
    return alpha + beta * reading.exit_tension


def derivative(rate: Scalar, accel: Scalar, length_scale: Scalar, time_scale: Scalar) -> tuple:
    """The derivative of the length component, `((L̇, L̈T)/L_s,)` (append it to the derivative tuple)."""
    return (jnp.stack([rate, accel * time_scale]) / length_scale,)


def limit_margin(length: Scalar, limits: tuple[Scalar, Scalar]) -> Scalar:
    """A float [m] that crosses zero where the deployed `length` leaves `limits` = (low, high)."""
    low, high = limits
    return jnp.minimum(length - low, high - length)
