"""The reference orbit of a Hill frame under the Earth's J2: a free point integrated in geocentric inertial axes,
tabulated over a run's span with the orbit frame's motion read off it (docs/models.md §15).

Geocentric axes: X toward the orbit's ascending node at t = 0, Z the Earth's rotation axis. The frame is the
project's orbit frame built on the reference point's position R and velocity V: z = −R/|R| (nadir),
y = −(R × V)/|R × V| (against the orbit normal), x = y × z (along-track). Only local consistency matters to the
relative motion: at each t the frame is that of the free J2 trajectory through the tabulated state, so the
integration's slow drift along the orbit (2e-10 of R an orbit) moves the frame to a neighbouring free orbit and
puts no spurious force on the line. The table holds the frame's ω and Γ with their derivatives at each knot; a
vector field interpolates them (no derivative of the gravity at run time).
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp

from ._custom_types import Array, Float, Scalar

EARTH_J2 = 1.08262668e-3  # the Earth's second zonal harmonic (WGS-84 / EGM-96, unnormalised)

# Knots of the table per orbit, and classical RK4 steps between knots (h·n = 2π/1024: a local error of ~1e-14 of
# R a step). A quintic Hermite between knots 2π/128 of the orbit apart interpolates to ~1e-11 (relative).
KNOTS_PER_ORBIT = 128
STEPS_PER_KNOT = 8


class Gravity(eqx.Module):
    """The Earth's gravity to J2: potential Φ = −μ/r (1 − J2 (Rₑ/r)² (3Z²/r² − 1)/2), g = −∇Φ, and its gradient
    G = −∇²Φ (the differential gravity between nearby points, linearised)."""

    mu: Scalar
    radius: Scalar
    j2: Scalar

    def potential(self, p: Float[Array, "3"]) -> Scalar:
        r2 = jnp.sum(p**2)
        r = jnp.sqrt(r2)
        return -self.mu / r * (1.0 - self.j2 * (self.radius**2 / r2) * (1.5 * p[2] ** 2 / r2 - 0.5))

    def acceleration(self, p: Float[Array, "3"]) -> Float[Array, "3"]:
        return -jax.grad(self.potential)(p)

    def gradient(self, p: Float[Array, "3"]) -> Float[Array, "3 3"]:
        return -jax.hessian(self.potential)(p)


def epoch_state(gravity: Gravity, a: Scalar, e: Scalar, inclination: Scalar, argument_of_perigee: Scalar,
                true_anomaly: Scalar) -> Float[Array, "6"]:
    """(R, V) at t = 0 of the osculating Keplerian orbit (a, e, i, ω, Ω = 0, ν) in the geocentric axes."""
    p = a * (1.0 - e**2)
    radius = p / (1.0 + e * jnp.cos(true_anomaly))
    speed = jnp.sqrt(gravity.mu / p)
    u = argument_of_perigee + true_anomaly
    ci, si = jnp.cos(inclination), jnp.sin(inclination)
    radial = jnp.stack([jnp.cos(u), ci * jnp.sin(u), si * jnp.sin(u)])
    along = jnp.stack([-jnp.sin(u), ci * jnp.cos(u), si * jnp.cos(u)])
    velocity = speed * (e * jnp.sin(true_anomaly) * radial + (1.0 + e * jnp.cos(true_anomaly)) * along)
    return jnp.concatenate([radius * radial, velocity])


def _hermite_weights(s):
    """Quintic Hermite basis on [0, 1] (value, slope, curvature at 0; then at 1) and its derivative in s."""
    s2, s3 = s**2, s**3
    weights = jnp.stack([1.0 - s3 * (10.0 - 15.0 * s + 6.0 * s2), s - s3 * (6.0 - 8.0 * s + 3.0 * s2),
                         0.5 * s2 - s3 * (1.5 - 1.5 * s + 0.5 * s2), s3 * (10.0 - 15.0 * s + 6.0 * s2),
                         -s3 * (4.0 - 7.0 * s + 3.0 * s2), s3 * (0.5 - s + 0.5 * s2)])
    slopes = jnp.stack([-30.0 * s2 * (1.0 - s) ** 2, (1.0 - s) ** 2 * (1.0 + 2.0 * s - 15.0 * s2),
                        0.5 * s * (1.0 - s) ** 2 * (2.0 - 5.0 * s), 30.0 * s2 * (1.0 - s) ** 2,
                        s2 * (-12.0 + 28.0 * s - 15.0 * s2), 0.5 * s2 * (1.0 - s) * (3.0 - 5.0 * s)])
    return weights, slopes


class ReferenceTable(eqx.Module):
    """Quantities of the reference orbit at equally spaced knots from `start`, `spacing` apart, each row a knot's
    values, first and second time derivatives along the free motion, for quintic Hermite interpolation: the
    reference point's (R, V) (`orbit`, for the geometry the environment needs) and the frame's ω and Γ (`frame`,
    what moves the nodes: ω in frame components, then Γ's xx, yy, zz, xy, xz, yz)."""

    start: Scalar
    spacing: Scalar
    orbit: Float[Array, "knots 18"]
    frame: Float[Array, "knots 27"]

    def _interpolate(self, data, t):
        m = data.shape[1] // 3
        i = jnp.clip(jnp.floor((t - self.start) / self.spacing), 0, data.shape[0] - 2).astype(int)
        weights, slopes = _hermite_weights((t - self.start) / self.spacing - i)
        d = self.spacing
        scale = jnp.stack([1.0, d, d**2, 1.0, d, d**2])
        # One slice of the two knots' rows: value, rate, accel at i, then at i + 1.
        knots = jax.lax.dynamic_slice_in_dim(data, i, 2).reshape(6, m)
        # Sums of scaled rows, not a (6,) @ (6, m) product: XLA on CPU sends small dots to a library kernel that
        # costs ~10× the fused loop.
        value, rate = (sum(c[k] * knots[k] for k in range(6)) for c in (weights * scale, slopes * scale / d))
        return value, rate

    def state(self, t: Scalar) -> Float[Array, "6"]:
        """(R, V) at `t` (a time before the first or after the last knot is extrapolated from the end interval)."""
        return self._interpolate(self.orbit, t)[0]

    def frame_and_rate(self, t: Scalar) -> tuple[Float[Array, "9"], Float[Array, "9"]]:
        """(ω, Γ) at `t` and their time derivatives (those of the interpolant, so that they are consistent)."""
        return self._interpolate(self.frame, t)


def table_size(rate: float, t0: float, t1: float) -> tuple[int, int]:
    """(knots over [t0, t1], RK4 steps from the epoch t = 0 to t0) at `KNOTS_PER_ORBIT` per orbit of mean motion
    `rate` [rad/s]: static sizes for `tabulate`."""
    orbits = lambda span: abs(span) * rate / (2.0 * math.pi)  # noqa: E731
    knots = max(2, math.ceil(orbits(t1 - t0) * KNOTS_PER_ORBIT) + 1)
    lead = math.ceil(orbits(t0) * KNOTS_PER_ORBIT * STEPS_PER_KNOT)
    return knots, lead


def _rate(gravity: Gravity, y: Float[Array, "6"]) -> Float[Array, "6"]:
    return jnp.concatenate([y[3:], gravity.acceleration(y[:3])])


def _rk4(gravity: Gravity, y, h, steps: int):
    def step(y, _):
        k1 = _rate(gravity, y)
        k2 = _rate(gravity, y + 0.5 * h * k1)
        k3 = _rate(gravity, y + 0.5 * h * k2)
        k4 = _rate(gravity, y + h * k3)
        return y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), None

    return jax.lax.scan(step, y, None, length=steps)[0]


