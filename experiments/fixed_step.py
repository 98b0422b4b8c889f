"""jtether's fixed-step `solver="rk4"` (jt.SubsteppedRK4: many RK4 substeps per diffrax step, at 0.9 × the
stability limit 2√2/ω_max) against the issue-5 floors, each measured in this one run on the same physics:
S4a/S4b (bead:20, ground tests) against MoorDyn's RK4 (experiments/peers/moordyn_line.py matches the physics term
by term; docs/benchmark.md), and S1-stiff (bead:10, one orbit) against scipy's Radau with its analytic sparse
Jacobian and a numpy fixed-step RK4 (experiments/peers/numpy_bead.py), with jtether's Kvaerno5 beside them.

The work-precision benchmark found jtether's adaptive solvers 2.5× slower than MoorDyn here: the step is set by
stability, both codes take similar step counts, and diffrax's loop costs ~3 µs per stage against ~1 µs for the
vector field. Substepping inside one diffrax step amortises the loop.

Error: |r_end − r_ref|/L at t1 (S4: 5 s; S1: one orbit), reference jtether Dopri8 at rtol = atol = 1e-12 (agreeing
with MoorDyn to 1e-13 on S4, docs/benchmark.md). Run time: median of `--repeats` after a warm-up (jtether: the
compiled call; MoorDyn: its Step call; scipy and the numpy RK4: fewer repeats when a run takes seconds).

Run:  python experiments/fixed_step.py      Writes results/fixed_step.json.
"""

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

import jtether as jt

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from experiments.peers.moordyn_line import MoorDynLine  # noqa: E402
from experiments.peers.numpy_bead import NumpyBead  # noqa: E402
from experiments.work_precision import moordyn_largest_stable, run_scipy  # noqa: E402

RESULTS = Path(__file__).parent / "results"
T1, N = 5.0, 20


def end_error(end, reference, length):
    return float(np.linalg.norm(np.asarray(end) - np.asarray(reference)) / length)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    rows = []
    for name in ("s4a_swing", "s4b_hang"):
        scene = jt.load_scene(ROOT / "examples" / "scenes" / f"{name}.toml").scene
        length = float(scene.tether.length)
        reference = jt.simulate(scene, f"bead:{N}", t1=T1, solver="dopri8", rtol=1e-12, atol=1e-12, n_saves=2)
        ref_end = np.asarray(reference.positions[-1, 0])
        for n_saves in (2, 11, 101):
            runs = [jt.simulate(scene, f"bead:{N}", t1=T1, solver="rk4", n_saves=n_saves)
                    for _ in range(args.repeats + 1)]
            seconds = [r.stats["run_seconds"] for r in runs[1:]]
            substeps = int(np.ceil((T1 / (n_saves - 1)) / jt.stable_substep(jt.Bead(N).max_frequency(scene))))
            rows.append(dict(scene=name, code="jtether", solver=f"rk4 ({n_saves - 1} diffrax steps × {substeps} "
                             "substeps)", run_seconds=statistics.median(seconds), run_seconds_all=seconds,
                             substep=T1 / (n_saves - 1) / substeps,
                             error=end_error(runs[-1].positions[-1, 0], ref_end, length)))
        for scheme in ("rk4",):
            md = MoorDynLine(scene, N)
            dt_stable = moordyn_largest_stable(scene, N, T1, scheme)
            for dt in (dt_stable, 5e-3, 2.5e-3):
                results = [md.run(T1, dt, scheme) for _ in range(args.repeats + 1)]
                seconds = [r[1] for r in results[1:]]
                rows.append(dict(scene=name, code="MoorDyn", solver=f"{scheme} dt = {dt:.4g}" + (
                    " (largest stable)" if dt == dt_stable else ""), run_seconds=statistics.median(seconds),
                    run_seconds_all=seconds, substep=dt, error=end_error(results[-1][0][0], ref_end, length)))
    scene = jt.load_scene(ROOT / "examples" / "scenes" / "s1_stiff.toml").scene
    t1, n, length = 2 * np.pi / float(scene.field.mean_motion), 10, float(scene.tether.length)
    reference = jt.simulate(scene, f"bead:{n}", t1=t1, solver="dopri8", rtol=1e-12, atol=1e-12, n_saves=2,
                            max_steps=10_000_000)
    ref_end = np.asarray(reference.positions[-1, 0])
    for solver, kwargs in (("rk4", dict(n_saves=11)), ("kvaerno5", dict(rtol=1e-7, atol=1e-7, n_saves=2))):
        runs = [jt.simulate(scene, f"bead:{n}", t1=t1, solver=solver, **kwargs) for _ in range(4)]
        seconds = [r.stats["run_seconds"] for r in runs[1:]]
        rows.append(dict(scene="s1_stiff", code="jtether", solver=solver + (" rtol 1e-7" if "rtol" in kwargs else
                                                                           " (10 diffrax steps)"),
                         run_seconds=statistics.median(seconds), run_seconds_all=seconds,
                         substep=jt.stable_substep(jt.Bead(n).max_frequency(scene)) if solver == "rk4" else
                         float("nan"), error=end_error(runs[-1].positions[-1, 0], ref_end, length)))
    radau = run_scipy(scene, n, "Radau", 1e-6, t1, 2, None)
    rows.append(dict(scene="s1_stiff", code="scipy", solver="Radau rtol 1e-6 (analytic sparse Jacobian)",
                     run_seconds=radau["run_seconds"], run_seconds_all=radau["run_seconds_all"], substep=float("nan"),
                     error=end_error(radau["end"], ref_end, length)))
    peer = NumpyBead(scene, n)
    h = jt.stable_substep(jt.Bead(n).max_frequency(scene)) / 2  # RK4 at half its limit reaches ~1e-10 here
    y, seconds, _ = peer.rk4(t1, h)
    rows.append(dict(scene="s1_stiff", code="numpy", solver="fixed-step RK4", run_seconds=seconds,
                     run_seconds_all=[seconds], substep=h, error=end_error(peer.split(y)[0][0], ref_end, length)))
    print(f"{'scene':10s} {'code':8s} {'method':42s} {'step [s]':>10s} {'run [s]':>9s} {'error':>9s}")
    for r in rows:
        print(f"{r['scene']:10s} {r['code']:8s} {r['solver']:42s} {r['substep']:10.4g} {r['run_seconds']:9.4f} "
              f"{r['error']:9.2e}")
    out = dict(description=__doc__.split("\n\n")[0], machine=dict(processor=platform.processor(),
                                                                  cpus=os.cpu_count()),
               note="medians of one run on a shared 2-core machine", t1=T1, model=f"bead:{N}", rows=rows)
    RESULTS.mkdir(exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=RESULTS, delete=False, suffix=".tmp") as f:
        json.dump(out, f, indent=1)
    os.replace(f.name, RESULTS / "fixed_step.json")
    print("wrote", RESULTS / "fixed_step.json")


if __name__ == "__main__":
    main()
