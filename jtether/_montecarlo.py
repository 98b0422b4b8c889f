"""Monte Carlo sweeps: one scene over sampled parameters, batched (`lax.map`, `vmap` or a loop over one compiled
run), sharded over the devices present, written in chunks that an interrupted sweep resumes from
(docs/montecarlo.md).

The default batch mode, 'auto', is `lax.map` in groups of 4 for an implicit solver and `vmap` (one lockstep batch
a chunk of 64) for an explicit one, from experiments/mc_batching.py (256 runs on this 2-core CPU, shared with
other jobs; experiments/results/mc_batching.json, docs/montecarlo.md): for the elastic dumbbell with Tsit5 (a
6-component state, where per-step overhead dominates) `vmap` gave 17× the throughput of a loop over one compiled
run and `lax.map` 2.4–14× (batch size 1–32); for a 10-bead chain with Kvaerno5 `lax.map` of 4 beat `vmap` in
each of four runs (23.9 against 18.6, 28.1 against 23.3, 29.7 against 24.9 and 32.3 against 28.3 runs/s) and
`lax.map` of 8. Adaptive solves under `vmap` run in lockstep, so a batch takes as many steps as its slowest
member, and one sample that fails at `max_steps` holds its batch until then; small `lax.map` groups bound that.
"""

import dataclasses
import json
import math
import os
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from . import _defaults, _results
from ._models import AbstractTetherModel
from ._prepare import prepare
from ._results import RESULTS
from ._run_report import energy_scale_terms
from ._scene import Scene
from ._scene_file import SceneFile, dump_scene
from ._solve import compiled_call
from ._uncertainty import Uncertainty, as_key, resolve, sample, set_parameters

BATCH_MODES = _defaults.BATCH_MODES
DEFAULT_BATCH = _defaults.BATCH
DEFAULT_BATCH_SIZE = _defaults.BATCH_SIZE

STATUSES = ("ok", "solver_failure", "capacity_exceeded", "out_of_remesh_attempts", "nan", "length_limit")
# The status of each of jtether's own results; every other unsuccessful result is a 'solver_failure'.
_STATUS_OF = ((RESULTS.capacity_exceeded, "capacity_exceeded"),
              (RESULTS.remesh_attempts_exhausted, "out_of_remesh_attempts"), (RESULTS.state_not_finite, "nan"),
              (RESULTS.initial_state_not_finite, "nan"), (RESULTS.length_limit_reached, "length_limit"))
SUMMARIES = {
    "theta_final": "in-plane libration θ at t1 [rad]",
    "phi_final": "out-of-plane libration φ at t1 [rad]",
    "theta_max": "max |θ| over the saved times [rad]",
    "tension_max": "peak segment tension over the saved times [N]",
    "tension_min": "minimum segment tension over the saved times [N] (≤ 0: the tether went slack)",
    "deployment_time": "first saved time [s] the deployed length is within 0.1 % (of the change) of the "
                       "deployer's final_length; NaN for a fixed length or if never reached",
    "budget_error": "energy budget change (energy + dissipated − deployer work − external forces' work − remesh) over "
                    "the run's energy scale (as `jtether run` reports it: never 0 for a scene with a field)",
}
_AXIS = "samples"


def _energy_scale(scene: Scene, out: dict) -> jax.Array:
    """The energy scale [J] of the budget, as `jtether run` reports it (`_run_report.energy_scale`): never 0 for
    a scene with a field, where |E(0)| can be."""
    terms = energy_scale_terms(out, scene, jnp)
    scale = jnp.max(jnp.stack([jnp.asarray(v, float) for v in terms.values()]))
    return jnp.where(scale > 0, scale, 1.0)


