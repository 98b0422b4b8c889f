"""Generates the tables of docs/benchmark.md from the JSON in experiments/results, and (with `--figures`) the
work-precision figures in docs/figures. Needs numpy (and matplotlib for the figures), not jax.

Every table of docs/benchmark.md sits in a marked region

    <!-- BEGIN table:NAME -->
    ...
    <!-- END table:NAME -->

whose content this script rewrites from `TABLES[NAME]`; the text around the regions is left as it is. Running it
twice gives the same file. `--check` rewrites nothing and exits 1 if the file is not up to date; `--print NAME`
prints one table. The benchmark entry point (`python -m experiments.bench`) prints the same tables after a run.

    python experiments/make_docs.py [--check] [--figures] [--print NAME]
"""

import argparse
import json
import math
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
from experiments.floors import FLOORS, JTETHER, JTETHER_ALSO, verdict  # noqa: E402

RESULTS = ROOT / "experiments" / "results"
DOC = ROOT / "docs" / "benchmark.md"
FIGURES = ROOT / "docs" / "figures"
TARGETS = [1e-2, 1e-4, 1e-6, 1e-8]
CLASS_TARGETS = [1e-3, 1e-6, 1e-9]
DEPLOY_TARGETS = [1e-3, 1e-4, 1e-5, 1e-6]
CLASSES = [("ground tests, fixed length (S4a, S4b)", ["s4a_swing", "s4b_hang"]),
           ("orbit, fixed length (S1-soft, S1-stiff)", ["s1_soft", "s1_stiff"]),
           ("orbit, deployment and retrieval (S2, S3)", ["s2_deploy", "s3_retrieve"])]
SCENE_LABEL = dict(s4a_swing="S4a", s4b_hang="S4b", s1_stiff="S1-stiff", s1_soft="S1-soft", s2_deploy="S2",
                   s3_retrieve="S3", s2_taut="S2-taut", s3_taut="S3-taut")


@lru_cache(maxsize=None)
def load(name):
    return json.loads((RESULTS / name).read_text())


def wp(data=None):
    return data if data is not None else load("work_precision.json")


# ------------------------------------------------------------------------------------------------ formatting
def ok(r, key):
    e, t = r.get(key), r.get("run_seconds")
    return e is not None and t is not None and math.isfinite(e) and math.isfinite(t)


def cheapest(runs, target, key="error", pred=lambda r: True):
    best = None
    for r in runs:
        if pred(r) and ok(r, key) and r[key] <= target and (best is None or r["run_seconds"] < best["run_seconds"]):
            best = r
    return best


def setting(r):
    """The setting of a run: tolerance, substeps (jtether rk4), step (fixed-step peers)."""
    if r.get("tol"):
        return f"{r['tol']:.0e}"
    if r.get("substeps"):
        return f"×{r['substep_factor']} (h={r['h']:.3g})"
    if r.get("h"):
        return f"h={r['h']:.3g}"
    if r.get("dt"):
        return f"dt={r['dt']:.3g}"
    return ""


def label(r):
    if r is None:
        return "—"
    return f"{r['solver']} {setting(r)}: {r['run_seconds']:.3g} s"


def fmt_ratio(a, b):
    if a is None or b is None:
        return "—"
    return f"{b['run_seconds'] / a['run_seconds']:.2g}×"


def rel_err(r, ref, length):
    r = np.asarray(r, float)
    return float(np.linalg.norm(r - np.asarray(ref, float)) / length) if np.all(np.isfinite(r)) else float("nan")


def thousands(n):
    return f"{n:,}".replace(",", " ")


def table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def peer_model(runs):
    models = sorted({r["model"] for r in runs if r["kind"] != "jtether"})
    return models[0] if models else None


# ------------------------------------------------------------------------------------------------ what is measured
def t_machines(_=None):
    files = [("work_precision.json", "python -m experiments.bench peers"),
             ("floor_check.json", "python -m experiments.bench floors"),
             ("deploy_reference_check.json", "python -m experiments.bench deploy-reference"),
             ("fixed_step.json", "python -m experiments.bench fixed-step"),
             ("leapfrog_check.json", "python experiments/leapfrog_check.py"),
             ("model_resolution.json", "python experiments/model_resolution.py"),
             ("term_cost.json", "python experiments/term_cost.py"),
             ("implicit_cost.json", "python experiments/implicit_cost.py"),
             ("auto_tolerance.json", "python experiments/auto_tolerance.py"),
             ("hermite_solvers.json", "python experiments/hermite_solvers.py"),
             ("hermite_auto.json", "python experiments/hermite_auto.py"),
             ("taut_convergence.json", "python experiments/taut_convergence.py"),
             ("strain_solvers.json", "python experiments/strain_solvers.py"),
             ("compile_times.json", "python experiments/compile_times.py")]
    rows = []
    for name, command in files:
        d = load(name)
        m = d.get("machine", {})
        cpu = m.get("cpu") or m.get("processor") or "not recorded"
        cores = m.get("cores") or m.get("cpus") or "not recorded"
        versions = _versions(m)
        if name == "model_resolution.json" and "cpu" not in m:  # its 'jax' field held jtether's version
            versions = f"not recorded (the file's machine.jax, {m.get('jax')}, is jtether's version)"
        started = d.get("started") or "; ".join(
            f"{p} {d[p]['finished']}" for p in ("canonical", "calibration", "held_out", "cost")
            if isinstance(d.get(p), dict) and "finished" in d[p]) or "not recorded"
        if not versions and d.get("note"):
            versions = f"not recorded (its note: {d['note']})"
        if name == "work_precision.json" and d.get("previous_invocations"):
            machines = [inv.get("machine") or {} for inv in _owning_invocations(d).values()]
            cpu = "; ".join(sorted({mm.get("cpu", "not recorded").split(" (")[0] for mm in machines}))
            cpu += " (per scene: the table below)"
            versions = "; ".join(sorted({_versions(mm) for mm in machines}))
        rows.append([f"`{name}`", f"`{command}`", started, cpu, cores, versions or "not recorded"])
    return table(["results", "made by", "run (UTC)", "CPU", "cores", "versions"], rows)


def _versions(machine):
    return ", ".join(f"{k} {machine[k]}" for k in ("jax", "diffrax", "scipy", "numpy", "moordyn") if k in machine)


def _owning_invocations(d):
    """The invocations of the benchmark whose scenes the file still holds, by start time (a partial rerun keeps the
    other scenes and records the invocations before it; each scene names the one that measured it)."""
    by_start = {inv["started"]: inv for inv in [*d.get("previous_invocations", []), d]}
    owners = {s.get("invocation", d["started"]) for s in d["scenes"].values()}
    return {started: by_start.get(started, {}) for started in sorted(owners)}


