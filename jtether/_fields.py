"""The force fields a tethered system lives in, written in the project frame.

Frame (seed Eq. 2.1; Eq. 2.2 prints the sign of its y-row wrong): origin at the platform's centre of mass on a
circular reference orbit, x along-track, z toward the Earth's centre (nadir), y = z × x.
"""

import abc
import math

import equinox as eqx
import jax
import jax.numpy as jnp

from . import _reference_orbit as _ref
from ._custom_types import Array, Float, NodeArray, Scalar
from ._validation import check_positive, check_real, is_concrete

EARTH_MU = 3.986004418e14  # m^3/s^2, Earth's gravitational parameter (WGS-84)
EARTH_RADIUS = 6378137.0  # m, Earth's equatorial radius (WGS-84)
EARTH_ROTATION = 7.2921159e-5  # rad/s, the Earth's sidereal rotation rate


class AbstractField(eqx.Module):
    """A field of specific forces acting on every tether node (no tension included)."""

    @abc.abstractmethod
    def acceleration(self, t: Scalar, r: NodeArray, v: NodeArray) -> NodeArray:
        """Acceleration [m/s²] at time `t` [s] of free points at positions `r` [m] with velocities `v` [m/s]."""

    @abc.abstractmethod
    def potential(self, t: Scalar, r: NodeArray) -> Scalar:
        """Potential per unit mass [J/kg] of the conservative part (the Coriolis force does no work)."""

    @property
    def time_dependent(self) -> bool:
        """Whether the field changes in time (static): its `power` then enters the external work."""
        return False

    def power(self, t: Scalar, r: NodeArray, v: NodeArray) -> Float[Array, " nodes"]:
        """Rate [W/kg] at which the field's time dependence works on points moving at `v`: ∂U/∂t plus the power of
        its non-conservative part, so that d(½|v|² + U)/dt = `power` for a free point. Zero for a steady field."""
        return jnp.zeros(r.shape[:-1])

    def span_size(self, t0: float, t1: float) -> tuple[int, ...] | None:
        """Static sizes of what the field tabulates over a run from `t0` to `t1` [s] (None: nothing)."""
        return None

    def over(self, t0: Scalar, t1: Scalar, size: tuple[int, ...] | None) -> "AbstractField":
        """The field ready for a run from `t0` to `t1` (`size` from `span_size`): what it tabulates, tabulated.
        The engine calls it at the start of every solve."""
        return self

    @abc.abstractmethod
    def time_scale(self, length: Scalar) -> Scalar | None:
        """The slow time scale [s] of a pendulum of `length` in this field (None if it has none)."""

    @property
    @abc.abstractmethod
    def has_vertical_gradient(self) -> bool:
        """Whether a line along the local vertical is held taut by this field (an equilibrium exists)."""


@jax.custom_jvp
def eccentric_anomaly(mean: Scalar, e: Scalar) -> Scalar:
    """E with E − e sin E = M (Kepler's equation), for M in [−π, π] and 0 ≤ e < 1, at a fixed cost: Markley's
    solver (Celest. Mech. Dyn. Astron. 63, 1995), a Padé-based cubic for the start and one fifth-order
    Newton–Householder correction, to round-off for every e < 1 (measured: |E − e sin E − M| ≤ 9e-16 over 20 001
    values of M at each e from 0 to 0.999). No loop: the frame of an eccentric orbit is evaluated at every call of
    the vector field, where a while loop's iterations cost more than the arithmetic. Differentiated by the implicit
    function theorem."""
    sign, m = jnp.sign(mean), jnp.abs(mean)  # E is odd in M: solve on [0, π]
    pi2 = jnp.pi**2
    alpha = (3.0 * pi2 + 1.6 * jnp.pi * (jnp.pi - m) / (1.0 + e)) / (pi2 - 6.0)
    d = 3.0 * (1.0 - e) + alpha * e
    q = 2.0 * alpha * d * (1.0 - e) - m**2
    r = 3.0 * alpha * d * (d - 1.0 + e) * m + m**3
    w = (jnp.abs(r) + jnp.sqrt(q**3 + r**2)) ** (2.0 / 3.0)
    start = (2.0 * r * w / (w**2 + w * q + q**2) + m) / d
    f0 = start - e * jnp.sin(start) - m
    f1, f2 = 1.0 - e * jnp.cos(start), e * jnp.sin(start)
    f3 = 1.0 - f1
    d3 = -f0 / (f1 - 0.5 * f0 * f2 / f1)
    d4 = -f0 / (f1 + 0.5 * d3 * f2 + d3**2 * f3 / 6.0)
    d5 = -f0 / (f1 + 0.5 * d4 * f2 + d4**2 * f3 / 6.0 - d4**3 * f2 / 24.0)
    return sign * (start + d5)


