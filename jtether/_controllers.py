"""Deployers whose length is a state: a rate controller ξ̈ = f(r, ṙ, r̈, t; params) (seed Eq. 2.16) and a capstan
reel driven by a torque law (seed §2.4, Eq. 2.34), of which the tension control law is one.

The deployed (unstretched) length L and its rate L̇ are integrated with the tether; L̈ comes from the deployer,
reading the system through a `DeployerReading`. Every deployer here gives L̈ in the form α + β·T_exit (T_exit the
tension at the deployer exit), so that a model whose exit tension is itself unknown (the rigid dumbbell, where it
is the link's constraint force) can solve for both. Array fields are the parameters optax tunes.
"""

import abc
from collections.abc import Callable

import equinox as eqx
import jax.numpy as jnp

from ._custom_types import Array, Float, Scalar
from ._deployers import AbstractDeployer
from ._fields import HillFrame
from ._validation import check_nonnegative, check_positive, check_real, is_concrete


class DeployerReading(eqx.Module):
    """What a deployer sees at time `t` [s]: the deployed length `length` [m] and its rate `rate` [m/s]; the end
    body's position [m], velocity [m/s] and acceleration [m/s²] in the common frame; the tension `exit_tension`
    [N] and strain `exit_strain` of the tether at the deployer exit.

    For the rigid dumbbell, whose exit tension depends on L̈ itself, `exit_tension` and `acceleration` are their
    values at L̈ = 0 (what a tensiometer and an accelerometer read before the reel responds).
    """

    t: Scalar
    length: Scalar
    rate: Scalar
    position: Float[Array, "3"]
    velocity: Float[Array, "3"]
    acceleration: Float[Array, "3"]
    exit_tension: Scalar
    exit_strain: Scalar

    @property
    def theta(self) -> Scalar:
        """In-plane libration angle [rad] of the end body (from nadir toward +x)."""
        return jnp.arctan2(self.position[0], self.position[2])

    @property
    def theta_rate(self) -> Scalar:
        """dθ/dt [rad/s] in the rotating frame."""
        x, z = self.position[0], self.position[2]
        return (z * self.velocity[0] - x * self.velocity[2]) / (x**2 + z**2)


class AbstractLengthDynamics(AbstractDeployer):
    """A deployer whose length L and rate L̇ are states, with L̈ = α + β·T_exit from `length_acceleration`.

    The deployed length must stay in [`min_length`, `max_length`]: a run that reaches either end stops with an
    error saying so (the bead model's capacity follows from `max_length`).
    """

    initial_rate: eqx.AbstractVar[Scalar]

    @abc.abstractmethod
    def length_limits(self, initial_length: Scalar) -> tuple[Scalar, Scalar]:
        """(min_length, max_length) [m]."""

    def length_range(self, initial_length: float) -> tuple[float, float]:
        """`length_limits` as concrete floats (for capacities)."""
        low, high = self.length_limits(initial_length)
        return float(low), float(high)

    def longest_length(self, initial_length):
        return self.length_limits(initial_length)[1]

    @abc.abstractmethod
    def length_acceleration(self, reading: DeployerReading, scene) -> tuple[Scalar, Scalar]:
        """(α [m/s²], β [m/(s² N)]) with L̈ = α + β·T_exit."""

    def kink_times(self, initial_length: Scalar) -> Float[Array, " kinks"]:
        return jnp.zeros(0)

    def check_scene(self, scene) -> None:
        """Raise `ValueError` if this deployer cannot act in `scene` (concrete values only)."""
        low, high = self.length_range(scene.tether.length)
        if not low < float(scene.tether.length) < high:
            raise ValueError(f"tether.length = {float(scene.tether.length):g} m must lie strictly inside the "
                             f"deployer's length limits ({low:g}, {high:g}) m")


def _mean_motion(scene, who):
    if not isinstance(scene.field, HillFrame):
        raise ValueError(f"{who} is written in the orbit's mean motion ω: it needs field.kind = 'hill'")


class AbstractRateController(AbstractLengthDynamics):
    """Prescribes L̈ = f(reading) directly (seed Eq. 2.16 with ξ̈ = −L̈): the deployer mechanism supplies whatever
    force that takes, so β = 0 and the exit tension is only read, never a constraint."""

    @abc.abstractmethod
    def acceleration(self, reading: DeployerReading, scene) -> Scalar:
        """L̈ [m/s²]."""

    def length_acceleration(self, reading, scene):
        return self.acceleration(reading, scene), jnp.asarray(0.0)


