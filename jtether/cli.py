"""The `jtether` command line."""

import argparse
import sys
from importlib.resources import files

import numpy as np

from ._models import registered_models
from ._montecarlo import BATCH_MODES, DEFAULT_BATCH, DEFAULT_BATCH_SIZE, monte_carlo
from ._results import SimulationError
from ._scene_file import SceneFile, load_scene, parse_scene
from ._simulate import simulate


def _model_help(overrides: str) -> str:
    """--model's help, from the model registry."""
    families = "; ".join(f"{' or '.join(repr(u) for u in entry.usages)}: {entry.summary}"
                         for entry in registered_models())
    return (f"'auto' (the cheapest model whose estimated lumping error meets --accuracy: docs/benchmark.md, 'The "
            f"default model'); {families} (overrides {overrides})")


def _scene(path) -> SceneFile:
    if path is None:
        return parse_scene(files("jtether").joinpath("default_scene.toml").read_text())
    return load_scene(path)


def _solver_note(requested, settings) -> str:
    """' (auto)' when the rule chose the solver, and rk4's substeps a save interval."""
    notes = ["auto"] if requested in (None, "auto") else []
    if "substeps" in settings:
        method = "leapfrog" if "leapfrog" in settings["solver"].lower() else "RK4"
        notes.append(f"{settings['substeps']} {method} substeps a save interval")
    return f" ({'; '.join(notes)})" if notes else ""


def _model_note(settings) -> str:
    if settings.get("model_rule") != "auto":
        return ""
    return (f" (auto: estimated lumping error {settings['model_error_estimate']:.1g} for accuracy "
            f"{settings['accuracy']:g})")


def _run(args) -> int:
    scene_file = _scene(args.scene)
    run = scene_file.run
    t1 = args.t1 if args.t1 is not None else run.t1
    if t1 is None:
        raise ValueError("no end time: give --t1 or set run.t1 / run.orbits in the scene file")
    traj = simulate(
        scene_file,
        args.model or run.model,
        t1=t1,
        accuracy=args.accuracy or run.accuracy,
        n_saves=args.n_saves or run.n_saves,
        solver=args.solver or run.solver,
        rtol=args.rtol or run.rtol,
        atol=args.atol or run.atol,
        max_steps=args.max_steps or run.max_steps,
        progress=not args.quiet and sys.stderr.isatty(),
    )
    traj.save(args.output)
    if args.plot:
        from .plotting import plot_run

        plot_run(traj, args.plot, title=scene_file.name)
    s, st = traj.settings, traj.stats
    energy, budget_series = np.asarray(traj.energy), np.asarray(traj.budget)
    budget = (budget_series[-1] - budget_series[0]) / max(abs(energy[0]), 1e-300)
    lines = [
        f"scene     {scene_file.name or args.scene}",
        f"model     {s['model']}{_model_note(s)}, solver {s['solver']}{_solver_note(args.solver or run.solver, s)}, rtol {s['rtol']:g}, "
        f"atol {s['atol']:g}",
        f"steps     {st['num_steps']} ({st['num_accepted_steps']} accepted, {st['num_rejected_steps']} rejected)",
        f"time      run {st['run_seconds']:.3f} s, compile {st['compile_seconds']:.2f} s, simulated {s['t1']:.6g} s",
        f"libration final θ = {np.degrees(float(traj.theta[-1])):+.4f} deg, φ = {np.degrees(float(traj.phi[-1])):+.4f}"
        f" deg; max |θ| = {np.degrees(np.max(np.abs(np.asarray(traj.theta)))):.4f} deg",
        f"tension   peak at platform {float(np.max(np.asarray(traj.tension_platform))):.6g} N, peak in tether "
        f"{float(np.max(np.asarray(traj.tensions))):.6g} N",
        f"energy    budget closes to {budget:.2e} of |E(0)| (Jacobi change + dissipated − deployer work − remesh)",
        f"wrote     {args.output}" + (f", {args.plot}" if args.plot else ""),
    ]
    print("\n".join(lines))
    return 0