@eccentric_anomaly.defjvp
def _eccentric_anomaly_jvp(primals, tangents):
    mean, e = primals
    d_mean, d_e = tangents
    anomaly = eccentric_anomaly(mean, e)
    # dE(1 − e cos E) = dM + sin E de
    return anomaly, (d_mean + jnp.sin(anomaly) * d_e) / (1.0 - e * jnp.cos(anomaly))


class HillFrame(AbstractField):
    """Relative motion about a reference orbit of mean motion n = `mean_motion` [rad/s], linearised in the
    distance from it, in the orbit frame (x along-track, y = z × x, z nadir).

    Circular (`eccentricity` None): Hill/Clohessy–Wiltshire,

        ẍ = 2n ż + a_x,  ÿ = −n² y + a_y,  z̈ = −2n ẋ + 3n² z + a_z.

    Eccentric (`eccentricity` e in [0, 1), the orbit at true anomaly ν₀ = `true_anomaly` [rad] at t = 0): the
    frame turns at θ̇ = n√(1 − e²)(a/R)², θ̈ = −2n² e sin ν (a/R)³, and the gravity gradient is g = μ/R³ =
    n²(a/R)³, a/R = (1 + e cos ν)/(1 − e²), ν(t) from Kepler's equation (time is the independent variable):

        ẍ = 2θ̇ż + θ̈z + (θ̇² − g)x,  ÿ = −g y,  z̈ = −2θ̇ẋ − θ̈x + (θ̇² + 2g)z

    (docs/models.md §14). The frame then has no Jacobi integral: the potential U = ½g(x² + y² − 2z²) − ½θ̇²(x² + z²)
    changes in time and the Euler force θ̈(z, 0, −x) is not conservative; `power` books both.

    With `j2` (the Earth's oblateness on the reference orbit and on the differential gravity; docs/models.md §15):
    the reference point is a free point under gravity to J2, its osculating orbit at t = 0 that of (n, e, ν₀) at
    inclination `inclination` [rad] and argument of perigee `argument_of_perigee` [rad]; the frame turns at ω(t)
    (about the orbit normal and, as J2 tilts the plane, about the radial) and the differential gravity is its
    gradient Γ(t), so that r̈ = Γr − 2ω × ṙ − ω̇ × r − ω × (ω × r) + a. The reference orbit is integrated and
    tabulated over each run's span (`over`, called by the engine), so evaluate a J2 frame at t ≠ 0 only once
    prepared.
    """

    mean_motion: Scalar = eqx.field(converter=jnp.asarray)
    eccentricity: Scalar | None = eqx.field(converter=lambda x: None if x is None else jnp.asarray(x, float),
                                            default=None)
    true_anomaly: Scalar = eqx.field(converter=lambda x: jnp.asarray(x, float), default=0.0)
    inclination: Scalar = eqx.field(converter=lambda x: jnp.asarray(x, float), default=0.0)
    argument_of_perigee: Scalar = eqx.field(converter=lambda x: jnp.asarray(x, float), default=0.0)
    j2: bool = eqx.field(static=True, default=False)
    reference: _ref.ReferenceTable | None = None

    def __check_init__(self):
        check_positive("field.mean_motion", self.mean_motion)
        if self.eccentricity is not None:
            check_real("field.eccentricity", self.eccentricity, low=0.0, high=1.0, high_open=True)
        check_real("field.true_anomaly", self.true_anomaly)
        check_real("field.inclination", self.inclination, low=0.0, high=math.pi)
        check_real("field.argument_of_perigee", self.argument_of_perigee)
        if not isinstance(self.j2, bool):
            raise ValueError(f"field.j2 must be True or False; got {self.j2!r}")
        if self.j2 and is_concrete((self.mean_motion, self.eccentricity)):
            perigee = (EARTH_MU / float(self.mean_motion) ** 2) ** (1 / 3) * (1.0 - float(self.eccentricity or 0.0))
            if perigee <= EARTH_RADIUS:
                raise ValueError(f"a J2 frame's orbit must stay above the Earth: its perigee a(1 − e) = "
                                 f"{perigee:.6g} m from field.mean_motion and field.eccentricity must exceed "
                                 f"{EARTH_RADIUS:.0f} m")
        if not self.j2 and is_concrete((self.inclination, self.argument_of_perigee)) and (
                float(self.inclination) != 0.0 or float(self.argument_of_perigee) != 0.0):
            raise ValueError("field.inclination and field.argument_of_perigee shape the orbit only under J2 "
                             "(j2=True); without it the frame does not depend on them")

    @classmethod
    def from_altitude(cls, altitude: float, *, mu: float = EARTH_MU, radius: float = EARTH_RADIUS,
                      eccentricity: float | None = None, true_anomaly: float = 0.0, inclination: float = 0.0,
                      argument_of_perigee: float = 0.0, j2: bool = False) -> "HillFrame":
        """The orbit of perigee `altitude` [m] above a spherical Earth (its altitude if circular): a = r_p/(1 − e),
        n = √(μ/a³)."""
        check_positive("field.altitude", altitude)
        e = 0.0 if eccentricity is None else float(eccentricity)
        check_real("field.eccentricity", e, low=0.0, high=1.0, high_open=True)
        return cls(math.sqrt(mu / ((radius + altitude) / (1.0 - e)) ** 3), eccentricity, true_anomaly, inclination,
                   argument_of_perigee, j2)

    @property
    def time_dependent(self):
        return self.eccentricity is not None or self.j2

    # ------------------------------------------------------------------------------------------------------ J2
    def _gravity(self) -> _ref.Gravity:
        return _ref.Gravity(jnp.asarray(EARTH_MU), jnp.asarray(EARTH_RADIUS), jnp.asarray(_ref.EARTH_J2))

    def _epoch_state(self) -> Float[Array, "6"]:
        e = jnp.asarray(0.0) if self.eccentricity is None else self.eccentricity
        return _ref.epoch_state(self._gravity(), semi_major_axis(self), e, self.inclination,
                                self.argument_of_perigee, self.true_anomaly)

    def span_size(self, t0, t1):
        # Knots at the rate of the fastest orbit there is (one skimming the surface), so that the count needs no
        # value of the field, which may be traced.
        if not self.j2:
            return None
        if not is_concrete((t0, t1)):
            raise ValueError("a J2 frame tabulates its reference orbit over the run: t0 and t1 must be concrete "
                             "numbers (not traced)")
        return _ref.table_size(math.sqrt(EARTH_MU / EARTH_RADIUS**3), float(t0), float(t1))

    def over(self, t0, t1, size):
        if not self.j2:
            return self
        table = _ref.tabulate(self._gravity(), self._epoch_state(), t0, t1, size)
        return eqx.tree_at(lambda f: f.reference, self, table, is_leaf=lambda x: x is None)

    def _unprepared(self, t: Scalar) -> Scalar:
        return eqx.error_if(t, t != 0.0, "a J2 frame is evaluated at t ≠ 0 before its reference orbit was "
                            "tabulated: use field.over(t0, t1, field.span_size(t0, t1)) (simulate does)")

    def reference_state(self, t: Scalar) -> Float[Array, "6"]:
        """The J2 reference point's geocentric (R [m], V [m/s]) at `t` [s]."""
        if self.reference is not None:
            return self.reference.state(t)
        return self._epoch_state() + 0.0 * self._unprepared(t)

    def _frame_quantities(self, t: Scalar) -> tuple[Float[Array, "9"], Float[Array, "9"]]:
        if self.reference is not None:
            # The barrier keeps XLA from fusing the interpolation into every node's arithmetic (recomputed per
            # element: 2.7 µs a call of acceleration and power on 20 nodes, against 0.6 µs with it).
            return jax.lax.optimization_barrier(self.reference.frame_and_rate(t))
        q, q_dot, _ = _ref.along_orbit(self._gravity(), lambda y: _ref.frame_quantities(self._gravity(), y),
                                       self._epoch_state() + 0.0 * self._unprepared(t))
        return q, q_dot

    def frame_motion(self, t: Scalar):
        """The J2 frame at `t` [s]: its angular velocity ω and ω̇, its gravity gradient Γ and Γ̇, in its own axes."""
        (omega, gradient), (omega_rate, gradient_rate) = (_ref.unpack(q) for q in self._frame_quantities(t))
        return omega, omega_rate, gradient, gradient_rate

    # -------------------------------------------------------------------------------------------------------
    def orbit(self, t: Scalar) -> tuple[Scalar, Scalar, Scalar, Scalar, Scalar]:
        """(a/R, Ṙ/(na), θ̇, θ̈, ν) of the reference orbit at time `t` [s]: for a circular orbit (1, 0, n, 0, ν₀ +
        nt). Under J2: R and Ṙ of the reference point, θ̇ its rate about the orbit normal, and ν its angle in the
        orbit plane from the perigee at t = 0."""
        n = self.mean_motion
        if self.j2:
            y = self.reference_state(t)
            omega, omega_rate, _, _ = self.frame_motion(t)
            radius = jnp.linalg.norm(y[:3])
            a = semi_major_axis(self)
            normal = jnp.cross(y[:3], y[3:])
            node = jnp.cross(jnp.array([0.0, 0.0, 1.0]), normal)
            node = jnp.where(jnp.linalg.norm(node) > 1e-9 * jnp.linalg.norm(normal), node, jnp.array([1.0, 0.0, 0.0]))
            node = node / jnp.linalg.norm(node)
            u = jnp.arctan2(jnp.cross(normal / jnp.linalg.norm(normal), node) @ y[:3], node @ y[:3])
            return (a / radius, (y[:3] @ y[3:]) / radius / (n * a), -omega[1], -omega_rate[1],
                    u - self.argument_of_perigee)
        if self.eccentricity is None:
            return jnp.asarray(1.0), jnp.asarray(0.0), n, jnp.asarray(0.0), self.true_anomaly + n * t
        e = self.eccentricity
        beta = jnp.sqrt(1.0 - e**2)
        anomaly0 = 2.0 * jnp.arctan2(jnp.sqrt(1.0 - e) * jnp.sin(self.true_anomaly / 2),
                                     jnp.sqrt(1.0 + e) * jnp.cos(self.true_anomaly / 2))
        mean = anomaly0 - e * jnp.sin(anomaly0) + n * t
        anomaly = eccentric_anomaly(jnp.mod(mean + jnp.pi, 2 * jnp.pi) - jnp.pi, e)
        nu = 2.0 * jnp.arctan2(jnp.sqrt(1.0 + e) * jnp.sin(anomaly / 2), jnp.sqrt(1.0 - e) * jnp.cos(anomaly / 2))
        k = (1.0 + e * jnp.cos(nu)) / beta**2  # a/R
        radial_rate = e * jnp.sin(nu) / beta  # Ṙ/(na)
        return k, radial_rate, n * beta * k**2, -2.0 * n**2 * e * jnp.sin(nu) * k**3, nu

    def acceleration(self, t, r, v):
        if self.j2:
            # Component by component: on 3-vectors and 3 × 3 matrices XLA's CPU kernels cost more than the sums.
            q, q_dot = self._frame_quantities(t)
            w, w_dot, rc, vc = q[:3], q_dot[:3], _components(r), _components(v)
            coriolis, euler, centripetal = _cross(w, vc), _cross(w_dot, rc), _cross(w, _cross(w, rc))
            return jnp.stack([g - 2.0 * c - e - p for g, c, e, p in zip(_symmetric(q, rc), coriolis, euler,
                                                                       centripetal)], -1)
        if self.eccentricity is None:
            w = self.mean_motion
            return jnp.stack(
                [2 * w * v[..., 2], -(w**2) * r[..., 1], -2 * w * v[..., 0] + 3 * w**2 * r[..., 2]], axis=-1
            )
        k, _, rate, accel, _ = self.orbit(t)
        g = self.mean_motion**2 * k**3
        x, y, z = r[..., 0], r[..., 1], r[..., 2]
        return jnp.stack([2 * rate * v[..., 2] + accel * z + (rate**2 - g) * x, -g * y,
                          -2 * rate * v[..., 0] - accel * x + (rate**2 + 2 * g) * z], axis=-1)

    def potential(self, t, r):
        if self.j2:
            q, _ = self._frame_quantities(t)
            rc = _components(r)
            return -0.5 * _dot(rc, _symmetric(q, rc)) - 0.5 * _dot(*(2 * (_cross(q[:3], rc),)))
        if self.eccentricity is None:
            w2 = self.mean_motion**2
            return -1.5 * w2 * r[..., 2] ** 2 + 0.5 * w2 * r[..., 1] ** 2
        k, _, rate, _, _ = self.orbit(t)
        g = self.mean_motion**2 * k**3
        x, y, z = r[..., 0], r[..., 1], r[..., 2]
        return 0.5 * g * (x**2 + y**2 - 2 * z**2) - 0.5 * rate**2 * (x**2 + z**2)

    def power(self, t, r, v):
        if self.j2:
            # ∂U/∂t − (ω̇ × r)·v with ∂U/∂t = −½ rᵀΓ̇r − (ω × r)·(ω̇ × r): ω̇ and Γ̇ are the derivatives of the
            # interpolants of ω and Γ, so the budget closes to round-off.
            q, q_dot = self._frame_quantities(t)
            rc = _components(r)
            spin_rate = _cross(q_dot[:3], rc)
            return (-0.5 * _dot(rc, _symmetric(q_dot, rc)) - _dot(_cross(q[:3], rc), spin_rate)
                    - _dot(spin_rate, _components(v)))
        if self.eccentricity is None:
            return jnp.zeros(r.shape[:-1])
        k, radial_rate, rate, accel, _ = self.orbit(t)
        n = self.mean_motion
        g = n**2 * k**3
        g_rate = -3.0 * g * radial_rate * n * k  # dg/dt = −3g Ṙ/R, Ṙ/R = (Ṙ/(na))·n·(a/R)
        x, y, z = r[..., 0], r[..., 1], r[..., 2]
        return (accel * (z * v[..., 0] - x * v[..., 2]) + 0.5 * g_rate * (x**2 + y**2 - 2 * z**2)
                - rate * accel * (x**2 + z**2))

    def time_scale(self, length):
        return 1.0 / self.mean_motion

    @property
    def has_vertical_gradient(self):
        return True