class LinearRateController(AbstractRateController):
    """Linear feedback of length and libration onto the length acceleration, in the orbit's units:

        L̈ = −ω² L_c · (g₀ (L/L_c − 1) + g₁ L̇/(ω L_c) + g₂ θ + g₃ θ̇/ω),

    with θ, θ̇ the end body's in-plane libration angle and rate. g₀, g₁ > 0 alone give a damped approach of L to the
    target L_c; g₂, g₃ feed libration back into the length. In the Hill frame the linearised libration is
    θ̈ = −3ω²θ + 2ωL̇/L (the Coriolis force of paying out), so a length rate opposing θ̇ damps it: g₂ < 0 does
    (the closed loop's characteristic polynomial is in docs/models.md).

    **Arguments:** `gains` (g₀, g₁, g₂, g₃), dimensionless; `target_length` L_c [m] > 0; `min_length`,
    `max_length` [m], 0 < min < max; `initial_rate` L̇(0) [m/s].
    """

    gains: Float[Array, "4"] = eqx.field(converter=jnp.asarray)
    target_length: Scalar = eqx.field(converter=jnp.asarray)
    min_length: Scalar = eqx.field(converter=jnp.asarray)
    max_length: Scalar = eqx.field(converter=jnp.asarray)
    initial_rate: Scalar = eqx.field(converter=jnp.asarray, default=0.0)

    def __check_init__(self):
        if self.gains.shape != (4,):
            raise ValueError(f"deployment.gains must hold 4 numbers (g0, g1, g2, g3); got shape {self.gains.shape}")
        check_real("deployment.gains", self.gains)
        check_positive("deployment.target_length", self.target_length)
        check_positive("deployment.min_length", self.min_length)
        check_real("deployment.initial_rate", self.initial_rate)
        if is_concrete((self.min_length, self.max_length)):
            check_real("deployment.max_length", self.max_length, low=float(self.min_length), low_open=True)

    def length_limits(self, initial_length):
        return self.min_length, self.max_length

    def check_scene(self, scene):
        _mean_motion(scene, "the linear rate controller")
        super().check_scene(scene)

    def acceleration(self, reading, scene):
        omega, target = scene.field.mean_motion, self.target_length
        features = jnp.stack([reading.length / target - 1.0, reading.rate / (omega * target), reading.theta,
                              reading.theta_rate / omega])
        return -(omega**2) * target * jnp.dot(self.gains, features)


def _smooth_limit(value, limit):
    """`limit`·tanh(value/`limit`) (None: `value`): bounded by the limit, the identity far below it."""
    return value if limit is None else limit * jnp.tanh(value / limit)


def _scalar_output(law, features, who):
    out = jnp.asarray(law(features))
    if out.size != 1:
        raise ValueError(f"{who}'s law must return one number (e.g. eqx.nn.MLP(4, 'scalar', …)); got shape "
                         f"{out.shape}")
    return out.reshape(())


def _check_law(who, law):
    if not callable(law):
        raise ValueError(f"{who} must be a callable (an equinox module such as eqx.nn.MLP(4, 'scalar', …)); got "
                         f"{law!r}")


def _check_limit(who, limit):
    if limit is not None:
        check_positive(who, limit)


class FeedbackRateController(AbstractRateController):
    """A rate controller of any shape: L̈ = −ω² L_c · law(L/L_c − 1, L̇/(ω L_c), θ, θ̇/ω), `law` any callable of the
    four dimensionless features to one number (an `eqx.nn.MLP(4, "scalar", …)`, a `eqx.nn.Linear(4, "scalar")`:
    with weights g and no bias it is `LinearRateController(g)`), smoothly limited to |L̈| ≤ `limit` [m/s²] (None:
    unlimited). The other arguments are `LinearRateController`'s."""

    law: Callable[[Float[Array, "4"]], Scalar]
    target_length: Scalar = eqx.field(converter=jnp.asarray)
    min_length: Scalar = eqx.field(converter=jnp.asarray)
    max_length: Scalar = eqx.field(converter=jnp.asarray)
    initial_rate: Scalar = eqx.field(converter=jnp.asarray, default=0.0)
    limit: Scalar | None = eqx.field(default=None, converter=lambda x: None if x is None else jnp.asarray(x, float))

    def __check_init__(self):
        _check_law("deployment.law", self.law)
        check_positive("deployment.target_length", self.target_length)
        check_positive("deployment.min_length", self.min_length)
        check_real("deployment.initial_rate", self.initial_rate)
        _check_limit("deployment.limit", self.limit)
        if is_concrete((self.min_length, self.max_length)):
            check_real("deployment.max_length", self.max_length, low=float(self.min_length), low_open=True)

    def length_limits(self, initial_length):
        return self.min_length, self.max_length

    def check_scene(self, scene):
        _mean_motion(scene, "the feedback rate controller")
        super().check_scene(scene)

    def acceleration(self, reading, scene):
        omega, target = scene.field.mean_motion, self.target_length
        features = jnp.stack([reading.length / target - 1.0, reading.rate / (omega * target), reading.theta,
                              reading.theta_rate / omega])
        command = -(omega**2) * target * _scalar_output(self.law, features, "deployment.law")
        return _smooth_limit(command, self.limit)


