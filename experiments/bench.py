"""The benchmark entry point: jtether against its peers, and the floors of issue 5 (experiments/floors.py).

    python -m experiments.bench peers [--quick] [--scenes s4a_swing,s1_stiff] [--repeats 3]
        Work-precision: every scene of examples/scenes, jtether models × solvers × tolerances against scipy
        (numpy peers), a fixed-step RK4 (XLA and numpy) and MoorDyn (S4).  → results/work_precision.json; the
        figures: `python experiments/make_docs.py --figures` → docs/figures/work_precision_<scene>.png.
        --quick → results/work_precision_quick.json and results/work_precision_<scene>_quick.png
    python -m experiments.bench floors [--rounds 3] [--scenes s1_stiff,s4a_swing,s4b_hang]
        The floors re-timed interleaved: every round times jtether and each floor's peer back to back.
        → results/floor_check.json
    python -m experiments.bench deploy-reference
        The numpy deploying-bead peer (scipy DOP853 at 1e-9, 1e-10) against the S2/S3 references of
        work_precision.json.  → results/deploy_reference_check.json
    python -m experiments.bench fixed-step [--repeats 7]
        jtether `solver="rk4"` at several save intervals and `kvaerno5`, against MoorDyn RK4 (S4) and scipy Radau /
        numpy RK4 (S1-stiff), with its own Dopri8 1e-12 references.  → results/fixed_step.json
    python -m experiments.bench tables NAME ...     Only print tables from the JSON (names: make_docs.py --help).

`--out DIR` (before the sub-command) writes the JSON elsewhere (a smoke run: `python -m experiments.bench --out
/tmp/b floors --rounds 1 --scenes s4b_hang`). Each JSON is written atomically (tempfile + os.replace) and holds
the machine, the start time, the scene, the solver settings and the step counts beside the figures. Each
sub-command prints its tables (those of docs/benchmark.md, rendered by experiments/make_docs.py) when done.
"""

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import jtether as jt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
from experiments import make_docs  # noqa: E402
from experiments.floors import FLOORS, JTETHER  # noqa: E402
from experiments.peers.numpy_bead import NumpyBead  # noqa: E402
from experiments.peers.numpy_deploying_bead import NumpyDeployingBead  # noqa: E402
from experiments.work_precision import (  # noqa: E402
    RESULTS,
    SCENES,
    bench_scene,
    configs,
    log,
    machine_info,
    moordyn_largest_stable,
    rel_err,
    run_scipy,
    write_json_atomic,
)


def now():
    return time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())


def print_tables(names, path):
    """Print tables of docs/benchmark.md from the JSON just written (read from `path`'s folder)."""
    make_docs.RESULTS = path.parent
    make_docs.load.cache_clear()
    for name in names:
        try:
            print(f"\n{name}:\n{make_docs.TABLES[name]()}")
        except (KeyError, FileNotFoundError) as e:  # a partial or quick run lacks what a table reads
            print(f"\n{name}: not printed ({type(e).__name__}: {e})")


# ------------------------------------------------------------------------------------------------ peers
def cmd_peers(args):
    cfgs = configs(args.quick)
    names = args.scenes.split(",") if args.scenes else list(cfgs)
    out_path = args.out / f"work_precision{'_quick' if args.quick else ''}.json"
    results = dict(machine=machine_info(), started=now(), mode="quick" if args.quick else "full",
                   repeats=args.repeats, command=" ".join(sys.argv), scenes={})
    if out_path.exists() and args.scenes:  # a partial rerun keeps the other scenes' results
        previous = json.loads(out_path.read_text())
        results["scenes"] = previous.get("scenes", {})
        results["previous_invocations"] = previous.get("previous_invocations", []) + [dict(
            started=previous.get("started"), wall_seconds=previous.get("wall_seconds"),
            mode=previous.get("mode"), machine=previous.get("machine"), scenes=sorted(previous.get("scenes", {})))]
    start = time.time()
    for name in names:
        t = time.time()
        scene_out = bench_scene(name, cfgs[name], args.repeats)
        scene_out["started"] = scene_out.get("started") or now()
        scene_out["invocation"] = results["started"]  # which invocation's machine and command measured it
        scene_out["wall_seconds"] = time.time() - t
        for r in scene_out["runs"]:
            r.pop("nodes", None)
        results["scenes"][name] = scene_out
        results["wall_seconds"] = time.time() - start
        write_json_atomic(out_path, results)
        log(f"{name} done in {scene_out['wall_seconds']:.0f} s -> {out_path}")
    if args.quick:  # the quick file is its own: print its tables and draw its figures beside it
        data = json.loads(out_path.read_text())
        for name in names:
            print(f"\n{name}:\n{make_docs.t_scene(name, data)}\n\n{make_docs.t_scene_models(name, data)}")
            make_docs.plot(data["scenes"][name], args.out / f"work_precision_{name}_quick.png")
    else:
        print_tables(["references"] + [f"scene_{n}" for n in names] + ["ratios", "class_cheapest"], out_path)


