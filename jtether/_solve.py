"""The engine: diffrax solves of a model's vector field, the remeshing scan of variable-length models, the
diagnostics every run records, and the cache of compiled solves. It takes a `Scene` and a model and reads the
model only through its interface; `_prepare` builds its arguments."""

import time as _time
from typing import Any

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from ._models._length_state import has_length_dynamics, limit_margin
from ._results import RESULTS, code, describe
from ._solvers import SubsteppedLeapfrog, SubsteppedRK4


def solve(scene, model, solver, controller, t0, t1, ts, dt0, max_steps, progress_meter, adjoint, field_size,
          throw):
    """One diffrax solve from t0 to t1, saved at `ts`; under length dynamics it stops where the length leaves
    the model's `length_limits`. `field_size`: the static sizes of what the field tabulates over the run."""
    scene = for_span(scene, t0, t1, field_size)
    y0 = model.initial_state(scene)
    kinks = scene.deployer.kink_times(scene.tether.length) if scene.variable_length else jnp.zeros(0)
    if isinstance(solver, (SubsteppedRK4, SubsteppedLeapfrog)):
        # One diffrax step per save interval, so that saves fall on step boundaries (no interpolation).
        controller, dt0, solver = dfx.StepTo(ts), None, solver.for_adjoint(adjoint)
    else:
        if scene.variable_length and isinstance(controller, dfx.PIDController):
            controller = NewtonAtInitialLength(controller, scene.tether.length / model.scales(scene)[0])
        if kinks.shape[0]:
            # Step exactly onto the kinks of the length profile rather than across them.
            controller = dfx.ClipStepSizeController(controller, jump_ts=kinks)
        controller = StopIfNotFinite(controller)
    # The substepped solvers carry their error estimate in the solver state (`error_estimate` reads it).
    estimated = isinstance(solver, (SubsteppedRK4, SubsteppedLeapfrog))
    saveat = dfx.SaveAt(subs=[dfx.SubSaveAt(ts=ts), dfx.SubSaveAt(t1=True)], solver_state=estimated)
    event = None
    if has_length_dynamics(scene):
        def margin(t, y, args, **_):
            return limit_margin(model.deployed_length(t, y, args), model.length_limits(args))

        event = dfx.Event(margin)
    sol = dfx.diffeqsolve(
        terms_for(solver, model.vector_field, model.stiff_part), solver, t0, t1, dt0, y0, args=scene, saveat=saveat,
        stepsize_controller=controller, max_steps=max_steps, progress_meter=progress_meter, adjoint=adjoint,
        throw=throw, event=event,
    )
    ts_saved, ys = sol.ts[0], sol.ys[0]
    out = diagnostics(model, ts_saved, ys, scene)
    result = RESULTS.promote(sol.result)
    result = RESULTS.where(result == RESULTS.event_occurred, RESULTS.length_limit_reached, result)
    result = RESULTS.where(_finite(y0), result, RESULTS.initial_state_not_finite)
    if estimated:
        out["error_estimate"] = solver.error_estimate(sol.solver_state)
    out.update(t_reached=sol.ts[1][0], result=_checked(result, out, throw), stats=sol.stats,
               remesh_energy=jnp.zeros_like(ts_saved), inserted=jnp.asarray(0), removed=jnp.asarray(0))
    return out


def terms_for(solver, vector_field, stiff_part):
    """diffrax's terms for `solver`: the vector field, or for an implicit–explicit solver (KenCarp) the pair
    (vector field − stiff part, stiff part), explicit and implicit."""
    if not isinstance(solver, (dfx.KenCarp3, dfx.KenCarp4, dfx.KenCarp5)):
        return dfx.ODETerm(vector_field)

    def explicit(t, y, args):
        return jax.tree_util.tree_map(jnp.subtract, vector_field(t, y, args), stiff_part(t, y, args))

    return dfx.MultiTerm(dfx.ODETerm(explicit), dfx.ODETerm(stiff_part))


def for_span(scene, t0, t1, field_size):
    """`scene` with its field ready for a run from t0 to t1 (a J2 frame's reference orbit tabulated)."""
    if field_size is None:
        return scene
    return eqx.tree_at(lambda s: s.field, scene, scene.field.over(t0, t1, field_size))


