"""What an implicit (Kvaerno5) step costs on a bead chain, by stage solve (jtether's Kvaerno5 on one
factorisation a step, jtether/_chord_esdirk.py, against diffrax's Kvaerno5 with a Newton solve of every stage,
`StageNewton`) and by linear solve (dense LU, or the structured block-tridiagonal solve of jtether/_block_solve.py),
and where implicit solvers stand against explicit ones on the stiff scenes of issue 13.

1. Per-step cost against the node count (and Newmark's, dense and structured: jt.Newmark, `newmark_for`): a 1 km
   Kelvin–Voigt chain (α = 0.05 s, EA 5e4 N, 10 g/m, a 50 kg end
   body) librating 0.1 rad in a 400 km orbit, 2000 s at rtol = atol = 1e-8, bead:N for N in `--nodes`; wall time
   of a compiled run over its steps, median of `--repeats` (each solver compiled once, before timing).
2. S4a (examples/scenes/s4a_swing.toml) run for 20 s at 1e-8: Kvaerno5 (structured; and diffrax's Newton
   Kvaerno5 it replaced) against Tsit5, Dopri8 and the automatic choice, each scored by its end-body error over
   the run against Dopri8 at 1e-12.
3. S1-stiff (examples/scenes/s1_stiff.toml, bead:10, one orbit) at 1e-6: the same, plus the leapfrog.
4. `--hermite-newmark`: Newmark's per-step cost on Hermite elements, dense LU against the structured solve of
   their mass form (`rates_residual`, two rows a node block): hermite:n for n in `--elements` on the first
   `--hermite-t1` s of S2-taut (examples/scenes/s2_taut.toml, the deployment from 100 m) at rtol = atol = 1e-7,
   median of `--repeats`, with the end-body difference of the two runs (the same steps: round-off apart).

Run:  python experiments/implicit_cost.py [--quick] [--newmark-only] [--hermite-newmark]
Writes results/implicit_cost.json.
"""

import argparse
import json
import statistics
import time
from pathlib import Path

import diffrax as dfx
import lineax as lx
import numpy as np

import jtether as jt
from jtether._block_solve import BorderedBlockTridiagonal
from jtether._choice import linear_solver_for, newmark_for, newton_kvaerno
from jtether._chord_esdirk import ChordKvaerno5
from results_io import write_json_atomic
from work_precision import machine_info

RESULTS = Path(__file__).parent / "results"
SCENES = Path(__file__).parent.parent / "examples" / "scenes"
OMEGA = float(jt.HillFrame.from_altitude(400e3).mean_motion)


def chain_scene():
    return jt.Scene(field=jt.HillFrame(OMEGA), tether=jt.Tether(1000.0, 0.01, 5e4, jt.KelvinVoigt(0.05)),
                    end_body=jt.EndBody(50.0), initial=jt.Equilibrium(theta=0.1))


def timed(scene, model, solver, repeats, **run):
    jt.simulate(scene, model, solver=solver, **run)  # compile
    seconds = []
    for _ in range(repeats):
        start = time.perf_counter()
        traj = jt.simulate(scene, model, solver=solver, **run)
        seconds.append(time.perf_counter() - start)
    return traj, statistics.median(seconds), seconds


def per_step(nodes, repeats, t1, stages_run=("newton", "chord", "newmark")):
    scene = chain_scene()
    rows = []
    for n in nodes:
        model = jt.Bead(n)
        structured = BorderedBlockTridiagonal(model.jacobian_layout(scene))
        solvers = {("newton", "dense LU"): newton_kvaerno(dfx.Kvaerno5, lx.AutoLinearSolver(well_posed=None)),
                   ("newton", "structured"): newton_kvaerno(dfx.Kvaerno5, structured),
                   ("chord", "dense LU"): ChordKvaerno5(),
                   ("chord", "structured"): ChordKvaerno5(structured),
                   ("newmark", "dense LU"): newmark_for(scene, model, min_blocks=10**9),
                   ("newmark", "structured"): newmark_for(scene, model, min_blocks=1)}
        ends = {}
        for (stages, name), solver in solvers.items():
            if stages not in stages_run or (name == "dense LU" and n > (100 if stages == "chord" else 50)):
                continue
            traj, seconds, all_seconds = timed(scene, model, solver, repeats, t1=t1, n_saves=5, rtol=1e-8,
                                               atol=1e-8)
            steps = int(traj.stats["num_steps"])
            ends[stages, name] = np.asarray(traj.positions[-1, 0])
            rows.append(dict(nodes=n, stages=stages, linear_solve=name, steps=steps, seconds=seconds,
                             all_seconds=all_seconds, ms_per_step=1e3 * seconds / steps))
            if stages == "chord" and ("newton", name) in ends:
                rows[-1]["end_body_difference_from_newton_m"] = float(np.linalg.norm(ends["chord", name]
                                                                                     - ends["newton", name]))
            print(f"bead:{n:<4d} {stages:6s} {name:10s} {steps:5d} steps  {seconds:7.3f} s  "
                  f"{1e3 * seconds / steps:7.3f} ms/step", flush=True)
    return rows


