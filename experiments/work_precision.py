"""Work-precision benchmark (issue 5): speed against error for the canonical scenes, jtether against its peers.

For each scene of examples/scenes: models × solvers × tolerances through `jtether.simulate` (compile time, run
time = median of the timed repeats after a warm-up run, accepted/rejected steps), the same bead equations in numpy
through scipy's solve_ivp (Radau, BDF with the analytic sparse Jacobian, LSODA with it dense, DOP853), a
fixed-step classic RK4 of the same equations compiled with XLA at its largest stable step (found by bisection)
and finer steps, and MoorDyn on the S4 ground tests at its time schemes and several steps.

Error metric: |r_end(t1) − r_ref(t1)| / L (end-body position at t1 relative to the tether length at t1), and the
platform-tension error |T_p(t1) − T_ref(t1)| / max(|T_ref|). Two errors are recorded for every run:

- `error`: against the converged solution of the *same* model (the solver's error, what tolerances control);
- `error_total`: against the finest model of the scene (adds the discretisation error of a coarse model).

References: the tightest tolerance of one solver family, cross-checked by another family/implementation; their
difference is reported as the reference's own error estimate.

The runners of the benchmark; run it through the entry point:

    python -m experiments.bench peers [--quick] [--scenes s1_stiff,s4a_swing] [--repeats 3]

which writes experiments/results/work_precision[_quick].json (atomically) and prints its tables
(experiments/make_docs.py renders them; docs/figures/work_precision_<scene>.png: `make_docs.py --figures`).
"""

import json
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

import jtether as jt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from experiments.peers.numpy_bead import NumpyBead  # noqa: E402
from experiments.peers.numpy_deploying_bead import NumpyDeployingBead  # noqa: E402

SCENES = ROOT / "examples" / "scenes"
RESULTS = ROOT / "experiments" / "results"


# ------------------------------------------------------------------------------------------------ helpers
def machine_info():
    cpu = "unknown"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import diffrax
    import scipy

    info = dict(cpu=cpu, cores=os.cpu_count(), python=platform.python_version(), jax=jax.__version__,
                diffrax=diffrax.__version__, scipy=scipy.__version__, numpy=np.__version__,
                platform=platform.platform(), note="2 cores shared with other users' jobs: timings are noisy")
    try:
        import moordyn  # noqa: F401
        from importlib.metadata import version

        info["moordyn"] = version("moordyn")
    except Exception as e:  # pragma: no cover
        info["moordyn"] = f"unavailable: {e}"
    return info


def write_json_atomic(path: Path, data):
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1, default=float)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def log(*a):
    print(time.strftime("%H:%M:%S"), *a, flush=True)


def rel_err(r, ref, length):
    r = np.asarray(r, float)
    return float(np.linalg.norm(r - ref) / length) if np.all(np.isfinite(r)) else float("nan")


def tension_err(T, ref):
    return float(abs(T - ref["tension"]) / max(abs(ref["tension"]), 1e-300)) if np.isfinite(T) else float("nan")


# ------------------------------------------------------------------------------------------------ jtether
def run_jtether(scene, model, solver, tol, t1, repeats, max_steps=2_000_000, name=None):
    """One configuration: a warm-up call (compiles; its run time is recorded apart), then `repeats` timed calls
    (one if a call takes more than 3 s; the count is recorded). `solver` is a name or a diffrax solver object
    (then `name` labels the row); `tol` None passes no tolerances (fixed-step solvers)."""
    kw = dict(t1=t1, n_saves=2, solver=solver, max_steps=max_steps, throw=False)
    if tol is not None:
        kw.update(rtol=tol, atol=tol)
    start = time.perf_counter()
    tr = jt.simulate(scene, model, **kw)
    wall_first = time.perf_counter() - start
    stats = dict(tr.stats)
    out = dict(kind="jtether", model=model, solver=name or solver, tol=tol, compile_seconds=stats.get("compile_seconds"),
               warmup_run_seconds=stats.get("run_seconds"), first_call_wall=wall_first,
               steps=stats.get("num_steps"), accepted=stats.get("num_accepted_steps"),
               rejected=stats.get("num_rejected_steps"), result=stats.get("result"))
    times = []
    n = repeats if stats["run_seconds"] < 3.0 else 1
    for _ in range(n):
        tr = jt.simulate(scene, model, **kw)
        times.append(tr.stats["run_seconds"])
    out.update(run_seconds=statistics.median(times), run_seconds_all=times, repeats=n)
    out["end"] = np.asarray(tr.end_position[-1]).tolist()
    out["nodes"] = np.asarray(tr.positions[-1]).tolist()
    out["tension"] = float(tr.tension_platform[-1])
    out["length"] = float(tr.length[-1])
    b = np.asarray(tr.budget)
    out["budget_drift"] = float(np.max(np.abs(b - b[0])))
    return out


