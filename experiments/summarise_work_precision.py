"""Tables from experiments/results/work_precision.json: speed ratios at matched error, the issue-5 floors, and the
cheapest jtether model + solver at each accuracy per scene. Prints Markdown.

    python experiments/summarise_work_precision.py [path.json]
"""

import json
import math
import sys
from pathlib import Path

PATH = Path(__file__).resolve().parent / "results" / "work_precision.json"
TARGETS = [1e-2, 1e-4, 1e-6, 1e-8]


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


def main():
    data = json.loads(Path(sys.argv[1] if len(sys.argv) > 1 else PATH).read_text())
    m = data["machine"]
    print(f"Machine: {m['cpu']}, {m['cores']} cores (shared), jax {m['jax']}, diffrax {m['diffrax']}, "
          f"scipy {m['scipy']}, MoorDyn {m.get('moordyn')}. Medians from one run ({data['started']}).\n")
    previous = data.get("previous_invocations") or []
    if previous:  # a partial rerun: say which invocation measured each scene
        earlier = previous[-1]
        fresh = [n for n, s in data["scenes"].items() if s.get("started")]
        kept = [n for n in data["scenes"] if n not in fresh]
        print(f"Scenes {', '.join(kept)} from the run started {earlier['started']} ({earlier['wall_seconds']:.0f} s "
              f"wall); {', '.join(fresh)} from the rerun started {data['started']} ({data['wall_seconds']:.0f} s "
              "wall).\n")
    for name, s in data["scenes"].items():
        runs = s["runs"]
        print(f"#### {name}: {s['title']}\n")
        for rs in s.get("rescorings", []):
            print(f"Errors re-scored {rs['when']} by `{rs['script']}` against {rs['reference']} (cross-check "
                  f"{rs['check']}: {rs['error_estimate']:.2g} of L; the reference before, "
                  f"{rs['old_reference']['description']}, is {rs['old_reference_vs_new']:.2g} of L from it); run "
                  "times as measured in the run.\n")
        peer_models = {r["model"] for r in runs if r["kind"] != "jtether"}
        if peer_models:
            model = sorted(peer_models)[0]
            print(f"Same model ({model}) for every method; error = |r_end − r_ref|/L at t1 against the converged "
                  f"{model}; a ratio > 1 means jtether is faster.\n")
            print("\"jtether\" is its cheapest run of any solver (adaptive or `rk4`, jt.SubsteppedRK4), "
                  "\"adaptive\" its cheapest adaptive run; every speed-up is (peer time)/(jtether time).\n")
            print("| error ≤ | jtether (best) | jtether adaptive | best scipy | speed-up | RK4 fixed (XLA) | speed-up "
                  "| RK4 fixed (numpy) | speed-up | MoorDyn (best scheme) | speed-up |")
            print("|---|---|---|---|---|---|---|---|---|---|---|")
            for target in TARGETS:
                jt_ = cheapest(runs, target, pred=lambda r: r["kind"] == "jtether" and r["model"] == model)
                ad = cheapest(runs, target, pred=lambda r: r["kind"] == "jtether" and r["model"] == model
                              and r["solver"] != "rk4")
                sp = cheapest(runs, target, pred=lambda r: r["kind"] == "scipy")
                rk = cheapest(runs, target, pred=lambda r: r["solver"] == "rk4-fixed (XLA)")
                rkn = cheapest(runs, target, pred=lambda r: r["solver"] == "rk4-fixed (numpy)")
                md = cheapest(runs, target, pred=lambda r: r["kind"] == "moordyn")
                print(f"| {target:.0e} | {label(jt_)} | {label(ad)} | {label(sp)} | {fmt_ratio(jt_, sp)} | "
                      f"{label(rk)} | {fmt_ratio(jt_, rk)} | {label(rkn)} | {fmt_ratio(jt_, rkn)} | {label(md)} | "
                      f"{fmt_ratio(jt_, md)} |")
            print()
            timeouts = [r for r in runs if r["kind"] == "scipy" and r.get("run_seconds") is None]
            if timeouts:
                print("scipy runs stopped at their time cap: " + ", ".join(
                    f"{r['solver']} {r['tol']:.0e}" for r in timeouts) + ".\n")
        print("Cheapest jtether configuration per accuracy (total error: against the finest model, so a coarse "
              "model's discretisation error counts):\n")
        print("| total error ≤ | model + solver + tol | run [s] | compile [s] | steps (rej) |")
        print("|---|---|---|---|---|")
        for target in TARGETS:
            r = cheapest(runs, target, key="error_total", pred=lambda r: r["kind"] == "jtether")
            if r is None:
                print(f"| {target:.0e} | none reached | | | |")
            else:
                steps = (f"1 × {r['substeps']} substeps" if r.get("substeps") else
                         f"{r['steps']} ({r['rejected']})")
                print(f"| {target:.0e} | {r['model']} {r['solver']} {setting(r)} | {r['run_seconds']:.3g} | "
                      f"{r['compile_seconds'] or 0:.3g} | {steps} |")
        print()
        if "moordyn_rk4_largest_stable_dt" in s:
            dt = s["moordyn_rk4_largest_stable_dt"]
            md = [r for r in runs if r["solver"] == "moordyn-rk4" and abs(r["dt"] - dt) < 1e-15]
            if md and ok(md[0], "error"):
                e = md[0]["error"]
                jt_ = cheapest(runs, e, pred=lambda r: r["kind"] == "jtether" and r["model"] == md[0]["model"])
                print(f"Floor (S4): MoorDyn RK4 at its largest stable dt = {dt:.4g} s reaches error {e:.2g} in "
                      f"{md[0]['run_seconds']:.3g} s; jtether's cheapest {md[0]['model']} run at that error: "
                      f"{label(jt_)} (error {jt_['error']:.2g}) → {fmt_ratio(jt_, md[0])} "
                      f"({'met' if jt_ and jt_['run_seconds'] <= md[0]['run_seconds'] else 'missed'}).\n")
            agree = [r for r in runs if r["kind"] == "moordyn" and r.get("node_error_max") is not None]
            if agree:
                best = min(agree, key=lambda r: r["node_error_max"])
                print(f"MoorDyn–jtether agreement: max node distance / L = {best['node_error_max']:.2g} "
                      f"({best['solver']} dt = {best['dt']:.3g}).\n")
        if name == "s1_stiff":
            for line in floors_s1(runs):
                print(line)
            print()
    print_class_table(data)
    print_ratio_table(data)


