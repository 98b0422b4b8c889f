"""The one pipeline from a scene to a solve, shared by `simulate` and Monte Carlo: validate the inputs, choose
the model and the solver, size the model for the scene, and build the solve's arguments and settings. Every
check runs here, before anything is compiled."""

import dataclasses
from typing import Any, Callable, NamedTuple

import diffrax as dfx
import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._choice import leapfrog_refusal, resolve_solver
from ._chord_esdirk import AbstractChordESDIRK
from ._default_model import default_model, default_rtol, model_error_estimate
from ._defaults import ACCURACY, ATOL, MAX_STEPS, N_SAVES, RTOL
from ._models import AbstractTetherModel, model_from_spec
from ._scene import Scene
from ._solve import solve, solve_remeshing
from ._solvers import SubsteppedLeapfrog, SubsteppedRK4
from ._validation import check_integer, check_real, is_concrete


class Plan(NamedTuple):
    """A prepared run: `fn(scene, *args, throw, *extra)` solves it (`fn` is `solve` or `solve_remeshing`)."""

    fn: Callable
    args: tuple
    extra: tuple
    model: AbstractTetherModel
    solver: dfx.AbstractSolver
    ts: Any
    settings: dict[str, Any]
    concrete: bool


def prepare(scene: Scene, model: AbstractTetherModel | str = "auto", *, t1, t0=0.0, ts=None, n_saves=N_SAVES,
            solver=None, rtol=None, atol=None, dt0=None, max_steps=MAX_STEPS, capacity=None, max_remesh=None,
            accuracy=ACCURACY, progress=False, adjoint=None, sweep=False) -> Plan:
    """Arguments as `simulate`'s; `sweep`: the run is one of a Monte Carlo sweep, whose samples differ from the
    nominal `scene` (so no fixed step sized from it, and the model rule reads the nominal scene)."""
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be a jtether.Scene or SceneFile; got {type(scene).__name__}")
    automatic = isinstance(model, str) and model == "auto"
    automatic_solver = solver is None or (isinstance(solver, str) and solver == "auto")
    if automatic:
        # The strain model is a candidate only where the solver is automatic too (it is cheapest under KenCarp4).
        model = default_model(scene, t1, accuracy, t0, (RTOL if rtol is None else rtol) if automatic_solver else None)
    elif isinstance(model, str):
        model = model_from_spec(model, scene)
    if not isinstance(model, AbstractTetherModel):
        raise ValueError(f"model must be a tether model or a spec string; got {model!r}")
    model = model.sized_for(scene, capacity)
    # Where the model and the solver are automatic, the tolerance may be too (a hermite:n pick: `default_rtol`).
    tolerance_rule = None
    if rtol is None:
        chosen = default_rtol(scene, model, t1, accuracy, t0) if automatic and automatic_solver else None
        rtol = RTOL if chosen is None else chosen
        if chosen is not None:
            same = " = atol" if atol is None else ""
            atol = chosen if atol is None else atol
            tolerance_rule = (f"model='auto': rtol{same} = {chosen:.3g}, the solver's share of the accuracy "
                              f"{float(accuracy):g} (jt.default_rtol)")
    atol = ATOL if atol is None else atol
    # A traced solver (a substep count under vmap or grad) runs under the caller's trace, as a traced scene does.
    concrete = is_concrete((scene, t0, t1, ts, rtol, atol, solver))
    check_integer("max_steps", max_steps, low=1)
    if ts is None:
        check_integer("n_saves", n_saves, low=2)
    if capacity is not None and not model.remeshes(scene):
        raise ValueError(f"capacity sizes the padded rows of a model that inserts and removes nodes; model "
                         f"{model.spec} does not on this scene")
    if concrete:
        model.check_scene(scene)
        check_real("t1", t1, low=float(t0), low_open=True)
        check_real("rtol", rtol, low=0.0, low_open=True, high=1.0)
        check_real("atol", atol, low=0.0, low_open=True, high=1.0)
    field_size = scene.field.span_size(t0, t1)  # static: before t0 and t1 become arrays
    t0, t1 = jnp.asarray(t0, float), jnp.asarray(t1, float)
    ts = jnp.linspace(t0, t1, n_saves) if ts is None else jnp.asarray(ts, float)
    if concrete:
        check_real("ts", ts, low=float(t0), high=float(t1))
        if np.any(np.diff(np.asarray(ts)) < 0):
            raise ValueError("ts must be non-decreasing")
    else:
        # The same checks on traced times, raised when the compiled run reaches them.
        t1 = eqx.error_if(t1, ~(t1 > t0), "t1 must exceed t0")
        ts = eqx.error_if(ts, jnp.any((ts < t0) | (ts > t1)) | jnp.any(jnp.diff(ts) < 0),
                          "ts must be non-decreasing and lie in [t0, t1]")
    if not is_concrete(rtol):
        rtol = eqx.error_if(rtol, ~((rtol > 0) & (rtol <= 1)), "rtol must lie in (0, 1]")
    if not is_concrete(atol):
        atol = eqx.error_if(atol, ~((atol > 0) & (atol <= 1)), "atol must lie in (0, 1]")
    if sweep and solver in ("rk4", "leapfrog"):
        raise ValueError(f"solver={solver!r} sizes its fixed step from one scene; a sweep needs a step stable for "
                         "its stiffest sample: pass jt.SubsteppedRK4(substeps) or jt.SubsteppedLeapfrog(model.drift, "
                         "substeps) sized for it (substeps ≥ save interval / the stable substep of the stiffest "
                         "sample: jt.stable_substep, jt.leapfrog_substep), or an adaptive solver")
    solver_name, solver = resolve_solver(solver, scene, model, ts, rtol, sweep=sweep, t0=t0, t1=t1)
    fixed_step = isinstance(solver, (SubsteppedRK4, SubsteppedLeapfrog))
    if fixed_step and isinstance(adjoint, dfx.DirectAdjoint):
        raise ValueError("the fixed-step solvers' substep loop (a traced count) differentiates in reverse mode under "
                         "diffrax.RecursiveCheckpointAdjoint (the default) and in forward mode under "
                         "diffrax.ForwardMode; diffrax.DirectAdjoint is not supported with them")
    if fixed_step and concrete:
        name = "rk4" if isinstance(solver, SubsteppedRK4) else "leapfrog"
        if scene.variable_length or model.remeshes(scene):
            raise ValueError(f"the fixed-step {name!r} solver is for fixed-length runs without node insertions; use "
                             "an adaptive solver for variable length")
        if name == "leapfrog" and (reason := leapfrog_refusal(scene, model)):
            raise ValueError(reason)
        times = np.asarray(ts)
        if times[0] != float(t0) or times[-1] != float(t1) or np.any(np.diff(times) <= 0):
            raise ValueError(f"the fixed-step {name!r} solver steps from save to save: ts must increase strictly "
                             "from t0 to t1")
    controller = dfx.PIDController(rtol=jnp.asarray(rtol, float), atol=jnp.asarray(atol, float))
    meter = dfx.TqdmProgressMeter() if progress else dfx.NoProgressMeter()
    if adjoint is None:
        # A concrete run is never differentiated (a gradient traces the scene): its loops need no checkpointing,
        # and plain while loops trace faster (the default run's trace + lowering: 2.33 s → 1.87 s).
        adjoint = dfx.ForwardMode() if concrete else dfx.RecursiveCheckpointAdjoint()
    if concrete and isinstance(solver, AbstractChordESDIRK) and solver.differentiable:
        # Nor do its implicit stages need their derivative rule (a dense Jacobian a stage, in the trace).
        solver = dataclasses.replace(solver, differentiable=False)
    args = (model, solver, controller, t0, t1, ts, dt0, max_steps, meter, adjoint, field_size)
    settings = dict(model=model.spec, solver=solver_name, rtol=float(rtol) if concrete else None,
                    atol=float(atol) if concrete else None, t0=float(t0) if concrete else None,
                    t1=float(t1) if concrete else None, n_saves=int(ts.shape[0]), max_steps=max_steps,
                    dt0=dt0 if dt0 is None or concrete else None)
    if automatic:
        try:
            estimate = model_error_estimate(scene, model, float(t1), float(t0))
        except ValueError:  # a scene no fit covers: the choice has warned why
            estimate = None
        settings.update(model_rule="auto", accuracy=float(accuracy), model_error_estimate=estimate)
        if tolerance_rule:
            settings.update(tolerance_rule=tolerance_rule)
    if fixed_step:
        settings.update(substeps=int(solver.substeps) if is_concrete(solver.substeps) else None)
    if not model.remeshes(scene):
        return Plan(solve, args, (), model, solver, ts, settings, concrete)
    max_remesh = 4 * model.capacity + 16 if max_remesh is None else max_remesh
    check_integer("max_remesh", max_remesh, low=0)
    n_kinks = int(scene.deployer.kink_times(scene.tether.length).shape[0])
    settings.update(capacity=model.capacity, max_remesh=max_remesh)
    # The scan's length is a static int in the argument list (not a functools.partial, which would defeat the
    # compile cache): n_saves + max_remesh + kinks + 2 solves.
    extra = (int(ts.shape[0]) + max_remesh + n_kinks + 2,)
    return Plan(solve_remeshing, args, extra, model, solver, ts, settings, concrete)