def hermite_newmark(elements, repeats, t1):
    scene_file = jt.load_scene(SCENES / "s2_taut.toml")
    scene = scene_file.scene
    rows = []
    for n in elements:
        model = jt.Hermite(n)
        ends = {}
        for name, min_blocks in (("dense LU", 10**9), ("structured", 1)):
            solver = newmark_for(scene, model, min_blocks=min_blocks)
            traj, seconds, all_seconds = timed(scene, model, solver, repeats, t1=t1, n_saves=5, rtol=1e-7,
                                               atol=1e-7)
            steps = int(traj.stats["num_steps"])
            ends[name] = np.asarray(traj.end_position)
            rows.append(dict(model=model.spec, elements=n, linear_solve=name, unknowns=3 * (2 * n + 1) + 2,
                             steps=steps, rejected=int(traj.stats["num_rejected_steps"]), seconds=seconds,
                             all_seconds=all_seconds, ms_per_step=1e3 * seconds / steps))
            print(f"{model.spec:10s} newmark {name:10s} {steps:5d} steps  {seconds:7.3f} s  "
                  f"{1e3 * seconds / steps:7.3f} ms/step", flush=True)
        rows[-1]["end_body_difference_over_length"] = float(
            np.max(np.abs(ends["dense LU"] - ends["structured"]))) / float(np.max(np.asarray(traj.length)))
    return rows


def scene_race(path, model_spec, t1, rtol, solvers, repeats):
    scene_file = jt.load_scene(path)
    scene = scene_file.scene
    t1 = scene_file.run.t1 if t1 is None else t1
    model = jt.model_from_spec(model_spec, scene)
    run = dict(t1=t1, n_saves=201, rtol=rtol, atol=rtol)
    reference = jt.simulate(scene, model, solver="dopri8", **{**run, "rtol": 1e-12, "atol": 1e-12},
                            max_steps=2_000_000)
    length = float(scene.tether.length)
    rows = []
    for name in solvers:
        solver = name
        if name == "kvaerno5 (diffrax, Newton)":  # the implicit solver before jtether/_chord_esdirk.py
            dense = lx.AutoLinearSolver(well_posed=None)
            solver = newton_kvaerno(dfx.Kvaerno5, linear_solver_for(scene, model) or dense)
        traj, seconds, all_seconds = timed(scene, model, solver, repeats, **run, max_steps=2_000_000)
        error = float(np.max(np.linalg.norm(np.asarray(traj.positions[:, 0] - reference.positions[:, 0]), axis=-1)))
        chosen = name if solver is not name else traj.settings.get("solver", name)
        rows.append(dict(scene=Path(path).stem, model=model_spec, t1=t1, rtol=rtol, solver=name, chosen=chosen,
                         steps=int(traj.stats["num_steps"]),
                         seconds=seconds, all_seconds=all_seconds, end_body_error_over_length=error / length))
        print(f"{Path(path).stem} {name:9s} ({rows[-1]['chosen']}) {rows[-1]['steps']:7d} steps {seconds:7.3f} s  "
              f"error/L {error / length:.2e}", flush=True)
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer sizes, one repeat, short runs")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--nodes", type=int, nargs="+", default=[5, 8, 10, 20, 50, 100, 200])
    parser.add_argument("--newmark-only", action="store_true",
                        help="part 1's Newmark rows only, replacing those of results/implicit_cost.json")
    parser.add_argument("--hermite-newmark", action="store_true",
                        help="part 4 only (Hermite elements under Newmark), replacing it in results/implicit_cost.json")
    parser.add_argument("--elements", type=int, nargs="+", default=[2, 4, 5, 6, 8, 16, 32])
    parser.add_argument("--hermite-t1", type=float, default=1000.0)
    args = parser.parse_args()
    if args.hermite_newmark:
        path = RESULTS / "implicit_cost.json"
        out = json.loads(path.read_text())
        out["hermite_newmark"] = dict(scene="s2_taut", t1=args.hermite_t1, rtol=1e-7, repeats=args.repeats,
                                      measured=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
                                      machine=machine_info(),
                                      rows=hermite_newmark(args.elements, args.repeats, args.hermite_t1))
        write_json_atomic(path, out)
        print("wrote", path)
        return
    if args.newmark_only:
        path = RESULTS / "implicit_cost.json"
        out = json.loads(path.read_text())
        rows = per_step(args.nodes, args.repeats, 2000.0, stages_run=("newmark",))
        out["per_step"] = [r for r in out["per_step"] if r["stages"] != "newmark"] + rows
        out["newmark_measured"] = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
        write_json_atomic(path, out)
        print("wrote", path)
        return
    repeats = 1 if args.quick else args.repeats
    nodes = [5, 20, 100] if args.quick else args.nodes
    out = dict(description=__doc__.split("\n\n")[0], machine=machine_info(),
               started=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
               note="medians of one run on a shared 2-core machine",
               per_step=per_step(nodes, repeats, 200.0 if args.quick else 2000.0))
    out["s4a_20s"] = scene_race(SCENES / "s4a_swing.toml", "bead:20", 5.0 if args.quick else 20.0, 1e-8,
                                ["kvaerno5", "kvaerno5 (diffrax, Newton)", "tsit5", "dopri8", "auto"], repeats)
    out["s1_stiff"] = scene_race(SCENES / "s1_stiff.toml", "bead:10", None, 1e-6,
                                 ["kvaerno5", "kvaerno5 (diffrax, Newton)", "tsit5", "dopri8", "auto", "leapfrog"],
                                 repeats)
    name = "implicit_cost_quick.json" if args.quick else "implicit_cost.json"
    write_json_atomic(RESULTS / name, out)
    print("wrote", RESULTS / name)


if __name__ == "__main__":
    main()