def _summaries(scene: Scene, out: dict) -> dict[str, jax.Array]:
    """Per-run summaries (see `SUMMARIES`), the status index into `STATUSES`, the raw failure code, and θ(t)."""
    nodes = out["nodes"]
    platform_row = jnp.sum(nodes.active, -1) - 1
    platform = jnp.take_along_axis(nodes.positions, platform_row[:, None, None], axis=1)[:, 0]
    d = nodes.positions[:, 0] - platform
    theta = jnp.arctan2(d[:, 0], d[:, 2])
    phi = jnp.arcsin(d[:, 1] / jnp.linalg.norm(d, axis=-1))
    segment = nodes.active[:, :-1] & nodes.active[:, 1:]
    budget = out["energy"] + out["dissipated"] - out["deployer_work"] - out["force_work"] - out["remesh_energy"]
    t = out["t"]
    deployment_time = jnp.asarray(jnp.nan)
    final_length = getattr(scene.deployer, "final_length", None)
    if scene.variable_length and final_length is not None:
        reached = jnp.abs(out["length"] - final_length) <= 1e-3 * jnp.abs(final_length - scene.tether.length)
        deployment_time = jnp.where(jnp.any(reached), t[jnp.argmax(reached)], jnp.nan)
    summaries = dict(
        theta_final=theta[-1], phi_final=phi[-1], theta_max=jnp.max(jnp.abs(theta)),
        tension_max=jnp.max(jnp.where(segment, nodes.tensions, -jnp.inf)),
        tension_min=jnp.min(jnp.where(segment, nodes.tensions, jnp.inf)),
        deployment_time=deployment_time,
        budget_error=(budget[-1] - budget[0]) / _energy_scale(scene, out),
    )
    result = out["result"]
    finite = jnp.all(jnp.isfinite(theta)) & jnp.all(jnp.isfinite(budget)) & jnp.all(
        jnp.where(segment, jnp.isfinite(nodes.tensions), True))
    result = RESULTS.where((result == RESULTS.successful) & ~finite, RESULTS.state_not_finite, result)
    status = jnp.where(result == RESULTS.successful, STATUSES.index("ok"), STATUSES.index("solver_failure"))
    for item, name in _STATUS_OF:
        status = jnp.where(result == item, STATUSES.index(name), status)
    ok = status == 0
    summaries = {k: jnp.where(ok, v, jnp.nan) for k, v in summaries.items()}
    return dict(summaries=summaries, status=status, code=_results.code(result),
                theta=jnp.where(jnp.isfinite(theta), theta, jnp.nan))


def _run_one(fn, scene, args, extra, values):
    """One sample: the scene with `values` set, solved by `fn` (`solve` or `solve_remeshing`) with throw=False."""
    scene = set_parameters(scene, values)
    return _summaries(scene, fn(scene, *args, False, *extra))


def _run_batch(fn, mode, batch_size, mesh, scene, args, extra, values):
    """All samples of `values` (leading axis), by `vmap` or `lax.map`, and over `mesh` (a shard of the samples a
    device) when one is given."""
    dynamic, static = eqx.partition((scene, args, extra), eqx.is_array)

    def run(dyn, vals):
        s, a, e = eqx.combine(dyn, static)
        one = lambda v: _run_one(fn, s, a, e, v)  # noqa: E731
        return jax.vmap(one)(vals) if mode == "vmap" else jax.lax.map(one, vals, batch_size=batch_size)

    if mesh is None:
        return run(dynamic, values)
    # A leading device axis, sharded over the mesh (GSPMD partitions the vmap over it: each device runs its own
    # share, in lockstep with the others only in the loop conditions). `shard_map` would be the explicit form, but
    # lineax's linear solves (in the initial equilibrium and the implicit solvers) reject its typed shapes.
    sharding = NamedSharding(mesh, PartitionSpec(_AXIS))
    per_device = jax.tree_util.tree_map(
        lambda a: jax.lax.with_sharding_constraint(a.reshape((mesh.size, -1) + a.shape[1:]), sharding), values)
    out = jax.vmap(lambda v: run(dynamic, v))(per_device)
    return jax.tree_util.tree_map(lambda a: a.reshape((-1,) + a.shape[2:]), out)


