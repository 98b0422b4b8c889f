"""`simulate`: integrate a scene with a model, in the spirit of `diffrax.diffeqsolve`."""

import time as _time
from typing import Any

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ._models import AbstractTetherModel, Bead, ElasticDumbbell, RigidDumbbell
from ._models._base import scales
from ._scene import Scene
from ._scene_file import SceneFile, dump_scene
from ._trajectory import Trajectory
from ._validation import check_real, is_concrete

# A scene is stiff when its fastest mode is this many times faster than its slow (libration) time scale: above it
# an explicit solver's stability limit, not accuracy, sets the step, and an implicit solver is chosen.
STIFFNESS_RATIO_IMPLICIT = 1.0e3


class SimulationError(RuntimeError):
    """A solve that did not reach t1: says where it stopped, after how many steps, and why."""


def model_from_spec(spec: str) -> AbstractTetherModel:
    """'bead:N', 'dumbbell' (rigid) or 'dumbbell:elastic'."""
    name, _, arg = spec.partition(":")
    if name == "bead":
        try:
            n = int(arg)
        except ValueError:
            raise ValueError(f"model 'bead:N' needs an integer N ≥ 1; got {spec!r}") from None
        return Bead(n)
    if name == "dumbbell" and arg in ("", "rigid"):
        return RigidDumbbell()
    if name == "dumbbell" and arg == "elastic":
        return ElasticDumbbell()
    raise ValueError(f"unknown model {spec!r}; accepted: 'bead:N' (N ≥ 1), 'dumbbell', 'dumbbell:elastic'")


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


def stiffness_ratio(scene: Scene, model: AbstractTetherModel) -> float:
    """Fastest natural frequency times the slow time scale (≈ 1/ω in orbit)."""
    _, slow = scales(scene)
    return model.max_frequency(scene) * float(slow)


def default_solver(scene: Scene, model: AbstractTetherModel) -> tuple[str, dfx.AbstractSolver]:
    """Kvaerno5 with a Newton root finder for stiff scenes, Tsit5 otherwise (see `STIFFNESS_RATIO_IMPLICIT`)."""
    name = "kvaerno5" if stiffness_ratio(scene, model) > STIFFNESS_RATIO_IMPLICIT else "tsit5"
    return name, SOLVERS[name]()


def _resolve_solver(solver, scene, model):
    if solver is None or solver == "auto":
        return default_solver(scene, model)
    if isinstance(solver, str):
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r}; accepted: 'auto', {', '.join(map(repr, SOLVERS))}")
        return solver, SOLVERS[solver]()
    if isinstance(solver, dfx.AbstractSolver):
        return type(solver).__name__, solver
    raise ValueError(f"solver must be a name or a diffrax solver; got {solver!r}")