def run_jtether_rk4(scene, model, factor, t1, repeats):
    """jtether's fixed-step solver: `jt.SubsteppedRK4(k)` passed explicitly, with k sized as `solver="rk4"` sizes
    it (k = ceil(save spacing / jt.stable_substep(ω_max)), the substep 0.9·2√2/ω_max, ω_max from the model's
    `max_frequency`), times `factor` (1, 2, 4: the convergence line). n_saves = 2, so one diffrax step spans
    [0, t1] and holds all k substeps."""
    spec = jt.model_from_spec(model)
    ts = np.linspace(0.0, t1, 2)
    spacing = float(np.max(np.diff(ts)))
    k_default = max(1, math.ceil(spacing / jt.stable_substep(spec.max_frequency(scene))))
    k = k_default * factor
    row = run_jtether(scene, model, jt.SubsteppedRK4(k), None, t1, repeats, name="rk4")
    row.update(substeps=k, substeps_default=k_default, substep_factor=factor, h=spacing / k,
               h_stable_substep=float(jt.stable_substep(spec.max_frequency(scene))))
    return row


# ------------------------------------------------------------------------------------------------ RK4 (XLA)
def make_rk4(scene, model_spec):
    """Classic RK4 on jtether's own vector field (the same bead equations as the numpy peer, verified equal in
    tests/test_peers.py), compiled once: n_steps and h are traced, so every step size reuses the executable."""
    model = jt.model_from_spec(model_spec)
    y0 = model.initial_state(scene)

    def f(t, y):
        return model.vector_field(t, y, scene)

    def axpy(a, x, y):
        return jax.tree_util.tree_map(lambda u, v: v + a * u, x, y)

    @jax.jit
    def solve(n_steps, h):
        def body(i, y):
            t = i * h
            k1 = f(t, y)
            k2 = f(t + h / 2, axpy(h / 2, k1, y))
            k3 = f(t + h / 2, axpy(h / 2, k2, y))
            k4 = f(t + h, axpy(h, k3, y))
            return jax.tree_util.tree_map(lambda y_, a, b, c, d: y_ + h / 6 * (a + 2 * b + 2 * c + d), y, k1, k2, k3,
                                          k4)

        y = jax.lax.fori_loop(0, n_steps, body, y0)
        nodes = model.observe(n_steps * h, y, scene)
        return nodes.positions[0], nodes.tensions[-1], jnp.all(jnp.isfinite(nodes.positions))

    length = float(scene.tether.length)

    def run(t1, h):
        n_steps = int(math.ceil(t1 / h - 1e-9))
        start = time.perf_counter()
        end, tension, finite = jax.block_until_ready(solve(n_steps, t1 / n_steps))
        seconds = time.perf_counter() - start
        end = np.asarray(end)
        ok = bool(finite) and float(np.max(np.abs(end))) < 10 * length
        return (end if ok else np.full(3, np.nan)), float(tension), seconds, n_steps

    run(1.0, 0.5)  # compile
    max_freq = model.max_frequency(scene)
    return run, max_freq


