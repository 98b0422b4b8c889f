"""The bead model of seed §2.1 (Fig. 2.4) for a deployed length that changes in time, in fixed-capacity padded
arrays: beads are inserted next to the deployer when the segment there grows too long, and removed when it
shrinks too short (the thresholds of seed §2.4, Eq. 2.52)."""

import math

import equinox as eqx
import jax.numpy as jnp

from .._block_solve import BlockLayout
from .._controllers import DeployerReading
from .._forces import body_forces
from .._tether_loads import (has_external_work, has_tether_loads, points_per_segment, segment_loads,
                             tether_current)
from .._scene import Scene
from . import _length_state as length_state
from ._base import AbstractTetherModel, Lumping, Nodes, refuse_free_platform_deployment, scales_at
from ._chain import end_rows, initial_nodes, segment_state


def _ell0(n_active, eta, ell, capacity):
    k = jnp.arange(capacity)
    # Inactive segments get length 1 so that nothing divides by zero; their tension is masked to zero.
    return jnp.where(k < n_active - 1, ell, jnp.where(k == n_active - 1, eta, 1.0))


class DeployingBead(AbstractTetherModel):
    """Beads of nominal segment length ℓ, the segment next to the deployer of natural length η = L(t) − (n − 1)ℓ
    with n the number of active segments. Row 0 is the end body, rows 1..n−1 the beads, row n the platform at
    the origin; rows beyond are padding (at rest at the origin).

    Masses split each segment equally between its nodes, so the bead next to the deployer has ρ(ℓ + η)/2 and
    gains mass at ρL̇/2; the gained mass arrives with that bead's velocity (no thrust), and the energy it brings,
    with the work of the tension at the exit, is the deployer work accumulated in the state.

    When η > `insert_above`·ℓ a bead is inserted at natural distance ℓ from the last one, at the position and
    material velocity of a uniformly stretched straight segment streaming out of the deployer; when η <
    `remove_below`·ℓ the last bead is removed and its two segments merge. The defaults 1.5 and 0.4 bracket the
    seed's band [0.5ℓ, 1.5ℓ) so that neither threshold is met right after a remesh.

    Build it with `DeployingBead.for_scene(scene, n_segments)`: ℓ = L_max/n_segments over the profile's range.

    Under a deployer with length dynamics (rate controller, reel) the length and its rate are states too, and L̈
    comes from the deployer reading the end body and the exit tension.

    With `massless=True` (the elastic dumbbell under a length change: one segment, capacity 1) the tether's mass
    is neglected and only the end body moves.

    State (scaled by L_max and the slow time T): `(q, p, energy)`, plus `(L, L̇T)/L_max` under length dynamics,
    with q, p of shape (capacity, 3) and `energy` = (dissipated, deployer work[, external forces' work]) in units of
    the end body's m(L_max/T)² (the forces' work only with body forces).
    """

    n_segments: int = eqx.field(static=True)
    capacity: int = eqx.field(static=True)
    segment_length: float = eqx.field(static=True)
    initial_active: int = eqx.field(static=True)
    insert_above: float = eqx.field(static=True, default=1.5)
    remove_below: float = eqx.field(static=True, default=0.4)
    massless: bool = eqx.field(static=True, default=False)

    def __check_init__(self):
        if not 0.0 < self.remove_below < 1.0 < self.insert_above or self.insert_above - 1.0 <= self.remove_below:
            raise ValueError(
                "bead thresholds must satisfy 0 < remove_below < 1 < insert_above and insert_above − 1 > "
                f"remove_below (so a remesh lands inside the band); got remove_below = {self.remove_below}, "
                f"insert_above = {self.insert_above}"
            )

    @classmethod
    def for_scene(cls, scene: Scene, n_segments: int, capacity: int | None = None, **thresholds):
        """ℓ = L_max/`n_segments`; `capacity` (node rows besides the platform) defaults to what L_max needs."""
        if not isinstance(n_segments, int) or n_segments < 1:
            raise ValueError(f"bead model: n_segments must be an integer ≥ 1; got {n_segments!r}")
        if not scene.variable_length:
            raise ValueError("DeployingBead needs a scene with a deployer that changes the length")
        initial = float(scene.tether.length)
        _, longest = scene.deployer.length_range(initial)
        ell = longest / n_segments
        remove_below = thresholds.get("remove_below", 0.4)
        needed = cls.active_segments(longest, ell, remove_below)
        if capacity is None:
            capacity = needed
        elif not isinstance(capacity, int) or capacity < needed:
            raise ValueError(
                f"capacity {capacity!r} is too small: the profile reaches {longest:g} m, which needs capacity ≥ "
                f"{needed} with segments of {ell:g} m"
            )
        initial_active = cls.active_segments(initial, ell, remove_below)
        return cls(n_segments, capacity, ell, initial_active, **thresholds)

    @staticmethod
    def active_segments(length: float, ell: float, remove_below: float) -> int:
        """Active segments for a deployed `length`: the most n ≥ 1 with η = length − (n − 1)ℓ ≥ remove_below·ℓ."""
        return max(1, math.floor(length / ell - remove_below + 1e-12) + 1)

    @classmethod
    def elastic_dumbbell(cls, scene: Scene) -> "DeployingBead":
        """The massless elastic link of `ElasticDumbbell` under the scene's length change."""
        initial = float(scene.tether.length)
        if not scene.variable_length:
            raise ValueError("DeployingBead.elastic_dumbbell needs a scene with a deployer that changes the length")
        _, longest = scene.deployer.length_range(initial)
        # insert_above > L_max/ℓ = 1: the single segment never splits.
        return cls(1, 1, longest, 1, insert_above=2.0, remove_below=0.4, massless=True)

    @property
    def spec(self):
        return "dumbbell:elastic" if self.massless else f"bead:{self.n_segments}"

    @property
    def max_active(self) -> int:
        """The most active segments the padded arrays hold (the remeshing solve's capacity check)."""
        return self.capacity

    @property
    def lumping(self):
        return Lumping("elastic") if self.massless else Lumping("beads", self.n_segments)

    def remeshes(self, scene):
        return True

    def jacobian_layout(self, scene):
        """Node rows of q and p (padding rows included: their equations are zero); the length states and the
        energies are the border, and the end body joins it under a tether current."""
        return BlockLayout((0, 1), end_rows(scene, self.capacity))

    def check_scene(self, scene):
        if not scene.variable_length:
            raise ValueError("DeployingBead needs a scene with a deployer that changes the length; use Bead for "
                             "fixed length")
        refuse_free_platform_deployment(self, scene)
        if not self.massless and float(scene.tether.density) <= 0:
            raise ValueError("tether.density must be > 0 for the bead model; use the dumbbell for a massless "
                             "tether")

    # -- helpers -------------------------------------------------------------------------------------------------

    def scales(self, scene):
        """The longest deployed length L_max = n_segments·ℓ and its slow time."""
        return scales_at(scene, self.segment_length * self.n_segments)

    def length_rates(self, t, y, scene):
        """(L [m], L̇ [m/s]): from the profile, or from the state under length dynamics."""
        length, rate, _ = length_state.kinematics(t, y, scene, *self.scales(scene))
        return length, rate

    def eta(self, t, y, n_active, scene):
        length, rate = self.length_rates(t, y, scene)
        return length - (n_active - 1) * self.segment_length, rate

    def _density(self, scene):
        return 0.0 if self.massless else scene.tether.density

    def masses(self, n_active, eta, scene):
        """Masses [kg] of rows 0..capacity−1 (padding rows get 1 kg, never used)."""
        ell0 = _ell0(n_active, eta, self.segment_length, self.capacity)
        rows = jnp.arange(self.capacity)
        before = jnp.where(rows >= 1, jnp.roll(ell0, 1), 0.0)
        tether_mass = 0.5 * self._density(scene) * (before + ell0)
        mass = tether_mass + jnp.where(rows == 0, scene.end_body.mass, 0.0)
        return jnp.where(rows < n_active, mass, 1.0), tether_mass

    def _nodes(self, y, n_active, scene):
        length, time = self.scales(scene)
        active = (jnp.arange(self.capacity) < n_active)[:, None]
        zero = jnp.zeros((1, 3))
        r = jnp.concatenate([jnp.where(active, y[0] * length, 0.0), zero])
        v = jnp.concatenate([jnp.where(active, y[1] * (length / time), 0.0), zero])
        return r, v

    def _segments(self, t, y, n_active, scene):
        eta, rate = self.eta(t, y, n_active, scene)
        ell0 = _ell0(n_active, eta, self.segment_length, self.capacity)
        r, v = self._nodes(y, n_active, scene)
        tangent, strain, strain_rate = segment_state(r, v, ell0)
        last = jnp.arange(self.capacity) == n_active - 1
        # The deployer segment's natural length grows at L̇: ε = ℓ/η − 1 gives ε̇ = ℓ̇/η − (1 + ε)L̇/η.
        strain_rate = strain_rate - jnp.where(last, (1.0 + strain) * rate / eta, 0.0)
        seg_active = jnp.arange(self.capacity) < n_active
        law, EA = scene.tether.law, scene.tether.EA
        tension = jnp.where(seg_active, law.tension(strain, strain_rate, EA), 0.0)
        return eta, rate, ell0, r, v, tangent, strain, strain_rate, tension, seg_active, last

    # -- the model interface --------------------------------------------------------------------------------------

    def initial_state(self, scene):
        n = self.initial_active
        length0 = scene.tether.length
        eta0 = length0 - (n - 1) * self.segment_length
        ell0 = jnp.concatenate([jnp.full(n - 1, self.segment_length), eta0[None]])
        masses, _ = self.masses(n, eta0, scene)
        r, v = initial_nodes(scene, jnp.concatenate([masses[:n], jnp.full(1, jnp.inf)]), ell0)
        # Tether paying out at L̇(0) slides out of the deployer: every node moves at L̇ ∂r/∂σ (σ the natural
        # distance from the exit), which for the straight initial line is L̇ r/σ.
        _, rate0 = length_state.initial_rates(scene)
        sigma = jnp.cumsum(ell0[::-1])[::-1]
        v = v.at[:n].add(rate0 * r[:n] / sigma[:, None])
        length, time = self.scales(scene)
        pad = ((0, self.capacity - n), (0, 0))
        q = jnp.pad(r[:n] / length, pad)
        p = jnp.pad(v[:n] * (time / length), pad)
        y0 = (q, p, jnp.zeros(3 if has_external_work(scene) else 2)) + length_state.initial_entry(scene, length, time)
        return y0, n

    def vector_field(self, t, y, args):
        scene, n_active = args
        length, time = self.scales(scene)
        eta, rate, ell0, r, v, tangent, strain, strain_rate, tension, _, last = self._segments(t, y, n_active, scene)
        link_force = tension[:, None] * tangent
        force = link_force - jnp.pad(link_force, ((1, 0), (0, 0)))[:-1]
        masses, _ = self.masses(n_active, eta, scene)
        free_r, free_v = r[:-1], v[:-1]
        accel = force / masses[:, None] + scene.field.acceleration(t, free_r, free_v)
        powers = []
        active = (jnp.arange(self.capacity) < n_active)[:, None]
        if has_external_work(scene):  # the end body is row 0; the platform is fixed
            on_end, _, force_power = body_forces(scene, t, r[0], v[0], jnp.zeros(3), jnp.zeros(3))
            loads = jnp.zeros_like(free_r).at[0].add(on_end)
            if has_tether_loads(scene):
                # Padding rows sit at the exit, so the segments past the deployer one have zero length.
                current = tether_current(scene, t, r[0], v[0], jnp.zeros(3), jnp.zeros(3))
                along = jnp.where(active, segment_loads(scene, t, r, v, current, points_per_segment(self.capacity))
                                  [:-1], 0.0)
                loads = loads + along
                force_power = force_power + jnp.sum(along * free_v)
            if scene.field.time_dependent:
                field_power = masses * scene.field.power(t, free_r, free_v)
                force_power = force_power + jnp.sum(jnp.where(active[:, 0], field_power, 0.0))
            accel = accel + loads / masses[:, None]
            powers = [force_power]
        dq = jnp.where(active, y[1] / time, 0.0)
        dp = jnp.where(active, accel * (time / length), 0.0)
        law, EA = scene.tether.law, scene.tether.EA
        damping = tension - jnp.where(jnp.arange(self.capacity) < n_active, law.elastic_tension(strain, EA), 0.0)
        dissipation = jnp.sum(damping * ell0 * strain_rate)
        # Deployer power = ∂E/∂t at fixed state (mass gained at the last bead, the deployer segment's strain
        # energy) minus the damping force's work on the material leaving the exit; see docs/models.md.
        last_row = n_active - 1
        v_last, r_last = free_v[last_row], free_r[last_row]
        mass_rate = 0.5 * self._density(scene) * rate
        kinetic_potential = 0.5 * jnp.sum(v_last**2) + scene.field.potential(t, r_last[None])[0]
        eps, n_last = strain[last_row], tension[last_row]
        strain_term = law.elastic_energy(eps, EA) - n_last * (1.0 + eps)
        deployer_power = mass_rate * kinetic_potential + rate * strain_term
        dy = (dq, dp, jnp.stack([dissipation, deployer_power, *powers]) / self.energy_scale(scene))
        if not length_state.has_length_dynamics(scene):
            return dy
        reading = DeployerReading(t, eta + (n_active - 1) * self.segment_length, rate, r[0], v[0], accel[0], n_last,
                                  eps)
        return dy + length_state.derivative(rate, length_state.acceleration(reading, scene), length, time)

    def observe(self, t, y, args):
        scene, n_active = args
        segments = self._segments(t, y, n_active, scene)
        r, v, tension = segments[3], segments[4], segments[8]
        return Nodes(r, v, jnp.arange(self.capacity + 1) <= n_active, tension)

    def energy(self, t, y, args):
        scene, n_active = args
        eta, _, ell0, r, v, _, strain, _, _, seg_active, _ = self._segments(t, y, n_active, scene)
        masses, _ = self.masses(n_active, eta, scene)
        active = jnp.arange(self.capacity) < n_active
        node = masses * (0.5 * jnp.sum(v[:-1] ** 2, -1) + scene.field.potential(t, r[:-1]))
        strain_energy = ell0 * scene.tether.law.elastic_energy(strain, scene.tether.EA)
        return jnp.sum(jnp.where(active, node, 0.0)) + jnp.sum(jnp.where(seg_active, strain_energy, 0.0))

    def dissipated(self, t, y, args):
        return y[2][0] * self.energy_scale(args[0])

    def deployer_work(self, t, y, args):
        return y[2][1] * self.energy_scale(args[0])

    def force_work(self, t, y, args):
        return y[2][2] * self.energy_scale(args[0]) if has_external_work(args[0]) else jnp.asarray(0.0)

    def deployed_length(self, t, y, args):
        return self.length_rates(t, y, args[0])[0]

    def tether_mass(self, t, y, args):
        """Deployed tether mass [kg] as the nodes carry it, plus the half segment held at the deployer (ρL for
        the massless link, which carries none)."""
        scene, n_active = args
        eta, _ = self.eta(t, y, n_active, scene)
        if self.massless:
            return scene.tether.density * (eta + (n_active - 1) * self.segment_length)
        _, tether_mass = self.masses(n_active, eta, scene)
        active = jnp.arange(self.capacity) < n_active
        return jnp.sum(jnp.where(active, tether_mass, 0.0)) + 0.5 * scene.tether.density * eta

    def max_frequency(self, scene):
        # The shortest deployer segment, remove_below·ℓ, between beads of mass ~ρ·that length (the end body
        # for the massless link).
        shortest = self.remove_below * self.segment_length
        mass = float(scene.end_body.mass) if self.massless else float(scene.tether.density) * shortest
        return float(2.0 * math.sqrt(float(scene.tether.EA) / (mass * shortest)))

    # -- remeshing ------------------------------------------------------------------------------------------------

    def remesh_conditions(self, t, y, args):
        """(insert, remove, limit): floats that cross zero when a bead must be inserted or removed, and when a
        length-dynamics deployer reaches the end of its length range."""
        scene, n_active = args
        eta, _ = self.eta(t, y, n_active, scene)
        insert = eta - self.insert_above * self.segment_length
        remove = jnp.where(n_active >= 2, eta - self.remove_below * self.segment_length, 1.0)
        limit = jnp.asarray(1.0)
        if length_state.has_length_dynamics(scene):
            length = eta + (n_active - 1) * self.segment_length
            limit = length_state.limit_margin(length, self.length_limits(scene)) / self.segment_length
        return insert, remove, limit

    def insert(self, t, y, n_active, scene):
        """A new bead at natural distance ℓ from the last one along the deployer segment."""
        length, time = self.scales(scene)
        eta, rate = self.eta(t, y, n_active, scene)
        last = n_active - 1
        fraction = (eta - self.segment_length) / eta  # of the way from the exit to the last bead
        q_last, p_last = y[0][last], y[1][last]
        # Material velocity of a uniformly stretched straight segment paying out at L̇, at the new bead's place.
        p_new = fraction * p_last + rate * (time / length) * (self.segment_length / eta**2) * (q_last * length)
        q = y[0].at[n_active].set(fraction * q_last)
        p = y[1].at[n_active].set(p_new)
        return (q, p) + tuple(y[2:]), n_active + 1

    def remove(self, t, y, n_active, scene):
        """The last bead goes; its two segments merge into the deployer segment."""
        last = n_active - 1
        return (y[0].at[last].set(0.0), y[1].at[last].set(0.0)) + tuple(y[2:]), n_active - 1
