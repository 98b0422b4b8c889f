"""The implicit solvers on as few factorisations as converge (jtether/_chord_esdirk.py): Kværnø's tableaus reach
their orders, solve the same Runge–Kutta equations as diffrax's Kvaerno solvers, reject a step whose stage
iterations fail, differentiate exactly in forward mode by the implicit function theorem, and refuse reverse mode
(REVERSE_MODE_REFUSAL says why). One small problem throughout (a few compiles, no scene): y' = Λ(y − cos t) − sin t
+ ε sin y, its eigenvalues −1 … −1e3 (stiff), or −1 … −10 where a fixed step is to show the classical order (on the
stiff one ESDIRKs drop to their stage order, as Prothero and Robinson's problem is built to show)."""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx
import pytest

import jtether as jt
from helpers import convergence_order, libration_scene
from jtether._block_solve import BorderedBlockTridiagonal
from jtether._chord_esdirk import ChordKvaerno3, ChordKvaerno5, NewtonTolerances
from jtether._choice import named_solver, newton_kvaerno
from jtether._newton import StageNewton

N = 4
STIFF, MILD = -np.logspace(0, 3, N), -np.logspace(0, 1, N)
# Tight stage tolerances for the fixed-step checks: the stage equations solved far below the truncation error.
TIGHT = NewtonTolerances(rtol=1e-13, atol=1e-13, norm=optx.rms_norm)


def _field(t, y, args):
    # Prothero–Robinson-like: y = cos t is a solution when strength = 0; the sin y term couples it nonlinearly.
    rates, strength = args
    return rates * (y - jnp.cos(t)) - jnp.sin(t) + strength * jnp.sin(y[::-1])


TERM = dfx.ODETerm(_field)
Y0 = jnp.linspace(0.5, 1.5, N)


@eqx.filter_jit
def _fixed(solver, steps, strength):
    sol = dfx.diffeqsolve(TERM, solver, 0.0, 1.0, 1.0 / steps, Y0, args=(jnp.asarray(MILD), strength),
                          stepsize_controller=dfx.ConstantStepSize(), max_steps=4096, adjoint=dfx.ForwardMode())
    return sol.ys[-1]


def _adaptive(solver, strength, tol, adjoint=dfx.RecursiveCheckpointAdjoint()):
    sol = dfx.diffeqsolve(TERM, solver, 0.0, 1.0, 1e-3, Y0, args=(jnp.asarray(STIFF), strength),
                          stepsize_controller=dfx.PIDController(rtol=tol, atol=tol), max_steps=100_000,
                          adjoint=adjoint)
    return sol.ys[-1], sol.stats


@pytest.fixture(scope="module")
def reference():
    # Dopri8 at 1e-13: its error is far below every difference asserted here.
    return np.asarray(_adaptive(dfx.Dopri8(), 0.3, 1e-13)[0])


@pytest.fixture(scope="module")
def mild_reference():
    sol = dfx.diffeqsolve(TERM, dfx.Dopri8(), 0.0, 1.0, 1e-3, Y0, args=(jnp.asarray(MILD), 0.3),
                          stepsize_controller=dfx.PIDController(rtol=1e-14, atol=1e-14), max_steps=100_000)
    return np.asarray(sol.ys[-1])


@pytest.mark.parametrize("solver, order", [(ChordKvaerno5(root_finder=TIGHT), 5),
                                           (ChordKvaerno3(root_finder=TIGHT), 3)], ids=["kvaerno5", "kvaerno3"])
def test_fixed_step_order(solver, order, mild_reference):
    # Global error at t = 1 against the step count, 4 refinements from 16 steps (hλ ≤ 0.63), on the mild rates.
    steps = [16, 32, 64, 128]
    errors = [float(np.max(np.abs(np.asarray(_fixed(solver, n, 0.3)) - mild_reference))) for n in steps]
    fitted, residual = convergence_order(steps, errors)
    assert abs(fitted - order) < 0.4 and residual < 0.5, (fitted, errors)


def test_same_runge_kutta_solution_as_diffrax():
    # The same tableau at the same fixed steps: diffrax's Kvaerno5 (a Newton solve of every stage to 1e-13) and
    # the chord iterations solve the same stage equations, so the end states agree to the stage tolerance, far
    # below the truncation error (~1e-7 here at 16 steps). (StageNewton: optimistix's own Newton also asks a
    # residual below 1e-13, which round-off does not allow.)
    diffrax_solver = dfx.Kvaerno5(root_finder=StageNewton(rtol=1e-13, atol=1e-13,
                                                          linear_solver=lx.AutoLinearSolver(well_posed=None)))
    ours = np.asarray(_fixed(ChordKvaerno5(root_finder=TIGHT), 16, 0.3))
    theirs = np.asarray(_fixed(diffrax_solver, 16, 0.3))
    assert np.max(np.abs(ours - theirs)) < 1e-11, ours - theirs