def t_work_precision_runs(data=None):
    """Which invocation of the benchmark measured which scenes, on which machine."""
    d = wp(data)
    groups = {}
    for name, s in d["scenes"].items():
        groups.setdefault(s.get("invocation", d["started"]), []).append(name)
    rows = []
    for started, inv in _owning_invocations(d).items():
        machine = inv.get("machine") or {}
        wall = inv.get("wall_seconds")
        names = groups[started]
        rows.append([started, f"{wall:.0f}" if wall else "—", machine.get("cpu", "not recorded"),
                     ", ".join(SCENE_LABEL.get(n, n) for n in names),
                     f"{sum(d['scenes'][n]['wall_seconds'] for n in names):.0f}"])
    return table(["invocation started (UTC)", "invocation wall [s]", "CPU", "scenes measured", "their wall [s]"], rows)


def t_references(data=None):
    rows = []
    for name, s in wp(data)["scenes"].items():
        for model, ref in s["references"].items():
            p = ref["primary"]
            est = ref.get("error_estimate")
            if est is None:
                cr = ref.get("check_run", {})
                diff = f"not measured (cross-check: {cr.get('result', 'no result')})"
            else:
                diff = f"{est:.2g}"
            rows.append([SCENE_LABEL.get(name, name), model, f"jtether {p['solver']} {p['tol']:g}", ref["check"], diff])
    return table(["scene", "model", "reference", "cross-check", "difference / L"], rows)


def t_moordyn_agreement(data=None):
    rows = []
    for name, s in wp(data)["scenes"].items():
        md = sorted((r for r in s["runs"] if r["solver"] == "moordyn-rk4" and r.get("node_error_max") is not None
                     and r["dt"] <= 1e-3 + 1e-15), key=lambda r: -r["dt"])
        for r in md:
            rows.append([SCENE_LABEL.get(name, name), f"{r['dt']:.3g}", f"{r['node_error_max']:.2g}",
                         f"{r['error']:.2g}"])
    return table(["scene", "MoorDyn rk4 dt [s]", "max node distance / L", "end body / L"], rows)


def t_rk4_convergence(data=None):
    rows = []
    for name, s in wp(data)["scenes"].items():
        by_model = {}
        for r in s["runs"]:
            if r["kind"] == "jtether" and r["solver"] == "rk4":
                by_model.setdefault(r["model"], []).append(r)
        for model, rs in by_model.items():
            rs.sort(key=lambda r: r["substep_factor"])
            cells = [f"{r['substeps']} × {r['h']:.3g} s: {r['error']:.2g}, {r['run_seconds']:.3g} s" for r in rs]
            rows.append([SCENE_LABEL.get(name, name), model] + cells)
    return table(["scene", "model", "×1: substeps × h: error, run", "×2", "×4"], rows)


# ------------------------------------------------------------------------------------------------ per scene
def t_scene(name, data=None):
    s = wp(data)["scenes"][name]
    runs = s["runs"]
    model = peer_model(runs)
    out = [f"**{s['title']}.** The same model, {model}, for every method; errors against the converged {model}.\n"]
    rows = []
    for target in TARGETS:
        jt_ = cheapest(runs, target, pred=lambda r: r["kind"] == "jtether" and r["model"] == model)
        ad = cheapest(runs, target, pred=lambda r: r["kind"] == "jtether" and r["model"] == model
                      and r["solver"] != "rk4")
        sp = cheapest(runs, target, pred=lambda r: r["kind"] == "scipy")
        rk = cheapest(runs, target, pred=lambda r: r["solver"] == "rk4-fixed (XLA)")
        rkn = cheapest(runs, target, pred=lambda r: r["solver"] == "rk4-fixed (numpy)")
        md = cheapest(runs, target, pred=lambda r: r["kind"] == "moordyn")
        row = [f"{target:.0e}", label(jt_), label(ad), label(sp), fmt_ratio(jt_, sp)]
        if any(r["kind"] == "rk4" for r in runs):
            row += [label(rk), fmt_ratio(jt_, rk), label(rkn), fmt_ratio(jt_, rkn)]
        if any(r["kind"] == "moordyn" for r in runs):
            row += [label(md), fmt_ratio(jt_, md)]
        rows.append(row)
    header = ["error ≤", "jtether (best)", "jtether adaptive", "best scipy", "speed-up"]
    if any(r["kind"] == "rk4" for r in runs):
        header += ["RK4 fixed (XLA)", "speed-up", "RK4 fixed (numpy)", "speed-up"]
    if any(r["kind"] == "moordyn" for r in runs):
        header += ["MoorDyn (best scheme)", "speed-up"]
    out.append(table(header, rows))
    timeouts = [r for r in runs if r["kind"] == "scipy" and r.get("run_seconds") is None]
    if timeouts:
        cap = timeouts[0].get("time_cap") or 45
        out.append(f"\nscipy runs stopped at their {cap:g} s cap: " + ", ".join(
            f"{r['solver']} {r['tol']:.0e}" for r in timeouts) + ".")
    return "\n".join(out)


def t_scene_models(name, data=None):
    runs = wp(data)["scenes"][name]["runs"]
    rows = []
    for target in TARGETS:
        r = cheapest(runs, target, key="error_total", pred=lambda r: r["kind"] == "jtether")
        if r is None:
            rows.append([f"{target:.0e}", "none reached", "", "", ""])
        else:
            steps = f"1 × {r['substeps']} substeps" if r.get("substeps") else f"{r['steps']} ({r['rejected']})"
            rows.append([f"{target:.0e}", f"{r['model']} {r['solver']} {setting(r)}", f"{r['run_seconds']:.3g}",
                         f"{r['compile_seconds'] or 0:.3g}", steps])
    return table(["total error ≤", "model + solver + setting", "run [s]", "compile [s]", "steps (rejected)"], rows)


def t_class_cheapest(data=None):
    d = wp(data)
    rows = []
    for title, names in CLASSES:
        names = [n for n in names if n in d["scenes"]]
        if not names:
            continue
        pairs = sorted({(r["model"], r["solver"]) for n in names for r in d["scenes"][n]["runs"]
                        if r["kind"] == "jtether"})
        for target in CLASS_TARGETS:
            ranked = []
            for model, solver in pairs:
                best = [cheapest(d["scenes"][n]["runs"], target, key="error_total",
                                 pred=lambda r: r["kind"] == "jtether" and r["model"] == model and r["solver"] == solver)
                        for n in names]
                if all(b is not None for b in best):
                    ranked.append((sum(b["run_seconds"] for b in best), model, solver, best))
            ranked.sort(key=lambda x: x[0])
            if not ranked:
                rows.append([title, f"{target:.0e}", "none reaches it on every scene", "", ""])
                continue
            _, model, solver, best = ranked[0]
            per = "; ".join(f"{SCENE_LABEL.get(n, n)}: {setting(b)}, {b['run_seconds']:.3g}" for n, b in zip(names, best))
            second = f"{ranked[1][1]} {ranked[1][2]} ({ranked[1][0]:.3g} s summed)" if len(ranked) > 1 else "—"
            rows.append([title, f"{target:.0e}", f"**{model} {solver}**", per, second])
    return table(["scene class", "total error ≤", "cheapest model + solver", "per scene: setting, run [s]",
                  "runner-up"], rows)


