"""`simulate`: integrate a scene with a model, in the spirit of `diffrax.diffeqsolve`. A thin layer over the
engine (`_prepare`, `_solve`): it accepts a parsed scene file too, and attaches the scene's text to the result."""

import warnings

import diffrax as dfx

from ._choice import estimate_limit, fallback_solver
from ._default_model import slack_class
from ._defaults import ACCURACY, MAX_STEPS, N_SAVES
from ._models import AbstractTetherModel
from ._prepare import prepare
from ._results import SimulationError
from ._run_report import slack
from ._scene import Scene
from ._scene_file import SceneFile, dump_scene
from ._solve import compiled_call, failure_reason
from ._solvers import SubsteppedLeapfrog
from ._trajectory import Trajectory


def simulate(
    scene: Scene | SceneFile,
    model: AbstractTetherModel | str = "auto",
    *,
    t1: float,
    accuracy: float = ACCURACY,
    t0: float = 0.0,
    ts=None,
    n_saves: int = N_SAVES,
    solver: dfx.AbstractSolver | str | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    dt0: float | None = None,
    max_steps: int = MAX_STEPS,
    throw: bool = True,
    progress: bool = False,
    adjoint: dfx.AbstractAdjoint | None = None,
    capacity: int | None = None,
    max_remesh: int | None = None,
) -> Trajectory:
    """Integrate `scene` with `model` from `t0` to `t1` [s].

    **Arguments:**

    - `scene`: a `Scene` (or a parsed `SceneFile`).
    - `model`: a model instance or spec (`jt.model_from_spec`; `jtether run --help` lists them), or
      'auto': `default_model(scene, t1, accuracy, t0, rtol)` (rtol passed where the solver is automatic too), the
      cheapest of the dumbbells and bead:N whose estimated model error at t1 (`model_error_estimate`, with a 1.5
      margin) is at most `accuracy`, a relative end-body error, or strain:M in place of an overdamped bead:N on a
      stiff taut line in orbit (docs/benchmark.md, "The default model"); under a changing length hermite:n, the
      fewest elements whose estimate meets it, where a prescribed profile in orbit keeps the line taut and near
      the vertical (`jt.continuum_reason`; docs/hermite.md §7), else bead:N.
    - `t1`, `t0`: end and start times [s]; `ts`: save times (default `n_saves` equally spaced).
    - `solver`: a diffrax solver, a name ('rk4', 'leapfrog', 'newmark', 'tsit5', 'dopri5', 'dopri8', 'kvaerno3',
      'kvaerno5', 'kencarp3', 'kencarp4', 'kencarp5') or
      None/'auto' for the automatic choice (`default_solver`: rk4, the leapfrog, Tsit5, Dopri8, Kvaerno5 or, for a
      model with a stiff part, KenCarp4, from the scene, the save times and rtol). 'rk4' takes a fixed step: the stability limit of `max_rate`, or shorter where its
      phase error on the slow motion would exceed rtol; its local error estimate (`stats['error_estimate']`, in
      tether lengths) is checked after the run: past 0.05 × rtol (`RK4_ESTIMATE_LIMIT`) the automatic choice
      reruns with `jt.fallback_solver`
      (`settings['fallback']` says why, and its compile and run times are added), and an 'rk4' asked for by name
      warns. 'leapfrog' is sized likewise (`SubsteppedLeapfrog`: second order, one force evaluation per step,
      stable to h·Ω ≈ 1.1–2 by damping; fixed-length models with a drift split), its estimate (the sum of its local
      errors, a bound on the global one) held to rtol (`LEAPFROG_ESTIMATE_LIMIT`); the automatic choice takes it in
      place of rk4 where it needs fewer force evaluations. 'newmark' (seed §2.5, for models with a drift split)
      is named only; 'kencarp3', 'kencarp4',
      'kencarp5' (implicit–explicit: the model's `stiff_part` implicit, the rest explicit; for models that declare
      it, e.g. 'strain:N', docs/strain.md §7) are named, and 'auto' picks KenCarp4 for such a model on a stiff run.
    - `rtol`, `atol`: tolerances of the PID step-size controller, applied to the scaled state (positions in tether
      lengths, velocities in tether lengths per slow time unit). None: 1e-8, except where the model, the solver and
      the tolerance are all automatic and the model is hermite:n on a changing length: then rtol = atol =
      `jt.default_rtol(scene, model, t1, accuracy)`, the solver's share of the accuracy (`settings['tolerance_rule']`). A model that inserts and removes nodes scales its
      state by the longest length of the run; its atol applies relative to the deployed length at the start of
      each solve between saves and remeshes, so that a short line is resolved as asked. The Galerkin models
      ('hermite:n', 'ritz:m') run one solve and scale it by the longest length the deployer can reach: their
      rtol and atol are fractions of L_max (their implicit stages' Newton iterations are held to atol at the
      initial length, so a short start is solved as asked). A run of changing length
      solved by 'auto' has no error estimate: where its saves show the line slack, it warns (a slack line's whips
      amplify the local errors 10–1000×) and lists the spells in `settings['slack_spells']`; so does a fixed-length
      run solved by 'auto' that is slack at some saves where `jt.slack_class` finds no measurement covering the
      scene (a snap in free space ended 110–650× rtol off: its kinks are stepped over, not located).
    - `dt0`: first step (None: diffrax's automatic choice; (t1 − t0)·1e-4 for variable length); `max_steps`: step
      cap (for variable length, of each solve between saves and remeshes).
    - `throw`: raise `SimulationError` if the solve does not reach `t1` (else return what was saved, with the
      failure in `stats['result']`).
    - `progress`: show a tqdm progress bar.
    - `adjoint`: a diffrax adjoint (default: `RecursiveCheckpointAdjoint`, exact reverse-mode gradients, under
      tracing; a concrete run, which nothing differentiates, takes `ForwardMode`: plain loops, traced once).
    - `capacity`: for models that insert and remove nodes, the segments the padded arrays hold (the node rows
      besides the platform); default: what the profile's greatest length needs. `max_remesh`: sizes the scan of solves, which has
      n_saves + max_remesh + kinks + 2 slots (default max_remesh = 4 × capacity + 16); both are static sizes.

    For a scene with a deployment profile, 'bead:N' means beads of length L_max/N (`DeployingBead`), inserted and
    removed as the length changes.

    Works under `jax.jit`/`jax.grad`/`jax.vmap` too; outside them, compiled solves are cached by shape and reused.
    """
    scene_file = scene if isinstance(scene, SceneFile) else None
    scene = scene_file.scene if scene_file else scene
    options = dict(t1=t1, t0=t0, ts=ts, n_saves=n_saves, rtol=rtol, atol=atol, dt0=dt0, max_steps=max_steps,
                   capacity=capacity, max_remesh=max_remesh, accuracy=accuracy, progress=progress, adjoint=adjoint)
    plan = prepare(scene, model, solver=solver, **options)
    out, stats = _run(plan, scene, throw)
    settings = plan.settings
    limit = estimate_limit(plan.solver)
    if "error_estimate" in stats and stats["error_estimate"] > limit * settings["rtol"]:
        fixed_step = settings["solver"]
        kind = ("error estimate (its local errors summed)" if isinstance(plan.solver, SubsteppedLeapfrog)
                else "largest local error estimate")
        why = (f"{fixed_step}'s {kind}, {stats['error_estimate']:.3g} of the tether length, "
               f"exceeds {limit:g} × rtol = {limit * settings['rtol']:.3g}: its fixed step does not resolve the "
               "axial modes this run excites")
        if solver is None or solver == "auto":
            fallback = fallback_solver(scene, plan.model, settings["rtol"])
            first = stats
            plan = prepare(scene, plan.model, solver=fallback, **options)
            out, stats = _run(plan, scene, throw)
            stats["compile_seconds"] += first["compile_seconds"]
            stats["run_seconds"] += first["run_seconds"]
            stats[f"{fixed_step}_error_estimate"] = first["error_estimate"]
            model_rule = {k: settings[k] for k in ("model_rule", "accuracy", "model_error_estimate") if k in settings}
            settings = dict(plan.settings, **model_rule, fallback=f"{why}; rerun with {fallback}")
        else:
            warnings.warn(f"{why} (rtol not met; an adaptive solver, e.g. solver='auto', would)", stacklevel=2)
    model = plan.model
    nodes = out["nodes"]
    traj = Trajectory(
        t=out["t"], positions=nodes.positions, velocities=nodes.velocities, active=nodes.active,
        tensions=nodes.tensions, tension_platform=out["tension_platform"], tension_end_body=out["tension_end_body"],
        length=out["length"], energy=out["energy"], dissipated=out["dissipated"],
        deployer_work=out["deployer_work"], force_work=out["force_work"], remesh_energy=out["remesh_energy"],
        tether_mass=out["tether_mass"],
        stats=stats, settings=settings,
        scene_toml=(scene_file.text if scene_file else dump_scene(scene)) if plan.concrete else "",
    )
    if plan.concrete and (solver is None or solver == "auto"):
        if scene.variable_length or model.remeshes(scene):
            _warn_if_slack(traj)
        else:
            _warn_if_slack_uncalibrated(traj, scene)
    return traj


