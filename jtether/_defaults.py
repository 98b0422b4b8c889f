"""Run defaults: one place for `simulate`, Monte Carlo, scene files and the command line."""

# The accuracy `model="auto"` chooses a model for: a relative end-body error at t1, as a fraction of the longest
# deployed length (docs/benchmark.md, "The default model").
ACCURACY = 1e-6
# Save times from t0 to t1, both included.
N_SAVES = 401
# Tolerances of the step-size controller on the scaled state (lengths in tether lengths, velocities in tether
# lengths per slow time unit), where none is given and no rule sets them (`default_rtol` does for model="auto"'s
# hermite:n picks).
RTOL = 1e-8
ATOL = 1e-8
# Step cap of a solve (for variable length, of each solve between saves and remeshes).
MAX_STEPS = 1_000_000
# How a Monte Carlo sweep batches its samples ('auto': lax.map for an implicit solver, vmap otherwise;
# docs/montecarlo.md), and for batch='map' the lax.map batch size measured best on the bead chain under Kvaerno5.
BATCH_MODES = ("auto", "map", "vmap", "loop")
BATCH = "auto"
BATCH_SIZE = 4
