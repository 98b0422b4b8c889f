"""The Newton–Euler model of seed §2.4 in strain and unit-tangent variables (Eqs. 2.38–2.43): the line is
described by its axial strain ε and unit tangent τ at N + 1 nodes, positions recovered by the trapezoid sum from
the exit (docs/strain.md).

The seed's discretisation (the trapezoid rule on the integrated equation 2.38, inverted in closed form to 2.40–2.42)
is exactly a chain of N beads of mass ρh at the midpoints between nodes, the end body at the last node, node j's
strain and tangent describing the link from one bead to the next (half links at both ends): w_j = [(1 + ε_j)τ_j]¨ is
the difference of two bead accelerations over the link's natural length. The model evaluates it that way, which is
the seed's 2.40–2.42 for the Hill field and keeps the chain's exact energy balance in any field, and splits w_j into
ε̈_j and τ̈_j by Eq. 2.43.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._block_solve import BlockLayout, StiffLayout
from .._controllers import DeployerReading
from .._forces import body_forces
from .._scene import ExplicitNodes, Scene
from .._validation import is_concrete
from .._tether_loads import (has_external_work, has_tether_loads, points_per_segment, segment_loads,
                             tether_current)
from . import _length_state as length_state
from ._base import AbstractTetherModel, Lumping, Nodes, refuse_free_platform_deployment, scales_at
from ._chain import initial_nodes
from ._registry import integer_argument, register


def _norm(x):
    return jnp.sqrt(jnp.sum(x**2, axis=-1))


def _dot(a, b):
    return jnp.sum(a * b, axis=-1)


def _tangent_frame(x, xd):
    """(ε, ε̇, τ̂, τ̂̇) from x = (τ, ε) and its rate ẋ (physical units): the physics reads τ/|τ| and the part of τ̇
    normal to it."""
    tangent, strain, tangent_rate, strain_rate = x[:, :3], x[:, 3], xd[:, :3], xd[:, 3]
    size = _norm(tangent)
    unit = tangent / size[:, None]
    normal_rate = (tangent_rate - _dot(unit, tangent_rate)[:, None] * unit) / size[:, None]
    return strain, strain_rate, unit, normal_rate


def _link_vectors(ell0, ell0_rate, strain, strain_rate, unit, normal_rate):
    """Each link's vector d = ℓ0(1 + ε)τ̂ [m] and its rate [m/s], under natural lengths ℓ0 changing at ℓ̇0."""
    u = (1.0 + strain)[:, None] * unit
    u_rate = strain_rate[:, None] * unit + (1.0 + strain)[:, None] * normal_rate
    return ell0[:, None] * u, ell0_rate[:, None] * u + ell0[:, None] * u_rate, u, u_rate


def _link_vectors_of(x, xd):
    """(1 + ε)τ̂ and its rate for every row of x = (τ, ε) with rate ẋ (physical units)."""
    ones = jnp.ones(x.shape[0])
    *_, u, u_rate = _link_vectors(ones, 0.0 * ones, *_tangent_frame(x, xd))
    return u, u_rate


def _state_from_link_vectors(u, u_rate, time):
    """The rows (x, ẋT) of links whose (1 + ε)τ is `u`, changing at `u_rate` [1/s]."""
    stretch = _norm(u)
    unit = u / stretch[:, None]
    strain_rate = _dot(unit, u_rate)
    tangent_rate = (u_rate - strain_rate[:, None] * unit) / stretch[:, None]
    return (jnp.concatenate([unit, (stretch - 1.0)[:, None]], axis=1),
            jnp.concatenate([tangent_rate, strain_rate[:, None]], axis=1) * time)


def _sum_from_exit(links):
    """Positions of the points (the exit, at the origin, last) as the sums of the link vectors from the exit."""
    return jnp.concatenate([jnp.cumsum(links[::-1], axis=0)[::-1], jnp.zeros((1, 3))])


def _state_from_points(r, v, ell0, ell0_rate, time):
    """The scaled (x, ẋT) whose links join the points `r`, `v` (the exit last), with natural lengths ℓ0 changing
    at ℓ̇0 (a link with ℓ0 = 0, padding, gets τ = e_z, ε = 0 and zero rates)."""
    real = (ell0 > 0)[:, None]
    safe = jnp.where(real, ell0[:, None], 1.0)
    u = (r[:-1] - r[1:]) / safe
    u_rate = (v[:-1] - v[1:] - ell0_rate[:, None] * u) / safe
    return _state_from_link_vectors(jnp.where(real, u, jnp.array([0.0, 0.0, 1.0])), jnp.where(real, u_rate, 0.0),
                                    time)


