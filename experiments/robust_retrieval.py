"""Robust tuning of a retrieval tension-control law: 10 km → 100 m at 400 km, over a sampled batch of uncertain
scenes, with optax on the mean and the upper tail of a cost; the tuned gains are then checked against the
stability region of the linearised closed loop (docs/models.md §12.3) and re-simulated with the bead model.

The law, applied through a capstan reel (jt.TensionLaw in a jt.Reel):

    T_c/m̂ = ω²[a(L − L_c) + b L̇/ω + 3L_c + L(c θ + d θ̇/ω)],   L_c = 100 m, m̂ = 25 kg (the controller's mass).

Retrieval is the hard direction: with L̇/L < 0 the Coriolis term pumps libration, whose amplitude grows like 1/L
(docs/references.md §3), i.e. 100-fold here, unless the tension feeds libration back (c, d). The classical law
(c = d = 0, "classical" below) tumbles the tether from a 10 km start. The tuning starts from a hand-picked law
with libration-rate feedback, (a, b, c, d) = (4, 4, 0, 3) ("start"), the best of a coarse random search of 60
nominal runs over a ∈ [3.2, 8], b ∈ [0.5, 6], c, d ∈ [−4, 4] (the landscape is rough where runs tumble, so
gradient descent needs a start where they do not).

Uncertain (sampled from an explicit PRNG key): the true end mass (log-normal, σ = 10 % around 25 kg), the
initial libration angle (normal, σ = 2°) and rate (normal, σ = 0.1ω), the reel inertia (uniform ±20 %), and the
initial reel rate (normal, σ = 0.2 m/s).

Cost of one run over t1 = 4 orbits (rigid dumbbell; saves every 1/20 orbit):
    J = mean(θ²)/θ_ref² + ((L(t1) − L_c)/L_c)² + 10·relu(1 − T_min/T_floor)²,
θ_ref = 5°, T_floor = 10 % of the static tension 3m̂ω²L_c at the target (a tether cannot push).
Objective: mean(J) + CVaR₉₀(J) (the mean of the worst 10 %) over the training batch.

Run:  python experiments/robust_retrieval.py [--quick]
Writes results/robust_retrieval.json and results/robust_retrieval.png (or *_quick.*).
"""

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import matplotlib
import numpy as np
import optax

import jtether as jt

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

FIELD = jt.HillFrame.from_altitude(400e3)
OMEGA = float(FIELD.mean_motion)
ORBIT = 2 * np.pi / OMEGA
TARGET, MASS, INERTIA, RADIUS, STORED = 100.0, 25.0, 0.05, 0.15, 2000.0
THETA_REF = np.radians(5.0)
T_FLOOR = 0.1 * 3 * MASS * OMEGA**2 * TARGET
CLASSICAL_GAINS = np.array([4.0, 2.0, 0.0, 0.0])
START_GAINS = np.array([4.0, 4.0, 0.0, 3.0])
RESULTS = Path(__file__).parent / "results"


def scene_of(gains, sample):
    """The retrieval scene for gains (a, b, c, d) and one uncertain sample (mass, θ0, θ̇0, inertia factor, L̇0)."""
    law = jt.TensionLaw(gains[0], gains[1], TARGET, mass=MASS, c=gains[2], d=gains[3])
    reel = jt.Reel(INERTIA * sample[3], RADIUS, STORED, law, min_length=1.0, initial_rate=sample[4])
    return jt.Scene(field=FIELD, tether=jt.Tether(10e3, 5e-4, 2e4, jt.KelvinVoigt(0.1)),
                    end_body=jt.EndBody(sample[0]), initial=jt.Equilibrium(sample[1], theta_rate=sample[2]),
                    deployer=reel)


def sample_batch(key, n):
    k = jax.random.split(key, 5)
    return jnp.stack([
        MASS * jnp.exp(0.1 * jax.random.normal(k[0], (n,))),
        np.radians(2.0) * jax.random.normal(k[1], (n,)),
        0.1 * OMEGA * jax.random.normal(k[2], (n,)),
        jax.random.uniform(k[3], (n,), minval=0.8, maxval=1.2),
        0.2 * jax.random.normal(k[4], (n,)),
    ], axis=1)


