"""Shared physics of lumped-mass chains (the bead model and the elastic dumbbell): point masses joined by
massless elastic links, in the scene's field (seed §2.1, Eqs. 2.2–2.4)."""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._block_solve import BlockLayout
from .._forces import body_forces, has_body_forces
from .._tether_loads import (has_external_work, has_tether_loads, points_per_segment, segment_loads,
                             tether_current)
from .._scene import Equilibrium, ExplicitNodes, Scene, StraightLine
from ._base import AbstractTetherModel, Nodes


def _safe_norm(d):
    # The double-where trick keeps gradients finite when two nodes coincide.
    sq = jnp.sum(d**2, axis=-1)
    nonzero = sq > 0
    return jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, sq, 1.0)), 0.0)


def segment_state(r, v, ell0):
    """Unit tangents (toward the platform), strains and strain rates of every segment of a node chain."""
    d = r[1:] - r[:-1]
    length = _safe_norm(d)
    tangent = d / jnp.where(length > 0, length, 1.0)[:, None]
    strain = length / ell0 - 1.0
    strain_rate = jnp.sum(tangent * (v[1:] - v[:-1]), axis=-1) / ell0
    return tangent, strain, strain_rate


def direction(theta, phi):
    """Unit vector at in-plane angle θ (from nadir toward +x) and out-of-plane angle φ (toward +y), and its
    derivatives ∂/∂θ and ∂/∂φ."""
    e = jnp.stack([jnp.cos(phi) * jnp.sin(theta), jnp.sin(phi), jnp.cos(phi) * jnp.cos(theta)])
    de_dtheta = jnp.stack([jnp.cos(phi) * jnp.cos(theta), 0.0 * theta, -jnp.cos(phi) * jnp.sin(theta)])
    de_dphi = jnp.stack([-jnp.sin(phi) * jnp.sin(theta), jnp.cos(phi), -jnp.sin(phi) * jnp.cos(theta)])
    return e, de_dtheta, de_dphi


