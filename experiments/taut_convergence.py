"""The taut deployment and retrieval against their references: the bead chain converging (issue 14 item 5,
"against a converged bead chain"), and `model="auto"` with its own solver and tolerance (item 6).

On examples/scenes/s2_taut.toml and s3_taut.toml: hermite:4 and ritz:6 under Kvaerno5 at rtol = atol = 1e-9 (the
references of tests/test_hermite.py's agreement test, 3.5e-9 and 3.5e-8 of L_max apart), and bead:N for N in
`--beads` under Tsit5 at rtol = atol = 1e-10 (its solver error ~1e-10, far below its lumping error), 31 saves.
Each chain's distance is the largest end-body distance over the saves from hermite:4, over L_max; beside it the
ratio to the previous N (4 a halving for h², 2 for h), and the Richardson extrapolations of the last two chains
(first order: 2x_N − x_{N/2}; second: (4x_N − x_{N/2})/3), scored the same way. A chain run is stored as soon as
it ends (results/taut_convergence.json, atomically) and skipped when rerun, so the long runs can be resumed.

`model="auto"` at accuracy 1e-4, 1e-5 and 1e-6 (rtol not given: hermite:n at `jt.default_rtol`), scored the same
way, with its run time (median of 3 compiled runs) and its choice; run once (`--auto-only` reruns it).

Run:  python experiments/taut_convergence.py [--scenes s2_taut,s3_taut] [--beads 16 32 64 128] [--auto-only]
"""

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

import jtether as jt
from results_io import write_json_atomic
from work_precision import machine_info

RESULTS = Path(__file__).parent / "results"
SCENES = Path(__file__).parent.parent / "examples" / "scenes"
N_SAVES = 31
GALERKIN = {"hermite:4": dict(solver="kvaerno5", rtol=1e-9), "ritz:6": dict(solver="kvaerno5", rtol=1e-9)}
BEAD_SETTINGS = dict(solver="tsit5", rtol=1e-10)


def run(scene_file, spec, solver, rtol):
    start = time.perf_counter()
    traj = jt.simulate(scene_file, spec, t1=scene_file.run.t1, n_saves=N_SAVES, solver=solver, rtol=rtol, atol=rtol,
                       max_steps=4_000_000)
    return dict(model=spec, solver=solver, rtol=rtol, wall_seconds=time.perf_counter() - start,
                run_seconds=traj.stats["run_seconds"], steps=int(traj.stats["num_steps"]),
                least_platform_tension=float(np.min(np.asarray(traj.tension_platform))),
                end_position=np.asarray(traj.end_position).tolist(),
                longest_length=float(np.max(np.asarray(traj.length))))


AUTO_ACCURACIES = (1e-4, 1e-5, 1e-6)


def run_auto(scene_file, accuracy, repeats=3):
    runs = [jt.simulate(scene_file, "auto", t1=scene_file.run.t1, n_saves=N_SAVES, accuracy=accuracy)
            for _ in range(repeats + 1)]  # the first compiles
    traj = runs[-1]
    return dict(accuracy=accuracy, model=traj.settings["model"], solver=traj.settings["solver"],
                rtol=traj.settings["rtol"], atol=traj.settings["atol"],
                model_error_estimate=traj.settings["model_error_estimate"],
                compile_seconds=runs[0].stats["compile_seconds"],
                run_seconds=statistics.median(r.stats["run_seconds"] for r in runs[1:]),
                all_run_seconds=[r.stats["run_seconds"] for r in runs[1:]], steps=int(traj.stats["num_steps"]),
                rejected=int(traj.stats["num_rejected_steps"]), end_position=np.asarray(traj.end_position).tolist())


def distance(a, b, scale):
    return float(np.max(np.linalg.norm(np.asarray(a) - np.asarray(b), axis=-1))) / scale


def summarise(entry):
    """Distances from hermite:4 (and ritz:6), ratios a halving and the extrapolations of consecutive chains."""
    reference = entry["runs"]["hermite:4"]["end_position"]
    scale = entry["runs"]["hermite:4"]["longest_length"]
    rows = [dict(model="ritz:6", distance=distance(entry["runs"]["ritz:6"]["end_position"], reference, scale))]
    beads = sorted((int(k.split(":")[1]), v) for k, v in entry["runs"].items() if k.startswith("bead:"))
    for i, (n, result) in enumerate(beads):
        row = dict(model=f"bead:{n}", distance=distance(result["end_position"], reference, scale),
                   distance_from_ritz=distance(result["end_position"], entry["runs"]["ritz:6"]["end_position"], scale),
                   run_seconds=result["run_seconds"], steps=result["steps"])
        if i > 0 and beads[i - 1][0] * 2 == n:
            coarse, fine = np.asarray(beads[i - 1][1]["end_position"]), np.asarray(result["end_position"])
            row["ratio"] = rows[-1]["distance"] / row["distance"]
            row["extrapolated_first_order"] = distance(2 * fine - coarse, reference, scale)
            row["extrapolated_second_order"] = distance((4 * fine - coarse) / 3, reference, scale)
        rows.append(row)
    entry["summary"] = rows
    for result in entry.get("auto", []):
        result["error"] = distance(result["end_position"], reference, scale)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", default="s2_taut,s3_taut")
    parser.add_argument("--beads", type=int, nargs="+", default=[16, 32, 64, 128])
    parser.add_argument("--auto-only", action="store_true", help="the references and model='auto' only")
    args = parser.parse_args()
    path = RESULTS / "taut_convergence.json"
    out = json.loads(path.read_text()) if path.exists() else dict(scenes={})
    out.update(description=__doc__.split("\n\n")[0], machine=machine_info(), n_saves=N_SAVES,
               started=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
               galerkin=GALERKIN, beads=BEAD_SETTINGS)
    for name in args.scenes.split(","):
        scene_file = jt.load_scene(SCENES / f"{name}.toml")
        entry = out["scenes"].setdefault(name, dict(runs={}))
        specs = [(spec, s["solver"], s["rtol"]) for spec, s in GALERKIN.items()]
        if not args.auto_only:
            specs += [(f"bead:{n}", BEAD_SETTINGS["solver"], BEAD_SETTINGS["rtol"]) for n in args.beads]
        for spec, solver, rtol in specs:
            if spec in entry["runs"]:
                continue
            entry["runs"][spec] = run(scene_file, spec, solver, rtol)
            entry["runs"][spec]["finished"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
            if "hermite:4" in entry["runs"] and "ritz:6" in entry["runs"]:
                summarise(entry)
                last = entry["summary"][-1]
                ratio = f" (ratio {last['ratio']:.2f} a halving)" if "ratio" in last else ""
                print(f"{name} {spec}: {last['model']} {last['distance']:.2e} of L_max from hermite:4{ratio}, "
                      f"{entry['runs'][spec]['run_seconds']:.1f} s", flush=True)
            write_json_atomic(path, out)
        if args.auto_only or "auto" not in entry:
            entry["auto"] = [run_auto(scene_file, accuracy) for accuracy in AUTO_ACCURACIES]
            entry["auto_measured"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
        summarise(entry)
        for result in entry["auto"]:
            print(f"{name} auto at {result['accuracy']:g}: {result['model']} {result['solver']} rtol "
                  f"{result['rtol']:.3g}, error {result['error']:.2e} of L_max, {result['run_seconds']:.3g} s "
                  f"({result['steps']} steps)", flush=True)
        write_json_atomic(path, out)


if __name__ == "__main__":
    main()
