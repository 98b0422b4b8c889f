"""The hybrid Ritz + bead model of seed §2.3 (Eqs. 2.13–2.16, Fig. 2.7): a Ritz segment next to the deployer and
beads beyond the hybrid point, with beads cut from the Ritz segment as it grows and merged into it as it
shrinks."""

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from numpy.polynomial import legendre

from .._controllers import DeployerReading
from .._deployers import AbstractProfile
from .._forces import body_forces
from .._tether_loads import (has_external_work, has_tether_loads, points_per_segment, segment_loads,
                             tether_current)
from .._scene import Equilibrium, Scene
from .._validation import is_concrete
from . import _length_state as length_state
from ._base import AbstractTetherModel, Nodes, scales_at
from ._chain import direction, segment_state
from ._registry import register
from ._ritz import Ritz


def basis_at(order: int, sigma):
    """φ_i(σ) and φ_i'(σ) of the integrated Legendre basis (see `legendre_basis`) at traced points `sigma`, by
    the three-term recurrence; shapes (len(sigma), order)."""
    x = 2.0 * sigma - 1.0
    p = [jnp.ones_like(x), x]
    for k in range(1, order):
        p.append(((2 * k + 1) * x * p[k] - k * p[k - 1]) / (k + 1))
    phi = [0.5 * (x + 1.0)] + [math.sqrt(2 * i - 1) * (p[i] - p[i - 2]) / (2 * (2 * i - 1))
                               for i in range(2, order + 1)]
    dphi = [math.sqrt(2 * i - 1) * p[i - 1] for i in range(1, order + 1)]
    return jnp.stack(phi, -1), jnp.stack(dphi, -1)