def rk4_largest_stable(run, t1, max_freq, iterations=7):
    """Bisection (in log h) for the largest step that stays bounded over [0, t1]; bracket from RK4's linear limit
    2.785/ω_max (imaginary-axis stability) ×[0.5, 2], widened if needed."""
    def stable(h):
        return np.all(np.isfinite(run(t1, h)[0]))

    h_est = 2.785 / max_freq
    lo, hi = 0.5 * h_est, 2.0 * h_est
    while not stable(lo):
        lo, hi = lo / 2, lo
    while stable(hi):
        lo, hi = hi, 2 * hi
    for _ in range(iterations):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo, h_est


def rk4_runs(scene, model_spec, t1, refinements, repeats):
    run, max_freq = make_rk4(scene, model_spec)
    h_stable, h_est = rk4_largest_stable(run, t1, max_freq)
    rows = []
    for k in range(refinements):
        h = h_stable / 2**k
        times = []
        for _ in range(repeats):
            end, tension, seconds, n = run(t1, h)
            times.append(seconds)
            if seconds > 3.0:
                break
        rows.append(dict(kind="rk4", model=model_spec, solver="rk4-fixed (XLA)", h=t1 / n, steps=n,
                         h_over_h_stable=1 / 2**k, run_seconds=statistics.median(times), run_seconds_all=times,
                         repeats=repeats, end=end.tolist(), tension=tension, compile_seconds=None))
    return rows, dict(h_stable=h_stable, h_linear_estimate=h_est, max_frequency=max_freq)


# ------------------------------------------------------------------------------------------------ scipy
def run_scipy(scene, n, method, tol, t1, repeats, max_seconds):
    peer = NumpyBead(scene, n)
    times = []
    try:
        y, seconds, st = peer.solve_ivp(method, t1, tol, tol, max_seconds=max_seconds)
    except TimeoutError as e:
        return dict(kind="scipy", model=f"bead:{n}", solver=method, tol=tol, result=f"timeout: {e}",
                    run_seconds=None)
    times.append(seconds)
    if seconds < 3.0:
        for _ in range(repeats - 1):
            y, seconds, st = peer.solve_ivp(method, t1, tol, tol)
            times.append(seconds)
    end = peer.split(y)[0][0]
    return dict(kind="scipy", model=f"bead:{n}", solver=method, tol=tol, run_seconds=statistics.median(times),
                run_seconds_all=times, repeats=len(times), steps=st["n_steps"], nfev=st["nfev"], njev=st["njev"],
                nlu=st["nlu"], result=st["message"], end=end.tolist(), tension=float(peer.tensions(y)[-1]),
                jacobian="analytic sparse (CSC, splu)" if method in ("Radau", "BDF") else
                ("analytic dense" if method == "LSODA" else "none (explicit)"))


def run_scipy_deploying(scene, n, method, tol, t1, repeats, max_seconds):
    """The variable-length peer (experiments/peers/numpy_deploying_bead.py): solve_ivp with terminal events for
    insertions/removals and restarts; Radau/BDF get the Jacobian's sparsity pattern (scipy's finite differences
    on it), LSODA its own dense finite differences, DOP853 none. One timed run over `max_seconds` is a timeout."""
    peer = NumpyDeployingBead(scene, n)
    times = []
    try:
        y, n_act, seconds, st = peer.solve_ivp(method, t1, tol, tol, max_seconds=max_seconds)
    except TimeoutError as e:
        return dict(kind="scipy", model=f"bead:{n}", solver=method, tol=tol, result=f"timeout: {e}",
                    run_seconds=None, time_cap=max_seconds)
    times.append(seconds)
    if seconds < 3.0:
        for _ in range(repeats - 1):
            y, n_act, seconds, st = peer.solve_ivp(method, t1, tol, tol)
            times.append(seconds)
    end = peer.split(y, n_act)[0][0]
    return dict(kind="scipy", model=f"bead:{n}", solver=method, tol=tol, run_seconds=statistics.median(times),
                run_seconds_all=times, repeats=len(times), steps=st["n_steps"], nfev=st["nfev"], njev=st["njev"],
                nlu=st["nlu"], inserted=st["inserted"], removed=st["removed"], restarts=st["restarts"],
                result=st["message"], end=end.tolist(), tension=float(peer.tensions(t1, y, n_act)[-1]),
                time_cap=max_seconds, peer="numpy DeployingBead (events + restarts)",
                jacobian="sparsity pattern, finite differences" if method in ("Radau", "BDF") else
                ("LSODA's own dense finite differences" if method == "LSODA" else "none (explicit)"))