# ------------------------------------------------------------------------------------------------ floors
def jtether_rk4(scene, model, t1):
    spec = jt.model_from_spec(model)
    k = max(1, math.ceil(t1 / jt.stable_substep(spec.max_frequency(scene))))
    tr = jt.simulate(scene, model, t1=t1, n_saves=2, solver=jt.SubsteppedRK4(k))
    return np.asarray(tr.end_position[-1]), tr.stats["run_seconds"], dict(substeps=k, h=t1 / k)


def jtether_leapfrog(scene, model, t1):
    spec = jt.model_from_spec(model)
    omega = float(spec.max_frequency(scene))
    h = jt.leapfrog_substep(omega, float(getattr(scene.tether.law, "alpha", 0.0)) * omega)
    k = max(1, math.ceil(t1 / h))
    tr = jt.simulate(scene, model, t1=t1, n_saves=2, solver=jt.SubsteppedLeapfrog(spec.drift, k))
    return np.asarray(tr.end_position[-1]), tr.stats["run_seconds"], dict(substeps=k, h=t1 / k)


def summarise_rounds(rows):
    keys = list(rows[0])
    out = dict(rounds=rows,
               median_seconds={k: statistics.median(r[k]["run_seconds"] for r in rows) for k in keys},
               median_ratio={k: statistics.median(r[k]["ratio_to_jtether"] for r in rows) for k in keys
                             if "ratio_to_jtether" in rows[0][k]})
    if any("ratio_to_jtether_leapfrog" in v for v in rows[0].values()):
        out["median_ratio_to_leapfrog"] = {k: statistics.median(r[k]["ratio_to_jtether_leapfrog"] for r in rows)
                                           for k in keys if "ratio_to_jtether_leapfrog" in rows[0][k]}
    return out


def floor_s1_stiff(wp, rounds):
    """S1-stiff bead:10, one orbit: jtether rk4 and leapfrog against scipy Radau 1e-6 (analytic sparse Jacobian,
    the best scipy method at 1e-6 in work_precision.json) and the numpy RK4 at jtether's substep and at half of
    its own largest bounded step (both ~1e-10 there)."""
    name, model = "s1_stiff", "bead:10"
    sf = jt.load_scene(SCENES / f"{name}.toml")
    scene, t1 = sf.scene, float(sf.run.t1)
    ref = wp["scenes"][name]["references"][model]
    ref_end, L = np.asarray(ref["end"]), ref["length"]
    peer = NumpyBead(scene, 10)
    h_jt = jtether_rk4(scene, model, t1)[2]["h"]  # compiles
    jtether_leapfrog(scene, model, t1)
    h_half = wp["scenes"][name]["rk4"]["h_stable"] / 2
    rows = []
    for i in range(rounds):
        r = {}
        end, sec, info = jtether_rk4(scene, model, t1)
        r[JTETHER] = dict(run_seconds=sec, error=rel_err(end, ref_end, L), **info)
        end, sec, info = jtether_leapfrog(scene, model, t1)
        r["jtether leapfrog"] = dict(run_seconds=sec, error=rel_err(end, ref_end, L), **info)
        radau = run_scipy(scene, 10, "Radau", 1e-6, t1, 1, None)
        r["scipy Radau 1e-6"] = dict(run_seconds=radau["run_seconds"], error=rel_err(radau["end"], ref_end, L),
                                     steps=radau["steps"], nfev=radau["nfev"], nlu=radau["nlu"], tol=1e-6)
        for lab, h in (("numpy RK4 at jtether's substep", h_jt), ("numpy RK4 at h_stable/2", h_half)):
            y, sec, st = peer.rk4(t1, h)
            r[lab] = dict(run_seconds=sec, error=rel_err(peer.split(y)[0][0], ref_end, L), h=st["h"],
                          steps=st["n_steps"])
        for k, v in r.items():
            if k != JTETHER:
                v["ratio_to_jtether"] = v["run_seconds"] / r[JTETHER]["run_seconds"]
            if not k.startswith("jtether"):
                v["ratio_to_jtether_leapfrog"] = v["run_seconds"] / r["jtether leapfrog"]["run_seconds"]
        rows.append(r)
        log(f"S1-stiff round {i}: " + "; ".join(f"{k}: {v['run_seconds']:.3g} s, err {v['error']:.2g}"
                                                for k, v in r.items()))
    return dict(scene=name, model=model, t1=t1, n_saves=2, **summarise_rounds(rows))


