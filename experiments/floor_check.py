"""The issue-5 floors, re-measured interleaved: on a shared machine the load changes between the minutes in which
work_precision.py times jtether and a peer, so here every round times all methods of a floor back to back and the
ratio is taken within each round (median over rounds reported).

- S1-stiff (bead:10, one orbit), error ≤ 1e-6 of L: jtether `solver="rk4"` (jt.SubsteppedRK4 at the default
  stable substep, n_saves = 2) against scipy Radau at rtol 1e-6 with the analytic sparse Jacobian (the best scipy
  method at 1e-6 in work_precision.json) and the numpy fixed-step RK4 at jtether's substep and at the half of its
  own largest bounded step (both reach ~1e-10 there). Also jtether `solver="leapfrog"` (jt.SubsteppedLeapfrog at
  its default step `leapfrog_substep(Ω, αΩ)`, one force evaluation per substep, second order); every peer's ratio
  is given to both jtether methods (`ratio_to_jtether`: to rk4; `ratio_to_jtether_leapfrog`).
- S4a/S4b (bead:20, 5 s): jtether rk4 against MoorDyn RK4 at its largest stable dt (work_precision.json's value).

Errors against the references of experiments/results/work_precision.json (same model, same t1).

    PYTHONPATH=. python experiments/floor_check.py [--rounds 3]      Writes results/floor_check.json.
"""

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import jtether as jt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from experiments.peers.moordyn_line import MoorDynLine  # noqa: E402
from experiments.peers.numpy_bead import NumpyBead  # noqa: E402
from experiments.work_precision import RESULTS, SCENES, machine_info, rel_err, run_scipy, write_json_atomic  # noqa: E402


def jtether_rk4(scene, model, t1):
    spec = jt.model_from_spec(model)
    k = max(1, math.ceil(t1 / jt.stable_substep(spec.max_frequency(scene))))
    tr = jt.simulate(scene, model, t1=t1, n_saves=2, solver=jt.SubsteppedRK4(k))
    return np.asarray(tr.end_position[-1]), tr.stats["run_seconds"], dict(substeps=k, h=t1 / k)


