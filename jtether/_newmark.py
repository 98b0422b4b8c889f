"""Newmark's method with a Newton–Raphson solve of each step (seed §2.5, Eqs. 2.99–2.103) as an adaptive diffrax
solver, for states y = (q, p, *rest) whose rate dq/dt = drift((p, *rest)) is a linear function of the rest.

With g the rates of the rest (p's rate is the scaled acceleration), one step from t₀ to t₁ = t₀ + h solves for
g₁ = F_rest(t₁, y₁(g₁)) (as the increment h·g₁, in the state's units), where

    rest₁ = rest₀ + h [(1 − γ) g₀ + γ g₁],
    q₁    = q₀ + h drift(rest₀) + h² drift((½ − β) g₀ + β g₁),

(the seed's 2.99 with Û the positions, its rates the drift of the rest) by Newton's method from the predictor
g₁ = g₀ (2.99's Ü⁽⁰⁾(t + h) = Ü(t)). The Newton matrix ∂/∂g₁ of the residual is the seed's 2.102,
I − ∂F/∂rest·hγ − ∂F/∂q·h²β·D (D the drift), taken by forward-mode differentiation. γ = ½, β = ¼ (average
acceleration, the default) is second order and, on a linear undamped system, conserves energy: it damps no mode,
resolved or not. γ > ½ damps the high modes and is first order.

**Error estimate.** The local error of the positions, from a linear variation of the acceleration over the step
(Zienkiewicz & Xie 1991): e_q = h²(β − 1/6) D(g₁ − g₀), O(h³) as the local error of a second-order method. The
velocities' error under γ = ½ is of the next order and not estimated (the rest's entries of the estimate are 0):
the step-size controller holds the positions to its tolerances. Dense output is the cubic Hermite interpolant of
the step's end values and rates.

**Residual.** By default each Newton iteration evaluates the vector field: the residual is k − h·F_rest(t₁, y₁(k)),
k = h·g₁. A model whose accelerations solve a mass matrix (the Galerkin models: q̈ = M⁻¹F) has a dense F_rest, and
so a dense Newton matrix, though M and F couple only neighbouring elements. Given `rates_residual` E(t, y, g), zero
where g = F_rest(t, y) (the mass form M·g − F and the rates that read g), the residual is h·E(t₁, y₁(k), k/h): the
same root, and a Newton matrix M + hγ·C + h²β·K·D that keeps the elements' band (M, C, K the mass, damping and
stiffness), so that the structured solve of jtether/_block_solve.py applies.

The Newton solve is the implicit solvers' `StageNewton` (stopping on the size of its update at the step-size
controller's tolerances); under `jax.grad` optimistix differentiates its root by the implicit function theorem."""

from collections.abc import Callable
from typing import ClassVar

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import optimistix as optx

from ._newton import StageNewton
from ._solvers import split_drift_state

_tree_combine = lambda a, x, b, y: jax.tree_util.tree_map(lambda xi, yi: a * xi + b * yi, x, y)  # noqa: E731