def _accelerations(x, xd, link_accel, strain, strain_rate, unit, normal_rate, time):
    """d(x, ẋT)/dt from w = ü, the links' (1 + ε)τ accelerations (Eq. 2.43 with |τ| = 1, τ·τ̇ = 0: the part of w
    along τ drives ε, the normal part τ)."""
    stretch = 1.0 + strain
    strain_accel = _dot(unit, link_accel) + stretch * _dot(normal_rate, normal_rate)
    tangent, tangent_rate = x[:, :3], xd[:, :3] / time
    drive = link_accel - 2.0 * strain_rate[:, None] * normal_rate
    drive = drive - _dot(unit, drive)[:, None] * unit
    # The radial term keeps τ·τ̇ and |τ|² first integrals of the state itself.
    radial = _dot(tangent_rate, tangent_rate) / _dot(tangent, tangent)
    tangent_accel = drive / stretch[:, None] - radial[:, None] * tangent
    return xd / time, jnp.concatenate([tangent_accel, strain_accel[:, None]], axis=1) * time


def _axial_strain_accel(tension, unit, masses, ell0, moving=None):
    """The part of ε̈ the tensions' along-line components give, τ̂_j·(a_j − a_{j+1})/ℓ0_j with a the points'
    accelerations under the tensions alone: the axial stiffness and damping, the stiff part of the vector field.
    `moving` masks the points of a padded chain (None: all move; the exit, past the last row, is fixed)."""
    pull = tension[:, None] * unit
    accel = (-pull + jnp.pad(pull[:-1], ((1, 0), (0, 0)))) / masses[:, None]
    if moving is not None:
        accel = jnp.where(moving[:, None], accel, 0.0)
    link_accel = accel - jnp.pad(accel[1:], ((0, 1), (0, 0)))
    return _dot(unit, link_accel) / ell0


def _stiff_part(y, time, scene, masses, ell0, active):
    """The axial part of the scaled vector field (`Strain.stiff_part`); `active` masks a padded chain's links."""
    strain, strain_rate, unit, _ = _tangent_frame(y[0], y[1] / time)
    tension = scene.tether.law.tension(strain, strain_rate, scene.tether.EA)
    safe = ell0
    if active is not None:
        tension = jnp.where(active, tension, 0.0)
        safe = jnp.where(active, ell0, 1.0)
    accel = _axial_strain_accel(tension, unit, masses, safe, active)
    if active is not None:
        strain_rate, accel = jnp.where(active, strain_rate, 0.0), jnp.where(active, accel, 0.0)
    zero = jnp.zeros_like(y[0][:, :3])
    dx = jnp.concatenate([zero, strain_rate[:, None]], axis=1)
    dxd = jnp.concatenate([zero, (accel * time)[:, None]], axis=1)
    return (dx, dxd) + tuple(jax.tree_util.tree_map(jnp.zeros_like, y[2:]))


def _point_accelerations(scene, t, r, v, masses, tension, unit, active):
    """Accelerations [m/s²] of the moving points (all rows of `r` but the last, the exit) under the links'
    tensions, the field, the end body's force and the line loads, and the external forces' power [W]. `active`
    masks the rows of a padded chain (None: all)."""
    # Link j pulls the point at its end-body side toward the exit and the other point toward the end body.
    pull = tension[:, None] * unit
    force = -pull + jnp.pad(pull[:-1], ((1, 0), (0, 0)))
    free_r, free_v = r[:-1], v[:-1]
    accel = force / masses[:, None] + scene.field.acceleration(t, free_r, free_v)
    force_power = jnp.asarray(0.0)
    if has_external_work(scene):
        zero = jnp.zeros(3)
        on_end, _, force_power = body_forces(scene, t, r[0], v[0], zero, zero)
        loads = jnp.zeros_like(free_r).at[0].add(on_end)
        if has_tether_loads(scene):
            current = tether_current(scene, t, r[0], v[0], zero, zero)
            along = segment_loads(scene, t, r, v, current, points_per_segment(masses.shape[0]))[:-1]
            along = along if active is None else jnp.where(active[:, None], along, 0.0)
            loads = loads + along
            force_power = force_power + jnp.sum(along * free_v)
        if scene.field.time_dependent:
            field_power = masses * scene.field.power(t, free_r, free_v)
            force_power = force_power + jnp.sum(field_power if active is None else jnp.where(active, field_power, 0.0))
        accel = accel + loads / masses[:, None]
    if active is not None:
        accel = jnp.where(active[:, None], accel, 0.0)
    return accel, force_power


class AbstractStrain(AbstractTetherModel):
    """What both strain models share: the name, the drift split (dx/dt = ẋ) and the stiff part's existence."""

    n_segments: eqx.AbstractVar[int]

    @property
    def spec(self):
        return f"strain:{self.n_segments}"

    @property
    def has_drift(self):
        return True

    def drift(self, rest, scene):
        _, time = self.scales(scene)
        return rest[0] / time

    @property
    def has_stiff_part(self):
        return True

    @property
    def lumping(self):
        return Lumping("midpoint", self.n_segments)


