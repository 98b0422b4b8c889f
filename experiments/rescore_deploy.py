"""S2/S3 rows of work_precision.json scored again against an independent reference: the numpy DeployingBead peer
with DOP853 at rtol = atol = 1e-10 (results/deploy_reference_check.json; it moves by 6e-9 of L between 1e-9 and
1e-10 on S2). work_precision.json scores them against jtether Kvaerno5 at 1e-9, which the peer shows to be
2.8e-6 (S2) and 6e-5 (S3) off — more than its Tsit5 cross-check suggested. Nothing in work_precision.json is
changed; this prints the same-model matched-error table with both scorings and writes
results/deploy_rescored.json.

    PYTHONPATH=. python experiments/rescore_deploy.py
"""

import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from experiments.work_precision import RESULTS, write_json_atomic  # noqa: E402

TARGETS = [1e-3, 1e-4, 1e-5, 1e-6]


def cheapest(rows, target, key, pred):
    ok = [r for r in rows if pred(r) and r.get(key) is not None and math.isfinite(r[key]) and r[key] <= target
          and r.get("run_seconds") is not None]
    return min(ok, key=lambda r: r["run_seconds"]) if ok else None


def fmt(r):
    return "not reached" if r is None else f"{r['solver']} {r['tol']:.0e}: {r['run_seconds']:.3g} s"


def main():
    wp = json.loads((RESULTS / "work_precision.json").read_text())
    check = json.loads((RESULTS / "deploy_reference_check.json").read_text())
    out = dict(description=__doc__.split("\n\n")[0], scenes={})
    for name in ("s2_deploy", "s3_retrieve"):
        runs = [r for r in wp["scenes"][name]["runs"] if r["model"] == "bead:4"]
        peer_ref = [r for r in check["scenes"][name]["rows"] if r.get("tol") == 1e-10 and "end" in r]
        if not peer_ref:
            print(f"{name}: no peer reference at 1e-10")
            continue
        ref_end = np.asarray(peer_ref[0]["end"])
        L = wp["scenes"][name]["references"]["bead:4"]["length"]
        rows = []
        for r in runs:
            e = None if r.get("end") is None else float(np.linalg.norm(np.asarray(r["end"]) - ref_end) / L)
            rows.append(dict(kind=r["kind"], solver=r["solver"], tol=r["tol"], run_seconds=r.get("run_seconds"),
                             error_vs_jtether_kvaerno5=r.get("error"), error_vs_peer_dop853=e))
        prim = wp["scenes"][name]["references"]["bead:4"]
        out["scenes"][name] = dict(rows=rows, reference="numpy DeployingBead, DOP853 rtol = atol = 1e-10",
                                   jtether_reference_vs_peer=float(np.linalg.norm(np.asarray(prim["end"]) - ref_end)
                                                                   / L))
        print(f"\n#### {name}: bead:4, end-body error against the peer's DOP853 1e-10 (jtether's Kvaerno5 1e-9 "
              f"reference is {out['scenes'][name]['jtether_reference_vs_peer']:.2g} from it)\n")
        print("| error ≤ | jtether (best) | best scipy | speed-up | jtether Tsit5 | jtether Kvaerno5 |")
        print("|---|---|---|---|---|---|")
        for target in TARGETS:
            key = "error_vs_peer_dop853"
            j = cheapest(rows, target, key, lambda r: r["kind"] == "jtether")
            s = cheapest(rows, target, key, lambda r: r["kind"] == "scipy")
            t = cheapest(rows, target, key, lambda r: r["solver"] == "tsit5")
            k = cheapest(rows, target, key, lambda r: r["solver"] == "kvaerno5")
            ratio = f"{s['run_seconds'] / j['run_seconds']:.2g}×" if j and s else "—"
            print(f"| {target:.0e} | {fmt(j)} | {fmt(s)} | {ratio} | {fmt(t)} | {fmt(k)} |")
        print("\n| run | time [s] | error vs peer DOP853 1e-10 | error vs jtether Kvaerno5 1e-9 |")
        print("|---|---|---|---|")
        for r in rows:
            t = "timeout" if r["run_seconds"] is None else f"{r['run_seconds']:.3g}"
            e1 = "—" if r["error_vs_peer_dop853"] is None else f"{r['error_vs_peer_dop853']:.2g}"
            e2 = "—" if r["error_vs_jtether_kvaerno5"] is None else f"{r['error_vs_jtether_kvaerno5']:.2g}"
            print(f"| {r['kind']} {r['solver']} {r['tol']:.0e} | {t} | {e1} | {e2} |")
    write_json_atomic(RESULTS / "deploy_rescored.json", out)


if __name__ == "__main__":
    main()