def diagnostics(model, ts, ys, args):
    """What a trajectory records at each saved time (`args`: the scene, or (scene, node counts) a save)."""
    def one(t, y, a):
        platform, end_body = model.end_tensions(t, y, a)
        return dict(nodes=model.observe(t, y, a), energy=model.energy(t, y, a),
                    dissipated=model.dissipated(t, y, a), deployer_work=model.deployer_work(t, y, a),
                    force_work=model.force_work(t, y, a),
                    length=jnp.asarray(model.deployed_length(t, y, a), float),
                    tether_mass=jnp.asarray(model.tether_mass(t, y, a), float),
                    tension_platform=jnp.asarray(platform, float), tension_end_body=jnp.asarray(end_body, float))

    axes = None if not isinstance(args, tuple) else (None, 0)
    out = jax.vmap(one, in_axes=(0, 0, axes))(ts, ys, args)
    out.update(t=ts)
    return out


def _checked(result, out, throw):
    """`result`, or `RESULTS.state_not_finite` where a solve that reports success saved a non-finite state. With
    `throw` (a run under jax transformations) a failure is raised inside the compiled run, on every output: a
    check on one output is dropped from a computation that does not use it (a gradient of θ does not use the save
    times). Tangents pass such a check unchecked, so the outputs of a failed run are also made NaN: a gradient
    through a truncated run is NaN, never the gradient of where it stopped."""
    finite = jnp.all(jnp.isfinite(out["nodes"].positions)) & jnp.all(jnp.isfinite(out["energy"]))
    result = RESULTS.where((result == RESULTS.successful) & ~finite, RESULTS.state_not_finite, result)
    if throw:
        failed = result != RESULTS.successful
        arrays = {k: v for k, v in out.items() if k != "stats"}
        arrays = jax.tree_util.tree_map(
            lambda a: jnp.where(failed, jnp.nan, a) if jnp.issubdtype(a.dtype, jnp.floating) else a, arrays)
        out.update(result.error_if(arrays, failed))
    return result


