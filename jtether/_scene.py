"""A scene: what is simulated (field, tether, platform, end body, initial condition), never how."""

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._controllers import AbstractLengthDynamics
from ._custom_types import Array, Float, Scalar
from ._deployers import AbstractDeployer, AbstractProfile, Exponential, FixedLength, UniformRate
from ._fields import AbstractField, ExponentialAtmosphere, HillFrame, MagneticDipole
from ._forces import AbstractBodyForce, check_body_force
from ._laws import AbstractTensionLaw, Hooke
from ._tether_loads import AbstractCurrent, as_current
from ._validation import check_nonnegative, check_positive, check_real, is_concrete


class Tether(eqx.Module):
    """A uniform elastic tether.

    **Arguments:**

    - `length`: unstretched deployed length L [m], > 0.
    - `density`: linear density ρ [kg/m], ≥ 0 (0: a massless tether).
    - `EA`: axial stiffness [N], > 0.
    - `law`: the tension law (`Hooke`, `KelvinVoigt`, `Dashpot`, `Smoothed`); default `Hooke()`, as in scene
      files.
    - `drag_diameter`: C_d·d [m], ≥ 0, the drag coefficient times the diameter, for the tether's drag in the
      scene's atmosphere (None: none).
    - `current`: the current [A] of a conducting tether in the scene's magnetic field, positive from the platform
      toward the end body: a number or a current law (`ConstantCurrent`, `ScheduledCurrent`, an
      `AbstractCurrent`); None: none.
    """

    length: Scalar = eqx.field(converter=jnp.asarray)
    density: Scalar = eqx.field(converter=jnp.asarray)
    EA: Scalar = eqx.field(converter=jnp.asarray)
    law: AbstractTensionLaw = eqx.field(default_factory=Hooke)
    drag_diameter: Scalar | None = eqx.field(converter=lambda x: None if x is None else jnp.asarray(x, float),
                                             default=None)
    current: AbstractCurrent | None = eqx.field(converter=as_current, default=None)

    def __check_init__(self):
        check_positive("tether.length", self.length)
        check_nonnegative("tether.density", self.density)
        check_positive("tether.EA", self.EA)
        if not isinstance(self.law, AbstractTensionLaw):
            raise ValueError(f"tether.law must be a tension law; got {self.law!r}")
        if self.drag_diameter is not None:
            check_nonnegative("tether.drag_diameter", self.drag_diameter)


def _optional_array(x):
    return None if x is None else jnp.asarray(x)


class Platform(eqx.Module):
    """The platform (deployer) satellite: fixed at the origin (the seed's heavy-platform assumption) or a free
    point mass of `mass` [kg], on which a free platform's `force` (a body force, e.g. its thrust; None: none)
    acts, and, in a scene with an atmosphere, its drag of area `drag_area` = C_d·A [m²] (None: none)."""

    fixed: bool = eqx.field(static=True, default=True)
    mass: Scalar = eqx.field(converter=jnp.asarray, default=jnp.inf)
    force: AbstractBodyForce | None = None
    drag_area: Scalar | None = eqx.field(converter=_optional_array, default=None)

    def __check_init__(self):
        if not self.fixed:
            check_positive("platform.mass", self.mass)
        check_body_force("platform.force", self.force)
        if self.fixed and (self.force is not None or self.drag_area is not None):
            raise ValueError("platform.force and platform.drag_area need platform.kind = 'free' (a fixed platform "
                             "does not move)")
        if self.drag_area is not None:
            check_nonnegative("platform.drag_area", self.drag_area)


class EndBody(eqx.Module):
    """The end body (capture robot, sub-satellite): a point mass of `mass` [kg], > 0, on which `force` (a body
    force: its thrusters, a tug; None: none) acts, and, in a scene with an atmosphere, its drag of area
    `drag_area` = C_d·A [m²] (None: none)."""

    mass: Scalar = eqx.field(converter=jnp.asarray)
    force: AbstractBodyForce | None = None
    drag_area: Scalar | None = eqx.field(converter=_optional_array, default=None)

    def __check_init__(self):
        check_positive("end_body.mass", self.mass)
        check_body_force("end_body.force", self.force)
        if self.drag_area is not None:
            check_nonnegative("end_body.drag_area", self.drag_area)


