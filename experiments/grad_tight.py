"""Gradients at tight tolerances (issue 13, item 3): reverse and forward mode through a solver against central
differences, on the retrieval scene of tests/test_gradients.py stopped at t1 = 1000 s (bead:3, d θ(t1)/d rate,
rate = −0.1 m/s, end mass 100 kg; no removal happens before 1000 s).

    python experiments/grad_tight.py [--solvers kvaerno5,kvaerno3] [--modes rev,fwd] [--rtols 1e-9,1e-10,1e-12]
                                     [--max-steps 16384] [--fd]

The tolerance is traced, so one compile serves every rtol of a solver and mode. --fd prints the central
differences (--fd-solver, Kvaerno5 by default) at rtol = atol = 1e-13 and 1e-12 for three steps h
(truncation and solver noise). Each concrete run's step count is printed before the gradients; a gradient
whose run exhausts --max-steps raises.
"""

import argparse
import time

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)
import jtether as jt  # noqa: E402

OMEGA = float(jt.HillFrame.from_altitude(400e3).mean_motion)
P0 = np.array([-0.1, 100.0])
T1 = 1000.0
# Central difference of Kvaerno5 at rtol = atol = 1e-13, h = 1e-4 (see --fd; tests/test_gradients_tight.py
# gives the truncation and noise measurements).
REFERENCE = 2.061611472


def scene_of(p):
    return jt.Scene(jt.HillFrame(OMEGA), jt.Tether(600.0, 1e-4, 1e4, jt.KelvinVoigt(1.0)), jt.EndBody(p[1]),
                    initial=jt.Equilibrium(0.05), deployer=jt.UniformRate(p[0], 250.0))


MODEL = jt.DeployingBead.for_scene(scene_of(jnp.asarray(P0)), 3)


def theta(rate, rtol, solver, max_steps, adjoint=None):
    p = jnp.stack([jnp.asarray(rate, float), jnp.asarray(P0[1])])
    traj = jt.simulate(scene_of(p), MODEL, solver=solver, t1=T1, n_saves=3, rtol=rtol, atol=rtol,
                       max_steps=max_steps, adjoint=adjoint)
    # 0·t, with the primal returned beside the gradient, keeps the run's failure check (attached to the save
    # times) live under a transformation: without both a run that exhausts max_steps is differentiated silently
    # where it stopped.
    return traj.theta[-1] + 0.0 * traj.t[-1]


def gradient_fn(name, mode, max_steps):
    """(θ, dθ/d rate): the primal is returned too, or the failure check it carries would be dropped."""
    if mode == "rev":
        return eqx.filter_jit(jax.value_and_grad(lambda r, tol: theta(r, tol, name, max_steps)))
    return eqx.filter_jit(lambda r, tol: jax.jvp(
        lambda x: theta(x, tol, name, max_steps, dfx.ForwardMode()), (r,), (jnp.ones(()),)))


def central_differences(solver, tols=(1e-13, 1e-12), steps=(1e-3, 3e-4, 1e-4)):
    for tol in tols:
        for h in steps:
            t = time.perf_counter()
            up, down = (float(theta(P0[0] + s * h, tol, solver, 2_000_000)) for s in (1, -1))
            print(f"FD {solver} rtol {tol:g} h {h:g}: {(up - down) / (2 * h):.12f} ({time.perf_counter() - t:.0f} s)",
                  flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--solvers", default="kvaerno5")
    ap.add_argument("--modes", default="rev,fwd")
    ap.add_argument("--rtols", default="1e-9,1e-10,1e-12")
    ap.add_argument("--max-steps", type=int, default=16384)
    ap.add_argument("--fd", action="store_true")
    ap.add_argument("--fd-solver", default="kvaerno5", help="dopri8 did not finish one run in 10 min here")
    a = ap.parse_args()
    if a.fd:
        central_differences(a.fd_solver)
    rtols = [float(r) for r in a.rtols.split(",")]
    for name in a.solvers.split(","):
        for tol in rtols:
            tr = jt.simulate(scene_of(P0), MODEL, solver=name, t1=T1, n_saves=3, rtol=tol, atol=tol,
                             max_steps=a.max_steps, throw=False)
            print(f"{name} rtol {tol:g}: {tr.stats['num_steps']} steps ({tr.stats['num_rejected_steps']} rejected), "
                  f"{tr.stats['run_seconds']:.2f} s, {tr.stats['result']}", flush=True)
        for mode in a.modes.split(","):
            g = gradient_fn(name, mode, a.max_steps)
            for tol in rtols:
                t = time.perf_counter()
                v = float(g(jnp.asarray(P0[0]), jnp.asarray(tol))[1])
                print(f"{name} {mode} rtol {tol:g}: {v:.12f} rel. error {abs(v - REFERENCE) / REFERENCE:.1e} "
                      f"({time.perf_counter() - t:.1f} s)", flush=True)


if __name__ == "__main__":
    main()
