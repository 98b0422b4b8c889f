"""Does `solver="auto"` meet the tolerance it is given? For each scene class (the example scenes S1-soft,
S1-stiff, S4a, S4b at their own settings, the variants that break a fixed step: S4a run on to 20 s through
its slack whip, S1-stiff without damping, and the fixed-length hard cases of tests/test_hard_cases.py), at rtol 1e-6, 1e-8 and 1e-10: the solver auto runs (and whether it fell
back from rk4 or the leapfrog on its error estimate), the end body's largest error over the saves relative to the
tether length against a Dopri8 reference at rtol = atol = 1e-13 with the same model, and rk4's and the leapfrog's
errors and estimates (the leapfrog where it runs the model: `leapfrog_refusal`), at 1e-5 too. Variable length (rk4
does not run it): the taut S2-taut and S3-taut at their own model, their largest error over 31 saves relative to
the deployed length against the same reference; the slack S2 and tumbling S3 at bead:4, the end body at t1
against work_precision.json's references.

Run:  python experiments/auto_tolerance.py [--quick | --variable-only | --fixed-only]
Writes results/auto_tolerance.json.
"""

import argparse
import math
import json
import time
import warnings
from pathlib import Path

import equinox as eqx
import numpy as np

import jtether as jt

from results_io import write_json_atomic

RESULTS = Path(__file__).parent / "results"
OMEGA = float(jt.HillFrame.from_altitude(400e3).mean_motion)
SCENES = Path(__file__).parent.parent / "examples" / "scenes"


def cases(quick):
    out = {}
    for name in ("s1_soft", "s1_stiff", "s4a_swing", "s4b_hang"):
        f = jt.load_scene(SCENES / f"{name}.toml")
        out[name] = (f.scene, f.run.model, f.run.t1, f.run.n_saves)
    s4a = out["s4a_swing"]
    out["s4a_swing 20 s"] = (s4a[0], s4a[1], 20.0, 201)
    s1 = out["s1_stiff"]
    undamped = eqx.tree_at(lambda s: s.tether.law, s1[0], jt.Hooke())
    out["s1_stiff Hooke"] = (undamped, *s1[1:])
    # The fixed-length hard cases of tests/test_hard_cases.py: a stiff light line (stiffness ratio 1.8e7, its top
    # mode critically damped), a massless line snapping taut in free space, an undamped line started unstretched.
    out["hard: stiff light"] = (jt.Scene(jt.HillFrame(OMEGA), jt.Tether(100.0, 1e-3, 1e7, jt.KelvinVoigt(1e-4)),
                                         jt.EndBody(10.0), initial=jt.Equilibrium(math.radians(10.0))),
                                "bead:10", 20.0, 21)
    snap = jt.ExplicitNodes(np.array([[9.9, 0.0, 0.0], [0.0, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.0], [0.0] * 3]))
    out["hard: snap"] = (jt.Scene(jt.FreeSpace(), jt.Tether(10.0, 0.0, 1e4, jt.KelvinVoigt(0.02)), jt.EndBody(10.0),
                                  initial=snap), "bead:1", 0.8, 81)
    out["hard: unstretched start"] = (jt.Scene(jt.HillFrame(OMEGA), jt.Tether(1000.0, 1e-3, 1e4, jt.Hooke()),
                                               jt.EndBody(10.0), initial=jt.StraightLine(np.array([0.0, 0.0, 1.0]))),
                                      "bead:10", 200.0, 41)
    if quick:
        out = {k: v for k, v in out.items() if k.startswith("hard")}
    return out


def variable_length_cases():
    """S2 (deployment, slack for most of the run) and S3 (retrieval that tumbles) at bead:4, against the Dopri8
    1e-12 references of results/work_precision.json (end body at t1; their own error estimates 1.6e-10 and 6.6e-9
    of the final length)."""
    wp = json.loads((RESULTS / "work_precision.json").read_text())
    out = {}
    for name in ("s2_deploy", "s3_retrieve"):
        f = jt.load_scene(SCENES / f"{name}.toml")
        reference = wp["scenes"][name]["references"]["bead:4"]
        out[name] = (f.scene, "bead:4", f.run.t1, np.asarray(reference["end"]), float(reference["length"]))
    return out