def t_ratios(data=None):
    rows = []
    for name, s in wp(data)["scenes"].items():
        runs = s["runs"]
        model = peer_model(runs)
        if model is None:
            continue
        for target in CLASS_TARGETS:
            jt_ = cheapest(runs, target, pred=lambda r: r["kind"] == "jtether" and r["model"] == model)
            cells = []
            for pred in (lambda r: r["kind"] == "scipy", lambda r: r["solver"] == "rk4-fixed (numpy)",
                         lambda r: r["solver"] == "rk4-fixed (XLA)", lambda r: r["kind"] == "moordyn"):
                p = cheapest(runs, target, pred=pred)
                has = any(pred(r) for r in runs)
                if p is not None and jt_ is not None:
                    cells.append(fmt_ratio(jt_, p))
                elif p is not None:
                    cells.append(f"jtether not reached ({label(p)})")
                else:
                    cells.append("not reached" if has else "—")
            rows.append([SCENE_LABEL.get(name, name), model, f"{target:.0e}", label(jt_)] + cells)
    return table(["scene", "model", "error ≤", "jtether (best)", "vs best scipy", "vs numpy RK4", "vs XLA RK4",
                  "vs MoorDyn"], rows)


# ------------------------------------------------------------------------------------------------ deployment
def reference_ladder(s):
    """How Kvaerno5 and Tsit5 approach the deploying-bead reference as rtol tightens: `reference_ladder` as
    `python -m experiments.bench peers` writes it; in the JSON measured before that key existed, the same runs
    sit in the scene's `rescorings[-1]['convergence']`."""
    if "reference_ladder" in s:
        return s["reference_ladder"]
    return s.get("rescorings", [{}])[-1].get("convergence", [])


def t_deploy_reference(data=None):
    d = wp(data)
    peer = load("deploy_reference_check.json")
    names = ("s2_deploy", "s3_retrieve")
    cols = {}
    for name in names:
        s = d["scenes"][name]
        ref = s["references"]["bead:4"]
        L = ref["length"]
        col = {}
        for run in reference_ladder(s):
            cell = f"{run['vs_reference']:.2g} ({thousands(run['steps'])} steps, {run['run_seconds']:.3g} s)"
            col[f"jtether {run['solver']} {run['tol']:g}"] = cell
        chk = ref["check_run"]
        col[f"{ref['check']} (the cross-check)"] = (f"{ref['error_estimate']:.2g} ({thousands(chk['steps'])} steps, "
                                                    f"{chk['run_seconds']:.3g} s)")
        p = ref["primary"]
        col[f"jtether {p['solver']} {p['tol']:g} (the reference)"] = (f"0 ({thousands(p['steps'])} steps, "
                                                                      f"{p['run_seconds']:.3g} s)")
        for row in peer["scenes"][name]["rows"]:
            if "end" in row:
                col[f"numpy peer, {row['method']} {row['tol']:g}"] = (
                    f"{rel_err(row['end'], ref['end'], L):.2g} ({row['run_seconds']:.3g} s)")
        cols[name] = col
    keys = list(dict.fromkeys(k for name in names for k in cols[name]))
    when = []
    for name in names:  # when the ladder was timed, if apart from the scene's benchmark run
        s = d["scenes"][name]
        if "reference_ladder" not in s and s.get("rescorings"):
            rs = s["rescorings"][-1]
            when.append(f"{SCENE_LABEL[name]} {rs['when']} (load average "
                        f"{', '.join(f'{x:.1f}' for x in rs['load_average'])})")
    note = ("\n\nThe ladder and the reference runs were timed " + "; ".join(when) + "; the peer's runs "
            f"{peer['started']}.") if when else ""
    return table(["run", "S2: distance from the reference / L", "S3"],
                 [[k] + [cols[n].get(k, "—") for n in names] for k in keys]) + note


def t_deploy_cheapest(data=None):
    d = wp(data)

    def cell(r):
        if r is None:
            return "not reached"
        return f"{r['solver']} {r['tol']:.0e}: {r['run_seconds']:.3g} s ({r['error']:.2g})"

    rows = []
    for name in ("s2_deploy", "s3_retrieve"):
        runs = [r for r in d["scenes"][name]["runs"] if r["model"] == "bead:4"]
        for target in DEPLOY_TARGETS:
            j = cheapest(runs, target, pred=lambda r: r["kind"] == "jtether")
            sp = cheapest(runs, target, pred=lambda r: r["kind"] == "scipy")
            k = cheapest(runs, target, pred=lambda r: r["solver"] == "kvaerno5")
            ratio = f"{sp['run_seconds'] / j['run_seconds']:.2g}×" if j and sp else "—"
            rows.append([SCENE_LABEL[name], f"{target:.0e}", cell(j), cell(sp), ratio, cell(k)])
    return table(["scene", "error ≤", "jtether (best)", "best scipy", "speed-up", "jtether Kvaerno5"], rows)


# ------------------------------------------------------------------------------------------------ floors
def benchmark_floor(floor, name, data=None):
    """A floor as the work-precision run measures it: (jtether row, peer row, target error)."""
    s = wp(data)["scenes"][name]
    runs = s["runs"]
    mine = lambda r: r["kind"] == "jtether" and r["model"] == floor["model"]  # noqa: E731
    if floor["benchmark_peer"] == "best scipy":
        peer = cheapest(runs, floor["error"], pred=lambda r: r["kind"] == "scipy")
        target = floor["error"]
    elif floor["benchmark_peer"] == "numpy RK4":
        peer = cheapest(runs, floor["error"], pred=lambda r: r["solver"] == "rk4-fixed (numpy)")
        target = floor["error"]
    else:
        dt = s["moordyn_rk4_largest_stable_dt"]
        peer = next(r for r in runs if r["solver"] == "moordyn-rk4" and abs(r["dt"] - dt) < 1e-15)
        target = peer["error"]
    return cheapest(runs, target, pred=mine), peer, target


