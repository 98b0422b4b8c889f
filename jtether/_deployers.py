"""Deployers: how the deployed (unstretched) length L(t) of the tether changes.

Prescribed profiles give L, L̇, L̈ as functions of time alone; positive rates deploy, negative rates retrieve.
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp

from ._custom_types import Array, Float, Scalar
from ._validation import check_positive, check_real, is_concrete


def _hold(t, start, end):
    """t held to [start, end], with unit derivative on the closed interval (jnp.clip halves it at the ends)."""
    return jnp.where(t < start, start, jnp.where(t > end, end, t))


class AbstractDeployer(eqx.Module):
    """Sets the deployed length of the tether."""

    def longest_length(self, initial_length: Scalar) -> Scalar:
        """The greatest length [m] the deployer can reach, by traced arithmetic (an upper bound where the exact
        value needs a search): the unit of a state that keeps one scale over a changing length."""
        return initial_length


class FixedLength(AbstractDeployer):
    """Station keeping: the deployed length stays the scene's `tether.length`."""


class AbstractProfile(AbstractDeployer):
    """A prescribed length profile L(t) [m], starting from the scene's `tether.length` L0 at t = 0."""

    @abc.abstractmethod
    def length(self, t: Scalar, initial_length: Scalar) -> Scalar:
        """L(t) [m]."""

    @abc.abstractmethod
    def length_range(self, initial_length: float) -> tuple[float, float]:
        """The least and greatest length [m] the profile reaches (concrete values, for capacities)."""

    def kink_times(self, initial_length: Scalar) -> Float[Array, " kinks"]:
        """Times [s] where L̇ jumps (the solve restarts there rather than stepping across the jump)."""
        return jnp.zeros(0)

    def rates(self, t: Scalar, initial_length: Scalar) -> tuple[Scalar, Scalar, Scalar]:
        """(L, L̇, L̈) at t, by forward-mode differentiation of `length`."""
        fn = lambda s: self.length(s, initial_length)  # noqa: E731
        dfn = lambda s: jax.jvp(fn, (s,), (jnp.ones_like(s),))  # noqa: E731
        (length, rate), (_, accel) = jax.jvp(dfn, (t,), (jnp.ones_like(t),))
        return length, rate, accel


class UniformRate(AbstractProfile):
    """L(t) = L0 + rate·t until `final_length` is reached, then constant.

    **Arguments:** `rate` [m/s] (≠ 0; > 0 deploys, < 0 retrieves), `final_length` [m] (> 0, beyond L0 in the
    direction of `rate`).
    """

    rate: Scalar = eqx.field(converter=jnp.asarray)
    final_length: Scalar = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        check_real("deployment.rate", self.rate)
        check_positive("deployment.final_length", self.final_length)
        if is_concrete(self.rate) and float(self.rate) == 0.0:
            raise ValueError("deployment.rate must be non-zero (m/s; > 0 deploys, < 0 retrieves)")

    def _end_time(self, initial_length):
        return (self.final_length - initial_length) / self.rate

    def length(self, t, initial_length):
        return initial_length + self.rate * _hold(t, 0.0, self._end_time(initial_length))

    def length_range(self, initial_length):
        ends = (float(initial_length), float(self.final_length))
        return min(ends), max(ends)

    def longest_length(self, initial_length):
        return jnp.maximum(initial_length, self.final_length)

    def kink_times(self, initial_length):
        return jnp.atleast_1d(self._end_time(initial_length))


class Exponential(AbstractProfile):
    """L(t) = L0·exp(κt) until `final_length` is reached, then constant (L̇/L = κ).

    **Arguments:** `kappa` [1/s] (≠ 0; > 0 deploys, < 0 retrieves), `final_length` [m] (> 0).
    """

    kappa: Scalar = eqx.field(converter=jnp.asarray)
    final_length: Scalar = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        check_real("deployment.kappa", self.kappa)
        check_positive("deployment.final_length", self.final_length)
        if is_concrete(self.kappa) and float(self.kappa) == 0.0:
            raise ValueError("deployment.kappa must be non-zero (1/s; > 0 deploys, < 0 retrieves)")

    def _end_time(self, initial_length):
        return jnp.log(self.final_length / initial_length) / self.kappa

    def length(self, t, initial_length):
        return initial_length * jnp.exp(self.kappa * _hold(t, 0.0, self._end_time(initial_length)))

    def length_range(self, initial_length):
        ends = (float(initial_length), float(self.final_length))
        return min(ends), max(ends)

    def longest_length(self, initial_length):
        return jnp.maximum(initial_length, self.final_length)

    def kink_times(self, initial_length):
        return jnp.atleast_1d(self._end_time(initial_length))


