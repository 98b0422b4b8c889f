"""Speed against error on S1-stiff (20 km, EA 2e6 N, one orbit): the strain model (strain:10) under the
implicit–explicit KenCarp solvers (axial part implicit, docs/strain.md §7) against the best single-rate methods on
the bead chain (bead:10) and on strain:10 itself, and the floor of each.

Error: the largest end-body distance over 101 saves, over L, against the same model under Dopri8 at rtol 1e-12
(`solver error`) and against hermite:4 at rtol 1e-11 (`total error`: the models' lumping errors are ~1e-9 here).
Run time: median of `--repeats` compiled runs, all in this one process.

The floor of a run is its steps × its evaluations a step × the cost of one evaluation, the evaluations timed alone
(`eval_microseconds`: the vector field and, for KenCarp, the stiff part, each in a compiled loop of 20 000): what
the method would cost if nothing but the model's own arithmetic were paid.

Run:  python experiments/strain_solvers.py [--quick]     Writes results/strain_solvers.json.
"""

import argparse
import statistics
import time
from pathlib import Path

import equinox as eqx
import jax
import numpy as np

import jtether as jt
from hermite_solvers import distance
from results_io import write_json_atomic
from work_precision import machine_info

RESULTS = Path(__file__).parent / "results"
SCENE = Path(__file__).parent.parent / "examples" / "scenes" / "s1_stiff.toml"
N_SAVES = 101
# (model, solver, tolerances)
GRID = (("bead:10", "leapfrog", (1e-6,)), ("bead:10", "rk4", (1e-6,)), ("bead:10", "kvaerno5", (1e-5, 1e-6, 1e-7)),
        ("strain:10", "leapfrog", (1e-6,)), ("strain:10", "kvaerno5", (1e-5, 1e-6, 1e-7)),
        ("strain:10", "kencarp4", (1e-4, 1e-5, 1e-6, 1e-7)), ("strain:10", "kencarp5", (1e-5, 1e-6)),
        ("strain:10", "kencarp3", (1e-5, 1e-6)))
# Evaluations a step: KenCarp3/4/5 have 4/6/8 stages, each an explicit and a stiff evaluation, the stiff ones
# solved by Newton (each iteration an axial solve of 3·2 + 1 products, `StiffBlockTridiagonal`: not in the floor).
STAGES = {"kencarp3": 4, "kencarp4": 6, "kencarp5": 8}


def run(scene, t1, model, solver, rtol, repeats, max_steps=400_000):
    kw = dict(solver=solver, t1=t1, n_saves=N_SAVES, rtol=rtol, atol=rtol, max_steps=max_steps)
    start = time.perf_counter()
    traj = jt.simulate(scene, model, **kw)
    first = time.perf_counter() - start
    seconds = []
    for _ in range(repeats):
        start = time.perf_counter()
        traj = jt.simulate(scene, model, **kw)
        seconds.append(time.perf_counter() - start)
    return traj, first, statistics.median(seconds) if seconds else None


def eval_microseconds(fn, y, args, count=20_000):
    """Median cost [µs] of one call of `fn(t, y, args)` in a compiled loop (the result fed back so nothing is
    hoisted)."""
    @eqx.filter_jit
    def loop(y):
        def body(i, carry):
            out = fn(1.0 * i, carry, args)
            return jax.tree_util.tree_map(lambda c, o: c + 1e-30 * o, carry, out)
        return jax.lax.fori_loop(0, count, body, y)

    jax.block_until_ready(loop(y))
    times = []
    for _ in range(5):
        start = time.perf_counter()
        jax.block_until_ready(loop(y))
        times.append(time.perf_counter() - start)
    return 1e6 * statistics.median(times) / count


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="one repeat")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    repeats = 1 if args.quick else args.repeats
    scene = jt.load_scene(str(SCENE)).scene
    t1 = 2 * np.pi / float(scene.field.mean_motion)
    length = float(scene.tether.length)
    out = dict(started=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), machine=machine_info(),
               scene=SCENE.read_text(), t1=t1, n_saves=N_SAVES, repeats=repeats, rows=[], eval_microseconds={})
    finest, _, _ = run(scene, t1, "hermite:4", "kvaerno5", 1e-11, 0)
    costs = {}
    for spec in ("bead:10", "strain:10"):
        model = jt.model_from_spec(spec)
        y = model.initial_state(scene)
        costs[spec] = eval_microseconds(model.vector_field, y, scene)
        if model.has_stiff_part:
            costs[spec + " stiff part"] = eval_microseconds(model.stiff_part, y, scene)
    out["eval_microseconds"] = costs
    print("evaluations [µs]:", {k: round(v, 2) for k, v in costs.items()}, flush=True)
    references = {}
    for model, solver, tolerances in GRID:
        if model not in references:
            references[model], _, _ = run(scene, t1, model, "dopri8", 1e-12, 0, max_steps=4_000_000)
            print(f"{model}: model error {distance(references[model], finest, length):.2e}", flush=True)
        for rtol in tolerances:
            traj, first, median = run(scene, t1, model, solver, rtol, repeats)
            steps = int(traj.stats["num_steps"])
            substeps = traj.settings.get("substeps")
            if solver in STAGES:
                floor = steps * STAGES[solver] * (costs[model] + costs[model + " stiff part"]) * 1e-6
            elif solver in ("leapfrog", "rk4") and substeps:
                floor = steps * int(substeps) * (1 if solver == "leapfrog" else 4) * costs[model] * 1e-6
            else:
                floor = None
            row = dict(model=model, solver=solver, ran=traj.settings["solver"], rtol=rtol,
                       error=distance(traj, references[model], length), error_total=distance(traj, finest, length),
                       steps=steps, substeps=substeps, first_seconds=first, run_seconds=median, floor_seconds=floor)
            out["rows"].append(row)
            print(f"  {model:9s} {solver:8s} {rtol:g}: error {row['error']:.2e} total {row['error_total']:.2e} "
                  f"steps {steps} run {median:.3g} s floor {floor if floor is None else f'{floor:.3g}'} s",
                  flush=True)
    write_json_atomic(RESULTS / "strain_solvers.json", out)


if __name__ == "__main__":
    main()