def _components(r: NodeArray):
    return r[..., 0], r[..., 1], r[..., 2]


def _cross(a, b):
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _symmetric(q, r):
    """Γr for Γ packed as `_reference_orbit.frame_quantities` packs it (q[3:9] = xx, yy, zz, xy, xz, yz)."""
    xx, yy, zz, xy, xz, yz = (q[k] for k in range(3, 9))
    return (xx * r[0] + xy * r[1] + xz * r[2], xy * r[0] + yy * r[1] + yz * r[2], xz * r[0] + yz * r[1] + zz * r[2])


class UniformGravity(AbstractField):
    """Uniform gravity of magnitude `g` [m/s²] along +z (z points down, as in the orbit frame)."""

    g: Scalar = eqx.field(converter=jnp.asarray, default=9.80665)

    def __check_init__(self):
        check_positive("field.g", self.g)

    def acceleration(self, t, r, v):
        return jnp.zeros_like(r).at[..., 2].set(self.g)

    def potential(self, t, r):
        return -self.g * r[..., 2]

    def time_scale(self, length):
        return jnp.sqrt(length / self.g)

    @property
    def has_vertical_gradient(self):
        return True


class FreeSpace(AbstractField):
    """No external force at all."""

    def acceleration(self, t, r, v):
        return jnp.zeros_like(r)

    def potential(self, t, r):
        return jnp.zeros(r.shape[:-1])

    def time_scale(self, length):
        return None

    @property
    def has_vertical_gradient(self):
        return False


