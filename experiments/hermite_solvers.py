"""Speed against error of the Hermite elements (hermite:n) under Newmark's method, Kvaerno5 and the automatic
choice, beside ritz:3 and the bead chain, on two scenes where a mission would use them (docs/hermite.md):

- `libration`: a 1 km soft line (EA 100 N, Hooke while taut: Kelvin–Voigt α = 0, ρL/M = 1e-3) librating 5° in
  plane for one orbit (the axial mode of the end body rings undamped, period ~200 s);
- `deployment`: 500 m → 2 km at L̇/L = 0.3ω from the dumbbell's steady angle (tests/test_ritz.py's scene,
  4080 s; EA 1e4 N, α = 1 s).

Each run's error is the largest end-body distance over 101 saves from a reference, over L_max: `solver error`
against the same model at rtol = atol = 1e-11 (Kvaerno5; 1e-10 on the deployment), `total error` against the finest
model at that tolerance (hermite:8 on the libration, hermite:4 on the deployment, where hermite:4 and hermite:8
differ by 2.5e-11 of L_max at rtol 1e-9). Run time: median of `--repeats` compiled runs.

Run:  python experiments/hermite_solvers.py [--quick]     Writes results/hermite_solvers.json.
"""

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import jtether as jt
from results_io import write_json_atomic
from work_precision import machine_info

sys.path.insert(0, str(Path(__file__).parent.parent / "tests"))
from helpers import exponential_deployment, exponential_deployment_t1, libration_scene, ORBIT  # noqa: E402

RESULTS = Path(__file__).parent / "results"
N_SAVES = 101


def scenes():
    """name: (scene, t1, L_max, finest model, reference rtol, tolerances)."""
    return {"libration": (libration_scene(theta_deg=5.0, EA=1e2, alpha=0.0), ORBIT, 1000.0, "hermite:8", 1e-11,
                          (1e-6, 1e-8, 1e-10)),
            "deployment": (exponential_deployment(500.0), exponential_deployment_t1(500.0), 2000.0, "hermite:4",
                           1e-10, (1e-6, 1e-8))}


def run(scene, t1, model, solver, rtol, repeats):
    start = time.perf_counter()
    traj = jt.simulate(scene, model, solver=solver, t1=t1, n_saves=N_SAVES, rtol=rtol, atol=rtol, max_steps=400_000)
    first = time.perf_counter() - start
    seconds = []
    for _ in range(repeats):
        start = time.perf_counter()
        traj = jt.simulate(scene, model, solver=solver, t1=t1, n_saves=N_SAVES, rtol=rtol, atol=rtol,
                           max_steps=400_000)
        seconds.append(time.perf_counter() - start)
    return traj, first, statistics.median(seconds) if seconds else None


def distance(a, b, length):
    return float(np.max(np.linalg.norm(np.asarray(a.end_position - b.end_position), axis=-1)) / length)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="one tolerance, one repeat")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    repeats = 1 if args.quick else args.repeats
    models = ("ritz:3", "hermite:2", "hermite:4", "bead:10")
    solvers = ("auto", "kvaerno5", "newmark")
    out = dict(started=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), machine=machine_info(),
               n_saves=N_SAVES, repeats=repeats, rows=[])
    for name, (scene, t1, length, finest_model, reference_rtol, tolerances) in scenes().items():
        tolerances = tolerances[1:2] if args.quick else tolerances
        finest, _, _ = run(scene, t1, finest_model, "kvaerno5", reference_rtol, 0)
        for model in models:
            own = finest if model == finest_model else run(scene, t1, model, "kvaerno5", reference_rtol, 0)[0]
            print(f"{name} {model}: model error {distance(own, finest, length):.2e}", flush=True)
            for solver in solvers:
                if solver == "newmark" and model.startswith("bead") and name == "deployment":
                    continue  # the deploying bead chain has no drift split
                for rtol in tolerances:
                    try:
                        traj, first, median = run(scene, t1, model, solver, rtol, repeats)
                    except jt.SimulationError as err:
                        print(f"  {solver} {rtol:g}: {err}", flush=True)
                        continue
                    row = dict(scene=name, model=model, solver=solver, ran=traj.settings["solver"], rtol=rtol,
                               error=distance(traj, own, length), error_total=distance(traj, finest, length),
                               steps=int(traj.stats["num_steps"]), first_seconds=first, run_seconds=median)
                    out["rows"].append(row)
                    print(f"  {solver:8s} ({row['ran']}) {rtol:g}: error {row['error']:.2e} total "
                          f"{row['error_total']:.2e} steps {row['steps']} run {median:.3g} s", flush=True)
    write_json_atomic(RESULTS / "hermite_solvers.json", out)


if __name__ == "__main__":
    main()
