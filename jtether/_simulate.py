"""`simulate`: integrate a scene with a model, in the spirit of `diffrax.diffeqsolve`."""

import math
import time as _time
from typing import Any

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ._controllers import AbstractLengthDynamics
from ._default_model import DEFAULT_ACCURACY, default_model, model_error_estimate
from ._models import AbstractTetherModel, Bead, DeployingBead, ElasticDumbbell, Hybrid, RigidDumbbell, Ritz
from ._models._base import scales
from ._scene import Scene
from ._scene_file import SceneFile, dump_scene
from ._solvers import SubsteppedLeapfrog, SubsteppedRK4, leapfrog_substep, stable_substep
from ._trajectory import Trajectory
from ._validation import check_real, is_concrete

# The automatic choice (`default_solver`; docs/benchmark.md "The automatic choice"). Each threshold names the
# measurement behind it (experiments/results/work_precision.json and fixed_step.json, one run each on a shared
# 2-core CPU, so factors of ~2 are noise).
#
# Heavy damping. For a tension EA(ε + αε̇) (`alpha` of KelvinVoigt, Dashpot and Smoothed) a mode of frequency Ω has
# s² + αΩ²s + Ω² = 0: |s| = Ω while αΩ ≤ 2, and the fast real root ≈ αΩ² beyond, which then bounds an explicit
# step (`max_rate`). Fixed length: rk4 only while the top mode is at most critically damped (damping factor
# rate/Ω_max = 1); past that Kvaerno5. Two reasons. Accuracy: the overdamped mode's slow root Ω²/rate is then met
# by rk4's stability step at h·s = 2.55/factor², not small, and it carries the viscous lag of the tension, which
# the run must resolve: measured (elastic dumbbell of tests/test_simulate.py, αΩ = 2.8, factor 2.36, rtol 1e-10)
# the platform tension was 1.3e-4 off at the stability step, 8e-6 at half of it (RK4's fourth order), against
# 1e-6 for Kvaerno5. Cost: rk4's step shrinks as 1/factor, while its margin over Kvaerno5 was only 3.0× on
# S1-stiff at ≤ 1e-6 (0.47 s against 1.41 s, fixed_step.json). (Exactly critical damping, αΩ = 2, puts both roots
# at −Ω: as for light damping. The 1e-6 in the test absorbs round-off in αΩ = 2.)
HEAVY_DAMPING_FIXED = 1.0
# Variable length: Tsit5 beat Kvaerno5 by 6–20× on S2/S3 (bead:4 at matched error, work_precision.json), so
# Kvaerno5 only past the low end of that range. (Earlier measurement: α = 1 s on light beads, a rate ~1e3 s⁻¹,
# took Tsit5 2.6 M steps and failed, where Kvaerno5 completed: reported in the issue notes, not re-run here.)
HEAVY_DAMPING_VARIABLE = 6.0
# When rk4 cannot be used (a Monte Carlo sweep, save times that are traced or do not run from t0 to t1): the
# stiffness ratio (max_rate × slow time) above which Kvaerno5 beats an explicit adaptive solver, and the tightest
# rtol at which it still does. S1-stiff (ratio 5.6e4): Kvaerno5 0.16–0.95 s at rtol 1e-5–1e-7 against 4–6 s for
# Tsit5/Dopri8, a tie at 1e-9 (3.5 s against 3.6 s); S1-soft (5.6e3): Tsit5 0.72 s against Kvaerno5 1.12 s at
# 1e-7; S4 (1.3e3): Tsit5 10–100× faster than Kvaerno5.
STIFFNESS_RATIO_IMPLICIT = 2.0e4
IMPLICIT_MIN_RTOL = 1.0e-7
# Explicit adaptive, stability-bound (the case above, below IMPLICIT_MIN_RTOL): Dopri8 at rtol ≤ this. S1-stiff
# bead:4 at 1e-9: Dopri8 1.39 s against Tsit5 2.57 s (S1-soft bead:4: 0.27 s each). Where the step is set by
# accuracy rather than stability Tsit5 was cheaper even at 1e-9 (dumbbell:elastic on S1-soft: 0.023 s against
# Dopri8's 0.082 s; S1-stiff 0.057 s against 0.19 s), so that case keeps Tsit5, as does variable length (Dopri8
# was not measured there).
DOPRI8_RTOL = 1.0e-9
# rk4 is used only where it is accurate at its stability-bound step: its phase error on a slow mode ω_s after a
# span τ is ≈ ω_s τ (ω_s h)⁴/120 (classical RK4 on y' = iωy), which must not exceed rtol. ω_s = this factor over
# the slow time scale T (libration in orbit is √3/T in plane and 2/T out of plane; a pendulum in uniform gravity
# ~1.2/T). If the stability step is larger than the accuracy step, the scene is not stiff at that rtol and an
# error-controlled explicit solver is chosen instead. Measured at the stability step: S4a 1.7e-8, S4b 5.1e-9,
# S1-stiff 4.7e-14 of L (fixed_step.json), all at the default rtol 1e-8 or better.
SLOW_FREQUENCY_FACTOR = 2.0