def interleaved(floor, name):
    fc = load("floor_check.json")["floors"].get(name)
    if fc is None:
        return None
    rounds = fc["rounds"]
    out = []
    for key in floor["interleaved"]:
        ratios = [r[key]["ratio_to_jtether"] for r in rounds]
        out.append((key, float(np.median([r[JTETHER]["run_seconds"] for r in rounds])),
                    float(np.median([r[key]["run_seconds"] for r in rounds])), float(np.median(ratios)), ratios))
    return out


def t_floors(data=None):
    rows = []
    fc = load("floor_check.json")
    for floor in FLOORS:
        bench, inter, ratios = [], [], []
        for name in floor["scenes"]:
            j, p, target = benchmark_floor(floor, name, data)
            tag = f"{SCENE_LABEL[name]}: " if len(floor["scenes"]) > 1 else ""
            if j is None or p is None:
                bench.append(f"{tag}not reached")
            else:
                ratio = p["run_seconds"] / j["run_seconds"]
                ratios.append(ratio)
                bench.append(f"{tag}jtether {j['solver']} {setting(j)} {j['run_seconds']:.3g} s (error "
                             f"{j['error']:.2g}) against {p['solver']} {setting(p)} {p['run_seconds']:.3g} s (error "
                             f"{p['error']:.2g}) → **{ratio:.2g}×**")
            for key, t_jt, t_peer, med, rr in interleaved(floor, name) or []:
                ratios.append(med)
                inter.append(f"{tag}{key}: {t_peer:.3g} s against jtether rk4 {t_jt:.3g} s → **{med:.3g}×** "
                             f"(rounds {', '.join(f'{x:.3g}×' for x in rr)})")
        verdicts = {verdict(r, floor) for r in ratios}
        v = ("**met**" if verdicts == {"met"} else "**missed**" if verdicts == {"missed"} else
             f"**met in {sum(verdict(r, floor) == 'met' for r in ratios)} of {len(ratios)} measurements**")
        rows.append([floor["statement"], "<br>".join(bench), "<br>".join(inter) or "—", v])
    return (table(["floor", "benchmark run (work_precision.json)",
                   f"interleaved rounds (floor_check.json, {fc['rounds']} on S1-stiff, "
                   f"{len(fc['floors']['s4a_swing']['rounds'])} on S4; median)", "verdict"], rows))


def t_floor_steps(names):
    """Steps × cost per step for the methods of the floors on the scenes `names`, medians of the interleaved
    rounds; the ratios are medians of the per-round ratios."""
    rows = []
    also = sorted({k for name in names for k in JTETHER_ALSO.get(name, ())})
    for name in names:
        fc = load("floor_check.json")["floors"][name]
        s = wp()["scenes"][name]
        t1 = s["t1"]
        rounds = fc["rounds"]
        for key in rounds[0]:
            sec = float(np.median([r[key]["run_seconds"] for r in rounds]))
            err = rounds[-1][key]["error"]
            first = rounds[0][key]
            extra = ""
            if "substeps" in first:
                h, steps = first["h"], first["substeps"]
            elif "h" in first:
                h, steps = first["h"], math.ceil(t1 / first["h"] - 1e-9)
            elif "dt" in first:
                h, steps = first["dt"], round(t1 / first["dt"])
            else:  # an adaptive peer: its steps are in the JSON, or in the same run of the benchmark
                h, steps = None, first.get("steps")
                r = first if steps else next((r for r in s["runs"] if r["kind"] == "scipy" and r["solver"] == "Radau"
                                              and r["tol"] == 1e-6), None)
                if r is not None:
                    steps = r["steps"]
                    extra = (" (" + ("" if r is first else "benchmark run; ") +
                             f"{r['nfev']} evaluations, {r['nlu']} LU)")
            per = f"{sec / steps * 1e6:.3g}" if steps else "—"
            ratio_cols = []
            for ref in (JTETHER,) + tuple(also):
                if key == ref or ref not in rounds[0]:
                    ratio_cols.append("—")
                else:
                    ratio_cols.append(
                        f"{np.median([r[key]['run_seconds'] / r[ref]['run_seconds'] for r in rounds]):.3g}×")
            rows.append([SCENE_LABEL.get(name, name), key, "adaptive" if h is None else f"{h:.4g}",
                         (thousands(steps) + extra) if steps else "—", f"{sec:.3g}", f"{err:.2g}",
                         per] + ratio_cols)
    header = ["scene", "method", "step h [s]", "steps", "run [s] (median)", "error / L", "µs per step",
              "÷ jtether rk4"] + [f"÷ {k}" for k in also]
    return table(header, rows)


def t_leapfrog_stability(_=None):
    d = load("leapfrog_check.json")
    rows = []
    for r in d["scan"]:
        if any(abs(r["factor"] - f) < 1e-9 for f in (0.8, 0.9, 1.0, 1.01, 1.02, 1.05, 1.1, 1.2)):
            rows.append([f"{r['factor']:g}", f"{r['h']:.4g}", f"{r['h_omega']:.3g}", f"{r['spectral_radius']:.10f}",
                         "yes" if r["stable"] else "no"])
    return table(["h ÷ bound", "h [s]", "h·Ω", "spectral radius of the linearised substep map", "stable"], rows)


def t_leapfrog_convergence(_=None):
    d = load("leapfrog_check.json")
    rows = [["λ = 1 (default)", f"{r['h']:.4g}", thousands(r['substeps']), f"{r['error']:.2g}",
             f"{r['run_seconds']:.3g}"] for r in d["convergence"]]
    rows += [["λ = ½ (staggered)", f"{r['h']:.4g}", thousands(r['substeps']), f"{r['error']:.2g}",
              f"{r['run_seconds']:.3g}"] for r in d["staggered_predictor_half"]]
    ratio = ", ".join(f"{x:.4g}" for x in d["self_difference_ratio"])
    return table(["leapfrog", "h [s]", "substeps", "error / L (vs work-precision reference)", "run [s]"], rows) + (
        f"\n\nSelf-difference ratio |x_h − x_h/2| / |x_h/2 − x_h/4|: {ratio} (4 for second order).")


# ------------------------------------------------------------------------------------------------ other studies
def t_fixed_step(_=None):
    d = load("fixed_step.json")
    rows = [[SCENE_LABEL.get(r["scene"], r["scene"]), r["code"], r["solver"],
             "—" if not math.isfinite(r["substep"]) else f"{r['substep']:.4g}", f"{r['run_seconds']:.3g}",
             f"{r['error']:.2g}"] for r in d["rows"]]
    return table(["scene", "code", "method", "step [s]", "run [s] (median)", "error / L"], rows)