class AbstractInitialCondition(eqx.Module):
    """How the nodes start."""


class Equilibrium(AbstractInitialCondition):
    """Static equilibrium along the local vertical, solved for the discretised model itself, then rotated rigidly
    about the origin by the in-plane angle `theta` [rad] (from nadir toward +x) and the out-of-plane angle `phi`
    [rad] (toward +y), with libration rates `theta_rate`, `phi_rate` [rad/s] in the rotating frame."""

    theta: Scalar = eqx.field(converter=jnp.asarray, default=0.0)
    phi: Scalar = eqx.field(converter=jnp.asarray, default=0.0)
    theta_rate: Scalar = eqx.field(converter=jnp.asarray, default=0.0)
    phi_rate: Scalar = eqx.field(converter=jnp.asarray, default=0.0)

    def __check_init__(self):
        check_real("initial.theta", self.theta, low=-np.pi, high=np.pi)
        check_real("initial.phi", self.phi, low=-np.pi / 2, high=np.pi / 2, low_open=True, high_open=True)
        check_real("initial.theta_rate", self.theta_rate)
        check_real("initial.phi_rate", self.phi_rate)


class StraightLine(AbstractInitialCondition):
    """A straight line from the platform along unit vector `direction`, uniformly strained by `strain`, every node
    moving with `velocity` [m/s]."""

    direction: Float[Array, "3"] = eqx.field(converter=jnp.asarray)
    strain: Scalar = eqx.field(converter=jnp.asarray, default=0.0)
    velocity: Float[Array, "3"] = eqx.field(converter=jnp.asarray, default=(0.0, 0.0, 0.0))

    def __check_init__(self):
        if self.direction.shape != (3,) or self.velocity.shape != (3,):
            raise ValueError("initial.direction and initial.velocity must be 3-vectors")
        check_real("initial.direction", self.direction)
        check_real("initial.velocity", self.velocity)
        check_real("initial.strain", self.strain, low=-1.0, low_open=True)
        if is_concrete(self.direction) and not np.isclose(np.linalg.norm(np.asarray(self.direction)), 1.0):
            raise ValueError(f"initial.direction must be a unit vector; got {np.asarray(self.direction)}")


class ExplicitNodes(AbstractInitialCondition):
    """Explicit node positions [m] and velocities [m/s], ordered from the end body (row 0) to the platform (last
    row). The model must have as many nodes as rows."""

    positions: Float[Array, "nodes 3"] = eqx.field(converter=jnp.asarray)
    velocities: Float[Array, "nodes 3"] = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        if self.positions.ndim != 2 or self.positions.shape[1] != 3 or self.positions.shape[0] < 2:
            raise ValueError(f"initial.positions must have shape (nodes ≥ 2, 3); got {self.positions.shape}")
        if self.velocities.shape != self.positions.shape:
            raise ValueError(
                f"initial.velocities must have the shape of initial.positions {self.positions.shape}; "
                f"got {self.velocities.shape}"
            )
        check_real("initial.positions", self.positions)
        check_real("initial.velocities", self.velocities)


