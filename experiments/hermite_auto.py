"""The Hermite elements' discretisation error under a changing length: the data behind hermite:n's place in
`model="auto"` (jtether/_default_model.py).

On taut deployments and retrievals in a 400 km orbit (exponential and smooth profiles; line-to-end-mass ratios
μ = ρL_max/M from 0.05 to 1; seven calibration scenes and three held out, below), hermite:n (n = 1, 2, 3, 4, 6)
and the reference hermite:8 run to t1 under Kvaerno5 at rtol = atol = `--rtol` (default 1e-9: on S2-taut the
element runs at 1e-9 and 1e-10 end 2–3e-13 of L_max apart, docs/benchmark.md "The taut deployment"). Each model's error is its end-body distance from
hermite:8's at t1 and its largest over the saves, over the longest deployed length; hermite:6's distance from
hermite:8 bounds the reference's own error (at the observed order it is ≤ 1/4 of it). Beside them: what the
rigid dumbbell does under the profile (jtether/_tautness.py: least tension over the static one, largest angle),
the continuum's least platform tension over the saves, the rule's estimate and choice (`model="auto"` at 1e-4 …
1e-8), and, for the cost of the choice, the run time of auto's hermite:n at 1e-4 and 1e-6 at the rtol the rule
gives them (`jt.default_rtol`) and of bead:16 (the bead rule's cap) at the default rtol, under the automatic
solver.

The solver's share (`--solver-error`): auto's picks at 1e-4 and 1e-6 under the automatic solver at rtol = atol =
1e-5 … 1e-7, each against the same model at 1e-9 under Kvaerno5 (whose own error, ~0.1 of its rtol, is 1 % of
the 1e-7 runs'): the largest end-body distance over the saves, over L_max, per unit rtol. Its largest value over
the calibration scenes is `HERMITE_SOLVER_ERROR`, from which `model="auto"` sets the rtol of a hermite:n pick
(jtether/_default_model.py, `default_rtol`).

Run:  python experiments/hermite_auto.py [--scenes i,j,...] [--rtol 1e-9] [--no-cost]
      python experiments/hermite_auto.py --estimates            (the current rule's estimates and choices only)
      python experiments/hermite_auto.py --cost-only [--scenes]  (the cost runs only)
      python experiments/hermite_auto.py --solver-error [--scenes]  (the solver's error per unit rtol only)
Writes results/hermite_auto.json (each scene's entry replaced, the others kept).
"""

import argparse
import json
import math
import time
import warnings
from pathlib import Path

import numpy as np

import jtether as jt
from jtether._defaults import RTOL
from jtether._tautness import rigid_deployment
from results_io import write_json_atomic
from work_precision import machine_info

RESULTS = Path(__file__).parent / "results"
OMEGA = float(jt.HillFrame.from_altitude(400e3).mean_motion)
HERMITE_N = (1, 2, 3, 4, 6)
REFERENCE = "hermite:8"

TEMPLATE = """name = "{name}"
[field]
kind = "hill"
altitude = 400e3
[tether]
length = {length}
density = {density}
EA = {EA}
law = "kelvin_voigt"
alpha = 0.1
[platform]
kind = "fixed"
[end_body]
mass = {mass}
[initial]
kind = "equilibrium"
theta_deg = {theta_deg}
[deployment]
{deployment}
[run]
t1 = {t1}
n_saves = 61
"""


def exponential(name, length, final, ratio, density, mass, EA=2e4, held_out=False):
    """L̇/L = ratio·ω from `length` to `final`, from the massless dumbbell's steady angle, to 20 s before the
    profile stops (the stop is a kink)."""
    kappa = ratio * OMEGA
    theta = 0.5 * math.degrees(math.asin(4.0 * kappa / (3.0 * OMEGA)))
    t1 = math.log(final / length) / kappa - 20.0
    deployment = f'kind = "exponential"\nkappa = {kappa!r}\nfinal_length = {final}'
    return name, dict(toml=TEMPLATE.format(name=name, length=length, density=density, EA=EA, mass=mass,
                                           theta_deg=theta, deployment=deployment, t1=round(t1, 1)),
                      held_out=held_out)