class Hybrid(AbstractTetherModel):
    """Seed §2.3: a Ritz segment of natural length η from the deployer (σ = 0) to the hybrid point c (σ = 1), then
    beads of natural spacing ℓ: bead row n − 1 is joined to c by a massless elastic link of length ℓ (seed 2.15),
    rows n − 1 … 0 by links of length ℓ, row 0 is the end body. The deployed length is L(t) = η + nℓ, so η grows
    at L̇ (seed 2.13 is the Ritz model of docs/ritz.md on [ξ, ξ + η]).

    Masses: each link's ρℓ is split between its ends: the end body M + ρℓ/2, beads ρℓ, and c carries ρℓ/2 as a
    lumped mass at σ = 1 of the Ritz segment (its mass matrix gains (ρℓ/2)φ_i(1)φ_j(1)); the link tension acts
    on c as the end force F₀ of seed 2.12.

    When η > `insert_above`·ℓ (the seed's η_max) a bead is cut from the Ritz segment (Fig. 2.7): the hybrid point
    c becomes bead n (mass ρℓ: its half link plus half the cut piece), the new hybrid point is the material point at
    natural distance ℓ from c (σ* = (η − ℓ)/η), and the Ritz segment is re-expanded on [0, σ*]. A polynomial of
    degree m restricted to [0, σ*] is again one, so positions and material velocities are carried over exactly
    (collocation at m points); the cut piece's distributed mass becomes the lumped masses at its ends, which
    changes the energy by the remesh term the trajectory reports.

    When η < `remove_below`·ℓ (and a bead besides the end body is left) the reverse: bead n − 1 becomes the hybrid
    point and the Ritz segment grows to η + ℓ over the old segment and the link. Their union is not a polynomial,
    so the new curve and material velocity are its mass-weighted L² projection onto the Ritz space with the end
    held at the bead (docs/ritz.md §7); the energy it changes is again in the remesh term.

    Under a deployer with length dynamics (rate controller, reel) L and L̇ are states, and L̈ = α + βN(σ = 0)
    from the deployer reading the exit tension and the end body (row 0).

    Build it with `Hybrid.for_scene(scene, order, n_segments)`: ℓ = L_max/n_segments.

    State (scaled by L_max and the field's slow time T): `(q, p, rb, pb, w)`: the Ritz coefficients (order, 3), the
    bead rows (capacity_beads, 3), w = (dissipated, deployer work[, external forces' work]) in units of M(L_max/T)²; plus `(L, L̇T)/L_max`
    under length dynamics.

    `observe` rows: the n beads (end body first), then the Ritz curve sampled at σ = 1 − k/`n_samples`
    (k = 0..n_samples, c first, the platform last), then padding.
    """

    order: int = eqx.field(static=True)
    n_segments: int = eqx.field(static=True)
    capacity_beads: int = eqx.field(static=True)
    segment_length: float = eqx.field(static=True)
    initial_active: int = eqx.field(static=True)
    max_length: float = eqx.field(static=True)
    n_samples: int = eqx.field(static=True, default=8)
    # Not an integer: a profile that ends at L_max = n_segments·ℓ leaves η on a multiple of ℓ, and a threshold
    # there would make the event condition touch zero with L̇ = 0, where the event's Newton root find divides by 0.
    insert_above: float = eqx.field(static=True, default=1.75)
    remove_below: float = eqx.field(static=True, default=0.5)

    def __check_init__(self):
        if not isinstance(self.order, int) or self.order < 1:
            raise ValueError(f"hybrid model: order must be an integer ≥ 1; got {self.order!r}")
        if not 0.0 < self.remove_below < self.insert_above - 1.0:
            raise ValueError("hybrid model: the thresholds must satisfy 0 < remove_below < insert_above − 1 (so "
                             "that η lands inside the band after a cut, η − ℓ, and after a merge, η + ℓ); got "
                             f"remove_below = {self.remove_below}, insert_above = {self.insert_above}")

    @classmethod
    def for_scene(cls, scene: Scene, order: int, n_segments: int, **kwargs) -> "Hybrid":
        """ℓ = L_max/`n_segments`; the bead capacity is what L_max needs."""
        if not isinstance(order, int) or isinstance(order, bool) or order < 1:
            raise ValueError(f"hybrid model: order must be an integer ≥ 1; got {order!r}")
        if not isinstance(n_segments, int) or isinstance(n_segments, bool) or n_segments < 1:
            raise ValueError(f"hybrid model: n_segments must be an integer ≥ 1; got {n_segments!r}")
        initial = float(scene.tether.length)
        shortest = longest = initial
        if scene.variable_length:
            shortest, longest = scene.deployer.length_range(initial)
        ell = longest / n_segments
        insert_above = kwargs.get("insert_above", 1.75)
        remove_below = kwargs.get("remove_below", 0.5)
        if isinstance(scene.deployer, AbstractProfile) and shortest < (1.0 + remove_below) * ell:
            raise ValueError(
                f"the profile reaches {shortest:g} m, shorter than the hybrid model's shortest length (1 + "
                f"remove_below)·ℓ = {(1.0 + remove_below) * ell:g} m (the end body and a Ritz segment of "
                f"remove_below·ℓ): use n_segments ≥ {math.ceil((1.0 + remove_below) * longest / shortest)}")
        # The fewest beads that leave η0 strictly below insert_above·ℓ (no cut at t = 0).
        n0 = max(1, math.floor(initial / ell - insert_above + 1e-9) + 1)
        if initial - n0 * ell <= 0:
            raise ValueError(f"tether.length = {initial:g} m must exceed the bead spacing L_max/n_segments = "
                             f"{ell:g} m (the Ritz segment needs a positive length)")
        capacity = max(n0, math.ceil(longest / ell - insert_above - 1e-12)) + 1
        return cls(order, n_segments, capacity, ell, n0, longest, **kwargs)

    @property
    def ritz(self) -> Ritz:
        return Ritz(self.order, n_samples=self.n_samples)

    @property
    def spec(self):
        return f"hybrid:{self.order},{self.n_segments}"

    @property
    def capacity(self):
        return self.capacity_beads + self.n_samples

    @property
    def max_active(self) -> int:
        """The most beads the padded arrays hold (the remeshing solve's capacity check)."""
        return self.capacity_beads

    def remeshes(self, scene):
        return scene.variable_length

    def check_scene(self, scene):
        if not scene.platform.fixed:
            raise ValueError(f"model {self.spec} needs platform.kind = 'fixed' (its beads hang from a deployer at the "
                             "origin); for a free platform use 'bead:N' at fixed length, 'hermite:n' or 'ritz:m'")
        self.ritz.check_scene(scene)
        if float(scene.tether.density) <= 0:
            raise ValueError("tether.density must be > 0 for the hybrid model")
        if not isinstance(scene.initial, Equilibrium):
            raise ValueError("the hybrid model starts from initial.kind = 'equilibrium' only")

    def length_limits(self, scene):
        """(shortest, longest) deployed length [m] a run may reach: the deployer's range, and no shorter than the
        end body and a Ritz segment of remove_below·ℓ (below that no bead is left to merge)."""
        low, high = scene.deployer.length_limits(scene.tether.length)
        return jnp.maximum(low, (1.0 + self.remove_below) * self.segment_length), high

    def length_limit_reason(self, scene):
        low = float(self.length_limits(scene)[0])
        if low > scene.deployer.length_range(float(scene.tether.length))[0]:
            return (f"the deployed length fell to {low:g} m, the shortest {self.spec} represents: the end body and a "
                    "Ritz segment of remove_below·ℓ (use more segments, or ritz:m or bead:N)")
        return super().length_limit_reason(scene)

    # -- helpers -------------------------------------------------------------------------------------------------

    def scales(self, scene):
        """The longest deployed length L_max and its slow time."""
        return scales_at(scene, self.max_length)

    def _split(self, args):
        return args if isinstance(args, tuple) else (args, self.initial_active)

    def _lengths(self, t, y, n, scene):
        """(η, η̇, η̈) of the Ritz segment [m, m/s, m/s²]. Under length dynamics L and L̇ are states and η̈ is
        returned as 0: `vector_field` computes it from the deployer (only the transport acceleration reads it)."""
        total, rate, accel = length_state.kinematics(t, y, scene, *self.scales(scene))
        return total - n * self.segment_length, rate, accel

    def _unscale(self, y, scene):
        length, time = self.scales(scene)
        return y[0] * length, y[1] * (length / time), y[2] * length, y[3] * (length / time)

    def _bead_masses(self, n, scene):
        rows = jnp.arange(self.capacity_beads)
        link = scene.tether.density * self.segment_length
        mass = jnp.where(rows == 0, scene.end_body.mass + 0.5 * link, link)
        return jnp.where(rows < n, mass, 1.0)

    def _link_nodes(self, q, qd, rb, vb, n):
        """Positions and velocities of the chain's rows 0..capacity_beads, row n being the Ritz end c."""
        r = jnp.concatenate([rb, jnp.zeros((1, 3))]).at[n].set(q[0])
        v = jnp.concatenate([vb, jnp.zeros((1, 3))]).at[n].set(qd[0])
        return r, v

    def _external(self, t, q, qd, rb, vb, n, lengths, scene):
        """Loads from outside, (on the beads (capacity_beads, 3) [N], generalised on the Ritz segment (m, 3) [N],
        their power [W], the loads at the Ritz segment's quadrature points (weighted; None without loads along
        the tether)): the end body's force on row 0 and the loads along the links (each split between its rows;
        c's share is the Ritz segment's, φ_i(1) = δ_i1) and along the Ritz segment."""
        zero = jnp.zeros(3)
        end_force, _, power = body_forces(scene, t, rb[0], vb[0], zero, zero)
        on_beads, on_ritz, load_points = jnp.zeros_like(rb).at[0].set(end_force), jnp.zeros_like(q), None
        if has_tether_loads(scene):
            current = tether_current(scene, t, rb[0], vb[0], zero, zero)
            r, v = self._link_nodes(q, qd, rb, vb, n)
            rows = jnp.arange(self.capacity_beads)
            on_rows = segment_loads(scene, t, r, v, current, points_per_segment(self.capacity_beads), rows < n)
            along_beads = jnp.where((rows < n)[:, None], on_rows[:-1], 0.0)
            along_ritz, ritz_power, load_points = self.ritz.line_loads(t, q, qd, lengths, scene, current)
            along_ritz = along_ritz.at[0].add(on_rows[n])
            on_beads, on_ritz = on_beads + along_beads, on_ritz + along_ritz
            power = power + jnp.sum(along_beads * vb) + jnp.dot(on_rows[n], qd[0]) + ritz_power
        if scene.field.time_dependent:
            rows_active = jnp.arange(self.capacity_beads) < n
            beads = jnp.where(rows_active, self._bead_masses(n, scene) * scene.field.power(t, rb, vb), 0.0)
            half_link = 0.5 * scene.tether.density * self.segment_length
            power = power + jnp.sum(beads) + self.ritz.segment_field_power(t, q, qd, lengths, scene, half_link)
        return on_beads, on_ritz, power, load_points

    def _links(self, q, qd, rb, vb, n, scene):
        """The chain end body … bead n − 1, c: tangents (toward c), strains, strain rates and tensions of the
        capacity_beads links (link k joins row k to row k + 1, row n being c); inactive links carry nothing."""
        r, v = self._link_nodes(q, qd, rb, vb, n)
        ell0 = jnp.full(self.capacity_beads, self.segment_length)
        tangent, strain, strain_rate = segment_state(r, v, ell0)
        active = jnp.arange(self.capacity_beads) < n
        law, EA = scene.tether.law, scene.tether.EA
        tension = jnp.where(active, law.tension(strain, strain_rate, EA), 0.0)
        return tangent, strain, strain_rate, tension, active

    def _forces(self, t, q, qd, rb, vb, n, lengths, scene, static=False, external=None):
        """Ritz generalised force (m, 3) [N] and bead accelerations (capacity_beads, 3) [m/s²]; `external` (on the
        beads, on the Ritz segment) adds the loads from outside (`_external`)."""
        half_link = 0.5 * scene.tether.density * self.segment_length
        tangent, strain, _, tension, active = self._links(q, qd, rb, vb, n, scene)
        if static:
            tension = jnp.where(active, scene.tether.law.elastic_tension(strain, scene.tether.EA), 0.0)
        link_force = tension[:, None] * tangent  # on row k toward row k + 1; minus it on row k + 1
        on_beads = link_force - jnp.pad(link_force, ((1, 0), (0, 0)))[:-1]
        ritz_force = self.ritz.segment_force(t, q, qd, lengths, scene, half_link, static=static)
        ritz_force = ritz_force.at[0].add(-link_force[n - 1])
        if external is not None:
            on_beads, ritz_force = on_beads + external[0], ritz_force + external[1]
        masses = self._bead_masses(n, scene)
        velocity = jnp.zeros_like(vb) if static else vb
        accel = on_beads / masses[:, None] + scene.field.acceleration(t, rb, velocity)
        accel = jnp.where((jnp.arange(self.capacity_beads) < n)[:, None], accel, 0.0)
        return ritz_force, accel

    # -- the model interface --------------------------------------------------------------------------------------

    def vector_field(self, t, y, args):
        scene, n = self._split(args)
        length, time = self.scales(scene)
        q, qd, rb, vb = self._unscale(y, scene)
        lengths = self._lengths(t, y, n, scene)
        dynamic = length_state.has_length_dynamics(scene)
        external, powers, load_points = None, [], None
        if has_external_work(scene):  # the end body is bead row 0; the platform is fixed
            on_beads, on_ritz, force_power, load_points = self._external(t, q, qd, rb, vb, n, lengths, scene)
            external, powers = (on_beads, on_ritz), [force_power]
        if dynamic:
            # L̈ = α + βN(σ = 0); the deployer reads the end body (a bead: its acceleration does not involve L̈).
            exit = self.ritz.at(q, qd, lengths, scene, np.zeros(1))
            _, accel = self._forces(t, q, qd, rb, vb, n, lengths, scene, external=external)
            reading = DeployerReading(t, lengths[0] + n * self.segment_length, lengths[1], rb[0], vb[0], accel[0],
                                      exit["tension"][0], exit["strain"][0])
            lengths = (lengths[0], lengths[1], length_state.acceleration(reading, scene))
        ritz_force, accel = self._forces(t, q, qd, rb, vb, n, lengths, scene, external=external)
        half_link = 0.5 * scene.tether.density * self.segment_length
        qdd = jnp.linalg.solve(self.ritz.mass_matrix(lengths[0], scene).at[0, 0].add(half_link
                                                                                    - scene.end_body.mass),
                               ritz_force)
        active = (jnp.arange(self.capacity_beads) < n)[:, None]
        _, strain, strain_rate, tension, link_active = self._links(q, qd, rb, vb, n, scene)
        law, EA = scene.tether.law, scene.tether.EA
        damping = tension - jnp.where(link_active, law.elastic_tension(strain, EA), 0.0)
        dissipation = (jnp.sum(damping * self.segment_length * strain_rate)
                       + self.ritz.segment_dissipation(q, qd, lengths, scene))
        deployer = (self.ritz.exit_power(t, q, qd, qdd, lengths, scene, load_points) if scene.variable_length
                    else jnp.asarray(0.0))
        dy = (y[1] / time, qdd * (time / length), jnp.where(active, y[3] / time, 0.0), accel * (time / length),
              jnp.stack([dissipation, deployer, *powers]) / self.energy_scale(scene))
        if dynamic:
            dy = dy + length_state.derivative(lengths[1], lengths[2], length, time)
        return dy

    def observe(self, t, y, args):
        scene, n = self._split(args)
        q, qd, rb, vb = self._unscale(y, scene)
        lengths = self._lengths(t, y, n, scene)
        k = self.n_samples
        samples = self.ritz.at(q, qd, lengths, scene, 1.0 - np.arange(k + 1) / k)
        mids = self.ritz.at(q, qd, lengths, scene, 1.0 - (np.arange(k) + 0.5) / k)
        rows = jnp.arange(self.capacity + 1)
        in_ritz = (rows >= n) & (rows <= n + k)
        idx = jnp.clip(rows - n, 0, k)
        bead_idx = jnp.clip(rows, 0, self.capacity_beads - 1)
        r = jnp.where(in_ritz[:, None], samples["r"][idx], jnp.where((rows < n)[:, None], rb[bead_idx], 0.0))
        r = jnp.where((rows == n + k)[:, None], 0.0, r)
        v = jnp.where(in_ritz[:, None], samples["v"][idx], jnp.where((rows < n)[:, None], vb[bead_idx], 0.0))
        *_, link_tension, _ = self._links(q, qd, rb, vb, n, scene)
        seg = jnp.arange(self.capacity)
        link_idx = jnp.clip(seg, 0, self.capacity_beads - 1)
        ritz_idx = jnp.clip(seg - n, 0, k - 1)
        tension = jnp.where(seg < n, link_tension[link_idx],
                            jnp.where(seg < n + k, mids["tension"][ritz_idx], 0.0))
        return Nodes(r, v, rows <= n + k, tension)

    def energy(self, t, y, args):
        scene, n = self._split(args)
        q, qd, rb, vb = self._unscale(y, scene)
        lengths = self._lengths(t, y, n, scene)
        half_link = 0.5 * scene.tether.density * self.segment_length
        masses = self._bead_masses(n, scene)
        active = jnp.arange(self.capacity_beads) < n
        beads = jnp.sum(jnp.where(active, masses * (0.5 * jnp.sum(vb**2, -1) + scene.field.potential(t, rb)), 0.0))
        _, strain, _, _, link_active = self._links(q, qd, rb, vb, n, scene)
        links = jnp.sum(jnp.where(link_active, self.segment_length
                                  * scene.tether.law.elastic_energy(strain, scene.tether.EA), 0.0))
        return beads + links + self.ritz.segment_energy(t, q, qd, lengths, scene, half_link)

    def end_tensions(self, t, y, args):
        """N(σ = 0) of the Ritz segment at the deployer, and the tension of the end body's link."""
        scene, n = self._split(args)
        q, qd, rb, vb = self._unscale(y, scene)
        exit = self.ritz.at(q, qd, self._lengths(t, y, n, scene), scene, np.zeros(1))
        *_, link_tension, _ = self._links(q, qd, rb, vb, n, scene)
        return exit["tension"][0], link_tension[0]

    def dissipated(self, t, y, args):
        return y[4][0] * self.energy_scale(self._split(args)[0])

    def deployer_work(self, t, y, args):
        return y[4][1] * self.energy_scale(self._split(args)[0])

    def force_work(self, t, y, args):
        scene = self._split(args)[0]
        return y[4][2] * self.energy_scale(scene) if has_external_work(scene) else jnp.asarray(0.0)

    def deployed_length(self, t, y, args):
        scene, n = self._split(args)
        return self._lengths(t, y, n, scene)[0] + n * self.segment_length

    def tether_mass(self, t, y, args):
        """ρL [kg]: the Ritz segment ρη, the hybrid point ρℓ/2 and the beads' shares ρ(n − ½)ℓ."""
        return self._split(args)[0].tether.density * self.deployed_length(t, y, args)

    def _shortest_segment(self, scene) -> float:
        """The shortest natural length [m] the Ritz segment takes in the run."""
        ell = self.segment_length
        initial = float(scene.tether.length) - self.initial_active * ell
        if not scene.variable_length:
            return initial
        low, _ = scene.deployer.length_range(float(scene.tether.length))
        if low < float(scene.tether.length):
            return self.remove_below * ell
        return min(initial, (self.insert_above - 1.0) * ell)

    def max_frequency(self, scene):
        # The stiffer of the bead links (2√(EA/(ℓ·ρℓ))) and the Ritz segment at its shortest.
        EA, rho, ell = float(scene.tether.EA), float(scene.tether.density), self.segment_length
        beads = 2.0 * math.sqrt(EA / (rho * ell**2))
        shortest = self._shortest_segment(scene)
        mass = np.array(self.ritz.mass_matrix(jnp.asarray(shortest), scene))
        mass[0, 0] += 0.5 * rho * ell - float(scene.end_body.mass)
        return float(max(beads, math.sqrt(EA / shortest / np.linalg.eigvalsh(mass).min())))

    # -- the initial state ----------------------------------------------------------------------------------------

    def _vertical_equilibrium(self, scene):
        """Ritz ζ (m,) and bead heights (n0,) [m] of the static equilibrium along the local vertical."""
        n0, m, ell = self.initial_active, self.order, self.segment_length
        length, _ = self.scales(scene)
        eta0 = scene.tether.length - n0 * ell
        lengths = (eta0, jnp.asarray(0.0), jnp.asarray(0.0))
        zero_r, zero_b = jnp.zeros((m, 3)), jnp.zeros((self.capacity_beads, 3))
        masses = self._bead_masses(n0, scene)

        def residual(x, _):
            q = zero_r.at[:, 2].set(x[:m] * length)
            rb = zero_b.at[:n0, 2].set(x[m:] * length)
            ritz_force, accel = self._forces(0.0, q, zero_r, rb, zero_b, n0, lengths, scene, static=True)
            # Forces over EA in every row (the end body's row too), so the Jacobian is ~ℓ/L_max throughout.
            bead_force = accel[:n0, 2] * masses[:n0]
            return jnp.concatenate([ritz_force[:, 2], bead_force]) / scene.tether.EA

        # Start slightly stretched: at exactly zero strain round-off leaves some links slack (tension-only laws), their
        # stiffness drops out of the Jacobian, and Newton's first step folds the chain.
        stretch = 1.0 + 1e-6
        start = stretch * jnp.concatenate([jnp.zeros(m).at[0].set(eta0), eta0 + (n0 - jnp.arange(n0)) * ell]) / length
        sol = optx.root_find(residual, optx.Newton(rtol=1e-13, atol=1e-13), start, max_steps=64, throw=True)
        return sol.value[:m] * length, sol.value[m:] * length

    def initial_state(self, scene):
        ic = scene.initial
        n0, ell = self.initial_active, self.segment_length
        length, time = self.scales(scene)
        zeta, heights = self._vertical_equilibrium(scene)
        e, de_dtheta, de_dphi = direction(ic.theta, ic.phi)
        spin = ic.theta_rate * de_dtheta + ic.phi_rate * de_dphi
        q, qd = zeta[:, None] * e, zeta[:, None] * spin
        rb = jnp.zeros((self.capacity_beads, 3)).at[:n0].set(heights[:, None] * e)
        vb = jnp.zeros((self.capacity_beads, 3)).at[:n0].set(heights[:, None] * spin)
        # Tether paying out at L̇(0) slides out along the line: v = L̇ r/(natural distance from the exit).
        eta0 = scene.tether.length - n0 * ell
        _, rate = length_state.initial_rates(scene)
        qd = qd + (rate / eta0) * q
        distance = eta0 + (n0 - jnp.arange(self.capacity_beads)) * ell
        vb = vb + jnp.where((jnp.arange(self.capacity_beads) < n0)[:, None], rate * rb / distance[:, None], 0.0)
        y0 = (q / length, qd * (time / length), rb / length, vb * (time / length),
              jnp.zeros(3 if has_external_work(scene) else 2))  # dissipated, deployer and force work
        y0 = y0 + length_state.initial_entry(scene, length, time)
        return (y0, n0) if scene.variable_length else y0

    # -- remeshing ------------------------------------------------------------------------------------------------

    def remesh_conditions(self, t, y, args):
        """(insert, remove, limit): floats that cross zero when η reaches insert_above·ℓ, when η falls to
        remove_below·ℓ with a bead left to merge, and when a length-dynamics deployer reaches `length_limits`."""
        scene, n = args
        eta, _, _ = self._lengths(t, y, n, scene)
        insert = eta - self.insert_above * self.segment_length
        remove = jnp.where(n >= 2, eta - self.remove_below * self.segment_length, 1.0)
        limit = jnp.asarray(1.0)
        if length_state.has_length_dynamics(scene):
            total = eta + n * self.segment_length
            limit = length_state.limit_margin(total, self.length_limits(scene)) / self.segment_length
        return insert, remove, limit

    def insert(self, t, y, n, scene):
        """Cut a bead from the Ritz segment (see the class docstring)."""
        length, time = self.scales(scene)
        q, qd, rb, vb = self._unscale(y, scene)
        eta, rate, _ = self._lengths(t, y, n, scene)
        ell = self.segment_length
        cut = (eta - ell) / eta
        nodes = jnp.asarray(0.5 * (legendre.leggauss(self.order)[0] + 1.0))
        phi_new, _ = basis_at(self.order, nodes)
        phi_old, dphi_old = basis_at(self.order, cut * nodes)
        r_s = dphi_old @ q
        v_old = phi_old @ qd + (rate * (1.0 - cut * nodes) / eta)[:, None] * r_s
        r_t_new = v_old - (rate * (1.0 - nodes) / (eta - ell))[:, None] * cut * r_s
        q_new = jnp.linalg.solve(phi_new, phi_old @ q)
        qd_new = jnp.linalg.solve(phi_new, r_t_new)
        rb = rb.at[n].set(q[0])
        vb = vb.at[n].set(qd[0])
        return (q_new / length, qd_new * (time / length), rb / length, vb * (time / length)) + tuple(y[4:]), n + 1

    def remove(self, t, y, n, scene):
        """Merge bead n − 1 into the Ritz segment (see the class docstring and docs/ritz.md §7): on the merged
        segment of natural length η' = η + ℓ the old segment covers σ' ∈ [0, s], s = η/η', and the link (a
        uniformly stretched straight line, material velocity linear along it) covers [s, 1]. The new r' and r'_t
        are the L² projections of that curve and of v − c'r'_σ onto the Ritz space, with r'(1) and r'_t(1) held at
        the bead's position and velocity (φ_1(1) = 1 and φ_i(1) = 0 for i ≥ 2, so only q'_2..q'_m are fitted,
        against the exact Gram matrix)."""
        length, time = self.scales(scene)
        q, qd, rb, vb = self._unscale(y, scene)
        eta, rate, _ = self._lengths(t, y, n, scene)
        merged = eta + self.segment_length
        split = eta / merged
        bead_r, bead_v = rb[n - 1], vb[n - 1]
        # Gauss points on each piece: every integrand is a polynomial of degree ≤ 2m there.
        x, w = legendre.leggauss(self.order + 1)
        nodes, weights = jnp.asarray(0.5 * (x + 1.0)), jnp.asarray(0.5 * w)
        phi_old, dphi_old = basis_at(self.order, nodes)
        old_r = phi_old @ q
        old_v = phi_old @ qd + (rate * (1.0 - nodes) / eta)[:, None] * (dphi_old @ q)
        link_r = q[0] + nodes[:, None] * (bead_r - q[0])
        link_v = qd[0] + nodes[:, None] * (bead_v - qd[0])
        sigma = jnp.concatenate([split * nodes, split + (1.0 - split) * nodes])
        weight = jnp.concatenate([split * weights, (1.0 - split) * weights])
        phi, dphi = basis_at(self.order, sigma)
        interior_gram = self.ritz.gram()[1:, 1:]

        def project(target, end):
            if self.order == 1:
                return end[None]
            rest = target - phi[:, :1] * end[None]
            return jnp.concatenate([end[None], jnp.linalg.solve(interior_gram, phi[:, 1:].T @ (weight[:, None]
                                                                                               * rest))])

        q_new = project(jnp.concatenate([old_r, link_r]), bead_r)
        transport = (rate * (1.0 - sigma) / merged)[:, None] * (dphi @ q_new)
        qd_new = project(jnp.concatenate([old_v, link_v]) - transport, bead_v)
        rb, vb = rb.at[n - 1].set(0.0), vb.at[n - 1].set(0.0)
        return (q_new / length, qd_new * (time / length), rb / length, vb * (time / length)) + tuple(y[4:]), n - 1


def _hybrid(argument, scene):
    try:
        order, n_segments = (int(x) for x in argument.split(","))
    except ValueError:
        raise ValueError(f"model 'hybrid:m,N' needs integers m ≥ 1 (Ritz order) and N ≥ 1 (segments); got "
                         f"'hybrid:{argument}'") from None
    if scene is None or not is_concrete(scene):
        raise ValueError("model 'hybrid:m,N' is sized from the scene's values: pass a concrete scene (under jax "
                         "transformations build jt.Hybrid.for_scene(scene, m, N) outside)")
    return Hybrid.for_scene(scene, order, n_segments)


register("hybrid", "hybrid:m,N", "a Ritz segment of order m at the deployer and beads of L_max/N beyond it",
         _hybrid)
