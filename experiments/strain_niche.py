"""Where the strain model is the cheapest at a fixed length, in two parts.

- `lumping`: strain:N's lumping error on the fixed-length orbit scenes of experiments/model_resolution.py (S1-soft,
  S1-stiff and the S1-soft calibration variants), run as the bead chains were there (rk4 at rtol 1e-11), against
  the same extrapolated continuum (model_resolution.json), beside bead:N's error and the default model's bead:N
  estimate: can strain:N take bead:N's place under bead:N's estimate?
- `cost`: strain:N under KenCarp4 against bead:N under the automatic solver (rk4 at its stability step) at the same
  N and rtol, on S1-stiff (one orbit, stiffness ratio 5.6e4 at bead:10), where the bead chain's explicit step is
  set by its axial modes (Ω_max ∝ N) and KenCarp4's by the slow motion. N = 10, 20, 40; rtol 1e-6, 1e-8. Error:
  the largest end-body distance over 101 saves, over L, against hermite:4 under Kvaerno5 at rtol 1e-11. Run time:
  median of `--repeats` compiled runs, all in this one process.

- `damped`: the same comparison on S1-stiff's line with S2-taut's damping (Kelvin–Voigt α = 0.1 s instead of
  0.01 s), N = 5, 10, 20: there the bead chain's top mode is overdamped (αΩ_max > 2) and the automatic solver
  gives it Kvaerno5.

Run:  python experiments/strain_niche.py [--parts lumping,cost,damped] [--repeats 3]
Writes results/strain_niche.json (each part replaces its own entry).
"""

import argparse
import json
import time
from pathlib import Path

import equinox as eqx
import numpy as np

import jtether as jt
import model_resolution
from hermite_solvers import distance
from results_io import write_json_atomic
from strain_solvers import run
from work_precision import machine_info

RESULTS = Path(__file__).parent / "results"
SCENE = Path(__file__).parent.parent / "examples" / "scenes" / "s1_stiff.toml"
SEGMENTS = (10, 20, 40)
TOLERANCES = (1e-6, 1e-8)


def lumping(out):
    """strain:N on model_resolution's fixed-length orbit cases, against their extrapolated continuum."""
    data = json.loads((RESULTS / "model_resolution.json").read_text())
    cases = [(name, jt.load_scene(model_resolution.SCENES / f"{name}.toml"), "canonical")
             for name in ("s1_soft", "s1_stiff")]
    cases = [(name, loaded.scene, float(loaded.run.t1), part) for name, loaded, part in cases]
    cases += [(label, scene, t1, "calibration") for label, scene, t1, _ in model_resolution.calibration_cases()
              if label.startswith("S1")]
    out["lumping"] = {}
    for label, scene, t1, part in cases:
        reference = data[part]["scenes"][label]
        beads = {r["model"]: r for r in reference["rows"] if r["model"].startswith("bead:") and "error" in r}
        rows = []
        for n in sorted({int(m.split(":")[1]) for m in beads} & {4, 8, 16, 32}):
            row = model_resolution.run(scene, f"strain:{n}", t1)
            row["error"] = float(np.linalg.norm(np.asarray(row["end"]) - np.asarray(reference["extrapolated_end"]))
                                 / reference["error_scale"])
            row["bead_error"] = beads[f"bead:{n}"]["error"]
            row["bead_estimate"] = jt.model_error_estimate(scene, f"bead:{n}", t1)
            rows.append(row)
            print(f"  {label}: strain:{n} error {row['error']:.2e}, bead:{n} {row['bead_error']:.2e}, bead "
                  f"estimate {row['bead_estimate']:.2e}, run {row['run_seconds']:.3g} s", flush=True)
        out["lumping"][label] = dict(t1=t1, part=part, rows=rows)
        write_json_atomic(RESULTS / "strain_niche.json", out)


def cost(out, label, scene, segments, repeats):
    """strain:N under KenCarp4 against bead:N under the automatic solver, N in `segments`, on `scene`."""
    t1 = 2 * np.pi / float(scene.field.mean_motion)
    length = float(scene.tether.length)
    result = dict(scene=jt.dump_scene(scene, name=label), t1=t1, n_saves=101, repeats=repeats, rows=[])
    out.setdefault("cost", {})[label] = result
    finest, _, _ = run(scene, t1, "hermite:4", "kvaerno5", 1e-11, 0)
    for n in segments:
        for rtol in TOLERANCES:
            for model, solver in ((f"bead:{n}", "auto"), (f"strain:{n}", "kencarp4")):
                traj, first, median = run(scene, t1, model, solver, rtol, repeats, max_steps=4_000_000)
                row = dict(model=model, segments=n, solver=traj.settings["solver"], rtol=rtol,
                           error=distance(traj, finest, length), steps=int(traj.stats["num_steps"]),
                           substeps=traj.settings.get("substeps"), first_seconds=first, run_seconds=median,
                           stiffness_ratio=jt.stiffness_ratio(scene, jt.model_from_spec(model, scene)))
                result["rows"].append(row)
                print(f"  {label}: {model:9s} {row['solver']:8s} {rtol:g}: error {row['error']:.2e} run {median:.3g} s "
                      f"(ratio {row['stiffness_ratio']:.2g})", flush=True)
            write_json_atomic(RESULTS / "strain_niche.json", out)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--parts", default="lumping,cost,damped")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    path = RESULTS / "strain_niche.json"
    out = json.loads(path.read_text()) if path.exists() else {}
    out.update(started=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), machine=machine_info())
    for part in args.parts.split(","):
        if part == "lumping":
            lumping(out)
        elif part == "cost":
            cost(out, "S1-stiff", jt.load_scene(str(SCENE)).scene, SEGMENTS, args.repeats)
        elif part == "damped":
            # S1-stiff's line with S2-taut's damping (alpha 0.1 s): the bead chain's top mode overdamped from N = 4.
            scene = eqx.tree_at(lambda s: s.tether.law, jt.load_scene(str(SCENE)).scene, jt.KelvinVoigt(0.1))
            cost(out, "S1-stiff, alpha = 0.1 s", scene, (5, 10, 20), args.repeats)
        else:
            raise SystemExit(f"unknown part {part!r}; parts: lumping, cost, damped")


if __name__ == "__main__":
    main()