# Failure codes besides diffrax's own results.
_CAPACITY_EXCEEDED = -1
_OUT_OF_ATTEMPTS = -2
_LENGTH_LIMIT = -3


class SimulationError(RuntimeError):
    """A solve that did not reach t1: says where it stopped, after how many steps, and why."""


def model_from_spec(spec: str, scene: Scene | None = None) -> AbstractTetherModel:
    """'bead:N', 'ritz:m', 'hybrid:m,N' (needs the `scene`: its bead spacing is L_max/N), 'dumbbell' (rigid) or
    'dumbbell:elastic'."""
    name, _, arg = spec.partition(":")
    if name == "hybrid":
        try:
            order, n_segments = (int(x) for x in arg.split(","))
        except ValueError:
            raise ValueError(f"model 'hybrid:m,N' needs integers m ≥ 1 (Ritz order) and N ≥ 1 (segments); got "
                             f"{spec!r}") from None
        if scene is None or not is_concrete(scene):
            raise ValueError("model 'hybrid:m,N' is sized from the scene's values: pass a concrete scene (under "
                             "jax transformations build jt.Hybrid.for_scene(scene, m, N) outside)")
        return Hybrid.for_scene(scene, order, n_segments)
    if name == "bead":
        try:
            n = int(arg)
        except ValueError:
            raise ValueError(f"model 'bead:N' needs an integer N ≥ 1; got {spec!r}") from None
        return Bead(n)
    if name == "ritz":
        try:
            m = int(arg)
        except ValueError:
            raise ValueError(f"model 'ritz:m' needs an integer order m ≥ 1; got {spec!r}") from None
        return Ritz(m)
    if name == "dumbbell" and arg in ("", "rigid"):
        return RigidDumbbell()
    if name == "dumbbell" and arg == "elastic":
        return ElasticDumbbell()
    raise ValueError(f"unknown model {spec!r}; accepted: 'bead:N' (N ≥ 1), 'ritz:m' (m ≥ 1), 'hybrid:m,N', "
                     "'dumbbell', 'dumbbell:elastic'")


def _newton_kvaerno(cls):
    # diffrax's default VeryChord root finder misreads slow Newton convergence as divergence on tether chains
    # and rejects many steps (DESIGN.md); a full Newton solve at the step-size controller's tolerances does not.
    return cls(root_finder=dfx.with_stepsize_controller_tols(optx.Newton)())


SOLVERS = {
    "tsit5": dfx.Tsit5,
    "dopri5": dfx.Dopri5,
    "dopri8": dfx.Dopri8,
    "kvaerno3": lambda: _newton_kvaerno(dfx.Kvaerno3),
    "kvaerno5": lambda: _newton_kvaerno(dfx.Kvaerno5),
}


def max_rate(scene: Scene, model: AbstractTetherModel) -> float:
    """The largest |eigenvalue| [1/s] of the linearised axial dynamics, damping included: for a tension
    EA(ε + αε̇) the highest mode Ω = `max_frequency` has s² + αΩ²s + Ω² = 0, so |s| = Ω while αΩ ≤ 2 and
    (αΩ² + √(α²Ω⁴ − 4Ω²))/2 ≈ αΩ² beyond. Stiffness-proportional damping makes this largest at Ω_max. A law whose
    damping acts while slack (`damps_while_slack`: dashpot, smoothed) has s² + αΩ²s = 0 on a slack mode, so
    the rate is at least αΩ² (the light dashpot line of docs/benchmark.md, "The default model", blew up under
    rk4 sized from the taut root). The rigid dumbbell has no axial mode: its `max_frequency` (2/T) is returned
    as is."""
    taut = _taut_rate(scene, model)
    law = scene.tether.law
    if isinstance(model, RigidDumbbell) or not law.damps_while_slack:
        return taut
    return max(taut, float(law.alpha) * float(model.max_frequency(scene)) ** 2)


def _taut_rate(scene, model):
    """`max_rate` of the taut chain alone: the top mode's fast root (its damping factor, this over Ω_max, is what
    the automatic solver choice reads: the slack mode of a dashpot is a pure decay that rk4 only needs to keep
    stable)."""
    omega = float(model.max_frequency(scene))
    alpha = float(getattr(scene.tether.law, "alpha", 0.0))
    if isinstance(model, RigidDumbbell) or alpha * omega <= 2.0:
        return omega
    return 0.5 * (alpha * omega**2 + omega * math.sqrt((alpha * omega) ** 2 - 4.0))