def _bezier(coefficients, tau):
    """(s, ds/dτ, d²s/dτ²) of s(τ) = Σ_k c_k B_{k,d}(τ), d ≥ 2, from one pass of de Casteljau's algorithm (stable,
    and smooth in τ at 0 and 1, where powers 0**0 are not): its last three points q and last two p give
    s' = d(p₁ − p₀) and s'' = d(d − 1)(q₂ − 2q₁ + q₀). Differentiating the pass instead (jvp of a jvp) traced ~3× the
    operations, and every solve traces this in each of its stages, events and diagnostics."""
    d = coefficients.shape[0] - 1
    c = coefficients
    while c.shape[0] > 3:
        c = (1.0 - tau) * c[:-1] + tau * c[1:]
    accel = d * (d - 1) * (c[2] - 2.0 * c[1] + c[0])
    c = (1.0 - tau) * c[:-1] + tau * c[1:]
    rate = d * (c[1] - c[0])
    return (1.0 - tau) * c[0] + tau * c[1], rate, accel


class SmoothProfile(AbstractProfile):
    """A smooth parametric profile from L0 to `final_length` over `duration` [s], for optimisation:

    L(t) = L0 + (L1 − L0)·s(t/duration),  s(τ) = Σ_k c_k B_k(τ)  (Bernstein polynomials of degree d + 3),

    with c = (0, 0, c_1 … c_d, 1, 1): L̇ = 0 at both ends, and the interior coefficients `coefficients` (in [0, 1]
    for a monotone-looking profile; any real values are accepted) are the tunable parameters. After `duration` the
    length stays L1.
    """

    duration: Scalar = eqx.field(converter=jnp.asarray)
    final_length: Scalar = eqx.field(converter=jnp.asarray)
    coefficients: Float[Array, " d"] = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        check_positive("deployment.duration", self.duration)
        check_positive("deployment.final_length", self.final_length)
        if self.coefficients.ndim != 1:
            raise ValueError("deployment.coefficients must be a 1-D array")
        if self.coefficients.size:  # none: the smoothstep c = (0, 0, 1, 1)
            check_real("deployment.coefficients", self.coefficients)

    @classmethod
    def linear_like(cls, duration, final_length, n_coefficients: int = 4) -> "SmoothProfile":
        """Coefficients spaced evenly in [0, 1]: close to a uniform rate with smooth start and stop."""
        d = n_coefficients + 3
        return cls(duration, final_length, jnp.arange(2, d - 1) / d)

    def shape(self, tau):
        """(s, ds/dτ, d²s/dτ²) at τ, held at s(0) = 0 and s(1) = 1 outside [0, 1] (derivatives as `_hold`'s)."""
        c = jnp.concatenate([jnp.zeros(2), self.coefficients, jnp.ones(2)])
        s, ds, dds = _bezier(c, _hold(tau, 0.0, 1.0))
        inside = (tau >= 0.0) & (tau <= 1.0)
        return s, jnp.where(inside, ds, 0.0), jnp.where(inside, dds, 0.0)

    def length(self, t, initial_length):
        return self.rates(t, initial_length)[0]

    def rates(self, t, initial_length):
        s, ds, dds = self.shape(t / self.duration)
        span = self.final_length - initial_length
        return initial_length + span * s, span * ds / self.duration, span * dds / self.duration**2

    def length_range(self, initial_length):
        # Sampled: a polynomial of degree ≤ ~10 has no extrema between samples 1/1000 apart worth a segment.
        taus = jnp.linspace(0.0, 1.0, 1001)
        grid = jax.vmap(lambda tau: self.length(tau * self.duration, initial_length))(taus)
        return float(grid.min()), float(grid.max())

    def longest_length(self, initial_length):
        # The Bernstein form's control polygon bounds the curve: exact for coefficients in [0, 1].
        c = jnp.concatenate([jnp.zeros(2), self.coefficients, jnp.ones(2)])
        return jnp.max(initial_length + (self.final_length - initial_length) * c)

    def kink_times(self, initial_length):
        return jnp.atleast_1d(self.duration)
