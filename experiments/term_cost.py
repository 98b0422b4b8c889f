"""What each physics term costs in the bead model's vector field, to check that a term a scene leaves out costs
nothing: the field (free space, uniform gravity, Hill/Clohessy–Wiltshire), the tension law (Hooke, Kelvin–Voigt,
dashpot, smoothed), a free platform, a force on the end body (a saturated feedback law) and its aerodynamic drag, and the loads along
the tether (its drag, the electrodynamic force of a current in an aligned or a tilted dipole), and an eccentric
reference orbit, with and without J2.

For each variant of one bead:20 scene: the number of equations in the vector field's jaxpr (what is traced: a term
left out should add none) and the time per evaluation, from a compiled `lax.fori_loop` of `--evaluations` calls
that feeds each result back into the state and advances the time (so XLA cannot hoist the work), median of
`--repeats`.

With `--sweep`: the circular Hill scene, the eccentric one with the end body's drag, and that with J2 too, at
bead:5, 20, 80 and 320, and in a Tsit5 solve of bead:20 (issue 16: a scene with drag, J2 and an eccentric orbit at
most 1.5× the same scene without them).

Run:  python experiments/term_cost.py [--sweep]      Writes results/term_cost.json.
"""

import argparse
import json
import math
import statistics
import time
from pathlib import Path

import equinox as eqx
import jax

import jtether as jt

from results_io import write_json_atomic

RESULTS = Path(__file__).parent / "results"
OMEGA = float(jt.HillFrame.from_altitude(400e3).mean_motion)


def variants():
    base = dict(tether=jt.Tether(1000.0, 1e-3, 1e5, jt.Hooke()), end_body=jt.EndBody(10.0),
                initial=jt.StraightLine(direction=(0.0, 0.0, 1.0), strain=1e-4))
    fields = {"free space": jt.FreeSpace(), "uniform gravity": jt.UniformGravity(9.81), "hill": jt.HillFrame(OMEGA)}
    laws = {"hooke": jt.Hooke(), "kelvin_voigt": jt.KelvinVoigt(0.1), "dashpot": jt.Dashpot(0.1),
            "smoothed": jt.Smoothed(0.1, 1e-5, 1e-3)}
    out = {}
    for field_name, field in fields.items():
        out[f"{field_name}, hooke, fixed platform"] = jt.Scene(field=field, **base)
    for law_name, law in laws.items():
        tether = jt.Tether(1000.0, 1e-3, 1e5, law)
        out[f"hill, {law_name}, fixed platform"] = jt.Scene(field=fields["hill"], **{**base, "tether": tether})
    out["hill, hooke, free platform"] = jt.Scene(field=fields["hill"], platform=jt.Platform(False, 1000.0), **base)
    thrust = jt.Saturated(jt.LinearFeedback(1e-4, 0.02), 0.05)
    air = jt.ExponentialAtmosphere(5e-11, 5e4)
    out["hill, hooke, end-body thrust"] = jt.Scene(field=fields["hill"], **{**base, "end_body": jt.EndBody(10.0, thrust)})
    out["hill, hooke, end-body drag"] = jt.Scene(field=fields["hill"], atmosphere=air,
                                                 **{**base, "end_body": jt.EndBody(10.0, drag_area=2.0)})
    out["hill, hooke, thrust and drag"] = jt.Scene(field=fields["hill"], atmosphere=air,
                                                   **{**base, "end_body": jt.EndBody(10.0, thrust, drag_area=2.0)})
    out["hill, hooke, tether drag"] = jt.Scene(
        field=fields["hill"], atmosphere=air, **{**base, "tether": jt.Tether(1000.0, 1e-3, 1e5, drag_diameter=0.02)})
    conducting = jt.Tether(1000.0, 1e-3, 1e5, current=2.0)
    out["hill, hooke, current, aligned dipole"] = jt.Scene(field=fields["hill"], magnetic_field=jt.MagneticDipole(),
                                                           **{**base, "tether": conducting})
    eccentric = jt.HillFrame(OMEGA, eccentricity=0.02, true_anomaly=1.0)
    out["hill e = 0.02, hooke, fixed platform"] = jt.Scene(field=eccentric, **base)
    out["hill e = 0.02, hooke, end-body drag"] = jt.Scene(field=eccentric, atmosphere=air,
                                                          **{**base, "end_body": jt.EndBody(10.0, drag_area=2.0)})
    # J2 frames are tabulated over a span (what the engine does at the start of a solve): the loop's 20 s.
    j2 = jt.HillFrame(OMEGA, eccentricity=0.02, true_anomaly=1.0, inclination=0.9, j2=True)
    j2 = j2.over(0.0, 100.0, j2.span_size(0.0, 100.0))
    out["hill e = 0.02 + J2, hooke, fixed platform"] = jt.Scene(field=j2, **base)
    out["hill e = 0.02 + J2, hooke, end-body drag"] = jt.Scene(field=j2, atmosphere=air,
                                                               **{**base, "end_body": jt.EndBody(10.0, drag_area=2.0)})
    tilted = jt.MagneticDipole(inclination=0.9, tilt=0.17)
    out["hill, hooke, current, tilted dipole"] = jt.Scene(field=fields["hill"], magnetic_field=tilted,
                                                          **{**base, "tether": conducting})
    return out