def floors_s1(runs):
    jt_ = cheapest(runs, 1e-6, pred=lambda r: r["kind"] == "jtether" and r["model"] == "bead:10")
    ad = cheapest(runs, 1e-6, pred=lambda r: r["kind"] == "jtether" and r["model"] == "bead:10" and
                  r["solver"] != "rk4")
    sp = cheapest(runs, 1e-6, pred=lambda r: r["kind"] == "scipy")
    rk = cheapest(runs, 1e-6, pred=lambda r: r["solver"] == "rk4-fixed (XLA)")
    rkn = cheapest(runs, 1e-6, pred=lambda r: r["solver"] == "rk4-fixed (numpy)")
    out = [f"Floor (S1-stiff, 1e-6, bead:10): jtether {label(jt_)} (error {jt_['error']:.2g}); best scipy "
           f"{label(sp)} → **{fmt_ratio(jt_, sp)}** (floor 10×: {verdict(jt_, sp, 10)}); numpy RK4 {label(rkn)} → "
           f"**{fmt_ratio(jt_, rkn)}** (floor 100×: {verdict(jt_, rkn, 100)}); RK4 (XLA) {label(rk)} → "
           f"{fmt_ratio(jt_, rk)}; jtether adaptive {label(ad)} → {fmt_ratio(ad, sp)} against scipy."]
    if rkn is None:
        stable = [r for r in runs if r["solver"] == "rk4-fixed (numpy)"]
        out.append("No numpy RK4 run reached 1e-6: " + ", ".join(
            f"{label(r)} error {r['error']:.2g}" for r in stable) + ".")
    return out


def verdict(a, b, floor):
    if a is None or b is None:
        return "not measured"
    return "met" if b["run_seconds"] / a["run_seconds"] >= floor else "missed"


CLASSES = [("ground tests, fixed length (S4a, S4b)", ["s4a_swing", "s4b_hang"]),
           ("orbit, fixed length (S1-soft, S1-stiff)", ["s1_soft", "s1_stiff"]),
           ("orbit, deployment and retrieval (S2, S3)", ["s2_deploy", "s3_retrieve"])]
CLASS_TARGETS = [1e-3, 1e-6, 1e-9]


def print_class_table(data):
    """Per scene class: the jtether model + solver that reaches each total error (against the scene's finest
    model) on every scene of the class at the least summed run time; its setting and run time per scene."""
    print("#### Cheapest jtether model + solver per scene class\n")
    print("Total end-body error |r_end − r_ref|/L at t1 against the finest model of each scene; the model + solver "
          "whose cheapest qualifying run per scene has the least summed run time over the class (tolerance or "
          "substeps may differ per scene); the runner-up beside it.\n")
    print("| scene class | total error ≤ | cheapest model + solver | per scene: setting, run [s] | runner-up |")
    print("|---|---|---|---|---|")
    for title, names in CLASSES:
        names = [n for n in names if n in data["scenes"]]
        if not names:
            continue
        pairs = {(r["model"], r["solver"]) for n in names for r in data["scenes"][n]["runs"] if r["kind"] == "jtether"}
        for target in CLASS_TARGETS:
            ranked = []
            for model, solver in pairs:
                best = [cheapest(data["scenes"][n]["runs"], target, key="error_total",
                                 pred=lambda r: r["kind"] == "jtether" and r["model"] == model and r["solver"] == solver)
                        for n in names]
                if all(b is not None for b in best):
                    ranked.append((sum(b["run_seconds"] for b in best), model, solver, best))
            ranked.sort(key=lambda x: x[0])
            if not ranked:
                print(f"| {title} | {target:.0e} | none reaches it on every scene | | |")
                continue
            _, model, solver, best = ranked[0]
            per = "; ".join(f"{n}: {setting(b)}, {b['run_seconds']:.3g}" for n, b in zip(names, best))
            second = f"{ranked[1][1]} {ranked[1][2]} ({ranked[1][0]:.3g} s summed)" if len(ranked) > 1 else "—"
            print(f"| {title} | {target:.0e} | **{model} {solver}** | {per} | {second} |")
    print()


def print_ratio_table(data):
    """Speed ratios at matched error (same model, error against its converged run): peer time / jtether time."""
    print("#### Speed ratios at matched error (same model for every method; > 1: jtether faster)\n")
    print("| scene | model | error ≤ | jtether (best) | vs best scipy | vs numpy RK4 | vs XLA RK4 | vs MoorDyn |")
    print("|---|---|---|---|---|---|---|---|")
    for name, s in data["scenes"].items():
        runs = s["runs"]
        peer_models = sorted({r["model"] for r in runs if r["kind"] != "jtether"})
        if not peer_models:
            continue
        model = peer_models[0]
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
            print(f"| {name} | {model} | {target:.0e} | {label(jt_)} | " + " | ".join(cells) + " |")
    print()


if __name__ == "__main__":
    main()
