"""Model (lumping) error against resolution: the data behind `jt.default_model` and its check on held-out scenes.

Three parts, each a list of scenes on which the rigid and elastic dumbbells and bead:N (N = 2 … N_max) run with
the solver's error far below the model's (fixed length: `rk4` at rtol 1e-11, its step then set by the slow
motion's phase error, ~1e-10; variable length: Dopri8 at 1e-11). The continuum answer is the Richardson
extrapolation of the two finest chains (order 2 at fixed length, where the observed order is 2.00; order 1
under a changing length, the conservative choice, since insertions make the chain first order at best), and
each model's end-body error at t1 is measured against it as a fraction of the longest deployed length:

- `canonical`: the benchmark scenes S1–S4 (examples/scenes);
- `calibration`: variants of S1-soft, S4a and S4b (amplitude, duration, mass ratio, initial strain, release
  angle), to which the constants of jtether/_default_model.py were fitted;
- `held_out`: four scenes used in no fit; for each accuracy asked, the model `jt.default_model` picks, its
  estimate and its measured error (the rule's claim: measured ≤ accuracy);
- `cost`: on the canonical scenes, what `simulate(model="auto", accuracy=a)` picks with the automatic solver,
  its measured error and its run time (needs `canonical`).

    PYTHONPATH=. python experiments/model_resolution.py [--parts canonical,calibration,held_out,cost] [--table]

Writes experiments/results/model_resolution.json atomically, part by part, and prints the tables (`--table`:
only prints them, from the JSON).
"""

import argparse
import json
import math
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import equinox as eqx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import jtether as jt  # noqa: E402
from experiments.work_precision import machine_info  # noqa: E402

SCENES = ROOT / "examples" / "scenes"
RESULTS = ROOT / "experiments" / "results"
ACCURACIES = [1e-3, 1e-4, 1e-5, 1e-6]


def log(*a):
    print(time.strftime("%H:%M:%S"), *a, flush=True)


def run(scene, model, t1):
    variable = scene.variable_length
    solver, tol = ("dopri8", 1e-11) if variable or model.startswith("dumbbell") else ("rk4", 1e-11)
    start = time.perf_counter()
    tr = jt.simulate(scene, model, t1=t1, n_saves=2, solver=solver, rtol=tol, atol=tol, max_steps=4_000_000)
    return dict(model=model, solver=solver, tol=tol, end=np.asarray(tr.end_position[-1]).tolist(),
                length=float(tr.length[-1]), wall_seconds=time.perf_counter() - start,
                run_seconds=tr.stats["run_seconds"], min_tension=float(np.min(np.asarray(tr.tensions))))


def measure(label, scene, t1, ns, extra=()):
    """Rows for the dumbbells, bead:N for N in `ns` and the specs in `extra`, with errors against the
    extrapolation of the two finest chains."""
    variable = scene.variable_length
    rows = []
    for m in ["dumbbell", "dumbbell:elastic"] + [f"bead:{n}" for n in ns] + [m for m in extra]:
        if any(r["model"] == m for r in rows):
            continue
        try:
            rows.append(run(scene, m, t1))
        except ValueError as e:  # a model the scene refuses (e.g. the rigid dumbbell with an initial strain)
            rows.append(dict(model=m, refused=str(e).splitlines()[0][:300]))
    x = {int(r["model"].split(":")[1]): np.asarray(r["end"]) for r in rows if r["model"].startswith("bead:")
         and "end" in r}
    scale = float(scene.deployer.length_range(float(scene.tether.length))[1]) if variable else float(
        scene.tether.length)
    p = 1 if variable else 2
    n1, n2 = ns[-2], ns[-1]
    x_inf = x[n2] + (x[n2] - x[n1]) / (2**p - 1)
    d1, d2 = np.linalg.norm(x[ns[-2]] - x[ns[-3]]), np.linalg.norm(x[n2] - x[n1])
    order = float(math.log2(d1 / d2)) if d2 > 0 else None
    for r in rows:
        if "end" in r:
            r["error"] = float(np.linalg.norm(np.asarray(r["end"]) - x_inf) / scale)
            try:
                r["estimate"] = jt.model_error_estimate(scene, r["model"], t1)
            except ValueError as e:
                r["estimate"], r["no_estimate"] = None, str(e)[:200]
    out = dict(label=label, t1=t1, rows=rows, extrapolated_end=x_inf.tolist(), error_scale=scale,
               extrapolation=f"Richardson, order {p}, from bead:{n1} and bead:{n2}", observed_order=order,
               slack_reason=jt.slack_reason(scene), mass_ratio=float(scene.tether.density * scale /
                                                                      scene.end_body.mass))
    log(f"{label}: observed order {order and round(order, 2)}; slack: {out['slack_reason']}")
    for r in rows:
        if "error" in r:
            est = "—" if r["estimate"] is None else f"{r['estimate']:.2e} ({r['estimate'] / r['error']:.2f}×)"
            log(f"    {r['model']:<18} error {r['error']:.2e}  estimate {est}  run {r['run_seconds']:.3f} s")
    return out


