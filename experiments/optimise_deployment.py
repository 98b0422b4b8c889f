"""Optimise a deployment profile so that a tether ends its deployment hanging still along the local vertical.

A 50 kg end body is deployed from 100 m to 10 km in a fixed time T = 5 h from a fixed platform on a 400 km circular
orbit. The deployed length follows `jt.SmoothProfile` (a Bernstein polynomial with L̇ = 0 at both ends); its
interior coefficients are tuned with optax's Adam, through reverse-mode gradients of `jt.simulate` with the rigid
dumbbell, so that one in-plane libration period after the deployment ends (the coast) the libration angle θ and
its rate θ̇ are below

    θ_tol = 0.5°,    θ̇_tol = θ_tol·√3ω   (the rate of a free in-plane libration of amplitude θ_tol).

The objective is (θ/θ_tol)² + (θ̇/θ̇_tol)² at the end of the coast, plus a penalty that keeps the deployer tension
at least `TENSION_MARGIN` of the static gravity-gradient tension 3ω²L(M + ρL/2). The penalty matters: a
deployment that accelerates faster than gravity gradient can pull (L̈ ≳ 3ω²L at short lengths) needs a pushing
tether, which a real tether cannot do: the massless rigid dumbbell would happily accept it, a bead model goes
slack. For small angles after the deployment, (θ/θ_tol)² + (θ̇/θ̇_tol)² is the squared free-libration amplitude
over θ_tol², so it stays constant during the coast: the coast checks that the stop is clean, not a lucky phase.

The starting guess is `SmoothProfile.linear_like` (close to a uniform rate), and the baseline an exponential
deployment L = L0·e^{κt} with κ = ln(L1/L0)/T, which stops abruptly at T. The dumbbell's optimum is then refined by
a few Adam steps on the elastic continuum (`--refine-model`, default hermite:2: Hermite elements on the moving
domain, no remeshing, so the objective stays smooth in the coefficients; Kvaerno5 reverse mode). Every profile is
re-simulated with the rigid dumbbell, a deploying bead model (tether mass, elasticity, slack; kvaerno5) and the
continuum model, to check that the optimum is not an artefact of the massless model.

Run:  python experiments/optimise_deployment.py            (full run, a few minutes on 2 CPU cores)
      python experiments/optimise_deployment.py --quick    (smoke test: few iterations, coarse bead model)

Writes results/optimise_deployment.json and results/optimise_deployment.png (with `--quick`: *_quick.*).
"""

import argparse
import hashlib
import os
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib
import numpy as np
import optax

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import jtether as jt  # noqa: E402
from results_io import write_json_atomic  # noqa: E402

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"

# -- the problem ---------------------------------------------------------------------------------------------------
ALTITUDE = 400e3  # m
INITIAL_LENGTH = 100.0  # m
FINAL_LENGTH = 10e3  # m
DURATION = 5 * 3600.0  # s: the fixed deployment time T
DENSITY = 2e-4  # kg/m: 2 kg of tether at 10 km (a thin Dyneema line, YES2-like)
EA = 2e4  # N
ALPHA = 0.1  # s: Kelvin–Voigt damping
END_MASS = 50.0  # kg

THETA_TOL = np.radians(0.5)  # rad
TENSION_MARGIN = 0.3  # keep T_platform ≥ 0.3 × 3ω²L(M + ρL/2)
TENSION_WEIGHT = 10.0  # weight of Σ_saves relu(margin − ratio)²

