"""What a first run costs before it integrates, per model and solver: tracing, lowering to XLA, XLA's compile, and
the same in a second process that finds the programs in JAX's persistent compilation cache (as `jtether run` sets
it up: on by default, equinox's runtime checks without host callbacks, which XLA cannot store).

Each case runs in two fresh processes sharing a cache directory made for it: the first finds it empty ("cold"), the
second finds what the first stored ("cached"). Per process: the import of jtether and JAX, the time from the import
to the solve's compile (scene, model and solver choice, their small compiles), the solve's trace (Python → jaxpr),
lowering (jaxpr → StableHLO), XLA compile or cache load, the run, and what follows (diagnostics, the summary's small
compiles); with the count of compile requests that the cache answered. Gradient cases time the first call of a
jitted gradient (trace, compile and run together) and the second (the run). One process at a time; a shared
2-core machine, so read a single figure as ±30 %.

Run:  python experiments/compile_times.py [--only NAME ...]      Writes results/compile_times.json.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).parent / "results"
SCENES = Path(__file__).parent.parent / "examples" / "scenes"

# (name, what, model, solver): station keeping is jtether's default scene (20 km at 400 km, 10° off, one orbit).
RUNS = [
    ("dumbbell tsit5", "station", "dumbbell", "tsit5"),
    ("dumbbell:elastic tsit5", "station", "dumbbell:elastic", "tsit5"),
    ("bead:5 rk4 (the default run)", "station", "auto", "auto"),
    ("bead:5 tsit5", "station", "bead:5", "tsit5"),
    ("bead:5 kvaerno5", "station", "bead:5", "kvaerno5"),
    ("bead:20 rk4", "station", "bead:20", "rk4"),
    ("bead:20 kvaerno5", "station", "bead:20", "kvaerno5"),
    ("ritz:3 tsit5", "station", "ritz:3", "tsit5"),
    ("hermite:2 kvaerno5", "station", "hermite:2", "kvaerno5"),
    ("hybrid:2,4 tsit5", "station", "hybrid:2,4", "tsit5"),
    ("strain:6 kencarp4", "station", "strain:6", "kencarp4"),
    ("S2-taut hermite:2 kvaerno5", "s2_taut", "hermite:2", "kvaerno5"),
    ("S2-taut bead:10 tsit5 (remeshing)", "s2_taut", "bead:10", "tsit5"),
]
GRADIENTS = [
    # tests/test_gradients.py's station keeping: d θ(t1)/d(θ0, EA, m), bead:3, Kvaerno5, reverse mode.
    ("gradient: bead:3 kvaerno5 station keeping", "grad_station"),
    # The README's example: d θ(t1)/d m of the elastic dumbbell under Tsit5.
    ("gradient: README example (dumbbell:elastic)", "grad_readme"),
    # tests/test_gradients.py's deployment through insertions: d θ(t1)/d(profile coefficients), bead:3, Kvaerno5.
    ("gradient: bead:3 deployment through insertions", "grad_deploy"),
]


def child(what, model, solver):
    """One process's measurement, printed as JSON."""
    start = time.perf_counter()
    import equinox as eqx
    import jax
    import jax.monitoring

    import jtether as jt
    import jtether._simulate as simulate_module

    counts = {"requests": 0, "hits": 0}

    def listen(event, **_):
        if event == "/jax/compilation_cache/compile_requests_use_cache":
            counts["requests"] += 1
        elif event == "/jax/compilation_cache/cache_hits":
            counts["hits"] += 1

    jax.monitoring.register_event_listener(listen)
    out = {"import_s": time.perf_counter() - start}
    mark = time.perf_counter()

    if what.startswith("grad_"):
        fn, x = gradient_case(what, jt)
        grad = jax.jit(jax.grad(fn))
        a = time.perf_counter()
        jax.block_until_ready(grad(x))
        b = time.perf_counter()
        jax.block_until_ready(grad(x))
        out.update(first_call_s=b - a, second_call_s=time.perf_counter() - b, **counts)
        print(json.dumps(out))
        return

    def timed(fn, args):
        dynamic, static = eqx.partition(args, eqx.is_array)
        t0 = time.perf_counter()
        out["before_s"] = t0 - mark
        traced = jax.jit(lambda dyn: fn(*eqx.combine(dyn, static))).trace(dynamic)
        t1 = time.perf_counter()
        lowered = traced.lower()
        t2 = time.perf_counter()
        hits = counts["hits"]
        compiled = lowered.compile()
        t3 = time.perf_counter()
        result = jax.block_until_ready(compiled(dynamic))
        t4 = time.perf_counter()
        out.update(trace_s=t1 - t0, lower_s=t2 - t1, compile_s=t3 - t2, run_s=t4 - t3,
                   solve_from_cache=counts["hits"] > hits)
        out["after_mark"] = t4
        return result, t3 - t0, t4 - t3

    simulate_module.compiled_call = timed
    scene = (jt.load_scene(SCENES / "s2_taut.toml") if what == "s2_taut"
             else jt.parse_scene((Path(jt.__file__).parent / "default_scene.toml").read_text()))
    t1 = scene.run.t1
    traj = jt.simulate(scene, model, t1=t1, solver=solver, n_saves=scene.run.n_saves)
    out["after_s"] = time.perf_counter() - out.pop("after_mark")
    out.update(total_s=time.perf_counter() - start, model=traj.settings["model"], solver=traj.settings["solver"],
               steps=traj.stats["num_steps"], **counts)
    print(json.dumps(out))


