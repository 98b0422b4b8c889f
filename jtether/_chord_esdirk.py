"""The implicit Kvaerno solvers on as few factorisations as converge: Kværnø's ESDIRK tableaus (diffrax's
`Kvaerno3` and `Kvaerno5` data) with every stage solved by simplified Newton (chord) iterations on a stage matrix
I − γ·h·J that is kept while it works.

Why not diffrax's own Kvaerno solvers: each stage there is an optimistix root find, and jtether's `StageNewton`
(jtether/_newton.py) recomputes the Jacobian and its factorisation at every Newton iteration. On S4a run for 20 s
(bead:20, 121 states, rtol 1e-8: 7 484 steps) a step cost 1.7–2.1 ms that way and 1.3 ms with optimistix's chord
(one Jacobian a step), against 0.17 ms for the structured assembly and factorisation and 15 µs a solve when timed
alone: the rest is the per-stage root-find machinery (docs/benchmark.md, "Implicit steps in O(N)"). Here a stage
is a plain while loop of residual evaluations and solves.

An ESDIRK's implicit stages share the diagonal γ, so one factorisation serves all of them. Stage i solves for its
increment k_i = h·f(t0 + c_i h, z_i + γ k_i), z_i = y0 + Σ_{j<i} a_ij k_j, from the tableau's predictor, by

    k ← k − M⁻¹ (k − h·f(t_i, z_i + γ k)),    M = I − γ·h·J,

and stops when the update's share of the stage value, γ·Δk, is below `STAGE_TOLERANCE` of the step-size
controller's tolerance (atol + rtol·|y|, in its norm): the test in the units of the state, so that it can be met at
any tolerance a float64 run asks (jtether/_newton.py says why a residual test cannot). A stage that has not
converged in `root_find_max_steps` iterations, or turns non-finite, fails the step: its error estimate is then
infinite, so an adaptive controller rejects it and shrinks the step (Hairer & Wanner, Solving ODEs II, §IV.8).

Which J: the last one made, carried from step to step, while the step size stays within `REFRESH_RATIO` of the
one it was made for and no stage needed more than `STALE_ITERATIONS` iterations on it; else one at the step's
start (t0, y0). An iteration that contracts the update by less than `REFRESH_CONTRACTION`, or whose contraction
forecasts more than `PROJECTED_ITERATIONS` further iterations, makes one
at the current stage value (a Newton step). (Why: `_stage`.)

Gradients, forward mode: each stage's root is differentiated by the implicit function theorem
(`jax.lax.custom_root`), with a dense solve of the exact stage matrix I − γ·h·J(t_i, z_i + γ k_i), so a gradient
does not depend on the chord matrix or on the iterations taken; the iterations themselves see no tangents.
Reverse mode is refused (`REVERSE_MODE_REFUSAL`): diffrax's backward pass recomputes the steps from checkpoints,
and a gradient is right only if the recomputation takes the forward pass's steps. It does not here. Measured on
the bead:3 retrieval of tests/test_gradients_tight.py (100 s, rtol 1e-9): one vector-field evaluation inside a
scan rounds differently in 3 of its 20 entries when the program is a VJP; the stiff field amplifies such ulps to
1e-12 of a stage increment, and the chord iterations' error (up to `STAGE_TOLERANCE` of the tolerance, in the
error estimate) to per cent of the error estimate when it is small, so a recomputation rejects other steps (the
forward pass rejected steps 6, 8, 14, 20, 22, …, 48; recomputations 25 for 22, or 51 for 48) and the cotangents
follow another step sequence: 1.2e-4 relative error with 2 checkpoints, 8e-9 with diffrax's default for 8 192
steps, 1e-9 with a checkpoint at every step (no recomputation). Tighter stage iterations (1e-3 of the tolerance)
left 3.1e-5. diffrax's Kvaerno5 with Newton stages recomputed the same steps (4e-14 with 2 checkpoints), and is
what `solver="kvaerno5"` runs under a transformation."""

from collections.abc import Callable
from typing import ClassVar

import diffrax as dfx
import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.flatten_util
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import lineax as lx
import numpy as np
from jaxtyping import PyTree