@dataclasses.dataclass(frozen=True)
class MonteCarloResult:
    """The outcome of a sweep, one entry a sample.

    - `values`: the sampled parameters, path -> (n,) in their SI units.
    - `summaries`: name -> (n,), see `SUMMARIES` (NaN for a failed sample).
    - `t` (n_saves,) [s] and `theta` (n, n_saves) [rad]: the libration history of every sample.
    - `status`: (n,) one of `STATUSES`; `code`: the integer code of the run's result (`jtether.RESULTS`, which
      extends diffrax's); `reasons`: the failure in words ('' for ok).
    - `settings`: how the sweep was run (scene and uncertainty text, key, model, solver, tolerances, batching);
      `stats`: wall times (not part of the result's identity).
    """

    values: dict[str, np.ndarray]
    summaries: dict[str, np.ndarray]
    t: np.ndarray
    theta: np.ndarray
    status: np.ndarray
    code: np.ndarray
    settings: dict[str, Any]
    stats: dict[str, float] = dataclasses.field(default_factory=dict)

    @property
    def n(self) -> int:
        return int(self.status.shape[0])

    @property
    def ok(self) -> np.ndarray:
        return self.status == "ok"

    @property
    def n_failed(self) -> int:
        return int(np.sum(~self.ok))

    @property
    def reasons(self) -> list[str]:
        return [_reason(str(s), int(c), self.settings) for s, c in zip(self.status, self.code)]

    def percentiles(self, q: Sequence[float] = (5, 50, 95)) -> dict[str, dict[str, float]]:
        """Percentiles `q` of each summary over the successful samples (NaN where none has a value)."""
        out = {}
        for name, values in self.summaries.items():
            finite = values[np.isfinite(values)]
            out[name] = {f"p{p:g}": float(np.percentile(finite, p)) if finite.size else math.nan for p in q}
        return out

    def report(self) -> dict[str, Any]:
        """Percentiles, failure count and the failed samples with their reasons (JSON-ready)."""
        reasons = self.reasons
        return dict(n=self.n, n_failed=self.n_failed,
                    status_counts={s: int(np.sum(self.status == s)) for s in STATUSES},
                    percentiles=self.percentiles(),
                    failures=[dict(index=i, status=str(self.status[i]), reason=reasons[i])
                              for i in np.nonzero(~self.ok)[0].tolist()])


def _reason(status: str, code: int, settings: dict) -> str:
    return _results.describe(code, capacity=settings.get("capacity"), max_remesh=settings.get("max_remesh"))


def _atomic_write(path: Path, write: Callable[[Any], None], mode: str = "wb") -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as f:
            write(f)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it private; give it what the umask allows
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _json_ready(value):
    """`value` with every non-finite float as None (JSON's null: a bare NaN is not JSON) and numpy scalars as
    Python numbers."""
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _write_json(path: Path, value) -> None:
    _atomic_write(path, lambda f: json.dump(_json_ready(value), f, indent=1, allow_nan=False), "w")


# Settings compared to resume a sweep: all but the scene file's text, which is kept for the record (a comment or a
# reordered key changes the text, not the sweep); the parsed scene is compared instead, as `scene` (its canonical
# TOML, `dump_scene`).
_NOT_COMPARED = {"scene_toml"}


def _differing_settings(previous: dict, settings: dict) -> list[str]:
    ignored = set(_NOT_COMPARED) if "scene" in previous else {"scene"}  # a settings.json from before `scene`
    return sorted(k for k in (set(previous) | set(settings)) - ignored
                  if previous.get(k) != _json_ready(settings.get(k)))


def _key_data(key) -> list[int]:
    key = as_key(key)
    raw = jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key
    return [int(x) for x in np.asarray(raw).ravel()]


def _mesh(devices) -> Mesh | None:
    devices = list(jax.local_devices() if devices is None else devices)
    if not devices:
        raise ValueError("devices must name at least one device")
    if any(d.process_index != jax.process_index() for d in devices):
        raise ValueError("devices must be this process's (jax.local_devices()): in a sweep over several processes "
                         "each runs its own chunks on its own devices")
    return Mesh(np.array(devices), (_AXIS,)) if len(devices) > 1 else None


def resolved_batch(batch: str, plan) -> str:
    """The batch mode `batch` means for a prepared sweep: 'auto' is 'map' for an implicit solver and 'vmap'
    otherwise (module docstring); the others are themselves."""
    if batch != "auto":
        return batch
    return "map" if isinstance(plan.solver, dfx.AbstractImplicitSolver) else "vmap"