def t_term_cost_sweep(_=None):
    d = load("term_cost.json")
    by = {}
    for r in d.get("sweep", []):
        by.setdefault(r["beads"], {})[r["variant"]] = r["microseconds_per_evaluation"]
    base, eccentric, j2 = ("hill, hooke, fixed platform", "hill e = 0.02, hooke, end-body drag",
                           "hill e = 0.02 + J2, hooke, end-body drag")
    rows = [[f"bead:{n}", f"{v[base]:.3g}", f"{v[eccentric]:.3g} ({v[eccentric] / v[base]:.2g}×)",
             f"{v[j2]:.3g} ({v[j2] / v[base]:.2g}×)"] for n, v in sorted(by.items())]
    solves = {r["variant"]: r for r in d.get("sweep_solves", [])}
    if solves:
        b = solves[base]["run_seconds"]
        rows.append(["bead:20, Tsit5 solve [s] (steps)", f"{b:.3g} ({solves[base]['steps']})",
                     f"{solves[eccentric]['run_seconds']:.3g} ({solves[eccentric]['steps']}; "
                     f"{solves[eccentric]['run_seconds'] / b:.2g}×)",
                     f"{solves[j2]['run_seconds']:.3g} ({solves[j2]['steps']}; {solves[j2]['run_seconds'] / b:.2g}×)"])
    return table(["model", "circular, no drag: µs / evaluation", "e = 0.02 + end-body drag", "e = 0.02 + J2 + end-body drag"],
                 rows)


def t_compile_times(_=None):
    d = load("compile_times.json")
    rows = []
    for name, c in d["cases"].items():
        cold, cached = c["cold"], c["cached"]
        loaded = f"{cached['hits']} of {cached['requests']}"
        if "trace_s" in cold:
            rows.append([name, f"{cold['trace_s']:.2f} + {cold['lower_s']:.2f}", f"{cold['compile_s']:.2f}",
                         f"{cold['before_s'] + cold['trace_s'] + cold['lower_s'] + cold['compile_s']:.2f}",
                         f"{cold['run_s']:.3f}",
                         f"{cached['trace_s']:.2f} + {cached['lower_s']:.2f}", f"{cached['compile_s']:.2f}",
                         f"{cached['before_s'] + cached['trace_s'] + cached['lower_s'] + cached['compile_s']:.2f}",
                         loaded])
        else:
            rows.append([name, "—", "—", f"{cold['first_call_s']:.2f} (first call)", f"{cold['second_call_s']:.3f}",
                         "—", "—", f"{cached['first_call_s']:.2f} (first call)", loaded])
    return table(["case", "cold: trace + lower [s]", "cold: XLA compile [s]", "cold: import → integrating [s]",
                  "run [s]", "cached: trace + lower [s]", "cached: load [s]", "cached: import → integrating [s]",
                  "cached: programs loaded"], rows)


def t_hermite_auto(_=None):
    d = load("hermite_auto.json")
    counts = sorted({int(r["model"].split(":")[1]) for res in d["scenes"].values() for r in res["rows"]})
    rows = []
    for name, res in d["scenes"].items():
        by = {int(r["model"].split(":")[1]): r for r in res["rows"]}
        cells = []
        for n in counts:
            r = by.get(n)
            if r is None:
                cells.append("—")
                continue
            ratio = "" if r.get("estimate") is None else f" ({r['estimate'] / r['error_over_saves']:.2g}×)"
            cells.append(f"{r['error_over_saves']:.2g}{ratio}")
        rigid = res["rigid"]
        rows.append([name + (" *(held out)*" if res["held_out"] and "held out" not in name else ""),
                     f"{res['mu']:.2g}", f"{rigid['least_tension_ratio']:.3f}", f"{rigid['largest_angle_deg']:.1f}",
                     *cells])
    return table(["scene", "μ = ρL_max/M", "rigid: least T / static", "rigid: largest angle [°]",
                  *[f"hermite:{n} error (estimate / error)" for n in counts]], rows)


def t_hermite_solver_error(_=None):
    d = load("hermite_auto.json")
    rtols = sorted({r["rtol"] for res in d["scenes"].values() for r in res.get("solver_error", {}).get("rows", [])},
                   reverse=True)
    rows = []
    for name, res in d["scenes"].items():
        measured = res.get("solver_error", {}).get("rows", [])
        if not measured:
            continue
        models = sorted({r["model"] for r in measured}, key=lambda m: int(m.split(":")[1]))
        cells = []
        for rtol in rtols:
            at = [r for r in measured if r["rtol"] == rtol]
            cells.append(", ".join("failed" if "failed" in r else f"{r['ratio']:.2g}" for r in at) or "—")
        ratios = [r["ratio"] for r in measured if "ratio" in r]
        rows.append([name + (" *(held out)*" if res["held_out"] and "held out" not in name else ""), ", ".join(models),
                     *cells, f"{max(ratios):.2g}"])
    return table(["scene", "models", *[f"error / rtol at {rtol:g}" for rtol in rtols], "largest"], rows)


def t_taut_auto(_=None):
    d = load("taut_convergence.json")
    rows = []
    for name, entry in d["scenes"].items():
        for r in entry.get("auto", []):
            rows.append([SCENE_LABEL.get(name, name), f"{r['accuracy']:g}", r["model"], r["solver"], f"{r['rtol']:.2g}",
                         f"{r['error']:.2g}", f"{r['accuracy'] / r['error']:.2g}×", thousands(r["steps"]),
                         f"{r['run_seconds']:.3g}"])
    return table(["scene", "accuracy", "auto's model", "solver", "rtol = atol (default_rtol)", "error / L_max",
                  "to spare", "steps", "run [s] (median of 3)"], rows)


def t_taut_beads(_=None):
    d = load("taut_convergence.json")
    rows = []
    for name, entry in d["scenes"].items():
        for r in entry.get("summary", []):
            if not r["model"].startswith("bead:"):
                continue
            cell = lambda key, fmt="{:.2g}": "—" if key not in r else fmt.format(r[key])  # noqa: E731
            rows.append([SCENE_LABEL.get(name, name), r["model"], f"{r['distance']:.2g}", f"{r['distance_from_ritz']:.2g}",
                         cell("ratio", "{:.2f}"), cell("extrapolated_first_order"), cell("extrapolated_second_order"),
                         thousands(r["steps"]), f"{r['run_seconds']:.3g}"])
    return table(["scene", "chain", "from hermite:4 / L_max", "from ritz:6 / L_max", "ratio a halving",
                  "first-order extrapolation (2x_N − x_N/2)", "second-order ((4x_N − x_N/2)/3)", "Tsit5 steps",
                  "run [s]"], rows)