def solve_remeshing(scene, model, solver, controller, t0, t1, ts, dt0, max_steps, progress_meter, adjoint,
                    field_size, throw, n_attempts):
    """A variable-length solve: a scan of diffrax solves, each ending at the next save time, at an insertion or
    removal (a `diffrax.Event` on the model's remesh conditions) or at a kink of the length profile. The number
    of active nodes lives in the scan carry, not in the ODE state, so the whole run compiles once. A deployer with
    length dynamics that reaches the end of its length range stops the run."""
    scene = for_span(scene, t0, t1, field_size)
    y0, n0 = model.initial_state(scene)
    term = terms_for(solver, lambda t, y, args: model.vector_field(t, y, args[:2]),
                     lambda t, y, args: model.stiff_part(t, y, args[:2]))
    kinks = scene.deployer.kink_times(scene.tether.length)
    length_scale = model.scales(scene)[0]
    never = t1 + (t1 - t0) + 1.0
    n_saves = ts.shape[0]

    def next_kink(t):
        later = jnp.where(kinks > t + 1e-9 * (1.0 + jnp.abs(t)), kinks, never)
        return jnp.min(jnp.concatenate([later, never[None]]))

    def margins(t, y, args):
        # Each > 0 inside the band a solve runs in, each crossing zero at its event: insertion, removal, length
        # limit (in the units `remesh_conditions` gives them) and the next kink (in units of the run).
        insert, remove, limit = model.remesh_conditions(t, y, args[:2])
        return jnp.stack([-insert, remove, limit, (args[2] - t) / (t1 - t0)])

    # One event on the least margin rather than one event per condition: the root find is then scalar, and
    # bisection needs no Jacobian. Diffrax's root find over four events is a least-squares Newton (a QR each
    # iteration) that dominated the trace of a remeshing solve and of its gradient (measured on the deployment
    # gradient of tests/test_gradients.py at bead:3, Kvaerno5: trace 29–33 s → 18–20 s, the gradient unchanged to
    # 8 digits). Which condition fired is read off the margins at the event: the least, ~0 where the others are
    # not (the thresholds leave a remeshed state inside the band).
    event = dfx.Event(
        cond_fn=lambda t, y, args, **_: jnp.min(margins(t, y, args)),
        # Event times to ~1e-9 relative: the conditions depend on t through L(t) alone.
        # The least margin only falls through zero (each margin starts > 0), as does diffrax's stand-in where
        # no event fired: `flip=True` says so, where "detect" would also fail the empty interval of a finished
        # attempt (whose solve is zero-length).
        root_finder=optx.Bisection(rtol=1e-9, atol=1e-9 * (t1 - t0), flip=True),
    )

    def attempt(carry, _):
        t, y, n, i_save, dt, failure, inserted, removed, remesh_energy, steps = carry
        done = (i_save >= n_saves) | (failure != RESULTS.successful)
        target = jnp.where(done, t, ts[jnp.minimum(i_save, n_saves - 1)])
        args = (scene, n, next_kink(t))
        fraction = model.deployed_length(t, y, (scene, n)) / length_scale
        controller_here = StopIfNotFinite(_at_length(controller, fraction))
        sol = dfx.diffeqsolve(term, solver, t, target, dt, y, args=args, saveat=dfx.SaveAt(t1=True),
                              stepsize_controller=controller_here, event=event, max_steps=max_steps,
                              adjoint=adjoint, throw=False)
        t_new = sol.ts[0]
        y_new = jax.tree_util.tree_map(lambda a: a[0], sol.ys)
        event_hit = sol.result == dfx.RESULTS.event_occurred
        ok = (sol.result == dfx.RESULTS.successful) | event_hit
        which = jnp.argmin(margins(t_new, y_new, args))
        insert_hit, remove_hit, limit_hit = (event_hit & ~done & (which == i) for i in range(3))
        overflow = insert_hit & (n >= model.max_active)
        y_inserted, _ = model.insert(t_new, y_new, n, scene)
        y_removed, _ = model.remove(t_new, y_new, n, scene)
        y_next = jax.tree_util.tree_map(
            lambda a, b, c: jnp.where(insert_hit, a, jnp.where(remove_hit, b, c)), y_inserted, y_removed, y_new
        )
        n_next = n + insert_hit.astype(n.dtype) - remove_hit.astype(n.dtype)
        jump = model.energy(t_new, y_next, (scene, n_next)) - model.energy(t_new, y_new, (scene, n))
        remesh_energy = remesh_energy + jnp.where(insert_hit | remove_hit, jump, 0.0)
        reached = ok & ~event_hit & ~done
        this = RESULTS.where(~ok, RESULTS.promote(sol.result), RESULTS.where(
            overflow, RESULTS.capacity_exceeded, RESULTS.where(limit_hit, RESULTS.length_limit_reached,
                                                               RESULTS.successful)))
        failure = RESULTS.where(done, failure, this)
        accepted = sol.stats["num_accepted_steps"]
        dt = jnp.where(accepted > 0, jnp.maximum((t_new - t) / jnp.maximum(accepted, 1), 1e-12 * (t1 - t0)), dt)
        steps = steps + jnp.stack([sol.stats["num_steps"], accepted, sol.stats["num_rejected_steps"]])
        new_carry = (t_new, y_next, n_next, i_save + reached, dt, failure, inserted + insert_hit,
                     removed + remove_hit, remesh_energy, steps)
        return new_carry, (t_new, y_new, n, reached, remesh_energy)

    dt_init = jnp.asarray((t1 - t0) * 1e-4 if dt0 is None else dt0, float)
    zero = jnp.asarray(0)
    carry0 = (t0, y0, jnp.asarray(n0), zero, dt_init, RESULTS.successful, zero, zero, jnp.asarray(0.0),
              jnp.zeros(3, int))
    carry, (t_all, y_all, n_all, reached, e_all) = jax.lax.scan(attempt, carry0, None, length=n_attempts)
    t_end, _, _, i_save, _, failure, inserted, removed, _, steps = carry
    failure = RESULTS.where((failure == RESULTS.successful) & (i_save < n_saves), RESULTS.remesh_attempts_exhausted,
                            failure)
    failure = RESULTS.where(_finite(y0), failure, RESULTS.initial_state_not_finite)
    idx = jnp.nonzero(reached, size=n_saves, fill_value=n_attempts - 1)[0]
    ys = jax.tree_util.tree_map(lambda a: a[idx], y_all)
    out = diagnostics(model, t_all[idx], ys, (scene, n_all[idx]))
    stats = dict(num_steps=steps[0], num_accepted_steps=steps[1], num_rejected_steps=steps[2], max_steps=max_steps,
                 num_attempts=n_attempts)
    out.update(t_reached=t_end, result=_checked(failure, out, throw), stats=stats, remesh_energy=e_all[idx],
               inserted=inserted, removed=removed)
    return out


