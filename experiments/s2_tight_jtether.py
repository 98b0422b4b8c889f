"""By-hand check for docs/benchmark.md: jtether bead:4 on S2 at Tsit5 1e-11 and Dopri8 1e-12, against the Kvaerno5 1e-9
reference of work_precision.json (the peer comparison: deploy_reference_check.json). Output kept in
results/s2_tight_jtether.log.

    PYTHONPATH=. python experiments/s2_tight_jtether.py
"""
import json, numpy as np, jax
jax.config.update("jax_enable_x64", True)
import jtether as jt
wp = json.load(open("experiments/results/work_precision.json"))
sf = jt.load_scene("examples/scenes/s2_deploy.toml"); scene=sf.scene
ref = wp["scenes"]["s2_deploy"]["references"]["bead:4"]; L = ref["length"]
for solver, tol in (("tsit5", 1e-11), ("dopri8", 1e-12)):
    tr = jt.simulate(scene, "bead:4", t1=6000.0, n_saves=2, solver=solver, rtol=tol, atol=tol, max_steps=4_000_000, throw=False)
    e = np.asarray(tr.end_position[-1])
    print(solver, tol, tr.stats["result"], tr.stats["num_steps"], "vs kvaerno5 1e-9 ref:", np.linalg.norm(e-np.asarray(ref["end"]))/L, "end", e.tolist(), flush=True)