def t_hermite_auto_choice(_=None):
    d = load("hermite_auto.json")
    rows = []
    for name, res in d["scenes"].items():
        by = {r["model"]: r for r in res["rows"]}
        cost = {r["model"]: r for r in res.get("cost", [])}
        cells = []
        for accuracy in ("0.0001", "1e-06", "1e-08"):
            choice = res.get("auto", {}).get(accuracy)
            if choice is None:
                cells.append("—")
                continue
            model = choice["model"]
            measured = by.get(model, {}).get("error_over_saves")
            note = "" if measured is None else f", error {measured:.2g}"
            cells.append(f"{model}{note}" + (" (warns)" if choice["warnings"] else ""))
        runs = ", ".join(f"{m} {r['run_seconds']:.2g} s" + (f" ({r['error_vs_pick']:.1g} off)" if r["error_vs_pick"] else "")
                         for m, r in cost.items() if "run_seconds" in r) or "—"
        rows.append([name, *cells, runs])
    return table(["scene", "auto at 1e-4", "auto at 1e-6", "auto at 1e-8",
                  "run [s] under the automatic solver: auto's picks at their rtol (jt.default_rtol), bead:16 at 1e-8 "
                  "(distance from the 1e-6 pick / L_max)"], rows)


def t_term_cost(_=None):
    d = load("term_cost.json")
    return table(["variant", "jaxpr equations", "µs / evaluation"],
                 [[r["variant"].replace("hooke", "Hooke").replace("kelvin-voigt", "Kelvin–Voigt"),
                   r["jaxpr_equations"], f"{r['microseconds_per_evaluation']:.3g}"] for r in d["rows"]])


def t_auto_tolerance(_=None):
    d = load("auto_tolerance.json")
    rows = []
    for r in d["rows"]:
        fixed_step = (r["fallback"] or "").split("'")[0] or "rk4"
        solver = r["solver"] + (f" (after {fixed_step})" if r["fallback"] else "")
        rk4 = ["—", "—"] if r["rk4_error"] is None else [f"{r['rk4_error']:.2g}", f"{r['rk4_estimate']:.2g}"]
        leapfrog = (["—", "—"] if r.get("leapfrog_error") is None
                    else [f"{r['leapfrog_error']:.2g}", f"{r['leapfrog_estimate']:.2g}"])
        rows.append([r["scene"], r["model"], f"{r['rtol']:g}", solver, f"{r['error']:.2g}",
                     f"{r['error'] / r['rtol']:.2g}", f"{r['run_seconds']:.3g}", *rk4, *leapfrog])
    return table(["scene", "model", "rtol", "auto ran", "error / L", "error / rtol", "run [s]", "rk4 error / L",
                  "rk4 estimate / L", "leapfrog error / L", "leapfrog estimate / L"], rows)


def t_implicit_per_step(_=None):
    d = load("implicit_cost.json")
    by = {}
    for r in d["per_step"]:
        by.setdefault(r["nodes"], {})[r.get("stages", "newton"), r["linear_solve"]] = r
    columns = [("newton", "dense LU"), ("newton", "structured"), ("chord", "dense LU"), ("chord", "structured")]
    rows = []
    for n, runs in sorted(by.items()):
        if not any(c in runs for c in columns):
            continue
        cell = lambda r: "—" if r is None else f"{r['ms_per_step']:.3g} ({r['steps']})"  # noqa: E731
        old, new = runs.get(("newton", "structured")), runs.get(("chord", "structured"))
        gain = "—" if old is None or new is None else f"{old['ms_per_step'] / new['ms_per_step']:.2g}×"
        rows.append([f"bead:{n}", 6 * n + 1, *(cell(runs.get(c)) for c in columns), gain])
    return table(["model", "states", "Newton a stage, dense LU: ms/step (steps)", "Newton a stage, structured",
                  "one factorisation a step, dense LU", "one factorisation a step, structured",
                  "gain (structured)"], rows)


def t_newmark_per_step(_=None):
    d = load("implicit_cost.json")
    by = {}
    for r in d["per_step"]:
        if r.get("stages") == "newmark":
            by.setdefault(r["nodes"], {})[r["linear_solve"]] = r
    rows = []
    for n, runs in sorted(by.items()):
        dense, structured = runs.get("dense LU"), runs.get("structured")
        cell = lambda r: "—" if r is None else f"{r['ms_per_step']:.3g} ({r['steps']})"  # noqa: E731
        gain = "—" if dense is None or structured is None else f"{dense['ms_per_step'] / structured['ms_per_step']:.2g}×"
        rows.append([f"bead:{n}", 3 * n + 1, cell(dense), cell(structured), gain])
    return table(["model", "Newton unknowns", "Newmark, dense LU: ms/step (steps)", "Newmark, structured",
                  "dense / structured"], rows)


def t_newmark_hermite_per_step(_=None):
    d = load("implicit_cost.json")["hermite_newmark"]
    by = {}
    for r in d["rows"]:
        by.setdefault(r["elements"], {})[r["linear_solve"]] = r
    rows = []
    for n, runs in sorted(by.items()):
        dense, structured = runs["dense LU"], runs["structured"]
        cell = lambda r: f"{r['ms_per_step']:.3g} ({r['steps']})"  # noqa: E731
        rows.append([f"hermite:{n}", dense["unknowns"], cell(dense), cell(structured),
                     f"{dense['ms_per_step'] / structured['ms_per_step']:.2g}×",
                     f"{structured['end_body_difference_over_length']:.1e}"])
    return table(["model", "Newton unknowns", "Newmark, dense LU: ms/step (steps)", "Newmark, mass form structured",
                  "dense / structured", "end-body difference / L"], rows)


def t_implicit_scenes(_=None):
    d = load("implicit_cost.json")
    rows = []
    for part in ("s4a_20s", "s1_stiff"):
        for r in d[part]:
            name = r["solver"] if r["solver"] == r["chosen"] else f"{r['solver']} ({r['chosen']})"
            rows.append([SCENE_LABEL.get(r["scene"], r["scene"]) + f", {r['model']}, {r['t1']:g} s", f"{r['rtol']:g}",
                         name, thousands(r["steps"]), f"{r['seconds']:.3g}", f"{r['end_body_error_over_length']:.1e}"])
    return table(["scene", "rtol", "solver", "diffrax steps", "run [s] (median)", "end-body error / L"], rows)


def t_hermite_solvers(_=None):
    d = load("hermite_solvers.json")
    rows = []
    for r in d["rows"]:
        solver = r["solver"] if r["solver"] == r["ran"] else f"{r['solver']} ({r['ran']})"
        rows.append([r["scene"], r["model"], solver, f"{r['rtol']:g}", f"{r['error']:.1e}", f"{r['error_total']:.1e}",
                     thousands(r["steps"]), f"{r['run_seconds']:.3g}"])
    return table(["scene", "model", "solver", "rtol", "solver error / L", "total error / L", "steps",
                  "run [s] (median)"], rows)