def floor_s4(wp, name, rounds):
    """S4a/S4b bead:20, 5 s: jtether rk4 against MoorDyn RK4 at its largest stable dt (work_precision.json's)."""
    from experiments.peers.moordyn_line import MoorDynLine

    model = "bead:20"
    sf = jt.load_scene(SCENES / f"{name}.toml")
    scene, t1 = sf.scene, float(sf.run.t1)
    ref = wp["scenes"][name]["references"][model]
    ref_end, L = np.asarray(ref["end"]), ref["length"]
    dt = wp["scenes"][name]["moordyn_rk4_largest_stable_dt"]
    md = MoorDynLine(scene, 20)
    jtether_rk4(scene, model, t1)
    md.run(t1, dt, "rk4")
    rows = []
    for _ in range(rounds):
        end, sec, info = jtether_rk4(scene, model, t1)
        nodes, msec, _ = md.run(t1, dt, "rk4")
        rows.append({JTETHER: dict(run_seconds=sec, error=rel_err(end, ref_end, L), **info),
                     "MoorDyn rk4 largest stable dt": dict(run_seconds=msec, dt=dt, steps=round(t1 / dt),
                                                           error=rel_err(nodes[0], ref_end, L),
                                                           ratio_to_jtether=msec / sec)})
    out = dict(scene=name, model=model, t1=t1, n_saves=2, **summarise_rounds(rows))
    log(f"{name}: median ratio ×{out['median_ratio']['MoorDyn rk4 largest stable dt']:.3g}")
    return out


def cmd_floors(args):
    wp = json.loads((RESULTS / "work_precision.json").read_text())
    names = args.scenes.split(",")
    out = dict(description="The floors of issue 5 (experiments/floors.py), re-timed interleaved: each round times "
               "jtether and the floor's peers back to back; ratios taken within the round, medians reported. "
               "Errors against the references of results/work_precision.json.",
               definitions=FLOORS, machine=machine_info(), rounds=args.rounds, started=now(),
               command=" ".join(sys.argv), floors={})
    start = time.time()
    path = args.out / "floor_check.json"
    for name in names:
        out["floors"][name] = (floor_s1_stiff(wp, args.rounds) if name == "s1_stiff" else
                               floor_s4(wp, name, max(5, args.rounds)))
        out["wall_seconds"] = time.time() - start
        write_json_atomic(path, out)
    if set(names) >= {"s1_stiff", "s4a_swing", "s4b_hang"}:
        print_tables(["floors", "floor_steps_s1_stiff", "floor_steps_s4"], path)
    else:
        for name in names:
            print(f"\n{name}:\n" + "\n".join(f"  {k}: {v:.3g} s" for k, v in
                                             out["floors"][name]["median_seconds"].items()))
            print("  ratios to jtether rk4: " + ", ".join(f"{k} {v:.3g}×" for k, v in
                                                        out["floors"][name]["median_ratio"].items()))