def measure(scene, n, evaluations, repeats):
    model = jt.Bead(n)
    y0 = model.initial_state(scene)
    equations = len(jax.make_jaxpr(lambda y: model.vector_field(0.0, y, scene))(y0).jaxpr.eqns)

    @jax.jit
    def loop(y):
        # y ← y + 1e-12·f(t_i, y) at t_i = i ms: each evaluation depends on the last, and on its own time (what
        # depends on time alone cannot be hoisted out of the loop).
        def body(i, y):
            t = 1e-3 * i
            return jax.tree_util.tree_map(lambda a, b: a + 1e-12 * b, y, model.vector_field(t, y, scene))

        return jax.lax.fori_loop(0, evaluations, body, y)

    jax.block_until_ready(loop(y0))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(loop(y0))
        times.append((time.perf_counter() - start) / evaluations)
    return equations, statistics.median(times), times


# Issue 16's speed item: a scene with drag, J2 and an eccentric orbit against the same scene without them, at several
# bead counts (the frame's work is per evaluation, the chain's per node) and in a solve (what a user waits for).
SWEEP = ("hill, hooke, fixed platform", "hill e = 0.02, hooke, end-body drag", "hill e = 0.02 + J2, hooke, end-body drag")
SWEEP_BEADS = (5, 20, 80, 320)


def measure_solve(scene, n, t1, repeats):
    """Median run time [s] of bead:`n` over [0, `t1`] under Tsit5 at rtol = atol = 1e-8 (compiled once), and its
    steps."""
    runs = [jt.simulate(scene, jt.Bead(n), t1=t1, n_saves=11, solver="tsit5", rtol=1e-8, atol=1e-8)
            for _ in range(repeats + 1)]
    return statistics.median(r.stats["run_seconds"] for r in runs[1:]), int(runs[-1].stats["num_steps"])


def sweep(evaluations, repeats):
    scenes = variants()
    rows = []
    for n in SWEEP_BEADS:
        for name in SWEEP:
            equations, seconds, _ = measure(scenes[name], n, max(1000, evaluations * 20 // n), repeats)
            rows.append(dict(variant=name, beads=n, jaxpr_equations=equations, microseconds_per_evaluation=seconds * 1e6))
            print(f"bead:{n:<4d} {name:42s} {seconds * 1e6:8.3f} µs/evaluation", flush=True)
    solves = []
    for name in SWEEP:
        # A tenth of an orbit of the 1 km line librating 5° from its static equilibrium (the loop's straight start
        # at 1e-4 strain sits at the tension-only law's kink): Tsit5's steps are its stability limit.
        scene = eqx.tree_at(lambda s: s.initial, scenes[name], jt.Equilibrium(theta=math.radians(5.0)))
        seconds, steps = measure_solve(scene, 20, 0.1 * 2 * math.pi / OMEGA, repeats)
        solves.append(dict(variant=name, beads=20, solver="tsit5", rtol=1e-8, run_seconds=seconds, steps=steps,
                           microseconds_per_step=seconds / steps * 1e6))
        print(f"bead:20 tsit5 {name:42s} {seconds:.3g} s, {steps} steps, {seconds / steps * 1e6:.2f} µs/step",
              flush=True)
    return rows, solves


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluations", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--sweep", action="store_true", help="only the bead-count and solve sweep (issue 16's speed "
                        "item); added to results/term_cost.json")
    args = parser.parse_args()
    if args.sweep:
        out = json.loads((RESULTS / "term_cost.json").read_text())
        rows, solves = sweep(args.evaluations, args.repeats)
        out.update(sweep=rows, sweep_solves=solves,
                   sweep_note=f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, one run on the shared 2-core "
                              "machine; evaluations per loop 20 000 × 20/N (at least 1 000), medians of --repeats")
        write_json_atomic(RESULTS / "term_cost.json", out)
        print("wrote", RESULTS / "term_cost.json")
        return
    rows = []
    for name, scene in variants().items():
        equations, seconds, times = measure(scene, 20, args.evaluations, args.repeats)
        rows.append(dict(variant=name, jaxpr_equations=equations, microseconds_per_evaluation=seconds * 1e6,
                         all_microseconds=[t * 1e6 for t in times]))
        print(f"{name:38s} {equations:5d} equations  {seconds * 1e6:7.3f} µs/evaluation", flush=True)
    out = dict(description=__doc__.split("\n\n")[0], model="bead:20", evaluations=args.evaluations,
               repeats=args.repeats, note="medians of one run on a shared 2-core machine", rows=rows)
    write_json_atomic(RESULTS / "term_cost.json", out)
    print("wrote", RESULTS / "term_cost.json")


if __name__ == "__main__":
    main()