def _solve(scene, model, solver, controller, t0, t1, ts, dt0, max_steps, progress_meter, adjoint, throw):
    y0 = model.initial_state(scene)
    saveat = dfx.SaveAt(subs=[dfx.SubSaveAt(ts=ts), dfx.SubSaveAt(t1=True)])
    sol = dfx.diffeqsolve(
        dfx.ODETerm(model.vector_field), solver, t0, t1, dt0, y0, args=scene, saveat=saveat,
        stepsize_controller=controller, max_steps=max_steps, progress_meter=progress_meter, adjoint=adjoint,
        throw=throw,
    )
    ts_saved, ys = sol.ts[0], sol.ys[0]

    def diagnostics(t, y):
        nodes = model.observe(t, y, scene)
        return (nodes, model.energy(t, y, scene), model.dissipated(t, y, scene),
                jnp.asarray(model.deployed_length(t, y, scene), float))

    nodes, energy, dissipated, length = jax.vmap(diagnostics)(ts_saved, ys)
    finite = jnp.all(jnp.isfinite(nodes.positions[-1]))
    return dict(t=ts_saved, nodes=nodes, energy=energy, dissipated=dissipated, length=length,
                t_reached=sol.ts[1][0], result=sol.result, stats=sol.stats, finite=finite)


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
    model: AbstractTetherModel | str = "bead:10",
    *,
    t1: float,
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
) -> Trajectory:
    """Integrate `scene` with `model` from `t0` to `t1` [s].

    **Arguments:**

    - `scene`: a `Scene` (or a parsed `SceneFile`).
    - `model`: a model instance or spec ('bead:N', 'dumbbell', 'dumbbell:elastic').
    - `t1`, `t0`: end and start times [s]; `ts`: save times (default `n_saves` equally spaced).
    - `solver`: a diffrax solver, a name ('tsit5', 'dopri5', 'dopri8', 'kvaerno3', 'kvaerno5') or None/'auto' for
      the scene's default (`default_solver`).
    - `rtol`, `atol`: tolerances of the PID step-size controller, applied to the scaled state (positions in tether
      lengths, velocities in tether lengths per slow time unit).
    - `dt0`: first step (None: diffrax's automatic choice); `max_steps`: step cap.
    - `throw`: raise `SimulationError` if the solve does not reach `t1` (else return what was saved, with the
      failure in `stats['result']`).
    - `progress`: show a tqdm progress bar.
    - `adjoint`: a diffrax adjoint (default: `RecursiveCheckpointAdjoint`, exact reverse-mode gradients).

    Works under `jax.jit`/`jax.grad`/`jax.vmap` too; outside them, compiled solves are cached by shape and reused.
    """
    scene_file = scene if isinstance(scene, SceneFile) else None
    scene = scene_file.scene if scene_file else scene
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be a jtether.Scene or SceneFile; got {type(scene).__name__}")
    model = model_from_spec(model) if isinstance(model, str) else model
    if not isinstance(model, AbstractTetherModel):
        raise ValueError(f"model must be a tether model or a spec string; got {model!r}")
    concrete = is_concrete((scene, t0, t1, ts))
    if concrete:
        model.check_scene(scene)
        check_real("t1", t1, low=float(t0), low_open=True)
        check_real("rtol", rtol, low=0.0, low_open=True, high=1.0)
        check_real("atol", atol, low=0.0, low_open=True, high=1.0)
        if not isinstance(max_steps, int) or max_steps < 1:
            raise ValueError(f"max_steps must be an integer ≥ 1; got {max_steps!r}")
        if ts is None and (not isinstance(n_saves, int) or n_saves < 2):
            raise ValueError(f"n_saves must be an integer ≥ 2; got {n_saves!r}")
    solver_name, solver = _resolve_solver(solver, scene, model)
    t0, t1 = jnp.asarray(t0, float), jnp.asarray(t1, float)
    ts = jnp.linspace(t0, t1, n_saves) if ts is None else jnp.asarray(ts, float)
    if concrete:
        check_real("ts", ts, low=float(t0), high=float(t1))
        if np.any(np.diff(np.asarray(ts)) < 0):
            raise ValueError("ts must be non-decreasing")
    controller = dfx.PIDController(rtol=jnp.asarray(rtol, float), atol=jnp.asarray(atol, float))
    meter = dfx.TqdmProgressMeter() if progress else dfx.NoProgressMeter()
    adjoint = dfx.RecursiveCheckpointAdjoint() if adjoint is None else adjoint
    args = (scene, model, solver, controller, t0, t1, ts, dt0, max_steps, meter, adjoint)
    settings = dict(model=model.spec, solver=solver_name, rtol=float(rtol) if concrete else None,
                    atol=float(atol) if concrete else None, t0=float(t0) if concrete else None,
                    t1=float(t1) if concrete else None, n_saves=int(ts.shape[0]), max_steps=max_steps,
                    dt0=dt0 if dt0 is None or concrete else None)

    if not concrete:
        out = _solve(*args, throw)
        timing = {}
    else:
        out, compile_seconds, run_seconds = _compiled_call(_solve, args + (False,))
        timing = dict(compile_seconds=compile_seconds, run_seconds=run_seconds)
    stats = {}  # under tracing the counts are tracers: they are reported only for concrete runs
    if concrete:
        stats = {k: int(v) for k, v in out["stats"].items()}
        stats.update(timing, result=dfx.RESULTS[out["result"]] or "successful")
        failed = out["result"] != dfx.RESULTS.successful
        if throw and (bool(failed) or not bool(out["finite"])):
            reason = dfx.RESULTS[out["result"]] if bool(failed) else "the state became non-finite (NaN or inf)"
            raise SimulationError(
                f"{model.spec} with {solver_name} stopped at t = {float(out['t_reached']):.6g} s of "
                f"[{float(t0):g}, {float(t1):g}] after {stats['num_steps']} steps ({stats['num_accepted_steps']} "
                f"accepted, {stats['num_rejected_steps']} rejected): {reason}"
            )
    nodes = out["nodes"]
    platform = jnp.take_along_axis(nodes.tensions, (jnp.sum(nodes.active, -1) - 2)[:, None], axis=1)[:, 0]
    return Trajectory(
        t=out["t"], positions=nodes.positions, velocities=nodes.velocities, active=nodes.active,
        tensions=nodes.tensions, tension_platform=platform, length=out["length"], energy=out["energy"],
        dissipated=out["dissipated"], stats=stats, settings=settings,
        scene_toml=(scene_file.text if scene_file else dump_scene(scene)) if concrete else "",
    )