class AbstractTorqueLaw(eqx.Module):
    """The torque M [N m] a reel's motor or brake applies, positive resisting pay-out."""

    @abc.abstractmethod
    def __call__(self, reading: DeployerReading, reel: "Reel", scene) -> Scalar:
        """M [N m]."""

    def check_scene(self, scene) -> None:
        """Raise `ValueError` if this law cannot act in `scene`."""


class BrakeTorque(AbstractTorqueLaw):
    """M = `torque` + `friction`·ψ̇: a constant motor/brake torque [N m] (> 0 resists pay-out, < 0 drives it) and
    viscous friction [N m s] ≥ 0 on the reel's rate ψ̇ = L̇/R."""

    torque: Scalar = eqx.field(converter=jnp.asarray, default=0.0)
    friction: Scalar = eqx.field(converter=jnp.asarray, default=0.0)

    def __check_init__(self):
        check_real("deployment.torque", self.torque)
        check_nonnegative("deployment.friction", self.friction)

    def __call__(self, reading, reel, scene):
        return self.torque + self.friction * reading.rate / reel.radius


class TensionLaw(AbstractTorqueLaw):
    """The tension control law T_c/m = ω²[a(L − L_c) + b L̇/ω + 3 L_c + L(c θ + d θ̇/ω)], applied through the reel
    as M = R·T_c; θ, θ̇ are the end body's in-plane libration angle and rate. With c = d = 0 (the classical law)
    the rigid dumbbell's linearised closed loop about L = L_c, θ = 0 is stable exactly when a > 3 and b > 0, for
    any reel inertia; c, d feed libration back through the tension (docs/models.md §12.3). L_c is the fixed
    point when m is the true end mass.

    **Arguments:** `a`, `b`, `c`, `d` (dimensionless gains; c, d default 0), `target_length` L_c [m] > 0, `mass`
    m [kg] > 0: the controller's value of the end mass (None: the scene's `end_body.mass`; give it to study a mass
    that is uncertain to the controller).
    """

    a: Scalar = eqx.field(converter=jnp.asarray)
    b: Scalar = eqx.field(converter=jnp.asarray)
    target_length: Scalar = eqx.field(converter=jnp.asarray)
    mass: Scalar | None = eqx.field(default=None, converter=lambda m: None if m is None else jnp.asarray(m))
    c: Scalar = eqx.field(converter=jnp.asarray, default=0.0)
    d: Scalar = eqx.field(converter=jnp.asarray, default=0.0)

    def __check_init__(self):
        check_real("deployment.a", self.a)
        check_real("deployment.b", self.b)
        check_real("deployment.c", self.c)
        check_real("deployment.d", self.d)
        check_positive("deployment.target_length", self.target_length)
        if self.mass is not None:
            check_positive("deployment.mass", self.mass)

    def check_scene(self, scene):
        _mean_motion(scene, "the tension control law")

    def commanded_tension(self, reading, scene) -> Scalar:
        """T_c [N]."""
        omega, target = scene.field.mean_motion, self.target_length
        mass = scene.end_body.mass if self.mass is None else self.mass
        libration = self.c * reading.theta + self.d * reading.theta_rate / omega
        return mass * omega**2 * (self.a * (reading.length - target) + self.b * reading.rate / omega
                                  + 3.0 * target + reading.length * libration)

    def __call__(self, reading, reel, scene):
        return reel.radius * self.commanded_tension(reading, scene)