def _mc(args) -> int:
    from pathlib import Path

    scene_file = load_scene(args.scene)
    if scene_file.uncertainty is None:
        raise ValueError(f"{args.scene} has no [uncertainty] section (see docs/montecarlo.md)")
    run = scene_file.run
    t1 = args.t1 if args.t1 is not None else run.t1
    if t1 is None:
        raise ValueError("no end time: give --t1 or set run.t1 / run.orbits in the scene file")
    for name in ("n", "batch_size", "chunk_size"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be ≥ 1; got {getattr(args, name)}")
    out = Path(args.out)
    result = monte_carlo(
        scene_file, args.model or run.model, None, args.n, args.seed, t1=t1, solver=args.solver or run.solver,
        batch=args.batch, batch_size=args.batch_size, chunk_size=args.chunk_size, out_dir=out,
        n_saves=run.n_saves, rtol=run.rtol, atol=run.atol, max_steps=run.max_steps,
        accuracy=args.accuracy if args.accuracy is not None else run.accuracy,
        progress=not args.quiet and sys.stderr.isatty(),
    )
    from .plotting import plot_fan, plot_histograms

    plot_histograms(result, out / "histograms.png", title=scene_file.name)
    plot_fan(result, out / "fan.png", title=scene_file.name)
    s, st = result.settings, result.stats
    lines = [
        f"scene     {scene_file.name or args.scene}",
        f"sweep     {result.n} samples of {', '.join(result.values)} (seed {args.seed})",
        f"model     {s['model']}, solver {s['solver']}, batch {s['batch']}"
        + (f" (batch size {s['batch_size']})" if s["batch"] == "map" else "")
        + f", {st['chunks_resumed']} chunk(s) resumed",
        f"time      run {st['run_seconds']:.2f} s, compile {st['compile_seconds']:.1f} s",
        f"failed    {result.n_failed} of {result.n}",
    ]
    units = dict(theta_final="deg", phi_final="deg", theta_max="deg", tension_max="N", tension_min="N",
                 deployment_time="s", budget_error="of |E(0)|")
    for name, p in result.percentiles().items():
        if all(np.isnan(v) for v in p.values()):
            continue  # e.g. no deployment time for a fixed length
        unit, f = units[name], np.degrees if units[name] == "deg" else (lambda x: x)
        lines.append(f"  {name:16s} 5% {f(p['p5']):+.5g}  50% {f(p['p50']):+.5g}  95% {f(p['p95']):+.5g} {unit}")
    for failure in result.report()["failures"][:10]:
        lines.append(f"  sample {failure['index']}: {failure['status']}: {failure['reason']}")
    lines.append(f"wrote     {out}/ (settings.json, chunk_*.npz, summary.json, histograms.png, fan.png)")
    print("\n".join(lines))
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="jtether", description="Simulate tethered space systems.")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="simulate a scene file (default: the embedded station-keeping scene)")
    run.add_argument("scene", nargs="?", help="TOML scene file (see docs/scenes.md)")
    run.add_argument("-o", "--output", default="run.npz", help="result file (.npz), default run.npz")
    run.add_argument("--plot", default="run.png", help="figure (.png), default run.png; '' for none")
    run.add_argument("--model", help=_model_help("run.model"))
    run.add_argument("--accuracy", type=float, help="relative end-body error that --model auto is chosen for "
                     "(overrides run.accuracy; default 1e-6)")
    run.add_argument("--solver", help="'auto' (rk4, Tsit5 or Kvaerno5 from the scene: docs/benchmark.md, 'The "
                     "automatic choice'), 'rk4' (fixed step at the stability limit), 'leapfrog' (likewise, "
                     "second order, one force evaluation a step), 'tsit5', 'dopri5', 'dopri8', "
                     "'kvaerno3', 'kvaerno5'")
    run.add_argument("--rtol", type=float)
    run.add_argument("--atol", type=float)
    run.add_argument("--t1", type=float, help="end time [s]")
    run.add_argument("--n-saves", type=int, help="number of saved times")
    run.add_argument("--max-steps", type=int)
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bar (it shows only on a terminal anyway)")
    mc = sub.add_parser("mc", help="Monte Carlo sweep of a scene file with an [uncertainty] section")
    mc.add_argument("scene", help="TOML scene file with an [uncertainty] section (see docs/montecarlo.md)")
    mc.add_argument("--n", type=int, default=64, help="number of samples, default 64")
    mc.add_argument("--seed", type=int, default=0, help="PRNG seed, default 0")
    mc.add_argument("--out", default="mc", help="output directory (resumed if it holds the same sweep), default mc")
    mc.add_argument("--batch", choices=BATCH_MODES, default=DEFAULT_BATCH, help=f"default {DEFAULT_BATCH}")
    mc.add_argument("--batch-size", type=int, default=DEFAULT_BATCH_SIZE, help=f"default {DEFAULT_BATCH_SIZE}")
    mc.add_argument("--chunk-size", type=int, default=64, help="samples a chunk file, default 64")
    mc.add_argument("--model", help=_model_help("run.model"))
    mc.add_argument("--accuracy", type=float, help="relative end-body error that --model auto is chosen for on "
                    "the nominal scene (overrides run.accuracy; default 1e-6)")
    mc.add_argument("--solver", help="overrides run.solver")
    mc.add_argument("--t1", type=float, help="end time [s] (overrides run.t1 / run.orbits)")
    mc.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    try:
        return _mc(args) if args.command == "mc" else _run(args)
    except (ValueError, SimulationError, OSError) as e:
        print(f"jtether: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
