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
# # Deployment optimisation: stop a deployment with the tether hanging still
#
# A 50 kg end body is deployed from 100 m to 10 km in 5 h. A deployment that merely follows a smooth ramp leaves
# the tether librating when it stops: Coriolis forces swing the end body back along the orbit while it moves
# out. Here the deployed length follows a `jt.SmoothProfile` (a Bernstein polynomial with L̇ = 0 at both ends),
# and optax's Adam tunes its coefficients through gradients of `jt.simulate` with the rigid dumbbell, so that
# one libration period after the stop θ and θ̇ are small, while the tension stays positive.
#
# This is a small version of `experiments/optimise_deployment.py` (which also verifies the optimum with a bead
# model); like it, the notebook ends by refining the optimum on the elastic continuum `hermite:2`.
# `JTETHER_NOTEBOOK_SIZE=small` takes one Adam step on the continuum only.

# %%
import time

import diffrax as dfx
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
import optax

import jtether as jt
from _common import SMALL, show

# %%
DURATION, L0, L1, MASS, DENSITY = 5 * 3600.0, 100.0, 10e3, 50.0, 2e-4  # s, m, m, kg, kg/m
field = jt.HillFrame.from_altitude(400e3)
omega = float(field.mean_motion)
libration = np.sqrt(3.0) * omega  # rad/s: small in-plane libration of a taut line
T_END = DURATION + 2 * np.pi / libration  # deploy, then coast one libration period
THETA_TOL = np.radians(0.5)


def scene(coefficients):
    return jt.Scene(field, jt.Tether(L0, DENSITY, 2e4, jt.KelvinVoigt(0.1)), jt.EndBody(MASS),
                    deployer=jt.SmoothProfile(DURATION, L1, coefficients))


def run(coefficients, n_saves=41, adjoint=None):
    return jt.simulate(scene(coefficients), jt.RigidDumbbell(), t1=T_END, n_saves=n_saves, solver="tsit5",
                       rtol=1e-8, atol=1e-8, max_steps=4096, adjoint=adjoint)


def angle_and_rate(traj):
    d, v = traj.relative_end, traj.end_velocity
    x, z, vx, vz = d[:, 0], d[:, 2], v[:, 0], v[:, 2]
    return jnp.arctan2(x, z), (vx * z - x * vz) / (x**2 + z**2)


def objective(coefficients):
    """(θ/θ_tol)² + (θ̇/θ̇_tol)² at the end of the coast, plus a penalty keeping the tension above 30 % of the
    static gravity-gradient tension 3ω²L(M + ρL/2)."""
    return objective_of(run(coefficients, adjoint=dfx.ForwardMode()))


def objective_of(traj):
    theta, rate = angle_and_rate(traj)
    ratio = traj.tension_platform / (3 * omega**2 * traj.length * (MASS + 0.5 * DENSITY * traj.length))
    return ((theta[-1] / THETA_TOL) ** 2 + (rate[-1] / (THETA_TOL * libration)) ** 2
            + 10.0 * jnp.sum(jax.nn.relu(0.3 - ratio) ** 2))


# %% [markdown]
# ## Adam on the profile's interior coefficients
# One compiled gradient, then a plain optax loop. With four coefficients, forward mode (`jax.jacfwd` through
# `diffrax.ForwardMode`) is cheaper than reverse mode; `jax.value_and_grad` with the default adjoint gives the same
# gradient.

# %%
c0 = jnp.asarray(jt.SmoothProfile.linear_like(DURATION, L1, 4).coefficients)
start = time.perf_counter()


def value_twice(c):
    value = objective(c)
    return value, value


# jacfwd with the value as aux: (gradient, value) from one forward-mode pass.
step = jax.jit(jax.jacfwd(value_twice, has_aux=True)).lower(c0).compile()
print(f"compiled in {time.perf_counter() - start:.0f} s")
optimiser = optax.adam(0.02)
state, c, history = optimiser.init(c0), c0, []
for i in range(150):  # whole at the small size too: the continuum below needs a profile that keeps the line taut
    grad, value = step(c)
    history.append(float(value))
    updates, state = optimiser.update(grad, state, c)
    c = optax.apply_updates(c, updates)
print(f"objective {history[0]:.3g} -> {history[-1]:.3g} after {len(history)} Adam steps")
assert history[-1] < history[0]

# %% [markdown]
# ## The same objective on the elastic continuum
# The rigid dumbbell has no tether mass and no stretch. `hermite:2` (two Hermite-cubic elements on the moving
# domain: their count stays fixed while the line pays out, so a run is a smooth function of the coefficients, with
# no insertion to jump over) scores the dumbbell's optimum and refines it by reverse-mode gradients through Kvaerno5
# (the damped axial modes of a 100 m line are stiff).

# %%
CONTINUUM = jt.Hermite(2)


def run_continuum(coefficients, n_saves=41):
    return jt.simulate(scene(coefficients), CONTINUUM, t1=T_END, n_saves=n_saves, solver="kvaerno5", rtol=1e-7,
                       atol=1e-7, max_steps=16384)


start = time.perf_counter()
continuum_step = jax.jit(jax.value_and_grad(lambda c: objective_of(run_continuum(c)))).lower(c).compile()
print(f"compiled in {time.perf_counter() - start:.0f} s")
optimiser = optax.adam(0.002)
state, refined, continuum_history = optimiser.init(c), c, []
for i in range(1 if SMALL else 10):
    value, grad = continuum_step(refined)
    continuum_history.append(float(value))
    updates, state = optimiser.update(grad, state, refined)
    refined = optax.apply_updates(refined, updates)
continuum_history.append(float(continuum_step(refined)[0]))
print(f"on {CONTINUUM.spec}: objective {continuum_history[0]:.3g} at the dumbbell's optimum -> "
      f"{min(continuum_history):.3g} after {len(continuum_history) - 1} Adam steps")

# %% [markdown]
# ## Before and after
# The deployed length and the libration angle for the starting profile, the dumbbell's optimum and its refinement
# on the continuum (the last run with `hermite:2`).

# %%
fig, axes = plt.subplots(1, 3, figsize=(15, 4), constrained_layout=True)
for label, coefficients, colour, simulate in (("start (linear-like)", c0, "0.5", run),
                                              ("optimised (rigid dumbbell)", c, "tab:blue", run),
                                              (f"refined on {CONTINUUM.spec}", refined, "tab:purple", run_continuum)):
    traj = simulate(coefficients, n_saves=401)
    theta, _ = angle_and_rate(traj)
    hours = np.asarray(traj.t) / 3600
    axes[0].plot(hours, np.asarray(traj.length) / 1e3, color=colour, lw=2, label=label)
    axes[1].plot(hours, np.degrees(np.asarray(theta)), color=colour, lw=2, label=label)
axes[0].set(xlabel="t [h]", ylabel="deployed length [km]", title="deployment profile")
axes[1].axvline(DURATION / 3600, color="k", ls=":", lw=1)
axes[1].axhspan(-0.5, 0.5, color="tab:green", alpha=0.15, label="±0.5°")
axes[1].set(xlabel="t [h]", ylabel="θ [deg]", title="in-plane libration (dotted: deployment ends)")
axes[1].legend()
axes[2].semilogy(history, "o-", label="rigid dumbbell")
axes[2].semilogy(np.arange(len(continuum_history)) + len(history), continuum_history, "s-", color="tab:purple",
                 label=f"{CONTINUUM.spec}")
axes[2].set(xlabel="Adam step", ylabel="objective", title="optimisation")
axes[2].legend()
show(fig, "deployment_optimisation")