# The stage iterations stop when γ·|Δk| is below this fraction of the step's tolerance (scaled as the controller
# scales the error estimate): the stages' error then stays a tenth of what the step is allowed.
STAGE_TOLERANCE = 0.1
# A factorisation is reused while the step is within this ratio of the one it was made for, and while no stage
# needs more than STALE_ITERATIONS iterations on it.
REFRESH_RATIO = 1.25
STALE_ITERATIONS = 3
# Stage iterations whose update shrinks by less than this factor, or that would need more than PROJECTED_ITERATIONS
# further iterations at their contraction, refactorise at the current stage value.
REFRESH_CONTRACTION = 0.5
PROJECTED_ITERATIONS = 3


REVERSE_MODE_REFUSAL = (
    "reverse-mode differentiation through the chord Kvaerno solvers is refused: diffrax's backward pass recomputes "
    "the steps from checkpoints, the recomputation rounds differently (XLA compiles the vector field anew under "
    "the VJP), the chord stages' iteration errors and with them the error estimates change, some steps are accepted "
    "in one pass and rejected in the other, and the cotangents are carried along another sequence of steps "
    "(measured: 3.5e-5 to 1.2e-4 relative gradient errors on a bead:3 retrieval, docs/benchmark.md). Use "
    "solver='kvaerno5' (jtether runs diffrax's Newton Kvaerno5 under a transformation), diffrax.Kvaerno5(), or "
    "forward mode (adjoint=diffrax.ForwardMode() with jax.jvp / jax.jacfwd), which these solvers support")


class NewtonTolerances(eqx.Module):
    """The tolerances of the stage iterations; diffrax fills them from the adaptive step-size controller."""

    rtol: float
    atol: float
    norm: Callable[[PyTree], jax.Array]


class _DenseFactors(eqx.Module):
    lu: jax.Array
    pivots: jax.Array

    def solve(self, vector):
        flat, unravel = jax.flatten_util.ravel_pytree(vector)
        return unravel(jsl.lu_solve((self.lu, self.pivots), flat))


class _LineaxFactors(eqx.Module):
    solver: lx.AbstractLinearSolver = eqx.field(static=True)
    state: PyTree

    def solve(self, vector):
        return self.solver.compute(self.state, vector, {})[0]


def _dense_matrix(linear_map, like):
    """The matrix of `linear_map` on states shaped like `like` (flattened), and the unravelling of a flat vector."""
    flat, unravel = jax.flatten_util.ravel_pytree(like)
    matrix = jax.vmap(lambda e: jax.flatten_util.ravel_pytree(linear_map(unravel(e)))[0], out_axes=1)(
        jnp.eye(flat.size, dtype=flat.dtype))
    return matrix, unravel


def _factorise(matvec, y, linear_solver):
    """The factors of the linear map `matvec` on states shaped like `y`: dense LU of its matrix (linear_solver
    None), else the lineax solver's own factorisation."""
    if linear_solver is None:
        return _DenseFactors(*jsl.lu_factor(_dense_matrix(matvec, y)[0]))
    operator = lx.FunctionLinearOperator(matvec, jax.eval_shape(lambda: y))
    return _LineaxFactors(linear_solver, linear_solver.init(operator, {}))


def _exact_tangent_solve(linear_map, vector):
    """Solve linear_map(x) = vector densely (the stage matrix at the root, for the implicit derivative)."""
    matrix, unravel = _dense_matrix(linear_map, vector)
    return unravel(jnp.linalg.solve(matrix, jax.flatten_util.ravel_pytree(vector)[0]))


def _without_gradient(tree):
    """`tree` with its array leaves under stop_gradient."""
    dynamic, static = eqx.partition(tree, eqx.is_array)
    return eqx.combine(jax.lax.stop_gradient(dynamic), static)


def _stage_matrices(tableau: dfx.ButcherTableau):
    """The tableau as full (stages × stages) lower-triangular arrays: the stage coefficients a_ij, the predictor's
    and the nodes c_i, stage 0 the explicit one."""
    stages = len(tableau.a_lower) + 1
    a, predictor = np.zeros((stages, stages)), np.zeros((stages, stages))
    for i, (row, guess) in enumerate(zip(tableau.a_lower, tableau.a_predictor), start=1):
        a[i, :i], predictor[i, :i] = row, guess
    return a, predictor, np.concatenate([[0.0], tableau.c])