def canonical():
    sizes = {"s1_soft": 64, "s1_stiff": 32, "s4b_hang": 64, "s4a_swing": 64, "s2_deploy": 32, "s3_retrieve": 32}
    out = {}
    for name, n_max in sizes.items():
        sf = jt.load_scene(SCENES / f"{name}.toml")
        ns = [n for n in (2, 4, 8, 16, 32, 64) if n <= n_max]
        out[name] = measure(sf.name, sf.scene, float(sf.run.t1), ns)
    return out


def calibration_cases():
    """(label, scene, t1, bead counts) of the calibration part: variants of S1-soft, S4a and S4b."""
    s1 = jt.load_scene(SCENES / "s1_soft.toml")
    sa, sb = jt.load_scene(SCENES / "s4a_swing.toml").scene, jt.load_scene(SCENES / "s4b_hang.toml").scene
    orbit, t_orbit = s1.scene, float(s1.run.t1)
    initial = lambda s, ic: eqx.tree_at(lambda x: x.initial, s, ic)  # noqa: E731
    density = lambda s, rho: eqx.tree_at(lambda x: x.tether.density, s, np.float64(rho))  # noqa: E731
    cases = [(f"S1-soft, theta0 = {d} deg", initial(orbit, jt.Equilibrium(theta=math.radians(d))), t_orbit)
             for d in (0.0, 2.0, 30.0)]
    cases += [(f"S1-soft, {k} orbits", orbit, t_orbit * k) for k in (0.5, 3.0)]
    cases += [("S1-soft, density 5e-5 (mu 0.04)", density(orbit, 5e-5), t_orbit)]
    ground = (16, 32, 64)
    cases += [("S4a, released at 45 deg", initial(sa, jt.StraightLine(direction=(math.sqrt(0.5), 0, math.sqrt(0.5)))),
               5.0), ("S4a, t1 = 2.5 s", sa, 2.5), ("S4a, density 0.01 (mu 0.1)", density(sa, 0.01), 5.0),
              ("S4b, zero initial strain", initial(sb, jt.StraightLine(direction=(0, 0, 1.0))), 5.0),
              ("S4b, t1 = 10 s", sb, 10.0), ("S4b, density 0.01 (mu 0.1)", density(sb, 0.01), 5.0),
              ("S4b geometry, equilibrium start at 20 deg", initial(sb, jt.Equilibrium(theta=math.radians(20))), 5.0),
              ("S4b geometry, equilibrium start at 60 deg", initial(sb, jt.Equilibrium(theta=math.radians(60))), 5.0)]
    return [(label, scene, t1, (4, 8, 16) if scene is orbit or "S1" in label else ground) for label, scene, t1 in cases]


def calibration():
    return {label: measure(label, scene, t1, ns) for label, scene, t1, ns in calibration_cases()}


def held_out_scenes():
    """Scenes used in no fit: other lengths, mass ratios, stiffnesses, damping laws, out-of-plane motion."""
    orbit = jt.Scene(field=jt.HillFrame.from_altitude(800e3),
                     tether=jt.Tether(length=5000.0, density=2e-3, EA=5e4, law=jt.KelvinVoigt(alpha=0.2)),
                     end_body=jt.EndBody(mass=10.0),
                     initial=jt.Equilibrium(theta=math.radians(20.0), phi=math.radians(10.0)))
    ground = jt.Scene(field=jt.UniformGravity(),
                      tether=jt.Tether(length=50.0, density=0.05, EA=2e4, law=jt.Dashpot(alpha=2e-3)),
                      end_body=jt.EndBody(mass=5.0), initial=jt.Equilibrium(theta=math.radians(40.0)))
    hanging = jt.Scene(field=jt.UniformGravity(),
                       tether=jt.Tether(length=30.0, density=0.2, EA=3e4, law=jt.KelvinVoigt(alpha=0.01)),
                       end_body=jt.EndBody(mass=15.0), initial=jt.StraightLine(direction=(0, 0, 1.0), strain=4e-3))
    # The first H3 (kept as H4): its over-stretched start recoils through zero strain. The rule, as first fitted,
    # called it taut and missed 1e-4–1e-6 by 4–15×; it now declines it (slack_reason), so a new H3 took its place.
    recoil = jt.Scene(field=jt.UniformGravity(),
                      tether=jt.Tether(length=200.0, density=0.02, EA=5e5, law=jt.KelvinVoigt(alpha=5e-3)),
                      end_body=jt.EndBody(mass=20.0), initial=jt.StraightLine(direction=(0, 0, 1.0), strain=2e-3))
    period = 2 * math.pi / float(orbit.field.mean_motion)
    return [("H1: 5 km at 800 km, mu 1, theta0 20 deg and phi0 10 deg, 2 orbits", orbit, 2 * period),
            ("H2: 50 m on the ground, mu 0.5, dashpot, equilibrium start at 40 deg, 6 s", ground, 6.0),
            ("H3: 30 m hanging, mu 0.4, Kelvin-Voigt, started straight at 4e-3 strain (static 5.9e-3), 4 s",
             hanging, 4.0),
            ("H4: 200 m hanging, mu 0.2, started straight at 2e-3 strain (static 4.3e-4): recoils", recoil, 8.0)]


