"""A fixed-step explicit solver for diffrax whose one step is many classical RK4 substeps.

diffrax's loop costs about 3 µs per stage on this CPU (measured: Tsit5 at constant step 20.6 µs per step of 6
stages, Heun 6.5 µs per step of 2), against ~1 µs for a bead chain's vector field. For a scene whose step is set by
stability rather than accuracy (the classic explicit lumped-mass setting of terrestrial codes), that overhead, not
the physics, decides the run time. Doing `substeps` RK4 substeps inside one diffrax step amortises it.

The substep count is an array, not a static field, so one executable serves every scene of the same shape (a
refinement study, scenes of other stiffness). The substep loop is then a while loop, which reverse mode cannot
differentiate as such: it is equinox's checkpointed while loop (recomputation from `CHECKPOINTS` saved states,
as diffrax's own step loop) under diffrax's reverse-mode adjoints, and a plain while loop under
`diffrax.ForwardMode`, which the engine selects (`for_adjoint`). Calling `diffeqsolve` directly with these solvers
under `ForwardMode`, pass `solver.for_adjoint(adjoint)`; `DirectAdjoint` (both modes) is not supported.
"""

import dataclasses
from collections.abc import Callable
from typing import ClassVar, Literal

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Int

from ._validation import is_concrete

_tree_axpy = lambda a, x, y: jax.tree_util.tree_map(lambda xi, yi: a * xi + yi, x, y)  # noqa: E731

# States kept by the checkpointed substep loop under reverse mode: memory of this many states per diffrax step,
# for O(n log n) recomputation of n substeps.
CHECKPOINTS = 32


def _substep_count(substeps) -> Int[Array, ""]:
    """`substeps` as an integer array: an integer ≥ 1, checked now if concrete and when the run reaches it if
    traced."""
    if is_concrete(substeps):
        value = np.asarray(substeps)
        if value.shape != () or value.dtype.kind not in "iu" or value < 1:
            raise ValueError(f"substeps must be an integer ≥ 1; got {substeps!r}")
        return jnp.asarray(substeps, dtype=int)
    if not jnp.issubdtype(jnp.result_type(substeps), jnp.integer):
        raise ValueError(f"substeps must be an integer ≥ 1; got a traced {jnp.result_type(substeps)}")
    return eqx.error_if(jnp.asarray(substeps, dtype=int), substeps < 1, "substeps must be an integer ≥ 1")


def _substep_loop(substep, substeps, init, loop):
    """`init` after `substeps` applications of `substep(i, carry)` (i = 0, 1, …)."""
    def body(carry):
        i, value = carry
        return i + 1, substep(i, value)

    counter = jnp.zeros((), substeps.dtype)
    checkpoints = CHECKPOINTS if loop == "checkpointed" else None
    return eqx.internal.while_loop(lambda carry: carry[0] < substeps, body, (counter, init), kind=loop,
                                   checkpoints=checkpoints)[1]


class _SubsteppedSolver(dfx.AbstractSolver):
    """What the substepped solvers share: the substep count and the loop kind the adjoint needs."""

    substeps: eqx.AbstractVar[Int[Array, ""]]
    loop: eqx.AbstractVar[Literal["checkpointed", "lax"]]

    def __check_init__(self):
        if self.loop not in ("checkpointed", "lax"):
            raise ValueError(f"loop must be 'checkpointed' or 'lax'; got {self.loop!r}")

    @staticmethod
    def error_estimate(solver_state):
        """The run's error estimate so far (in units of the state's first leaf: rk4's largest local estimate, the
        leapfrog's sum of them), from the solver state at the run's end."""
        return solver_state

    def for_adjoint(self, adjoint):
        """This solver with the substep loop that `adjoint` can differentiate: plain under `diffrax.ForwardMode`,
        checkpointed otherwise (reverse mode; not forward mode, so not `diffrax.DirectAdjoint`'s jvp)."""
        loop = "lax" if isinstance(adjoint, dfx.ForwardMode) else "checkpointed"
        return self if loop == self.loop else dataclasses.replace(self, loop=loop)


def split_drift_state(y, solver: str):
    """(q, rest) of a state tuple (q, *rest) whose dq/dt is the model's drift of the rest, or a `ValueError` naming
    `solver`, which needs that split."""
    if not isinstance(y, tuple) or len(y) < 2:
        raise ValueError(f"{solver} needs a state tuple (q, *rest) with q the drift part; got {type(y).__name__}")
    return y[0], y[1:]


def _first_leaf(tree):
    return jax.tree_util.tree_leaves(tree)[0]


