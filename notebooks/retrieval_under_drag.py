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
# # Retrieval under drag in an eccentric orbit: a tension law, and a thrust law grown around it
#
# A 25 kg end body is reeled in from 10 km to 100 m over four orbits of a 300 km × 575 km orbit (e = 0.02), in air
# that drags the end body and the 1 mm tether. Retrieval pumps libration (it grows like 1/L unless the tension
# feeds it back), the eccentricity forces it at the orbital rate, and the drag pushes the line back. Two
# controllers, both tuned by gradient descent over a sampled batch of uncertain scenes (mean + CVaR₉₀ of a cost):
#
# - the tension law T_c/m̂ = ω²[a(L − L_c) + bL̇/ω + 3L_c + L(cθ + dθ̇/ω)] alone, written as a
#   `jt.FeedbackTensionLaw` around an `eqx.nn.Linear` (its affine case is exactly `jt.TensionLaw`);
# - the same law tuned together with an end-body thrust law, a small MLP in a `jt.StateFeedback`, smoothly
#   saturated at 20 mN, whose propellant (∫|F| dt / g₀I_sp) is part of the cost.
#
# This is a small version of `experiments/retrieval_under_drag.py`, whose scene, cost and tuning it reuses
# (docs/validation.md §9 has the full run). `JTETHER_NOTEBOOK_SIZE=small` runs two steps on two samples only.

# %%
import sys
import time

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jtether as jt
from _common import SMALL, show

sys.path.insert(0, "../experiments")
import retrieval_under_drag as experiment  # noqa: E402

# %% [markdown]
# ## The scene, and what the starting law does with it
# The nominal sample (no uncertainty) under the hand-picked start (a, b, c, d) = (4, 4, 0, 3): the line stays
# taut and is retrieved, but the libration peaks far above 5°.

# %%
nominal = jnp.array([experiment.MASS, 0.0, 0.0, 1.0, 0.0, 1.0])  # mass, θ0, θ̇0, inertia factor, L̇0, air factor
start_law = (jnp.asarray(experiment.START_GAINS["affine"], float), None)
traj = jt.simulate(experiment.scene_of(start_law, nominal), experiment.MODEL, **experiment.RUN)
print(f"peak |θ| {np.degrees(np.max(np.abs(np.asarray(traj.theta)))):.1f}°, final length "
      f"{float(traj.length[-1]):.0f} m, least platform tension {float(np.min(traj.tension_platform)) * 1e3:.1f} mN")

# %% [markdown]
# ## Tuning: the tension law alone, then with thrust
# Adam on the mean + CVaR₉₀ of the cost over a training batch; the thrust law's output layer starts at zero, so
# the second tuning starts exactly where the first ended.

# %%
n_train, iterations = (2, 2) if SMALL else (8, 100)
train = experiment.sample_batch(jax.random.PRNGKey(7), n_train)
start = time.perf_counter()
law_only, law_history, _ = experiment.tune(start_law, train, iterations, "tension law")
with_thrust, thrust_history, _ = experiment.tune((law_only[0], experiment.initial_thrust(jax.random.PRNGKey(8))),
                                                 train, iterations, "law + thrust")
print(f"tuned both in {time.perf_counter() - start:.0f} s")

# %% [markdown]
# ## Before and after, on the nominal scene
# The deployed length, the libration angle and the thrust; the propellant is the trapezoid sum of |F|/(g₀I_sp).

# %%
fig, axes = plt.subplots(1, 4, figsize=(18, 4), constrained_layout=True)
for label, params, colour in (("start", start_law, "0.5"), ("tension law, tuned", law_only, "tab:blue"),
                              ("law + thrust, tuned", with_thrust, "tab:red")):
    run = jt.simulate(experiment.scene_of(params, nominal), experiment.MODEL, **experiment.RUN)
    orbits = np.asarray(run.t) / experiment.ORBIT
    grams = float(experiment.propellant_grams(params, run))
    axes[0].plot(orbits, np.asarray(run.length) / 1e3, color=colour, lw=2, label=label)
    axes[1].plot(orbits, np.degrees(np.asarray(run.theta)), color=colour, lw=2, label=f"{label}")
    if params[1] is not None:
        law = experiment.thrust_of(params[1])
        r, v = run.positions[:, 0], run.velocities[:, 0]
        force = jax.vmap(lambda t, r, v: law(jt.BodyReading(t, r, v, r, v)))(run.t, r, v)
        axes[2].plot(orbits, 1e3 * np.linalg.norm(np.asarray(force), axis=-1), color=colour, lw=2,
                     label=f"{label}: {grams:.0f} g of propellant")
axes[0].set(xlabel="t [orbits]", ylabel="deployed length [km]", yscale="log", title="retrieval 10 km → 100 m")
axes[1].axhspan(-5, 5, color="tab:green", alpha=0.15, label="±5°")
axes[1].set(xlabel="t [orbits]", ylabel="θ [deg]", title="in-plane libration")
axes[1].legend(fontsize=8)
axes[2].set(xlabel="t [orbits]", ylabel="|F| [mN]", title=f"end-body thrust (limit {experiment.THRUST_LIMIT * 1e3:.0f} mN)")
axes[2].legend(fontsize=8)
axes[3].semilogy([h["objective"] for h in law_history], "o-", color="tab:blue", label="tension law")
axes[3].semilogy([h["objective"] for h in thrust_history], "o-", color="tab:red", label="law + thrust")
axes[3].set(xlabel="Adam step", ylabel="mean + CVaR₉₀ of the cost", title="tuning")
axes[3].legend(fontsize=8)
show(fig, "retrieval_under_drag")