def stiffness_ratio(scene: Scene, model: AbstractTetherModel) -> float:
    """The fastest rate (`max_rate`: the highest natural frequency, or the damping rate where that is larger)
    times the slow time scale (≈ 1/ω in orbit)."""
    _, slow = scales(scene)
    return max_rate(scene, model) * float(slow)


def _rk4_substeps(scene, model, ts, rtol):
    """(stability substep, accuracy substep) [s] of RK4 for this scene over the span of `ts` (see
    `SLOW_FREQUENCY_FACTOR`): the first keeps every mode stable, the second the slow motion within rtol."""
    h_stable = stable_substep(max_rate(scene, model))
    _, slow = scales(scene)
    omega_slow = SLOW_FREQUENCY_FACTOR / float(slow)
    span = float(ts[-1] - ts[0]) if ts is not None and len(ts) > 1 else 0.0
    if span <= 0.0:
        return h_stable, math.inf
    h_accurate = (120.0 * float(rtol) / (omega_slow * span)) ** 0.25 / omega_slow
    return h_stable, h_accurate


def _leapfrog_substeps(scene, model, ts, rtol):
    """(stability substep, accuracy substep) [s] of `SubsteppedLeapfrog` (λ = 1) for this scene over the span of
    `ts`: the first keeps the top axial mode (s² + αΩ²s + Ω² = 0, Ω = `max_frequency`) stable with the 0.9 margin
    of `leapfrog_substep` (with stiffness-proportional damping c/Ω = αΩ grows with Ω, so the top mode binds); the
    second bounds velocity Verlet's phase error on the slow mode, (hω_s)²/24 per radian, to rtol over the span
    (the second-order analogue of `_rk4_substeps`'s (hω_s)⁴/120)."""
    omega = float(model.max_frequency(scene))
    alpha = float(getattr(scene.tether.law, "alpha", 0.0))
    h_stable = leapfrog_substep(omega, alpha * omega)
    _, slow = scales(scene)
    omega_slow = SLOW_FREQUENCY_FACTOR / float(slow)
    span = float(ts[-1] - ts[0]) if ts is not None and len(ts) > 1 else 0.0
    if span <= 0.0:
        return h_stable, math.inf
    h_accurate = math.sqrt(24.0 * float(rtol) / (omega_slow * span)) / omega_slow
    return h_stable, h_accurate


def _leapfrog_refusal(scene, model):
    """Why `SubsteppedLeapfrog` cannot run this model on this scene, or None."""
    if scene.variable_length or isinstance(model, (DeployingBead, Hybrid)):
        return ("the fixed-step 'leapfrog' solver is for fixed-length runs without bead insertions; use an "
                "adaptive solver for variable length")
    if getattr(model, "drift", None) is None:
        return (f"the 'leapfrog' solver needs a state (q, *rest) with dq/dt a function of the rest alone (the "
                f"model's `drift` hook); model {model.spec} has none (its state is not positions and velocities)")
    return None


def _rk4_ts(ts, t0=None, t1=None):
    """The save times as a numpy array if rk4 can step on them (concrete, strictly increasing, from t0 to t1),
    else None."""
    if ts is None or not is_concrete((ts, t0, t1)):
        return None
    times = np.asarray(ts, float)
    if times.ndim != 1 or len(times) < 2 or np.any(np.diff(times) <= 0):
        return None
    if (t0 is not None and times[0] != float(t0)) or (t1 is not None and times[-1] != float(t1)):
        return None
    return times


def default_solver(scene: Scene, model: AbstractTetherModel, ts=None, rtol: float = 1e-8, *,
                   sweep: bool = False) -> tuple[str, dfx.AbstractSolver]:
    """The solver `simulate(..., solver="auto")` uses, as (name, solver), from the scene's values, the save
    times `ts` (those of the run, from t0 to t1; None if unknown) and `rtol`. With Ω_max = `max_frequency`,
    rate = `max_rate` (damping-aware), damping factor = (the taut top mode's rate)/Ω_max (a dashpot's slack mode,
    a pure decay, bounds the step but is not read as damping), h_stable = `stable_substep(rate)` and
    h_accurate the RK4 step whose slow-mode error over the run is rtol (`SLOW_FREQUENCY_FACTOR`):

    - **variable length** (a deployer, or a remeshing model): Kvaerno5 (Newton) if the run is stability-bound
      (h_stable < h_accurate) and the damping factor exceeds `HEAVY_DAMPING_VARIABLE`, else Tsit5;
    - **fixed length, not stability-bound** at this rtol (h_accurate ≤ h_stable: a scene whose fastest rate is
      not far above its slow one): Tsit5;
    - **fixed length, heavily damped** (damping factor > `HEAVY_DAMPING_FIXED` = 1: the top mode overdamped,
      αΩ_max > 2): Kvaerno5 (Newton);
    - **fixed length, stability-bound, lightly damped**: 'rk4' (`SubsteppedRK4` at h_stable, one diffrax step per
      save interval), when `ts` is given and runs strictly from t0 to t1 and `sweep` is False (a Monte Carlo
      sweep never gets rk4: its step is sized from the nominal scene); otherwise Kvaerno5 if the stiffness ratio
      exceeds `STIFFNESS_RATIO_IMPLICIT` and rtol ≥ `IMPLICIT_MIN_RTOL`, else Dopri8 if rtol ≤ `DOPRI8_RTOL`,
      else Tsit5.

    The thresholds and the measurements behind them are in the module constants and docs/benchmark.md."""
    name = _auto_name(scene, model, ts, rtol, sweep)
    if name == "rk4":
        return _resolve_solver("rk4", scene, model, ts, rtol)
    return name, SOLVERS[name]()


