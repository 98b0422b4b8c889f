"""The cost of a reverse-mode gradient of a run against the run itself, for the bead model through insertions and
removals, under a deployment profile and under the two closed-loop deployers (tension law through a reel, linear
rate controller); with each gradient checked against central differences.

For each scene: compile time and median run time (of `--repeats` calls after the compile) of the forward
objective and of its gradient, their ratio, and the largest relative difference between the gradient and a
central difference (step 1e-4 relative, runs at rtol = atol = 1e-9: solver noise ~1e-9/1e-4 = 1e-5).

Objective: ∫θ² dt over the run (trapezoid on the saves) plus θ(t1)², in rad² s and rad²: the integrated
libration a controller designer minimises.

Run:  python experiments/gradient_cost.py [--quick]
Writes results/gradient_cost.json (or gradient_cost_quick.json).
"""

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jtether as jt

OMEGA = float(jt.HillFrame.from_altitude(400e3).mean_motion)
ORBIT = 2 * np.pi / OMEGA
RESULTS = Path(__file__).parent / "results"


def base_scene(length, deployer):
    return jt.Scene(field=jt.HillFrame(OMEGA), tether=jt.Tether(length, 1e-4, 1e4, jt.KelvinVoigt(0.1)),
                    end_body=jt.EndBody(50.0), initial=jt.Equilibrium(0.1), deployer=deployer)


def cases(quick):
    t1 = (0.25 if quick else 0.5) * ORBIT
    profile = base_scene(1000.0, jt.SmoothProfile.linear_like(t1, 3000.0, 3))
    tension = base_scene(2000.0, jt.Reel(0.02, 0.1, 5000.0, jt.TensionLaw(4.0, 2.0, 1000.0), min_length=5.0))
    rate = base_scene(1000.0, jt.LinearRateController([1.0, 2.0, -0.5, 0.0], 2500.0, min_length=10.0,
                                                      max_length=4000.0))
    return [
        ("profile deployment 1 → 3 km, d/d(coefficients)", profile,
         lambda s: s.deployer.coefficients, t1),
        ("tension-law retrieval 2 → 1 km, d/d(a, b)", tension,
         lambda s: (s.deployer.torque.a, s.deployer.torque.b), t1),
        ("rate-controller deployment 1 → 2.5 km, d/d(gains)", rate, lambda s: s.deployer.gains, t1),
    ]


def timed(fn, x, repeats):
    start = time.perf_counter()
    jax.block_until_ready(fn(x))
    first = time.perf_counter() - start
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(x))
        runs.append(time.perf_counter() - start)
    return first, float(np.median(runs)), runs


def measure(name, scene, where, t1, n_segments, repeats):
    model = jt.DeployingBead.for_scene(scene, n_segments)
    leaves = where(scene)
    x0 = jnp.concatenate([jnp.atleast_1d(jnp.asarray(v, float)) for v in (leaves if isinstance(leaves, tuple)
                                                                            else (leaves,))])

    def objective(x):
        new = tuple(x[i] for i in range(len(leaves))) if isinstance(leaves, tuple) else x
        s = eqx.tree_at(where, scene, new)
        traj = jt.simulate(s, model, t1=t1, solver="kvaerno5", rtol=1e-9, atol=1e-9, n_saves=51, max_steps=16384)
        theta = traj.theta
        return jnp.trapezoid(theta**2, traj.t) + theta[-1] ** 2

    forward = eqx.filter_jit(objective)
    gradient = eqx.filter_jit(jax.grad(objective))
    forward_first, forward_median, forward_runs = timed(forward, x0, repeats)
    gradient_first, gradient_median, gradient_runs = timed(gradient, x0, repeats)
    grad = np.asarray(gradient(x0))
    steps = 1e-4 * np.maximum(np.abs(np.asarray(x0)), 1e-3)
    fd = np.array([(float(forward(x0 + h * e)) - float(forward(x0 - h * e))) / (2 * h)
                   for h, e in zip(steps, np.eye(x0.size))])
    concrete = jt.simulate(scene, model, t1=t1, solver="kvaerno5", rtol=1e-9, atol=1e-9, n_saves=51,
                           max_steps=16384)
    return dict(
        case=name, model=model.spec, capacity=model.capacity, t1=t1, parameters=np.asarray(x0).tolist(),
        inserted=concrete.stats["inserted"], removed=concrete.stats["removed"], steps=concrete.stats["num_steps"],
        forward_compile_and_first_s=forward_first, forward_median_s=forward_median, forward_runs_s=forward_runs,
        gradient_compile_and_first_s=gradient_first, gradient_median_s=gradient_median,
        gradient_runs_s=gradient_runs, ratio=gradient_median / forward_median, gradient=grad.tolist(),
        central_difference=fd.tolist(),
        max_relative_difference=float(np.max(np.abs(grad - fd) / np.maximum(np.abs(fd), 1e-12 + 1e-6 * np.max(
            np.abs(fd))))),
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    n_segments = 3 if args.quick else 5
    rows = []
    for name, scene, where, t1 in cases(args.quick):
        row = measure(name, scene, where, t1, n_segments, args.repeats)
        rows.append(row)
        print(f"{row['case']}: {row['model']}, {row['inserted']} inserted, {row['removed']} removed, "
              f"{row['steps']} steps; forward {row['forward_median_s']:.2f} s (compile+first "
              f"{row['forward_compile_and_first_s']:.1f} s), gradient {row['gradient_median_s']:.2f} s "
              f"(compile+first {row['gradient_compile_and_first_s']:.1f} s), ratio {row['ratio']:.2f}, "
              f"AD vs central difference {row['max_relative_difference']:.1e}", flush=True)
    print()
    print(f"{'case':52s} {'fwd s':>7s} {'grad s':>7s} {'ratio':>6s} {'fwd compile':>11s} {'grad compile':>12s} "
          f"{'AD-FD':>8s}")
    for row in rows:
        print(f"{row['case']:52s} {row['forward_median_s']:7.2f} {row['gradient_median_s']:7.2f} "
              f"{row['ratio']:6.2f} {row['forward_compile_and_first_s']:11.1f} "
              f"{row['gradient_compile_and_first_s']:12.1f} {row['max_relative_difference']:8.1e}")
    out = dict(machine=dict(processor=platform.processor() or platform.machine(), cpus=os.cpu_count(),
                            jax=jax.__version__), settings=dict(solver="kvaerno5", rtol=1e-9, atol=1e-9,
                                                               n_saves=51, repeats=args.repeats,
                                                               n_segments=n_segments),
               note="medians of one run on a shared machine", rows=rows)
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / ("gradient_cost_quick.json" if args.quick else "gradient_cost.json")
    with tempfile.NamedTemporaryFile("w", dir=RESULTS, delete=False, suffix=".tmp") as f:
        json.dump(out, f, indent=1)
    os.replace(f.name, path)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