# -- the optimisation ----------------------------------------------------------------------------------------------
N_COEFFICIENTS = 8
LEARNING_RATE = 0.01
MAX_ITERATIONS = 300
TARGET_OBJECTIVE = 1e-4  # stop once the objective is below this (libration amplitude ≤ 1% of θ_tol)
OPT_TOL = dict(solver="tsit5", rtol=1e-8, atol=1e-8, max_steps=16384)
N_SAVES_DEPLOY, N_SAVES_COAST = 161, 81  # save times inside the objective (the tension penalty reads them)
# The refinement on the elastic continuum (issue 14 item 7): Hermite elements on the moving domain, no remeshing,
# so the objective is smooth in the coefficients; Kvaerno5 (the damped axial modes are stiff). From the dumbbell's
# optimum, a few Adam steps at a smaller rate.
REFINE_MODEL = "hermite:2"
REFINE_ITERATIONS = 20
REFINE_LEARNING_RATE = 0.002
REFINE_TOL = dict(solver="kvaerno5", rtol=1e-7, atol=1e-7, max_steps=16384)
VERIFY_CONTINUUM_TOL = dict(solver="kvaerno5", rtol=1e-9, atol=1e-9, max_steps=65536)


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="smoke test: a few iterations and a coarse bead model")
    p.add_argument("--iterations", type=int, default=None, help=f"most Adam steps (default {MAX_ITERATIONS})")
    p.add_argument("--lr", type=float, default=LEARNING_RATE, help="Adam learning rate")
    p.add_argument("--n-coefficients", type=int, default=N_COEFFICIENTS, help="interior Bernstein coefficients")
    p.add_argument("--bead", type=int, default=None, help="segments of the bead model used to verify (default 10)")
    p.add_argument("--refine-model", default=REFINE_MODEL,
                   help=f"continuum model the dumbbell's optimum is refined on and verified with (default {REFINE_MODEL})")
    p.add_argument("--refine-iterations", type=int, default=None,
                   help=f"Adam steps of the refinement (default {REFINE_ITERATIONS}, with --quick 0: none)")
    return p.parse_args()


# -- helpers -------------------------------------------------------------------------------------------------------


def make_scene(deployer):
    return jt.Scene(
        field=jt.HillFrame.from_altitude(ALTITUDE),
        tether=jt.Tether(INITIAL_LENGTH, DENSITY, EA, jt.KelvinVoigt(ALPHA)),
        end_body=jt.EndBody(END_MASS),
        initial=jt.Equilibrium(0.0, 0.0, 0.0, 0.0),
        deployer=deployer,
    )


OMEGA = float(jt.HillFrame.from_altitude(ALTITUDE).mean_motion)
LIBRATION_FREQUENCY = np.sqrt(3.0) * OMEGA  # small in-plane libration of a taut line
COAST = 2 * np.pi / LIBRATION_FREQUENCY  # one libration period after the deployment ends
T_END = DURATION + COAST
THETA_RATE_TOL = THETA_TOL * LIBRATION_FREQUENCY


def save_times(n_deploy, n_coast):
    """Save times with t = T (end of deployment) and T + coast among them."""
    return np.concatenate([np.linspace(0.0, DURATION, n_deploy), np.linspace(DURATION, T_END, n_coast)[1:]])


def angle_and_rate(traj):
    """In-plane θ [rad] and θ̇ [rad/s] (rotating frame) at every save, from the end body relative to the platform:
    θ = atan2(x, z), θ̇ = (ẋz − xż)/(x² + z²) (the radial velocity L̇ drops out)."""
    d = traj.relative_end
    platform_v = jnp.take_along_axis(traj.velocities, traj.platform_index[:, None, None], axis=1)[:, 0]
    v = traj.end_velocity - platform_v
    x, z, vx, vz = d[:, 0], d[:, 2], v[:, 0], v[:, 2]
    return jnp.arctan2(x, z), (vx * z - x * vz) / (x**2 + z**2)


def static_tension(length):
    """Gravity-gradient tension [N] at the platform of a line of `length` hanging along the vertical."""
    return 3.0 * OMEGA**2 * length * (END_MASS + 0.5 * DENSITY * length)


def profile_rates(deployer, ts):
    return jax.vmap(lambda t: deployer.rates(t, jnp.asarray(INITIAL_LENGTH)))(jnp.asarray(ts))