def _warn_if_slack(traj: Trajectory) -> None:
    """Warn where an automatically solved run of changing length went slack at its saves: there is no error
    estimate over such a run, and every miss of the tolerance measured on deployments and retrievals came with a
    slack spell (docs/benchmark.md, "Does auto meet its tolerance?")."""
    spells = slack(traj)["no_tension_spells"]
    traj.settings["slack_spells"] = spells
    if spells:
        first, last = spells[0]
        warnings.warn(
            f"the line was slack at the saves in {len(spells)} spell(s), the first from t = {first:.6g} s to "
            f"{last:.6g} s: a slack line's whips amplify the solver's local errors 10–1000× (measured on "
            "deployments and retrievals), so the run may be further than rtol from the converged motion; compare "
            "with a run at a tighter rtol", stacklevel=3)


# The tightest rtol at which the measured slack classes (`slack_class` 'slack': S4a's swing and whip, S4b's drop)
# met 10 × rtol under the automatic solver: S4a run for 20 s ended 0.23, 0.35 and 4 × rtol off at 1e-5, 1e-6 and
# 1e-8, 15 × at 1e-10 (Dopri8 after rk4: across the kinks its error falls as rtol^0.55, not as rtol).
SLACK_MEASURED_RTOL = 1e-8


def _warn_if_slack_uncalibrated(traj: Trajectory, scene: Scene) -> None:
    """Warn where an automatically solved run of fixed length went slack at its saves and the scene is not of a
    class whose slack spells were measured under the automatic solver (`slack_class`: the swings and drops on the
    ground, S4a and S4b, met 10 × rtol down to `SLACK_MEASURED_RTOL`), or is but asked a tighter rtol. The steps
    cross the tension law's kink at zero strain without locating it; a massless line snapping taut in free space
    ended 110–650 × rtol off (docs/benchmark.md, "Does auto meet its tolerance?")."""
    kind, reason = slack_class(scene)
    rtol = traj.settings["rtol"]
    if kind == "slack" and rtol >= SLACK_MEASURED_RTOL * (1.0 - 1e-9):
        return
    spells = slack(traj)["no_tension_spells"]
    traj.settings["slack_spells"] = spells
    if spells:
        first, last = spells[0]
        if kind == "slack":
            why = (f"at rtol {rtol:g}, below the {SLACK_MEASURED_RTOL:g} down to which this class of slack spells "
                   "was measured within 10 × rtol (S4a's whip ended 15 × rtol off at 1e-10: across the kinks the "
                   "error falls slower than rtol)")
        else:
            why = (f"on a scene whose slack spells no measurement covers "
                   f"({reason or 'the rule predicted this line taut'}; a line snapping taut in free space ended "
                   "110–650 × rtol from the converged motion under the automatic solver)")
        warnings.warn(
            f"the line was slack at the saves in {len(spells)} spell(s), the first from t = {first:.6g} s to "
            f"{last:.6g} s, {why}: the solver steps across the tension law's kink at zero strain rather than "
            "locating it; compare with a run at a tighter rtol", stacklevel=3)


def _run(plan, scene, throw):
    """The solve of `plan`, and its stats (empty under tracing, where the counts are tracers)."""
    if not plan.concrete:
        return plan.fn(scene, *plan.args, throw, *plan.extra), {}
    model, settings = plan.model, plan.settings
    out, compile_seconds, run_seconds = compiled_call(plan.fn, (scene,) + plan.args + (False,) + plan.extra)
    stats = {k: int(v) for k, v in out["stats"].items()}
    stats.update(compile_seconds=compile_seconds, run_seconds=run_seconds, inserted=int(out["inserted"]),
                 removed=int(out["removed"]))
    if "error_estimate" in out:
        stats["error_estimate"] = float(out["error_estimate"])
    reason = failure_reason(out["result"], scene, model, settings.get("max_remesh"))
    stats["result"] = reason or "successful"
    if throw and reason:
        raise SimulationError(
            f"{model.spec} with {settings['solver']} stopped at t = {float(out['t_reached']):.6g} s of "
            f"[{settings['t0']:g}, {settings['t1']:g}] after {stats['num_steps']} steps "
            f"({stats['num_accepted_steps']} accepted, {stats['num_rejected_steps']} rejected): {reason}"
        )
    return out, stats