def _auto_name(scene, model, ts, rtol, sweep):
    damping = _taut_rate(scene, model) / float(model.max_frequency(scene))
    times = _rk4_ts(ts)
    # Without usable save times the span is unknown: the accuracy bound is then not applied.
    h_stable, h_accurate = _rk4_substeps(scene, model, times, rtol)
    stability_bound = h_stable < h_accurate
    if scene.variable_length or isinstance(model, DeployingBead):
        return "kvaerno5" if stability_bound and damping > HEAVY_DAMPING_VARIABLE else "tsit5"
    if not stability_bound:
        return "tsit5"
    if damping > HEAVY_DAMPING_FIXED * (1.0 + 1e-6):
        return "kvaerno5"
    if not sweep and times is not None and not isinstance(model, (DeployingBead, Hybrid)):
        return "rk4"
    if stiffness_ratio(scene, model) > STIFFNESS_RATIO_IMPLICIT and rtol >= IMPLICIT_MIN_RTOL:
        return "kvaerno5"
    return "dopri8" if rtol <= DOPRI8_RTOL else "tsit5"


def _resolve_solver(solver, scene, model, ts=None, rtol=1e-8, sweep=False, t0=None, t1=None):
    if solver == "rk4":
        # Fixed step in as many substeps as each save interval needs: at the stability limit of the fastest rate
        # (damping included), or shorter where the slow motion needs it for rtol (`_rk4_substeps`).
        if not is_concrete((scene, ts, rtol)):
            raise ValueError("solver='rk4' sizes its step from the scene's values, which are traced here: pass "
                             "jt.SubsteppedRK4(substeps) built outside the transformation")
        spacing = float(np.max(np.diff(np.asarray(ts)))) if ts is not None and len(ts) > 1 else 0.0
        substeps = max(1, math.ceil(spacing / min(_rk4_substeps(scene, model, ts, rtol))))
        return "rk4", SubsteppedRK4(substeps)
    if solver == "leapfrog":
        # As 'rk4': one diffrax step per save interval, at the leapfrog's stability limit of the top mode (damping
        # included) or shorter where the slow motion needs it for rtol (`_leapfrog_substeps`).
        if not is_concrete((scene, ts, rtol)):
            raise ValueError("solver='leapfrog' sizes its step from the scene's values, which are traced here: pass "
                             "jt.SubsteppedLeapfrog(model.drift, substeps) built outside the transformation")
        reason = _leapfrog_refusal(scene, model)
        if reason:
            raise ValueError(reason)
        spacing = float(np.max(np.diff(np.asarray(ts)))) if ts is not None and len(ts) > 1 else 0.0
        substeps = max(1, math.ceil(spacing / min(_leapfrog_substeps(scene, model, ts, rtol))))
        return "leapfrog", SubsteppedLeapfrog(model.drift, substeps)
    if solver is None or solver == "auto":
        if not is_concrete((scene, rtol)):
            raise ValueError("solver='auto' reads the scene's values, which are traced here: under jax.grad/jit/vmap "
                             "pass the solver (jt.default_solver(scene, model, ts, rtol) outside the "
                             "transformation gives the same choice)")
        # Save times rk4 could not step on (traced, or not from t0 to t1) leave only the adaptive choices.
        usable = ts if _rk4_ts(ts, t0, t1) is not None else None
        return default_solver(scene, model, usable, float(rtol), sweep=sweep)
    if isinstance(solver, str):
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r}; accepted: 'auto', 'rk4', 'leapfrog', {', '.join(map(repr, SOLVERS))}")
        return solver, SOLVERS[solver]()
    if isinstance(solver, dfx.AbstractSolver):
        return type(solver).__name__, solver
    raise ValueError(f"solver must be a name or a diffrax solver; got {solver!r}")


