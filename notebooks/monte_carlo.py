# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Monte Carlo: how far does an uncertain tether librate?
#
# A 1 km tether with a 100 kg end body at 400 km. Its stiffness, damping, end mass and initial angle are
# uncertain; `jt.monte_carlo` draws them from declared distributions with an explicit PRNG key, runs every sample
# (batched, sharded over the devices present), reports each sample's status, and writes the results in chunks
# that an interrupted sweep resumes from (docs/montecarlo.md). `JTETHER_NOTEBOOK_SIZE=small` runs 16 samples.

# %%
import tempfile

import jax

import jtether as jt
from _common import SMALL, show
from jtether.plotting import plot_fan, plot_histograms, plot_scatter

# %% [markdown]
# ## The scene and its uncertainty
# The `[uncertainty]` section maps scene paths to distributions, in SI units (angles in radians). Bounds
# truncate a distribution exactly (inverse-CDF), and every draw must be physical: a normal EA would need a low
# bound, a log-normal does not.

# %%
SCENE = """
name = "1 km tether, uncertain stiffness, damping, mass and initial angle"

[field]
kind = "hill"
altitude = 400e3

[tether]
length = 1000.0
density = 1e-4
EA = 1e4
law = "kelvin_voigt"
alpha = 4.0

[end_body]
mass = 100.0

[initial]
kind = "equilibrium"
theta_deg = 5.0

[run]
t1 = 3000.0
n_saves = 101
model = "dumbbell:elastic"
solver = "tsit5"
rtol = 1e-7
atol = 1e-7

[uncertainty]
"tether.EA" = { dist = "lognormal", median = 1e4, sigma = 0.3 }
"tether.law.alpha" = { dist = "normal", mean = 4.0, std = 1.0, low = 0.5 }
"end_body.mass" = { dist = "normal", mean = 100.0, std = 10.0, low = 60.0, high = 140.0 }
"initial.theta" = { dist = "uniform", low = 0.05, high = 0.2 }
"""
scene_file = jt.parse_scene(SCENE)
print(scene_file.uncertainty.to_toml())

# %% [markdown]
# ## The sweep
# The default batch mode, 'auto', runs each chunk of this explicit run as one lockstep 'vmap' batch: the fastest
# mode measured on this CPU for this model (experiments/mc_batching.py; an implicit solver gets 'map' in groups of
# 4). 'map' or 'loop' give the same result to the solver's tolerance.

# %%
n = 16 if SMALL else 512
out_dir = tempfile.mkdtemp(prefix="jtether-mc-")
r = scene_file.run
result = jt.monte_carlo(scene_file, r.model, None, n, jax.random.key(2026), t1=r.t1, solver=r.solver,
                        n_saves=r.n_saves, rtol=r.rtol, atol=r.atol, chunk_size=16 if SMALL else 128,
                        out_dir=out_dir)
print(f"{result.n} samples, {result.n_failed} failed; run {result.stats['run_seconds']:.2f} s, "
      f"compile {result.stats['compile_seconds']:.1f} s; files in {out_dir}")
for name, p in result.percentiles().items():
    print(f"{name:16s} " + "  ".join(f"{k} {v:+.4g}" for k, v in p.items()))

# %% [markdown]
# ## Libration over the sweep
# The fan chart shows the median θ(t) and the 25–75 % and 5–95 % bands, with a few samples drawn thin; the
# spread of the initial angle (3–11°) carries through the libration.

# %%
show(plot_fan(result, title="θ(t)"), "mc_fan")

# %%
show(plot_histograms(result), "mc_histograms")

# %% [markdown]
# ## What drives the peak tension?
# Each sample's peak tension against its sampled parameters, in their units (angles in degrees).

# %%
show(plot_scatter(result, "tension_max"), "mc_scatter")
