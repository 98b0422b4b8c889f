"""A third opinion on the S2/S3 references: the numpy DeployingBead peer (experiments/peers/
numpy_deploying_bead.py) with scipy's DOP853 at tight tolerances, against the two jtether runs that
work_precision.py uses as reference and cross-check for bead:4 (Kvaerno5 1e-9 and Tsit5 1e-9), which differ by
3e-7 (S2) and 6e-5 (S3) of L at t1. A different implementation and method family says which of them, if either,
holds the converged solution — and so which errors in the S2/S3 tables are measurable.

    PYTHONPATH=. python experiments/deploy_reference_check.py      Writes results/deploy_reference_check.json.
"""

import json
import sys
import time
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import jtether as jt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from experiments.peers.numpy_deploying_bead import NumpyDeployingBead  # noqa: E402
from experiments.work_precision import RESULTS, SCENES, machine_info, rel_err, write_json_atomic  # noqa: E402

TOLS = (1e-9, 1e-10)


def main():
    wp = json.loads((RESULTS / "work_precision.json").read_text())
    out = dict(description=__doc__.split("\n\n")[0], machine=machine_info(),
               started=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), scenes={})
    for name in ("s2_deploy", "s3_retrieve"):
        sf = jt.load_scene(SCENES / f"{name}.toml")
        scene, t1 = sf.scene, float(sf.run.t1)
        ref = wp["scenes"][name]["references"]["bead:4"]
        primary, check, L = np.asarray(ref["end"]), np.asarray(ref["check_run"]["end"]), ref["length"]
        peer = NumpyDeployingBead(scene, 4)
        rows = []
        for tol in TOLS:
            try:
                y, n, seconds, st = peer.solve_ivp("DOP853", t1, tol, tol, max_seconds=240)
            except TimeoutError as e:
                rows.append(dict(method="DOP853", tol=tol, result=f"timeout: {e}"))
                continue
            end = peer.split(y, n)[0][0]
            rows.append(dict(method="DOP853", tol=tol, run_seconds=seconds, end=end.tolist(), **st,
                             vs_primary=rel_err(end, primary, L), vs_check=rel_err(end, check, L)))
            print(f"{name} DOP853 {tol:g}: {seconds:.3g} s, {st['inserted']} ins / {st['removed']} rem; "
                  f"|Δ|/L vs jtether {ref['primary']['solver']} {ref['primary']['tol']:g}: {rows[-1]['vs_primary']:.2g}, "
                  f"vs {ref['check']}: {rows[-1]['vs_check']:.2g}", flush=True)
        done = [r for r in rows if "end" in r]
        if len(done) == 2:
            out_self = rel_err(done[0]["end"], np.asarray(done[1]["end"]), L)
            print(f"{name}: DOP853 1e-9 vs 1e-10: {out_self:.2g}")
        else:
            out_self = None
        out["scenes"][name] = dict(rows=rows, primary=f"jtether {ref['primary']['solver']} {ref['primary']['tol']:g}",
                                   check=ref["check"], primary_vs_check=ref["error_estimate"],
                                   peer_self_difference=out_self)
    write_json_atomic(RESULTS / "deploy_reference_check.json", out)


if __name__ == "__main__":
    main()
