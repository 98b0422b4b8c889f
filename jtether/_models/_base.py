"""The interface every tether model implements, and the node view that everything downstream reads."""

import abc

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import PyTree

from .._custom_types import Array, Bool, Float, Scalar
from .._scene import Scene


class Nodes(eqx.Module):
    """A model's state seen as nodes in the common frame, ordered from the end body (row 0) to the platform (the
    last active row). Segment k joins nodes k and k + 1.

    - `positions`, `velocities`: [m], [m/s], shape (capacity, 3).
    - `active`: which rows hold a node (all of them for fixed-length models).
    - `tensions`: axial force [N] in each segment, shape (capacity − 1,); zero where inactive.
    """

    positions: Float[Array, "cap 3"]
    velocities: Float[Array, "cap 3"]
    active: Bool[Array, " cap"]
    tensions: Float[Array, " cap-1"]


class AbstractTetherModel(eqx.Module):
    """A tether model: a pure vector field on a model-specific state, plus how to read that state as `Nodes`.

    The state is scaled internally (lengths by the tether length, times by the field's slow time scale) so that
    one pair of rtol/atol means the same thing for positions, velocities and accumulated energies.
    """

    @property
    @abc.abstractmethod
    def spec(self) -> str:
        """The model's name as the command line writes it, e.g. 'bead:20'."""

    # The number of node rows besides the platform (`observe` returns capacity + 1 rows for variable-length
    # models; fixed-length models return their nodes, platform included).
    capacity: eqx.AbstractVar[int]

    @abc.abstractmethod
    def check_scene(self, scene: Scene) -> None:
        """Raise `ValueError` (before anything is compiled) if this model cannot represent `scene`."""

    @abc.abstractmethod
    def initial_state(self, scene: Scene) -> PyTree[Array]:
        """The scaled state at t0, from the scene's initial condition."""

    @abc.abstractmethod
    def vector_field(self, t: Scalar, y: PyTree[Array], scene: Scene) -> PyTree[Array]:
        """dy/dt, in the form diffrax's `ODETerm` expects (`scene` is the `args`)."""

    @abc.abstractmethod
    def observe(self, t: Scalar, y: PyTree[Array], scene: Scene) -> Nodes:
        """The state as nodes in physical units."""

    @abc.abstractmethod
    def energy(self, t: Scalar, y: PyTree[Array], scene: Scene) -> Scalar:
        """The Jacobi energy [J] (REFERENCES §2): kinetic + field potential + strain energy."""

    @abc.abstractmethod
    def dissipated(self, t: Scalar, y: PyTree[Array], scene: Scene) -> Scalar:
        """Energy [J] dissipated by tether damping since t0 (zero for undamped models)."""

    @abc.abstractmethod
    def max_frequency(self, scene: Scene) -> float:
        """An estimate of the highest natural frequency [rad/s] (for choosing an explicit or implicit solver)."""

    def deployed_length(self, t: Scalar, y: PyTree[Array], scene: Scene) -> Scalar:
        """Unstretched deployed length [m]."""
        return scene.tether.length

    def tether_mass(self, t: Scalar, y: PyTree[Array], scene: Scene) -> Scalar:
        """Deployed tether mass [kg] as the model carries it (nodes plus what a fixed platform holds)."""
        return scene.tether.density * self.deployed_length(t, y, scene)

    def deployer_work(self, t: Scalar, y: PyTree[Array], scene: Scene) -> Scalar:
        """Work [J] done on the system by the deployer since t0 (zero at fixed length)."""
        return jnp.asarray(0.0)


def scales(scene: Scene) -> tuple[Scalar, Scalar]:
    """Length [m] and time [s] scales of the scaled state: the tether length and the field's slow time (or, in
    free space, the axial period of the end mass on the tether)."""
    length = scene.tether.length
    time = scene.field.time_scale(length)
    if time is None:
        mass = scene.end_body.mass + scene.tether.density * length
        time = jnp.sqrt(mass * length / scene.tether.EA)
    return length, time
