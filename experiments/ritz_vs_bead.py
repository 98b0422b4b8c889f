"""Accuracy and cost of the Ritz model against the bead model on one station-keeping scene.

Scene: Hill frame at 400 km, L = 1 km, ρ = 0.1 kg/m, M = 100 kg (ρL/M = 1, so the tether's inertia matters),
EA = 1e4 N, Kelvin–Voigt α = 4 s, started at rest 10° from the local vertical in its own static equilibrium, one
orbit. Reference: ritz:8 at rtol = atol = 1e-11 (spectral in m; ritz:6 and ritz:8 agree to far below the errors
listed). Every model runs at rtol = atol = 1e-9 with the default solver (Kvaerno5, Newton root finder).

Errors: the largest end-body position difference over the orbit [m], and the largest relative difference of the
platform tension, read at σ = 1/80 of the line from the deployer (the midpoint of the last of 40 segments: the
Ritz models sample 40 segments, so only bead:40's last segment has its midpoint there; bead:10 and bead:20 get
only the end-body error). Timings are the compile and run seconds `simulate` reports, on this 2-core machine
shared with other jobs (so ±30 %).

Run: PYTHONPATH=. python experiments/ritz_vs_bead.py   (writes experiments/results/ritz_vs_bead.json)
"""

import json
import sys
from pathlib import Path

import numpy as np

import jtether as jt

sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))
from conftest import OMEGA, libration_scene  # noqa: E402

SAMPLES = 40


def main():
    scene = libration_scene(theta_deg=10.0, density=0.1)
    kw = dict(t1=2 * np.pi / OMEGA, n_saves=201)
    ref = jt.simulate(scene, jt.Ritz(8, n_samples=SAMPLES), rtol=1e-11, atol=1e-11, **kw)
    rows = []
    models = [jt.Ritz(m, n_samples=SAMPLES) for m in (2, 3, 4)] + [jt.Bead(n) for n in (10, 20, 40)]
    for model in models:
        traj = jt.simulate(scene, model, rtol=1e-9, atol=1e-9, **kw)
        position = float(np.max(np.linalg.norm(np.asarray(traj.end_position - ref.end_position), axis=-1)))
        comparable = not isinstance(model, jt.Bead) or model.n_segments == SAMPLES
        tension = (float(np.max(np.abs(np.asarray(traj.tension_platform / ref.tension_platform) - 1)))
                   if comparable else None)
        st = traj.stats
        rows.append(dict(model=model.spec, end_position_error_m=position, platform_tension_rel_error=tension,
                         compile_s=st["compile_seconds"], run_s=st["run_seconds"],
                         accepted=st["num_accepted_steps"], rejected=st["num_rejected_steps"]))
        r = rows[-1]
        print(f"{r['model']:>8}  end {position:9.2e} m  tension "
              f"{'   —    ' if tension is None else f'{tension:9.2e}'}  compile {r['compile_s']:6.1f} s  run "
              f"{r['run_s']:6.2f} s  steps {r['accepted']} (+{r['rejected']} rejected)")
    out = Path(__file__).parent / "results" / "ritz_vs_bead.json"
    out.write_text(json.dumps(dict(scene="libration_scene(theta_deg=10, density=0.1), one orbit", rows=rows),
                              indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