class Newmark(dfx.AbstractImplicitSolver, dfx.AbstractAdaptiveSolver):
    """Newmark (γ, β) with Newton–Raphson steps (see the module docstring).

    **Arguments:**

    - `drift`: (rest, args) → dq/dt, linear and homogeneous in the rest (the models' `drift` hook).
    - `gamma`, `beta`: Newmark's parameters, γ ≥ ½ and β ≥ ¼(γ + ½)² for unconditional stability of the linear
      undamped system (default ½ and ¼, average acceleration; static).
    - `rates_residual`: (t, y, g, args) → E, zero where g are the rates of the rest (see the module docstring);
      None (the default): g − F_rest(t, y), by the vector field.
    - `root_finder`: the Newton solve (default `StageNewton` at the step-size controller's tolerances).
    - `root_find_max_steps`: Newton iterations a step may take before it is rejected (default 10).
    """

    drift: Callable = eqx.field(static=True)
    gamma: float = eqx.field(static=True, default=0.5)
    beta: float = eqx.field(static=True, default=0.25)
    rates_residual: Callable | None = eqx.field(static=True, default=None)
    root_finder: optx.AbstractRootFinder = dfx.with_stepsize_controller_tols(StageNewton)(
        linear_solver=lx.AutoLinearSolver(well_posed=None))
    root_find_max_steps: int = eqx.field(static=True, default=10)

    term_structure: ClassVar = dfx.AbstractTerm
    interpolation_cls: ClassVar[Callable[..., dfx.ThirdOrderHermitePolynomialInterpolation]] = (
        dfx.ThirdOrderHermitePolynomialInterpolation)

    def __check_init__(self):
        if not callable(self.drift):
            raise ValueError(f"drift must be a function (rest, args) -> dq/dt; got {self.drift!r}")
        if self.rates_residual is not None and not callable(self.rates_residual):
            raise ValueError(f"rates_residual must be None or a function (t, y, g, args) -> residual; got "
                             f"{self.rates_residual!r}")
        gamma, beta = float(self.gamma), float(self.beta)
        if gamma < 0.5:
            raise ValueError(f"Newmark: gamma must be ≥ 1/2 (below it the method amplifies every mode); got {gamma}")
        if beta < 0.25 * (gamma + 0.5) ** 2 - 1e-15:
            raise ValueError(f"Newmark: beta must be ≥ (gamma + 1/2)²/4 = {0.25 * (gamma + 0.5) ** 2:g} for "
                             f"unconditional stability; got {beta}")

    def order(self, terms):
        return 2 if self.gamma == 0.5 else 1

    def init(self, terms, t0, t1, y0, args):
        split_drift_state(y0, "Newmark")
        return terms.vf(t0, y0, args)

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        f0 = jax.lax.cond(made_jump, lambda: terms.vf(t0, y0, args), lambda: solver_state)
        h = t1 - t0
        q0, rest0 = split_drift_state(y0, "Newmark")
        v0, g0 = f0[0], f0[1:]
        gamma, beta = self.gamma, self.beta

        def advance(g1):
            rest1 = jax.tree_util.tree_map(lambda r, a, b: r + h * ((1 - gamma) * a + gamma * b), rest0, g0, g1)
            kick = self.drift(_tree_combine(0.5 - beta, g0, beta, g1), args)
            q1 = jax.tree_util.tree_map(lambda q, v, k: q + h * v + h**2 * k, q0, v0, kick)
            return (q1, *rest1)

        # The unknown is the increment k = h·g₁, in the state's units, so that the Newton test (its update against
        # the step-size controller's atol + rtol·|k|) reads as the implicit Runge–Kutta stages' does.
        def residual(k, _):
            g1 = jax.tree_util.tree_map(lambda x: x / h, k)
            if self.rates_residual is None:
                return jax.tree_util.tree_map(lambda x, f: x - h * f, k, terms.vf(t1, advance(g1), args)[1:])
            return jax.tree_util.tree_map(lambda e: h * e, self.rates_residual(t1, advance(g1), g1, args))

        solution = optx.root_find(residual, self.root_finder, jax.tree_util.tree_map(lambda g: h * g, g0), None,
                                  throw=False, max_steps=self.root_find_max_steps)
        g1 = jax.tree_util.tree_map(lambda x: x / h, solution.value)
        y1 = advance(g1)
        f1 = (self.drift(y1[1:], args), *g1)
        q_error = jax.tree_util.tree_map(lambda d: h**2 * (beta - 1 / 6) * d,
                                         self.drift(_tree_combine(1.0, g1, -1.0, g0), args))
        y_error = (q_error, *jax.tree_util.tree_map(jnp.zeros_like, y1[1:]))
        # A Newton solve that did not converge fails the step: an infinite error estimate makes an adaptive
        # controller reject it (diffrax then drops the step's failed result) and retry a smaller one, as diffrax's
        # implicit Runge–Kutta solvers do; with the result alone the run ended there. Under constant steps the
        # failure stands.
        converged = solution.result == optx.RESULTS.successful
        y_error = jax.tree_util.tree_map(lambda e: jnp.where(converged, e, jnp.inf), y_error)
        k0, k1 = (jax.tree_util.tree_map(lambda f: h * f, f) for f in (f0, f1))
        dense_info = dict(y0=y0, y1=y1, k0=k0, k1=k1)
        return y1, y_error, dense_info, f1, dfx.RESULTS.promote(solution.result)