# ------------------------------------------------------------------------------------------------ MoorDyn
def moordyn_runs(scene, n, t1, dts, schemes, repeats):
    from experiments.peers.moordyn_line import MoorDynLine

    md = MoorDynLine(scene, n)
    rows = []
    for scheme in schemes:
        for dt in dts:
            times = []
            for _ in range(repeats):
                try:
                    nodes, seconds, st = md.run(t1, dt, scheme)
                except Exception as e:  # MoorDyn raises on NaN
                    nodes, seconds, st = np.full((n + 1, 3), np.nan), float("nan"), dict(tension_platform=np.nan)
                    st["error"] = str(e)
                times.append(seconds)
            ok = np.all(np.isfinite(nodes)) and np.max(np.abs(nodes)) < 10 * md.L
            rows.append(dict(kind="moordyn", model=f"bead:{n}", solver=f"moordyn-{scheme}", dt=dt,
                             steps=int(round(t1 / dt)), run_seconds=statistics.median(times) if ok else None,
                             run_seconds_all=times, repeats=repeats,
                             end=(nodes[0] if ok else np.full(3, np.nan)).tolist(),
                             nodes=(nodes if ok else np.full_like(nodes, np.nan)).tolist(),
                             tension=float(st["tension_platform"]) if ok else float("nan"),
                             result=st.get("error", "ok" if ok else "unbounded")))
    return rows


def moordyn_largest_stable(scene, n, t1, scheme="rk4", iterations=7):
    from experiments.peers.moordyn_line import MoorDynLine

    md = MoorDynLine(scene, n)

    def stable(dt):
        try:
            nodes = md.run(t1, dt, scheme)[0]
        except Exception:
            return False
        return bool(np.all(np.isfinite(nodes)) and np.max(np.abs(nodes)) < 10 * md.L)

    model = jt.Bead(n)
    h_est = 2.785 / model.max_frequency(scene)
    lo, hi = 0.5 * h_est, 2.0 * h_est
    while not stable(lo):
        lo, hi = lo / 2, lo
    while stable(hi):
        lo, hi = hi, 2 * hi
    for _ in range(iterations):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