class SubsteppedRK4(_SubsteppedSolver):
    """Classical fourth-order Runge–Kutta with `substeps` equal substeps per diffrax step (fixed step only: use
    `diffrax.ConstantStepSize` or `StepTo`). Dense output between steps is linear, so put the save times on step
    boundaries (`simulate` does). Stable for |hλ| ≤ 2√2 on the imaginary axis, h the substep: size `substeps` for
    the stiffest scene it will run (under `vmap` or in a sweep, the stiffest sample), since nothing checks the
    step against the scene once it is built.

    The solver state is the largest local error estimate met so far, max |h(k₄ − k₅)/6| over the first leaf of
    the state (the positions, in tether lengths, of the chain models), k₅ = f(t + h, y₁) being the next
    substep's k₁: the difference from the embedded third-order solution y + h(k₁ + 2k₂ + 2k₃ + k₅)/6, at no extra
    evaluation but one a diffrax step. Where the step is set by stability it reads the fast modes the step
    cannot resolve (at h·Ω ≈ 2.5 RK4 gets their phase wrong by their whole amplitude within a few substeps), and
    the slow motion's part, (hω)⁴ of it, is negligible; `simulate` reports it (`stats['error_estimate']`) and
    the automatic choice falls back to an adaptive solver where it exceeds a fraction of the tolerance
    (`RK4_ESTIMATE_LIMIT`: it is a local estimate of a global error)."""

    substeps: Int[Array, ""] = eqx.field(converter=_substep_count, default=1)
    loop: Literal["checkpointed", "lax"] = eqx.field(static=True, default="checkpointed")

    term_structure: ClassVar = dfx.AbstractTerm
    interpolation_cls: ClassVar[Callable[..., dfx.LocalLinearInterpolation]] = dfx.LocalLinearInterpolation

    def order(self, terms):
        return 4

    def init(self, terms, t0, t1, y0, args):
        return jnp.zeros((), jnp.result_type(_first_leaf(y0)))

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del made_jump
        h = (t1 - t0) / self.substeps

        def substep(i, carry):
            y, k1, worst = carry
            t = t0 + i * h
            k2 = terms.vf(t + h / 2, _tree_axpy(h / 2, k1, y), args)
            k3 = terms.vf(t + h / 2, _tree_axpy(h / 2, k2, y), args)
            k4 = terms.vf(t + h, _tree_axpy(h, k3, y), args)
            slope = jax.tree_util.tree_map(lambda a, b, c, d: (a + 2 * b + 2 * c + d) / 6, k1, k2, k3, k4)
            y1 = _tree_axpy(h, slope, y)
            k5 = terms.vf(t + h, y1, args)
            estimate = jnp.max(jnp.abs(h / 6 * (_first_leaf(k4) - _first_leaf(k5))))
            return y1, k5, jnp.maximum(worst, estimate)

        init = (y0, terms.vf(t0, y0, args), solver_state)
        y1, _, worst = _substep_loop(substep, self.substeps, init, self.loop)
        return y1, None, dict(y0=y0, y1=y1), worst, dfx.RESULTS.successful


def stable_substep(max_frequency: float, safety: float = 0.9) -> float:
    """The largest RK4 step [s] for a highest natural frequency `max_frequency` [rad/s]: 2√2/ω_max, times
    `safety`."""
    return safety * 2.0 * jnp.sqrt(2.0).item() / max_frequency