def test_adaptive_run_meets_its_tolerance(reference):
    # rtol = atol = 1e-8: the end state within 10× of it (the error estimate is Kvaerno5's embedded one).
    end, stats = _adaptive(ChordKvaerno5(), 0.3, 1e-8)
    assert np.max(np.abs(np.asarray(end) - reference)) < 1e-7
    assert int(stats["num_steps"]) < 200


def test_a_step_whose_stages_do_not_converge_is_rejected():
    # One iteration allowed and a start far from the stage roots: the step reports the failure and an infinite
    # error, so that an adaptive controller rejects it (it is not accepted as it stands).
    solver = ChordKvaerno5(root_finder=NewtonTolerances(1e-12, 1e-12, optx.rms_norm), root_find_max_steps=1)
    args = (jnp.asarray(STIFF), 5.0)
    state = solver.init(TERM, 0.0, 0.5, Y0, args)
    _, y_error, _, _, result = solver.step(TERM, 0.0, 0.5, Y0, args, state, False)
    assert result == dfx.RESULTS.nonlinear_max_steps_reached
    assert np.all(np.isinf(np.asarray(y_error)))


def test_forward_gradient_equals_central_differences_and_reverse_mode_is_refused():
    # d Σy(1)²/d strength through the adaptive solve at rtol 1e-10, against central differences of Dopri8 at
    # 1e-13 (step 1e-4: truncation ~1e-9 relative, round-off ~1e-13/1e-4): to 1e-6 relative. Reverse mode is
    # refused, naming why: its checkpointed recomputation can take other steps than the forward pass
    # (jtether/_chord_esdirk.py, REVERSE_MODE_REFUSAL).
    def loss(strength, solver, adjoint, tol):
        return jnp.sum(_adaptive(solver, strength, tol, adjoint)[0] ** 2)

    strength, h = 0.3, 1e-4
    expected = (loss(strength + h, dfx.Dopri8(), dfx.ForwardMode(), 1e-13)
                - loss(strength - h, dfx.Dopri8(), dfx.ForwardMode(), 1e-13)) / (2 * h)
    forward = jax.jit(jax.jacfwd(lambda s: loss(s, ChordKvaerno5(), dfx.ForwardMode(), 1e-10)))(strength)
    assert abs(float(forward) / float(expected) - 1) < 1e-6, (float(forward), float(expected))
    with pytest.raises(RuntimeError, match="reverse-mode differentiation through the chord Kvaerno solvers is "
                                           "refused.*other sequence of steps"):
        jax.grad(lambda s: loss(s, ChordKvaerno5(), dfx.RecursiveCheckpointAdjoint(), 1e-10))(strength)


def test_matches_diffrax_newton_kvaerno5_adaptively(reference):
    # The solver it replaces (diffrax's Kvaerno5 with jtether's StageNewton) at the same tolerance: both within
    # their error of the reference.
    ours, _ = _adaptive(ChordKvaerno5(), 0.3, 1e-9)
    theirs, _ = _adaptive(newton_kvaerno(dfx.Kvaerno5), 0.3, 1e-9)
    assert np.max(np.abs(np.asarray(ours) - reference)) < 1e-8
    assert np.max(np.abs(np.asarray(theirs) - reference)) < 1e-8


def test_single_runs_take_the_chord_solver_and_sweeps_the_newton_one():
    # `solver="kvaerno5"`: a single run gets the chord solver (structured from 10 node blocks); a Monte Carlo
    # sweep or a traced run diffrax's Kvaerno5 with a Newton solve of every stage (jtether/_choice.py says why).
    scene = libration_scene()
    assert isinstance(named_solver("kvaerno5", scene, jt.Bead(10)), ChordKvaerno5)
    assert isinstance(named_solver("kvaerno5", scene, jt.Bead(10)).linear_solver, BorderedBlockTridiagonal)
    assert named_solver("kvaerno5", scene, jt.Bead(3)).linear_solver is None
    assert isinstance(named_solver("kvaerno3", scene, jt.Bead(3)), ChordKvaerno3)
    swept = named_solver("kvaerno5", scene, jt.Bead(10), newton_stages=True)
    assert type(swept) is dfx.Kvaerno5 and isinstance(swept.root_finder, StageNewton)


def test_iteration_count_must_be_positive():
    with pytest.raises(ValueError, match="root_find_max_steps must be a positive integer"):
        ChordKvaerno5(root_find_max_steps=0)