def _solve(scene, model, solver, controller, t0, t1, ts, dt0, max_steps, progress_meter, adjoint, throw):
    y0 = model.initial_state(scene)
    kinks = scene.deployer.kink_times(scene.tether.length) if scene.variable_length else jnp.zeros(0)
    if isinstance(solver, (SubsteppedRK4, SubsteppedLeapfrog)):
        # One diffrax step per save interval, so that saves fall on step boundaries (no interpolation).
        controller, dt0 = dfx.StepTo(ts), None
    elif kinks.shape[0]:
        # Step exactly onto the kinks of the length profile rather than across them.
        controller = dfx.ClipStepSizeController(controller, jump_ts=kinks)
    saveat = dfx.SaveAt(subs=[dfx.SubSaveAt(ts=ts), dfx.SubSaveAt(t1=True)])
    event = None
    if isinstance(scene.deployer, AbstractLengthDynamics):
        # The run stops where the length leaves the deployer's range.
        def margin(t, y, args, **_):
            low, high = args.deployer.length_limits(args.tether.length)
            length = model.deployed_length(t, y, args)
            return jnp.minimum(length - low, high - length)

        event = dfx.Event(margin)
    sol = dfx.diffeqsolve(
        dfx.ODETerm(model.vector_field), solver, t0, t1, dt0, y0, args=scene, saveat=saveat,
        stepsize_controller=controller, max_steps=max_steps, progress_meter=progress_meter, adjoint=adjoint,
        throw=throw, event=event,
    )
    ts_saved, ys = sol.ts[0], sol.ys[0]

    out = _diagnostics(model, ts_saved, ys, scene)
    limit_hit = sol.result == dfx.RESULTS.event_occurred
    out.update(t_reached=sol.ts[1][0], result=sol.result, stats=sol.stats,
               failure=jnp.where(limit_hit, _LENGTH_LIMIT, 0),
               remesh_energy=jnp.zeros_like(ts_saved), inserted=jnp.asarray(0), removed=jnp.asarray(0))
    return out


def _diagnostics(model, ts, ys, args):
    def one(t, y, a):
        return dict(nodes=model.observe(t, y, a), energy=model.energy(t, y, a),
                    dissipated=model.dissipated(t, y, a), deployer_work=model.deployer_work(t, y, a),
                    length=jnp.asarray(model.deployed_length(t, y, a), float),
                    tether_mass=jnp.asarray(model.tether_mass(t, y, a), float))

    axes = None if not isinstance(args, tuple) else (None, 0)
    out = jax.vmap(one, in_axes=(0, 0, axes))(ts, ys, args)
    out.update(t=ts, finite=jnp.all(jnp.isfinite(out["nodes"].positions[-1])))
    return out