class Strain(AbstractStrain):
    """N segments of natural length h = L/N with nodes at s = jh (j = 0 the exit at the fixed platform, j = N the
    end body), each node carrying ε_j, τ_j and their rates. Rows are ordered from the end body (row 0 is node N),
    as in every node view.

    The mass sits on N beads of ρh, one in the middle of each segment (the trapezoid rule's weights, seed 2.40–2.42:
    the end body carries M alone), so `observe` returns N + 2 points (end body, beads, platform) joined by N + 1
    links whose strains are the nodes' (half links h/2 at both ends). The seed's trapezoid positions r(s_j) are
    the end body (j = N), the platform (j = 0) and, between, the midpoints of consecutive beads (`node_positions`).

    |τ_j| = 1 and τ_j·τ̇_j = 0 are first integrals of the vector field (Eq. 2.43 keeps them at acceleration
    level); the physics reads τ/|τ| and the part of τ̇ normal to it, so the integrator's drift of either (measured in
    tests/test_strain.py) does not enter the forces.

    State (scaled by the slow time T): `(x, ẋT, [dissipated], [forces' work])`, x of shape (N + 1, 4) with columns
    (τx, τy, τz, ε), the energies in units of the end body's m(L/T)².

    **Arguments:**

    - `n_segments`: N ≥ 1 (static: a new value compiles anew).
    """

    n_segments: int = eqx.field(static=True)

    def __check_init__(self):
        n = self.n_segments
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise ValueError(f"strain model: n_segments must be an integer ≥ 1; got {n!r}")

    @property
    def capacity(self):
        return self.n_segments + 1

    def sized_for(self, scene, capacity=None):
        """Under a changing length, cells of L_max/N split and merged at the exit (`DeployingStrain`)."""
        if not scene.variable_length:
            return self
        if not is_concrete(scene):
            raise ValueError("under jax.grad/jit/vmap a variable-length strain model needs its padded sizes fixed "
                             "outside the transformation: pass model=jt.DeployingStrain.for_scene(scene, "
                             "n_segments) built from concrete values")
        return DeployingStrain.for_scene(scene, self.n_segments, capacity)

    def check_scene(self, scene):
        if scene.variable_length:
            raise ValueError(f"model {self.spec} is for fixed length; under a deployer it runs as "
                             "DeployingStrain (`sized_for`)")
        if not scene.platform.fixed:
            raise ValueError(f"model {self.spec} needs platform.kind = 'fixed' (seed Eq. 2.30: r(0, t) = 0); "
                             "for a free platform use 'bead:N'")
        if float(scene.tether.density) <= 0:
            raise ValueError(f"tether.density must be > 0 for model {self.spec} (its beads carry the line's mass); "
                             "use the dumbbell for a massless tether")
        ic = scene.initial
        if isinstance(ic, ExplicitNodes) and ic.positions.shape[0] != self.n_segments + 2:
            raise ValueError(f"initial.positions has {ic.positions.shape[0]} rows but model {self.spec} has "
                             f"{self.n_segments + 2} points (end body, {self.n_segments} beads, platform)")

    # -- the chain the nodes describe ---------------------------------------------------------------------------------

    def link_lengths(self, scene: Scene):
        """Natural lengths [m] of the links, row 0 at the end body: h/2, h, …, h, h/2."""
        h = scene.tether.length / self.n_segments
        return jnp.full(self.n_segments + 1, h).at[0].set(0.5 * h).at[-1].set(0.5 * h)

    def point_masses(self, scene: Scene):
        """Masses [kg] of the moving points, row 0 the end body, then the N beads."""
        h = scene.tether.length / self.n_segments
        return jnp.full(self.n_segments + 1, scene.tether.density * h).at[0].set(scene.end_body.mass)

    def _state(self, t, y, scene):
        _, time = self.scales(scene)
        strain, strain_rate, unit, normal_rate = _tangent_frame(y[0], y[1] / time)
        ell0 = self.link_lengths(scene)
        links, link_rates, _, _ = _link_vectors(ell0, jnp.zeros_like(ell0), strain, strain_rate, unit, normal_rate)
        tension = scene.tether.law.tension(strain, strain_rate, scene.tether.EA)
        return strain, strain_rate, unit, normal_rate, _sum_from_exit(links), _sum_from_exit(link_rates), tension

    # -- the model interface --------------------------------------------------------------------------------------

    def initial_state(self, scene):
        _, time = self.scales(scene)
        ell0 = self.link_lengths(scene)
        masses = jnp.concatenate([self.point_masses(scene), jnp.full(1, jnp.inf)])
        r, v = initial_nodes(scene, masses, ell0)
        state = _state_from_points(r, v, ell0, jnp.zeros_like(ell0), time)
        if scene.tether.law.damped:
            state = state + (jnp.asarray(0.0),)
        if has_external_work(scene):
            state = state + (jnp.asarray(0.0),)
        return state

    def vector_field(self, t, y, scene):
        _, time = self.scales(scene)
        strain, strain_rate, unit, normal_rate, r, v, tension = self._state(t, y, scene)
        masses = self.point_masses(scene)
        accel, force_power = _point_accelerations(scene, t, r, v, masses, tension, unit, None)
        # w_j = [(1 + ε_j)τ_j]¨: the link's vector accelerates as its two points do (the exit is fixed).
        ell0 = self.link_lengths(scene)
        link_accel = (accel - jnp.pad(accel[1:], ((0, 1), (0, 0)))) / ell0[:, None]
        derivative = _accelerations(y[0], y[1], link_accel, strain, strain_rate, unit, normal_rate, time)
        if scene.tether.law.damped:
            damping = tension - scene.tether.law.elastic_tension(strain, scene.tether.EA)
            derivative = derivative + (jnp.sum(damping * ell0 * strain_rate) / self.energy_scale(scene),)
        if has_external_work(scene):
            derivative = derivative + (force_power / self.energy_scale(scene),)
        return derivative

    def stiff_part(self, t, y, scene):
        """The axial part of the vector field: dε/dt = ε̇ and the tensions' share of ε̈ (`_axial_strain_accel`),
        zero elsewhere; the rest (the lateral motion, the field, the spin term of ε̈) is slow (docs/strain.md §7)."""
        _, time = self.scales(scene)
        return _stiff_part(y, time, scene, self.point_masses(scene), self.link_lengths(scene), None)

    def stiff_layout(self, scene):
        """ε and ε̇ of the node rows of x and ẋT (columns 3 and 7 of a node's (x, ẋT) row): a node's axial
        equations read its neighbours only, and the stiff part's other rows are zero."""
        return StiffLayout(BlockLayout((0, 1)), columns=(3, 7))

    def observe(self, t, y, scene):
        *_, r, v, tension = self._state(t, y, scene)
        return Nodes(r, v, jnp.ones(self.n_segments + 2, bool), tension)

    def energy(self, t, y, scene):
        strain, _, _, _, r, v, _ = self._state(t, y, scene)
        masses = self.point_masses(scene)
        kinetic = 0.5 * jnp.sum(masses * jnp.sum(v[:-1] ** 2, axis=-1))
        potential = jnp.sum(masses * scene.field.potential(t, r[:-1]))
        strain_energy = jnp.sum(self.link_lengths(scene) * scene.tether.law.elastic_energy(strain, scene.tether.EA))
        return kinetic + potential + strain_energy

    def dissipated(self, t, y, scene):
        if not scene.tether.law.damped:
            return jnp.asarray(0.0)
        return y[2] * self.energy_scale(scene)

    def force_work(self, t, y, scene):
        return y[-1] * self.energy_scale(scene) if has_external_work(scene) else jnp.asarray(0.0)

    def max_frequency(self, scene):
        """The top axial frequency of the taut chain at zero strain: √λ_max of M⁻¹K, K the links' EA/ℓ0 (the
        lateral modes, stiffened by the tension only, are slower)."""
        stiffness = float(scene.tether.EA) / np.asarray(self.link_lengths(scene))
        masses = np.asarray(self.point_masses(scene))
        # K on the free points 0..N (the exit point is fixed): link k joins points k and k + 1.
        diagonal = stiffness + np.concatenate([[0.0], stiffness[:-1]])
        scaled = diagonal / masses
        off = -stiffness[:-1] / np.sqrt(masses[:-1] * masses[1:])
        matrix = np.diag(scaled) + np.diag(off, 1) + np.diag(off, -1)
        return float(np.sqrt(np.linalg.eigvalsh(matrix)[-1]))

    def node_positions(self, t, y, scene):
        """The seed's trapezoid positions r(s_j) [m] at the N + 1 nodes, row 0 the end body (node N)."""
        r = self.observe(t, y, scene).positions
        return jnp.concatenate([r[:1], 0.5 * (r[1:-2] + r[2:-1]), r[-1:]])

    def unit_tangent_drift(self, y) -> tuple:
        """(max ||τ_j| − 1|, max |τ_j·τ̇_j|·T): how far the integrator has carried the state off the two first
        integrals it keeps exactly (`y` the scaled state)."""
        tangent, tangent_rate = y[0][..., :3], y[1][..., :3]
        return (jnp.max(jnp.abs(_norm(tangent) - 1.0), axis=-1),
                jnp.max(jnp.abs(_dot(tangent, tangent_rate)), axis=-1))


