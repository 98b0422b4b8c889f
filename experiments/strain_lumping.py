"""The strain model's lumping error under a changing length, against the bead chain's: the data behind the strain
model's place in `model="auto"` (jtether/_default_model.py).

On the variable-length scenes of examples/scenes (S2-taut, S3-taut: taut deployment and retrieval; S2, S3: the
slack and tumbling hard cases), strain:N (N = 4 … 32, cells of L_max/N, KenCarp4 at rtol 1e-9, its solver error
~0.03 × rtol on S2-taut: strain_auto.json) and bead:N (N = 4 … 16, the automatic solver at rtol 1e-9) run to t1.
The continuum answer is the Richardson extrapolation of strain:16 and strain:32 at the order observed from 8, 16,
32; each model's error is its end-body distance from it at t1 over the longest deployed length, beside the
default model's estimate for bead:N (`model_error_estimate`). Once a run takes longer than `--budget` seconds
the finer ones of that model are skipped and recorded as such. Each scene's result replaces its entry in the JSON
(the others are kept), so scenes can be rerun one by one.

On S2-taut a converged reference exists as well: ritz:6 and hermite:4 under Kvaerno5 at rtol 1e-9, which agree
with each other to a few 1e-9 of L_max; there each run's distance from ritz:6 at t1 is recorded too
(`error_vs_galerkin`), and the extrapolation is judged by it.

Run:  python experiments/strain_lumping.py [--scenes s2_taut,s3_taut,...]     Writes results/strain_lumping.json.
"""

import argparse
import json
import math
import time
import warnings
from pathlib import Path

import numpy as np

import jtether as jt
from results_io import write_json_atomic
from work_precision import machine_info

RESULTS = Path(__file__).parent / "results"
SCENES = Path(__file__).parent.parent / "examples" / "scenes"
STRAIN_N = (4, 8, 16, 32)
BEAD_N = (4, 8, 16)
RTOL = 1e-9
# Scenes with a converged Galerkin reference (the two must agree: their distance is recorded).
GALERKIN_REFERENCE = {"s2_taut": ("ritz:6", "hermite:4")}


def least_tension(traj):
    """The least tension [N] over the saves on the links whose both ends are active (padding excluded)."""
    active = np.asarray(traj.active)
    links = active[:, :-1] & active[:, 1:]
    return float(np.min(np.where(links, np.asarray(traj.tensions), np.inf)))


def one(scene, model, solver, t1):
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        traj = jt.simulate(scene, model, solver=solver, t1=t1, n_saves=121, rtol=RTOL, atol=RTOL,
                           max_steps=4_000_000)
    return dict(model=model, solver=traj.settings["solver"], rtol=RTOL, end=np.asarray(traj.end_position[-1]).tolist(),
                wall_seconds=time.perf_counter() - start, run_seconds=traj.stats["run_seconds"],
                steps=int(traj.stats["num_steps"]), inserted=traj.stats.get("inserted"),
                removed=traj.stats.get("removed"), min_tension=least_tension(traj),
                warnings=[str(w.message)[:200] for w in caught])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", default="s2_taut,s3_taut,s2_deploy,s3_retrieve")
    parser.add_argument("--budget", type=float, default=120.0, help="skip a model's finer runs past this [s]")
    args = parser.parse_args()
    path = RESULTS / "strain_lumping.json"
    out = json.loads(path.read_text()) if path.exists() else dict(scenes={})
    out.update(started=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), machine=machine_info(), rtol=RTOL)
    for name in args.scenes.split(","):
        loaded = jt.load_scene(str(SCENES / f"{name}.toml"))
        scene, t1 = loaded.scene, float(loaded.run.t1)
        scale = float(scene.deployer.length_range(float(scene.tether.length))[1])
        rows = []
        for family, counts, solver in (("strain", STRAIN_N, "kencarp4"), ("bead", BEAD_N, "auto")):
            over = False
            for n in counts:
                spec = f"{family}:{n}"
                if over:
                    rows.append(dict(model=spec, skipped=f"a coarser run took over {args.budget:g} s"))
                    continue
                try:
                    row = one(scene, spec, solver, t1)
                except jt.SimulationError as error:  # a failed run is a row that says so
                    rows.append(dict(model=spec, failed=str(error)[:300]))
                    print(f"  {name} {spec}: FAILED {str(error)[:150]}", flush=True)
                    over = True
                    continue
                rows.append(row)
                over = row["wall_seconds"] > args.budget
                print(f"  {name} {spec} ({row['solver']}): {row['run_seconds']:.3g} s, {row['steps']} steps, "
                      f"least tension {row['min_tension']:.3g} N", flush=True)
        ends = {r["model"]: np.asarray(r["end"]) for r in rows if "end" in r}
        result = dict(title=loaded.name, toml=(SCENES / f"{name}.toml").read_text(), t1=t1, error_scale=scale,
                      rows=rows)
        if name in GALERKIN_REFERENCE:
            galerkin = {spec: np.asarray(jt.simulate(scene, spec, solver="kvaerno5", t1=t1, n_saves=2, rtol=RTOL,
                                                     atol=RTOL, max_steps=4_000_000).end_position[-1])
                        for spec in GALERKIN_REFERENCE[name]}
            first, second = GALERKIN_REFERENCE[name]
            result["galerkin_agreement"] = float(np.linalg.norm(galerkin[first] - galerkin[second]) / scale)
            for r in rows:
                if "end" in r:
                    r["error_vs_galerkin"] = float(np.linalg.norm(np.asarray(r["end"]) - galerkin[first]) / scale)
            print(f"{name}: {first} and {second} agree to {result['galerkin_agreement']:.2e}", flush=True)
        if all(f"strain:{n}" in ends for n in STRAIN_N[-3:]):
            d1 = np.linalg.norm(ends["strain:16"] - ends["strain:8"])
            d2 = np.linalg.norm(ends["strain:32"] - ends["strain:16"])
            order = math.log2(d1 / d2)
            p = max(1.0, min(order, 2.0))  # extrapolate at the observed order, between first and second
            continuum = ends["strain:32"] + (ends["strain:32"] - ends["strain:16"]) / (2**p - 1)
            for r in rows:
                if "end" in r:
                    r["error"] = float(np.linalg.norm(np.asarray(r["end"]) - continuum) / scale)
                    if r["model"].startswith("bead:"):
                        r["estimate"] = jt.model_error_estimate(scene, r["model"], t1)
            result.update(observed_order=order, extrapolation_order=p, continuum_end=continuum.tolist())
            print(f"{name}: strain order {order:.2f}; " + ", ".join(
                f"{r['model']} {r['error']:.2e}" for r in rows if "error" in r), flush=True)
        else:
            result["no_continuum"] = "the finer strain runs were skipped or failed: no extrapolation"
            print(f"{name}: no continuum (finer strain runs skipped)", flush=True)
        out["scenes"][name] = result
        write_json_atomic(path, out)


if __name__ == "__main__":
    main()
