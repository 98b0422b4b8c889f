"""The root finder of the implicit (Kvaerno) solvers' stage equations: Newton's method that stops on the size of
its update alone.

diffrax solves each implicit stage k − h·f(y_partial + a·k) = 0 for the stage increment k. `optimistix.Newton`'s
default (Cauchy) test also asks the residual F itself to be below atol. F is not in the units of the tolerance:
its round-off floor is about eps·‖h·a·∂f/∂y‖·‖y‖, which on a stiff tether (h·|λ| ~ 10²–10³) exceeds an atol of
1e-10–1e-12 although k is exact to round-off. Newton then runs to its 10 iterations, the stage "fails", diffrax
rejects the step and cuts it fivefold. Measured on the retrieval scene of tests/test_gradients.py (bead:3, t1 =
1000 s): no such failure at rtol 1e-9, 711 at 1e-10 (90 % of the rejected steps), 5509 at 1e-12 (residual at
the failed solves a median 94× atol), the run taking 12 385 steps. A run that
needs more steps than `max_steps` is truncated, and under `jax.grad` that truncation went unreported (the failure
check sits on the save times, which a gradient of the state does not use): the one gradient mismatch at
tight tolerance reproduced for issue 13 (0.258 for 2.0616 at rtol 1e-12 with max_steps 4096; given the steps,
the old test's gradient matched too: tests/test_gradients_tight.py, experiments/grad_tight.py). With this test: 2
failures and 3 334 steps at 1e-12, 1 437 at 1e-10 (was 2 588), the same steps at 1e-8 and 1e-9.

The Newton update Δk = J⁻¹F is the estimate of the error left in k, and its own round-off floor is
eps·‖k‖-sized (J = I − h·a·∂f/∂y damps the stiff directions of F), so the test ‖Δk / (atol + rtol·|k|)‖ < 1
(the step-size controller's norm and tolerances, as before) can be met at any tolerance a float64 run can ask.
With an exact Jacobian the iterate after that update is in error by O(‖Δk‖²): the usual test of stiff codes
(Hairer & Wanner, Solving ODEs II, §IV.8, without the convergence-rate extrapolation that diffrax's VeryChord
uses and that misreads slow convergence as divergence on tether chains).

Gradients are unchanged in kind: optimistix differentiates the root by the implicit function theorem at the
returned k, which is now a root to round-off."""

import jax.numpy as jnp
import optimistix as optx


class StageNewton(optx.Newton):
    """`optimistix.Newton` that terminates when its last update is below tolerance (scaled by atol + rtol·|y|
    in `norm`), without the residual test; a failed linear solve still fails, and `max_steps` still bounds it."""

    def terminate(self, fn, y, args, options, state, tags):
        del fn, y, args, options, tags
        linsolve_fail = state.result != optx.RESULTS.successful
        converged = jnp.isfinite(state.diffsize) & (state.diffsize < 1)
        result = optx.RESULTS.where(linsolve_fail, state.result, optx.RESULTS.successful)
        return linsolve_fail | converged, result

