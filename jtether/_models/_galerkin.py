"""A continuum tether on the moving natural domain σ ∈ [0, 1] of its deployed length, discretised by Galerkin's
method in a basis with φ_i(0) = 0 (the deployer holds the line at the origin) and φ_i(1) = δ_i1 (the first
coefficient is the end body): seed §2.2 (Eqs. 2.5–2.12, global shape functions, `Ritz`) and §2.5 (Eqs. 2.79–2.97,
Hermite-cubic finite elements, `Hermite`) are this one weak form in two bases (docs/ritz.md, docs/hermite.md).

σ = 0 at the deployer, σ = 1 at the end body, σ = natural distance from the deployer / deployed length ℓ(t); the
curve is r(σ, t) = Σ_i φ_i(σ) q_i(t), and a concrete model gives the basis, a quadrature rule on [0, 1], the
coefficients of the straight line r = σ and the exit's test function (for the exit force as the weak form's
reaction, which closes the energy budget while the length changes).
"""

import abc

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._custom_types import Array, Float, Scalar
from .._controllers import AbstractLengthDynamics, DeployerReading
from .._deployers import AbstractProfile
from .._forces import body_forces
from .._tether_loads import has_external_work, has_tether_loads, line_load, tether_current
from .._scene import Equilibrium, ExplicitNodes, Scene
from . import _length_state as length_state
from ._base import AbstractTetherModel, Nodes, scales_at
from ._chain import _safe_norm, direction


