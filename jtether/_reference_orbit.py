"""The reference orbit of a Hill frame under the Earth's J2: a free point integrated in geocentric inertial axes,
tabulated over a run's span, and the orbit frame's motion read off it (docs/models.md §15).

Geocentric axes: X toward the orbit's ascending node at t = 0, Z the Earth's rotation axis. The frame is the
project's orbit frame built on the reference point's position R and velocity V: z = −R/|R| (nadir),
y = −(R × V)/|R × V| (against the orbit normal), x = y × z (along-track). Only local consistency matters to the
relative motion: at each t the frame is that of the free J2 trajectory through the tabulated (R, V), so the
integration's slow drift along the orbit (1e-9 of R an orbit) moves the frame to a neighbouring free orbit and
does not put a spurious force on the line; the interpolation's error in V does, at ~1e-12 of the frame's rates.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp

from ._custom_types import Array, Float, Scalar

EARTH_J2 = 1.08262668e-3  # the Earth's second zonal harmonic (WGS-84 / EGM-96, unnormalised)

# Knots of the table per orbit, and classical RK4 steps between knots (h·n = 2π/1024: a local error of ~1e-14 of
# R a step). A quintic Hermite between knots 2π/128 of the orbit apart interpolates R and V to ~1e-12 (relative).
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


class ReferenceTable(eqx.Module):
    """The reference point's (R, V) at equally spaced knots from `start`, `spacing` apart, with their first and
    second time derivatives ((V, A) and (A, J), J = G·V), for quintic Hermite interpolation."""

    start: Scalar
    spacing: Scalar
    values: Float[Array, "knots 6"]
    rates: Float[Array, "knots 6"]
    accelerations: Float[Array, "knots 6"]

    def state(self, t: Scalar) -> Float[Array, "6"]:
        """(R, V) at `t` (a time before the first or after the last knot is extrapolated from the end interval)."""
        last = self.values.shape[0] - 2
        i = jnp.clip(jnp.floor((t - self.start) / self.spacing), 0, last).astype(int)
        s = (t - self.start) / self.spacing - i
        s3 = s**3
        h0, h3 = 1.0 - s3 * (10.0 - 15.0 * s + 6.0 * s**2), s3 * (10.0 - 15.0 * s + 6.0 * s**2)
        h1 = s - s3 * (6.0 - 8.0 * s + 3.0 * s**2)
        h4 = -s3 * (4.0 - 7.0 * s + 3.0 * s**2)
        h2 = 0.5 * s**2 - s3 * (1.5 - 1.5 * s + 0.5 * s**2)
        h5 = s3 * (0.5 - s + 0.5 * s**2)
        d = self.spacing
        return (h0 * self.values[i] + h1 * d * self.rates[i] + h2 * d**2 * self.accelerations[i]
                + h3 * self.values[i + 1] + h4 * d * self.rates[i + 1] + h5 * d**2 * self.accelerations[i + 1])


def table_size(mean_motion: float, t0: float, t1: float) -> tuple[int, int]:
    """(knots over [t0, t1], RK4 steps from the epoch t = 0 to t0): static sizes for `tabulate`."""
    orbits = lambda span: abs(span) * mean_motion / (2.0 * math.pi)  # noqa: E731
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

    _, values = jax.lax.scan(knot, y0, None, length=knots)
    accel = jax.vmap(gravity.acceleration)(values[:, :3])
    jerk = jax.vmap(lambda p, v: gravity.gradient(p) @ v)(values[:, :3], values[:, 3:])
    rates = jnp.concatenate([values[:, 3:], accel], -1)
    return ReferenceTable(jnp.asarray(t0, float), spacing, values, rates, jnp.concatenate([accel, jerk], -1))


def _axes(position, velocity):
    """The orbit frame's axes as the rows of C (frame components = C · geocentric components)."""
    nadir = -position / jnp.linalg.norm(position)
    normal = jnp.cross(position, velocity)
    y = -normal / jnp.linalg.norm(normal)
    return jnp.stack([jnp.cross(y, nadir), y, nadir])


def _vee(w):
    return jnp.stack([w[2, 1], w[0, 2], w[1, 0]])


class FrameMotion(eqx.Module):
    """The orbit frame at one time: axes C (rows), angular velocity ω and its rate ω̇ in frame components, and the
    gravity gradient Γ = C G Cᵀ in frame components."""

    axes: Float[Array, "3 3"]
    omega: Float[Array, "3"]
    omega_rate: Float[Array, "3"]
    gradient: Float[Array, "3 3"]


def frame_motion(gravity: Gravity, y: Float[Array, "6"]) -> FrameMotion:
    """The frame of the free trajectory through (R, V) = `y`: Ċ and C̈ by forward-mode derivatives along its
    motion (Ṙ = V, V̇ = g(R)), [ω]× = −Ċ Cᵀ and [ω̇]× = −(C̈ Cᵀ + Ċ Ċᵀ)."""
    position, velocity = y[:3], y[3:]

    def axes_and_rate(p, v):
        return jax.jvp(_axes, (p, v), (v, gravity.acceleration(p)))

    # The outer derivative differentiates g(R) along V too: C̈ carries the jerk G·V.
    (c, c_dot), (_, c_ddot) = jax.jvp(axes_and_rate, (position, velocity),
                                      (velocity, gravity.acceleration(position)))
    return FrameMotion(c, _vee(-c_dot @ c.T), _vee(-(c_ddot @ c.T + c_dot @ c_dot.T)),
                       c @ gravity.gradient(position) @ c.T)