def metrics(traj, deployer):
    """Final libration and the deployment's constraints, as plain floats."""
    t = np.asarray(traj.t)
    theta, rate = (np.asarray(a) for a in angle_and_rate(traj))
    ratio = np.asarray(traj.tension_platform) / np.asarray(static_tension(traj.length))
    deploying, coasting = t <= DURATION, t >= DURATION
    i_stop = int(np.argmin(np.abs(t - DURATION)))
    dense = np.linspace(0.0, DURATION, 4001)
    _, ldot, lddot = (np.asarray(a) for a in profile_rates(deployer, dense))
    amplitude = np.sqrt(theta**2 + (rate / LIBRATION_FREQUENCY) ** 2)
    return dict(
        theta_final_deg=float(np.degrees(theta[-1])),
        theta_rate_final=float(rate[-1]),
        theta_rate_final_over_tol=float(rate[-1] / THETA_RATE_TOL),
        objective_libration=float((theta[-1] / THETA_TOL) ** 2 + (rate[-1] / THETA_RATE_TOL) ** 2),
        theta_at_stop_deg=float(np.degrees(theta[i_stop])),
        amplitude_final_deg=float(np.degrees(amplitude[-1])),
        max_abs_theta_coast_deg=float(np.degrees(np.abs(theta[coasting]).max())),
        max_abs_theta_deploy_deg=float(np.degrees(np.abs(theta[deploying]).max())),
        min_tension_ratio_deploy=float(ratio[deploying].min()),
        min_tension_platform_N=float(np.asarray(traj.tension_platform).min()),
        max_tension_platform_coast_N=float(np.asarray(traj.tension_platform)[coasting].max()),
        static_tension_final_N=float(static_tension(FINAL_LENGTH)),
        slack_fraction_deploy=float(np.mean(np.asarray(traj.tension_platform)[deploying] <= 0.0)),
        slack_fraction_coast=float(np.mean(np.asarray(traj.tension_platform)[coasting] <= 0.0)),
        final_length_m=float(np.asarray(traj.length)[-1]),
        peak_deploy_rate_m_s=float(ldot.max()),
        min_deploy_rate_m_s=float(ldot.min()),
        rate_jump_at_stop_m_s=float(np.asarray(profile_rates(deployer, [DURATION * (1 - 1e-9)])[1])[0]),
        peak_accel_over_3w2L=float((lddot / (3 * OMEGA**2 * np.asarray(profile_rates(deployer, dense)[0]))).max()),
        thresholds_met=bool(abs(theta[-1]) < THETA_TOL and abs(rate[-1]) < THETA_RATE_TOL),
        within_tol_whole_coast=bool(np.abs(theta[coasting]).max() < THETA_TOL),
    )


def package_fingerprint():
    """sha256 of the jtether sources this ran on (others edit the package concurrently)."""
    h = hashlib.sha256()
    for path in sorted(Path(jt.__file__).parent.rglob("*.py")):
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def save_figure_atomic(fig, path):
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".png")
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=130)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


# -- the experiment ------------------------------------------------------------------------------------------------