class DeployingStrain(AbstractStrain):
    """`Strain` under a deployed length that changes in time (seed Eqs. 2.44–2.52), in fixed-capacity padded arrays.

    The line is n cells from the end body: n − 1 of natural length h, the cell at the exit of η = L(t) − (n − 1)h,
    each with its mass on a bead at its middle (the chain the seed's 2.40–2.42 are at fixed length; its 2.47–2.50
    differ in the exit cell, docs/strain.md §4–§5). Link k joins point k and point k + 1 (point 0 the end body, points 1..n the beads, point n + 1 the exit
    at the origin) with natural length (c_{k−1} + c_k)/2, c the cell lengths: the two links at the exit bead grow at
    L̇/2 each, and the exit bead gains mass at ρL̇, arriving with its velocity (no thrust). Rows past the exit are
    padding (links of zero length).

    When η > `insert_above`·h the exit cell splits into a cell of h and a new exit cell of η − h; when η <
    `remove_below`·h the exit cell merges with its neighbour (Eq. 2.52's band [0.5h, 1.5h), widened to 0.4 so
    that a split does not land on the threshold). As in the seed, a new node's (1 + ε)τ is interpolated linearly
    between its neighbours and a merge deletes node 1; the rates are set so that every point but the exit cell's
    beads keeps its position and velocity, and a merge's two new links take the old strains averaged over their
    material (`insert`, `remove`). The engine records the energy jump.

    State (scaled by L_max = n_segments·h and its slow time T): `(x, ẋT, energy)` plus `(L, L̇T)/L_max` under
    length dynamics, x of shape (capacity + 1, 4) with columns (τx, τy, τz, ε), row 0 the link at the end body;
    `energy` = (dissipated, deployer work[, external forces' work]) in units of the end body's m(L_max/T)².
    """

    n_segments: int = eqx.field(static=True)
    capacity_cells: int = eqx.field(static=True)
    segment_length: float = eqx.field(static=True)
    initial_active: int = eqx.field(static=True)
    insert_above: float = eqx.field(static=True, default=1.5)
    remove_below: float = eqx.field(static=True, default=0.4)

    def __check_init__(self):
        if not 0.0 < self.remove_below < 1.0 < self.insert_above or self.insert_above - 1.0 <= self.remove_below:
            raise ValueError(
                "strain model thresholds must satisfy 0 < remove_below < 1 < insert_above and insert_above − 1 > "
                f"remove_below (so a remesh lands inside the band); got remove_below = {self.remove_below}, "
                f"insert_above = {self.insert_above}"
            )

    @classmethod
    def for_scene(cls, scene: Scene, n_segments: int, capacity: int | None = None, **thresholds):
        """h = L_max/`n_segments`; `capacity` (cells) defaults to what L_max needs."""
        if not isinstance(n_segments, int) or isinstance(n_segments, bool) or n_segments < 1:
            raise ValueError(f"strain model: n_segments must be an integer ≥ 1; got {n_segments!r}")
        if not scene.variable_length:
            raise ValueError("DeployingStrain needs a scene with a deployer that changes the length")
        initial = float(scene.tether.length)
        _, longest = scene.deployer.length_range(initial)
        h = longest / n_segments
        remove_below = thresholds.get("remove_below", 0.4)
        needed = _active_cells(longest, h, remove_below)
        if capacity is None:
            capacity = needed
        elif not isinstance(capacity, int) or capacity < needed:
            raise ValueError(f"capacity {capacity!r} is too small: the profile reaches {longest:g} m, which needs "
                             f"capacity ≥ {needed} with cells of {h:g} m")
        return cls(n_segments, capacity, h, _active_cells(initial, h, remove_below), **thresholds)

    @property
    def capacity(self):
        return self.capacity_cells + 1

    @property
    def max_active(self) -> int:
        return self.capacity_cells

    def remeshes(self, scene):
        return True

    def check_scene(self, scene):
        if not scene.variable_length:
            raise ValueError("DeployingStrain needs a scene with a deployer that changes the length; use Strain "
                             "for fixed length")
        refuse_free_platform_deployment(self, scene)
        # The scene itself refuses explicit nodes under a deployer.
        if float(scene.tether.density) <= 0:
            raise ValueError(f"tether.density must be > 0 for model {self.spec} (its beads carry the line's mass); "
                             "use the dumbbell for a massless tether")

    def scales(self, scene):
        return scales_at(scene, self.segment_length * self.n_segments)

    # -- the chain of the active cells ----------------------------------------------------------------------------

    def kinematics(self, t, y, scene):
        """(L, L̇, L̈) [m, m/s, m/s²]; under length dynamics L̈ is 0 here (the model computes it from the exit
        tension)."""
        return length_state.kinematics(t, y, scene, *self.scales(scene))

    def cells(self, n_active, eta, rate, accel):
        """(c, ċ, c̈): the natural lengths [m] of the cells (rows ≥ n_active are zero) and their derivatives."""
        k = jnp.arange(self.capacity_cells)
        exit_cell = k == n_active - 1
        c = jnp.where(k < n_active - 1, self.segment_length, jnp.where(exit_cell, eta, 0.0))
        return c, jnp.where(exit_cell, rate, 0.0), jnp.where(exit_cell, accel, 0.0)

    @staticmethod
    def links(cells):
        """Natural lengths of the links from the cells': (c_{k−1} + c_k)/2, link 0 at the end body."""
        padded = jnp.concatenate([jnp.zeros(1), cells, jnp.zeros(1)])
        return 0.5 * (padded[:-1] + padded[1:])

    def masses(self, cells, scene):
        """Masses [kg] of the moving points (the end body, then the beads; padding gets 1 kg, never used)."""
        beads = jnp.where(cells > 0, scene.tether.density * cells, 1.0)
        return jnp.concatenate([jnp.asarray(scene.end_body.mass, float)[None], beads])

    def _chain(self, t, y, n_active, scene):
        _, time = self.scales(scene)
        length, rate, accel = self.kinematics(t, y, scene)
        eta = length - (n_active - 1) * self.segment_length
        cells, cell_rates, cell_accels = self.cells(n_active, eta, rate, accel)
        ell0, ell0_rate, ell0_accel = self.links(cells), self.links(cell_rates), self.links(cell_accels)
        active_links = jnp.arange(self.capacity_cells + 1) <= n_active
        strain, strain_rate, unit, normal_rate = _tangent_frame(y[0], y[1] / time)
        links, link_rates, u, u_rate = _link_vectors(ell0, ell0_rate, strain, strain_rate, unit, normal_rate)
        law, EA = scene.tether.law, scene.tether.EA
        tension = jnp.where(active_links, law.tension(strain, strain_rate, EA), 0.0)
        return dict(length=length, rate=rate, eta=eta, cells=cells, ell0=ell0, ell0_rate=ell0_rate,
                    ell0_accel=ell0_accel, active_links=active_links, strain=strain, strain_rate=strain_rate,
                    unit=unit, normal_rate=normal_rate, u=u, u_rate=u_rate, r=_sum_from_exit(links),
                    v=_sum_from_exit(link_rates), tension=tension)

    # -- the model interface --------------------------------------------------------------------------------------

    def initial_state(self, scene):
        n = self.initial_active
        _, time = self.scales(scene)
        eta0 = scene.tether.length - (n - 1) * self.segment_length
        cells, _, _ = self.cells(n, eta0, 0.0, 0.0)
        ell0 = self.links(cells)
        masses = jnp.concatenate([self.masses(cells, scene)[: n + 1], jnp.full(1, jnp.inf)])
        r, v = initial_nodes(scene, masses, ell0[: n + 1])
        # Tether paying out at L̇(0) slides out of the deployer with every link's ε and τ at rest: the pay-out
        # velocities are the growing links' ℓ̇0(1 + ε)τ, summed from the exit (the state's own kinematics, so `v`
        # converts with ℓ̇0 = 0). The exit bead, in the middle of its cell, moves at L̇/2 and the others at L̇.
        pad = ((0, self.capacity_cells - n), (0, 0))
        x, xd = _state_from_points(jnp.pad(r, pad), jnp.pad(v, pad), ell0, jnp.zeros_like(ell0), time)
        length, _ = self.scales(scene)
        energies = jnp.zeros(3 if has_external_work(scene) else 2)
        return (x, xd, energies) + length_state.initial_entry(scene, length, time), n

    def vector_field(self, t, y, args):
        scene, n_active = args
        length_scale, time = self.scales(scene)
        c = self._chain(t, y, n_active, scene)
        masses = self.masses(c["cells"], scene)
        active_points = jnp.arange(self.capacity_cells + 1) <= n_active  # the end body and the n beads
        accel, force_power = _point_accelerations(scene, t, c["r"], c["v"], masses, c["tension"], c["unit"],
                                                  active_points)
        ell0_accel = c["ell0_accel"]
        tail = ()
        if length_state.has_length_dynamics(scene):
            exit_tension, exit_strain = c["tension"][n_active], c["strain"][n_active]
            reading = DeployerReading(t, c["length"], c["rate"], c["r"][0], c["v"][0], accel[0], exit_tension,
                                      exit_strain)
            length_accel = length_state.acceleration(reading, scene)
            _, _, cell_accels = self.cells(n_active, c["eta"], c["rate"], length_accel)
            ell0_accel = self.links(cell_accels)
            tail = length_state.derivative(c["rate"], length_accel, length_scale, time)
        # d̈ = ℓ̈0 u + 2ℓ̇0 u̇ + ℓ0 ü for each link d = ℓ0 u joining two points (the exit fixed).
        ell0 = c["ell0"]
        safe = jnp.where(c["active_links"], ell0, 1.0)
        link_accel = accel - jnp.pad(accel[1:], ((0, 1), (0, 0)))
        pay_out = ell0_accel[:, None] * c["u"] + 2.0 * c["ell0_rate"][:, None] * c["u_rate"]
        link_accel = (link_accel - pay_out) / safe[:, None]
        dx, dxd = _accelerations(y[0], y[1], link_accel, c["strain"], c["strain_rate"], c["unit"], c["normal_rate"],
                                 time)
        mask = c["active_links"][:, None]
        dx, dxd = jnp.where(mask, dx, 0.0), jnp.where(mask, dxd, 0.0)
        law, EA = scene.tether.law, scene.tether.EA
        damping = c["tension"] - jnp.where(c["active_links"], law.elastic_tension(c["strain"], EA), 0.0)
        dissipation = jnp.sum(damping * ell0 * c["strain_rate"])
        # Deployer power (docs/strain.md): the energy the exit bead's gained mass brings, ρL̇(v²/2 + Φ), and the
        # strain energy less the tension's work at the two links that grow at L̇/2.
        exit_bead = n_active
        v_exit, r_exit = c["v"][exit_bead], c["r"][exit_bead]
        rho = scene.tether.density
        carried = rho * c["rate"] * (0.5 * jnp.sum(v_exit**2) + scene.field.potential(t, r_exit[None])[0])
        grown = law.elastic_energy(c["strain"], EA) - c["tension"] * (1.0 + c["strain"])
        deployer_power = carried + jnp.sum(jnp.where(c["active_links"], c["ell0_rate"] * grown, 0.0))
        powers = [force_power] if has_external_work(scene) else []
        energies = jnp.stack([dissipation, deployer_power, *powers]) / self.energy_scale(scene)
        return (dx, dxd, energies) + tail

    def stiff_part(self, t, y, args):
        """As `Strain.stiff_part`, on the active links (the pay-out terms of ü are slow, and explicit)."""
        scene, n_active = args
        _, time = self.scales(scene)
        length, _, _ = self.kinematics(t, y, scene)
        cells, _, _ = self.cells(n_active, length - (n_active - 1) * self.segment_length, 0.0, 0.0)
        active = jnp.arange(self.capacity_cells + 1) <= n_active
        return _stiff_part(y, time, scene, self.masses(cells, scene), self.links(cells), active)

    def stiff_layout(self, scene):
        """As `Strain.stiff_layout`, padding included (its axial equations are zero)."""
        return StiffLayout(BlockLayout((0, 1)), columns=(3, 7))

    def observe(self, t, y, args):
        scene, n_active = args
        c = self._chain(t, y, n_active, scene)
        return Nodes(c["r"], c["v"], jnp.arange(self.capacity_cells + 2) <= n_active + 1, c["tension"])

    def energy(self, t, y, args):
        scene, n_active = args
        c = self._chain(t, y, n_active, scene)
        masses = self.masses(c["cells"], scene)
        moving = jnp.arange(self.capacity_cells + 1) <= n_active
        r, v = c["r"][:-1], c["v"][:-1]
        point = masses * (0.5 * jnp.sum(v**2, -1) + scene.field.potential(t, r))
        strain_energy = c["ell0"] * scene.tether.law.elastic_energy(c["strain"], scene.tether.EA)
        return jnp.sum(jnp.where(moving, point, 0.0)) + jnp.sum(jnp.where(c["active_links"], strain_energy, 0.0))

    def dissipated(self, t, y, args):
        return y[2][0] * self.energy_scale(args[0])

    def deployer_work(self, t, y, args):
        return y[2][1] * self.energy_scale(args[0])

    def force_work(self, t, y, args):
        return y[2][2] * self.energy_scale(args[0]) if has_external_work(args[0]) else jnp.asarray(0.0)

    def deployed_length(self, t, y, args):
        return self.kinematics(t, y, args[0])[0]

    def tether_mass(self, t, y, args):
        return args[0].tether.density * self.deployed_length(t, y, args)

    def max_frequency(self, scene):
        # The shortest exit cell, remove_below·h: its bead of ρ·that between two links of half its length.
        shortest = self.remove_below * self.segment_length
        return float(2.0 * np.sqrt(2.0 * float(scene.tether.EA) / (float(scene.tether.density) * shortest**2)))

    # -- remeshing ------------------------------------------------------------------------------------------------

    def remesh_conditions(self, t, y, args):
        """(insert, remove, limit): floats that cross zero when a cell must be split or merged, and when a
        length-dynamics deployer reaches the end of its length range."""
        scene, n_active = args
        length, _, _ = self.kinematics(t, y, scene)
        eta = length - (n_active - 1) * self.segment_length
        insert = eta - self.insert_above * self.segment_length
        remove = jnp.where(n_active >= 2, eta - self.remove_below * self.segment_length, 1.0)
        limit = jnp.asarray(1.0)
        if length_state.has_length_dynamics(scene):
            limit = length_state.limit_margin(length, self.length_limits(scene)) / self.segment_length
        return insert, remove, limit

    def insert(self, t, y, n_active, scene):
        """Seed Eq. 2.52, case 1: a node at natural distance h from node 1 toward the exit, its (1 + ε)τ
        interpolated linearly between node 0 (the exit, which keeps its values) and node 1, as in the seed; its rate
        is the interpolated one plus what keeps every old point's velocity (the link it sits on stops growing), so
        that only the exit cell's bead, now two, changes."""
        _, time = self.scales(scene)
        length, rate, _ = self.kinematics(t, y, scene)
        eta = length - (n_active - 1) * self.segment_length
        weight = self.segment_length / eta  # of node 0 in the new node
        x, xd = y[0], y[1]
        u, u_rate = _link_vectors_of(x, xd / time)
        exit_row = n_active  # node 0; node 1 is the row before it
        new_u = weight * u[exit_row] + (1 - weight) * u[exit_row - 1]
        new_rate = (weight * u_rate[exit_row] + (1 - weight) * u_rate[exit_row - 1]
                    + (rate / eta) * (u[exit_row - 1] - new_u))
        new_x, new_xd = _state_from_link_vectors(new_u[None], new_rate[None], time)
        x = x.at[exit_row + 1].set(x[exit_row]).at[exit_row].set(new_x[0])
        xd = xd.at[exit_row + 1].set(xd[exit_row]).at[exit_row].set(new_xd[0])
        return (x, xd) + tuple(y[2:]), n_active + 1

    def remove(self, t, y, n_active, scene):
        """Seed Eq. 2.52, case 2: node 1 goes and the exit cell (η) merges with its neighbour (h). The seed keeps
        node 0's values. Here the two new links (the merged cell's exit link, and the link from its bead to the next
        point b2) take the old strains averaged over the material they cover, and their rates likewise, and every
        point from b2 on keeps its position and velocity: the merged bead M is where the two links of those
        lengths meet, in the plane of b2 and the old polyline, its velocity the old beads' mass-weighted one with
        its component along the exit link set by that link's strain rate. Keeping a link's (1 + ε)τ instead (an
        earlier version) moved the strains by the chords' O(δ²) across the bends δ between links, which at the
        strains of a taut tether in orbit (1e-5) was a jump of 10× the strain (S3-taut, docs/strain.md §4)."""
        _, time = self.scales(scene)
        length, rate, _ = self.kinematics(t, y, scene)
        h = self.segment_length
        eta = length - (n_active - 1) * h
        x, xd = y[0], y[1]
        strain, strain_rate, unit, normal_rate = _tangent_frame(x, xd / time)
        e = n_active  # the exit link's row; the links at rows e − 1 and e − 2 follow toward the end body
        rows = jnp.stack([e, e - 1, e - 2])
        beyond = jnp.where(n_active >= 3, h, 0.0)  # the cell past the neighbour (0: the end body)
        ell0 = jnp.stack([eta / 2, (eta + h) / 2, (h + beyond) / 2])
        ell0_rate = jnp.stack([rate / 2, rate / 2, 0.0])
        links, link_rates, _, _ = _link_vectors(ell0, ell0_rate, strain[rows], strain_rate[rows], unit[rows],
                                                normal_rate[rows])
        b0, v0 = links[0], link_rates[0]
        b1, v1 = b0 + links[1], v0 + link_rates[1]
        b2, v2 = b1 + links[2], v1 + link_rates[2]
        # The new links' natural lengths, and the strains (and rates) averaged over the material each covers.
        new_ell0 = jnp.stack([(eta + h) / 2, (eta + h + beyond) / 2])
        weights = jnp.array([[eta, h, 0.0], [0.0, eta, h + beyond]]) / jnp.stack([eta + h, eta + h + beyond])[:, None]
        new_strain, new_strain_rate = weights @ strain[rows], weights @ strain_rate[rows]
        stretched = new_ell0 * (1.0 + new_strain)
        # M on the two spheres |M| = stretched[0], |b2 − M| = stretched[1], toward the old polyline's point there.
        chord = jnp.linalg.norm(b2)
        along_chord = b2 / chord
        a = (stretched[0] ** 2 - stretched[1] ** 2 + chord**2) / (2.0 * chord)
        polyline = (eta * b0 + h * b1) / (eta + h)
        off = polyline - jnp.dot(polyline, along_chord) * along_chord
        off_size = jnp.linalg.norm(off)
        normal = jnp.where(off_size > 0, off / jnp.where(off_size > 0, off_size, 1.0), 0.0)
        merged = a * along_chord + jnp.sqrt(jnp.maximum(stretched[0] ** 2 - a**2, 0.0)) * normal
        # Its velocity: the mass-weighted one, corrected along the exit link to that link's averaged strain rate.
        guess = (eta * v0 + h * v1) / (eta + h)
        exit_unit = merged / jnp.linalg.norm(merged)
        exit_length_rate = (rate / 2) * (1.0 + new_strain[0]) + new_ell0[0] * new_strain_rate[0]
        merged_velocity = guess + (exit_length_rate - jnp.dot(exit_unit, guess)) * exit_unit
        points = jnp.stack([b2, merged, jnp.zeros(3)])
        velocities = jnp.stack([v2, merged_velocity, jnp.zeros(3)])
        new_x, new_xd = _state_from_points(points, velocities, new_ell0[::-1], jnp.full(2, rate / 2), time)
        padding = jnp.array([0.0, 0.0, 1.0, 0.0])
        x = x.at[e - 2].set(new_x[0]).at[e - 1].set(new_x[1]).at[e].set(padding)
        xd = xd.at[e - 2].set(new_xd[0]).at[e - 1].set(new_xd[1]).at[e].set(0.0)
        return (x, xd) + tuple(y[2:]), n_active - 1


def _active_cells(length: float, h: float, remove_below: float) -> int:
    """Active cells for a deployed `length`: the most n ≥ 1 with η = length − (n − 1)h ≥ remove_below·h."""
    return max(1, math.floor(length / h - remove_below + 1e-12) + 1)


register("strain", "strain:N", "N segments in strain and unit-tangent variables (seed §2.4; cells of L_max/N split "
         "and merged at the exit under a changing length)",
         lambda argument, scene: Strain(integer_argument("strain:N", argument, "N")))