class SubsteppedLeapfrog(_SubsteppedSolver):
    """Kick–drift–kick leapfrog (velocity Verlet) with `substeps` equal substeps per diffrax step, for states
    `y = (q, *rest)` whose rate dq/dt = `drift(rest, args)` depends on the rest (velocities, accumulators) only,
    and ∂(dq/dt)/∂rest is linear (fixed step only: `StepTo` or `ConstantStepSize`; linear dense output).

    Velocity-dependent forces (Coriolis 2ω×v, Kelvin–Voigt damping EAα·ε̇) make velocity Verlet's last kick
    implicit. This is its explicit form with one new vector-field evaluation per substep (Groot & Warren 1997,
    "modified velocity Verlet", with λ = `predictor`): from the carried rate g = f_rest(q, rest),

        rest½ = rest + h/2·g;  q' = q + h·drift(rest½);  g' = f_rest(q', rest + λh·g);  rest' = rest½ + h/2·g'

    and g' is carried to the next substep (first same as last). λ = 1 evaluates the forces at an Euler predictor of
    the new velocities, wrong by O(h²), so the method is second order for any ∂g/∂rest; λ = ½ (the plain staggered
    leapfrog) is first order in the velocity-dependent terms. Stability: h·ω < 2 undamped; a damped top mode
    (s² + cs + ω² = 0) lowers it, to h·ω < 1.11 at c/ω = 0.62 (λ = 1) — `leapfrog_substep` computes the bound.
    The carried rate is recomputed at the start of a diffrax step after a jump.

    The solver state is (the carried rate, the error estimate so far): the sum over the substeps of
    max |h²/6·drift(g' − g)| over the positions, each term the local position error of the central-difference
    scheme (Newmark's β = 0, γ = ½) from a linear variation of the acceleration over the substep (Zienkiewicz &
    Xie 1991; jt.Newmark's estimate at β = 0), at no extra evaluation. The sum, not the largest term: the
    leapfrog damps no mode, so the phase errors of an oscillation that rings through the run add up coherently
    (an undamped line in orbit: its largest local term 8.4e-13 of L, its error 3.7e-8 over 354 000 substeps,
    under their sum 3e-7). It reads the fast modes a stability-bound step cannot resolve, and the ringing of the
    low axial modes; `simulate` reports it and the automatic choice falls back to an adaptive solver where it
    exceeds the tolerance."""

    drift: Callable = eqx.field(static=True)
    substeps: Int[Array, ""] = eqx.field(converter=_substep_count, default=1)
    predictor: float = eqx.field(static=True, default=1.0)
    loop: Literal["checkpointed", "lax"] = eqx.field(static=True, default="checkpointed")

    term_structure: ClassVar = dfx.AbstractTerm
    interpolation_cls: ClassVar[Callable[..., dfx.LocalLinearInterpolation]] = dfx.LocalLinearInterpolation

    def __check_init__(self):
        if not callable(self.drift):
            raise ValueError(f"drift must be a function (rest, args) -> dq/dt; got {self.drift!r}")
        if not 0.0 <= float(self.predictor) <= 1.0:
            raise ValueError(f"predictor must lie in [0, 1]; got {self.predictor!r}")

    def order(self, terms):
        return 2 if self.predictor == 1.0 else 1

    @staticmethod
    def _split(y):
        return split_drift_state(y, "SubsteppedLeapfrog")

    def init(self, terms, t0, t1, y0, args):
        self._split(y0)
        return terms.vf(t0, y0, args)[1:], jnp.zeros((), jnp.result_type(_first_leaf(y0)))

    @staticmethod
    def error_estimate(solver_state):
        return solver_state[1]

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        h = (t1 - t0) / self.substeps
        carried, total = solver_state
        g0 = jax.lax.cond(made_jump, lambda: terms.vf(t0, y0, args)[1:], lambda: carried)
        lam = self.predictor

        def substep(i, carry):
            (q, rest), g, total = carry
            t = t0 + i * h
            rest_half = _tree_axpy(h / 2, g, rest)
            q1 = _tree_axpy(h, self.drift(rest_half, args), q)
            rest_pred = _tree_axpy(lam * h, g, rest)
            g1 = terms.vf(t + h, (q1, *rest_pred), args)[1:]
            change = self.drift(jax.tree_util.tree_map(jnp.subtract, g1, g), args)
            estimate = jnp.max(jnp.abs(h**2 / 6 * _first_leaf(change)))
            return (q1, _tree_axpy(h / 2, g1, rest_half)), g1, total + estimate

        (q1, rest1), g1, total = _substep_loop(substep, self.substeps, (self._split(y0), g0, total), self.loop)
        y1 = (q1, *rest1)
        return y1, None, dict(y0=y0, y1=y1), (g1, total), dfx.RESULTS.successful


def leapfrog_amplification(h_omega: float, damping: float = 0.0, predictor: float = 1.0) -> float:
    """Spectral radius of one `SubsteppedLeapfrog` substep on x'' + c x' + ω² x = 0, state (x, v, carried force),
    at h·ω = `h_omega` and c/ω = `damping`."""
    h, c, lam = float(h_omega), float(damping), float(predictor)
    m = np.zeros((3, 3))
    for j, (x, v, f) in enumerate(np.eye(3)):
        v_half = v + h / 2 * f
        x1 = x + h * v_half
        f1 = -x1 - c * (v + lam * h * f)
        m[:, j] = (x1, v_half + h / 2 * f1, f1)
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def leapfrog_substep(max_frequency: float, damping: float = 0.0, safety: float = 0.9, predictor: float = 1.0):
    """The largest `SubsteppedLeapfrog` step [s] for a top mode s² + cs + ω² = 0 with ω = `max_frequency`
    [rad/s] and c/ω = `damping` (Kelvin–Voigt: αω), times `safety`: the h·ω where the substep's amplification
    (`leapfrog_amplification`) first exceeds 1, found by bisection below the undamped bound 2."""
    lo, hi = 0.0, 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if leapfrog_amplification(mid, damping, predictor) <= 1.0 + 1e-12 else (lo, mid)
    return safety * lo / float(max_frequency)