# ------------------------------------------------------------------------------------------------ configs
def configs(quick):
    """Per scene: jtether grid, reference, peers. Sizes chosen to keep the full run near 30 min on 2 cores."""
    if quick:
        return {
            "s1_stiff": dict(models=["bead:4"], solvers=["tsit5", "kvaerno5"], tols=[1e-5, 1e-7],
                             finest="bead:4", scipy=["Radau"], scipy_tols=[1e-5], rk4_ref=2, peer_n=4,
                             numpy_rk4_ref=1),
            "s4a_swing": dict(models=["bead:20"], solvers=["tsit5", "kvaerno5"], tols=[1e-5, 1e-7],
                              finest="bead:20", scipy=["Radau"], scipy_tols=[1e-6], rk4_ref=1, peer_n=20,
                              moordyn=dict(schemes=["rk4", "rk2"], dts=[1e-3, 5e-4])),
        }
    # Cut to fit ~40 min on 2 shared cores: no bead:20 in orbit (explicit solvers are
    # stability-bound there and each run takes minutes), scipy's slow methods at two tolerances with a time cap.
    s1 = dict(models=["bead:4", "bead:10", "dumbbell:elastic"], solvers=["tsit5", "dopri8", "kvaerno5"],
              tols=[1e-5, 1e-7, 1e-9], finest="bead:10",
              scipy=["Radau", "BDF", "LSODA", "DOP853"], scipy_tols=[1e-4, 1e-6], rk4_ref=5, peer_n=10,
              skip=lambda m, s, t: (m == "bead:10" and s in ("tsit5", "dopri8") and t < 1e-8))
    s4 = dict(models=["bead:10", "bead:20"], solvers=["tsit5", "dopri8", "kvaerno5"],
              tols=[1e-4, 1e-6, 1e-8, 1e-10], finest="bead:20", scipy=["Radau", "BDF", "LSODA", "DOP853"],
              scipy_tols=[1e-4, 1e-6, 1e-8], rk4_ref=5, peer_n=20,
              moordyn=dict(schemes=["euler", "heun", "rk2", "rk4"], dts=[5e-3, 2.5e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4]))
    dep = dict(models=["bead:4", "dumbbell"], solvers=["tsit5", "kvaerno5"], tols=[1e-5, 1e-7], finest="bead:4",
               scipy=["Radau", "BDF", "LSODA", "DOP853"], scipy_tols=[1e-5, 1e-7], peer_n=4, scipy_cap=40)
    # The taut deployment (issue 14): the Hermite elements under Kvaerno5 (their damped axial modes make every
    # explicit solver stability-bound), bead:10 under Tsit5 (what `solver="auto"` runs it with), no peers.
    # References per family in `TAUT_REFERENCES`. The taut retrieval (S3-taut) the same way. (With the 25 kg end
    # body it had before, its exit strain fell to ~5e-6, the elements' quadrature points there crossed into slack,
    # and Kvaerno5 rejected 35–57 % of its steps: hermite:2 and :4 took 32 s at rtol 1e-6, docs/hermite.md.)
    taut = dict(models=["hermite:2", "hermite:4", "bead:10"], solvers=["kvaerno5", "tsit5"],
                tols=[1e-4, 1e-5, 1e-6, 1e-7, 1e-8], finest="hermite:4", references=TAUT_REFERENCES,
                skip=lambda m, s, t: (s == "tsit5") != m.startswith("bead") or (m == "hermite:4" and t < 1e-7))
    return {"s4a_swing": s4, "s4b_hang": s4, "s1_stiff": s1, "s1_soft": s1, "s2_deploy": dep, "s3_retrieve": dep,
            "s2_taut": taut, "s3_taut": taut}


# (primary, cross-check) per model family on the taut deployment: the Hermite elements at 1e-9 and 1e-10 under
# Kvaerno5 (hermite:8 at 1e-10 took 415 s on S2-taut on a slowed machine; the rows are at 1e-4 to 1e-8), the bead
# chain by Dopri8 at 1e-12 against Tsit5 at 1e-11.
TAUT_REFERENCES = {"hermite": (("kvaerno5", 1e-9), ("kvaerno5", 1e-10)), "bead": (("dopri8", 1e-12), ("tsit5", 1e-11))}


def reference(scene, model, t1, fixed_length, solvers=None):
    """The converged run of `model`: primary jtether Dopri8 at rtol = atol = 1e-12 (Kvaerno5 at 1e-10 for stiff
    fixed-length scenes, stiffness ratio > 3e4); cross-check by scipy Radau at 1e-10 (fixed-length bead models),
    jtether Kvaerno5 at 1e-13 (deploying beads: there Kvaerno5's error falls only in proportion to rtol, so a
    looser one is not converged; `REFERENCE_LADDER` measures this in every run) or Kvaerno5 at 1e-10 (the rest).
    `solvers`: ((solver, rtol) of the primary, of the cross-check) in place of these. Returns the primary plus the
    cross-check difference as its error estimate."""
    spec = jt.model_from_spec(model)
    stiff = fixed_length and jt.stiffness_ratio(scene, spec) > 3e4
    primary = solvers[0] if solvers else ("kvaerno5", 1e-10) if stiff else ("dopri8", 1e-12)
    a = run_jtether(scene, model, primary[0], primary[1], t1, repeats=1, max_steps=4_000_000)
    ref = dict(end=np.asarray(a["end"]), tension=a["tension"], length=a["length"], nodes=a["nodes"], primary=a)
    if solvers:
        b = run_jtether(scene, model, solvers[1][0], solvers[1][1], t1, repeats=1, max_steps=4_000_000)
        check = f"jtether {solvers[1][0]} at {solvers[1][1]:g}"
    elif fixed_length and model.startswith("bead:"):
        b = run_scipy(scene, int(model.split(":")[1]), "Radau", 1e-10, t1, 1, max_seconds=150)
        check = "scipy Radau rtol 1e-10 (analytic Jacobian)"
    else:
        tol = 1e-13 if not fixed_length and model.startswith("bead") else 1e-10
        b = run_jtether(scene, model, "kvaerno5", tol, t1, repeats=1, max_steps=4_000_000)
        check = f"jtether kvaerno5 at {tol:g}"
    if b.get("end") is not None:
        ref["error_estimate"] = rel_err(b["end"], ref["end"], ref["length"])
    else:
        ref["error_estimate"] = None
    ref["check"] = check
    ref["check_run"] = b
    return ref


