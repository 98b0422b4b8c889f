"""The floors of issue 5: the one definition, used by the benchmark that measures them (`python -m experiments.bench
floors`) and by the generator of docs/benchmark.md (`python experiments/make_docs.py`). Plain Python, no jax.

A floor says: on `scene`, with the same `model` on both sides and at end-body error ≤ `error` (|r_end − r_ref|/L
at t1; "peer" means: the error the peer reaches at its own setting), jtether is at least `factor` times faster
than the peer. `benchmark_peer` picks the peer's rows in results/work_precision.json; `interleaved` names the
peer's entries in results/floor_check.json, whose rounds time jtether and the peer back to back.
"""

FLOORS = [
    dict(id="s1_stiff_scipy", scenes=("s1_stiff",), model="bead:10", error=1e-6, factor=10,
         statement="S1-stiff, end-body error ≤ 1e-6: jtether ≥ 10× faster than the best scipy method",
         benchmark_peer="best scipy", interleaved=("scipy Radau 1e-6",)),
    dict(id="s1_stiff_numpy_rk4", scenes=("s1_stiff",), model="bead:10", error=1e-6, factor=100,
         statement="S1-stiff, end-body error ≤ 1e-6: jtether ≥ 100× faster than a numpy fixed-step RK4",
         benchmark_peer="numpy RK4",
         interleaved=("numpy RK4 at jtether's substep", "numpy RK4 at h_stable/2")),
    dict(id="s4_moordyn", scenes=("s4a_swing", "s4b_hang"), model="bead:20", error="peer", factor=1,
         statement="S4a/S4b, at the error MoorDyn's RK4 reaches at its largest stable step: jtether no slower "
                   "than MoorDyn",
         benchmark_peer="MoorDyn RK4 at its largest stable dt", interleaved=("MoorDyn rk4 largest stable dt",)),
]

# The jtether method the floors are timed with: `solver="rk4"` (jt.SubsteppedRK4 at the default stable substep,
# n_saves = 2, so one diffrax step holds every substep). S1-stiff also times `solver="leapfrog"`.
JTETHER = "jtether rk4"
JTETHER_ALSO = {"s1_stiff": ("jtether leapfrog",)}


def by_id(floor_id):
    return next(f for f in FLOORS if f["id"] == floor_id)


def verdict(ratio, floor):
    if ratio is None:
        return "not measured"
    return "met" if ratio >= floor["factor"] else "missed"