class AbstractGalerkin(AbstractTetherModel):
    """The weak form of the deployed continuum on σ ∈ [0, 1] (δr = Σ φ_i δq_i, ds = ℓ dσ, ∂/∂s = ℓ⁻¹∂/∂σ):

        Σ_j M_ij q̈_j = ρℓ ∫₀¹ φ_i (f(r, v) − a_transport) dσ + M φ_i(1) f(r(1), v(1)) − ∫₀¹ N τ φ_i' dσ,
        M_ij = ρℓ ∫₀¹ φ_i φ_j dσ + M φ_i(1) φ_j(1),

    r = 0 at the deployer (seed 2.8, a fixed platform) and the end body's equation (seed 2.10) as the natural
    boundary condition; f the field's acceleration, N(ε, ε̇) the scene's tension law, ε = |r_σ|/ℓ − 1,
    τ = r_σ/|r_σ|, and the moving-domain terms of a changing length ℓ(t) (ξ̇ = −ℓ̇): a material point moves in σ at
    c = ∂σ/∂t|_s = ℓ̇(1 − σ)/ℓ, so its velocity and acceleration are

        v = r_t + c r_σ,   a = r_tt + a_transport,   a_transport = 2c r_σt + (ċ + c c_σ) r_σ + c² r_σσ,

    ċ = (1 − σ)(ℓ̈/ℓ − ℓ̇²/ℓ²), c_σ = −ℓ̇/ℓ, and ε̇ = τ·v_σ/ℓ. The integrals are sums over the model's quadrature
    rule. Tension-only laws are applied point by point: a slack quadrature point carries no tension, so the vector
    field has a kink where a point crosses ε = 0 (use `Smoothed` for slack-prone runs).

    State (scaled by the longest length L_max the deployer can reach, `scales`, and the field's slow time T):
    `(q, p, w)` with q = (q_i)/L_max and p = (q̇_i)T/L_max of shape (size, 3), and w = (dissipated energy,
    deployer work[, external forces' work]) in units of M(L_max/T)² (the forces' work only with body forces), then
    (L, L̇) under a deployer with length dynamics. At a fixed length L_max = L.

    `observe` samples the curve at σ_k = 1 − k/`n_samples`, k = 0..n_samples (row 0 the end body, the last row the
    platform at the origin), with the material velocity there; segment k's tension is N at its midpoint
    σ = 1 − (k + ½)/n_samples.
    """

    n_samples: eqx.AbstractVar[int]

    @property
    @abc.abstractmethod
    def size(self) -> int:
        """The number of basis functions (coefficients per direction)."""

    @abc.abstractmethod
    def basis(self, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """φ_i(σ), φ_i'(σ), φ_i''(σ) (derivatives in σ) at the points `sigma` ∈ [0, 1], each of shape
        (len(sigma), size)."""

    @abc.abstractmethod
    def quadrature_rule(self) -> tuple[np.ndarray, np.ndarray]:
        """Points σ_q ∈ (0, 1) and weights w_q (summing to 1) of the integrals."""

    @abc.abstractmethod
    def line_coefficients(self) -> np.ndarray:
        """The coefficients c_i, shape (size,), of the straight line Σ φ_i(σ) c_i = σ."""

    @abc.abstractmethod
    def exit_function(self, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ψ(σ), ψ'(σ) and ψ''(σ) of a function with ψ(0) = 1 and ψ(1) = 0 outside the basis (the one r(0) = 0
        takes away): the test function of the exit force, the weak form's reaction there (`exit_force`), and under
        a free platform the platform's own shape function, r = ψ R_P + Σ φ_i q_i."""

    @property
    def capacity(self):
        return self.n_samples

    @property
    def has_drift(self):
        return True

    def scales(self, scene):
        """The longest length the deployer can reach (`longest_length`, traced, so a gradient's run is scaled as
        its forward run) and its slow time: one solve covers the whole run, so a state scaled by the initial
        length would hold a deployment from 100 m to tolerances in units of its first 100 m (measured on S2-taut,
        hermite:2, rtol = atol = 1e-8: 7 086 Kvaerno5 steps for a solver error of 3e-12 of L_max; in units of
        L_max 1 537 steps, 1.4e-9). rtol and atol are then fractions of L_max, the unit of `model="auto"`'s
        accuracy (the implicit solvers' Newton iterations keep atol at the initial length: `NewtonAtInitialLength`
        in jtether/_solve.py)."""
        return scales_at(scene, scene.deployer.longest_length(scene.tether.length))

    def drift(self, rest, scene):
        """dq/dt = p/T of the scaled state (q, p, …): what the leapfrog and Newmark's method need."""
        return rest[0] / self.scales(scene)[1]

    # -- constant tables on σ ∈ [0, 1] ---------------------------------------------------------------------------

    def rows(self, scene: Scene) -> int:
        """Coefficient rows of the state: the basis' `size`, and the platform's position last when it is free."""
        return self.size if scene.platform.fixed else self.size + 1

    def tables(self, sigma: np.ndarray, rows: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`basis` at `sigma`, with the platform's function ψ (`exit_function`) as a last column when `rows` is
        `size` + 1 (a free platform)."""
        tables = self.basis(sigma)
        if rows == self.size:
            return tables
        platform = self.exit_function(sigma)
        return tuple(np.concatenate([table, psi[:, None]], 1) for table, psi in zip(tables, platform))

    def _quadrature(self, rows: int | None = None):
        """Quadrature points σ_q, weights w_q, and the basis tables there (`rows`: see `tables`; None: `size`)."""
        sigma, w = self.quadrature_rule()
        return sigma, w, *self.tables(sigma, self.size if rows is None else rows)

    def gram(self, rows: int | None = None) -> Float[Array, "m m"]:
        """G_ij = ∫₀¹ φ_i φ_j dσ (exact for a quadrature rule exact on the basis' squares)."""
        _, w, phi, _, _ = self._quadrature(rows)
        return jnp.asarray(phi.T @ (w[:, None] * phi))

    def stiffness_gram(self, rows: int | None = None) -> np.ndarray:
        """K_ij = ∫₀¹ φ_i' φ_j' dσ."""
        _, w, _, dphi, _ = self._quadrature(rows)
        return dphi.T @ (w[:, None] * dphi)

    def platform_mass(self, length: Scalar, scene: Scene) -> Scalar:
        """A free platform's mass [kg] at deployed length `length` [m]: `platform.mass` (the platform with the
        tether it stores, at t = 0) less the tether paid out since, ρ(ℓ − ℓ(0))."""
        return scene.platform.mass - scene.tether.density * (length - length_state.initial_rates(scene)[0])

    def mass_matrix(self, length: Scalar, scene: Scene, rows: int | None = None) -> Float[Array, "m m"]:
        """M_ij = ρℓ G_ij + M φ_i(1)φ_j(1) [kg] at deployed length `length` [m] (φ_i(1) = δ_i1), plus the free
        platform's mass on its own row when `rows` is `size` + 1 (ψ(0) = 1, every φ_i(0) = 0)."""
        rows = self.size if rows is None else rows
        mass = scene.tether.density * length * self.gram(rows)
        mass = mass.at[0, 0].add(scene.end_body.mass)
        if rows > self.size:
            mass = mass.at[-1, -1].add(self.platform_mass(length, scene))
        return mass

    # -- scene checks and lengths ---------------------------------------------------------------------------------

    def check_scene(self, scene):
        if scene.variable_length and not isinstance(scene.deployer, (AbstractProfile, AbstractLengthDynamics)):
            raise ValueError(f"model {self.spec} runs fixed length, a prescribed length profile or a deployer with "
                             f"length dynamics; got {type(scene.deployer).__name__}")
        if scene.variable_length and not scene.platform.fixed:
            _, longest = scene.deployer.length_range(float(scene.tether.length))
            paid_out = float(scene.tether.density) * (longest - float(length_state.initial_rates(scene)[0]))
            if float(scene.platform.mass) <= paid_out:
                raise ValueError(f"platform.mass = {float(scene.platform.mass):g} kg (the platform with the tether it "
                                 f"stores at t = 0) must exceed the {paid_out:g} kg of tether the deployment may pay "
                                 f"out, ρ·(longest length {longest:g} m − initial length)")
        if isinstance(scene.initial, ExplicitNodes):
            raise ValueError(f"model {self.spec} has no nodes to set: use initial.kind = 'equilibrium' or "
                             "'straight'")
        if self.size > 1 and float(scene.tether.density) <= 0:
            raise ValueError(f"tether.density must be > 0 for model {self.spec} (with more than one coefficient "
                             "the mass matrix of a massless tether is singular); use 'ritz:1' or the dumbbell")

    def _lengths(self, t, y, scene):
        """ℓ, ℓ̇, ℓ̈ [m, m/s, m/s²] at time t. Under length dynamics ℓ, ℓ̇ are states and ℓ̈ (which only the
        transport acceleration reads) is returned as 0: `vector_field` computes it from the deployer."""
        return length_state.kinematics(t, y, scene, *self.scales(scene))

    # -- one segment of the continuum, in physical units (q, q̇ [m, m/s]; lengths = (ℓ, ℓ̇, ℓ̈) of the segment) ------

    def curve(self, q, qd, lengths, scene, sigma, phi, dphi, ddphi) -> dict:
        """Position, material velocity, strain, strain rate, tangent, tension and transport acceleration at the
        points `sigma` (with the basis tables there) of a segment r = Σ φ_i q_i of natural length ℓ."""
        ell, rate, accel = lengths
        c = rate * (1.0 - sigma) / ell
        c_sigma = -rate / ell
        r, r_s, r_ss = phi @ q, dphi @ q, ddphi @ q
        r_t, r_st = phi @ qd, dphi @ qd
        v = r_t + c[:, None] * r_s
        v_s = r_st + c_sigma * r_s + c[:, None] * r_ss
        norm = _safe_norm(r_s)
        tangent = r_s / jnp.where(norm > 0, norm, 1.0)[:, None]
        strain = norm / ell - 1.0
        strain_rate = jnp.sum(tangent * v_s, -1) / ell
        tension = scene.tether.law.tension(strain, strain_rate, scene.tether.EA)
        c_dot = (1.0 - sigma) * (accel / ell - (rate / ell) ** 2)
        transport = (2.0 * c[:, None] * r_st + (c_dot + c * c_sigma)[:, None] * r_s + (c**2)[:, None] * r_ss)
        return dict(r=r, v=v, strain=strain, strain_rate=strain_rate, tangent=tangent, tension=tension,
                    transport=transport)

    def at_quadrature(self, q, qd, lengths, scene):
        sigma, w, phi, dphi, ddphi = self._quadrature(q.shape[0])
        return w, phi, dphi, self.curve(q, qd, lengths, scene, sigma, phi, dphi, ddphi)

    def at(self, q, qd, lengths, scene, sigma):
        sigma = np.asarray(sigma, float)
        return self.curve(q, qd, lengths, scene, sigma, *self.tables(sigma, q.shape[0]))

    def segment_force(self, t, q, qd, lengths, scene, end_mass, *, static: bool = False) -> Float[Array, "m 3"]:
        """Right-hand side F [N] of M q̈ = F for a segment whose end σ = 1 carries the lumped mass `end_mass`
        [kg] (see the class docstring); `static` drops the velocity and transport terms and the damping (for the
        equilibrium)."""
        w, phi, dphi, k = self.at_quadrature(q, qd, lengths, scene)
        v = jnp.zeros_like(k["v"]) if static else k["v"]
        load = scene.field.acceleration(t, k["r"], v)
        if not static:
            load = load - k["transport"]
        end_v = jnp.zeros(3) if static else qd[0]
        end_load = scene.field.acceleration(t, q[0][None], end_v[None])[0]
        tension = scene.tether.law.elastic_tension(k["strain"], scene.tether.EA) if static else k["tension"]
        distributed = scene.tether.density * lengths[0] * (phi.T @ (w[:, None] * load))
        elastic = dphi.T @ ((w * tension)[:, None] * k["tangent"])
        return distributed.at[0].add(end_mass * end_load) - elastic

    def line_loads(self, t, q, qd, lengths, scene, current) -> tuple[Float[Array, "m 3"], Scalar,
                                                                        Float[Array, "quad 3"]]:
        """Generalised force [N] of the loads along the segment, ∫ φ_i f ds, their power ∫ f·v ds [W], and the loads
        at the quadrature points times their weights in ds [N], ds = ℓ(1 + ε) dσ the stretched length (`line_load`
        needs only the velocity normal to the line, so the transport speed along it drops out)."""
        w, phi, _, k = self.at_quadrature(q, qd, lengths, scene)
        stretched = w * lengths[0] * (1.0 + k["strain"])
        load = line_load(scene, t, k["r"], k["v"], k["tangent"], current) * stretched[:, None]
        return phi.T @ load, jnp.sum(load * k["v"]), load

    def segment_energy(self, t, q, qd, lengths, scene, end_mass) -> Scalar:
        """Jacobi energy [J] of the segment and its end mass (kinetic + field potential + strain)."""
        w, _, _, k = self.at_quadrature(q, qd, lengths, scene)
        ell, field = lengths[0], scene.field
        tether = scene.tether.density * ell * jnp.sum(w * (0.5 * jnp.sum(k["v"] ** 2, -1) + field.potential(t, k["r"])))
        strain = ell * jnp.sum(w * scene.tether.law.elastic_energy(k["strain"], scene.tether.EA))
        end = end_mass * (0.5 * jnp.sum(qd[0] ** 2) + field.potential(t, q[0][None])[0])
        return tether + strain + end

    def segment_field_power(self, t, q, qd, lengths, scene, end_mass) -> Scalar:
        """Power [W] of a changing field on the segment and its end mass: ρℓ∫ P(r, v) dσ + M P(end), P the
        field's `power` per unit mass."""
        w, _, _, k = self.at_quadrature(q, qd, lengths, scene)
        tether = scene.tether.density * lengths[0] * jnp.sum(w * scene.field.power(t, k["r"], k["v"]))
        return tether + end_mass * scene.field.power(t, q[0][None], qd[0][None])[0]

    def segment_dissipation(self, q, qd, lengths, scene) -> Scalar:
        """Damping power [W]: ∫ (N − N_el) ε̇ ds."""
        w, _, _, k = self.at_quadrature(q, qd, lengths, scene)
        damping = k["tension"] - scene.tether.law.elastic_tension(k["strain"], scene.tether.EA)
        return lengths[0] * jnp.sum(w * damping * k["strain_rate"])

    def exit_force(self, t, q, qd, qdd, lengths, scene, line_load_points=None) -> Float[Array, " 3"]:
        """The force −N₀τ₀ [N] the deployer exerts on the tether at the exit, as the reaction of the weak form
        to the test function ψ (`exit_function`, ψ(0) = 1) that r(0) = 0 removes:

            −N₀τ₀ = ρℓ ∫₀¹ ψ (a − f) dσ + ∫₀¹ N τ ψ' dσ − ∫ ψ f_line ds,   a = r_tt + a_transport,

        given the accelerations `qdd` (and the line loads at the quadrature points, weighted, if any). It is
        the variationally consistent boundary flux of finite elements, more accurate than N and τ read from the
        curve's slope at σ = 0 (an end derivative)."""
        w, phi, _, k = self.at_quadrature(q, qd, lengths, scene)
        psi, dpsi, _ = self.exit_function(self.quadrature_rule()[0])
        inertia = phi @ qdd + k["transport"] - scene.field.acceleration(t, k["r"], k["v"])
        force = (scene.tether.density * lengths[0] * (w * psi) @ inertia
                 + (w * dpsi * k["tension"]) @ k["tangent"])
        if line_load_points is not None:
            force = force - psi @ line_load_points
        return force

    def exit_power(self, t, q, qd, qdd, lengths, scene, line_load_points=None, platform_velocity=None) -> Scalar:
        """Power [W] the deployer puts into the system: the energy the material crossing the exit brings in at ℓ̇,
        ℓ̇ [½ρ|u|² + W(ε₀)], plus the work of the exit force −N₀τ₀ (`exit_force`) at the speed u = ℓ̇ r_σ(0)/ℓ at
        which the line leaves the deployer (the material velocity there less the platform's `platform_velocity`;
        None: a fixed platform). With a free platform the material's potential and its kinetic energy at the
        platform's velocity move from the platform's account to the tether's and cancel (docs/hermite.md §8)."""
        k = self.at(q, qd, lengths, scene, np.zeros(1))
        u = k["v"][0] if platform_velocity is None else k["v"][0] - platform_velocity
        carried = 0.5 * scene.tether.density * jnp.sum(u**2) + scene.tether.law.elastic_energy(k["strain"][0],
                                                                                              scene.tether.EA)
        return lengths[1] * carried + jnp.dot(self.exit_force(t, q, qd, qdd, lengths, scene, line_load_points), u)

    def platform_force(self, t, q, qd, lengths, scene, *, static: bool = False) -> Float[Array, " 3"]:
        """The free platform's own terms [N] on its row of M q̈ = F (seed Eq. 2.81's δr̄(0) row, the tether's
        terms being the weak form's): its field force m_P(ℓ) f(R_P, V) and the thrust of the line it pays out,
        −ρℓ̇u with u = ℓ̇ r_σ(0)/ℓ the speed of the line leaving the deployer (the seed's −μξ̇²η̄(0)τ(0); it
        accelerates the material from the platform's velocity to the line's, so it acts on retrieval too)."""
        platform, velocity = q[-1], jnp.zeros(3) if static else qd[-1]
        force = self.platform_mass(lengths[0], scene) * scene.field.acceleration(t, platform[None],
                                                                                   velocity[None])[0]
        if static:
            return force
        _, dphi, _ = self.tables(np.zeros(1), q.shape[0])
        u = lengths[1] * (dphi @ q)[0] / lengths[0]
        return force - scene.tether.density * lengths[1] * u

    # -- the model interface --------------------------------------------------------------------------------------

    def _unscale(self, y, scene):
        length, time = self.scales(scene)
        return y[0] * length, y[1] * (length / time)

    def _force(self, t, q, qd, lengths, scene, external=None):
        """F [N] of M q̈ = F: the segment's, a free platform's own terms, and the external forces (if any)."""
        force = self.segment_force(t, q, qd, lengths, scene, scene.end_body.mass)
        if not scene.platform.fixed:
            force = force.at[-1].add(self.platform_force(t, q, qd, lengths, scene))
        if external is not None:
            force = force + external
        return force

    def _accelerations(self, t, q, qd, lengths, scene, external=None):
        return jnp.linalg.solve(self.mass_matrix(lengths[0], scene, q.shape[0]),
                                self._force(t, q, qd, lengths, scene, external))

    def _platform(self, q, qd, scene):
        """The platform's position and velocity [m, m/s]: the last row when free, else the origin at rest."""
        if scene.platform.fixed:
            return jnp.zeros(3), jnp.zeros(3)
        return q[-1], qd[-1]

    def _loads(self, t, q, qd, lengths, scene):
        """The external forces on the rows [N] (None without body forces and line loads), the power of the forces
        and of a changing field [W] (a list: empty or one entry), and the line loads at the quadrature points (or
        None)."""
        if not has_external_work(scene):
            return None, [], None
        # The end body is the curve's end σ = 1, q_1 (φ_i(1) = δ_i1), moving at q̇_1 (the transport speed is zero
        # there); the platform is the curve's start σ = 0, the origin or (free) the last row.
        platform, platform_velocity = self._platform(q, qd, scene)
        load_points = None
        end_force, platform_force, force_power = body_forces(scene, t, q[0], qd[0], platform, platform_velocity)
        external = jnp.zeros_like(q).at[0].set(end_force)
        if not scene.platform.fixed:
            external = external.at[-1].add(platform_force)
        if has_tether_loads(scene):
            current = tether_current(scene, t, q[0], qd[0], platform, platform_velocity)
            along, along_power, load_points = self.line_loads(t, q, qd, lengths, scene, current)
            external, force_power = external + along, force_power + along_power
        if scene.field.time_dependent:
            force_power = force_power + self.segment_field_power(t, q, qd, lengths, scene, scene.end_body.mass)
            if not scene.platform.fixed:
                force_power = force_power + self.platform_mass(lengths[0], scene) * scene.field.power(
                    t, platform[None], platform_velocity[None])[0]
        return external, [force_power], load_points

    def _length_acceleration(self, t, q, qd, lengths, scene, external):
        """ℓ̈ [m/s²] under length dynamics, α + β N(σ = 0): the exit tension and the end body's acceleration
        relative to the platform at ℓ̈ = 0 (q̈ is affine in ℓ̈ through the transport term alone) are what the
        deployer reads."""
        platform, platform_velocity = self._platform(q, qd, scene)
        exit = self.at(q, qd, lengths, scene, np.zeros(1))
        accelerations = self._accelerations(t, q, qd, lengths, scene, external)
        relative = accelerations[0] if scene.platform.fixed else accelerations[0] - accelerations[-1]
        reading = DeployerReading(t, lengths[0], lengths[1], q[0] - platform, qd[0] - platform_velocity,
                                  relative, exit["tension"][0], exit["strain"][0])
        return length_state.acceleration(reading, scene)

    def _work_rates(self, t, q, qd, qdd, lengths, scene, powers, load_points):
        """The accumulators' rates [W]: dissipation, the deployer's power (it reads q̈, through the exit force),
        then the forces' power if any."""
        dissipation = self.segment_dissipation(q, qd, lengths, scene)
        deployer = (self.exit_power(t, q, qd, qdd, lengths, scene, load_points,
                                    None if scene.platform.fixed else self._platform(q, qd, scene)[1])
                    if scene.variable_length else jnp.asarray(0.0))
        return jnp.stack([dissipation, deployer, *powers])

    def vector_field(self, t, y, scene):
        length_scale, time = self.scales(scene)
        q, qd = self._unscale(y, scene)
        lengths = self._lengths(t, y, scene)
        dynamic = length_state.has_length_dynamics(scene)
        external, powers, load_points = self._loads(t, q, qd, lengths, scene)
        if dynamic:
            lengths = (lengths[0], lengths[1], self._length_acceleration(t, q, qd, lengths, scene, external))
        qdd = self._accelerations(t, q, qd, lengths, scene, external)
        dy = (y[1] / time, qdd * (time / length_scale),
              self._work_rates(t, q, qd, qdd, lengths, scene, powers, load_points) / self.energy_scale(scene))
        if dynamic:
            dy = dy + length_state.derivative(lengths[1], lengths[2], length_scale, time)
        return dy

    def rates_residual(self, t, y, rates, scene):
        """The mass form of the rest's rates g = (g_p, g_w[, g_ℓ]) for Newmark's Newton steps: the rows of M q̈ = F
        before the solve, (M g_p − F·T/L_s)/M_end with q̈ = g_p L_s/T, the accumulators' rates reading that q̈, and
        under length dynamics the transport terms reading ℓ̈ from g_ℓ, while g_ℓ's own row holds the deployer's
        ℓ̈. Zero exactly where g = `vector_field(t, y)[1:]`. M and F couple only the unknowns of one element, so
        the Jacobian keeps the elements' band (`newmark_layout`); the deployer's row reads everything (a border
        row)."""
        length_scale, time = self.scales(scene)
        q, qd = self._unscale(y, scene)
        lengths = self._lengths(t, y, scene)
        external, powers, load_points = self._loads(t, q, qd, lengths, scene)
        qdd = rates[0] * (length_scale / time)
        length_row = ()
        if length_state.has_length_dynamics(scene):
            deployer = self._length_acceleration(t, q, qd, lengths, scene, external)
            length_row = (rates[-1] - length_state.derivative(lengths[1], deployer, length_scale, time)[0],)
            lengths = (lengths[0], lengths[1], rates[-1][1] * (length_scale / time))
        mass = self.mass_matrix(lengths[0], scene, q.shape[0]) / scene.end_body.mass
        force = self._force(t, q, qd, lengths, scene, external) * (time / (length_scale * scene.end_body.mass))
        work = self._work_rates(t, q, qd, qdd, lengths, scene, powers, load_points) / self.energy_scale(scene)
        return (mass @ rates[0] - force, rates[1] - work, *length_row)

    def _sample_sigma(self):
        return 1.0 - np.arange(self.n_samples + 1) / self.n_samples

    def observe(self, t, y, scene):
        q, qd = self._unscale(y, scene)
        lengths = self._lengths(t, y, scene)
        nodes = self.at(q, qd, lengths, scene, self._sample_sigma())
        r, v = nodes["r"], nodes["v"]
        if scene.platform.fixed:
            r = r.at[-1].set(0.0)  # σ = 0 is the origin exactly (φ_i(0) = 0)
        else:
            r, v = r.at[-1].set(q[-1]), v.at[-1].set(qd[-1])  # the platform's row: its position and velocity
        mid = self.at(q, qd, lengths, scene, 1.0 - (np.arange(self.n_samples) + 0.5) / self.n_samples)
        return Nodes(r, v, jnp.ones(self.n_samples + 1, bool), mid["tension"])

    def end_tensions(self, t, y, scene):
        """N(σ = 0) at the deployer and N(σ = 1) at the end body, from the curve itself."""
        q, qd = self._unscale(y, scene)
        # The tension reads ℓ and ℓ̇ only (ℓ̈ enters the transport acceleration), so `_lengths` serves under
        # length dynamics too.
        tension = self.at(q, qd, self._lengths(t, y, scene), scene, np.array([0.0, 1.0]))["tension"]
        return tension[0], tension[1]

    def energy(self, t, y, scene):
        q, qd = self._unscale(y, scene)
        lengths = self._lengths(t, y, scene)
        energy = self.segment_energy(t, q, qd, lengths, scene, scene.end_body.mass)
        if scene.platform.fixed:
            return energy
        platform, velocity = q[-1], qd[-1]
        return energy + self.platform_mass(lengths[0], scene) * (
            0.5 * jnp.sum(velocity**2) + scene.field.potential(t, platform[None])[0])

    def dissipated(self, t, y, scene):
        return y[2][0] * self.energy_scale(scene)

    def deployer_work(self, t, y, scene):
        return y[2][1] * self.energy_scale(scene)

    def force_work(self, t, y, scene):
        return y[2][2] * self.energy_scale(scene) if has_external_work(scene) else jnp.asarray(0.0)

    def deployed_length(self, t, y, scene):
        return self._lengths(t, y, scene)[0]

    def max_frequency(self, scene):
        """√λ_max of the taut, unstressed stiffness (EA/ℓ)∫φ_i'φ_j' against the mass matrix, at the shortest
        length the run reaches."""
        length = float(scene.tether.length)
        if scene.variable_length:
            length = scene.deployer.length_range(length)[0]
        rows = self.rows(scene)
        mass = np.asarray(self.mass_matrix(jnp.asarray(length), scene, rows))
        stiffness = float(scene.tether.EA) / length * self.stiffness_gram(rows)
        return float(np.sqrt(np.max(np.real(np.linalg.eigvals(np.linalg.solve(mass, stiffness))))))

    # -- the initial state ----------------------------------------------------------------------------------------

    def vertical_equilibrium(self, scene: Scene) -> Float[Array, " m"]:
        """Coefficients [m] of the static equilibrium along the local vertical, z(σ) = Σ φ_i(σ) ζ_i, of this
        discretisation itself (the Galerkin equations with no motion), by Newton's method from the straight line
        stretched by 1e-6. A free platform's height is the last coefficient: its row balances the field force on
        the whole line, which puts the centre of mass at the origin (Hill frame)."""
        length = scene.tether.length  # the deployed length at t = 0 (not the state's scale)
        zero = jnp.zeros((self.rows(scene), 3))
        lengths = (length, jnp.asarray(0.0), jnp.asarray(0.0))

        def residual(zeta, _):
            q = zero.at[:, 2].set(zeta * length)
            force = self.segment_force(0.0, q, zero, lengths, scene, scene.end_body.mass, static=True)
            if not scene.platform.fixed:
                force = force.at[-1].add(self.platform_force(0.0, q, zero, lengths, scene, static=True))
            return force[:, 2] / scene.tether.EA

        # Slightly stretched: at exactly zero strain round-off leaves some quadrature points slack (tension-only
        # laws), their stiffness drops out of the Jacobian, and Newton's first step folds the line.
        start = (1.0 + 1e-6) * jnp.asarray(self._line(zero.shape[0]))
        sol = optx.root_find(residual, optx.Newton(rtol=1e-13, atol=1e-13), start, max_steps=64, throw=True)
        return sol.value * length

    def _momentum(self, q, qd, lengths, scene) -> tuple[Scalar, Float[Array, " 3"]]:
        """The free system's mass [kg] and linear momentum [kg m/s]: the deployed line's, ρℓ∫v dσ, the end body's
        and the platform's (with the tether it stores)."""
        w, _, _, k = self.at_quadrature(q, qd, lengths, scene)
        platform_mass = self.platform_mass(lengths[0], scene)
        mass = scene.tether.density * lengths[0] + scene.end_body.mass + platform_mass
        momentum = (scene.tether.density * lengths[0] * (w @ k["v"]) + scene.end_body.mass * qd[0]
                    + platform_mass * qd[-1])
        return mass, momentum

    def _line(self, rows: int) -> np.ndarray:
        """`line_coefficients`, with a free platform's row (at the origin) when `rows` is `size` + 1."""
        return np.append(self.line_coefficients(), np.zeros(rows - self.size))

    def _constant(self, rows: int) -> np.ndarray:
        """The coefficients of the function 1 in the basis with the platform's function ψ (`rows` = `size` + 1;
        1 − ψ vanishes at the deployer and is in the span of both bases): a translation of the whole system."""
        _, w, phi, _, _ = self._quadrature(rows)
        return np.linalg.solve(phi.T @ (w[:, None] * phi), phi.T @ w)

    def initial_state(self, scene):
        length, time = self.scales(scene)
        ic = scene.initial
        ell, rate = length_state.initial_rates(scene)
        rows = self.rows(scene)
        if isinstance(ic, Equilibrium):
            zeta = self.vertical_equilibrium(scene)
            e, de_dtheta, de_dphi = direction(ic.theta, ic.phi)
            q = zeta[:, None] * e
            qd = zeta[:, None] * (ic.theta_rate * de_dtheta + ic.phi_rate * de_dphi)
        else:  # StraightLine: r = ℓ(1 + ε)σ e; the velocity field is the mass-weighted projection of the uniform one
            q = jnp.asarray(self._line(rows))[:, None] * (ell * (1.0 + ic.strain) * ic.direction)
            if rows > self.size:  # with the platform's function the uniform field is in the span
                qd = jnp.asarray(self._constant(rows))[:, None] * ic.velocity
            else:
                _, w, phi, _, _ = self._quadrature()
                moment = scene.tether.density * ell * jnp.sum(w[:, None] * phi, 0)
                moment = moment.at[0].add(scene.end_body.mass)
                qd = jnp.linalg.solve(self.mass_matrix(ell, scene), moment)[:, None] * ic.velocity
        # A tether paying out at ℓ̇(0) slides out of the deployer: v = ℓ̇ r_s along the line relative to the
        # platform, i.e. q̇ = (ℓ̇/ℓ)(q − 1 R_P) (1 the constant function's coefficients; R_P = 0 when fixed).
        if scene.platform.fixed:
            qd = qd + (rate / ell) * q
        else:
            constant = jnp.asarray(self._constant(rows))[:, None]
            qd = qd + (rate / ell) * (q - constant * q[-1])
            if isinstance(ic, Equilibrium):
                # The centre of mass at rest as well as at the origin: the whole system moves by −P/m, P the
                # momentum the paying-out line carries.
                mass, momentum = self._momentum(q, qd, (ell, rate, jnp.asarray(0.0)), scene)
                qd = qd - constant * (momentum / mass)
        accumulators = jnp.zeros(3 if has_external_work(scene) else 2)  # dissipated, deployer and force work
        return (q / length, qd * (time / length), accumulators) + length_state.initial_entry(scene, length, time)
