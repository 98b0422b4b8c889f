"""Runs per second of a 256-run Monte Carlo sweep batched by `vmap`, by `lax.map` at several batch sizes, and by a
Python loop over one compiled run, on this CPU. The default batch mode of `jt.monte_carlo` follows from it.

Scene: station keeping of a 1 km tether (EA ≈ 1e4 N log-normal with σ = 0.3, so the stiffness and with it the
step count varies from run to run; 100 kg end mass; Kelvin–Voigt α = 4 s) at 400 km, started 3–8° off the local
vertical, over 1500 s (about a quarter of an orbit), at rtol = atol = 1e-7, with two models: the elastic dumbbell
with Tsit5 (a 6-component state: per-step overhead dominates) and 5- and 10-bead chains with Kvaerno5 (30 and 60
components, the structured block-tridiagonal stage solve). Each mode runs the same 256 samples twice; the table reports the faster
(warm) pass, and the compile time separately.

Run:  python experiments/mc_batching.py            (256 runs, a few minutes on 2 shared cores)
      python experiments/mc_batching.py --cases "bead:10 + kvaerno5" --modes loop:1,vmap:n,map:8
      python experiments/mc_batching.py --quick    (32 runs, smoke test; writes mc_batching_quick.json)
"""

import argparse
import json
import os
import platform
from pathlib import Path

import jax
import numpy as np

import jtether as jt

from results_io import write_json_atomic

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"


def scene():
    return jt.Scene(jt.HillFrame.from_altitude(400e3), jt.Tether(1000.0, 1e-4, 1e4, jt.KelvinVoigt(4.0)),
                    jt.EndBody(100.0), initial=jt.Equilibrium(np.radians(5.0)))


UNCERTAINTY = jt.Uncertainty({
    "tether.EA": jt.LogNormal(1e4, 0.3),
    "end_body.mass": jt.Normal(100.0, 5.0, low=80.0),
    "initial.theta": jt.Uniform(np.radians(3.0), np.radians(8.0)),
})
RUN = dict(t1=1500.0, rtol=1e-7, atol=1e-7, n_saves=51)
CASES = {"dumbbell:elastic + tsit5": ("dumbbell:elastic", "tsit5"), "bead:5 + kvaerno5": ("bead:5", "kvaerno5"),
         "bead:10 + kvaerno5": ("bead:10", "kvaerno5")}
MODES = [("loop", 1), ("vmap", None)] + [("map", k) for k in (1, 4, 8, 16, 32)]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--cases", default=",".join(CASES), help="comma-separated (default: all)")
    parser.add_argument("--modes", default=",".join(f"{m}:{k or 'n'}" for m, k in MODES),
                        help="comma-separated batch:size, the loop first (default: all)")
    args = parser.parse_args()
    n = 32 if args.quick else 256
    values = jt.sample(jax.random.key(0), UNCERTAINTY, n)
    modes = [(m, n if k == "n" else int(k)) for m, k in (x.split(":") for x in args.modes.split(","))]
    path = RESULTS / ("mc_batching_quick.json" if args.quick else "mc_batching.json")
    # A run of some cases keeps the others' rows.
    cases = json.loads(path.read_text())["cases"] if path.exists() else {}
    for case in args.cases.split(","):
        model, solver = CASES[case]
        rows, reference = [], None
        for mode, k in modes:
            passes = []
            for _ in range(2):
                r = jt.run_samples(scene(), model, values, solver=solver, batch=mode, batch_size=k, **RUN)
                passes.append(r)
            r = min(passes, key=lambda p: p.stats["run_seconds"])
            reference = r if reference is None else reference
            diff = float(np.nanmax(np.abs(r.theta - reference.theta)))
            rows.append(dict(batch=mode, batch_size=k, runs_per_second=n / r.stats["run_seconds"],
                             run_seconds=r.stats["run_seconds"], compile_seconds=passes[0].stats["compile_seconds"],
                             n_failed=r.n_failed, max_theta_difference_from_loop=diff))
            print(f"{case}: {mode:5s} {k:4d}  {rows[-1]['runs_per_second']:8.1f} runs/s  run "
                  f"{r.stats['run_seconds']:6.2f} s  compile {rows[-1]['compile_seconds']:5.1f} s  |Δθ| vs loop "
                  f"{diff:.1e} rad", flush=True)
        loop = rows[0]["runs_per_second"]
        best = max(rows, key=lambda row: row["runs_per_second"])
        lines = [f"{case}, {n} runs", "", "| batch | batch size | runs/s | × loop | compile [s] |",
                 "|---|---|---|---|---|"]
        lines += [f"| {row['batch']} | {row['batch_size']} | {row['runs_per_second']:.1f} | "
                  f"{row['runs_per_second'] / loop:.2f} | {row['compile_seconds']:.1f} |" for row in rows]
        print("\n".join(lines) + f"\nfastest: {best['batch']} (batch size {best['batch_size']})\n", flush=True)
        cases[case] = dict(model=model, solver=solver, rows=rows, table_markdown="\n".join(lines),
                           fastest=dict(batch=best["batch"], batch_size=best["batch_size"]))
    write_json_atomic(path, dict(
        n_runs=n, scene="1 km tether at 400 km, EA log-normal (σ 0.3), end mass normal, θ0 uniform 3–8°, 1500 s",
        run=RUN, machine=dict(cpu_count=os.cpu_count(), platform=platform.platform(),
                              devices=[str(d) for d in jax.devices()], jax=jax.__version__),
        cases=cases,
    ), indent=2)


if __name__ == "__main__":
    main()