class ExponentialAtmosphere(eqx.Module):
    """An exponential atmosphere about the reference orbit of a `HillFrame`: air density ρ_a = `density`·
    exp(−(h − h_p)/H) [kg/m³] at altitude h (`density` at the orbit's altitude, at its perigee if eccentric;
    H = `scale_height` [m]; z points down, so h − h_p = R(t) − r_p − z), co-rotating with the Earth: in the
    orbit frame, which turns at θ̇ about the orbit normal (−y), the air turns at θ̇ − `corotation`, so a point at
    rest in the frame meets the wind (θ̇ − c)(R − z, 0, x) − Ṙ ẑ (`corotation` c = ω_E cos i, by default the
    Earth's rate: an equatorial prograde orbit). Circular: θ̇ = ω, R = a, Ṙ = 0, ρ_a = `density`·exp(z/H)."""

    density: Scalar = eqx.field(converter=jnp.asarray)
    scale_height: Scalar = eqx.field(converter=jnp.asarray)
    corotation: Scalar = eqx.field(converter=jnp.asarray, default=EARTH_ROTATION)

    def __check_init__(self):
        check_positive("atmosphere.density", self.density)
        check_positive("atmosphere.scale_height", self.scale_height)
        check_real("atmosphere.corotation", self.corotation)

    def air_density(self, t: Scalar, r: NodeArray, field: "HillFrame") -> Float[Array, " nodes"]:
        if not field.time_dependent:
            return self.density * jnp.exp(r[..., 2] / self.scale_height)
        k, *_ = field.orbit(t)
        a = semi_major_axis(field)
        e = 0.0 if field.eccentricity is None else field.eccentricity
        above_perigee = a / k - a * (1.0 - e)
        return self.density * jnp.exp((r[..., 2] - above_perigee) / self.scale_height)

    def wind(self, t: Scalar, r: NodeArray, v: NodeArray, field: "HillFrame") -> NodeArray:
        """Velocity [m/s] at time `t` of points at `r` moving at `v` relative to the air, in the frame of
        `field`."""
        k, radial_rate, rate, _, _ = field.orbit(t)
        a = semi_major_axis(field)
        stream = (rate - self.corotation) * jnp.stack([a / k - r[..., 2], jnp.zeros_like(r[..., 0]), r[..., 0]], -1)
        if field.time_dependent:
            stream = stream.at[..., 2].add(-radial_rate * field.mean_motion * a)
        return v + stream