def optimise(c0, iterations, lr, model="dumbbell", tolerances=OPT_TOL):
    """Adam on the profile's interior coefficients from `c0`, through reverse-mode gradients of `model` run with
    `tolerances`. Returns the best iterate, its index, the history and the timings."""
    model = jt.model_from_spec(model)
    ts = save_times(N_SAVES_DEPLOY, N_SAVES_COAST)

    def objective(c):
        traj = jt.simulate(make_scene(jt.SmoothProfile(DURATION, FINAL_LENGTH, c)), model, t1=T_END, ts=ts,
                           **tolerances)
        theta, rate = angle_and_rate(traj)
        libration = (theta[-1] / THETA_TOL) ** 2 + (rate[-1] / THETA_RATE_TOL) ** 2
        ratio = traj.tension_platform / static_tension(traj.length)
        penalty = TENSION_WEIGHT * jnp.sum(jax.nn.relu(TENSION_MARGIN - ratio) ** 2)
        return libration + penalty, dict(libration=libration, penalty=penalty, theta=theta[-1], rate=rate[-1],
                                         ratio_min=ratio.min())

    start = time.perf_counter()
    step = jax.jit(jax.value_and_grad(objective, has_aux=True)).lower(c0).compile()
    compile_seconds = time.perf_counter() - start

    optimiser = optax.adam(lr)
    state = optimiser.init(c0)
    c = c0
    history, best = [], (np.inf, c0, -1)
    print(f"optimising {c0.shape[0]} coefficients on {model.spec} with Adam (lr {lr}), at most {iterations} "
          f"iterations (compile {compile_seconds:.1f} s); "
          f"objective = (θ/{np.degrees(THETA_TOL):g}°)² + (θ̇/θ̇_tol)² + tension penalty, at t = T + coast")
    print(f"{'iter':>4}  {'objective':>10}  {'libration':>10}  {'tension':>9}  {'θ_final':>10}  {'θ̇/θ̇_tol':>9}  "
          f"{'min T/T_st':>10}  {'ms':>5}")
    loop_start = time.perf_counter()
    for i in range(iterations):
        t = time.perf_counter()
        (value, aux), grad = step(c)
        value = float(jax.block_until_ready(value))
        dt = time.perf_counter() - t
        row = dict(iteration=i, objective=value, libration=float(aux["libration"]), penalty=float(aux["penalty"]),
                   theta_final_deg=float(np.degrees(aux["theta"])),
                   theta_rate_over_tol=float(aux["rate"] / THETA_RATE_TOL),
                   min_tension_ratio=float(aux["ratio_min"]), seconds=dt)
        history.append(row)
        print(f"{i:4d}  {value:10.4e}  {row['libration']:10.4e}  {row['penalty']:9.2e}  "
              f"{row['theta_final_deg']:+9.4f}°  {row['theta_rate_over_tol']:+9.4f}  {row['min_tension_ratio']:10.3f}  "
              f"{dt * 1e3:5.0f}", flush=True)
        if not np.isfinite(value):
            print("non-finite objective: stopping")
            break
        if value < best[0]:
            best = (value, c, i)
        if value < TARGET_OBJECTIVE:
            print(f"objective below {TARGET_OBJECTIVE:g} after {i} Adam steps: stopping")
            break
        updates, state = optimiser.update(grad, state, c)
        c = optax.apply_updates(c, updates)
    loop_seconds = time.perf_counter() - loop_start
    timings = dict(compile_seconds=compile_seconds, loop_seconds=loop_seconds, total_seconds=compile_seconds
                   + loop_seconds, iterations=len(history),
                   seconds_per_iteration_median=float(np.median([h["seconds"] for h in history])),
                   seconds_per_iteration_mean=float(np.mean([h["seconds"] for h in history])))
    return best[1], best[2], history, timings


