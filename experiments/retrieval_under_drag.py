"""Retrieval 10 km → 100 m under air drag in an eccentric orbit: a tension law alone against a tension law tuned
together with an end-body thrust law (a small MLP, smoothly saturated), robust over a sampled batch (mean +
CVaR₉₀), with the propellant the thrust costs.

Scene (rigid dumbbell, whose massless line carries the tether's drag as an equivalent end load; docs/models.md
§13): perigee 300 km, e = 0.02 (apogee ≈ 575 km), starting at perigee; air of 2e-11 kg/m³ at perigee, scale height
50 km, co-rotating; a 1 mm tether (C_d·d = 2.2e-3 m), a 25 kg end body of C_d·A = 0.55 m²; the reel of
experiments/robust_retrieval.py (J = 0.05 kg m², R = 0.15 m) under the tension law

    T_c/m̂ = ω²[a(L − L_c) + b L̇/ω + 3L_c + L(c θ + d θ̇/ω)],   L_c = 100 m, m̂ = 25 kg,

written as a `FeedbackTensionLaw` around an `eqx.nn.Linear` (the affine law is the tension law exactly). The
thrust: `Saturated(StateFeedback(ThrustNet, ℓ_s = L_c, t_s = 1/ω, F_s = 1 mN), 20 mN)`, ThrustNet an MLP (7 → 3,
16 tanh units) of the scale-free libration state times |ρ|/ℓ_s, its output layer started at zero (no thrust). Propellant: ∫|F| dt / (g₀ I_sp), I_sp = 220 s (hydrazine), by the
trapezoid rule over the saves.

Uncertain (explicit PRNG key): end mass (log-normal, σ = 10 %), initial libration angle (σ = 2°) and rate
(σ = 0.1ω), reel inertia (±20 %), initial reel rate (σ = 0.2 m/s), air density (log-normal, σ = 30 %).

Cost of one run (4 orbits, 161 saves; `--orbits`): J = mean(θ²)/θ_ref² + w_θ·relu(max|θ|/θ_max − 1)²
+ w_L((L(t1) − L_c)/L_c)² + 10·relu(1 − T_min/T_floor)² + w_p·m_prop/(1 g), θ_ref = 5°, θ_max = 5°
(`--peak-limit`, a margin below the 5° target), w_θ = 20, w_L = 1 (`--length-weight`)
(`--peak-weight`), T_floor = 10 % of 3m̂ω²L_c, w_p = 0.1 (`--propellant-weight`; 0 for the law without thrust).
The tension law: the affine one above, or `RateTrackingLaw` (`--law rate`). Objective: mean(J) + CVaR₉₀(J) over the training batch; optax Adam.

Run:  python experiments/retrieval_under_drag.py [--quick]
Writes results/retrieval_under_drag.json (or *_quick.json).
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
import numpy as np
import optax
from jaxtyping import Array, Float

import jtether as jt

PERIGEE, ECCENTRICITY = 300e3, 0.02
FIELD = jt.HillFrame.from_altitude(PERIGEE, eccentricity=ECCENTRICITY)
OMEGA = float(FIELD.mean_motion)
ORBIT = 2 * np.pi / OMEGA
TARGET, MASS, INERTIA, RADIUS, STORED = 100.0, 25.0, 0.05, 0.15, 2000.0
DENSITY, SCALE_HEIGHT, TETHER_CD_D, BODY_CD_A = 2e-11, 5e4, 2.2e-3, 0.55
THETA_REF = np.radians(5.0)
PEAK_LIMIT = THETA_REF  # θ_max of the peak penalty (--peak-limit)
LENGTH_WEIGHT = 1.0  # of the final length's miss (--length-weight)
T_FLOOR = 0.1 * 3 * MASS * OMEGA**2 * TARGET
THRUST_LIMIT, THRUST_SCALE, ISP, G0 = 0.02, 1e-3, 220.0, 9.80665  # N, N per ℓ_s of line, s, m/s²
PROPELLANT_WEIGHT = 0.1  # per gram
PEAK_WEIGHT = 20.0  # of the peak-libration penalty (--peak-weight)
START_GAINS = {"affine": np.array([4.0, 4.0, 0.0, 3.0]), "rate": np.array([5.0, 1.5, 3.0, 5.0])}
LAW = "affine"  # or "rate": RateTrackingLaw (--law)
RUN = dict(t1=4 * ORBIT, solver="tsit5", rtol=1e-7, atol=1e-7, n_saves=161, max_steps=32768)
MODEL = jt.RigidDumbbell()
RESULTS = Path(__file__).parent / "results"


class RateTrackingLaw(eqx.Module):
    """A tension law that tracks a retrieval at a constant L̇/L = −κω until L nears L_c, on FeedbackTensionLaw's
    features (x = L/L_c − 1, v = L̇/(ωL_c), sθ, sθ̇/ω; s = L/L_c):

        T_c/(m̂ω²L_c) = 3s + b[v + κ s tanh(ln s / δ)] + c sθ + d sθ̇/ω,   gains (b, 10κ, c, d), δ = 0.5

    (10κ, so that one Adam step moves every gain alike). The libration a retrieval drives is set by L̇/L (the
    steady angle of sin 2θ = 4κ/3), so a constant L̇/L reaches L_c soonest for a given angle; the affine law
    tracks L̇ = −((a − 3)/b)ω(L − L_c), whose L̇/L is largest at the start, and at the same peak rate takes
    ln((L₀ − L_c)/10 m)/ln(L₀/L_c) ≈ 1.5× longer to come within 10 m of L_c from 10 km."""

    gains: Float[Array, "4"]
    width: float = 0.5

    def __call__(self, features):
        x, v, theta, theta_rate = features
        b, kappa, c, d = self.gains * jnp.array([1.0, 0.1, 1.0, 1.0])
        s = 1.0 + x
        return 3.0 * s + b * (v + kappa * s * jnp.tanh(jnp.log(s) / self.width)) + c * theta + d * theta_rate


def tension_law(gains):
    if LAW == "rate":
        return jt.FeedbackTensionLaw(RateTrackingLaw(gains), TARGET, mass=MASS)
    layer = eqx.nn.Linear(4, "scalar", key=jax.random.key(0))
    layer = eqx.tree_at(lambda m: (m.weight, m.bias), layer, (gains.reshape(1, 4), jnp.full(1, 3.0)))
    return jt.FeedbackTensionLaw(layer, TARGET, mass=MASS)


class ThrustNet(eqx.Module):
    """The thrust law's module, on StateFeedback's scaled chord state (ρ/ℓ_s, ρ̇t_s/ℓ_s): an MLP of the
    scale-free libration state (ρ̂, ρ̇t_s/|ρ|, log(|ρ|/ℓ_s)), its output multiplied by |ρ|/ℓ_s, as the
    gravity-gradient torque a thrust must balance grows with the length (one weight set from 10 km to 100 m)."""

    mlp: eqx.nn.MLP

    def __call__(self, state):
        chord, rate = state[:3], state[3:]
        size = jnp.sqrt(jnp.sum(chord**2))
        features = jnp.concatenate([chord / size, rate / size, jnp.log(size)[None]])
        return self.mlp(features) * size


def initial_thrust(key):
    mlp = eqx.nn.MLP(7, 3, 16, 1, activation=jnp.tanh, key=key)
    last = mlp.layers[-1]
    return ThrustNet(eqx.tree_at(lambda m: (m.layers[-1].weight, m.layers[-1].bias), mlp,
                                 (jnp.zeros_like(last.weight), jnp.zeros_like(last.bias))))


def thrust_of(net):
    return jt.Saturated(jt.StateFeedback(net, TARGET, 1.0 / OMEGA, THRUST_SCALE), THRUST_LIMIT)


def scene_of(params, sample):
    """The retrieval for params (gains, thrust MLP or None) and one sample (mass, θ0, θ̇0, inertia factor, L̇0,
    density factor)."""
    gains, mlp = params
    reel = jt.Reel(INERTIA * sample[3], RADIUS, STORED, tension_law(gains), min_length=1.0, initial_rate=sample[4])
    force = None if mlp is None else thrust_of(mlp)
    return jt.Scene(field=FIELD, tether=jt.Tether(10e3, 5e-4, 2e4, jt.KelvinVoigt(0.1), drag_diameter=TETHER_CD_D),
                    end_body=jt.EndBody(sample[0], force, drag_area=BODY_CD_A),
                    initial=jt.Equilibrium(sample[1], theta_rate=sample[2]), deployer=reel,
                    atmosphere=jt.ExponentialAtmosphere(DENSITY * sample[5], SCALE_HEIGHT))


def sample_batch(key, n):
    k = jax.random.split(key, 6)
    return jnp.stack([
        MASS * jnp.exp(0.1 * jax.random.normal(k[0], (n,))),
        np.radians(2.0) * jax.random.normal(k[1], (n,)),
        0.1 * OMEGA * jax.random.normal(k[2], (n,)),
        jax.random.uniform(k[3], (n,), minval=0.8, maxval=1.2),
        0.2 * jax.random.normal(k[4], (n,)),
        jnp.exp(0.3 * jax.random.normal(k[5], (n,))),
    ], axis=1)


def propellant_grams(params, traj):
    """∫|F| dt / (g₀ I_sp) [g] by the trapezoid rule over the saves (F from the law at the saved states)."""
    _, mlp = params
    if mlp is None:
        return jnp.asarray(0.0)
    law = thrust_of(mlp)
    r, v = traj.positions[:, 0], traj.velocities[:, 0]

    def magnitude(t, r, v):
        sq = jnp.sum(law(jt.BodyReading(t, r, v, r, v)) ** 2)
        return jnp.where(sq > 0, jnp.sqrt(jnp.where(sq > 0, sq, 1.0)), 0.0)  # a finite gradient at F = 0

    force = jax.vmap(magnitude)(traj.t, r, v)
    impulse = jnp.sum(0.5 * (force[1:] + force[:-1]) * jnp.diff(traj.t))
    return 1e3 * impulse / (G0 * ISP)


def run_costs(params, sample):
    traj = jt.simulate(scene_of(params, sample), MODEL, throw=False, **RUN)
    ok = jnp.all(jnp.isfinite(traj.theta)) & jnp.all(jnp.isfinite(traj.length))
    # A failed run's saves are not finite: finite stand-ins before any arithmetic keep the gradient through the
    # 1e3 branch below zero, not NaN.
    theta, length = jnp.where(ok, traj.theta, 0.0), jnp.where(ok, traj.length, TARGET)
    tension = jnp.where(ok, traj.tension_platform, T_FLOOR)
    peak = jnp.max(jnp.abs(theta))
    grams = jnp.where(ok, propellant_grams(params, traj), 0.0)
    cost = (jnp.mean(theta**2) / THETA_REF**2 + PEAK_WEIGHT * jax.nn.relu(peak / PEAK_LIMIT - 1.0) ** 2
            + LENGTH_WEIGHT * (length[-1] / TARGET - 1.0) ** 2 + 10.0 * jax.nn.relu(1.0 - jnp.min(tension) / T_FLOOR) ** 2
            + (0.0 if params[1] is None else PROPELLANT_WEIGHT) * grams)
    # A run that stopped early (length limit, a failed solve) is the worst, and one thrown into a tumble counts
    # no worse: its gradient says nothing about how to come back.
    cost = jnp.where(ok, jnp.minimum(cost, 1e3), 1e3)
    return cost, dict(max_theta_deg=jnp.degrees(jnp.where(ok, peak, jnp.nan)), final_length=length[-1],
                      min_tension=jnp.min(tension), propellant_g=grams, ok=ok,
                      drag_work=traj.force_work[-1])


def objective(params, batch):
    costs, _ = jax.vmap(run_costs, in_axes=(None, 0))(params, batch)
    worst = jnp.sort(costs)[-max(1, costs.shape[0] // 10):]
    return jnp.mean(costs) + jnp.mean(worst)


def tune(params, train, iterations, name, learning_rate=0.05):
    """Adam on the differentiable leaves of params; returns the tuned params and the history."""
    arrays, static = eqx.partition(params, eqx.is_inexact_array)
    optimiser = optax.adam(learning_rate)
    state = optimiser.init(arrays)
    value_and_grad = eqx.filter_jit(jax.value_and_grad(lambda a: objective(eqx.combine(a, static), train)))
    history, start = [], time.perf_counter()
    for i in range(iterations):
        value, grad = value_and_grad(arrays)
        leaves = jax.tree_util.tree_leaves(grad)
        if not all(np.all(np.isfinite(np.asarray(g))) for g in leaves):
            raise RuntimeError(f"{name}: non-finite gradient at iteration {i}")
        updates, state = optimiser.update(grad, state)
        arrays = optax.apply_updates(arrays, updates)
        gains = np.asarray(arrays[0])
        history.append(dict(iteration=i, objective=float(value), gains=gains.tolist(),
                            seconds=time.perf_counter() - start))
        print(f"{name:14s} iter {i:3d}  objective {float(value):9.4f}  gains {np.round(gains, 3)}  "
              f"{time.perf_counter() - start:6.1f} s", flush=True)
    return eqx.combine(arrays, static), history, time.perf_counter() - start


def summarise(params, batch):
    arrays, static = eqx.partition(params, eqx.is_inexact_array)
    run = eqx.filter_jit(lambda a, b: jax.vmap(run_costs, in_axes=(None, 0))(eqx.combine(a, static), b))
    costs, info = run(arrays, batch)
    costs, ok = np.asarray(costs), np.asarray(info["ok"])
    worst = np.sort(costs)[-max(1, costs.size // 10):]
    out = dict(cost_mean=float(costs.mean()), cost_cvar90=float(worst.mean()), failures=int(np.sum(~ok)))
    peaks = np.asarray(info["max_theta_deg"])[ok]
    out["share_under_5_deg"] = float(np.mean(peaks < 5.0)) if peaks.size else 0.0
    out["peaks_from_5_deg"] = sorted(float(p) for p in peaks if p >= 5.0)
    for key in ("max_theta_deg", "final_length", "min_tension", "propellant_g", "drag_work"):
        values = np.asarray(info[key])[ok]
        out[key] = {f"p{q}": float(np.percentile(values, q)) for q in (5, 50, 95)} if values.size else None
    return out


def main():
    global THRUST_LIMIT, PROPELLANT_WEIGHT, RUN, LAW, PEAK_WEIGHT, PEAK_LIMIT, LENGTH_WEIGHT  # read by the runs
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--iterations", type=int, default=300, help="Adam steps of each tuning (default 300)")
    parser.add_argument("--thrust-limit", type=float, default=THRUST_LIMIT, help="N (default 0.02)")
    parser.add_argument("--propellant-weight", type=float, default=PROPELLANT_WEIGHT,
                        help="cost per gram of propellant (default 0.1)")
    parser.add_argument("--orbits", type=int, default=4,
                        help="the retrieval's duration t1 in orbits, saved 40 times an orbit (default 4)")
    parser.add_argument("--law", choices=("affine", "rate"), default="affine",
                        help="the tension law: the affine TensionLaw, or RateTrackingLaw (default affine)")
    parser.add_argument("--thrust-learning-rate", type=float, default=0.05,
                        help="Adam's step for the tuning with thrust (default 0.05)")
    parser.add_argument("--peak-weight", type=float, default=PEAK_WEIGHT,
                        help="weight of the penalty on a peak libration above 5° (default 20)")
    parser.add_argument("--peak-limit", type=float, default=5.0,
                        help="θ_max [deg] of the peak penalty, a margin below the 5° target (default 5)")
    parser.add_argument("--length-weight", type=float, default=LENGTH_WEIGHT,
                        help="weight of the final length's squared relative miss (default 1)")
    parser.add_argument("--n-train", type=int, default=16,
                        help="samples of the training batch (default 16; its CVaR₉₀ averages the worst tenth)")
    args = parser.parse_args()
    if not 0.0 < args.peak_limit <= 5.0:
        parser.error(f"--peak-limit must be in (0, 5] degrees; got {args.peak_limit}")
    if not args.length_weight >= 0.0:
        parser.error(f"--length-weight must be >= 0; got {args.length_weight}")
    if args.n_train < 1:
        parser.error(f"--n-train must be >= 1; got {args.n_train}")
    THRUST_LIMIT, PROPELLANT_WEIGHT, LAW = args.thrust_limit, args.propellant_weight, args.law
    PEAK_WEIGHT, PEAK_LIMIT, LENGTH_WEIGHT = args.peak_weight, np.radians(args.peak_limit), args.length_weight
    RUN = {**RUN, "t1": args.orbits * ORBIT, "n_saves": 40 * args.orbits + 1, "max_steps": 8192 * args.orbits}
    n_train, n_test, iterations = (4, 8, 2) if args.quick else (args.n_train, 64, args.iterations)
    key_train, key_test, key_mlp = jax.random.split(jax.random.PRNGKey(2026), 3)
    train, test = sample_batch(key_train, n_train), sample_batch(key_test, n_test)

    start_law = (jnp.asarray(START_GAINS[LAW], float), None)
    law_only, law_history, law_seconds = tune(start_law, train, iterations, "tension law")
    with_thrust, thrust_history, thrust_seconds = tune((law_only[0], initial_thrust(key_mlp)), train, iterations,
                                                       "law + thrust", args.thrust_learning_rate)
    rows = {}
    for name, params in (("start", start_law), ("tension law, tuned", law_only),
                         ("tension law + thrust, tuned", with_thrust)):
        rows[name] = dict(gains=np.asarray(params[0]).tolist(), thrust=params[1] is not None,
                          test=summarise(params, test))
        print(f"{name:28s} test batch ({n_test}): {json.dumps(rows[name]['test'])}", flush=True)
    result = dict(
        description=__doc__.split("\n\n")[0],
        settings=dict(run=RUN, n_train=n_train, n_test=n_test, iterations=iterations, optimiser="adam(0.05)",
                      thrust_optimiser=f"adam({args.thrust_learning_rate:g})", law=LAW, orbits=args.orbits,
                      key=2026, target=TARGET, controller_mass=MASS, perigee=PERIGEE, eccentricity=ECCENTRICITY,
                      density=DENSITY, scale_height=SCALE_HEIGHT, tether_cd_d=TETHER_CD_D, body_cd_a=BODY_CD_A,
                      thrust_limit=THRUST_LIMIT, isp=ISP, propellant_weight_per_g=PROPELLANT_WEIGHT, peak_weight=PEAK_WEIGHT,
                      peak_limit_deg=float(np.degrees(PEAK_LIMIT)), length_weight=LENGTH_WEIGHT,
                      model="dumbbell"),
        tuning_seconds=dict(tension_law=law_seconds, law_and_thrust=thrust_seconds),
        history=dict(tension_law=law_history, law_and_thrust=thrust_history), rows=rows,
    )
    RESULTS.mkdir(exist_ok=True)
    suffix = ("" if THRUST_LIMIT == 0.02 else f"_{THRUST_LIMIT * 1e3:g}mN") + (
        "" if PROPELLANT_WEIGHT == 0.1 else f"_wp{PROPELLANT_WEIGHT:g}") + (
        "" if args.orbits == 4 else f"_{args.orbits}orbits") + ("" if LAW == "affine" else f"_{LAW}") + (
        "" if PEAK_WEIGHT == 20.0 else f"_peak{PEAK_WEIGHT:g}") + (
        "" if args.peak_limit == 5.0 else f"_limit{args.peak_limit:g}") + (
        "" if LENGTH_WEIGHT == 1.0 else f"_length{LENGTH_WEIGHT:g}") + (
        "" if args.n_train == 16 else f"_train{args.n_train}")
    path = RESULTS / (f"retrieval_under_drag{suffix}_quick.json" if args.quick else f"retrieval_under_drag{suffix}.json")
    with tempfile.NamedTemporaryFile("w", dir=RESULTS, delete=False, suffix=".tmp") as f:
        json.dump(result, f, indent=1, default=float)
    os.replace(f.name, path)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
