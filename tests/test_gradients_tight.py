"""Gradients at tight tolerances (issue 13, item 3): reverse and forward mode through the implicit solvers against
central differences at rtol = atol = 1e-9, 1e-10 and 1e-12, on the retrieval scene of tests/test_gradients.py
stopped at t1 = 1000 s (bead:3, d θ(t1)/d rate; no removal happens before 1000 s). docs/references.md: none; the check
is AD against the model's own forward map (experiments/grad_tight.py prints every number quoted here).

Tolerance argument (1e-6 relative, as asked). The reference is a central difference of a separately converged
solve (`REFERENCE`; `test_reference_central_difference` recomputes it): at h = 1e-4 its truncation error
(from the change between h = 3e-4 and 1e-4, which falls as h²) is 4.4e-8 relative and its solver noise (the
change from rtol 1e-12 to 1e-13) 1.5e-12, both below 1e-7. (The reference comes from Kvaerno5 at rtol 1e-13,
not from an explicit solver: on this stiff chain Dopri8 at 1e-13 did not finish one 1000 s run in 10 minutes
on the shared 2-core machine.) A gradient through a solver at rtol r is the exact
derivative of that solver's discrete map; it differs from the true derivative by the discretisation error of the
sensitivity, which scales with r: measured below 2e-10 relative at r = 1e-9. So 1e-6 leaves three orders of
margin at every rtol tested; a failure here is a wrong gradient, not noise.

What went wrong before (reproduced: 0.258 for 2.0616 at rtol 1e-12 with max_steps 4096; issue 13's 2.9e-3 at
1e-10 was not reproduced, the gradient matched there at max_steps 8192 on 100049d too): optimistix's Newton also
asked the stage residual to be below atol, which round-off cannot meet at rtol ≤ 1e-10 on this stiff chain; the
failed stage solves rejected and cut steps (12 385 steps at 1e-12 instead of 3 334), a run then exhausted
max_steps, and under jax.grad the truncated run was differentiated silently (its failure check sits on the save times, which a
gradient of θ does not use). `theta` below therefore adds 0·t[-1] and the gradients return θ with them, so that
the check stays live and a truncated run raises instead of returning a gradient.

The default run has one compile: forward mode through Kvaerno5, the tolerance traced, at all three rtols. The
reverse mode, Kvaerno3 and the reference are marked slow.
"""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jtether as jt
from helpers import OMEGA

P0 = np.array([-0.1, 100.0])  # retraction rate [m/s], end mass [kg]
T1 = 1000.0
RTOLS = (1e-9, 1e-10, 1e-12)
# Steps per solve of the scan (two solves, 0–500 s and 500–1000 s): Kvaerno5 took 3 334 steps in all at 1e-12.
MAX_STEPS = 8192
# d θ(1000 s)/d rate: central difference at h = 1e-4 of Kvaerno5 at rtol = atol = 1e-13. Measured (Kvaerno5):
# h = 1e-3, 3e-4, 1e-4 give 2.061620426784, 2.061612195805, 2.061611472171 at 1e-13 (…784, …774, …168 at 1e-12):
# the truncation falls as h² (ratio 11.1 for 10/3) and is 9.0e-8 (4.4e-8 relative) at h = 1e-4; the solver noise
# (1e-12 against 1e-13) is 3e-12. Richardson's extrapolation of the last two, 2.0616113817, agrees with the
# gradients below to 5e-12. Kvaerno3 at 1e-12, h = 1e-3: 2.061620426779 (a different method, the same value).
REFERENCE = 2.061611472
RELATIVE = 1e-6


def scene_of(p):
    return jt.Scene(jt.HillFrame(OMEGA), jt.Tether(600.0, 1e-4, 1e4, jt.KelvinVoigt(1.0)), jt.EndBody(p[1]),
                    initial=jt.Equilibrium(0.05), deployer=jt.UniformRate(p[0], 250.0))


MODEL = jt.DeployingBead.for_scene(scene_of(jnp.asarray(P0, float)), 3)