def _times(ratio):
    return f"{ratio:.0f}×" if ratio >= 10 else f"{ratio:.2g}×"


def t_strain_solvers(_=None):
    d = load("strain_solvers.json")
    rows = []
    for r in d["rows"]:
        steps = thousands(r["steps"]) if not r.get("substeps") else f"{r['steps']} × {thousands(r['substeps'])}"
        floor = r.get("floor_seconds")
        rows.append([r["model"], r["solver"], f"{r['rtol']:g}", f"{r['error']:.1e}", f"{r['error_total']:.1e}", steps,
                     f"{r['run_seconds']:.3g}", "—" if floor is None else f"{floor:.2g}",
                     "—" if floor is None else _times(r["run_seconds"] / floor)])
    return table(["model", "solver", "rtol", "solver error / L", "total error / L", "steps", "run [s] (median)",
                  "floor [s]", "run / floor"], rows)


def t_strain_eval_costs(_=None):
    d = load("strain_solvers.json")
    return table(["evaluation", "µs (median)"], [[k, f"{v:.2f}"] for k, v in d["eval_microseconds"].items()])


def t_strain_auto(_=None):
    d = load("strain_auto.json")
    rows = []
    for r in d["rows"]:
        if "failed" in r:
            rows.append([r["scene"], r["solver"], f"{r['rtol']:g}", "failed", "—", "—", "—", "—"])
            continue
        steps = thousands(r["steps"]) if not r.get("substeps") else f"{r['steps']} × {thousands(r['substeps'])}"
        rows.append([r["scene"], r["solver"], f"{r['rtol']:g}", f"{r['error']:.1e}", f"{r['error'] / r['rtol']:.2g}",
                     steps, f"{r['run_seconds']:.3g}", r["auto"]])
    return table(["scene", "solver", "rtol", "error / L", "error / rtol", "steps", "run [s] (median)",
                  "auto picks"], rows)


def t_strain_lumping(_=None):
    d = load("strain_lumping.json")
    rows = []
    for name, sc in d["scenes"].items():
        for r in sc["rows"]:
            if "end" not in r:
                rows.append([name, r["model"], "—", "—", "—", "—", r.get("skipped") or r.get("failed", "")[:60]])
                continue
            error = f"{r['error']:.1e}" if "error" in r else "—"
            galerkin = f"{r['error_vs_galerkin']:.1e}" if "error_vs_galerkin" in r else "—"
            estimate = f"{r['estimate']:.1e}" if r.get("estimate") is not None else "—"
            rows.append([name, r["model"], r["solver"], error, galerkin, estimate, f"{r['run_seconds']:.3g}",
                         f"{thousands(r['steps'])} steps, least tension {r['min_tension']:.2g} N"])
    return table(["scene", "model", "solver (rtol 1e-9)", "error / L_max (extrapolation)", "vs ritz:6 / L_max",
                  "bead estimate", "run [s]", "notes"], rows)


def t_strain_niche_lumping(_=None):
    d = load("strain_niche.json")
    rows = []
    for label, case in d["lumping"].items():
        for r in case["rows"]:
            rows.append([label, r["model"], f"{r['error']:.1e}", f"{r['bead_error']:.1e}", f"{r['bead_estimate']:.1e}",
                         f"{r['error'] / r['bead_estimate']:.2f}"])
    return table(["scene", "model", "strain error / L", "bead:N error", "bead:N estimate", "strain / estimate"], rows)


def t_strain_niche_cost(_=None):
    rows = []
    for label, d in load("strain_niche.json")["cost"].items():
        for r in d["rows"]:
            steps = thousands(r["steps"]) if not r.get("substeps") else f"{r['steps']} × {thousands(r['substeps'])}"
            rows.append([label, r["model"], r["solver"], f"{r['rtol']:g}", f"{r['error']:.1e}", steps,
                         f"{r['run_seconds']:.3g}", f"{r['stiffness_ratio']:.2g}"])
    return table(["scene", "model", "solver", "rtol", "error / L", "steps", "run [s] (median)", "stiffness ratio"],
                 rows)


MODEL_COLUMNS = ("dumbbell", "dumbbell:elastic", "bead:2", "bead:4", "bead:8", "bead:16", "bead:32", "bead:64")


def model_resolution_errors(data, part):
    rows = []
    for lab, sc in data[part]["scenes"].items():
        got = {r["model"]: r for r in sc["rows"] if "error" in r}
        cells = []
        for m in MODEL_COLUMNS:
            r = got.get(m)
            if r is None:
                cells.append("—")
            else:
                ratio = "" if r["estimate"] is None else f" ({r['estimate'] / r['error']:.2g})"
                cells.append(f"{r['error']:.1e}{ratio}")
        order = "—" if sc["observed_order"] is None else f"{sc['observed_order']:.2f}"
        rows.append([lab, order] + cells)
    return table(["scene", "order", "rigid", "elastic", "bead:2", "bead:4", "bead:8", "bead:16", "bead:32", "bead:64"],
                 rows)


def model_resolution_cost(data):
    rows = []
    for name, sc in data["cost"]["scenes"].items():
        for r in sc["rows"]:
            met = "" if r["error"] <= r["accuracy"] else " (**not met**: beyond the bead cap, warned)"
            rows.append([name, f"{r['accuracy']:g}", r["model"], r["solver"], f"{r['error']:.1e}{met}",
                         f"{r['run_seconds']:.3g} s"])
    return table(["scene", "accuracy", "model", "solver", "error", "run"], rows)


def model_resolution_held_out(data):
    rows = []
    for lab, sc in data["held_out"]["scenes"].items():
        for c in sc["choices"]:
            est = "declined" if c["estimate"] is None else f"{c['estimate']:.1e}"
            rows.append([lab, f"{c['accuracy']:g}", c["model"], est, f"{c['error']:.1e}",
                         "yes" if c["met"] else "**no**"])
    return table(["scene", "accuracy", "model", "estimate", "measured", "met"], rows)


def model_resolution_tables(data):
    """All model-resolution tables, for `experiments/model_resolution.py` to print after a run."""
    out = []
    for part in ("canonical", "calibration"):
        if part in data:
            out += [f"{part} scenes: measured end-body error (estimate ÷ measured)", model_resolution_errors(data, part)]
    if "cost" in data:
        out += ["model=\"auto\": what it picks, its error and run time", model_resolution_cost(data)]
    if "held_out" in data:
        out += ["held-out scenes", model_resolution_held_out(data)]
    return "\n\n".join(out)


