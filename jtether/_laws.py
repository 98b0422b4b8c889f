"""Tension laws N(ε, ε̇) of a tether element: ε = ℓ/ℓ0 − 1 is the strain, ε̇ its rate [1/s], EA [N].

Every law splits into an elastic part N_el(ε), which has a potential ∫N_el dε, and a dissipative part
N − N_el, whose power (N − N_el)·ℓ̇ leaves the system (docs/references.md §2).
"""

import abc

import equinox as eqx
import jax.numpy as jnp

from ._custom_types import Array, Scalar
from ._validation import check_nonnegative, check_positive, check_real


class AbstractTensionLaw(eqx.Module):
    """A constitutive law for the axial force in a tether element."""

    @abc.abstractmethod
    def tension(self, strain: Array, strain_rate: Array, EA: Scalar) -> Array:
        """Axial force N [N] (positive in tension)."""

    @abc.abstractmethod
    def elastic_tension(self, strain: Array, EA: Scalar) -> Array:
        """The conservative part N_el(ε) [N]."""

    @abc.abstractmethod
    def elastic_energy(self, strain: Array, EA: Scalar) -> Array:
        """Strain energy per unit natural length W(ε) = ∫₀^ε N_el dε [J/m]."""

    @abc.abstractmethod
    def static_strain(self, tension: Array, EA: Scalar) -> Array:
        """The strain at which N_el(ε) equals `tension` (> 0), for static equilibria."""

    @property
    @abc.abstractmethod
    def damped(self) -> bool:
        """Whether the law dissipates energy (False: a conservative law)."""

    @property
    def damps_while_slack(self) -> bool:
        """Whether the damping force EAαε̇ acts at ε < 0 too, where there is no stiffness (then a slack mode
        decays at the rate αΩ², faster than any taut one)."""
        return False



def _taut(strain):
    return jnp.maximum(strain, 0.0)


class Hooke(AbstractTensionLaw):
    """Tension-only Hooke law N = EA·max(ε, 0) (seed §2.1: its Eq. 2.3 is cited but not printed)."""

    def tension(self, strain, strain_rate, EA):
        return EA * _taut(strain)

    def elastic_tension(self, strain, EA):
        return EA * _taut(strain)

    def elastic_energy(self, strain, EA):
        return 0.5 * EA * _taut(strain) ** 2

    def static_strain(self, tension, EA):
        return tension / EA

    damped = property(lambda self: False)


class KelvinVoigt(AbstractTensionLaw):
    """Kelvin–Voigt law acting only while taut (seed Eq. 2.19): N = EA(ε + α ε̇) for ε ≥ 0, else 0.

    As in the seed, a taut element that shortens fast enough (α ε̇ < −ε) pushes: N is not clamped at zero.
    """

    alpha: Scalar = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        check_nonnegative("tether.alpha", self.alpha)

    def tension(self, strain, strain_rate, EA):
        return jnp.where(strain >= 0.0, EA * (strain + self.alpha * strain_rate), 0.0)

    def elastic_tension(self, strain, EA):
        return EA * _taut(strain)

    def elastic_energy(self, strain, EA):
        return 0.5 * EA * _taut(strain) ** 2

    def static_strain(self, tension, EA):
        return tension / EA

    damped = property(lambda self: True)


class Dashpot(AbstractTensionLaw):
    """Elastic while taut, with a dashpot that also acts in compression (lumped-mass mooring codes, e.g.
    MoorDyn): N = EA·max(ε, 0) + EA α ε̇."""

    alpha: Scalar = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        check_nonnegative("tether.alpha", self.alpha)

    def tension(self, strain, strain_rate, EA):
        return EA * (_taut(strain) + self.alpha * strain_rate)

    def elastic_tension(self, strain, EA):
        return EA * _taut(strain)

    def elastic_energy(self, strain, EA):
        return 0.5 * EA * _taut(strain) ** 2

    def static_strain(self, tension, EA):
        return tension / EA

    damped = property(lambda self: True)
    damps_while_slack = property(lambda self: True)


class Smoothed(AbstractTensionLaw):
    """The smoothed law of seed Eqs. 2.54–2.56 (σ there is a stress, not a strain):

    N = ½EA[(ε − ε0) + √((ε − ε0)² + 4(T0/EA)²)] + EA α ε̇.

    It tends to EA(ε − ε0) when taut and to zero when slack, with a rounded knee of width ~T0/EA, and is smooth
    everywhere. At ε = ε0 the elastic part equals T0.
    """

    alpha: Scalar = eqx.field(converter=jnp.asarray)
    eps0: Scalar = eqx.field(converter=jnp.asarray)
    T0: Scalar = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        check_nonnegative("tether.alpha", self.alpha)
        check_real("tether.eps0", self.eps0, low=-0.5, high=0.5)
        check_positive("tether.T0", self.T0)

    def _elastic(self, strain, EA):
        u = strain - self.eps0
        a = 2.0 * self.T0 / EA
        return 0.5 * EA * (u + jnp.sqrt(u**2 + a**2))

    def tension(self, strain, strain_rate, EA):
        return self._elastic(strain, EA) + EA * self.alpha * strain_rate

    def elastic_tension(self, strain, EA):
        return self._elastic(strain, EA)

    def elastic_energy(self, strain, EA):
        # ∫ ½EA[u + √(u²+a²)] du = ½EA[u²/2 + (u√(u²+a²) + a² asinh(u/a))/2], taken from ε = 0.
        a = 2.0 * self.T0 / EA

        def primitive(u):
            return 0.25 * EA * (u**2 + u * jnp.sqrt(u**2 + a**2) + a**2 * jnp.arcsinh(u / a))

        return primitive(strain - self.eps0) - primitive(-self.eps0)

    def static_strain(self, tension, EA):
        # Inverse of the elastic part: with n = N/EA and τ = T0/EA, ε − ε0 = n − τ²/n.
        n = tension / EA
        tau = self.T0 / EA
        return self.eps0 + n - tau**2 / n

    damped = property(lambda self: True)
    damps_while_slack = property(lambda self: True)