def run_samples(
    scene: Scene | SceneFile,
    model: AbstractTetherModel | str,
    values: dict[str, Any],
    *,
    t1: float,
    solver: dfx.AbstractSolver | str | None = None,
    batch: str = DEFAULT_BATCH,
    batch_size: int = DEFAULT_BATCH_SIZE,
    devices: Sequence[jax.Device] | None = None,
    t0: float = 0.0,
    n_saves: int = _defaults.N_SAVES,
    rtol: float | None = None,
    atol: float | None = None,
    dt0: float | None = None,
    max_steps: int = _defaults.MAX_STEPS,
    capacity: int | None = None,
    max_remesh: int | None = None,
    accuracy: float = _defaults.ACCURACY,
) -> MonteCarloResult:
    """Run `scene` once for each row of `values` (scene path -> (n,) array of parameter values, SI units), in
    memory; the engine of `monte_carlo`, also useful for a chosen design of experiments. Arguments as
    `monte_carlo`; `settings` of the result holds no key."""
    scene_file = scene if isinstance(scene, SceneFile) else None
    scene = scene_file.scene if scene_file else scene
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be a jtether.Scene or SceneFile; got {type(scene).__name__}")
    for path in values:
        resolve(scene, path)
    values = {p: jnp.asarray(v, float) for p, v in values.items()}
    sizes = {p: v.shape for p, v in values.items()}
    if any(len(s) != 1 for s in sizes.values()) or len({s for s in sizes.values()}) != 1:
        raise ValueError(f"values must be 1-D arrays of one length; got shapes {sizes}")
    if batch not in BATCH_MODES:
        raise ValueError(f"batch must be one of {BATCH_MODES}; got {batch!r}")
    if not isinstance(batch_size, int) or isinstance(batch_size, bool) or batch_size < 1:
        raise ValueError(f"batch_size must be an integer ≥ 1; got {batch_size!r}")
    plan = prepare(scene, model, t1=t1, t0=t0, n_saves=n_saves, solver=solver, rtol=rtol, atol=atol, dt0=dt0,
                   max_steps=max_steps, capacity=capacity, max_remesh=max_remesh, accuracy=accuracy, sweep=True)
    batch = resolved_batch(batch, plan)
    fn, args, extra = plan.fn, plan.args, plan.extra
    settings = dict(plan.settings, batch=batch, batch_size=batch_size)
    n = next(iter(sizes.values()))[0]
    start = time.perf_counter()
    compile_seconds = 0.0
    if batch == "loop":
        outs = []
        for i in range(n):
            out, c, _ = compiled_call(_run_one, (fn, scene, args, extra, {p: v[i] for p, v in values.items()}))
            outs.append(out)
            compile_seconds += c
        out = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *outs)
    else:
        mesh = _mesh(devices)
        pad = 0 if mesh is None else -n % mesh.size
        padded = {p: jnp.concatenate([v, jnp.repeat(v[-1:], pad)]) for p, v in values.items()}
        out, compile_seconds, _ = compiled_call(_run_batch, (fn, batch, batch_size, mesh, scene, args, extra,
                                                             padded))
        out = jax.tree_util.tree_map(lambda a: a[:n], out)
    run_seconds = time.perf_counter() - start - compile_seconds
    return MonteCarloResult(
        values={p: np.asarray(v) for p, v in values.items()},
        summaries={k: np.asarray(v) for k, v in out["summaries"].items()},
        t=np.asarray(plan.ts), theta=np.asarray(out["theta"]),
        status=np.asarray(STATUSES)[np.asarray(out["status"])], code=np.asarray(out["code"]),
        settings=settings, stats=dict(compile_seconds=compile_seconds, run_seconds=run_seconds),
    )


_RUN_OPTIONS = {"t0", "n_saves", "rtol", "atol", "dt0", "max_steps", "capacity", "max_remesh", "accuracy"}


def _chunk_path(out_dir: Path, index: int) -> Path:
    return out_dir / f"chunk_{index:05d}.npz"


def _write_chunk(path: Path, start: int, result: MonteCarloResult) -> None:
    arrays = {"index": np.arange(start, start + result.n), "t": result.t, "theta": result.theta,
              "status": result.status.astype(str), "code": result.code}
    arrays.update({f"value:{p}": v for p, v in result.values.items()})
    arrays.update({f"summary:{k}": v for k, v in result.summaries.items()})
    _atomic_write(path, lambda f: np.savez(f, **arrays))


