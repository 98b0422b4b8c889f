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
# # Quick start: a tethered end body librating about the local vertical
#
# A 20 km tether hangs from a platform on a 400 km circular orbit, with a 25 kg end body, and starts 10° off the
# local vertical. Gravity gradient pulls it back; it librates in the orbit plane at √3 times the orbital rate.
# This notebook loads the scene from a TOML scene file (docs/scenes.md), runs it with a bead model, and looks at
# the libration, the tension and the energy budget.
#
# Open it in Jupyter with jupytext (`jupytext --to ipynb notebooks/quickstart.py`), or run it as a script.
# `JTETHER_NOTEBOOK_SIZE=small` runs it at the reduced size of the test suite.

# %%
import matplotlib.pyplot as plt
import numpy as np

import jtether as jt
from _common import SMALL, show

# %% [markdown]
# ## The scene
# The scene file says *what* is simulated; its `[run]` section suggests *how*.

# %%
SCENE = """
name = "station keeping, 20 km tether at 400 km, 10 deg off the vertical"

[field]
kind = "hill"
altitude = 400e3

[tether]
length = 20000.0     # m
density = 5e-4       # kg/m
EA = 2e4             # N
law = "kelvin_voigt"
alpha = 0.1          # s

[end_body]
mass = 25.0          # kg

[initial]
kind = "equilibrium"
theta_deg = 10.0
"""
scene_file = jt.parse_scene(SCENE)
scene = scene_file.scene
omega = float(scene.field.mean_motion)
orbit = 2 * np.pi / omega
print(f"orbital period {orbit / 60:.1f} min, expected libration period {orbit / np.sqrt(3) / 60:.1f} min")

# %% [markdown]
# ## Simulate
# `bead:N` lumps the tether into N segments; the solver is picked from the scene's stiffness when not given.

# %%
model = "bead:3" if SMALL else "bead:10"
orbits = 0.5 if SMALL else 2.0
traj = jt.simulate(scene, model, t1=orbits * orbit, n_saves=201, rtol=1e-7, atol=1e-7)
print(traj.settings["solver"], traj.stats["num_steps"], "steps,", f"{traj.stats['run_seconds']:.2f} s run")

# %% [markdown]
# ## Libration, tension, energy
# The in-plane angle θ swings between ±10°; the tension at the platform breathes with the libration (it is
# highest when the tether passes the vertical); the energy budget closes to the solver's tolerance.

# %%
t_min = np.asarray(traj.t) / 60
fig, axes = plt.subplots(1, 3, figsize=(14, 4), constrained_layout=True)
axes[0].plot(t_min, np.degrees(np.asarray(traj.theta)), label="θ in-plane")
axes[0].plot(t_min, np.degrees(np.asarray(traj.phi)), label="φ out-of-plane")
axes[0].set(xlabel="t [min]", ylabel="deg", title="libration")
axes[0].legend()
axes[1].plot(t_min, np.asarray(traj.tension_platform))
axes[1].set(xlabel="t [min]", ylabel="N", title="tension at the platform")
budget = np.asarray(traj.budget)
axes[2].plot(t_min, (budget - budget[0]) / abs(float(traj.energy[0])))
axes[2].set(xlabel="t [min]", ylabel="relative to |E(0)|", title="energy budget error")
show(fig, "quickstart_libration")

# %% [markdown]
# ## The tether's shape
# Snapshots of the bead positions in the orbit plane (x along-track, z toward the Earth).

# %%
pos, active = np.asarray(traj.positions), np.asarray(traj.active)
fig, ax = plt.subplots(figsize=(6, 6), constrained_layout=True)
for k in np.linspace(0, len(t_min) - 1, 7).astype(int):
    rows = active[k]
    ax.plot(pos[k, rows, 0] / 1e3, pos[k, rows, 2] / 1e3, "o-", ms=3, label=f"{t_min[k]:.0f} min")
ax.invert_yaxis()
ax.set_aspect("equal", adjustable="datalim")
ax.set(xlabel="x along-track [km]", ylabel="z nadir [km]", title="tether in the orbit plane")
ax.legend(fontsize=8)
show(fig, "quickstart_shape")