def gradient_case(what, jt):
    import jax.numpy as jnp

    omega = float(jt.HillFrame.from_altitude(400e3).mean_motion)
    tol = dict(rtol=1e-9, atol=1e-9, max_steps=8192)
    if what == "grad_station":
        def fn(p):
            scene = jt.Scene(jt.HillFrame(omega), jt.Tether(1000.0, 1e-3, p[1], jt.KelvinVoigt(2.0)),
                             jt.EndBody(p[2]), initial=jt.Equilibrium(p[0]))
            return jt.simulate(scene, jt.Bead(3), solver="kvaerno5", t1=1500.0, n_saves=3, **tol).theta[-1]

        return fn, jnp.array([0.1, 300.0, 20.0])
    if what == "grad_readme":
        scene = jt.Scene(field=jt.HillFrame.from_altitude(400e3),
                         tether=jt.Tether(length=1000.0, density=1e-4, EA=1e4, law=jt.Hooke()),
                         end_body=jt.EndBody(mass=50.0), initial=jt.Equilibrium(theta=0.1))
        import equinox as eqx

        def fn(mass):
            s = eqx.tree_at(lambda s: s.end_body.mass, scene, mass)
            return jt.simulate(s, "dumbbell:elastic", t1=600.0, n_saves=2, solver="tsit5", max_steps=4096).theta[-1]

        return fn, jnp.asarray(50.0)
    if what == "grad_deploy":
        def scene_of(c):
            return jt.Scene(jt.HillFrame(omega), jt.Tether(100.0, 1e-4, 1e4, jt.KelvinVoigt(1.0)), jt.EndBody(100.0),
                            initial=jt.Equilibrium(0.05), deployer=jt.SmoothProfile(5000.0, 600.0, c))

        c0 = jnp.asarray(jt.SmoothProfile.linear_like(5000.0, 600.0, 2).coefficients)
        model = jt.DeployingBead.for_scene(scene_of(c0), 3)

        def fn(c):
            return jt.simulate(scene_of(c), model, solver="kvaerno5", t1=5500.0, n_saves=3, **tol).theta[-1]

        return fn, c0
    raise ValueError(what)


def measure(args, cache, env_extra=None):
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    env.update(JAX_COMPILATION_CACHE_DIR=str(cache), JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
               EQX_ON_ERROR="nan", **(env_extra or {}))
    done = subprocess.run([sys.executable, __file__, "--child", *args], capture_output=True, text=True, env=env)
    if done.returncode:
        raise RuntimeError(done.stderr[-3000:])
    return json.loads(done.stdout.strip().splitlines()[-1])


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--child", nargs="+")
    p.add_argument("--only", nargs="*", help="names (substrings) of the cases to run")
    args = p.parse_args()
    if args.child:
        return child(*args.child) if len(args.child) == 3 else child(args.child[0], None, None)
    sys.path.insert(0, str(Path(__file__).parent))
    from results_io import write_json_atomic
    from work_precision import machine_info

    cases = [(name, [what, model, solver]) for name, what, model, solver in RUNS]
    cases += [(name, [what]) for name, what in GRADIENTS]
    if args.only:
        cases = [c for c in cases if any(o in c[0] for o in args.only)]
    path = RESULTS / "compile_times.json"
    results = {"started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "machine": machine_info(),
               "cases": {}}
    if args.only and path.exists():
        results["cases"] = json.loads(path.read_text())["cases"]
    for name, case in cases:
        with tempfile.TemporaryDirectory(prefix="jtether-compile-times-") as cache:
            cold = measure(case, cache)
            cached = measure(case, cache)
        results["cases"][name] = dict(case=case, cold=cold, cached=cached)
        if "trace_s" in cold:
            print(f"{name:40s} cold: trace {cold['trace_s']:.2f} lower {cold['lower_s']:.2f} compile "
                  f"{cold['compile_s']:.2f} run {cold['run_s']:.3f} | cached: trace {cached['trace_s']:.2f} lower "
                  f"{cached['lower_s']:.2f} compile {cached['compile_s']:.2f} ({cached['hits']}/{cached['requests']})",
                  flush=True)
        else:
            print(f"{name:40s} cold: first call {cold['first_call_s']:.2f} s, second {cold['second_call_s']:.3f} | "
                  f"cached: first call {cached['first_call_s']:.2f} s ({cached['hits']}/{cached['requests']})",
                  flush=True)
        write_json_atomic(path, results)


if __name__ == "__main__":
    main()
