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

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._forces import body_forces
from .._scene import ExplicitNodes, Scene
from .._tether_loads import (has_external_work, has_tether_loads, points_per_segment, segment_loads,
                             tether_current)
from ._base import AbstractTetherModel, Nodes
from ._chain import initial_nodes
from ._registry import integer_argument, register


def _norm(x):
    return jnp.sqrt(jnp.sum(x**2, axis=-1))


def _dot(a, b):
    return jnp.sum(a * b, axis=-1)


class Strain(AbstractTetherModel):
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
    def spec(self):
        return f"strain:{self.n_segments}"

    @property
    def capacity(self):
        return self.n_segments + 1

    @property
    def has_drift(self):
        return True

    def drift(self, rest, scene):
        _, time = self.scales(scene)
        return rest[0] / time

    def check_scene(self, scene):
        if scene.variable_length:
            raise ValueError(f"model {self.spec} runs at fixed length (deployment and retrieval with node insertion "
                             "are not built yet); for a deployment scene use 'bead:N', 'hermite:n' or 'ritz:m'")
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

    def _physical(self, y, scene):
        """(ε, ε̇, τ̂, τ̂̇) in physical units from the scaled state."""
        _, time = self.scales(scene)
        x, xd = y[0], y[1] / time
        tangent, strain, tangent_rate, strain_rate = x[:, :3], x[:, 3], xd[:, :3], xd[:, 3]
        size = _norm(tangent)
        unit = tangent / size[:, None]
        normal_rate = (tangent_rate - _dot(unit, tangent_rate)[:, None] * unit) / size[:, None]
        return strain, strain_rate, unit, normal_rate

    def _points(self, strain, strain_rate, unit, normal_rate, scene):
        """Positions and velocities [m, m/s] of the N + 2 points (platform last): the sums of the links' vectors
        (1 + ε)τ times their natural lengths, from the exit."""
        ell0 = self.link_lengths(scene)
        link = ell0[:, None] * (1.0 + strain)[:, None] * unit
        link_rate = ell0[:, None] * (strain_rate[:, None] * unit + (1.0 + strain)[:, None] * normal_rate)
        zero = jnp.zeros((1, 3))
        r = jnp.concatenate([jnp.cumsum(link[::-1], axis=0)[::-1], zero])
        v = jnp.concatenate([jnp.cumsum(link_rate[::-1], axis=0)[::-1], zero])
        return r, v

    def _state(self, t, y, scene):
        strain, strain_rate, unit, normal_rate = self._physical(y, scene)
        r, v = self._points(strain, strain_rate, unit, normal_rate, scene)
        tension = scene.tether.law.tension(strain, strain_rate, scene.tether.EA)
        return strain, strain_rate, unit, normal_rate, r, v, tension

    # -- the model interface --------------------------------------------------------------------------------------

    def initial_state(self, scene):
        _, time = self.scales(scene)
        ell0 = self.link_lengths(scene)
        masses = jnp.concatenate([self.point_masses(scene), jnp.full(1, jnp.inf)])
        r, v = initial_nodes(scene, masses, ell0)
        link, link_rate = (r[:-1] - r[1:]) / ell0[:, None], (v[:-1] - v[1:]) / ell0[:, None]
        stretch = _norm(link)
        unit = link / stretch[:, None]
        strain_rate = _dot(unit, link_rate)
        tangent_rate = (link_rate - strain_rate[:, None] * unit) / stretch[:, None]
        x = jnp.concatenate([unit, (stretch - 1.0)[:, None]], axis=1)
        xd = jnp.concatenate([tangent_rate, strain_rate[:, None]], axis=1) * time
        state = (x, xd)
        if scene.tether.law.damped:
            state = state + (jnp.asarray(0.0),)
        if has_external_work(scene):
            state = state + (jnp.asarray(0.0),)
        return state

    def vector_field(self, t, y, scene):
        _, time = self.scales(scene)
        strain, strain_rate, unit, normal_rate, r, v, tension = self._state(t, y, scene)
        masses = self.point_masses(scene)
        # Link j pulls the point at its end-body side toward the exit and the other point toward the end body.
        pull = tension[:, None] * unit
        force = -pull + jnp.pad(pull[:-1], ((1, 0), (0, 0)))
        free_r, free_v = r[:-1], v[:-1]
        accel = force / masses[:, None] + scene.field.acceleration(t, free_r, free_v)
        forced = has_external_work(scene)
        if forced:
            zero = jnp.zeros(3)
            on_end, _, force_power = body_forces(scene, t, r[0], v[0], zero, zero)
            loads = jnp.zeros_like(free_r).at[0].add(on_end)
            if has_tether_loads(scene):
                current = tether_current(scene, t, r[0], v[0], zero, zero)
                along = segment_loads(scene, t, r, v, current, points_per_segment(self.n_segments + 1))[:-1]
                loads = loads + along
                force_power = force_power + jnp.sum(along * free_v)
            if scene.field.time_dependent:
                force_power = force_power + jnp.sum(masses * scene.field.power(t, free_r, free_v))
            accel = accel + loads / masses[:, None]
        # w_j = [(1 + ε_j)τ_j]¨: the link's vector accelerates as its two points do (the exit is fixed).
        ell0 = self.link_lengths(scene)
        link_accel = (accel - jnp.pad(accel[1:], ((0, 1), (0, 0)))) / ell0[:, None]
        # Eq. 2.43 with |τ| = 1, τ·τ̇ = 0: the part of w along τ drives ε, the normal part τ.
        stretch = 1.0 + strain
        spin = _dot(normal_rate, normal_rate)
        strain_accel = _dot(unit, link_accel) + stretch * spin
        x, xd = y[0], y[1] / time
        tangent, tangent_rate = x[:, :3], xd[:, :3]
        drive = link_accel - 2.0 * strain_rate[:, None] * normal_rate
        drive = drive - _dot(unit, drive)[:, None] * unit
        # The radial term keeps τ·τ̇ and |τ|² first integrals of the state itself.
        tangent_accel = drive / stretch[:, None] - (_dot(tangent_rate, tangent_rate)
                                                     / _dot(tangent, tangent))[:, None] * tangent
        xdd = jnp.concatenate([tangent_accel, strain_accel[:, None]], axis=1)
        derivative = (y[1] / time, xdd * time)
        if scene.tether.law.damped:
            damping = tension - scene.tether.law.elastic_tension(strain, scene.tether.EA)
            derivative = derivative + (jnp.sum(damping * ell0 * strain_rate) / self.energy_scale(scene),)
        if forced:
            derivative = derivative + (force_power / self.energy_scale(scene),)
        return derivative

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


register("strain", "strain:N", "N segments in strain and unit-tangent variables (seed §2.4, fixed length)",
         lambda argument, scene: Strain(integer_argument("strain:N", argument, "N")))