def _read_chunk(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def monte_carlo(
    scene: Scene | SceneFile,
    model: AbstractTetherModel | str,
    uncertainty: Uncertainty | None,
    n: int,
    key: jax.Array | int,
    *,
    t1: float,
    solver: dfx.AbstractSolver | str | None = None,
    batch: str = DEFAULT_BATCH,
    batch_size: int = DEFAULT_BATCH_SIZE,
    chunk_size: int = 64,
    out_dir: str | Path | None = None,
    devices: Sequence[jax.Device] | None = None,
    progress: bool = False,
    **run_options,
) -> MonteCarloResult:
    """Run `scene` with `model` for `n` parameter sets drawn from `uncertainty` with PRNG `key`.

    **Arguments:**

    - `scene`: a `Scene` or a `SceneFile` (whose `[uncertainty]` is used when `uncertainty` is None).
    - `model`: a model or spec (as `simulate`'s, or 'auto': `default_model` of the nominal scene at `accuracy`);
      a model sized from the scene (a bead chain under a changing length) is sized for the *nominal* scene (pass
      `capacity` if samples deploy further).
    - `uncertainty`: the distributions (`Uncertainty`); `n`: the number of samples; `key`: a PRNG key or int seed.
    - `t1`: end time [s]; `solver`: a diffrax solver or name ('auto' picks it from the nominal scene).
    - `batch`: 'auto' (the default: 'map' for an implicit solver, 'vmap' otherwise, as measured fastest here,
      see the module docstring), 'vmap' (one lockstep batch a chunk), 'map' (`lax.map` in groups of
      `batch_size`, default 4) or 'loop' (a Python loop over one compiled run). `settings` records the mode run.
    - `chunk_size`: samples a chunk; each chunk is one compiled call and, with `out_dir`, one file.
    - `out_dir`: where to write `settings.json` (the scene, its text, uncertainty, key and all settings), one
      `chunk_NNNNN.npz` a chunk (written atomically: a temporary file, then `os.replace`) and `summary.json`.
      A sweep whose directory already holds chunks with the same settings skips them: an interrupted sweep
      resumes where it stopped, and its result equals an uninterrupted one. Other settings raise `ValueError`;
      the scene is compared parsed, not as text (a comment added to the file does not block a resume). The JSON
      files hold null for a missing number (a percentile over no successful sample), never a bare NaN.
    - `devices`: the devices to shard the samples over (default: this process's, `jax.local_devices()`: all of
      them in a single process); with more than one, each chunk is split over a `Mesh` of them along the sample
      axis. 'loop' uses one device.
    - `progress`: a tqdm bar over the chunks.
    - `run_options`: `t0`, `n_saves`, `rtol`, `atol`, `dt0`, `max_steps`, `capacity`, `max_remesh`,
      `accuracy`, as in `simulate` (with its defaults).

    A sample whose solve fails (max_steps, step-size collapse, capacity exceeded, non-finite state) gets its
    status and reason in the result and NaN summaries; it does not stop or spoil the others.

    Over several processes (after `jax.distributed.initialize`, e.g. `jtether mc --processes`): process i of P
    runs chunks i, i + P, i + 2P, … and then reads the others' chunks from `out_dir` (required, and shared by
    all), so every process returns the whole result; process 0 writes `settings.json` (the others check theirs
    against it) and `summary.json`; `stats` count this process's share. A resumed distributed sweep skips the
    chunks already written, as a single-process one does.
    """
    scene_file = scene if isinstance(scene, SceneFile) else None
    base = scene_file.scene if scene_file else scene
    if not isinstance(base, Scene):
        raise ValueError(f"scene must be a jtether.Scene or SceneFile; got {type(base).__name__}")
    if uncertainty is None:
        uncertainty = scene_file.uncertainty if scene_file else None
        if uncertainty is None:
            raise ValueError("no uncertainty: pass one, or a scene file with an [uncertainty] section")
    if not isinstance(uncertainty, Uncertainty):
        raise ValueError(f"uncertainty must be a jtether.Uncertainty; got {uncertainty!r}")
    uncertainty.check(base)
    if not isinstance(chunk_size, int) or isinstance(chunk_size, bool) or chunk_size < 1:
        raise ValueError(f"chunk_size must be an integer ≥ 1; got {chunk_size!r}")
    processes, process = jax.process_count(), jax.process_index()
    if processes > 1:
        if out_dir is None:
            raise ValueError(f"a sweep over {processes} processes (jax.distributed) shares its chunks through "
                             "out_dir: pass one (a directory every process can read)")
    values = sample(key, uncertainty, n)
    scene_text = scene_file.text if scene_file else dump_scene(base)
    unknown = sorted(set(run_options) - _RUN_OPTIONS)
    if unknown:
        raise ValueError(f"unknown run option(s) {', '.join(unknown)}; accepted: {', '.join(sorted(_RUN_OPTIONS))}")
    # Validate everything (and fix the settings) before the first compile.
    plan = prepare(base, model, t1=t1, solver=solver, sweep=True, **run_options)
    batch = resolved_batch(batch, plan)
    settings = dict(plan.settings, batch=batch, batch_size=batch_size, n=n, chunk_size=chunk_size,
                    key=_key_data(key), scene=dump_scene(base), scene_toml=scene_text,
                    uncertainty_toml=uncertainty.to_toml())
    out_dir = Path(out_dir) if out_dir is not None else None
    if out_dir is not None:
        settings_path = out_dir / "settings.json"
        if process > 0:
            # Process 0 writes the settings of a new sweep; the others check theirs against them, so processes
            # started with other arguments stop here rather than mix their chunks.
            _wait_for(settings_path)
        if settings_path.exists():
            try:
                previous = json.loads(settings_path.read_text())
            except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
                raise ValueError(f"{settings_path} cannot be read as a sweep's settings ({e}); use another "
                                 "out_dir") from None
            differ = _differing_settings(previous, settings)
            if differ:
                raise ValueError(f"{out_dir} holds a sweep with other settings ({', '.join(differ)}): resume it "
                                 "with the same ones, or use another out_dir")
        else:
            _write_json(settings_path, settings)

    n_chunks = -(-n // chunk_size)
    chunks, stats = {}, dict(compile_seconds=0.0, run_seconds=0.0, chunks_resumed=0, chunks_of_others=0)
    # Under jax.distributed, process i of P runs the chunks c ≡ i (mod P) and reads the others' from out_dir.
    mine = range(process, n_chunks, processes)
    if progress:
        from tqdm import tqdm

        mine = tqdm(mine, desc="monte carlo", unit="chunk")
    for c in mine:
        start, stop = c * chunk_size, min(n, (c + 1) * chunk_size)
        path = _chunk_path(out_dir, c) if out_dir is not None else None
        if path is not None and path.exists():
            chunks[c] = _read_chunk(path)
            stats["chunks_resumed"] += 1
            continue
        part = run_samples(base, model, {p: v[start:stop] for p, v in values.items()}, t1=t1, solver=solver,
                           batch=batch, batch_size=batch_size, devices=devices, **run_options)
        stats["compile_seconds"] += part.stats["compile_seconds"]
        stats["run_seconds"] += part.stats["run_seconds"]
        if path is not None:
            _write_chunk(path, start, part)
            chunks[c] = _read_chunk(path)
        else:
            chunks[c] = dict({"t": part.t, "theta": part.theta, "status": part.status, "code": part.code},
                             **{f"value:{p}": v for p, v in part.values.items()},
                             **{f"summary:{k}": v for k, v in part.summaries.items()})
    for c in range(n_chunks):
        if c not in chunks:
            chunks[c] = _read_chunk(_wait_for(_chunk_path(out_dir, c)))
            stats["chunks_of_others"] += 1
    chunks = [chunks[c] for c in range(n_chunks)]
    cat = {k: np.concatenate([ch[k] for ch in chunks]) for k in chunks[0] if k not in ("t", "index")}
    result = MonteCarloResult(
        values={k.split(":", 1)[1]: v for k, v in cat.items() if k.startswith("value:")},
        summaries={k.split(":", 1)[1]: v for k, v in cat.items() if k.startswith("summary:")},
        t=chunks[0]["t"], theta=cat["theta"], status=cat["status"].astype(str), code=cat["code"],
        settings=settings, stats=stats,
    )
    if out_dir is not None and process == 0:
        _write_json(out_dir / "summary.json", result.report())
    return result


def _wait_for(path: Path, poll_seconds: float = 0.2) -> Path:
    """`path` once another process of a distributed sweep has written it (atomically: it exists only whole). A
    process that dies stops the others through JAX's coordination service (its heartbeat); one that ends with an
    error leaves them waiting until the service's shutdown barrier aborts them (docs/montecarlo.md)."""
    while not path.exists():
        time.sleep(poll_seconds)
    return path