def jtether_leapfrog(scene, model, t1):
    spec = jt.model_from_spec(model)
    omega = float(spec.max_frequency(scene))
    h = jt.leapfrog_substep(omega, float(getattr(scene.tether.law, "alpha", 0.0)) * omega)
    k = max(1, math.ceil(t1 / h))
    tr = jt.simulate(scene, model, t1=t1, n_saves=2, solver=jt.SubsteppedLeapfrog(spec.drift, k))
    return np.asarray(tr.end_position[-1]), tr.stats["run_seconds"], dict(substeps=k, h=t1 / k)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    wp = json.loads((RESULTS / "work_precision.json").read_text())
    out = dict(description=__doc__.split("\n\n")[0], machine=machine_info(), rounds=args.rounds,
               started=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), floors={})

    # S1-stiff
    sf = jt.load_scene(SCENES / "s1_stiff.toml")
    scene, t1 = sf.scene, float(sf.run.t1)
    ref = wp["scenes"]["s1_stiff"]["references"]["bead:10"]
    ref_end, L = np.asarray(ref["end"]), ref["length"]
    peer = NumpyBead(scene, 10)
    h_jt = jtether_rk4(scene, "bead:10", t1)[2]["h"]  # compiles
    jtether_leapfrog(scene, "bead:10", t1)
    h_half = wp["scenes"]["s1_stiff"]["rk4"]["h_stable"] / 2
    rows = []
    for i in range(args.rounds):
        r = {}
        end, sec, info = jtether_rk4(scene, "bead:10", t1)
        r["jtether rk4"] = dict(run_seconds=sec, error=rel_err(end, ref_end, L), **info)
        end, sec, info = jtether_leapfrog(scene, "bead:10", t1)
        r["jtether leapfrog"] = dict(run_seconds=sec, error=rel_err(end, ref_end, L), **info)
        radau = run_scipy(scene, 10, "Radau", 1e-6, t1, 1, None)
        r["scipy Radau 1e-6"] = dict(run_seconds=radau["run_seconds"], error=rel_err(radau["end"], ref_end, L))
        for label, h in (("numpy RK4 at jtether's substep", h_jt), ("numpy RK4 at h_stable/2", h_half)):
            y, sec, st = peer.rk4(t1, h)
            r[label] = dict(run_seconds=sec, error=rel_err(peer.split(y)[0][0], ref_end, L), h=st["h"])
        for k, v in r.items():
            if k != "jtether rk4":
                v["ratio_to_jtether"] = v["run_seconds"] / r["jtether rk4"]["run_seconds"]
            if not k.startswith("jtether"):
                v["ratio_to_jtether_leapfrog"] = v["run_seconds"] / r["jtether leapfrog"]["run_seconds"]
        rows.append(r)
        print(f"S1-stiff round {i}: " + "; ".join(f"{k}: {v['run_seconds']:.3g} s, err {v['error']:.2g}"
                                                  + (f", ×{v['ratio_to_jtether']:.3g}" if 'ratio_to_jtether' in v
                                                     else "") for k, v in r.items()), flush=True)
    out["floors"]["s1_stiff"] = dict(rounds=rows, median_ratio={
        k: statistics.median(r[k]["ratio_to_jtether"] for r in rows) for k in rows[0] if k != "jtether rk4"},
        median_ratio_to_leapfrog={k: statistics.median(r[k]["ratio_to_jtether_leapfrog"] for r in rows)
                                  for k in rows[0] if not k.startswith("jtether")},
        median_seconds={k: statistics.median(r[k]["run_seconds"] for r in rows) for k in rows[0]},
        floor=dict(scipy=10, numpy_rk4=100))

    # S4
    for name in ("s4a_swing", "s4b_hang"):
        sf = jt.load_scene(SCENES / f"{name}.toml")
        scene, t1 = sf.scene, float(sf.run.t1)
        ref = wp["scenes"][name]["references"]["bead:20"]
        ref_end, L = np.asarray(ref["end"]), ref["length"]
        dt = wp["scenes"][name]["moordyn_rk4_largest_stable_dt"]
        md = MoorDynLine(scene, 20)
        jtether_rk4(scene, "bead:20", t1)
        md.run(t1, dt, "rk4")
        rows = []
        for i in range(max(5, args.rounds)):
            end, sec, info = jtether_rk4(scene, "bead:20", t1)
            nodes, msec, _ = md.run(t1, dt, "rk4")
            rows.append({"jtether rk4": dict(run_seconds=sec, error=rel_err(end, ref_end, L), **info),
                         "MoorDyn rk4 largest stable dt": dict(run_seconds=msec, dt=dt,
                                                               error=rel_err(nodes[0], ref_end, L),
                                                               ratio_to_jtether=msec / sec)})
        med = statistics.median(r["MoorDyn rk4 largest stable dt"]["ratio_to_jtether"] for r in rows)
        out["floors"][name] = dict(rounds=rows, median_ratio={"MoorDyn rk4 largest stable dt": med}, floor=1)
        print(f"{name}: jtether rk4 {statistics.median(r['jtether rk4']['run_seconds'] for r in rows):.3g} s "
              f"(err {rows[-1]['jtether rk4']['error']:.2g}); MoorDyn rk4 dt={dt:.4g} "
              f"{statistics.median(r['MoorDyn rk4 largest stable dt']['run_seconds'] for r in rows):.3g} s (err "
              f"{rows[-1]['MoorDyn rk4 largest stable dt']['error']:.2g}); median ratio ×{med:.3g}", flush=True)
    out["wall_seconds"] = time.time() - time.mktime(time.strptime(out["started"], "%Y-%m-%d %H:%M:%S UTC"))
    write_json_atomic(RESULTS / "floor_check.json", out)
    print("median ratios:", {k: v["median_ratio"] for k, v in out["floors"].items()})


if __name__ == "__main__":
    main()
