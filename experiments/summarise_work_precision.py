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


def label(r):
    if r is None:
        return "—"
    extra = f" {r['tol']:.0e}" if r.get("tol") else (f" h={r['h']:.3g}" if r.get("h") else
                                                     (f" dt={r['dt']:.3g}" if r.get("dt") else ""))
    return f"{r['solver']}{extra}: {r['run_seconds']:.3g} s"


def fmt_ratio(a, b):
    if a is None or b is None:
        return "—"
    return f"{b['run_seconds'] / a['run_seconds']:.2g}×"


def main():
    data = json.loads(Path(sys.argv[1] if len(sys.argv) > 1 else PATH).read_text())
    m = data["machine"]
    print(f"Machine: {m['cpu']}, {m['cores']} cores (shared), jax {m['jax']}, diffrax {m['diffrax']}, "
          f"scipy {m['scipy']}, MoorDyn {m.get('moordyn')}. Medians from one run ({data['started']}).\n")
    for name, s in data["scenes"].items():
        runs = s["runs"]
        print(f"### {name}: {s['title']}\n")
        peer_models = {r["model"] for r in runs if r["kind"] != "jtether"}
        if peer_models:
            model = sorted(peer_models)[0]
            print(f"Same model ({model}) for every method; error = |r_end − r_ref|/L at t1 against the converged "
                  f"{model}; a ratio > 1 means jtether is faster.\n")
            print("| error ≤ | jtether (best solver) | best scipy | jtether speed-up | RK4 fixed (XLA) | speed-up "
                  "| RK4 fixed (numpy) | MoorDyn (best scheme) | speed-up |")
            print("|---|---|---|---|---|---|---|---|---|")
            for target in TARGETS:
                jt_ = cheapest(runs, target, pred=lambda r: r["kind"] == "jtether" and r["model"] == model)
                sp = cheapest(runs, target, pred=lambda r: r["kind"] == "scipy")
                rk = cheapest(runs, target, pred=lambda r: r["solver"] == "rk4-fixed (XLA)")
                rkn = cheapest(runs, target, pred=lambda r: r["solver"] == "rk4-fixed (numpy)")
                md = cheapest(runs, target, pred=lambda r: r["kind"] == "moordyn")
                print(f"| {target:.0e} | {label(jt_)} | {label(sp)} | {fmt_ratio(jt_, sp)} | {label(rk)} | "
                      f"{fmt_ratio(jt_, rk)} | {label(rkn)} | {label(md)} | {fmt_ratio(jt_, md)} |")
            print()
        print("Cheapest jtether configuration per accuracy (total error: against the finest model, so a coarse "
              "model's discretisation error counts):\n")
        print("| total error ≤ | model + solver + tol | run [s] | compile [s] | steps (rej) |")
        print("|---|---|---|---|---|")
        for target in TARGETS:
            r = cheapest(runs, target, key="error_total", pred=lambda r: r["kind"] == "jtether")
            if r is None:
                print(f"| {target:.0e} | none reached | | | |")
            else:
                print(f"| {target:.0e} | {r['model']} {r['solver']} {r['tol']:.0e} | {r['run_seconds']:.3g} | "
                      f"{r['compile_seconds'] or 0:.3g} | {r['steps']} ({r['rejected']}) |")
        print()
        if "moordyn_rk4_largest_stable_dt" in s:
            dt = s["moordyn_rk4_largest_stable_dt"]
            md = [r for r in runs if r["solver"] == "moordyn-rk4" and abs(r["dt"] - dt) < 1e-15]
            if md and ok(md[0], "error"):
                e = md[0]["error"]
                jt_ = cheapest(runs, e, pred=lambda r: r["kind"] == "jtether")
                print(f"Floor (S4): MoorDyn RK4 at its largest stable dt = {dt:.4g} s reaches error {e:.2g} in "
                      f"{md[0]['run_seconds']:.3g} s; jtether's cheapest run at that error: {label(jt_)} "
                      f"({'met' if jt_ and jt_['run_seconds'] <= md[0]['run_seconds'] else 'missed'}).\n")
            agree = [r for r in runs if r["kind"] == "moordyn" and r.get("node_error_max") is not None]
            if agree:
                best = min(agree, key=lambda r: r["node_error_max"])
                print(f"MoorDyn–jtether agreement: max node distance / L = {best['node_error_max']:.2g} "
                      f"({best['solver']} dt = {best['dt']:.3g}).\n")
        if name == "s1_stiff":
            jt_ = cheapest(runs, 1e-6, pred=lambda r: r["kind"] == "jtether" and r["model"] == "bead:10")
            sp = cheapest(runs, 1e-6, pred=lambda r: r["kind"] == "scipy")
            rk = cheapest(runs, 1e-6, pred=lambda r: r["solver"] == "rk4-fixed (XLA)")
            rkn = [r for r in runs if r["solver"] == "rk4-fixed (numpy)"]
            print(f"Floor (S1-stiff, 1e-6): jtether {label(jt_)}; best scipy {label(sp)} → {fmt_ratio(jt_, sp)} "
                  f"(floor 10×); RK4 (XLA) {label(rk)} → {fmt_ratio(jt_, rk)}; RK4 numpy at its largest stable step"
                  f" {label(rkn[0]) if rkn else '—'} (error {rkn[0].get('error') if rkn else '—'}) (floor 100×).\n")


if __name__ == "__main__":
    main()