class AbstractChain(AbstractTetherModel):
    """A chain of point masses, node 0 the end body, the last node the platform.

    State (scaled): `(q, p, w, f)` with q = r/L and p = v·T/L the free nodes' positions and velocities, w the
    dissipated energy (present only for damped laws) and f the external forces' work (present only with body forces
    or tether loads),
    both in units of the end body's m(L/T)².
    """

    n_segments: eqx.AbstractVar[int]

    @abc.abstractmethod
    def node_masses(self, scene: Scene) -> jax.Array:
        """Masses [kg] of all n_segments + 1 nodes; the platform's entry is unused when the platform is fixed."""

    @property
    def capacity(self):
        return self.n_segments

    @property
    def has_drift(self):
        return True

    def jacobian_layout(self, scene):
        """Node rows of q and p; the end body and a free platform join the border where a force on one reads
        the other, or a tether current reads both (every segment's load then depends on them)."""
        return BlockLayout((0, 1), end_rows(scene, self._n_free(scene)))

    def segment_lengths(self, scene: Scene) -> jax.Array:
        return jnp.full(self.n_segments, scene.tether.length / self.n_segments)

    def check_scene(self, scene):
        if scene.variable_length:
            raise ValueError(f"model {self.spec} is for fixed length; for a deployment scene use 'bead:N' or "
                             "'dumbbell'")
        ic = scene.initial
        if isinstance(ic, ExplicitNodes):
            rows = ic.positions.shape[0]
            if rows != self.n_segments + 1:
                raise ValueError(
                    f"initial.positions has {rows} rows but model {self.spec} has {self.n_segments + 1} nodes "
                    f"(end body, beads, platform)"
                )
            if scene.platform.fixed and (np.any(np.asarray(ic.positions[-1]) != 0)
                                         or np.any(np.asarray(ic.velocities[-1]) != 0)):
                raise ValueError("the platform is fixed at the origin: the last row of initial.positions and "
                                 "initial.velocities must be zero")

    def _n_free(self, scene):
        return self.n_segments if scene.platform.fixed else self.n_segments + 1

    def _full_nodes(self, r, v, scene):
        if scene.platform.fixed:
            zero = jnp.zeros((1, 3))
            return jnp.concatenate([r, zero]), jnp.concatenate([v, zero])
        return r, v

    def _unscale(self, y, scene):
        length, time = self.scales(scene)
        q, p = y[0], y[1]
        return self._full_nodes(q * length, p * (length / time), scene)

    def _tensions(self, r, v, scene):
        tether = scene.tether
        tangent, strain, strain_rate = segment_state(r, v, self.segment_lengths(scene))
        return tangent, strain, strain_rate, tether.law.tension(strain, strain_rate, tether.EA)

    def vector_field(self, t, y, scene):
        length, time = self.scales(scene)
        r, v = self._unscale(y, scene)
        tangent, strain, strain_rate, tension = self._tensions(r, v, scene)
        link_force = tension[:, None] * tangent  # on the node nearer the end body; minus it on the other
        force = jnp.pad(link_force, ((0, 1), (0, 0))) - jnp.pad(link_force, ((1, 0), (0, 0)))
        n_free = self._n_free(scene)
        masses = self.node_masses(scene)[:n_free]
        accel = force[:n_free] / masses[:, None] + scene.field.acceleration(t, r[:n_free], v[:n_free])
        forced = has_external_work(scene)
        if forced:
            on_end, on_platform, force_power = body_forces(scene, t, r[0], v[0], r[-1], v[-1])
            loads = jnp.zeros_like(r).at[0].add(on_end).at[-1].add(on_platform)
            if has_tether_loads(scene):
                current = tether_current(scene, t, r[0], v[0], r[-1], v[-1])
                along = segment_loads(scene, t, r, v, current, points_per_segment(self.n_segments))
                loads = loads + along
                force_power = force_power + jnp.sum(along[:n_free] * v[:n_free])
            if scene.field.time_dependent:
                force_power = force_power + jnp.sum(masses * scene.field.power(t, r[:n_free], v[:n_free]))
            accel = accel + loads[:n_free] / masses[:, None]
        derivative = (y[1] / time, accel * (time / length))
        if scene.tether.law.damped:
            law = scene.tether.law
            ell0 = self.segment_lengths(scene)
            damping = tension - law.elastic_tension(strain, scene.tether.EA)
            derivative = derivative + (jnp.sum(damping * ell0 * strain_rate) / self.energy_scale(scene),)
        if forced:
            derivative = derivative + (force_power / self.energy_scale(scene),)
        return derivative

    def drift(self, rest, scene):
        """dq/dt from the rest of the state `rest = (p, [w], [f])`: the hook of `SubsteppedLeapfrog` (the first
        output of `vector_field`, which depends on p alone and linearly)."""
        _, time = self.scales(scene)
        return rest[0] / time

    def observe(self, t, y, scene):
        r, v = self._unscale(y, scene)
        *_, tension = self._tensions(r, v, scene)
        return Nodes(r, v, jnp.ones(self.n_segments + 1, bool), tension)

    def energy(self, t, y, scene):
        r, v = self._unscale(y, scene)
        n_free = self._n_free(scene)
        masses = self.node_masses(scene)[:n_free]
        kinetic = 0.5 * jnp.sum(masses * jnp.sum(v[:n_free] ** 2, axis=-1))
        potential = jnp.sum(masses * scene.field.potential(t, r[:n_free]))
        _, strain, _ = segment_state(r, v, self.segment_lengths(scene))
        strain_energy = jnp.sum(self.segment_lengths(scene) * scene.tether.law.elastic_energy(strain, scene.tether.EA))
        return kinetic + potential + strain_energy

    def dissipated(self, t, y, scene):
        if not scene.tether.law.damped:
            return jnp.asarray(0.0)
        return y[2] * self.energy_scale(scene)

    def force_work(self, t, y, scene):
        return y[-1] * self.energy_scale(scene) if has_external_work(scene) else jnp.asarray(0.0)

    def max_frequency(self, scene):
        masses = np.asarray(self.node_masses(scene))[: self._n_free(scene)]
        ell0 = float(scene.tether.length) / self.n_segments
        return float(2.0 * np.sqrt(float(scene.tether.EA) / (ell0 * masses.min())))

    def vertical_equilibrium(self, scene: Scene) -> jax.Array:
        """Heights z [m] of all nodes in static equilibrium along the local vertical (see
        `vertical_equilibrium`)."""
        return vertical_equilibrium(scene, self.node_masses(scene), self.segment_lengths(scene))

    def initial_state(self, scene):
        length, time = self.scales(scene)
        r, v = initial_nodes(scene, self.node_masses(scene), self.segment_lengths(scene))
        n_free = self._n_free(scene)
        state = (r[:n_free] / length, v[:n_free] * (time / length))
        if scene.tether.law.damped:
            state = state + (jnp.asarray(0.0),)
        if has_external_work(scene):
            state = state + (jnp.asarray(0.0),)
        return state