def theta(rate, rtol, solver, adjoint=None, max_steps=MAX_STEPS):
    p = jnp.stack([jnp.asarray(rate, float), jnp.asarray(P0[1], float)])
    traj = jt.simulate(scene_of(p), MODEL, solver=solver, t1=T1, n_saves=3, rtol=rtol, atol=rtol,
                       max_steps=max_steps, adjoint=adjoint)
    # 0·t keeps the run's failure check (attached to the save times) in the traced computation.
    return traj.theta[-1] + 0.0 * traj.t[-1]


# Both return (θ, dθ/d rate): a gradient alone would let the traced failure check, which only the primal uses, be
# dropped from the computation.
def forward_gradient(solver, max_steps=MAX_STEPS):
    return eqx.filter_jit(lambda r, tol: jax.jvp(
        lambda x: theta(x, tol, solver, dfx.ForwardMode(), max_steps), (r,), (jnp.ones(()),)))


def reverse_gradient(solver, max_steps=MAX_STEPS):
    return eqx.filter_jit(jax.value_and_grad(lambda r, tol: theta(r, tol, solver, max_steps=max_steps)))


def check(gradient, rtols=RTOLS):
    got = {tol: float(gradient(jnp.asarray(P0[0]), jnp.asarray(tol))[1]) for tol in rtols}
    errors = {tol: abs(g - REFERENCE) / REFERENCE for tol, g in got.items()}
    assert all(e < RELATIVE for e in errors.values()), (got, errors)


@pytest.mark.slow
def test_forward_mode_kvaerno5_tight():
    check(forward_gradient("kvaerno5"))


@pytest.mark.slow
def test_reverse_mode_kvaerno5_tight():
    check(reverse_gradient("kvaerno5"))


@pytest.mark.slow
def test_forward_mode_chord_kvaerno5_tight():
    # The chord solver a concrete solver="kvaerno5" run takes, given as an instance (a traced run would take the
    # Newton one): forward mode only, as it refuses reverse mode (measured 4.4e-8 relative at 1e-9).
    check(forward_gradient(jt.ChordKvaerno5()))


@pytest.mark.slow
def test_reverse_mode_through_the_chord_solver_is_refused():
    with pytest.raises(RuntimeError, match="reverse-mode differentiation through the chord Kvaerno solvers"):
        reverse_gradient(jt.ChordKvaerno5())(jnp.asarray(P0[0]), jnp.asarray(1e-9))


@pytest.mark.slow
@pytest.mark.parametrize("mode", [forward_gradient, reverse_gradient])
def test_kvaerno3_tight(mode):
    # Third order: 7 622 steps at 1e-9, 16 076 at 1e-10 and more than 2 × 16 384 at 1e-12.
    check(mode("kvaerno3", max_steps=131072))


@pytest.mark.slow
def test_truncated_run_raises_under_grad():
    # A max_steps that the 1e-12 run exceeds: the gradient must raise, not differentiate a truncated run (without
    # the 0·t in `theta` it returned 0.258 at max_steps 4096, the state at 340 s).
    g = forward_gradient("kvaerno5", max_steps=256)
    with pytest.raises(Exception, match="maximum number of solver steps|successful"):
        jax.block_until_ready(g(jnp.asarray(P0[0]), jnp.asarray(1e-12)))


@pytest.mark.slow
def test_reference_central_difference():
    # h = 1e-4 at rtol 1e-13 against h = 3e-4 (the difference is 8× the truncation at 1e-4, which falls as h²)
    # and against rtol 1e-12 (solver noise): both below 1e-7 relative.
    def fd(h, tol):
        up, down = (float(theta(P0[0] + s * h, tol, "kvaerno5", max_steps=65536)) for s in (1, -1))
        return (up - down) / (2 * h)

    best = fd(1e-4, 1e-13)
    assert abs(best - fd(3e-4, 1e-13)) < 8 * 1e-7 * abs(best)
    assert abs(best - fd(1e-4, 1e-12)) < 1e-7 * abs(best)
    assert abs(best - REFERENCE) < 1e-9 * abs(best)