def held_out():
    out = {}
    for label, scene, t1 in held_out_scenes():
        picks = {}
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for accuracy in ACCURACIES:
                picks[accuracy] = jt.default_model(scene, t1, accuracy).spec
        beads = sorted({int(m.split(":")[1]) for m in picks.values() if m.startswith("bead:")})
        n_max = max([16] + [2 * n for n in beads])
        ns = [n for n in (2, 4, 8, 16, 32, 64, 128) if n <= max(n_max, 16)]
        res = measure(label, scene, t1, ns, extra=picks.values())
        rows = {r["model"]: r for r in res["rows"]}
        res["choices"] = [dict(accuracy=a, model=m, estimate=rows[m].get("estimate"), error=rows[m].get("error"),
                               run_seconds=rows[m].get("run_seconds"), met=rows[m].get("error", math.inf) <= a)
                          for a, m in picks.items()]
        res["warnings"] = [str(w.message) for w in caught]
        for c in res["choices"]:
            est = "none (declined)" if c["estimate"] is None else f"{c['estimate']:.2e}"
            log(f"    accuracy {c['accuracy']:g}: {c['model']}, estimate {est}, measured {c['error']:.2e} "
                f"{'met' if c['met'] else 'MISSED'}")
        out[label] = res
    return out


def cost(data):
    """On the canonical scenes, what `simulate(model="auto", accuracy=a)` costs and delivers, with the solver
    also automatic at rtol = min(1e-8, a/100) (so the solver's share of the error is small): run time (median of
    3 after a warm-up; 1 run where a run takes over 3 s) and the end-body error against the canonical part's
    extrapolated continuum."""
    out = {}
    for name in ("s1_soft", "s1_stiff", "s4b_hang", "s4a_swing", "s2_deploy", "s3_retrieve"):
        sf = jt.load_scene(SCENES / f"{name}.toml")
        ref = data["canonical"]["scenes"][name]
        scene, t1 = sf.scene, float(sf.run.t1)
        rows = []
        for accuracy in (1e-3, 1e-4, 1e-6):
            rtol = min(1e-8, accuracy / 100)
            kw = dict(t1=t1, n_saves=2, accuracy=accuracy, rtol=rtol, atol=rtol, max_steps=4_000_000)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                tr = jt.simulate(scene, **kw)
            times = [tr.stats["run_seconds"]]
            for _ in range(3 if times[0] < 3.0 else 0):
                times.append(jt.simulate(scene, **kw).stats["run_seconds"])
            error = float(np.linalg.norm(np.asarray(tr.end_position[-1]) - np.asarray(ref["extrapolated_end"]))
                          / ref["error_scale"])
            rows.append(dict(accuracy=accuracy, rtol=rtol, model=tr.settings["model"], solver=tr.settings["solver"],
                             estimate=tr.settings["model_error_estimate"], error=error,
                             run_seconds=float(np.median(times[1:] if len(times) > 1 else times)),
                             compile_seconds=tr.stats["compile_seconds"], warnings=[str(w.message) for w in caught]))
            log(f"  {name} accuracy {accuracy:g}: {rows[-1]['model']} {rows[-1]['solver']} rtol {rtol:g}: error "
                f"{error:.2e}, {rows[-1]['run_seconds']:.3g} s")
        out[name] = dict(title=sf.name, rows=rows)
    return out


def write_json_atomic(path, data):
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=1)
    os.replace(tmp, path)


def tables(data):
    """The tables of docs/benchmark.md, "The default model" (rendered by experiments/make_docs.py)."""
    from experiments.make_docs import model_resolution_tables

    return model_resolution_tables(data)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--parts", default="canonical,calibration,held_out,cost")
    p.add_argument("--table", action="store_true", help="only print the tables, from the JSON as it is")
    a = p.parse_args()
    path = RESULTS / "model_resolution.json"
    data = json.loads(path.read_text()) if path.exists() else {}
    if a.table:
        print(tables(data))
        return
    data.update(description=__doc__.split("\n\n")[0], machine=machine_info(), jtether=jt.__version__)
    for part in a.parts.split(","):
        started = time.perf_counter()
        data[part] = dict(scenes=cost(data) if part == "cost" else globals()[part](), wall_seconds=None,
                          finished=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))
        data[part]["wall_seconds"] = time.perf_counter() - started
        write_json_atomic(path, data)
    print(tables(data))


if __name__ == "__main__":
    main()