def _solve_remeshing(scene, model, solver, controller, t0, t1, ts, dt0, max_steps, progress_meter, adjoint, throw,
                     n_attempts):
    """A variable-length solve: a scan of diffrax solves, each ending at the next save time, at an insertion or
    removal (a `diffrax.Event` on the model's remesh conditions) or at a kink of the length profile. The number
    of active nodes lives in the scan carry, not in the ODE state, so the whole run compiles once. A deployer with
    length dynamics that reaches the end of its length range stops the run."""
    y0, n0 = model.initial_state(scene)
    term = dfx.ODETerm(lambda t, y, args: model.vector_field(t, y, args[:2]))
    kinks = scene.deployer.kink_times(scene.tether.length)
    never = t1 + (t1 - t0) + 1.0
    n_saves = ts.shape[0]

    def next_kink(t):
        later = jnp.where(kinks > t + 1e-9 * (1.0 + jnp.abs(t)), kinks, never)
        return jnp.min(jnp.concatenate([later, never[None]]))

    event = dfx.Event(
        cond_fn=[
            lambda t, y, args, **_: model.remesh_conditions(t, y, args[:2])[0],
            lambda t, y, args, **_: model.remesh_conditions(t, y, args[:2])[1],
            lambda t, y, args, **_: model.remesh_conditions(t, y, args[:2])[2],
            lambda t, y, args, **_: t - args[2],
        ],
        # Event times to ~1e-9 relative: the conditions depend on t through L(t) alone.
        root_finder=optx.Newton(rtol=1e-9, atol=1e-9 * (t1 - t0)),
    )
    ok_results = (dfx.RESULTS.successful, dfx.RESULTS.event_occurred)

    def attempt(carry, _):
        t, y, n, i_save, dt, failure, inserted, removed, remesh_energy, steps = carry
        done = (i_save >= n_saves) | (failure != 0)
        target = jnp.where(done, t, ts[jnp.minimum(i_save, n_saves - 1)])
        args = (scene, n, next_kink(t))
        sol = dfx.diffeqsolve(term, solver, t, target, dt, y, args=args, saveat=dfx.SaveAt(t1=True),
                              stepsize_controller=controller, event=event, max_steps=max_steps, adjoint=adjoint,
                              throw=False)
        t_new = sol.ts[0]
        y_new = jax.tree_util.tree_map(lambda a: a[0], sol.ys)
        ok = (sol.result == ok_results[0]) | (sol.result == ok_results[1])
        insert_hit, remove_hit, limit_hit, _ = (m & ~done & ok for m in sol.event_mask)
        event_hit = sol.result == dfx.RESULTS.event_occurred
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
        failure = jnp.where(done, failure, jnp.where(~ok, sol.result._value, jnp.where(
            overflow, _CAPACITY_EXCEEDED, jnp.where(limit_hit, _LENGTH_LIMIT, failure))))
        accepted = sol.stats["num_accepted_steps"]
        dt = jnp.where(accepted > 0, jnp.maximum((t_new - t) / jnp.maximum(accepted, 1), 1e-12 * (t1 - t0)), dt)
        steps = steps + jnp.stack([sol.stats["num_steps"], accepted, sol.stats["num_rejected_steps"]])
        new_carry = (t_new, y_next, n_next, i_save + reached, dt, failure, inserted + insert_hit,
                     removed + remove_hit, remesh_energy, steps)
        return new_carry, (t_new, y_new, n, reached, remesh_energy, inserted, removed)

    dt_init = jnp.asarray((t1 - t0) * 1e-4 if dt0 is None else dt0, float)
    zero = jnp.asarray(0)
    carry0 = (t0, y0, jnp.asarray(n0), zero, dt_init, zero, zero, zero, jnp.asarray(0.0), jnp.zeros(3, int))
    carry, (t_all, y_all, n_all, reached, e_all, ins_all, rem_all) = jax.lax.scan(attempt, carry0, None,
                                                                                   length=n_attempts)
    t_end, _, _, i_save, _, failure, inserted, removed, _, steps = carry
    failure = jnp.where((failure == 0) & (i_save < n_saves), _OUT_OF_ATTEMPTS, failure)
    if throw:
        failure = eqx.error_if(failure, failure != 0, "variable-length solve failed (capacity, max_remesh or solver); rerun outside jax transformations for the reason")
    idx = jnp.nonzero(reached, size=n_saves, fill_value=n_attempts - 1)[0]
    take = lambda a: a[idx]  # noqa: E731
    ys = jax.tree_util.tree_map(take, y_all)
    out = _diagnostics(model, t_all[idx], ys, (scene, n_all[idx]))
    stats = dict(num_steps=steps[0], num_accepted_steps=steps[1], num_rejected_steps=steps[2], max_steps=max_steps,
                 num_attempts=n_attempts)
    out.update(t_reached=t_end, result=dfx.RESULTS.successful, stats=stats, failure=failure,
               remesh_energy=e_all[idx], inserted=inserted, removed=removed)
    return out


def _failure_reason(out, scene, model, max_remesh) -> str:
    """Why a concrete solve failed, in words ('' if it did not)."""
    failure = int(out["failure"])
    if failure == _CAPACITY_EXCEEDED:
        return (f"a bead insertion needed more than the capacity of {model.max_active} node rows; pass a larger "
                "capacity (or fewer segments)")
    if failure == _LENGTH_LIMIT:
        low, high = scene.deployer.length_range(scene.tether.length)
        if isinstance(model, Hybrid):
            low, high = (float(x) for x in model.length_limits(scene))
            if low > float(scene.deployer.length_range(scene.tether.length)[0]):
                return (f"the deployed length fell to {low:g} m, the shortest {model.spec} represents: the end body "
                        f"and a Ritz segment of remove_below·ℓ (use more segments, or ritz:m or bead:N)")
        return (f"the deployed length reached the end of the deployer's range [{low:g}, {high:g}] m (min_length, "
                "and max_length or the reel's stored tether)")
    if failure == _OUT_OF_ATTEMPTS:
        return (f"more than max_remesh = {max_remesh} insertions, removals and kinks; pass a larger max_remesh or "
                "more save times")
    if failure > 0:
        return _diffrax_message(failure)
    if out["result"] != dfx.RESULTS.successful:
        return dfx.RESULTS[out["result"]]
    if not bool(out["finite"]):
        return "the state became non-finite (NaN or inf)"
    return ""


def _diffrax_message(code: int) -> str:
    for name in ("max_steps_reached", "dt_min_reached", "singular", "breakdown", "nonlinear_divergence",
                 "nonlinear_max_steps_reached"):
        item = getattr(dfx.RESULTS, name, None)
        if item is not None and int(item._value) == code:
            return dfx.RESULTS[item]
    return f"diffrax result code {code}"


_COMPILED: dict[Any, Any] = {}


def _compiled_call(fn, args):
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