# Deploying beads (S2/S3): how the cross-check's family (Kvaerno5) and Tsit5 approach the reference as rtol
# tightens, recorded in each variable-length scene's `reference_ladder`.
REFERENCE_LADDER = (("kvaerno5", 1e-10), ("kvaerno5", 1e-11), ("kvaerno5", 1e-12), ("tsit5", 1e-11))


def reference_ladder(scene, model, t1, ref):
    rows = []
    for solver, tol in REFERENCE_LADDER:
        run = run_jtether(scene, model, solver, tol, t1, repeats=1, max_steps=4_000_000)
        rows.append(dict(model=model, solver=solver, tol=tol, result=run["result"], steps=run["steps"],
                         run_seconds=run["run_seconds"], end=run["end"],
                         vs_reference=rel_err(run["end"], np.asarray(ref["end"]), ref["length"])))
        log(f"  ladder {model} {solver} {tol:g}: {rows[-1]['vs_reference']:.3g} of L from the reference")
    return rows


def reference_record(ref):
    """A reference as the JSON keeps it: arrays as lists; the runs' node arrays dropped (the reference keeps its
    own, which the MoorDyn rows are compared with)."""
    for run in (ref["primary"], ref["check_run"]):
        run.pop("nodes", None)
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in ref.items()}


def reference_scores(references):
    """Per model, what its rows are scored against: the reference's end position, platform tension and length."""
    return {m: dict(end=np.asarray(r["end"]), tension=r["tension"], length=r["length"]) for m, r in references.items()}


def score(row, refs, finest):
    """A row's errors: `error` and `tension_error` against its own model's reference (the finest model's if its
    model has none), `error_total` against the finest model's."""
    end = row.get("end")
    if end is None:
        return row
    own = refs.get(row["model"], finest)
    row["error"] = rel_err(end, own["end"], own["length"])
    row["error_total"] = rel_err(end, finest["end"], finest["length"])
    row["tension_error"] = tension_err(row["tension"], own)
    return row