def semi_major_axis(field: "HillFrame") -> Scalar:
    """a = (μ/n²)^(1/3) [m] of the frame's reference orbit about the Earth."""
    return (EARTH_MU / field.mean_motion**2) ** (1.0 / 3.0)


# The IGRF-13 (2020) dipole: |g₁⁰| R³ = 29404.8 nT × (6371.2 km)³.
EARTH_DIPOLE = 7.604e15  # T·m³


class MagneticDipole(eqx.Module):
    """The Earth's magnetic field as a dipole, B = `moment`·(3(m̂·P̂)P̂ − m̂)/|P|³ [T] at the geocentric position P,
    seen from the reference orbit of a `HillFrame` of inclination `inclination` [rad].

    Geocentric axes: X toward the orbit's ascending node, Z the Earth's rotation axis. The reference point is at
    argument of latitude u = `argument_of_latitude` + ν(t) − ν₀ (ωt if circular); the dipole m̂ points to the south magnetic hemisphere,
    −(sin β cos λ, sin β sin λ, cos β), tilted by β = `tilt` from −Z, its longitude λ = `tilt_longitude` + ω_E t
    turning with the Earth (`rotation` = ω_E). `moment` = μ₀m/4π [T·m³], by default the Earth's. An aligned dipole
    (β = 0) seen from an equatorial orbit is the constant field −moment/R³ along y (northward, the orbit normal)."""

    moment: Scalar = eqx.field(converter=jnp.asarray, default=EARTH_DIPOLE)
    inclination: Scalar = eqx.field(converter=jnp.asarray, default=0.0)
    tilt: Scalar = eqx.field(converter=jnp.asarray, default=0.0)
    tilt_longitude: Scalar = eqx.field(converter=jnp.asarray, default=0.0)
    argument_of_latitude: Scalar = eqx.field(converter=jnp.asarray, default=0.0)
    rotation: Scalar = eqx.field(converter=jnp.asarray, default=EARTH_ROTATION)

    def __check_init__(self):
        check_positive("magnetic_field.moment", self.moment)
        check_real("magnetic_field.inclination", self.inclination, low=0.0, high=math.pi)
        check_real("magnetic_field.tilt", self.tilt, low=0.0, high=math.pi)
        for name in ("tilt_longitude", "argument_of_latitude", "rotation"):
            check_real(f"magnetic_field.{name}", getattr(self, name))

    def field(self, t: Scalar, r: NodeArray, frame: "HillFrame") -> NodeArray:
        """B [T] at points `r` [m] of the orbit frame of `frame` at time `t` [s], in that frame's axes. In a J2
        frame the points' geocentric positions come from its reference orbit, whose plane turns (the dipole's
        `inclination` and `argument_of_latitude` then equal the frame's at t = 0: `Scene` checks)."""
        if frame.j2:
            y = frame.reference_state(t)
            axes = _ref.axes(y)
            return self._at(t, y[:3] + r @ axes) @ axes.T
        k, _, _, _, nu = frame.orbit(t)
        radius = semi_major_axis(frame) / k
        u = self.argument_of_latitude + (nu - frame.true_anomaly)
        ci, si = jnp.cos(self.inclination), jnp.sin(self.inclination)
        radial = jnp.stack([jnp.cos(u), ci * jnp.sin(u), si * jnp.sin(u)])
        along = jnp.stack([-jnp.sin(u), ci * jnp.cos(u), si * jnp.cos(u)])
        normal = jnp.stack([0.0 * u, -si, ci])  # radial × along; the frame's y is −normal and z is −radial
        p = ((radius - r[..., 2:3]) * radial + r[..., 0:1] * along - r[..., 1:2] * normal)
        b = self._at(t, p)
        return jnp.stack([b @ along, -(b @ normal), -(b @ radial)], -1)

    def _at(self, t: Scalar, p: NodeArray) -> NodeArray:
        """B [T] at geocentric positions `p` [m] at time `t` [s], in the geocentric axes."""
        lam = self.tilt_longitude + self.rotation * t
        m = -jnp.stack([jnp.sin(self.tilt) * jnp.cos(lam), jnp.sin(self.tilt) * jnp.sin(lam), jnp.cos(self.tilt)])
        distance = jnp.linalg.norm(p, axis=-1, keepdims=True)
        unit = p / distance
        return self.moment * (3.0 * jnp.sum(m * unit, -1, keepdims=True) * unit - m) / distance**3
