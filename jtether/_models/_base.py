"""The interface every tether model implements, the capabilities the engine asks of it, and the node view that
everything downstream reads."""

import abc
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import PyTree

from .._block_solve import BlockLayout, StiffLayout
from .._custom_types import Array, Bool, Float, Scalar
from .._scene import Scene


class Nodes(eqx.Module):
    """A model's state seen as nodes in the common frame, ordered from the end body (row 0) to the platform (the
    last active row). Segment k joins nodes k and k + 1.

    - `positions`, `velocities`: [m], [m/s], shape (capacity + 1, 3).
    - `active`: which rows hold a node (all of them for fixed-length models).
    - `tensions`: axial force [N] in each segment, shape (capacity,); zero where inactive.
    """

    positions: Float[Array, "rows 3"]
    velocities: Float[Array, "rows 3"]
    active: Bool[Array, " rows"]
    tensions: Float[Array, " rows-1"]


class Lumping(NamedTuple):
    """How a model lumps the tether, for the default model's error estimates: a massless rigid link ('rigid'), a
    massless elastic link ('elastic'), `segments` equal segments with their mass at the nodes ('beads'), or at
    their midpoints ('midpoint': the strain model's trapezoid weights), or `segments` cubic finite elements on the
    deployed length ('elements': no lumping, the continuum's Galerkin approximation)."""

    kind: str
    segments: int = 1


