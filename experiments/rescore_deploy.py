"""Re-scores the S2/S3 rows of results/work_precision.json in place against converged deploying-bead references,
without re-timing them: every row keeps its run time and end position; its `error`, `error_total` and
`tension_error` are recomputed as work_precision.py's `score` computes them.

work_precision.py used to take jtether Kvaerno5 at rtol 1e-9 as the bead:4 reference on S2/S3, cross-checked by
Tsit5 at 1e-9; the numpy peer (results/deploy_reference_check.json, DOP853 at 1e-10) put it 2.8e-6 (S2) and
6.1e-5 (S3) of L off. This computes bead:4's reference as `reference()` now does (Dopri8 at 1e-12, cross-check
Kvaerno5 at 1e-13), replaces references["bead:4"] of each scene, re-scores every row of the scene (the dumbbell's
own reference is unchanged, but its `error_total` is against bead:4, the finest model), and appends to the scene's
`rescorings` what was done, when and against what: the old reference and its distance from the new one, the new
reference's distance from the peer, and how Kvaerno5 (the cross-check's family) and Tsit5 approach the new
reference as rtol tightens. Redraws results/work_precision_<scene>.png. The file is written atomically. Then
prints, for docs/benchmark.md, the cheapest bead:4 run of jtether and of scipy at each error (targets between the
summary's); `--table` only prints it, from the JSON as it is.

    PYTHONPATH=. python experiments/rescore_deploy.py [--table]
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import jtether as jt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from experiments.summarise_work_precision import cheapest  # noqa: E402
from experiments.work_precision import (  # noqa: E402
    RESULTS,
    SCENES,
    configs,
    log,
    machine_info,
    plot,
    reference,
    reference_record,
    reference_scores,
    rel_err,
    run_jtether,
    score,
    write_json_atomic,
)

SCENE_NAMES = ("s2_deploy", "s3_retrieve")
MODEL = "bead:4"  # the deploying bead: the only S2/S3 model whose reference changed
PEER_TOL = 1e-10  # the peer's tightest DOP853 run in deploy_reference_check.json
# The cross-check family at looser tolerances, and the other explicit family: how they approach the reference.
CONVERGENCE = (("kvaerno5", 1e-10), ("kvaerno5", 1e-11), ("kvaerno5", 1e-12), ("tsit5", 1e-11))
FIELDS = ("error", "error_total", "tension_error")
TABLE_TARGETS = (1e-3, 1e-4, 1e-5, 1e-6)


def describe(ref):
    run = ref["primary"]
    return f"jtether {run['solver']} at {run['tol']:g}"


def rescore_scene(name, scene_out, peer_rows):
    sf = jt.load_scene(SCENES / f"{name}.toml")
    scene, t1 = sf.scene, float(sf.run.t1)
    old = scene_out["references"][MODEL]
    log(name, "reference", MODEL)
    new = reference_record(reference(scene, MODEL, t1, fixed_length=False))
    length = new["length"]
    log(f"  {describe(new)}: est. error {new['error_estimate']:.3g} ({new['check']})")

    peer = next(r for r in peer_rows if r.get("tol") == PEER_TOL and "end" in r)
    convergence = []
    for solver, tol in CONVERGENCE:
        run = run_jtether(scene, MODEL, solver, tol, t1, repeats=1, max_steps=4_000_000)
        convergence.append(dict(solver=solver, tol=tol, result=run["result"], steps=run["steps"],
                                run_seconds=run["run_seconds"], end=run["end"],
                                vs_reference=rel_err(run["end"], np.asarray(new["end"]), length),
                                vs_peer=rel_err(run["end"], np.asarray(peer["end"]), length)))
        log(f"  {solver} {tol:g}: vs reference {convergence[-1]['vs_reference']:.3g}, "
            f"vs peer {convergence[-1]['vs_peer']:.3g}")

    scene_out["references"][MODEL] = new
    refs = reference_scores(scene_out["references"])
    finest = refs[configs(quick=False)[name]["finest"]]
    changed = 0
    for row in scene_out["runs"]:
        before = [row.get(k) for k in FIELDS]
        score(row, refs, finest)
        changed += before != [row.get(k) for k in FIELDS]

    record = dict(
        when=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), script="experiments/rescore_deploy.py",
        what=f"references['{MODEL}'] replaced; {', '.join(FIELDS)} of every row recomputed from its stored end "
             "position and tension (run times not re-measured)",
        rows=len(scene_out["runs"]), rows_changed=changed,
        reference=describe(new), check=new["check"], error_estimate=new["error_estimate"],
        old_reference=dict(description=describe(old), **{k: v for k, v in old.items() if k != "nodes"}),
        old_reference_vs_new=rel_err(old["end"], np.asarray(new["end"]), length),
        old_check_vs_new=rel_err(old["check_run"]["end"], np.asarray(new["end"]), length),
        peer=f"numpy DeployingBead, DOP853 rtol = atol = {PEER_TOL:g} (results/deploy_reference_check.json)",
        peer_end=peer["end"],
        new_vs_peer=rel_err(new["end"], np.asarray(peer["end"]), length),
        check_vs_peer=rel_err(new["check_run"]["end"], np.asarray(peer["end"]), length),
        old_reference_vs_peer=rel_err(old["end"], np.asarray(peer["end"]), length),
        convergence=convergence, load_average=os.getloadavg(), machine=machine_info())
    scene_out.setdefault("rescorings", []).append(record)
    log(f"  old reference {record['old_reference_vs_new']:.3g} from the new; new {record['new_vs_peer']:.3g} from "
        f"the peer; {changed} of {len(scene_out['runs'])} rows changed")


def print_table(data):
    def cell(r):
        if r is None:
            return "not reached"
        return f"{r['solver']} {r['tol']:.0e}: {r['run_seconds']:.3g} s ({r['error']:.2g})"

    print("| scene | error ≤ | jtether (best) | best scipy | speed-up | jtether Kvaerno5 |")
    print("|---|---|---|---|---|---|")
    for name in SCENE_NAMES:
        runs = [r for r in data["scenes"][name]["runs"] if r["model"] == MODEL]
        for target in TABLE_TARGETS:
            j = cheapest(runs, target, pred=lambda r: r["kind"] == "jtether")
            sp = cheapest(runs, target, pred=lambda r: r["kind"] == "scipy")
            k = cheapest(runs, target, pred=lambda r: r["solver"] == "kvaerno5")
            ratio = f"{sp['run_seconds'] / j['run_seconds']:.2g}×" if j and sp else "—"
            print(f"| {name} | {target:.0e} | {cell(j)} | {cell(sp)} | {ratio} | {cell(k)} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--table", action="store_true", help="only print the table from the JSON")
    args = parser.parse_args()
    path = RESULTS / "work_precision.json"
    data = json.loads(path.read_text())
    if not args.table:
        peer = json.loads((RESULTS / "deploy_reference_check.json").read_text())
        for name in SCENE_NAMES:
            rescore_scene(name, data["scenes"][name], peer["scenes"][name]["rows"])
        write_json_atomic(path, data)
        for name in SCENE_NAMES:
            plot(data["scenes"][name], RESULTS / f"work_precision_{name}.png")
        log(f"re-scored {', '.join(SCENE_NAMES)} -> {path}")
    print_table(data)


if __name__ == "__main__":
    main()