NOMINAL = jnp.array([MASS, 0.0, 0.0, 1.0, 0.0])
RUN = dict(t1=4 * ORBIT, solver="tsit5", rtol=1e-7, atol=1e-7, n_saves=81, max_steps=16384)
MODEL = jt.RigidDumbbell()


def run_costs(gains, sample):
    traj = jt.simulate(scene_of(gains, sample), MODEL, throw=False, **RUN)
    theta, length = traj.theta, traj.length
    cost = (jnp.mean(theta**2) / THETA_REF**2 + (length[-1] / TARGET - 1.0) ** 2
            + 10.0 * jax.nn.relu(1.0 - jnp.min(traj.tension_platform) / T_FLOOR) ** 2)
    # A run that stopped early (length limit: the reel ran out or the length fell below min_length) is the worst.
    ok = jnp.all(jnp.isfinite(theta)) & jnp.all(jnp.isfinite(length))
    cost = jnp.where(ok, cost, 1e3)
    return cost, dict(max_theta_deg=jnp.degrees(jnp.max(jnp.abs(jnp.where(ok, theta, jnp.nan)))),
                      final_length=length[-1], min_tension=jnp.min(traj.tension_platform), ok=ok)


def objective(gains, batch):
    costs, _ = jax.vmap(run_costs, in_axes=(None, 0))(gains, batch)
    worst = jnp.sort(costs)[-max(1, costs.shape[0] // 10):]
    return jnp.mean(costs) + jnp.mean(worst), costs


def hurwitz(gains, kappa):
    """The linearised closed loop's quartic (docs/models.md §12.3) and whether all its roots lie left."""
    a, b, c, d = gains
    coefficients = [1.0, kappa * b, kappa * (a - 3) + 3 + 2 * kappa * (d + 2), kappa * (3 * b + 2 * c),
                    3 * kappa * (a - 3)]
    roots = np.roots(coefficients)
    return coefficients, roots, bool(np.max(roots.real) < 0)


def summarise(gains, batch):
    costs, info = eqx.filter_jit(jax.vmap(run_costs, in_axes=(None, 0)))(jnp.asarray(gains), batch)
    costs = np.asarray(costs)
    out = dict(cost_mean=float(costs.mean()), cost_p50=float(np.percentile(costs, 50)),
               cost_p90=float(np.percentile(costs, 90)), failures=int(np.sum(~np.asarray(info["ok"]))))
    for key in ("max_theta_deg", "final_length", "min_tension"):
        values = np.asarray(info[key])[np.asarray(info["ok"])]
        out[key] = {f"p{q}": float(np.percentile(values, q)) for q in (5, 50, 95)} if values.size else None
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    n_train, n_test, iterations = (8, 16, 4) if args.quick else (32, 128, 40)
    key_train, key_test = jax.random.split(jax.random.PRNGKey(2026), 2)
    train, test = sample_batch(key_train, n_train), sample_batch(key_test, n_test)

    optimiser = optax.adam(0.1)
    gains = jnp.asarray(START_GAINS, float)
    state = optimiser.init(gains)
    value_and_grad = eqx.filter_jit(jax.value_and_grad(lambda g: objective(g, train)[0]))
    history = []
    start = time.perf_counter()
    for i in range(iterations):
        value, grad = value_and_grad(gains)
        if not np.all(np.isfinite(np.asarray(grad))):
            raise RuntimeError(f"non-finite gradient at iteration {i}: {np.asarray(grad)}")
        updates, state = optimiser.update(grad, state)
        gains = optax.apply_updates(gains, updates)
        history.append(dict(iteration=i, objective=float(value), gains=np.asarray(gains).tolist(),
                            seconds=time.perf_counter() - start))
        print(f"iter {i:3d}  objective {float(value):10.4f}  gains {np.round(np.asarray(gains), 3)}  "
              f"{time.perf_counter() - start:6.1f} s", flush=True)
    tuning_seconds = time.perf_counter() - start
    tuned = np.asarray(gains)

    kappa = MASS / (MASS + INERTIA / RADIUS**2 + 5e-4 * STORED)  # at the start; the rim mass grows as tether winds
    rows = {}
    for name, g in (("classical", CLASSICAL_GAINS), ("start", START_GAINS), ("tuned", tuned)):
        coefficients, roots, stable = hurwitz(g, kappa)
        rows[name] = dict(gains=np.asarray(g).tolist(), linear_roots_over_omega=[[r.real, r.imag] for r in roots],
                          linearly_stable=stable, test=summarise(g, test))
        print(f"{name:8s} gains {np.round(g, 3)}  linearly stable {stable}  test batch ({n_test}): "
              f"{json.dumps(rows[name]['test'])}")

    # The tuned law on the nominal scene with the bead model (tether mass, elasticity, slack), against the dumbbell.
    nominal = scene_of(jnp.asarray(tuned), NOMINAL)
    bead = jt.simulate(nominal, "bead:10", t1=RUN["t1"], solver="kvaerno5", rtol=1e-7, atol=1e-7, n_saves=81)
    rigid = jt.simulate(nominal, "dumbbell", **RUN)
    check = dict(bead_final_length=float(bead.length[-1]), dumbbell_final_length=float(rigid.length[-1]),
                 bead_max_theta_deg=float(np.degrees(np.max(np.abs(bead.theta)))),
                 dumbbell_max_theta_deg=float(np.degrees(np.max(np.abs(rigid.theta)))),
                 bead_min_tension=float(bead.tension_platform.min()), bead_stats=bead.stats)
    print("nominal, tuned, bead:10 vs dumbbell:", json.dumps({k: v for k, v in check.items() if k != "bead_stats"}))

    figure(tuned, test[: min(32, n_test)], rigid, bead, kappa, args.quick)
    result = dict(
        description=__doc__.split("\n\n")[0], settings=dict(run=RUN, n_train=n_train, n_test=n_test,
                                                           iterations=iterations, optimiser="adam(0.1)",
                                                           key=2026, target=TARGET, controller_mass=MASS),
        tuning_seconds=tuning_seconds, history=history, rows=rows, nominal_check=check, kappa=kappa,
    )
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / ("robust_retrieval_quick.json" if args.quick else "robust_retrieval.json")
    with tempfile.NamedTemporaryFile("w", dir=RESULTS, delete=False, suffix=".tmp") as f:
        json.dump(result, f, indent=1, default=float)
    os.replace(f.name, path)
    print(f"wrote {path}")


def figure(tuned, batch, rigid, bead, kappa, quick):
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for name, g, colour in (("classical (4, 2, 0, 0)", CLASSICAL_GAINS, "tab:red"),
                            ("start (4, 4, 0, 3)", START_GAINS, "tab:orange"), ("tuned", tuned, "tab:blue")):
        runs = eqx.filter_jit(jax.vmap(lambda s, g=g: jt.simulate(scene_of(jnp.asarray(g), s), MODEL, throw=False,
                                                                   **RUN).theta))(batch)
        t = np.linspace(0, RUN["t1"], RUN["n_saves"]) / ORBIT
        for k, theta in enumerate(np.asarray(runs)):
            axes[0].plot(t, np.degrees(theta), color=colour, lw=0.6, alpha=0.5, label=name if k == 0 else None)
    axes[0].set(xlabel="orbits", ylabel="θ [deg]", title="libration over the test batch", ylim=(-180, 180))
    axes[0].legend(loc="lower left", fontsize=8)
    t = np.asarray(rigid.t) / ORBIT
    axes[1].semilogy(t, np.asarray(rigid.length), label="dumbbell")
    axes[1].semilogy(np.asarray(bead.t) / ORBIT, np.asarray(bead.length), "--", label="bead:10")
    axes[1].set(xlabel="orbits", ylabel="L [m]", title="tuned law, nominal scene")
    axes[1].legend()
    a_grid, b_grid = np.linspace(0, 10, 201), np.linspace(-2, 8, 201)
    stable = np.array([[hurwitz((a, b, tuned[2], tuned[3]), kappa)[2] for a in a_grid] for b in b_grid])
    axes[2].contourf(a_grid, b_grid, stable, levels=[-0.5, 0.5, 1.5], colors=["#f4cccc", "#d9ead3"])
    axes[2].plot(*tuned[:2], "b*", ms=12, label=f"tuned (c, d) = ({tuned[2]:.2f}, {tuned[3]:.2f})")
    axes[2].plot(*START_GAINS[:2], "*", color="tab:orange", ms=12, label="start")
    axes[2].set(xlabel="a", ylabel="b", title="linearised stability (green) at the tuned c, d")
    axes[2].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(RESULTS / ("robust_retrieval_quick.png" if quick else "robust_retrieval.png"), dpi=110)


if __name__ == "__main__":
    main()