def taut_variable_length_cases():
    """S2-taut (deployment 100 m → 20 km) and S3-taut (retrieval 10 km → 1 km) at their own settings (bead:10),
    against Dopri8 at rtol = atol = 1e-13 with the same model, the end body's largest error over 31 saves relative
    to the deployed length at each."""
    out = {}
    for name in ("s2_taut", "s3_taut"):
        f = jt.load_scene(SCENES / f"{name}.toml")
        out[name] = (f.scene, f.run.model, f.run.t1, 31)
    return out


def error_over_length(traj, reference):
    """The end body's largest distance from the reference over the saves, relative to the deployed length."""
    distance = np.linalg.norm(np.asarray(traj.positions[:, 0]) - np.asarray(reference.positions[:, 0]), axis=-1)
    return float(np.max(distance / np.asarray(reference.length)))


def end_error(traj, reference, length):
    end = np.asarray(traj.positions[:, 0])
    return float(np.max(np.linalg.norm(end - np.asarray(reference.positions[:, 0]), axis=-1)) / length)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="S4a only")
    parser.add_argument("--variable-only", action="store_true",
                        help="rerun only the variable-length rows, keeping the others of auto_tolerance.json")
    parser.add_argument("--fixed-only", action="store_true",
                        help="rerun only the fixed-length rows, keeping the others of auto_tolerance.json")
    args = parser.parse_args()
    rtols = (1e-6, 1e-8, 1e-10)
    rows = []
    variable = ("s2_taut", "s3_taut", "s2_deploy", "s3_retrieve")
    if args.variable_only or args.fixed_only:
        previous = json.loads((RESULTS / "auto_tolerance.json").read_text())
        rows = [r for r in previous["rows"] if (r["scene"] in variable) == args.fixed_only]
    for name, (scene, model, t1, n_saves) in ({} if args.variable_only else cases(args.quick)).items():
        length = float(scene.tether.length)
        start = time.perf_counter()
        if name == "hard: stiff light":
            # Its top mode (2e4 rad/s) is out of an adaptive reference's reach (Dopri8 at 1e-13 reached 0.22 s of
            # 20 in 1e7 steps; Kvaerno5 at 1e-12 ran for over 8 minutes): rk4 at a quarter of its stability step,
            # 256× more accurate on the slow motion and resolving the axial modes (h·Ω = 0.64).
            _, stable = jt.default_solver(scene, jt.model_from_spec(model, scene), np.linspace(0.0, t1, n_saves))
            reference = jt.simulate(scene, model, t1=t1, n_saves=n_saves,
                                    solver=jt.SubsteppedRK4(4 * int(stable.substeps)))
        else:
            reference = jt.simulate(scene, model, t1=t1, n_saves=n_saves, solver="dopri8", rtol=1e-13, atol=1e-13,
                                    max_steps=10**7)
        print(f"{name}: reference {time.perf_counter() - start:.1f} s", flush=True)
        leapfrog_runs = jt._choice.leapfrog_refusal(scene, jt.model_from_spec(model, scene)) is None
        for rtol in (1e-5, *rtols):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                traj = jt.simulate(scene, model, t1=t1, n_saves=n_saves, rtol=rtol, atol=rtol, max_steps=10**7)
                fixed = jt.simulate(scene, model, t1=t1, n_saves=n_saves, solver="rk4", rtol=rtol, atol=rtol)
                leapfrog = (jt.simulate(scene, model, t1=t1, n_saves=n_saves, solver="leapfrog", rtol=rtol, atol=rtol)
                            if leapfrog_runs else None)
            row = dict(scene=name, model=model, t1=t1, rtol=rtol, solver=traj.settings["solver"],
                       fallback=traj.settings.get("fallback"), error=end_error(traj, reference, length),
                       run_seconds=traj.stats["run_seconds"], rk4_error=end_error(fixed, reference, length),
                       rk4_estimate=fixed.stats["error_estimate"], rk4_run_seconds=fixed.stats["run_seconds"],
                       leapfrog_error=None if leapfrog is None else end_error(leapfrog, reference, length),
                       leapfrog_estimate=None if leapfrog is None else leapfrog.stats["error_estimate"],
                       leapfrog_run_seconds=None if leapfrog is None else leapfrog.stats["run_seconds"])
            rows.append(row)
            lf = ("" if leapfrog is None else
                  f"; leapfrog error {row['leapfrog_error']:.2g}, estimate {row['leapfrog_estimate']:.2g}")
            print(f"  rtol {rtol:g}: auto {row['solver']}{' (fallback)' if row['fallback'] else ''} error "
                  f"{row['error']:.2g} ({row['error'] / rtol:.2g} rtol), {row['run_seconds']:.3g} s; rk4 error "
                  f"{row['rk4_error']:.2g}, estimate {row['rk4_estimate']:.2g}{lf}", flush=True)
    if not (args.quick or args.fixed_only):
        for name, (scene, model, t1, n_saves) in taut_variable_length_cases().items():
            start = time.perf_counter()
            reference = jt.simulate(scene, model, t1=t1, n_saves=n_saves, solver="dopri8", rtol=1e-13, atol=1e-13,
                                    max_steps=10**7)
            print(f"{name}: reference {time.perf_counter() - start:.1f} s", flush=True)
            for rtol in rtols:
                traj = jt.simulate(scene, model, t1=t1, n_saves=n_saves, rtol=rtol, atol=rtol, max_steps=10**7)
                rows.append(dict(scene=name, model=model, t1=t1, rtol=rtol, solver=traj.settings["solver"],
                                 fallback=traj.settings.get("fallback"), error=error_over_length(traj, reference),
                                 run_seconds=traj.stats["run_seconds"], rk4_error=None, rk4_estimate=None,
                                 rk4_run_seconds=None))
                print(f"  rtol {rtol:g}: auto {rows[-1]['solver']} error {rows[-1]['error']:.2g} "
                      f"({rows[-1]['error'] / rtol:.2g} rtol), {rows[-1]['run_seconds']:.3g} s", flush=True)
    if not (args.quick or args.fixed_only):
        for name, (scene, model, t1, end, length) in variable_length_cases().items():
            for rtol in rtols[:2]:  # 1e-10 is below the S3 reference's own error
                traj = jt.simulate(scene, model, t1=t1, n_saves=2, rtol=rtol, atol=rtol, max_steps=10**7)
                error = float(np.linalg.norm(np.asarray(traj.positions[-1, 0]) - end) / length)
                rows.append(dict(scene=name, model=model, t1=t1, rtol=rtol, solver=traj.settings["solver"],
                                 fallback=traj.settings.get("fallback"), error=error,
                                 run_seconds=traj.stats["run_seconds"], rk4_error=None, rk4_estimate=None,
                                 rk4_run_seconds=None))
                print(f"{name} rtol {rtol:g}: auto {rows[-1]['solver']} error {error:.2g} ({error / rtol:.2g} rtol), "
                      f"{rows[-1]['run_seconds']:.3g} s", flush=True)
    # The slack and tumbling scenes last, as a full run writes them.
    rows.sort(key=lambda r: r["scene"] in ("s2_deploy", "s3_retrieve"))
    out = dict(description=__doc__.split("\n\n")[0],
               reference="dopri8 rtol = atol = 1e-13, same model (the stiff light hard case: rk4 at 1/4 of its step)",
               note="one run on a shared 2-core machine", limit=jt._choice.RK4_ESTIMATE_LIMIT,
               leapfrog_limit=jt._choice.LEAPFROG_ESTIMATE_LIMIT, rows=rows)
    name = "auto_tolerance_quick.json" if args.quick else "auto_tolerance.json"
    write_json_atomic(RESULTS / name, out)
    print("wrote", RESULTS / name)


if __name__ == "__main__":
    main()