# ------------------------------------------------------------------------------------------------ deploy-reference
def cmd_deploy_reference(args):
    """The numpy DeployingBead peer with scipy's DOP853 at tight tolerances: a second implementation and method
    family, against the reference and the cross-check work_precision.json uses for bead:4 on S2/S3."""
    wp = json.loads((RESULTS / "work_precision.json").read_text())
    out = dict(description="The numpy DeployingBead peer (experiments/peers/numpy_deploying_bead.py, scipy DOP853) "
               "against the bead:4 reference and cross-check of results/work_precision.json on S2/S3.",
               machine=machine_info(), started=now(), command=" ".join(sys.argv), scenes={})
    for name in ("s2_deploy", "s3_retrieve"):
        sf = jt.load_scene(SCENES / f"{name}.toml")
        scene, t1 = sf.scene, float(sf.run.t1)
        ref = wp["scenes"][name]["references"]["bead:4"]
        primary, check, L = np.asarray(ref["end"]), np.asarray(ref["check_run"]["end"]), ref["length"]
        peer = NumpyDeployingBead(scene, 4)
        rows = []
        for tol in args.tols:
            try:
                y, n, seconds, st = peer.solve_ivp("DOP853", t1, tol, tol, max_seconds=240)
            except TimeoutError as e:
                rows.append(dict(method="DOP853", tol=tol, result=f"timeout: {e}"))
                continue
            end = peer.split(y, n)[0][0]
            rows.append(dict(method="DOP853", tol=tol, run_seconds=seconds, end=end.tolist(), **st,
                             vs_primary=rel_err(end, primary, L), vs_check=rel_err(end, check, L)))
            log(f"{name} DOP853 {tol:g}: {seconds:.3g} s; vs reference {rows[-1]['vs_primary']:.2g}, "
                f"vs cross-check {rows[-1]['vs_check']:.2g}")
        done = [r for r in rows if "end" in r]
        out["scenes"][name] = dict(
            model="bead:4", t1=t1, rows=rows,
            primary=f"jtether {ref['primary']['solver']} {ref['primary']['tol']:g}", check=ref["check"],
            primary_vs_check=ref["error_estimate"],
            peer_self_difference=rel_err(done[0]["end"], np.asarray(done[1]["end"]), L) if len(done) == 2 else None)
    path = args.out / "deploy_reference_check.json"
    write_json_atomic(path, out)
    print_tables(["deploy_reference"], path)


