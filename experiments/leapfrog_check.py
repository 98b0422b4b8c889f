"""`SubsteppedLeapfrog` (solver="leapfrog") on S1-stiff: its stability bound checked on the linearised step map of
the real bead:10 equations, its convergence order, and its error/time against the work-precision reference.

1. Spectrum: the Jacobian J of the scaled vector field at the initial state (top eigenvalue vs the damped-oscillator
   model s² + αΩ²s + Ω² = 0), and the spectral radius of the linearised leapfrog substep map (q, rest, carried
   rate) ↦ (q', rest', rate') for h·Ω from 0.8 to 1.4 × the model bound `leapfrog_substep(Ω, αΩ, safety=1)`,
   against exp(h·max Re λ(J)) (the exact flow's growth at that point: the map is stable where it is no larger).
2. Convergence: end body after one orbit at substep h, h/2, h/4 (h the default step, 0.9 × the bound): errors
   against the work-precision reference (work_precision.json, same model and t1; its own error is ~1e-10, above
   the leapfrog's, so the order is read from the self-differences |x_h − x_h/2| / |x_h/2 − x_h/4|, 4 for second
   order); and the plain staggered leapfrog (predictor λ = ½, first order in the velocity forces) at its own,
   larger stable step, for contrast.

    PYTHONPATH=. python experiments/leapfrog_check.py      Writes results/leapfrog_check.json.
"""

import json
import math
import sys
import time
from pathlib import Path

import jax
import jax.flatten_util
import numpy as np

jax.config.update("jax_enable_x64", True)

import jtether as jt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from experiments.work_precision import RESULTS, SCENES, machine_info, rel_err, write_json_atomic  # noqa: E402


def main():
    sf = jt.load_scene(SCENES / "s1_stiff.toml")
    scene, t1 = sf.scene, float(sf.run.t1)
    model = jt.Bead(10)
    omega = float(model.max_frequency(scene))
    alpha = float(scene.tether.law.alpha)
    y0 = model.initial_state(scene)
    flat0, unflat = jax.flatten_util.ravel_pytree(y0)
    f = lambda x: jax.flatten_util.ravel_pytree(model.vector_field(0.0, unflat(x), scene))[0]  # noqa: E731
    J = np.asarray(jax.jacfwd(f)(flat0))
    lam = np.linalg.eigvals(J)
    top = lam[np.argmax(np.abs(lam))]
    growth = float(np.max(lam.real))
    model_top = complex(np.roots([1.0, alpha * omega**2, omega**2])[0])
    h_bound = jt.leapfrog_substep(omega, alpha * omega, safety=1.0)
    h_default = jt.leapfrog_substep(omega, alpha * omega)
    print(f"Ω = {omega:.4g} rad/s, top eig of J {top:.4g} (model {model_top:.4g}), max Re λ {growth:.3g}; "
          f"model bound h = {h_bound:.5g} s (hΩ = {h_bound * omega:.4g}), default {h_default:.5g} s")

    # Linearised substep map on the full state plus the carried rate, via a one-substep solver step.
    drift = model.drift
    g0 = model.vector_field(0.0, y0, scene)[1:]
    z0, unz = jax.flatten_util.ravel_pytree((y0, g0))

    def substep(z, h):
        (q, *rest), g = unz(z)
        rest = tuple(rest)
        ax = lambda a, x, y: jax.tree_util.tree_map(lambda xi, yi: a * xi + yi, x, y)  # noqa: E731
        rest_half = ax(h / 2, g, rest)
        q1 = ax(h, drift(rest_half, scene), q)
        g1 = model.vector_field(h, (q1, *ax(h, g, rest)), scene)[1:]
        return jax.flatten_util.ravel_pytree(((q1, *ax(h / 2, g1, rest_half)), g1))[0]

    jac = jax.jit(jax.jacfwd(substep))
    scan = []
    for factor in np.round(np.concatenate([np.arange(0.80, 0.96, 0.05), np.arange(0.96, 1.05, 0.01),
                                           np.arange(1.10, 1.41, 0.05)]), 3):
        h = float(factor * h_bound)
        rho = float(np.max(np.abs(np.linalg.eigvals(np.asarray(jac(z0, h))))))
        scan.append(dict(factor=float(factor), h=h, h_omega=h * omega, spectral_radius=rho,
                         exact_growth=math.exp(h * growth), stable=rho <= math.exp(h * growth) * (1 + 1e-9)))
        print(f"  h = {factor:.2f}·bound ({h:.5f} s): ρ = {rho:.9f} (exact flow {math.exp(h * growth):.9f})")
    unstable = [s["factor"] for s in scan if not s["stable"]]
    measured_bound = min(unstable) if unstable else None

    wp = json.loads((RESULTS / "work_precision.json").read_text())
    ref = wp["scenes"]["s1_stiff"]["references"]["bead:10"]
    ref_end, L = np.asarray(ref["end"]), ref["length"]
    k0 = math.ceil(t1 / h_default)
    conv, ends = [], []
    for k in (k0, 2 * k0, 4 * k0):
        tr = jt.simulate(scene, model, t1=t1, n_saves=2, solver=jt.SubsteppedLeapfrog(drift, k))
        ends.append(np.asarray(tr.end_position[-1]))
        conv.append(dict(substeps=k, h=t1 / k, error=rel_err(ends[-1], ref_end, L),
                         run_seconds=tr.stats["run_seconds"]))
        print(f"  k = {k}: h = {t1 / k:.5f} s, error {conv[-1]['error']:.3g}, {tr.stats['run_seconds']:.3g} s",
              flush=True)
    diffs = [float(np.linalg.norm(ends[i] - ends[i + 1]) / L) for i in range(2)]
    ratios = [diffs[0] / diffs[1]]
    print("self-differences", diffs, "ratio per halving:", ratios)
    h_half = jt.leapfrog_substep(omega, alpha * omega, predictor=0.5)
    k_half = math.ceil(t1 / h_half)
    staggered = []
    for k in (k_half, 2 * k_half):
        tr = jt.simulate(scene, model, t1=t1, n_saves=2, solver=jt.SubsteppedLeapfrog(drift, k, predictor=0.5))
        staggered.append(dict(substeps=k, h=t1 / k, error=rel_err(tr.end_position[-1], ref_end, L),
                              run_seconds=tr.stats["run_seconds"]))
        print(f"  λ = ½, k = {k}: h = {t1 / k:.5f} s, error {staggered[-1]['error']:.3g}", flush=True)
    write_json_atomic(RESULTS / "leapfrog_check.json", dict(
        description=__doc__.split("\n\n")[0], machine=machine_info(),
        started=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        omega=omega, alpha=alpha, top_eigenvalue=[top.real, top.imag], model_top=[model_top.real, model_top.imag],
        max_real_eigenvalue=growth, h_bound_model=h_bound, h_default=h_default, scan=scan,
        first_unstable_factor=measured_bound, convergence=conv, self_differences=diffs, self_difference_ratio=ratios,
        staggered_predictor_half=staggered))


if __name__ == "__main__":
    main()