class AbstractTetherModel(eqx.Module):
    """A tether model: a pure vector field on a model-specific state, plus how to read that state as `Nodes`.

    The state is scaled internally (lengths by `scales`' length, times by its time) so that one pair of
    rtol/atol means the same thing for positions, velocities and accumulated energies.

    Everything downstream (the engine, the model and solver rules, Monte Carlo, the command line) reads a model
    through this interface and its capabilities, never through its class:

    - `sized_for`: the model that runs a scene (a fixed-length chain becomes a padded, remeshing one under a
      changing length);
    - `remeshes`: whether the run is a scan of solves ended by remeshing events, with the node count in the scan
      carry (the model then also gives `remesh_conditions`, `insert`, `remove` and `max_active`, and takes
      `args = (scene, n_active)`, otherwise `args = scene`);
    - `has_axial_modes`: False for a model with no axial stiffness (the rigid dumbbell);
    - `has_drift`: the state is (q, *rest) with dq/dt = `drift(rest)` (what the leapfrog needs);
    - `lumping`: what the default model's error estimates read (None: no estimate);
    - `length_limits`, `length_limit_reason`: the deployed lengths a run may reach, and why it stopped at one;
    - `end_tensions`: the tension at the platform and at the end body, as the model itself has them;
    - `jacobian_layout`: where the nodes are in the state, for the implicit solvers' O(N) linear solve;
    - `rates_residual`, `newmark_layout`: the rates of the rest in the form Newmark's Newton steps solve (for a
      model whose vector field solves a mass matrix, M·g − F, which couples neighbours only) and its layout;
    - `has_stiff_part`: `stiff_part` is the stiff part of the vector field (its axial modes), the rest non-stiff,
      for the implicit–explicit solvers, with `stiff_layout` for their linear solve.
    """

    # The number of segments of the node view: `observe` returns capacity + 1 node rows, platform included.
    capacity: eqx.AbstractVar[int]

    @property
    @abc.abstractmethod
    def spec(self) -> str:
        """The model's name as the command line writes it, e.g. 'bead:20'."""

    @abc.abstractmethod
    def check_scene(self, scene: Scene) -> None:
        """Raise `ValueError` (before anything is compiled) if this model cannot represent `scene`."""

    @abc.abstractmethod
    def initial_state(self, scene: Scene) -> PyTree[Array]:
        """The scaled state at t0, from the scene's initial condition (with the initial node count,
        `(y0, n0)`, for a model that `remeshes`)."""

    @abc.abstractmethod
    def vector_field(self, t: Scalar, y: PyTree[Array], args) -> PyTree[Array]:
        """dy/dt, in the form diffrax's `ODETerm` expects (`args` is the scene, or (scene, n_active))."""

    @abc.abstractmethod
    def observe(self, t: Scalar, y: PyTree[Array], args) -> Nodes:
        """The state as nodes in physical units."""

    @abc.abstractmethod
    def energy(self, t: Scalar, y: PyTree[Array], args) -> Scalar:
        """The Jacobi energy [J] (docs/references.md §2): kinetic + field potential + strain energy."""

    @abc.abstractmethod
    def dissipated(self, t: Scalar, y: PyTree[Array], args) -> Scalar:
        """Energy [J] dissipated by tether damping since t0 (zero for undamped models)."""

    @abc.abstractmethod
    def max_frequency(self, scene: Scene) -> float:
        """An estimate of the highest natural frequency [rad/s] (for choosing an explicit or implicit solver)."""

    def deployed_length(self, t: Scalar, y: PyTree[Array], args) -> Scalar:
        """Unstretched deployed length [m]."""
        return _scene(args).tether.length

    def tether_mass(self, t: Scalar, y: PyTree[Array], args) -> Scalar:
        """Deployed tether mass [kg] as the model carries it (nodes plus what a fixed platform holds)."""
        return _scene(args).tether.density * self.deployed_length(t, y, args)

    def deployer_work(self, t: Scalar, y: PyTree[Array], args) -> Scalar:
        """Work [J] done on the system by the deployer since t0 (zero at fixed length)."""
        return jnp.asarray(0.0)

    def force_work(self, t: Scalar, y: PyTree[Array], args) -> Scalar:
        """Work [J] done on the system by the body forces (`end_body.force`, `platform.force`) since t0 (zero
        without them)."""
        return jnp.asarray(0.0)

    def end_tensions(self, t: Scalar, y: PyTree[Array], args) -> tuple[Scalar, Scalar]:
        """(tension at the platform, tension at the end body) [N]. By default the first and last active
        segments of `observe`: exact for lumped chains, whose segments carry one tension each."""
        nodes = self.observe(t, y, args)
        last = jnp.sum(nodes.active) - 2
        return nodes.tensions[last], nodes.tensions[0]

    # -- capabilities ---------------------------------------------------------------------------------------------

    def sized_for(self, scene: Scene, capacity: int | None = None) -> "AbstractTetherModel":
        """The model that runs `scene`: this one, unless its sizes follow the scene's values (then built from
        them, which must be concrete). `capacity`: the padded node rows a remeshing model holds (None: what the
        scene needs)."""
        return self

    def remeshes(self, scene: Scene) -> bool:
        """Whether a run of `scene` inserts and removes nodes (see the class docstring)."""
        return False

    @property
    def has_axial_modes(self) -> bool:
        return True

    @property
    def has_drift(self) -> bool:
        return False

    def drift(self, rest: PyTree[Array], scene: Scene) -> PyTree[Array]:
        """dq/dt from the rest of the state (for a model with `has_drift`)."""
        raise NotImplementedError(f"model {self.spec} has no drift split (its state is not positions and rates)")

    @property
    def lumping(self) -> Lumping | None:
        return None

    def jacobian_layout(self, scene: Scene) -> BlockLayout | None:
        """The state's node leaves and the nodes that couple beyond their neighbours (`BlockLayout`), so that an
        implicit solver's Newton steps solve a block-tridiagonal system with a border in O(N); None (the
        default): the Jacobian is taken as dense."""
        return None

    def rates_residual(self, t: Scalar, y: PyTree[Array], rates: PyTree[Array], scene: Scene) -> PyTree[Array]:
        """For a model with `has_drift`: a residual E(t, y, g), shaped like the rest of the state, that is zero
        where g are the rates of the rest, `vector_field(t, y)[1:]`, and whose Jacobian in (y, g) couples the
        nodes as `newmark_layout` says. The default is g − `vector_field(t, y)[1:]`; a model whose accelerations
        solve a mass matrix returns its rows before the solve."""
        return jax.tree_util.tree_map(jnp.subtract, rates, self.vector_field(t, y, scene)[1:])

    def newmark_layout(self, scene: Scene) -> BlockLayout | None:
        """The layout (`BlockLayout`) of `rates_residual`'s Jacobian on the rest of the state, Newmark's unknowns
        (for a model with `has_drift`); None: dense. By default `jacobian_layout` without the position leaves: the
        drift is node by node, so ∂/∂g of F_rest(q(g), rest(g)) couples the nodes as the vector field does."""
        layout = self.jacobian_layout(scene)
        if layout is None:
            return None
        state = jax.eval_shape(self.initial_state, scene)
        drift_leaves = len(jax.tree_util.tree_leaves((state[0] if self.remeshes(scene) else state)[0]))
        return BlockLayout(tuple(i - drift_leaves for i in layout.node_leaves if i >= drift_leaves),
                           layout.border_rows, layout.rows_per_block)

    @property
    def has_stiff_part(self) -> bool:
        return False

    def stiff_part(self, t: Scalar, y: PyTree[Array], args) -> PyTree[Array]:
        """The stiff part of `vector_field` (for a model with `has_stiff_part`): an implicit–explicit solver
        treats it implicitly and `vector_field` − it explicitly."""
        raise NotImplementedError(f"model {self.spec} declares no stiff part")

    def stiff_layout(self, scene: Scene) -> StiffLayout | None:
        """The variables `stiff_part` acts on, node by node (`StiffLayout`), for the implicit–explicit solvers'
        Newton steps in O(N) (None: a dense solve)."""
        return None

    def length_limits(self, scene: Scene) -> tuple[Scalar, Scalar]:
        """(shortest, longest) deployed length [m] a run under a deployer with length dynamics may reach: the
        deployer's `length_limits`."""
        return scene.deployer.length_limits(scene.tether.length)

    def length_limit_reason(self, scene: Scene) -> str:
        """Why a run stopped at `length_limits`, in words."""
        low, high = scene.deployer.length_range(float(scene.tether.length))
        return (f"the deployed length reached the end of the deployer's range [{low:g}, {high:g}] m (min_length, "
                "and max_length or the reel's stored tether)")

    # -- scaling ---------------------------------------------------------------------------------------------------

    def scales(self, scene: Scene) -> tuple[Scalar, Scalar]:
        """Length [m] and time [s] scales of the scaled state (`scales` of the scene by default)."""
        return scales(scene)

    def energy_scale(self, scene: Scene) -> Scalar:
        """Energy unit [J] of accumulated energies in the state: the end body's m(L/T)²."""
        length, time = self.scales(scene)
        return scene.end_body.mass * (length / time) ** 2


def refuse_free_platform_deployment(model: AbstractTetherModel, scene: Scene) -> None:
    """Raise `ValueError` for a deployment from a free platform: `model` pays out from a deployer at the origin."""
    if scene.variable_length and not scene.platform.fixed:
        raise ValueError(f"model {model.spec} pays out from a deployer at the origin: a deployment from a free "
                         "platform (platform.kind = 'free') needs 'hermite:n' or 'ritz:m'")


def _scene(args) -> Scene:
    return args[0] if isinstance(args, tuple) else args


def scales(scene: Scene) -> tuple[Scalar, Scalar]:
    """Length [m] and time [s] scales of a scaled state: the tether length and the field's slow time (or, in
    free space, the axial period of the end mass on the tether)."""
    return scales_at(scene, scene.tether.length)


def scales_at(scene: Scene, length) -> tuple[Scalar, Scalar]:
    """`scales` for a state scaled by another `length` [m] (e.g. the longest a deployment reaches)."""
    time = scene.field.time_scale(jnp.asarray(length))
    if time is None:
        mass = scene.end_body.mass + scene.tether.density * length
        time = jnp.sqrt(mass * length / scene.tether.EA)
    return length, time