def smooth(name, length, final, duration, density, mass, EA=2e4, held_out=False):
    """A Bézier profile from rest to rest (`kind = "profile"`), from the vertical."""
    deployment = f'kind = "profile"\nduration = {duration}\nfinal_length = {final}'
    return name, dict(toml=TEMPLATE.format(name=name, length=length, density=density, EA=EA, mass=mass,
                                           theta_deg=0.0, deployment=deployment, t1=duration),
                      held_out=held_out)


SCENES = dict([
    exponential("S2-taut: 100 m -> 20 km at 0.3 omega, mu 0.26", 100.0, 20000.0, 0.3, 3.3e-4, 25.0),
    exponential("500 m -> 2 km at 0.3 omega, mu 0.2 (tests/test_ritz.py)", 500.0, 2000.0, 0.3, 0.01, 100.0,
                EA=1e5),
    exponential("1 km -> 10 km at 0.5 omega, mu 0.5", 1000.0, 10000.0, 0.5, 1e-3, 20.0, EA=5e4),
    exponential("200 m -> 5 km at 0.15 omega, mu 0.05", 200.0, 5000.0, 0.15, 5e-4, 50.0),
    exponential("10 km -> 2 km at -0.3 omega, mu 0.13", 10000.0, 2000.0, -0.3, 3.3e-4, 25.0),
    exponential("5 km -> 1 km at -0.2 omega, mu 0.05", 5000.0, 1000.0, -0.2, 1e-3, 100.0),
    smooth("smooth 1 km -> 6 km in 12000 s, mu 1", 1000.0, 6000.0, 12000.0, 2e-3, 12.0, EA=4e4),
    exponential("held out: 300 m -> 8 km at 0.4 omega, mu 0.4", 300.0, 8000.0, 0.4, 2e-3, 40.0, EA=3e4,
                held_out=True),
    exponential("held out: 8 km -> 1.5 km at -0.25 omega, mu 0.07", 8000.0, 1500.0, -0.25, 5e-4, 60.0,
                held_out=True),
    smooth("held out: smooth 500 m -> 3 km in 8000 s, mu 0.2", 500.0, 3000.0, 8000.0, 1e-3, 15.0,
           held_out=True),
    ("held out: examples/scenes/s2_free.toml (S2-taut from a free 1000 kg platform)",
     dict(toml=(Path(__file__).parent.parent / "examples" / "scenes" / "s2_free.toml").read_text(), held_out=True)),
])