def verify(name, deployer, bead, bead_tol, continuum):
    """Re-simulate one profile with the rigid dumbbell, the deploying bead model and the continuum model."""
    scene = make_scene(deployer)
    out = {}
    for label, model, kwargs in [
        ("dumbbell", "dumbbell", dict(solver="tsit5", rtol=1e-9, atol=1e-9)),
        (f"bead:{bead}", f"bead:{bead}", dict(solver="kvaerno5", **bead_tol)),
        (continuum, continuum, VERIFY_CONTINUUM_TOL),
    ]:
        start = time.perf_counter()
        try:
            traj = jt.simulate(scene, model, t1=T_END, ts=save_times(401, 201), **kwargs)
        except jt.SimulationError as err:  # e.g. the Hermite elements on a line that goes slack
            wall = time.perf_counter() - start
            out[label] = (None, dict(failed=str(err), wall_seconds=wall))
            print(f"  {name:<12} {label:<9} failed after {wall:.1f} s: {str(err)[:160]}", flush=True)
            continue
        wall = time.perf_counter() - start
        m = metrics(traj, deployer)
        m.update(wall_seconds=wall, settings=traj.settings, stats=traj.stats)
        out[label] = (traj, m)
        print(f"  {name:<12} {label:<9} θ_final {m['theta_final_deg']:+8.4f}°  θ̇/θ̇_tol {m['theta_rate_final_over_tol']:+8.4f}"
              f"  max|θ| coast {m['max_abs_theta_coast_deg']:7.4f}°  min T/T_st {m['min_tension_ratio_deploy']:+7.3f}"
              f"  {wall:6.1f} s ({traj.stats.get('num_steps')} steps, {traj.stats.get('num_rejected_steps')} rejected)",
              flush=True)
    return out


def make_figure(runs, history, continuum_label, path):
    colours = {"initial": "0.55", "exponential": "tab:red", "optimised": "tab:blue", "refined": "tab:purple"}
    labels = {"initial": "start: SmoothProfile.linear_like", "exponential": "exponential, κ = ln(100)/T",
              "optimised": "optimised SmoothProfile (rigid dumbbell)",
              "refined": f"refined on {continuum_label}"}
    fig, axes = plt.subplots(3, 2, figsize=(12.5, 11.5), constrained_layout=True)
    hours = lambda t: np.asarray(t) / 3600.0  # noqa: E731
    dense = np.linspace(0.0, T_END, 3001)
    for key, (deployer, res) in runs.items():
        col, lab = colours[key], labels[key]
        length, ldot, _ = (np.asarray(a) for a in profile_rates(deployer, dense))
        axes[0, 0].plot(hours(dense), length / 1e3, color=col, lw=2, label=lab)
        axes[0, 1].plot(hours(dense), ldot, color=col, lw=2, label=lab)
        for model, style, lw in [("dumbbell", "-", 2.0), (continuum_label, "--", 1.2)]:
            traj, _ = res[model]
            if traj is None:
                continue
            theta, rate = (np.asarray(a) for a in angle_and_rate(traj))
            amp = np.sqrt(theta**2 + (rate / LIBRATION_FREQUENCY) ** 2)
            tag = f"{key}, {'rigid dumbbell' if model == 'dumbbell' else model}"
            axes[1, 0].plot(hours(traj.t), np.degrees(theta), style, color=col, lw=lw, label=tag)
            axes[1, 1].semilogy(hours(traj.t), np.degrees(amp), style, color=col, lw=lw, label=tag)
            if model == "dumbbell":
                ratio = np.asarray(traj.tension_platform) / np.asarray(static_tension(traj.length))
                axes[2, 0].plot(hours(traj.t), ratio, color=col, lw=2, label=lab)
    for ax in axes.flat[:5]:
        ax.axvline(DURATION / 3600, color="k", lw=0.8, ls=":")
        ax.set_xlabel("time [h]")
        ax.set_xlim(0, T_END / 3600)
        ax.grid(alpha=0.3)
    axes[0, 0].set_yscale("log")
    axes[0, 0].set_ylabel("deployed length L [km]")
    axes[0, 0].set_title("(a) length profile L(t), 100 m → 10 km in T = 5 h (dotted: T)")
    axes[0, 0].legend(fontsize=8, loc="lower right")
    axes[0, 1].set_ylabel("deployment rate L̇ [m/s]")
    axes[0, 1].set_title("(b) deployment rate L̇(t)")
    axes[1, 0].set_ylabel("in-plane libration θ [deg]")
    axes[1, 0].set_title("(c) libration angle θ (solid: rigid dumbbell, dashed: " + continuum_label + ")")
    axes[1, 0].axhspan(-np.degrees(THETA_TOL), np.degrees(THETA_TOL), color="tab:green", alpha=0.15, lw=0)
    axes[1, 0].legend(fontsize=7, ncol=2, loc="upper right")
    axes[1, 1].axhline(np.degrees(THETA_TOL), color="tab:green", lw=1.5, ls="--")
    axes[1, 1].text(0.1, np.degrees(THETA_TOL) * 1.15, "θ_tol = 0.5°", color="tab:green", fontsize=8)
    axes[1, 1].set_ylabel("√(θ² + (θ̇/√3ω)²) [deg]")
    axes[1, 1].set_title("(d) libration amplitude (log): constant in the coast")
    axes[1, 1].set_ylim(1e-3, 100)
    axes[2, 0].axhline(TENSION_MARGIN, color="tab:green", lw=1.5, ls="--")
    axes[2, 0].axhline(0.0, color="k", lw=0.8)
    axes[2, 0].set_ylabel("T_platform / 3ω²L(M + ρL/2)")
    axes[2, 0].set_title(f"(e) deployer tension, rigid dumbbell (dashed: margin {TENSION_MARGIN}; < 0 = slack)")
    axes[2, 0].set_ylim(-1.0, 2.0)
    axes[2, 0].legend(fontsize=8, loc="lower right")
    it = [h["iteration"] for h in history]
    ax = axes[2, 1]
    ax.semilogy(it, [h["objective"] for h in history], color="k", lw=2, label="objective")
    ax.semilogy(it, [h["libration"] for h in history], color="tab:blue", lw=1, label="(θ/θ_tol)² + (θ̇/θ̇_tol)²")
    ax.semilogy(it, [max(h["penalty"], 1e-16) for h in history], color="tab:orange", lw=1, label="tension penalty")
    ax.axhline(1.0, color="tab:green", lw=1.5, ls="--", label="both thresholds met below this")
    ax.set_ylim(max(1e-8, min(h["objective"] for h in history) / 3), None)
    ax.set_xlabel("Adam iteration")
    ax.set_title("(f) objective (rigid dumbbell)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle("Deployment 100 m → 10 km at 400 km altitude in 5 h, end mass 50 kg: optimised vs. starting "
                 "and exponential profiles", fontsize=12)
    save_figure_atomic(fig, path)
    plt.close(fig)