# ------------------------------------------------------------------------------------------------ main
def bench_scene(name, cfg, repeats):
    sf = jt.load_scene(SCENES / f"{name}.toml")
    scene, t1 = sf.scene, float(sf.run.t1)
    fixed = not scene.variable_length
    out = dict(scene=name, title=sf.name, t1=t1, config={k: v for k, v in cfg.items() if not callable(v)},
               runs=[], references={},
               started=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))
    log(name, "references")
    for model in cfg["models"]:
        solvers = cfg["references"][model.partition(":")[0]] if "references" in cfg else None
        ref = reference(scene, model, t1, fixed, solvers)
        out["references"][model] = reference_record(ref)
        log(f"  ref {model}: est. error {ref['error_estimate']}, {ref['check']}")
        if not fixed and model.startswith("bead") and solvers is None:
            out.setdefault("reference_ladder", []).extend(reference_ladder(scene, model, t1, ref))
    refs = reference_scores(out["references"])
    finest = refs[cfg["finest"]]

    def score_row(row):
        return score(row, refs, finest)

    for model in cfg["models"]:
        for solver in cfg["solvers"]:
            for tol in cfg["tols"]:
                if "skip" in cfg and cfg["skip"](model, solver, tol):
                    continue
                row = score_row(run_jtether(scene, model, solver, tol, t1, repeats))
                out["runs"].append(row)
                log(f"  {model:18s} {solver:9s} {tol:.0e}: run {row['run_seconds']:.3g} s, "
                    f"compile {row['compile_seconds'] or 0:.1f} s, steps {row['steps']} ({row['rejected']} rej), "
                    f"err {row.get('error', float('nan')):.2e}, {row['result']}")
    if fixed:
        for model in cfg["models"]:
            for factor in cfg.get("rk4_factors", (1, 2, 4)):
                row = score_row(run_jtether_rk4(scene, model, factor, t1, repeats))
                out["runs"].append(row)
                log(f"  {model:18s} rk4 ×{factor} ({row['substeps']} substeps, h={row['h']:.3g}): run "
                    f"{row['run_seconds']:.3g} s, compile {row['compile_seconds'] or 0:.1f} s, "
                    f"err {row.get('error', float('nan')):.2e}, {row['result']}")
    if not fixed and "scipy" in cfg:
        n = cfg["peer_n"]
        for method in cfg["scipy"]:
            for tol in cfg["scipy_tols"]:
                row = score_row(run_scipy_deploying(scene, n, method, tol, t1, repeats, max_seconds=cfg["scipy_cap"]))
                out["runs"].append(row)
                log(f"  scipy {method:7s} {tol:.0e}: run {row['run_seconds']} s, err {row.get('error')}, "
                    f"{row.get('inserted')} ins / {row.get('removed')} rem, {row.get('result')}")
    if fixed and "scipy" in cfg:
        n = cfg["peer_n"]
        for method in cfg["scipy"]:
            for tol in cfg["scipy_tols"]:
                row = score_row(run_scipy(scene, n, method, tol, t1, repeats, max_seconds=45))
                out["runs"].append(row)
                log(f"  scipy {method:7s} {tol:.0e}: run {row['run_seconds']} s, err {row.get('error')}, "
                    f"{row.get('result')}")
        rows, info = rk4_runs(scene, f"bead:{n}", t1, cfg["rk4_ref"], repeats)
        out["rk4"] = info
        peer = NumpyBead(scene, n)
        for k in range(cfg.get("numpy_rk4_ref", 2)):  # at the largest stable step and half of it (one run each)
            y, seconds, st = peer.rk4(t1, info["h_stable"] / 2**k)
            rows.append(dict(kind="rk4", model=f"bead:{n}", solver="rk4-fixed (numpy)", h=st["h"],
                             steps=st["n_steps"], h_over_h_stable=1 / 2**k, run_seconds=seconds,
                             run_seconds_all=[seconds], repeats=1, end=peer.split(y)[0][0].tolist(),
                             tension=float(peer.tensions(y)[-1])))
        for row in rows:
            out["runs"].append(score_row(row))
            log(f"  rk4 h={row['h']:.3g}: run {row['run_seconds']:.3g} s, err {row['error']:.2e}")
    if "moordyn" in cfg:
        n = cfg["peer_n"]
        dt_stable = moordyn_largest_stable(scene, n, t1)
        out["moordyn_rk4_largest_stable_dt"] = dt_stable
        log(f"  moordyn rk4 largest stable dt {dt_stable:.4g}")
        md = cfg["moordyn"]
        rows = moordyn_runs(scene, n, t1, [dt_stable] + md["dts"], md["schemes"], repeats)
        ref = refs[f"bead:{n}"]
        for row in rows:
            score_row(row)
            if row["run_seconds"] is not None:
                # MoorDyn rows come back in jtether's order and frame: every node against the jtether reference
                nodes, ref_nodes = np.asarray(row["nodes"]), np.asarray(out["references"][f"bead:{n}"]["nodes"])
                row["node_error_max"] = float(np.max(np.linalg.norm(nodes - ref_nodes, axis=1)) / ref["length"])
            log(f"  {row['solver']:15s} dt={row['dt']:.3g}: run {row['run_seconds']} s, err {row.get('error')}, "
                f"max node err {row.get('node_error_max')}")
        out["runs"].extend(rows)
    return out