def run(scene, spec, t1, rtol, solver, max_steps=4_000_000):
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        traj = jt.simulate(scene, spec, solver=solver, t1=t1, n_saves=61, rtol=rtol, atol=rtol,
                           max_steps=max_steps)
    return traj, dict(model=spec, solver=traj.settings["solver"], rtol=rtol, wall_seconds=time.perf_counter() - start,
                      run_seconds=traj.stats["run_seconds"], compile_seconds=traj.stats.get("compile_seconds"),
                      steps=int(traj.stats["num_steps"]), rejected=int(traj.stats.get("num_rejected_steps", 0)),
                      least_platform_tension=float(np.min(np.asarray(traj.tension_platform))),
                      least_tension=float(np.min(np.asarray(traj.tensions))),
                      warnings=[str(w.message)[:200] for w in caught])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", default=None, help="comma-separated indices into SCENES (default all)")
    parser.add_argument("--rtol", type=float, default=1e-9)
    parser.add_argument("--no-cost", action="store_true", help="skip the cost runs at the default rtol")
    parser.add_argument("--cost-only", action="store_true", help="only the cost runs, for the stored scenes")
    parser.add_argument("--solver-error", action="store_true",
                        help="only the solver's error per unit rtol of auto's picks, for the stored scenes")
    parser.add_argument("--estimates", action="store_true",
                        help="only re-evaluate the stored rows' estimates and auto's choice with the current rule")
    args = parser.parse_args()
    path = RESULTS / "hermite_auto.json"
    out = json.loads(path.read_text()) if path.exists() else dict(scenes={})
    if args.estimates or args.cost_only or args.solver_error:
        for name, result in out["scenes"].items():
            _estimates(result)
            if args.scenes is None or name in [list(SCENES)[int(i)] for i in args.scenes.split(",")]:
                loaded = jt.parse_scene(result["toml"])
                if args.cost_only:
                    print(name, flush=True)
                    _cost(result, loaded.scene, float(loaded.run.t1))
                if args.solver_error:
                    print(name, flush=True)
                    _solver_error(result, loaded.scene, float(loaded.run.t1))
                write_json_atomic(path, out)
        out["estimates_evaluated"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
        write_json_atomic(path, out)
        return
    out.update(description=__doc__.split("\n\n")[0], started=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
               machine=machine_info(), rtol=args.rtol, reference=REFERENCE)
    names = list(SCENES)
    chosen = names if args.scenes is None else [names[int(i)] for i in args.scenes.split(",")]
    for name in chosen:
        toml = SCENES[name]["toml"]
        loaded = jt.parse_scene(toml)
        scene, t1 = loaded.scene, float(loaded.run.t1)
        low, high = scene.deployer.length_range(float(scene.tether.length))
        rigid = rigid_deployment(scene, 0.0, t1)
        result = dict(toml=toml, held_out=SCENES[name]["held_out"], t1=t1, error_scale=high,
                      mu=float(scene.tether.density) * high / float(scene.end_body.mass),
                      rigid=dict(least_tension_ratio=rigid.least_tension_ratio, least_at=rigid.least_at,
                                 largest_angle_deg=math.degrees(rigid.largest_angle)))
        print(f"{name}: mu {result['mu']:.3g}, rigid least tension {rigid.least_tension_ratio:.3f} of static, "
              f"largest angle {math.degrees(rigid.largest_angle):.1f} deg", flush=True)
        reference, row = run(scene, REFERENCE, t1, args.rtol, "kvaerno5")
        ref_end = np.asarray(reference.end_position)
        result["reference"] = row
        rows = []
        for n in HERMITE_N:
            traj, row = run(scene, f"hermite:{n}", t1, args.rtol, "kvaerno5")
            distance = np.linalg.norm(np.asarray(traj.end_position) - ref_end, axis=-1) / high
            row.update(error=float(distance[-1]), error_over_saves=float(np.max(distance)),
                       estimate=_estimate(scene, f"hermite:{n}", t1))
            rows.append(row)
            print(f"  hermite:{n}: error {row['error']:.2e} (over saves {row['error_over_saves']:.2e}), "
                  f"{row['steps']} steps, least platform tension {row['least_platform_tension']:.3g} N", flush=True)
        result["rows"] = rows
        _estimates(result)
        if not args.no_cost:
            _cost(result, scene, t1)
        out["scenes"][name] = result
        write_json_atomic(path, out)


def _cost(result, scene, t1):
    """Run time under the automatic solver of auto's choices at 1e-4 and 1e-6, each at the rtol = atol the rule
    gives it there (`jt.default_rtol`), and of bead:16 (the bead rule's cap under a changing length) at the
    default rtol."""
    picks = {"1e-06": result["auto"]["1e-06"]["model"], "0.0001": result["auto"]["0.0001"]["model"]}
    specs = [(picks["1e-06"], 1e-6)] + ([(picks["0.0001"], 1e-4)] if picks["0.0001"] != picks["1e-06"] else [])
    cost, ends = [], None
    for spec, accuracy in specs + ([("bead:16", None)] if scene.platform.fixed else []):  # chains: from the origin
        rtol = RTOL if accuracy is None else jt.default_rtol(scene, jt.model_from_spec(spec), t1, accuracy)
        try:
            traj, row = run(scene, spec, t1, rtol, "auto")
        except jt.SimulationError as error:
            cost.append(dict(model=spec, failed=str(error)[:300]))
            continue
        end = np.asarray(traj.end_position)
        ends = end if ends is None else ends
        # Against auto's pick at 1e-6 (itself within ~1e-7 of hermite:8 where measured, `rows`).
        row["error_vs_pick"] = float(np.max(np.linalg.norm(end - ends, axis=-1))) / result["error_scale"]
        cost.append(row)
        print(f"  cost {spec} at rtol {rtol:.3g}: {row['run_seconds']:.3g} s run ({row['solver']}, {row['steps']} "
              f"steps), {row['error_vs_pick']:.2g} from {picks['1e-06']}", flush=True)
    result["cost"] = cost


# (At 1e-4 the S2-taut calibration scene's hermite:2 went slack at t = 520 s and ground on: 30 000 steps, 57 %
# rejected, in 119 s without reaching t1; at 1e-5 it ran 248 steps, taut throughout.)
SOLVER_RTOLS = (1e-5, 1e-6, 1e-7)
SOLVER_MAX_STEPS = 100_000
SOLVER_REFERENCE_RTOL = 1e-9


def _solver_error(result, scene, t1):
    """The automatic solver's error per unit rtol on auto's picks at 1e-4 and 1e-6, against the same model at
    `SOLVER_REFERENCE_RTOL` (each model's own converged motion: this is the solver's share alone)."""
    rows = []
    for spec in sorted({result["auto"]["0.0001"]["model"], result["auto"]["1e-06"]["model"]}):
        reference, _ = run(scene, spec, t1, SOLVER_REFERENCE_RTOL, "kvaerno5")
        ref_end = np.asarray(reference.end_position)
        for rtol in SOLVER_RTOLS:
            try:
                traj, row = run(scene, spec, t1, rtol, "auto", SOLVER_MAX_STEPS)
            except jt.SimulationError as error:
                rows.append(dict(model=spec, rtol=rtol, failed=str(error)[:300]))
                print(f"  {spec} rtol {rtol:g}: failed ({str(error)[:120]})", flush=True)
                continue
            distance = np.linalg.norm(np.asarray(traj.end_position) - ref_end, axis=-1) / result["error_scale"]
            row.update(error=float(distance[-1]), error_over_saves=float(np.max(distance)),
                       ratio=float(np.max(distance)) / rtol)
            rows.append(row)
            print(f"  {spec} rtol {rtol:g} ({row['solver']}): {row['error_over_saves']:.2e} over the saves "
                  f"({row['ratio']:.3g} rtol), {row['steps']} steps, {row['run_seconds']:.3g} s", flush=True)
    result["solver_error"] = dict(reference_rtol=SOLVER_REFERENCE_RTOL, measured=time.strftime(
        "%Y-%m-%d %H:%M UTC", time.gmtime()), rows=rows)


def _estimates(result):
    """The rule's estimate beside each row and its choice at accuracies 1e-4 … 1e-8, from the scene's TOML."""
    loaded = jt.parse_scene(result["toml"])
    scene, t1 = loaded.scene, float(loaded.run.t1)
    for row in result["rows"]:
        row["estimate"] = _estimate(scene, row["model"], t1)
    choices = {}
    for accuracy in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            choices[f"{accuracy:g}"] = dict(model=jt.default_model(scene, t1, accuracy).spec,
                                            warnings=[str(w.message)[:200] for w in caught])
    result["auto"] = choices


def _estimate(scene, spec, t1):
    try:
        return jt.model_error_estimate(scene, spec, t1)
    except ValueError:
        return None


if __name__ == "__main__":
    main()
