"""The bead (lumped-mass) model of seed §2.1 for a tether of fixed length."""

import equinox as eqx
import jax.numpy as jnp

from .._validation import is_concrete
from ._base import Lumping
from ._chain import AbstractChain
from ._deploying_bead import DeployingBead
from ._registry import integer_argument, register


class Bead(AbstractChain):
    """n equal segments of natural length ℓ = L/n, each segment's mass split equally between its two nodes:
    ρℓ/2 + M at the end body, ρℓ at every bead, ρℓ/2 + M_platform at a free platform (a fixed platform absorbs
    its half segment). The seed (§2.1) instead puts the whole last segment on the bead next to the deployer,
    ρ(ℓ/2 + η); both lumpings converge at second order, and the equal split keeps the chain symmetric.

    **Arguments:**

    - `n_segments`: number of segments, ≥ 1 (static: a new value compiles anew).
    """

    n_segments: int = eqx.field(static=True)

    def __check_init__(self):
        n = self.n_segments
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise ValueError(f"bead model: n_segments must be an integer ≥ 1; got {n!r}")

    @property
    def spec(self):
        return f"bead:{self.n_segments}"

    @property
    def lumping(self):
        return Lumping("beads", self.n_segments)

    def sized_for(self, scene, capacity=None):
        """Under a changing length, beads of L_max/N inserted and removed at the deployer (`DeployingBead`)."""
        if not scene.variable_length:
            return self
        if not is_concrete(scene):
            raise ValueError("under jax.grad/jit/vmap a variable-length bead model needs its padded sizes fixed "
                             "outside the transformation: pass model=jt.DeployingBead.for_scene(scene, n_segments) "
                             "built from concrete values")
        return DeployingBead.for_scene(scene, self.n_segments, capacity)

    def node_masses(self, scene):
        ell = scene.tether.length / self.n_segments
        half = 0.5 * scene.tether.density * ell
        interior = jnp.full(self.n_segments - 1, 2.0 * half)
        platform_mass = scene.platform.mass if not scene.platform.fixed else jnp.inf
        return jnp.concatenate([(scene.end_body.mass + half)[None], interior, (platform_mass + half)[None]])

    def check_scene(self, scene):
        super().check_scene(scene)
        if self.n_segments > 1 and float(scene.tether.density) <= 0:
            raise ValueError(
                f"tether.density must be > 0 for the bead model with {self.n_segments} segments (its interior "
                "beads would "
                "be massless); use the dumbbell model for a massless tether"
            )


register("bead", "bead:N", "N equal lumped-mass segments (beads of L_max/N inserted and removed under a changing "
         "length)", lambda argument, scene: Bead(integer_argument("bead:N", argument, "N")))