class FeedbackTensionLaw(AbstractTorqueLaw):
    """A tension law of any shape, applied through the reel as M = R·T_c:

        T_c = m ω² L_c · law(L/L_c − 1, L̇/(ω L_c), (L/L_c) θ, (L/L_c) θ̇/ω),

    `law` any callable of the four dimensionless features to one number (an `eqx.nn.MLP(4, "scalar", …)`); the
    libration features are scaled by L/L_c as the tension a libration needs is, so the affine law with weights
    (a, b, c, d) and bias 3 is exactly `TensionLaw(a, b, L_c, m, c, d)`. The torque is smoothly limited to
    |M| ≤ `limit` [N m] (None: unlimited); `mass` as in `TensionLaw`."""

    law: Callable[[Float[Array, "4"]], Scalar]
    target_length: Scalar = eqx.field(converter=jnp.asarray)
    mass: Scalar | None = eqx.field(default=None, converter=lambda m: None if m is None else jnp.asarray(m))
    limit: Scalar | None = eqx.field(default=None, converter=lambda x: None if x is None else jnp.asarray(x, float))

    def __check_init__(self):
        _check_law("deployment.law", self.law)
        check_positive("deployment.target_length", self.target_length)
        if self.mass is not None:
            check_positive("deployment.mass", self.mass)
        _check_limit("deployment.limit", self.limit)

    def check_scene(self, scene):
        _mean_motion(scene, "the feedback tension law")

    def commanded_tension(self, reading, scene) -> Scalar:
        """T_c [N], before the torque limit."""
        omega, target = scene.field.mean_motion, self.target_length
        mass = scene.end_body.mass if self.mass is None else self.mass
        scale = reading.length / target
        features = jnp.stack([scale - 1.0, reading.rate / (omega * target), scale * reading.theta,
                              scale * reading.theta_rate / omega])
        return mass * omega**2 * target * _scalar_output(self.law, features, "deployment.law")

    def __call__(self, reading, reel, scene):
        return _smooth_limit(reel.radius * self.commanded_tension(reading, scene), self.limit)


class Reel(AbstractLengthDynamics):
    """A capstan reel of inertia I and radius R holding `stored_length` S₀ of tether (seed §2.4, Eq. 2.34). With
    ψ the reel angle, L = L₀ + Rψ (no slip; the wound tether is unstretched), and the angular momentum balance of
    the reel with the tether on it, J = I + ρR²S, S = S₀ − (L − L₀), gives

        (J/R²) L̈ = T_exit − M/R − ρ ε_exit L̇²,

    where the last term is the momentum the paid-out tether gains (or the wound tether gives up) as its strain
    jumps from 0 on the reel to ε_exit at the exit. This is Eq. 2.34 with ψ = −φ, dω/dt = 0 (a platform on a
    circular orbit with the reel fixed in it), and M_C = −M. (L, L̇) are the states; the reel angle is (L − L₀)/R.

    **Arguments:** `inertia` I [kg m²] > 0, `radius` R [m] > 0, `stored_length` S₀ [m] > 0, `torque` (a torque
    law: `BrakeTorque` or `TensionLaw`), `min_length` [m] > 0, `initial_rate` L̇(0) [m/s].
    The deployed length is limited to [min_length, L₀ + S₀].
    """

    inertia: Scalar = eqx.field(converter=jnp.asarray)
    radius: Scalar = eqx.field(converter=jnp.asarray)
    stored_length: Scalar = eqx.field(converter=jnp.asarray)
    torque: AbstractTorqueLaw
    min_length: Scalar = eqx.field(converter=jnp.asarray)
    initial_rate: Scalar = eqx.field(converter=jnp.asarray, default=0.0)

    def __check_init__(self):
        check_positive("deployment.inertia", self.inertia)
        check_positive("deployment.radius", self.radius)
        check_positive("deployment.stored_length", self.stored_length)
        check_positive("deployment.min_length", self.min_length)
        check_real("deployment.initial_rate", self.initial_rate)
        if not isinstance(self.torque, AbstractTorqueLaw):
            raise ValueError(f"the reel's torque must be a torque law (BrakeTorque, TensionLaw, FeedbackTensionLaw); "
                             f"got {self.torque!r}")

    def length_limits(self, initial_length):
        return self.min_length, initial_length + self.stored_length

    def check_scene(self, scene):
        self.torque.check_scene(scene)
        super().check_scene(scene)

    def effective_mass(self, length: Scalar, scene) -> Scalar:
        """J/R² [kg]: the reel's inertia and the tether wound on it, seen at the rim."""
        stored = self.stored_length - (length - scene.tether.length)
        return self.inertia / self.radius**2 + scene.tether.density * stored

    def length_acceleration(self, reading, scene):
        mass = self.effective_mass(reading.length, scene)
        drag = self.torque(reading, self, scene) / self.radius
        flux = scene.tether.density * reading.exit_strain * reading.rate**2
        return -(drag + flux) / mass, 1.0 / mass
