"""Which solver the strain model should get from `solver="auto"`: the implicit–explicit KenCarp4 against the
choices the rule makes for other models (substepped rk4 and leapfrog at a fixed length, Tsit5 and Kvaerno5 under a
changing one), on strain:10, at rtol 1e-6, 1e-8 (the default) and 1e-10.

Scenes: S1-stiff and S1-soft (one orbit; stiffness ratios 5.6e4 and 5.6e3), S2-taut (exponential deployment
100 m → 20 km, the taut deployment of examples/scenes: cells split at the exit) and a heavily damped libration
(tests/helpers.py's `libration_scene`: 1 km, ρL/M = 1e-3, Kelvin–Voigt α = 4 s, the top axial mode overdamped
at 400 km; 6000 s from 1° off the vertical). Error: the largest end-body
distance over 101 saves, over the longest deployed length, against the same model under Dopri8 at rtol 1e-12
(`solver error`; on the heavily damped libration, which Dopri8 cannot cross in 4 M steps, Kvaerno5 at rtol 1e-12,
an independent implicit family). Run time: median of `--repeats` compiled runs, all in this one process. Each
scene's rows replace that scene's in the JSON (`--scenes` reruns some).

Run:  python experiments/strain_auto.py [--quick]     Writes results/strain_auto.json.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

import jtether as jt
from hermite_solvers import distance
from results_io import write_json_atomic
from strain_solvers import run
from work_precision import machine_info

RESULTS = Path(__file__).parent / "results"
SCENES = Path(__file__).parent.parent / "examples" / "scenes"
MODEL = "strain:10"
# (scene file, the solvers to compare: those the rule could pick)
GRID = (("s1_stiff", ("kencarp4", "rk4", "leapfrog", "kvaerno5")),
        ("s1_soft", ("kencarp4", "rk4", "leapfrog", "tsit5")),
        ("s2_taut", ("kencarp4", "tsit5", "kvaerno5")), ("damped_libration", ("kencarp4", "kvaerno5")))
TOLERANCES = (1e-6, 1e-8, 1e-10)


def damped_libration():
    """tests/helpers.py's `libration_scene(theta_deg=1.0)`, written out here so that the script stands alone."""
    scene = jt.Scene(jt.HillFrame.from_altitude(400e3), jt.Tether(1000.0, 1e-4, 1e4, jt.KelvinVoigt(4.0)),
                     jt.EndBody(100.0), initial=jt.Equilibrium(np.radians(1.0)))
    return scene, 6000.0, "heavily damped libration: 1 km, EA 1e4 N, Kelvin-Voigt alpha 4 s, 1 deg, 6000 s"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="one repeat")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scenes", default=",".join(name for name, _ in GRID))
    args = parser.parse_args()
    repeats = 1 if args.quick else args.repeats
    path = RESULTS / "strain_auto.json"
    out = json.loads(path.read_text()) if path.exists() else dict(scenes={}, rows=[])
    out.update(started=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), machine=machine_info(), model=MODEL,
               n_saves=101, repeats=repeats)
    chosen = args.scenes.split(",")
    for name, solvers in GRID:
        if name not in chosen:
            continue
        out["rows"] = [r for r in out["rows"] if r["scene"] != name]
        if name == "damped_libration":
            scene, t1, title = damped_libration()
        else:
            loaded = jt.load_scene(str(SCENES / f"{name}.toml"))
            scene, title = loaded.scene, loaded.name
            t1 = float(loaded.run.t1) if scene.variable_length else 2 * np.pi / float(scene.field.mean_motion)
        scale = float(scene.deployer.length_range(float(scene.tether.length))[1]) if scene.variable_length else float(
            scene.tether.length)
        out["scenes"][name] = dict(title=title, toml=jt.dump_scene(scene, name=title), t1=t1,
                                   stiffness_ratio=jt.stiffness_ratio(scene, jt.model_from_spec(MODEL, scene)))
        reference_solver = "kvaerno5" if name == "damped_libration" else "dopri8"
        reference, _, _ = run(scene, t1, MODEL, reference_solver, 1e-12, 0, max_steps=4_000_000)
        out["scenes"][name]["reference"] = f"{MODEL}, {reference_solver} at rtol 1e-12"
        for rtol in TOLERANCES:
            auto, _, _ = run(scene, t1, MODEL, "auto", rtol, 0)
            for solver in solvers:
                try:
                    traj, first, median = run(scene, t1, MODEL, solver, rtol, repeats, max_steps=4_000_000)
                except jt.SimulationError as error:  # a solver that fails here is a row that says so
                    out["rows"].append(dict(scene=name, solver=solver, rtol=rtol, failed=str(error)[:300]))
                    print(f"  {name:9s} {solver:9s} {rtol:g}: FAILED {str(error)[:120]}", flush=True)
                    continue
                row = dict(scene=name, solver=solver, ran=traj.settings["solver"], rtol=rtol,
                           auto=auto.settings["solver"], error=distance(traj, reference, scale),
                           steps=int(traj.stats["num_steps"]), substeps=traj.settings.get("substeps"),
                           first_seconds=first, run_seconds=median)
                out["rows"].append(row)
                print(f"  {name:9s} {solver:9s} {rtol:g}: error {row['error']:.2e} ({row['error'] / rtol:.2g}× rtol) "
                      f"steps {row['steps']} run {median:.3g} s  [auto: {row['auto']}]", flush=True)
        write_json_atomic(path, out)


if __name__ == "__main__":
    main()