# ------------------------------------------------------------------------------------------------ registry
SCENES = ("s4a_swing", "s4b_hang", "s1_stiff", "s1_soft", "s2_deploy", "s3_retrieve")
TAUT_SCENES = ("s2_taut", "s3_taut")  # no peers: the cheapest model + solver per total error only
TABLES = {
    "machines": t_machines,
    "work_precision_runs": t_work_precision_runs,
    "references": t_references,
    "moordyn_agreement": t_moordyn_agreement,
    "rk4_convergence": t_rk4_convergence,
    "floors": t_floors,
    "floor_steps_s1_stiff": lambda _=None: t_floor_steps(["s1_stiff"]),
    "floor_steps_s4": lambda _=None: t_floor_steps(["s4a_swing", "s4b_hang"]),
    "leapfrog_stability": t_leapfrog_stability,
    "leapfrog_convergence": t_leapfrog_convergence,
    **{f"scene_{n}": (lambda n: lambda data=None: t_scene(n, data))(n) for n in SCENES},
    **{f"models_{n}": (lambda n: lambda data=None: t_scene_models(n, data))(n) for n in SCENES + TAUT_SCENES},
    "deploy_reference": t_deploy_reference,
    "deploy_cheapest": t_deploy_cheapest,
    "ratios": t_ratios,
    "class_cheapest": t_class_cheapest,
    "fixed_step": t_fixed_step,
    "model_resolution_canonical": lambda _=None: model_resolution_errors(load("model_resolution.json"), "canonical"),
    "model_resolution_calibration": lambda _=None: model_resolution_errors(load("model_resolution.json"),
                                                                           "calibration"),
    "model_resolution_cost": lambda _=None: model_resolution_cost(load("model_resolution.json")),
    "model_resolution_held_out": lambda _=None: model_resolution_held_out(load("model_resolution.json")),
    "term_cost": t_term_cost,
    "term_cost_sweep": t_term_cost_sweep,
    "hermite_auto": t_hermite_auto,
    "compile_times": t_compile_times,
    "hermite_auto_choice": t_hermite_auto_choice,
    "hermite_solver_error": t_hermite_solver_error,
    "taut_auto": t_taut_auto,
    "taut_beads": t_taut_beads,
    "implicit_per_step": t_implicit_per_step,
    "newmark_per_step": t_newmark_per_step,
    "newmark_hermite_per_step": t_newmark_hermite_per_step,
    "auto_tolerance": t_auto_tolerance,
    "implicit_scenes": t_implicit_scenes,
    "hermite_solvers": t_hermite_solvers,
    "strain_solvers": t_strain_solvers,
    "strain_eval_costs": t_strain_eval_costs,
    "strain_auto": t_strain_auto,
    "strain_lumping": t_strain_lumping,
    "strain_niche_lumping": t_strain_niche_lumping,
    "strain_niche_cost": t_strain_niche_cost,
}


def render(text):
    """`text` with every marked region's content replaced by its table; raises on an unknown or unclosed name."""
    out, pos, seen = [], 0, []
    begin = "<!-- BEGIN table:"
    while True:
        i = text.find(begin, pos)
        if i < 0:
            out.append(text[pos:])
            break
        j = text.index("-->", i)
        name = text[i + len(begin):j].strip()
        end_tag = f"<!-- END table:{name} -->"
        k = text.find(end_tag, j)
        if k < 0:
            raise ValueError(f"table:{name} has no END marker")
        if name not in TABLES:
            raise ValueError(f"unknown table:{name} (known: {', '.join(TABLES)})")
        out.append(text[pos:j + 3] + "\n" + TABLES[name]().rstrip() + "\n")
        out.append(end_tag)
        pos = k + len(end_tag)
        seen.append(name)
    missing = [n for n in TABLES if n not in seen]
    return "".join(out), missing


# ------------------------------------------------------------------------------------------------ figures
def plot(scene_out, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 5.2))
    methods = {}
    for r in scene_out["runs"]:
        if r.get("run_seconds") is None or r.get("error") is None or not np.isfinite(r["error"]):
            continue
        key = f"{r['kind']}: {r['model']} {r['solver']}" if r["kind"] == "jtether" else f"{r['solver']} ({r['model']})"
        methods.setdefault(key, []).append(r)
    colours = plt.get_cmap("tab20").colors
    for ax, err_key, title in ((axes[0], "error", "solver error (vs same model converged)"),
                               (axes[1], "error_total", "total error (vs finest model)")):
        for i, (key, rows) in enumerate(sorted(methods.items())):
            rows = sorted(rows, key=lambda r: r["run_seconds"])
            x = [r["run_seconds"] for r in rows]
            y = [max(r[err_key], 1e-16) for r in rows]
            if key.startswith("jtether"):  # jtether's fixed-step rk4: diamonds, thicker
                style, lw = ("-D", 2.0) if rows[0]["solver"] == "rk4" else ("-o", 1.0)
            else:
                style, lw = ("--s" if "scipy" in rows[0]["kind"] else ":^"), 1.0
            ax.loglog(x, y, style, ms=4, lw=lw, color=colours[i % len(colours)], label=key)
        ax.set_xlabel("run time [s] (median, excluding compile)")
        ax.set_ylabel("|r_end − r_ref| / L at t1")
        ax.set_title(title, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    axes[1].legend(fontsize=6, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.suptitle(f"{scene_out['scene']}: {scene_out['title']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if docs/benchmark.md is not up to date")
    parser.add_argument("--figures", action="store_true", help="also redraw docs/figures/work_precision_*.png")
    parser.add_argument("--print", dest="name", help="print one table (one of: %(choices)s)", choices=list(TABLES))
    args = parser.parse_args()
    if args.name:
        print(TABLES[args.name]())
        return
    old = DOC.read_text()
    new, missing = render(old)
    if missing:
        print("tables not placed in the doc:", ", ".join(missing), file=sys.stderr)
    if args.check:
        if new != old:
            print(f"{DOC} is not up to date: run python experiments/make_docs.py", file=sys.stderr)
            sys.exit(1)
        print(f"{DOC} is up to date")
        return
    if new != old:
        DOC.write_text(new)
        print(f"rewrote {DOC}")
    else:
        print(f"{DOC} unchanged")
    if args.figures:
        FIGURES.mkdir(parents=True, exist_ok=True)
        for name, s in wp()["scenes"].items():
            plot(s, FIGURES / f"work_precision_{name}.png")
        print(f"redrew {len(wp()['scenes'])} figures in {FIGURES}")


if __name__ == "__main__":
    main()