def end_rows(scene: Scene, n_free: int) -> tuple[int, ...]:
    """The rows (end body first, a free platform last of `n_free`) whose state reaches beyond their neighbours:
    every segment's electrodynamic load reads the current, which may read both ends; a free platform's body
    force may read the end body and the end body's the platform."""
    free_platform = not scene.platform.fixed
    if scene.tether.current is not None:
        return (0, n_free - 1) if free_platform else (0,)
    if free_platform and has_body_forces(scene):
        return (0, n_free - 1)
    return ()


def vertical_equilibrium(scene: Scene, masses: jax.Array, ell0: jax.Array) -> jax.Array:
    """Heights z [m] of the nodes of a chain (node masses `masses`, natural segment lengths `ell0`, row 0 the end
    body, the last row the platform) in static equilibrium along the local vertical, for this discretisation:
    segment k carries the field force on nodes 0..k, T_k = Σ_{i≤k} m_i a_z(z_i), and is stretched to
    ℓ0(1 + ε(T_k)). A field that changes in time is taken at t = 0. A fixed platform sits at z = 0; a free one (Hill frame) puts the centre of mass there.
    Solved by Newton's method (differentiable through the implicit function theorem)."""
    length = scene.tether.length
    tether, field = scene.tether, scene.field
    n_seg = ell0.shape[0]
    fixed = scene.platform.fixed

    def field_z(z):
        r = jnp.zeros((z.shape[0], 3)).at[:, 2].set(z)
        return field.acceleration(0.0, r, jnp.zeros_like(r))[:, 2]

    def residual(zeta, _):
        z = zeta * length
        supported = jnp.cumsum(masses[:n_seg] * field_z(z[:n_seg]))
        strain = tether.law.static_strain(supported, tether.EA)
        links = (z[:-1] - z[1:] - ell0 * (1.0 + strain)) / length
        if fixed:
            closure = z[-1] / length
        else:
            closure = jnp.sum(masses * field_z(z)) / (jnp.sum(masses) * field_z(jnp.ones(1) * length)[0])
        return jnp.concatenate([links, closure[None]])

    natural = jnp.concatenate([jnp.cumsum(ell0[::-1])[::-1], jnp.zeros(1)]) / length
    if not fixed:
        natural = natural - jnp.sum(masses * natural) / jnp.sum(masses)
    solver = optx.Newton(rtol=1e-13, atol=1e-13)
    sol = optx.root_find(residual, solver, natural, max_steps=64, throw=True)
    return sol.value * length


def initial_nodes(scene: Scene, masses: jax.Array, ell0: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Positions [m] and velocities [m/s] of all nodes of a chain (platform last) from the scene's initial
    condition."""
    ic = scene.initial
    n_nodes = ell0.shape[0] + 1
    if isinstance(ic, Equilibrium):
        z = vertical_equilibrium(scene, masses, ell0)
        e, de_dtheta, de_dphi = direction(ic.theta, ic.phi)
        r = z[:, None] * e
        v = z[:, None] * (ic.theta_rate * de_dtheta + ic.phi_rate * de_dphi)
    elif isinstance(ic, StraightLine):
        s = jnp.concatenate([jnp.cumsum(ell0[::-1])[::-1], jnp.zeros(1)])
        r = (s * (1.0 + ic.strain))[:, None] * ic.direction
        v = jnp.broadcast_to(ic.velocity, (n_nodes, 3))
        if scene.platform.fixed:
            v = v.at[-1].set(0.0)
    else:
        r, v = ic.positions, ic.velocities
    return r, v