def main():
    args = parse_args()
    iterations = args.iterations if args.iterations is not None else (15 if args.quick else MAX_ITERATIONS)
    bead = args.bead if args.bead is not None else (3 if args.quick else 10)
    bead_tol = dict(rtol=1e-6, atol=1e-6) if args.quick else dict(rtol=1e-7, atol=1e-7)
    suffix = "_quick" if args.quick else ""
    wall_start = time.perf_counter()
    fingerprint_start = package_fingerprint()
    print(f"jtether {jt.__version__} (sources {fingerprint_start}), jax {jax.__version__} on "
          f"{jax.devices()[0].platform}; ω = {OMEGA:.6e} rad/s, libration period {COAST:.0f} s, "
          f"θ_tol = 0.5°, θ̇_tol = {THETA_RATE_TOL:.3e} rad/s")

    initial = jt.SmoothProfile.linear_like(DURATION, FINAL_LENGTH, args.n_coefficients)
    c_opt, best_iteration, history, opt_timings = optimise(jnp.asarray(initial.coefficients), iterations, args.lr)
    optimised = jt.SmoothProfile(DURATION, FINAL_LENGTH, c_opt)
    # --quick stops the dumbbell's Adam early, where the profile may still slacken the line, which the elements
    # cannot run: no refinement there unless asked.
    refine_iterations = (args.refine_iterations if args.refine_iterations is not None
                         else 0 if args.quick else REFINE_ITERATIONS)
    profiles = [("optimised", optimised)]
    refinement = None
    if refine_iterations > 0:
        c_refined, refined_best, refined_history, refined_timings = optimise(
            c_opt, refine_iterations, REFINE_LEARNING_RATE, args.refine_model, REFINE_TOL)
        print(f"refinement on {args.refine_model}: compile {refined_timings['compile_seconds']:.1f} s, "
              f"{refined_timings['iterations']} iterations in {refined_timings['loop_seconds']:.1f} s; objective "
              f"{refined_history[0]['objective']:.3e} -> {refined_history[refined_best]['objective']:.3e} "
              f"(best iterate {refined_best})")
        profiles.append(("refined", jt.SmoothProfile(DURATION, FINAL_LENGTH, c_refined)))
        refinement = dict(model=args.refine_model, tolerances=REFINE_TOL, learning_rate=REFINE_LEARNING_RATE,
                          coefficients=np.asarray(c_refined).tolist(), best_iteration=refined_best,
                          loss_history=refined_history, timings=refined_timings)
    kappa = np.log(FINAL_LENGTH / INITIAL_LENGTH) / DURATION
    exponential = jt.Exponential(kappa, FINAL_LENGTH)
    print(f"optimisation: compile {opt_timings['compile_seconds']:.1f} s, {opt_timings['iterations']} iterations in "
          f"{opt_timings['loop_seconds']:.1f} s ({opt_timings['seconds_per_iteration_median'] * 1e3:.0f} ms median "
          f"each), total {opt_timings['total_seconds']:.1f} s; best iterate {best_iteration}")
    print("coefficients:", np.array2string(np.asarray(c_opt), precision=4))

    print(f"verification (dumbbell: tsit5 rtol 1e-9; bead:{bead}: kvaerno5 rtol {bead_tol['rtol']:g}; "
          f"{args.refine_model}: kvaerno5 rtol {VERIFY_CONTINUUM_TOL['rtol']:g}):")
    verify_start = time.perf_counter()
    runs = {}
    for key, deployer in [*profiles, ("initial", initial), ("exponential", exponential)]:
        runs[key] = (deployer, verify(key, deployer, bead, bead_tol, args.refine_model))
    verify_seconds = time.perf_counter() - verify_start
    bead_label = f"bead:{bead}"

    print("\nsummary: final libration one libration period after the deployment ends "
          f"(t = T + {COAST:.0f} s); thresholds |θ| < 0.5°, |θ̇| < θ̇_tol = {THETA_RATE_TOL:.3e} rad/s")
    header = (f"{'profile':<12} {'model':<9} {'θ_final [°]':>12} {'θ̇/θ̇_tol':>10} {'max|θ| coast':>13} "
              f"{'θ at T [°]':>11} {'min T/T_st':>11} {'peak L̇':>8} {'L̇ at T-':>9} {'max T coast':>12} "
              f"{'slack coast':>12} {'met':>4}")
    print(header)
    print("-" * len(header))
    for key, (_, res) in runs.items():
        for model, (_, m) in res.items():
            if "failed" in m:
                print(f"{key:<12} {model:<9} failed: {m['failed'][:100]}")
                continue
            print(f"{key:<12} {model:<9} {m['theta_final_deg']:+12.4f} {m['theta_rate_final_over_tol']:+10.4f} "
                  f"{m['max_abs_theta_coast_deg']:12.4f}° {m['theta_at_stop_deg']:+11.4f} "
                  f"{m['min_tension_ratio_deploy']:+11.3f} {m['peak_deploy_rate_m_s']:8.3f} "
                  f"{m['rate_jump_at_stop_m_s']:9.3f} {m['max_tension_platform_coast_N']:10.2f} N "
                  f"{100 * m['slack_fraction_coast']:11.1f}% {'yes' if m['thresholds_met'] else 'no':>4}")

    print(f"(peak L̇, L̇ at T−: m/s; min T/T_st: least deployer tension over the static 3ω²L(M + ρL/2) while "
          f"deploying; max T coast: greatest deployer tension after the stop, static {static_tension(FINAL_LENGTH):.2f}"
          " N; slack coast: share of coast saves with a slack tether; met: |θ| and |θ̇| below both thresholds)")

    figure_path = RESULTS / f"optimise_deployment{suffix}.png"
    make_figure(runs, history, args.refine_model, figure_path)
    total_seconds = time.perf_counter() - wall_start

    result = dict(
        description=__doc__.split("\n\n")[0],
        quick=args.quick,
        package=dict(version=jt.__version__, sources_sha256_16=fingerprint_start, jax=jax.__version__,
                     platform=jax.devices()[0].platform),
        scene=dict(altitude_m=ALTITUDE, mean_motion=OMEGA, initial_length_m=INITIAL_LENGTH,
                   final_length_m=FINAL_LENGTH, duration_s=DURATION, coast_s=COAST, density_kg_m=DENSITY, EA_N=EA,
                   kelvin_voigt_alpha_s=ALPHA, end_mass_kg=END_MASS,
                   scene_toml={key: jt.dump_scene(make_scene(dep)) for key, (dep, _) in runs.items()}),
        settings=dict(theta_tol_deg=float(np.degrees(THETA_TOL)), theta_rate_tol=THETA_RATE_TOL,
                      objective="(θ/θ_tol)² + (θ̇/θ̇_tol)² at t = T + coast + "
                                f"{TENSION_WEIGHT:g}·Σ_saves relu({TENSION_MARGIN:g} − T_platform/T_static)²",
                      tension_margin=TENSION_MARGIN, tension_weight=TENSION_WEIGHT,
                      n_coefficients=args.n_coefficients, optimiser="optax.adam", learning_rate=args.lr,
                      max_iterations=iterations, target_objective=TARGET_OBJECTIVE,
                      optimisation_model="dumbbell", optimisation_solver=OPT_TOL,
                      objective_saves=dict(deploy=N_SAVES_DEPLOY, coast=N_SAVES_COAST),
                      verification_models=["dumbbell", bead_label, args.refine_model],
                      verification_tolerances=dict(dumbbell=dict(solver="tsit5", rtol=1e-9, atol=1e-9),
                                                   bead=dict(solver="kvaerno5", **bead_tol),
                                                   continuum=VERIFY_CONTINUUM_TOL),
                      exponential_kappa=kappa),
        coefficients=dict(initial=np.asarray(initial.coefficients).tolist(), final=np.asarray(c_opt).tolist(),
                          best_iteration=best_iteration),
        loss_history=history,
        refinement=refinement,
        metrics={key: {model: m for model, (_, m) in res.items()} for key, (_, res) in runs.items()},
        timings=dict(optimisation=opt_timings, verification_seconds=verify_seconds,
                     verification_runs={f"{key}/{model}": dict(wall_seconds=m["wall_seconds"],
                                                               compile_seconds=m.get("stats", {}).get("compile_seconds"),
                                                               run_seconds=m.get("stats", {}).get("run_seconds"))
                                        for key, (_, res) in runs.items() for model, (_, m) in res.items()},
                     total_seconds=total_seconds),
        figure=figure_path.name,
    )
    fingerprint_end = package_fingerprint()
    if fingerprint_end != result["package"]["sources_sha256_16"]:
        print(f"WARNING: the jtether sources changed during the run ({result['package']['sources_sha256_16']} → "
              f"{fingerprint_end}): re-run")
        result["package"]["sources_changed_during_run"] = fingerprint_end
    json_path = RESULTS / f"optimise_deployment{suffix}.json"
    write_json_atomic(json_path, result, indent=2)
    print(f"\nwrote {json_path.relative_to(HERE.parent)} and {figure_path.relative_to(HERE.parent)}; "
          f"total {total_seconds:.0f} s (optimisation {opt_timings['total_seconds']:.0f} s, verification "
          f"{verify_seconds:.0f} s)")


if __name__ == "__main__":
    main()