def _at_length(controller, fraction):
    """`controller` with its atol scaled by `fraction` (≤ 1) = the deployed length over the state's length scale
    (the longest length of the run): the state is scaled by one length for the whole run, so an atol in its units
    would be relative to L_max and, on a short line, many times looser than asked (a deployment 100 m → 20 km at
    rtol = atol = 1e-6: 2 cm on the first 100 m, its line went slack and the end body ended 2.2e-4 of L off)."""
    if not isinstance(controller, dfx.PIDController):
        return controller
    return eqx.tree_at(lambda c: c.atol, controller, controller.atol * jnp.minimum(fraction, 1.0))


def _finite(y) -> jax.Array:
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(a)) for a in jax.tree_util.tree_leaves(y)
                              if jnp.issubdtype(a.dtype, jnp.inexact)]))


class _Delegating(dfx.AbstractAdaptiveStepSizeController):
    """An adaptive controller that is its inner `controller` in everything a subclass does not change (diffrax's
    implicit solvers read rtol, atol and norm for their Newton iterations)."""

    controller: eqx.AbstractVar[dfx.AbstractAdaptiveStepSizeController]

    @property
    def rtol(self):
        return self.controller.rtol

    @property
    def atol(self):
        return self.controller.atol

    @property
    def norm(self):
        return self.controller.norm

    def wrap(self, direction):
        return eqx.tree_at(lambda c: c.controller, self, self.controller.wrap(direction))

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        return self.controller.init(terms, t0, t1, y0, dt0, args, func, error_order)

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state):
        return self.controller.adapt_step_size(t0, t1, y0, y1_candidate, args, y_error, error_order,
                                               controller_state)


class StopIfNotFinite(_Delegating):
    """`controller`, ending the solve (diffrax's `nonfinite`) at a step that starts from a non-finite state, which
    no step size mends: alone, an adaptive controller rejects every step from a NaN initial state until max_steps
    (measured: 100 000 rejected steps, 6.7 s under Tsit5 on bead:5, reported as max_steps reached); a constant
    step runs through to a non-finite end, reported as such."""

    controller: dfx.AbstractAdaptiveStepSizeController

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state):
        keep, next_t0, next_t1, jump, state, result = self.controller.adapt_step_size(
            t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state)
        finite = _finite(y0)
        return (keep & finite, next_t0, next_t1, jump, state,
                dfx.RESULTS.where(finite, result, dfx.RESULTS.nonfinite))


class NewtonAtInitialLength(_Delegating):
    """A PID controller for one solve of a changing length whose state is scaled by the longest length L_max:
    its steps are judged as the PID controller's (rtol and atol fractions of L_max), while the implicit solvers'
    Newton iterations, which take the controller's tolerances, are held to atol·L0/L_max, L0 the initial length.
    With the Newton tolerance in units of L_max a deployment from a short line stalls: S2-taut (100 m → 20 km),
    hermite:2, Kvaerno5 at rtol = atol = 1e-4 took 100 000 steps (58 % rejected) and stayed near the start, where
    with this one it takes 188 steps to 1.2e-5 of L_max."""

    controller: dfx.PIDController
    initial_fraction: Any

    @property
    def atol(self):
        return self.controller.atol * jnp.minimum(self.initial_fraction, 1.0)


def failure_reason(result: RESULTS, scene, model, max_remesh) -> str:
    """Why a concrete solve failed, in words ('' if it did not)."""
    capacity = model.max_active if model.remeshes(scene) else None  # only a remeshing run can run out of rows
    return describe(int(code(result)), capacity=capacity, max_remesh=max_remesh,
                    length_reason=model.length_limit_reason(scene) if result == RESULTS.length_limit_reached
                    else None)


_COMPILED: dict[Any, Any] = {}


def compiled_call(fn, args):
    """Call `fn(*args)` through an ahead-of-time compiled executable, cached on the static structure and the
    shapes of the arrays, so repeated calls never recompile; return (output, compile seconds, run seconds)."""
    dynamic, static = eqx.partition(args, eqx.is_array)
    dyn_leaves, dyn_def = jax.tree_util.tree_flatten(dynamic)
    static_leaves, static_def = jax.tree_util.tree_flatten(static)
    key = (fn, dyn_def, static_def, tuple(static_leaves), tuple((x.shape, x.dtype) for x in dyn_leaves))
    compile_seconds = 0.0
    if key not in _COMPILED:
        start = _time.perf_counter()
        _COMPILED[key] = jax.jit(lambda dyn: fn(*eqx.combine(dyn, static))).lower(dynamic).compile()
        compile_seconds = _time.perf_counter() - start
    start = _time.perf_counter()
    out = jax.block_until_ready(_COMPILED[key](dynamic))
    return out, compile_seconds, _time.perf_counter() - start