def simulate(
    scene: Scene | SceneFile,
    model: AbstractTetherModel | str = "auto",
    *,
    t1: float,
    accuracy: float = DEFAULT_ACCURACY,
    t0: float = 0.0,
    ts=None,
    n_saves: int = 401,
    solver: dfx.AbstractSolver | str | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-8,
    dt0: float | None = None,
    max_steps: int = 1_000_000,
    throw: bool = True,
    progress: bool = False,
    adjoint: dfx.AbstractAdjoint | None = None,
    capacity: int | None = None,
    max_remesh: int | None = None,
) -> Trajectory:
    """Integrate `scene` with `model` from `t0` to `t1` [s].

    **Arguments:**

    - `scene`: a `Scene` (or a parsed `SceneFile`).
    - `model`: a model instance or spec ('bead:N', 'ritz:m', 'hybrid:m,N', 'dumbbell', 'dumbbell:elastic'), or
      'auto': `default_model(scene, t1, accuracy, t0)`, the cheapest of the dumbbells and bead:N whose estimated
      lumping error at t1 (`model_error_estimate`, with a 1.5 margin) is at most `accuracy`, a relative end-body
      error (docs/benchmark.md, "The default model").
    - `t1`, `t0`: end and start times [s]; `ts`: save times (default `n_saves` equally spaced).
    - `solver`: a diffrax solver, a name ('rk4', 'tsit5', 'dopri5', 'dopri8', 'kvaerno3', 'kvaerno5') or
      None/'auto' for the automatic choice (`default_solver`: rk4, Tsit5, Dopri8 or Kvaerno5 from the scene, the
      save times and rtol). 'rk4' takes a fixed step: the stability limit of `max_rate`, or shorter where its
      phase error on the slow motion would exceed rtol. 'leapfrog' likewise (`SubsteppedLeapfrog`: second order,
      one force evaluation per step, stable to h·Ω ≈ 1.1–2 by damping; fixed-length chain models only); never
      chosen automatically.
    - `rtol`, `atol`: tolerances of the PID step-size controller, applied to the scaled state (positions in tether
      lengths, velocities in tether lengths per slow time unit).
    - `dt0`: first step (None: diffrax's automatic choice; (t1 − t0)·1e-4 for variable length); `max_steps`: step
      cap (for variable length, of each solve between saves and remeshes).
    - `throw`: raise `SimulationError` if the solve does not reach `t1` (else return what was saved, with the
      failure in `stats['result']`).
    - `progress`: show a tqdm progress bar.
    - `adjoint`: a diffrax adjoint (default: `RecursiveCheckpointAdjoint`, exact reverse-mode gradients).
    - `capacity`: for variable-length scenes, the number of node rows (besides the platform) of the padded
      arrays; default: what the profile's greatest length needs. `max_remesh`: sizes the scan of solves, which has
      n_saves + max_remesh + kinks + 2 slots (default max_remesh = 4 × capacity + 16); both are static sizes.

    For a scene with a deployment profile, 'bead:N' means beads of length L_max/N (`DeployingBead`), inserted and
    removed as the length changes.

    Works under `jax.jit`/`jax.grad`/`jax.vmap` too; outside them, compiled solves are cached by shape and reused.
    """
    scene_file = scene if isinstance(scene, SceneFile) else None
    scene = scene_file.scene if scene_file else scene
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be a jtether.Scene or SceneFile; got {type(scene).__name__}")
    automatic = isinstance(model, str) and model == "auto"
    if automatic:
        model = default_model(scene, t1, accuracy, t0)
    model = model_from_spec(model, scene) if isinstance(model, str) else model
    if not isinstance(model, AbstractTetherModel):
        raise ValueError(f"model must be a tether model or a spec string; got {model!r}")
    concrete = is_concrete((scene, t0, t1, ts))
    if scene.variable_length and isinstance(model, (Bead, ElasticDumbbell)):
        if not concrete:
            raise ValueError(
                "under jax.grad/jit/vmap a variable-length bead model needs its padded sizes fixed outside the "
                "transformation: pass model=jt.DeployingBead.for_scene(scene, n_segments) (or "
                "jt.DeployingBead.elastic_dumbbell(scene)) built from concrete values"
            )
        if isinstance(model, Bead):
            model = DeployingBead.for_scene(scene, model.n_segments, capacity)
        else:
            model = DeployingBead.elastic_dumbbell(scene)
    if concrete:
        model.check_scene(scene)
        check_real("t1", t1, low=float(t0), low_open=True)
        check_real("rtol", rtol, low=0.0, low_open=True, high=1.0)
        check_real("atol", atol, low=0.0, low_open=True, high=1.0)
        if not isinstance(max_steps, int) or max_steps < 1:
            raise ValueError(f"max_steps must be an integer ≥ 1; got {max_steps!r}")
        if ts is None and (not isinstance(n_saves, int) or n_saves < 2):
            raise ValueError(f"n_saves must be an integer ≥ 2; got {n_saves!r}")
    t0, t1 = jnp.asarray(t0, float), jnp.asarray(t1, float)
    ts = jnp.linspace(t0, t1, n_saves) if ts is None else jnp.asarray(ts, float)
    if concrete:
        check_real("ts", ts, low=float(t0), high=float(t1))
        if np.any(np.diff(np.asarray(ts)) < 0):
            raise ValueError("ts must be non-decreasing")
    solver_name, solver = _resolve_solver(solver, scene, model, ts, rtol, t0=t0, t1=t1)
    if isinstance(solver, SubsteppedRK4) and concrete:
        if isinstance(model, (DeployingBead, Hybrid)) or scene.variable_length:
            raise ValueError("the fixed-step 'rk4' solver is for fixed-length and dumbbell runs without bead "
                             "insertions; use an adaptive solver for variable length")
        times = np.asarray(ts)
        if times[0] != float(t0) or times[-1] != float(t1) or np.any(np.diff(times) <= 0):
            raise ValueError("the fixed-step 'rk4' solver steps from save to save: ts must increase strictly from "
                             "t0 to t1")
    if isinstance(solver, SubsteppedLeapfrog) and concrete:
        reason = _leapfrog_refusal(scene, model)
        if reason:
            raise ValueError(reason)
        times = np.asarray(ts)
        if times[0] != float(t0) or times[-1] != float(t1) or np.any(np.diff(times) <= 0):
            raise ValueError("the fixed-step 'leapfrog' solver steps from save to save: ts must increase strictly "
                             "from t0 to t1")
    controller = dfx.PIDController(rtol=jnp.asarray(rtol, float), atol=jnp.asarray(atol, float))
    meter = dfx.TqdmProgressMeter() if progress else dfx.NoProgressMeter()
    adjoint = dfx.RecursiveCheckpointAdjoint() if adjoint is None else adjoint
    args = (scene, model, solver, controller, t0, t1, ts, dt0, max_steps, meter, adjoint)
    remeshing = isinstance(model, DeployingBead) or (isinstance(model, Hybrid) and scene.variable_length)
    if remeshing:
        max_remesh = 4 * model.capacity + 16 if max_remesh is None else max_remesh
        if not isinstance(max_remesh, int) or max_remesh < 0:
            raise ValueError(f"max_remesh must be an integer ≥ 0; got {max_remesh!r}")
        n_kinks = int(scene.deployer.kink_times(scene.tether.length).shape[0])
        # A static int in the argument list (not a functools.partial, which would defeat the compile cache).
        fn, extra = _solve_remeshing, (int(ts.shape[0]) + max_remesh + n_kinks + 2,)
    else:
        fn, extra = _solve, ()
    settings = dict(model=model.spec, solver=solver_name, rtol=float(rtol) if concrete else None,
                    atol=float(atol) if concrete else None, t0=float(t0) if concrete else None,
                    t1=float(t1) if concrete else None, n_saves=int(ts.shape[0]), max_steps=max_steps,
                    dt0=dt0 if dt0 is None or concrete else None)
    if automatic:
        settings.update(model_rule="auto", accuracy=float(accuracy),
                        model_error_estimate=model_error_estimate(scene, model, t1, t0))

    if not concrete:
        out = fn(*args, throw, *extra)
        timing = {}
    else:
        out, compile_seconds, run_seconds = _compiled_call(fn, args + (False,) + extra)
        timing = dict(compile_seconds=compile_seconds, run_seconds=run_seconds)
    stats = {}  # under tracing the counts are tracers: they are reported only for concrete runs
    if concrete:
        stats = {k: int(v) for k, v in out["stats"].items()}
        stats.update(timing, inserted=int(out["inserted"]), removed=int(out["removed"]))
        reason = _failure_reason(out, scene, model, max_remesh)
        stats["result"] = reason or "successful"
        if throw and reason:
            raise SimulationError(
                f"{model.spec} with {solver_name} stopped at t = {float(out['t_reached']):.6g} s of "
                f"[{float(t0):g}, {float(t1):g}] after {stats['num_steps']} steps ({stats['num_accepted_steps']} "
                f"accepted, {stats['num_rejected_steps']} rejected): {reason}"
            )
    nodes = out["nodes"]
    if remeshing:
        settings.update(capacity=model.capacity, max_remesh=max_remesh)
    if isinstance(solver, (SubsteppedRK4, SubsteppedLeapfrog)):
        settings.update(substeps=solver.substeps)
    platform = jnp.take_along_axis(nodes.tensions, (jnp.sum(nodes.active, -1) - 2)[:, None], axis=1)[:, 0]
    return Trajectory(
        t=out["t"], positions=nodes.positions, velocities=nodes.velocities, active=nodes.active,
        tensions=nodes.tensions, tension_platform=platform, length=out["length"], energy=out["energy"],
        dissipated=out["dissipated"], deployer_work=out["deployer_work"], remesh_energy=out["remesh_energy"],
        tether_mass=out["tether_mass"], stats=stats, settings=settings,
        scene_toml=(scene_file.text if scene_file else dump_scene(scene)) if concrete else "",
    )