class Scene(eqx.Module):
    """Everything that defines the physical problem. All numbers are arrays, so a scene can be differentiated,
    vmapped over, and passed to compiled functions without recompiling."""

    field: AbstractField
    tether: Tether
    end_body: EndBody
    # Built per scene, not at import: importing jtether must not start a JAX backend (jax.distributed.initialize
    # has to come first in a distributed sweep).
    platform: Platform = eqx.field(default_factory=Platform)
    initial: AbstractInitialCondition = eqx.field(default_factory=Equilibrium)
    deployer: AbstractDeployer = eqx.field(default_factory=FixedLength)
    atmosphere: ExponentialAtmosphere | None = None
    magnetic_field: MagneticDipole | None = None

    @property
    def variable_length(self) -> bool:
        return not isinstance(self.deployer, FixedLength)

    def __check_init__(self):
        if self.atmosphere is not None and not isinstance(self.atmosphere, ExponentialAtmosphere):
            raise ValueError(f"atmosphere must be a jtether.ExponentialAtmosphere or None; got {self.atmosphere!r}")
        if self.atmosphere is not None and not isinstance(self.field, HillFrame):
            raise ValueError("an atmosphere needs field.kind = 'hill' (its wind is the orbit's speed through the "
                             f"air); the field is {type(self.field).__name__}")
        if self.magnetic_field is not None and not isinstance(self.magnetic_field, MagneticDipole):
            raise ValueError(f"magnetic_field must be a jtether.MagneticDipole or None; got {self.magnetic_field!r}")
        if self.magnetic_field is not None and not isinstance(self.field, HillFrame):
            raise ValueError("a magnetic field needs field.kind = 'hill' (the dipole is seen from the orbit); the "
                             f"field is {type(self.field).__name__}")
        if (self.magnetic_field is not None and isinstance(self.field, HillFrame) and self.field.j2
                and is_concrete((self.field, self.magnetic_field))):
            field, dipole = self.field, self.magnetic_field
            latitude = float(field.argument_of_perigee + field.true_anomaly)
            if (abs(float(dipole.inclination - field.inclination)) > 1e-12 or abs(math.remainder(
                    float(dipole.argument_of_latitude) - latitude, 2 * math.pi)) > 1e-12):
                raise ValueError(
                    "in a J2 frame the magnetic field is seen from the frame's own reference orbit: "
                    f"magnetic_field.inclination ({float(dipole.inclination):.12g} rad) and argument_of_latitude "
                    f"({float(dipole.argument_of_latitude):.12g} rad) must equal field.inclination "
                    f"({float(field.inclination):.12g}) and field.argument_of_perigee + field.true_anomaly "
                    f"({latitude:.12g}); a scene file fills them in")
        if self.tether.current is not None and self.magnetic_field is None:
            raise ValueError("tether.current needs a magnetic field (Scene(magnetic_field=jt.MagneticDipole(…)), "
                             "a [magnetic_field] section) for its force I τ × B")
        if not isinstance(self.deployer, AbstractDeployer):
            raise ValueError(f"deployer must be a jtether deployer; got {self.deployer!r}")
        if isinstance(self.deployer, AbstractProfile) and is_concrete((self.deployer, self.tether.length)):
            low, _ = self.deployer.length_range(self.tether.length)
            if low <= 0:
                raise ValueError(f"the deployment profile reaches a length of {low:g} m; lengths must stay > 0")
        if isinstance(self.deployer, (UniformRate, Exponential)) and is_concrete((self.deployer, self.tether.length)):
            speed = float(self.deployer.rate if isinstance(self.deployer, UniformRate) else self.deployer.kappa)
            if (float(self.deployer.final_length) - float(self.tether.length)) * speed <= 0:
                raise ValueError(
                    f"deployment.final_length = {float(self.deployer.final_length):g} m must lie beyond the initial "
                    f"tether.length = {float(self.tether.length):g} m in the direction of the rate (> 0 deploys, "
                    "< 0 retrieves)"
                )
        if isinstance(self.deployer, AbstractLengthDynamics) and is_concrete(self):
            self.deployer.check_scene(self)
        if self.variable_length and isinstance(self.initial, ExplicitNodes):
            raise ValueError("initial.kind = 'nodes' is not supported with a deployment (the node count follows the "
                             "length): use 'equilibrium' or 'straight'")
        if isinstance(self.initial, Equilibrium) and not self.field.has_vertical_gradient:
            raise ValueError(
                "initial.kind = 'equilibrium' needs a field that holds the line taut along the vertical "
                f"(hill or uniform_gravity); the field is {type(self.field).__name__}: use 'straight' or 'nodes'"
            )
        if isinstance(self.initial, Equilibrium) and not self.platform.fixed and not isinstance(self.field, HillFrame):
            raise ValueError("an equilibrium with a free platform exists only in the Hill frame")