# ------------------------------------------------------------------------------------------------ fixed-step
def cmd_fixed_step(args):
    """jtether `solver="rk4"` (jt.SubsteppedRK4 at 0.9 × the stability limit 2√2/ω_max) at several save intervals,
    against MoorDyn's RK4 (S4a/S4b bead:20, 5 s) and, on S1-stiff (bead:10, one orbit), scipy Radau 1e-6 and a
    numpy RK4 at half jtether's substep, with jtether's Kvaerno5 rtol 1e-7 beside them. References: jtether
    Dopri8 rtol = atol = 1e-12 of the same model."""
    from experiments.peers.moordyn_line import MoorDynLine

    repeats, n = args.repeats, 20
    rows = []

    def end_error(end, reference, length):
        return float(np.linalg.norm(np.asarray(end) - np.asarray(reference)) / length)

    for name in ("s4a_swing", "s4b_hang"):
        scene = jt.load_scene(SCENES / f"{name}.toml").scene
        t1, length = 5.0, float(scene.tether.length)
        reference = jt.simulate(scene, f"bead:{n}", t1=t1, solver="dopri8", rtol=1e-12, atol=1e-12, n_saves=2)
        ref_end = np.asarray(reference.positions[-1, 0])
        for n_saves in (2, 11, 101):
            runs = [jt.simulate(scene, f"bead:{n}", t1=t1, solver="rk4", n_saves=n_saves) for _ in range(repeats + 1)]
            seconds = [r.stats["run_seconds"] for r in runs[1:]]
            substeps = int(np.ceil((t1 / (n_saves - 1)) / jt.stable_substep(jt.Bead(n).max_frequency(scene))))
            rows.append(dict(scene=name, model=f"bead:{n}", t1=t1, n_saves=n_saves, code="jtether",
                             solver=f"rk4 ({n_saves - 1} diffrax steps × {substeps} substeps)",
                             run_seconds=statistics.median(seconds), run_seconds_all=seconds,
                             substep=t1 / (n_saves - 1) / substeps, steps=(n_saves - 1) * substeps,
                             error=end_error(runs[-1].positions[-1, 0], ref_end, length)))
        md = MoorDynLine(scene, n)
        dt_stable = moordyn_largest_stable(scene, n, t1, "rk4")
        for dt in (dt_stable, 5e-3, 2.5e-3):
            results = [md.run(t1, dt, "rk4") for _ in range(repeats + 1)]
            seconds = [r[1] for r in results[1:]]
            rows.append(dict(scene=name, model=f"bead:{n}", t1=t1, code="MoorDyn",
                             solver=f"rk4 dt = {dt:.4g}" + (" (largest stable)" if dt == dt_stable else ""),
                             run_seconds=statistics.median(seconds), run_seconds_all=seconds, substep=dt,
                             steps=round(t1 / dt), error=end_error(results[-1][0][0], ref_end, length)))
    scene = jt.load_scene(SCENES / "s1_stiff.toml").scene
    t1, n, length = 2 * np.pi / float(scene.field.mean_motion), 10, float(scene.tether.length)
    reference = jt.simulate(scene, f"bead:{n}", t1=t1, solver="dopri8", rtol=1e-12, atol=1e-12, n_saves=2,
                            max_steps=10_000_000)
    ref_end = np.asarray(reference.positions[-1, 0])
    for solver, kwargs in (("rk4", dict(n_saves=11)), ("kvaerno5", dict(rtol=1e-7, atol=1e-7, n_saves=2))):
        runs = [jt.simulate(scene, f"bead:{n}", t1=t1, solver=solver, **kwargs) for _ in range(4)]
        seconds = [r.stats["run_seconds"] for r in runs[1:]]
        rows.append(dict(scene="s1_stiff", model=f"bead:{n}", t1=t1, code="jtether",
                         solver=solver + (" rtol 1e-7" if "rtol" in kwargs else " (10 diffrax steps)"),
                         run_seconds=statistics.median(seconds), run_seconds_all=seconds, settings=kwargs,
                         steps=runs[-1].stats.get("num_steps"),
                         substep=jt.stable_substep(jt.Bead(n).max_frequency(scene)) if solver == "rk4" else
                         float("nan"), error=end_error(runs[-1].positions[-1, 0], ref_end, length)))
    radau = run_scipy(scene, n, "Radau", 1e-6, t1, 2, None)
    rows.append(dict(scene="s1_stiff", model=f"bead:{n}", t1=t1, code="scipy",
                     solver="Radau rtol 1e-6 (analytic sparse Jacobian)", run_seconds=radau["run_seconds"],
                     run_seconds_all=radau["run_seconds_all"], substep=float("nan"), steps=radau["steps"],
                     error=end_error(radau["end"], ref_end, length)))
    peer = NumpyBead(scene, n)
    h = jt.stable_substep(jt.Bead(n).max_frequency(scene)) / 2  # RK4 at half its limit reaches ~1e-10 here
    y, seconds, st = peer.rk4(t1, h)
    rows.append(dict(scene="s1_stiff", model=f"bead:{n}", t1=t1, code="numpy", solver="fixed-step RK4",
                     run_seconds=seconds, run_seconds_all=[seconds], substep=h, steps=st["n_steps"],
                     error=end_error(peer.split(y)[0][0], ref_end, length)))
    out = dict(description=cmd_fixed_step.__doc__.split("\n\n")[0], machine=machine_info(), started=now(),
               command=" ".join(sys.argv), note="medians of one run on a shared 2-core machine", rows=rows)
    path = args.out / "fixed_step.json"
    write_json_atomic(path, out)
    print_tables(["fixed_step"], path)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("--out", type=Path, default=RESULTS, help="folder for the JSON (default: %(default)s)")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("peers", help="work-precision against the peers")
    p.add_argument("--quick", action="store_true", help="a small version (two scenes, few settings)")
    p.add_argument("--scenes", default=None, help="comma-separated scene names (default: all of the mode)")
    p.add_argument("--repeats", type=int, default=3)
    p = sub.add_parser("floors", help="the floors, re-timed interleaved")
    p.add_argument("--rounds", type=int, default=3, help="rounds on S1-stiff (S4: at least 5)")
    p.add_argument("--scenes", default="s1_stiff,s4a_swing,s4b_hang")
    p = sub.add_parser("deploy-reference", help="the numpy deploying-bead peer against the S2/S3 references")
    p.add_argument("--tols", type=float, nargs="+", default=[1e-9, 1e-10])
    p = sub.add_parser("fixed-step", help="jtether rk4 at several save intervals against the floors' peers")
    p.add_argument("--repeats", type=int, default=7)
    p = sub.add_parser("tables", help="only print tables from the JSON")
    p.add_argument("names", nargs="+", choices=list(make_docs.TABLES))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.command == "tables":
        for name in args.names:
            print(f"{name}:\n{make_docs.TABLES[name]()}\n")
        return
    dict(peers=cmd_peers, floors=cmd_floors, **{"deploy-reference": cmd_deploy_reference,
                                                "fixed-step": cmd_fixed_step})[args.command](args)


if __name__ == "__main__":
    main()