def _weighted(weights, ks):
    """Σ_j weights[j]·ks[j] over the leading (stage) axis of every leaf."""
    return jax.tree_util.tree_map(lambda k: jnp.tensordot(weights, k, axes=1), ks)


class AbstractChordESDIRK(dfx.AbstractImplicitSolver, dfx.AbstractAdaptiveSolver):
    """An ESDIRK method (explicit first stage, one diagonal γ, stiffly accurate) whose stages are solved by chord
    iterations on one factorisation a step (module docstring).

    - `linear_solver`: a lineax solver for the stage matrix (e.g. jtether's structured block solve), or None for
      a dense LU.
    - `differentiable`: False where the run is never differentiated (concrete runs): the stages then skip the
      implicit-derivative rule, whose trace is a dense Jacobian a stage."""

    tableau: eqx.AbstractClassVar[dfx.ButcherTableau]
    method_order: eqx.AbstractClassVar[int]
    linear_solver: lx.AbstractLinearSolver | None = None
    differentiable: bool = eqx.field(default=True, static=True)
    root_finder: NewtonTolerances = dfx.with_stepsize_controller_tols(NewtonTolerances)()
    root_find_max_steps: int = 20

    term_structure: ClassVar = dfx.AbstractTerm
    interpolation_cls: ClassVar = dfx.ThirdOrderHermitePolynomialInterpolation.from_k

    def __check_init__(self):
        if not isinstance(self.root_find_max_steps, int) or self.root_find_max_steps < 1:
            raise ValueError(f"root_find_max_steps must be a positive integer (the stage iterations allowed); got "
                             f"{self.root_find_max_steps!r}")
        tableau = self.tableau
        gamma = tableau.a_diagonal[1]
        if tableau.a_diagonal[0] != 0 or np.any(tableau.a_diagonal[1:] != gamma):
            raise ValueError("the chord ESDIRK needs an explicit first stage and one diagonal coefficient")
        if not np.allclose(tableau.b_sol, np.append(tableau.a_lower[-1], gamma)):
            raise ValueError("the chord ESDIRK needs a stiffly accurate tableau (the solution is the last stage)")

    def order(self, terms):
        return self.method_order

    def init(self, terms, t0, t1, y0, args):
        # A placeholder of the factors' shape, marked stale: the first step factorises (one copy of that code).
        increment = lambda t, y: terms.vf_prod(t, y, args, terms.contr(t0, t1))  # noqa: E731
        shape = jax.eval_shape(lambda: self._factors_at(increment, t0, y0))
        factors = jax.tree_util.tree_map(lambda x: jnp.zeros(x.shape, x.dtype), shape)
        return factors, t1 - t0, jnp.array(True)

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

    def _factors_at(self, increment, t, y):
        """The factorisation of I − γ·∂k/∂y at (t, y) for the step's increment k = increment(t, y) = h·f(t, y)
        (outside differentiation: only the iterations use it)."""
        gamma = float(self.tableau.a_diagonal[1])
        _, jvp = jax.linearize(lambda x: increment(t, x), jax.lax.stop_gradient(y))
        return jax.lax.stop_gradient(_factorise(
            lambda v: jax.tree_util.tree_map(lambda a, b: a - gamma * b, v, jvp(v)), y, self.linear_solver))

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        tableau = self.tableau
        gamma = float(tableau.a_diagonal[1])
        a, predictor, c = _stage_matrices(tableau)
        control = terms.contr(t0, t1)
        dt = t1 - t0

        def increment(t, y):
            return terms.vf_prod(t, y, args, control)

        # What the iterations see: the same map with its parameters outside differentiation, so that forward mode
        # carries no tangent through them (custom_root gives the root's).
        fixed_terms, fixed_args, fixed_control = _without_gradient((terms, args, control))

        def fixed_increment(t, y):
            return fixed_terms.vf_prod(jax.lax.stop_gradient(t), y, fixed_args, fixed_control)

        # The last factorisation serves while the step stays within REFRESH_RATIO of the step it was made for
        # (the iterations' contraction on the stiff modes is then |1 − h/h_factored| ≤ 0.25) and its iterations
        # converged quickly; otherwise it is made afresh at the step's start (t0, y0). A step that fails
        # is rejected and retried at a fifth of its size, which refreshes it. (Every factorisation is made inside
        # the stage iterations, at a stage value: one copy of its code.)
        factors, factored_dt, stale = solver_state
        ratio = dt / factored_dt
        refresh = stale | made_jump | (ratio > REFRESH_RATIO) | (ratio < 1 / REFRESH_RATIO)

        k0 = increment(t0, y0)  # the explicit first stage
        ks = jax.tree_util.tree_map(lambda k: jnp.zeros((len(c),) + k.shape, k.dtype).at[0].set(k), k0)

        def stage(carry, stage_index):
            ks, factors, refreshed, converged, most_iterations = carry
            z = jax.tree_util.tree_map(jnp.add, y0, _weighted(jnp.asarray(a)[stage_index], ks))
            guess = _weighted(jnp.asarray(predictor)[stage_index], ks)
            c_i = jnp.asarray(c)[stage_index]
            t_stage = jnp.where(c_i == 1, t1, t0 + c_i * dt)
            first = refresh & (stage_index == 1)
            k, ok, iterations, factors, slow = self._stage(increment, fixed_increment, t_stage, z, guess, gamma,
                                                           factors, first, (t0, y0))
            ks = jax.tree_util.tree_map(lambda s, x: s.at[stage_index].set(x), ks, k)
            carry = ks, factors, refreshed | first | slow, converged & ok, jnp.maximum(most_iterations, iterations)
            return carry, None

        (ks, factors, refreshed, converged, most_iterations), _ = jax.lax.scan(
            stage, (ks, factors, jnp.array(False), jnp.array(True), jnp.array(0)), jnp.arange(1, len(c)))
        last = jax.tree_util.tree_map(lambda k: k[-1], ks)
        y1 = jax.tree_util.tree_map(lambda y, s, k: y + s + gamma * k, y0, _weighted(jnp.asarray(a)[-1], ks), last)
        y_error = _weighted(jnp.asarray(tableau.b_error), ks)
        y_error = jax.tree_util.tree_map(lambda e: jnp.where(converged, e, jnp.inf), y_error)
        dense_info = dict(y0=y0, y1=y1, k=jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), k0, last))
        y1, dense_info = eqxi.nondifferentiable_backward((y1, dense_info), msg=REVERSE_MODE_REFUSAL)
        result = dfx.RESULTS.where(converged, dfx.RESULTS.successful, dfx.RESULTS.nonlinear_max_steps_reached)
        state = (factors, jnp.where(refreshed, dt, factored_dt), most_iterations > STALE_ITERATIONS)
        return y1, y_error, dense_info, state, result

    def _stage(self, increment, fixed_increment, t, z, guess, gamma, factors, first, start):
        """The stage increment k = increment(t, z + γk) from `guess`, whether its iterations converged, how many
        they took, the factors they ended with, and whether they had to refactorise for slow convergence;
        `first`: refactorise at `start` (the step's (t0, y0)) before the first iteration; `fixed_increment`: the
        same map as `increment` outside differentiation, which the iterations use. (There rather than at
        the stage's predictor: on hermite:2's deployment from 100 m, rtol 1e-4, 419 steps against 1 135.)

        Iterations that contract by less than REFRESH_CONTRACTION refactorise at the current stage value (a
        Newton step): the chord matrix of the step's start misses how a taut line's stiff axial direction turns
        over a long step (its rotation δθ mixes the axial stiffness EA/ℓ, 1/ε times the transverse T/ℓ, into
        the transverse rows). Measured on S1-stiff (bead:10, rtol 1e-6): without it, steps grew to ~20 s and
        failed there, 1 168 steps (287 rejected) against 307 for a Newton solve of every stage. Iterations whose
        contraction θ forecasts more than PROJECTED_ITERATIONS further ones do too (Hairer & Wanner's forecast,
        θ^j·size/(1 − θ) below the tolerance): on S2-taut (hermite:4 from 100 m, rtol 1e-6) the chord contracted
        by 0.45 from a start 240 times the tolerance, 7.5 iterations a stage, so stages failed and steps were
        rejected (451 steps, 99 rejected, 6 942 factorisations, 20 423 iterations); with the forecast 172 steps,
        23 rejected, 3 854 and 7 258. Elsewhere it costs a few per cent more factorisations (S3-taut +8 %, S4a's
        bead:20 +14 %, S1-stiff +2 %) for 0.3–3.5 % fewer iterations."""
        max_steps = self.root_find_max_steps
        tolerances = self.root_finder

        def residual(k, z, increment):
            stage_value = jax.tree_util.tree_map(lambda a, b: a + gamma * b, z, k)
            return jax.tree_util.tree_map(jnp.subtract, k, increment(t, stage_value))

        def size_of(k, delta, z):
            scale = jax.tree_util.tree_map(lambda a, b: tolerances.atol + tolerances.rtol * jnp.abs(a + gamma * b),
                                           z, k)
            return tolerances.norm(jax.tree_util.tree_map(lambda d, s: gamma * d / s, delta, scale))

        def cond(carry):
            _, size, iterations, _, _, _ = carry
            # (NaN and inf fail the comparisons: a non-finite update stops the iterations, unconverged.)
            return (iterations == 0) | ((iterations < max_steps) & (size >= STAGE_TOLERANCE) & (size < jnp.inf))

        def body(carry):
            k, previous_size, iterations, factors, pending, any_slow = carry

            def refactorise():
                at_start = iterations == 0
                point = jax.tree_util.tree_map(lambda a, b, c: jnp.where(at_start, a, b + gamma * c), start[1],
                                               z_fixed, k)
                return self._factors_at(fixed_increment, jnp.where(at_start, start[0], t), point)

            factors = jax.lax.cond(pending, refactorise, lambda: factors)
            delta = factors.solve(residual(k, z_fixed, fixed_increment))
            k = jax.tree_util.tree_map(jnp.subtract, k, delta)
            size = size_of(k, delta, z_fixed)
            # At this contraction θ the iterations still need log(STAGE_TOLERANCE (1 − θ)/size)/log θ more
            # (Hairer & Wanner's forecast): too many, and a Newton step at the current value pays.
            rate = size / previous_size
            remaining = jnp.log(STAGE_TOLERANCE * (1.0 - rate) / size) / jnp.log(rate)
            slow = (((rate > REFRESH_CONTRACTION) | (remaining > PROJECTED_ITERATIONS)) & (size >= STAGE_TOLERANCE)
                    & (size < jnp.inf))
            return k, size, iterations + 1, factors, slow, any_slow | slow

        z_fixed = jax.lax.stop_gradient(z)
        root, size, iterations, factors, _, slow = jax.lax.while_loop(cond, body, (
            jax.lax.stop_gradient(guess), jnp.array(jnp.inf, dtype=float), jnp.array(0), factors, first,
            jnp.array(False)))
        if self.differentiable:
            # The iterations run outside differentiation; the root's derivative comes from the implicit function
            # theorem at the root they found (custom_root, whose solve returns that root).
            root = jax.lax.custom_root(lambda k: residual(k, z, increment), guess, lambda _, __: root,
                                       _exact_tangent_solve)
        return root, size < STAGE_TOLERANCE, iterations, factors, slow


class ChordKvaerno5(AbstractChordESDIRK):
    """Kværnø's fifth-order ESDIRK (diffrax's `Kvaerno5` tableau, its embedded fourth-order error estimate and
    third-order Hermite dense output), stages solved by chord iterations on one factorisation a step."""

    tableau: ClassVar[dfx.ButcherTableau] = dfx.Kvaerno5.tableau
    method_order: ClassVar[int] = 5


class ChordKvaerno3(AbstractChordESDIRK):
    """Kværnø's third-order ESDIRK (diffrax's `Kvaerno3` tableau), stages solved as `ChordKvaerno5`'s."""

    tableau: ClassVar[dfx.ButcherTableau] = dfx.Kvaerno3.tableau
    method_order: ClassVar[int] = 3
