"""The `jtether` command line."""

import argparse
import sys
from importlib.resources import files

import numpy as np

from ._scene_file import SceneFile, load_scene, parse_scene
from ._simulate import SimulationError, simulate


def _scene(path) -> SceneFile:
    if path is None:
        return parse_scene(files("jtether").joinpath("default_scene.toml").read_text())
    return load_scene(path)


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
        f"model     {s['model']}, solver {s['solver']}, rtol {s['rtol']:g}, atol {s['atol']:g}",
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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="jtether", description="Simulate tethered space systems.")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="simulate a scene file (default: the embedded station-keeping scene)")
    run.add_argument("scene", nargs="?", help="TOML scene file (see docs/scenes.md)")
    run.add_argument("-o", "--output", default="run.npz", help="result file (.npz), default run.npz")
    run.add_argument("--plot", default="run.png", help="figure (.png), default run.png; '' for none")
    run.add_argument("--model", help="'bead:N', 'ritz:m', 'dumbbell' or 'dumbbell:elastic' (overrides run.model)")
    run.add_argument("--solver", help="'auto', 'tsit5', 'dopri5', 'dopri8', 'kvaerno3', 'kvaerno5'")
    run.add_argument("--rtol", type=float)
    run.add_argument("--atol", type=float)
    run.add_argument("--t1", type=float, help="end time [s]")
    run.add_argument("--n-saves", type=int, help="number of saved times")
    run.add_argument("--max-steps", type=int)
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bar (it shows only on a terminal anyway)")
    args = parser.parse_args(argv)
    try:
        return _run(args)
    except (ValueError, SimulationError, OSError) as e:
        print(f"jtether: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