def tabulate(gravity: Gravity, y_epoch: Float[Array, "6"], t0: Scalar, t1: Scalar,
             size: tuple[int, int]) -> ReferenceTable:
    """Integrate the reference point from its epoch state (t = 0) to t0 and tabulate it over [t0, t1]."""
    knots, lead = size
    y0 = y_epoch if lead == 0 else _rk4(gravity, y_epoch, t0 / lead, lead)
    spacing = (t1 - t0) / (knots - 1)

    def knot(y, _):
        return _rk4(gravity, y, spacing / STEPS_PER_KNOT, STEPS_PER_KNOT), y

    _, states = jax.lax.scan(knot, y0, None, length=knots)
    orbit = jax.vmap(lambda y: jnp.concatenate(along_orbit(gravity, lambda y: y, y)))(states)
    frame = jax.vmap(lambda y: jnp.concatenate(along_orbit(gravity, lambda y: frame_quantities(gravity, y), y)))(
        states)
    return ReferenceTable(jnp.asarray(t0, float), spacing, orbit, frame)


def along_orbit(gravity: Gravity, quantity, y):
    """`quantity(y)` and its first two time derivatives along the free motion through y = (R, V)."""
    def with_rate(y):
        return jax.jvp(quantity, (y,), (_rate(gravity, y),))

    (q, q_dot), (_, q_ddot) = jax.jvp(with_rate, (y,), (_rate(gravity, y),))
    return q, q_dot, q_ddot


def _axes(position, velocity):
    """The orbit frame's axes as the rows of C (frame components = C · geocentric components)."""
    nadir = -position / jnp.linalg.norm(position)
    normal = jnp.cross(position, velocity)
    y = -normal / jnp.linalg.norm(normal)
    return jnp.stack([jnp.cross(y, nadir), y, nadir])


def _vee(w):
    return jnp.stack([w[2, 1], w[0, 2], w[1, 0]])


def frame_quantities(gravity: Gravity, y: Float[Array, "6"]) -> Float[Array, "9"]:
    """The frame's angular velocity ω (frame components: [ω]× = −Ċ Cᵀ, Ċ along the free motion through y) and
    its gravity gradient Γ = C G Cᵀ (xx, yy, zz, xy, xz, yz)."""
    position, velocity = y[:3], y[3:]
    c, c_dot = jax.jvp(_axes, (position, velocity), (velocity, gravity.acceleration(position)))
    g = c @ gravity.gradient(position) @ c.T
    return jnp.concatenate([_vee(-c_dot @ c.T), jnp.stack([g[0, 0], g[1, 1], g[2, 2], g[0, 1], g[0, 2], g[1, 2]])])


def unpack(q: Float[Array, "9"]) -> tuple[Float[Array, "3"], Float[Array, "3 3"]]:
    """(ω, Γ) from `frame_quantities`' layout."""
    xx, yy, zz, xy, xz, yz = q[3], q[4], q[5], q[6], q[7], q[8]
    return q[:3], jnp.stack([jnp.stack([xx, xy, xz]), jnp.stack([xy, yy, yz]), jnp.stack([xz, yz, zz])])


def axes(y: Float[Array, "6"]) -> Float[Array, "3 3"]:
    """The orbit frame's axes (rows) at the reference state y = (R, V)."""
    return _axes(y[:3], y[3:])
