"""A fixed-step explicit solver for diffrax whose one step is many classical RK4 substeps.

diffrax's loop costs about 3 µs per stage on this CPU (measured: Tsit5 at constant step 20.6 µs per step of 6
stages, Heun 6.5 µs per step of 2), against ~1 µs for a bead chain's vector field. For a scene whose step is set by
stability rather than accuracy (the classic explicit lumped-mass setting of terrestrial codes), that overhead, not
the physics, decides the run time. Doing `substeps` RK4 substeps inside one diffrax step amortises it.
"""

from collections.abc import Callable
from typing import ClassVar

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp

_tree_axpy = lambda a, x, y: jax.tree_util.tree_map(lambda xi, yi: a * xi + yi, x, y)  # noqa: E731


class SubsteppedRK4(dfx.AbstractSolver):
    """Classical fourth-order Runge–Kutta with `substeps` equal substeps per diffrax step (fixed step only: use
    `diffrax.ConstantStepSize` or `StepTo`). Dense output between steps is linear, so put the save times on step
    boundaries (`simulate` does). Stable for |hλ| ≤ 2√2 on the imaginary axis, h the substep: size `substeps` for
    the stiffest scene it will run (under `vmap` or in a sweep, the stiffest sample), since nothing checks the
    step against the scene once it is built."""

    substeps: int = eqx.field(static=True, default=1)

    term_structure: ClassVar = dfx.AbstractTerm
    interpolation_cls: ClassVar[Callable[..., dfx.LocalLinearInterpolation]] = dfx.LocalLinearInterpolation

    def __check_init__(self):
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"substeps must be an integer ≥ 1; got {self.substeps!r}")

    def order(self, terms):
        return 4

    def init(self, terms, t0, t1, y0, args):
        return None

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del solver_state, made_jump
        h = (t1 - t0) / self.substeps

        def substep(i, y):
            t = t0 + i * h
            k1 = terms.vf(t, y, args)
            k2 = terms.vf(t + h / 2, _tree_axpy(h / 2, k1, y), args)
            k3 = terms.vf(t + h / 2, _tree_axpy(h / 2, k2, y), args)
            k4 = terms.vf(t + h, _tree_axpy(h, k3, y), args)
            slope = jax.tree_util.tree_map(lambda a, b, c, d: (a + 2 * b + 2 * c + d) / 6, k1, k2, k3, k4)
            return _tree_axpy(h, slope, y)

        y1 = jax.lax.fori_loop(0, self.substeps, substep, y0)
        return y1, None, dict(y0=y0, y1=y1), None, dfx.RESULTS.successful


def stable_substep(max_frequency: float, safety: float = 0.9) -> float:
    """The largest RK4 step [s] for a highest natural frequency `max_frequency` [rad/s]: 2√2/ω_max, times
    `safety`."""
    return safety * 2.0 * jnp.sqrt(2.0).item() / max_frequency
