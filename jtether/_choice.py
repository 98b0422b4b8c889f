"""The automatic solver choice and the fixed-step solvers' step sizes: which diffrax solver runs a scene with a
model, from what the model declares (its highest rate, whether it remeshes, its drift split) and the scene's
values. docs/benchmark.md, "The automatic choice", gives the measurements behind every threshold."""

import math

import diffrax as dfx
import jax
import lineax as lx
import numpy as np

from ._block_solve import BorderedBlockTridiagonal, StiffBlockTridiagonal
from ._chord_esdirk import ChordKvaerno3, ChordKvaerno5
from ._defaults import RTOL
from ._models import AbstractTetherModel
from ._models._base import scales
from ._newton import StageNewton
from ._scene import Scene
from ._newmark import Newmark
from ._solvers import SubsteppedLeapfrog, SubsteppedRK4, leapfrog_substep, stable_substep
from ._validation import is_concrete


# The automatic choice (`default_solver`; docs/benchmark.md "The automatic choice"). Each threshold names the
# measurement behind it (experiments/results/work_precision.json and fixed_step.json, one run each on a shared
# 2-core CPU, so factors of ~2 are noise).
#
# Heavy damping. For a tension EA(ε + αε̇) (`alpha` of KelvinVoigt, Dashpot and Smoothed) a mode of frequency Ω has
# s² + αΩ²s + Ω² = 0: |s| = Ω while αΩ ≤ 2, and the fast real root ≈ αΩ² beyond, which then bounds an explicit
# step (`max_rate`). Fixed length: rk4 only while the top mode is at most critically damped (damping factor
# rate/Ω_max = 1); past that Kvaerno5. Two reasons. Accuracy: the overdamped mode's slow root Ω²/rate is then met
# by rk4's stability step at h·s = 2.55/factor², not small, and it carries the viscous lag of the tension, which
# the run must resolve: measured (elastic dumbbell of tests/test_simulate.py, αΩ = 2.8, factor 2.36, rtol 1e-10)
# the platform tension was 1.3e-4 off at the stability step, 8e-6 at half of it (RK4's fourth order), against
# 1e-6 for Kvaerno5. Cost: rk4's step shrinks as 1/factor, while its margin over Kvaerno5 was only 3.0× on
# S1-stiff at ≤ 1e-6 (0.47 s against 1.41 s, fixed_step.json). (Exactly critical damping, αΩ = 2, puts both roots
# at −Ω: as for light damping. The 1e-6 in the test absorbs round-off in αΩ = 2.)
HEAVY_DAMPING_FIXED = 1.0
# Variable length: Tsit5 beat Kvaerno5 by 6–20× on S2/S3 (bead:4 at matched error, work_precision.json), so
# Kvaerno5 only past the low end of that range. (Earlier measurement: α = 1 s on light beads, a rate ~1e3 s⁻¹,
# took Tsit5 2.6 M steps and failed, where Kvaerno5 completed: reported in the issue notes, not re-run here.)
HEAVY_DAMPING_VARIABLE = 6.0
# That is for the chains that remesh, whose solve restarts at every save and remesh. A model that runs one solve
# over a changing length (hermite:n, ritz:m) gets Kvaerno5 wherever it is stability-bound past
# STIFFNESS_RATIO_IMPLICIT, at any rtol: hermite:2 on a 10 km → 2 km retrieval (ratio 2.2e5, damping factor 4.8)
# 1.34 s against Tsit5's 12.0 s at rtol 1e-6, 4.3 s against 9.5 s at 1e-8; on a smooth 1 km → 6 km deployment
# (2.9e5, 5.6) 0.16 s against 18.4 s at 1e-6, 0.94 s against 25 s at 1e-8 (experiments/hermite_auto.py's scenes).
# When rk4 cannot be used (a Monte Carlo sweep, save times that are traced or do not run from t0 to t1): the
# stiffness ratio (max_rate × slow time) above which Kvaerno5 beats an explicit adaptive solver, and the tightest
# rtol at which it still does. S1-stiff (ratio 5.6e4): Kvaerno5 0.16–0.95 s at rtol 1e-5–1e-7 against 4–6 s for
# Tsit5/Dopri8, a tie at 1e-9 (3.5 s against 3.6 s); S1-soft (5.6e3): Tsit5 0.72 s against Kvaerno5 1.12 s at
# 1e-7; S4 (1.3e3): Tsit5 10–100× faster than Kvaerno5.
STIFFNESS_RATIO_IMPLICIT = 2.0e4
IMPLICIT_MIN_RTOL = 1.0e-7
# Explicit adaptive, stability-bound (the case above, below IMPLICIT_MIN_RTOL): Dopri8 at rtol ≤ this. S1-stiff
# bead:4 at 1e-9: Dopri8 1.39 s against Tsit5 2.57 s (S1-soft bead:4: 0.27 s each). Where the step is set by
# accuracy rather than stability Tsit5 was cheaper even at 1e-9 (dumbbell:elastic on S1-soft: 0.023 s against
# Dopri8's 0.082 s; S1-stiff 0.057 s against 0.19 s), so that case keeps Tsit5, as does variable length (Dopri8
# was not measured there).
DOPRI8_RTOL = 1.0e-9
# Implicit–explicit (KenCarp4, the stiff part implicit) for models that declare their stiff part (`has_stiff_part`:
# the strain model), measured on strain:10 (experiments/results/strain_auto.json, one run, medians of 2). Under a
# changing length whenever the run is stability-bound: S2-taut at rtol 1e-6, 0.11 s (error 0.04 × rtol) against
# Tsit5's 56 s (1.3 M steps, the exit cell's axial modes). At a fixed length where the stiffness ratio exceeds
# STIFFNESS_RATIO_IMPLICIT and rtol is at least KENCARP_MIN_RTOL: S1-stiff (5.6e4) at 1e-6 0.12 s against rk4's
# 0.98 s and the leapfrog's 0.65 s, at 1e-8 0.41 s against 1.09 s and 0.64 s, at 1e-10 2.0 s against rk4's 1.0 s
# (its steps grow as rtol^-1/3 where rk4's stay at the stability step); on S1-soft (5.6e3) rk4 was faster at every
# rtol and KenCarp4 missed by 3.1–3.4×. On a heavily damped light line (the damped libration there) KenCarp4 meets
# the tolerance where Kvaerno5 misses it 35–63× at 1e-6 and 1e-8, at 8–18× Kvaerno5's cost.
KENCARP_MIN_RTOL = 1.0e-8
# rk4 is used only where it is accurate at its stability-bound step: its phase error on a slow mode ω_s after a
# span τ is ≈ ω_s τ (ω_s h)⁴/120 (classical RK4 on y' = iωy), which must not exceed rtol. ω_s = this factor over
# the slow time scale T (libration in orbit is √3/T in plane and 2/T out of plane; a pendulum in uniform gravity
# ~1.2/T). If the stability step is larger than the accuracy step, the scene is not stiff at that rtol and an
# error-controlled explicit solver is chosen instead. Measured at the stability step: S4a 1.7e-8, S4b 5.1e-9,
# S1-stiff 4.7e-14 of L (fixed_step.json), all at the default rtol 1e-8 or better.
SLOW_FREQUENCY_FACTOR = 2.0
# rk4 keeps its promise only where its local error estimate (`SubsteppedRK4`: the largest |h(k₄ − k₅)/6| of the
# positions over the run, in tether lengths) stays below this fraction of rtol; past it the automatic choice
# reruns with `fallback_solver` and an rk4 the user asked for warns. The estimate is local, the error global:
# measured (experiments/auto_tolerance.py), rk4's end-body error is 0.06–0.08 of the estimate on S4a and S4b over
# 5 s, 1.9× through S4a's whip (20 s) and 145× on an undamped line started unstretched (its low axial modes ring
# for the whole run and their phase errors add up), so 0.05 keeps that case within 7× rtol. On S1 the estimate
# (2.5e-14–2.9e-12) stays below 0.05 of rtol down to 1e-10, and rk4's error there is the slow motion's, bounded a
# priori.
RK4_ESTIMATE_LIMIT = 0.05
# The automatic choice takes the leapfrog (`SubsteppedLeapfrog`, one force evaluation a substep) in place of rk4
# (four) where it runs the model (`leapfrog_refusal`) and needs fewer evaluations per second of simulated time at
# this rtol, an evaluation of its costing this many of rk4's (its tree updates and carried rate: 0.82 against
# 0.74 µs on S1-stiff's bead:10, docs/benchmark.md "The leapfrog"). Its step is the stability limit of the top
# mode or its second-order slow-mode bound (`_leapfrog_substeps`), which shrinks as √rtol where rk4's goes as
# rtol^¼: on S1-stiff over one orbit the leapfrog wins down to rtol ≈ 3e-10.
LEAPFROG_EVALUATION_COST = 1.1
# The leapfrog's error estimate (`SubsteppedLeapfrog`: the sum over the substeps of the largest |h²/6·drift(Δg)|
# of the positions, the central-difference scheme's local errors, which add up coherently on an oscillation the
# leapfrog does not damp) is a bound on the global error, held to this fraction of rtol (rk4's largest local
# estimate is held to RK4_ESTIMATE_LIMIT). Measured (experiments/auto_tolerance.py's leapfrog columns), it exceeds
# the end-body error on every scene but the snap: 2.6–2.8× on S1-stiff undamped (whose low axial modes ring all
# orbit: the largest local term alone read 1/44 000 of the error), 2.3–2.6× through S4a's whip (20 s), 6–7× on
# S1-soft and S1-stiff, 12–20× on S4a and S4b over 5 s, 160× on the stiff light line, 410× on an undamped line
# started unstretched. Across a snap (a massless line snapping taut in free space) it reads 1e-5–2e-3 of the
# error, the kinks' (no local estimate sees them): the automatic choice takes no fixed step there, and warns.
LEAPFROG_ESTIMATE_LIMIT = 1.0


# The fewest node blocks at which the implicit solvers' Newton steps use the structured solve of the model's
# `jacobian_layout` rather than a dense LU. Kvaerno5 per step on the orbiting chain of experiments/implicit_cost.py
# (implicit_cost.json): bead:8 0.45 ms dense against 0.59 structured, bead:10 1.35 against 0.90.
STRUCTURED_MIN_BLOCKS = 10
# The same for Newmark's Newton steps, whose unknowns are the velocities alone (3 a node, not 6): on that chain at
# rtol 1e-8 (500 s, 139 steps) 0.14 ms a step dense against 0.30 structured at bead:12, 0.21 against 0.20 at
# bead:20, 0.54 against 0.41 at bead:30 (experiments/implicit_cost.py, part 1's Newmark rows).
# Hermite elements' Newmark steps take their mass form (`rates_residual`), a node block two rows (position and
# slope: 6 unknowns): on the first 1000 s of S2-taut at rtol 1e-7, 1.30 ms a step dense against 1.41 structured at
# hermite:5, 1.39 against 1.78 at hermite:6 (2.19 against 1.86 in another run), 3.42 against 2.15 at hermite:8,
# 15.9 against 3.17 at hermite:16 (experiments/implicit_cost.py, part 4). Keyed by the rows a node block holds.
NEWMARK_STRUCTURED_MIN_BLOCKS = {1: 20, 2: 8}

# Kværnø's tableaus with one factorisation a step (jtether/_chord_esdirk.py): on S4a for 20 s (bead:20, rtol 1e-8,
# 7 453 steps) 2.3–2.9 s against 12.7–16 s for diffrax's Kvaerno5 with `StageNewton` (a Jacobian and its
# factorisation every Newton iteration) and 9.2–10 s with optimistix's chord (one a step, but a root find a stage).
_IMPLICIT = {"kvaerno3": ChordKvaerno3, "kvaerno5": ChordKvaerno5}
_NEWTON_IMPLICIT = {"kvaerno3": dfx.Kvaerno3, "kvaerno5": dfx.Kvaerno5}  # for Monte Carlo sweeps (`named_solver`)
# Implicit–explicit: the model's `stiff_part` implicit, the rest explicit (docs/strain.md §7).
_IMEX = {"kencarp3": dfx.KenCarp3, "kencarp4": dfx.KenCarp4, "kencarp5": dfx.KenCarp5}
SOLVERS = ("tsit5", "dopri5", "dopri8", *_IMPLICIT, *_IMEX)


def newton_kvaerno(cls, linear_solver: lx.AbstractLinearSolver = lx.AutoLinearSolver(well_posed=None)):
    """`cls` (a diffrax KenCarp or Kvaerno solver) whose stages are solved by `StageNewton` at the step-size
    controller's tolerances, with `linear_solver` for its Newton steps.

    diffrax's default VeryChord root finder misreads slow Newton convergence as divergence on tether chains
    and rejects many steps (measured: 526 steps against 69 on a 5-bead chain); a full Newton solve at the
    step-size controller's tolerances does not. It stops on the size of its update alone (`StageNewton`):
    optimistix's Newton also asks the residual to be below atol, which round-off cannot meet at rtol ≤ 1e-10
    on a stiff chain, so steps were rejected and cut for nothing (jtether/_newton.py has the measurements)."""
    return cls(root_finder=dfx.with_stepsize_controller_tols(StageNewton)(linear_solver=linear_solver))


def linear_solver_for(scene: Scene, model: AbstractTetherModel, min_blocks: int = STRUCTURED_MIN_BLOCKS
                      ) -> BorderedBlockTridiagonal | None:
    """The implicit stages' linear solver for this model: the structured block-tridiagonal solve of its
    `jacobian_layout` when it declares one with at least `min_blocks` node blocks, else None (dense LU)."""
    layout = model.jacobian_layout(scene)
    if layout is not None:
        state = jax.eval_shape(model.initial_state, scene)
        blocks, _ = layout.indices(state[0] if model.remeshes(scene) else state)
        if blocks.shape[0] >= min_blocks:
            return BorderedBlockTridiagonal(layout)
    return None


def newmark_for(scene: Scene, model: AbstractTetherModel, min_blocks: int | None = None) -> Newmark:
    """`Newmark` for this model, its Newton steps on the structured block-tridiagonal solve where the model's
    `newmark_layout` has at least `min_blocks` node blocks (None: `NEWMARK_STRUCTURED_MIN_BLOCKS` for its rows a
    block), with the model's `rates_residual`. Newmark's unknowns
    are the rates of the state's rest (p, *accumulators); for a chain the layout is its `jacobian_layout` without
    the q leaves (the Newton matrix I + hγ·C + h²β·K·D: damping C and stiffness K couple neighbours, the drift D is
    node by node); for Hermite elements it is that of the mass form M + hγ·C + h²β·K·D, two rows (a node's position
    and slope) a block."""
    layout = model.newmark_layout(scene)
    if layout is not None:
        state = jax.eval_shape(model.initial_state, scene)
        rest = (state[0] if model.remeshes(scene) else state)[1:]
        least = NEWMARK_STRUCTURED_MIN_BLOCKS[layout.rows_per_block] if min_blocks is None else min_blocks
        if layout.indices(rest)[0].shape[0] >= least:
            return Newmark(model.drift, rates_residual=model.rates_residual,
                           root_finder=dfx.with_stepsize_controller_tols(StageNewton)(
                               linear_solver=BorderedBlockTridiagonal(layout)))
    return Newmark(model.drift)


def named_solver(name: str, scene: Scene, model: AbstractTetherModel, newton_stages: bool = False
                 ) -> dfx.AbstractSolver:
    """The solver `name` (one of `SOLVERS`) for this model: the implicit ones on one factorisation a step with
    `linear_solver_for`, the implicit–explicit ones by `newton_kvaerno` on the model's stiff part with its
    `stiff_layout`. (For those, optimistix's chord, one Jacobian a stage, took the same steps 1.8× faster on
    S1-stiff at rtol 1e-5 but stalled at 1e-4, 399 986 rejected steps in 658 s of the orbit, where Newton takes 135
    steps: docs/strain.md §7.)

    With `newton_stages` (a Monte Carlo sweep, or a run under a JAX transformation) the Kvaerno solvers are
    diffrax's with `newton_kvaerno` instead. Batched by vmap, the chord's decisions to refactorise become selects
    that factorise at every iteration (bead:10 Kvaerno5 sweep of experiments/mc_batching.py: 6.6 runs/s by vmap
    and 8.9 by lax.map of 4, against 18.6 and 23.9 with a Newton solve of every stage). Under jax.grad the chord
    solver would be wrong: the backward pass's recomputation of the steps rounds differently and, through the
    chord iterations' error in the error estimate, rejects other steps than the forward pass (3.5e-5 relative on
    tests/test_gradients_tight.py's bead:3 retrieval, where the Newton solver agrees to 2e-10), so it refuses
    reverse mode (jtether/_chord_esdirk.py) and a traced run takes the Newton one."""
    if name in _IMPLICIT:
        linear_solver = linear_solver_for(scene, model)
        if newton_stages:
            return newton_kvaerno(_NEWTON_IMPLICIT[name], linear_solver or lx.AutoLinearSolver(well_posed=None))
        return _IMPLICIT[name](linear_solver=linear_solver)
    if name in _IMEX:
        if not model.has_stiff_part:
            raise ValueError(f"solver {name!r} treats a model's stiff part implicitly and the rest explicitly; model "
                             f"{model.spec} declares no such split (the strain model 'strain:N' does)")
        layout = model.stiff_layout(scene)
        linear_solver = lx.AutoLinearSolver(well_posed=None) if layout is None else StiffBlockTridiagonal(layout)
        return newton_kvaerno(_IMEX[name], linear_solver)
    return {"tsit5": dfx.Tsit5, "dopri5": dfx.Dopri5, "dopri8": dfx.Dopri8}[name]()


def max_rate(scene: Scene, model: AbstractTetherModel) -> float:
    """The largest |eigenvalue| [1/s] of the linearised axial dynamics, damping included: for a tension
    EA(ε + αε̇) the highest mode Ω = `max_frequency` has s² + αΩ²s + Ω² = 0, so |s| = Ω while αΩ ≤ 2 and
    (αΩ² + √(α²Ω⁴ − 4Ω²))/2 ≈ αΩ² beyond. Stiffness-proportional damping makes this largest at Ω_max. A law whose
    damping acts while slack (`damps_while_slack`: dashpot, smoothed) has s² + αΩ²s = 0 on a slack mode, so
    the rate is at least αΩ² (the light dashpot line of docs/benchmark.md, "The default model", blew up under
    rk4 sized from the taut root). The rigid dumbbell has no axial mode: its `max_frequency` (2/T) is returned
    as is."""
    taut = _taut_rate(scene, model)
    law = scene.tether.law
    if not model.has_axial_modes or not law.damps_while_slack:
        return taut
    return max(taut, float(law.alpha) * float(model.max_frequency(scene)) ** 2)


def _taut_rate(scene, model):
    """`max_rate` of the taut chain alone: the top mode's fast root (its damping factor, this over Ω_max, is what
    the automatic solver choice reads: the slack mode of a dashpot is a pure decay that rk4 only needs to keep
    stable)."""
    omega = float(model.max_frequency(scene))
    alpha = float(getattr(scene.tether.law, "alpha", 0.0))
    if not model.has_axial_modes or alpha * omega <= 2.0:
        return omega
    return 0.5 * (alpha * omega**2 + omega * math.sqrt((alpha * omega) ** 2 - 4.0))


def damping_factor(scene: Scene, model: AbstractTetherModel) -> float:
    """The taut top mode's rate over Ω_max: 1 up to critical damping (αΩ_max ≤ 2), larger when it is
    overdamped (`HEAVY_DAMPING_FIXED`, `HEAVY_DAMPING_VARIABLE`)."""
    return _taut_rate(scene, model) / float(model.max_frequency(scene))


def stiffness_ratio(scene: Scene, model: AbstractTetherModel) -> float:
    """The fastest rate (`max_rate`: the highest natural frequency, or the damping rate where that is larger)
    times the slow time scale (≈ 1/ω in orbit)."""
    _, slow = scales(scene)
    return max_rate(scene, model) * float(slow)


def _rk4_substeps(scene, model, ts, rtol):
    """(stability substep, accuracy substep) [s] of RK4 for this scene over the span of `ts` (see
    `SLOW_FREQUENCY_FACTOR`): the first keeps every mode stable, the second the slow motion within rtol."""
    h_stable = stable_substep(max_rate(scene, model))
    _, slow = scales(scene)
    omega_slow = SLOW_FREQUENCY_FACTOR / float(slow)
    span = float(ts[-1] - ts[0]) if ts is not None and len(ts) > 1 else 0.0
    if span <= 0.0:
        return h_stable, math.inf
    h_accurate = (120.0 * float(rtol) / (omega_slow * span)) ** 0.25 / omega_slow
    return h_stable, h_accurate


def _leapfrog_substeps(scene, model, ts, rtol):
    """(stability substep, accuracy substep) [s] of `SubsteppedLeapfrog` (λ = 1) for this scene over the span of
    `ts`: the first keeps the top axial mode (s² + αΩ²s + Ω² = 0, Ω = `max_frequency`) stable with the 0.9 margin
    of `leapfrog_substep` (with stiffness-proportional damping c/Ω = αΩ grows with Ω, so the top mode binds); the
    second bounds velocity Verlet's phase error on the slow mode, (hω_s)²/24 per radian, to rtol over the span
    (the second-order analogue of `_rk4_substeps`'s (hω_s)⁴/120)."""
    omega = float(model.max_frequency(scene))
    alpha = float(getattr(scene.tether.law, "alpha", 0.0))
    h_stable = leapfrog_substep(omega, alpha * omega)
    _, slow = scales(scene)
    omega_slow = SLOW_FREQUENCY_FACTOR / float(slow)
    span = float(ts[-1] - ts[0]) if ts is not None and len(ts) > 1 else 0.0
    if span <= 0.0:
        return h_stable, math.inf
    h_accurate = math.sqrt(24.0 * float(rtol) / (omega_slow * span)) / omega_slow
    return h_stable, h_accurate


def leapfrog_refusal(scene, model):
    """Why `SubsteppedLeapfrog` cannot run this model on this scene, or None."""
    if scene.variable_length or model.remeshes(scene):
        return ("the fixed-step 'leapfrog' solver is for fixed-length runs without bead insertions; use an "
                "adaptive solver for variable length")
    if not model.has_drift:
        return (f"the 'leapfrog' solver needs a state (q, *rest) with dq/dt a function of the rest alone (the "
                f"model's `drift` hook); model {model.spec} has none (its state is not positions and velocities)")
    return None


def _rk4_ts(ts, t0=None, t1=None):
    """The save times as a numpy array if rk4 can step on them (concrete, strictly increasing, from t0 to t1),
    else None."""
    if ts is None or not is_concrete((ts, t0, t1)):
        return None
    times = np.asarray(ts, float)
    if times.ndim != 1 or len(times) < 2 or np.any(np.diff(times) <= 0):
        return None
    if (t0 is not None and times[0] != float(t0)) or (t1 is not None and times[-1] != float(t1)):
        return None
    return times


def default_solver(scene: Scene, model: AbstractTetherModel, ts=None, rtol: float = RTOL, *,
                   sweep: bool = False) -> tuple[str, dfx.AbstractSolver]:
    """The solver `simulate(..., solver="auto")` uses, as (name, solver), from the scene's values, the save
    times `ts` (those of the run, from t0 to t1; None if unknown) and `rtol`. With Ω_max = `max_frequency`,
    rate = `max_rate` (damping-aware), damping factor = (the taut top mode's rate)/Ω_max (a dashpot's slack mode,
    a pure decay, bounds the step but is not read as damping), h_stable = `stable_substep(rate)` and
    h_accurate the RK4 step whose slow-mode error over the run is rtol (`SLOW_FREQUENCY_FACTOR`):

    - **variable length** (a deployer, or a remeshing model): for a model that remeshes, Kvaerno5 (Newton) if the
      run is stability-bound (h_stable < h_accurate) and the damping factor exceeds `HEAVY_DAMPING_VARIABLE`, else
      Tsit5; for one that does not (hermite:n, ritz:m: one solve over the run), Kvaerno5 if stability-bound and
      the stiffness ratio exceeds `STIFFNESS_RATIO_IMPLICIT`, else Tsit5;
    - **fixed length, not stability-bound** at this rtol (h_accurate ≤ h_stable: a scene whose fastest rate is
      not far above its slow one): Tsit5;
    - **fixed length, heavily damped** (damping factor > `HEAVY_DAMPING_FIXED` = 1: the top mode overdamped,
      αΩ_max > 2): Kvaerno5 (Newton);
    - **fixed length, stability-bound, lightly damped**: 'rk4' (`SubsteppedRK4` at h_stable, one diffrax step per
      save interval), or 'leapfrog' (`SubsteppedLeapfrog` at its own stability or slow-mode step) where it runs
      the model and costs fewer force evaluations (`LEAPFROG_EVALUATION_COST`), when `ts` is given and runs
      strictly from t0 to t1 and `sweep` is False (a Monte Carlo sweep never gets a fixed step: it is sized from
      the nominal scene); otherwise Kvaerno5 if the stiffness ratio
      exceeds `STIFFNESS_RATIO_IMPLICIT` and rtol ≥ `IMPLICIT_MIN_RTOL`, else Dopri8 if rtol ≤ `DOPRI8_RTOL`,
      else Tsit5.

    A model with a stiff part (`has_stiff_part`: the strain model) gets KenCarp4 (its stiff part implicit) where
    the run is stability-bound and the length changes, or the stiffness ratio exceeds `STIFFNESS_RATIO_IMPLICIT`
    and rtol ≥ `KENCARP_MIN_RTOL`; otherwise the rules above.

    The thresholds and the measurements behind them are in the module constants and docs/benchmark.md."""
    name = _auto_name(scene, model, ts, rtol, sweep)
    if name in ("rk4", "leapfrog"):
        return resolve_solver(name, scene, model, ts, rtol)
    return name, named_solver(name, scene, model, newton_stages=sweep)


def _auto_name(scene, model, ts, rtol, sweep):
    damping = damping_factor(scene, model)
    times = _rk4_ts(ts)
    # Without usable save times the span is unknown: the accuracy bound is then not applied.
    h_stable, h_accurate = _rk4_substeps(scene, model, times, rtol)
    stability_bound = h_stable < h_accurate
    variable = scene.variable_length or model.remeshes(scene)
    if model.has_stiff_part and stability_bound and (variable or (
            stiffness_ratio(scene, model) > STIFFNESS_RATIO_IMPLICIT and rtol >= KENCARP_MIN_RTOL)):
        return "kencarp4"
    if variable and model.remeshes(scene):
        return "kvaerno5" if stability_bound and damping > HEAVY_DAMPING_VARIABLE else "tsit5"
    if variable:
        return "kvaerno5" if stability_bound and stiffness_ratio(scene, model) > STIFFNESS_RATIO_IMPLICIT else "tsit5"
    if not stability_bound:
        return "tsit5"
    if damping > HEAVY_DAMPING_FIXED * (1.0 + 1e-6):
        return "kvaerno5"
    if not sweep and times is not None:
        return _fixed_step_name(scene, model, times, rtol)
    if stiffness_ratio(scene, model) > STIFFNESS_RATIO_IMPLICIT and rtol >= IMPLICIT_MIN_RTOL:
        return "kvaerno5"
    return "dopri8" if rtol <= DOPRI8_RTOL else "tsit5"


def _fixed_step_name(scene, model, ts, rtol):
    """'leapfrog' where it runs this model on this scene at fewer force evaluations per second of simulated time
    than rk4 (`LEAPFROG_EVALUATION_COST` an evaluation), else 'rk4'."""
    if leapfrog_refusal(scene, model) is not None:
        return "rk4"
    rk4 = 4.0 / min(_rk4_substeps(scene, model, ts, rtol))
    leapfrog = LEAPFROG_EVALUATION_COST / min(_leapfrog_substeps(scene, model, ts, rtol))
    return "leapfrog" if leapfrog < rk4 else "rk4"


def estimate_limit(solver: dfx.AbstractSolver) -> float:
    """The fraction of rtol a fixed-step solver's local error estimate may reach (`RK4_ESTIMATE_LIMIT`,
    `LEAPFROG_ESTIMATE_LIMIT`)."""
    return LEAPFROG_ESTIMATE_LIMIT if isinstance(solver, SubsteppedLeapfrog) else RK4_ESTIMATE_LIMIT


def fallback_solver(scene: Scene, model: AbstractTetherModel, rtol: float) -> str:
    """The adaptive solver the automatic choice reruns with where rk4's or the leapfrog's error estimate exceeds
    its limit (`estimate_limit`) × rtol: the choice
    without rk4 (`default_solver` without save times), Dopri8 in place of Tsit5. Those runs excite the fast modes
    (a slack line's whip), where Tsit5's global error measured 5–74× its rtol and Dopri8's 0.35–5.1× at the same
    cost (S4a over 20 s, rtol 1e-6…1e-11, bead:20; docs/benchmark.md "Does auto meet its tolerance?")."""
    name = _auto_name(scene, model, None, rtol, sweep=True)
    return "dopri8" if name == "tsit5" else name


def resolve_solver(solver, scene, model, ts=None, rtol=RTOL, sweep=False, t0=None, t1=None):
    """(name, solver) for `solver` as `simulate` takes it: a name, a diffrax solver, or None/'auto' for
    `default_solver`; 'rk4' and 'leapfrog' are sized here from the scene and the save times `ts`."""
    if solver == "rk4":
        # Fixed step in as many substeps as each save interval needs: at the stability limit of the fastest rate
        # (damping included), or shorter where the slow motion needs it for rtol (`_rk4_substeps`).
        if not is_concrete((scene, ts, rtol)):
            raise ValueError("solver='rk4' sizes its step from the scene's values, which are traced here: pass "
                             "jt.SubsteppedRK4(substeps) built outside the transformation")
        spacing = float(np.max(np.diff(np.asarray(ts)))) if ts is not None and len(ts) > 1 else 0.0
        substeps = max(1, math.ceil(spacing / min(_rk4_substeps(scene, model, ts, rtol))))
        return "rk4", SubsteppedRK4(substeps)
    if solver == "leapfrog":
        # As 'rk4': one diffrax step per save interval, at the leapfrog's stability limit of the top mode (damping
        # included) or shorter where the slow motion needs it for rtol (`_leapfrog_substeps`).
        if not is_concrete((scene, ts, rtol)):
            raise ValueError("solver='leapfrog' sizes its step from the scene's values, which are traced here: pass "
                             "jt.SubsteppedLeapfrog(model.drift, substeps) built outside the transformation")
        reason = leapfrog_refusal(scene, model)
        if reason:
            raise ValueError(reason)
        spacing = float(np.max(np.diff(np.asarray(ts)))) if ts is not None and len(ts) > 1 else 0.0
        substeps = max(1, math.ceil(spacing / min(_leapfrog_substeps(scene, model, ts, rtol))))
        return "leapfrog", SubsteppedLeapfrog(model.drift, substeps)
    if solver == "newmark":
        if not model.has_drift:
            raise ValueError(f"the 'newmark' solver needs a state (q, *rest) with dq/dt a linear function of the "
                             f"rest (the model's `drift` hook); model {model.spec} has none")
        return "newmark", newmark_for(scene, model)
    if solver is None or solver == "auto":
        if not is_concrete((scene, rtol)):
            raise ValueError("solver='auto' reads the scene's values, which are traced here: under jax.grad/jit/vmap "
                             "pass the solver (jt.default_solver(scene, model, ts, rtol) outside the "
                             "transformation gives the same choice)")
        # Save times rk4 could not step on (traced, or not from t0 to t1) leave only the adaptive choices.
        usable = ts if _rk4_ts(ts, t0, t1) is not None else None
        return default_solver(scene, model, usable, float(rtol), sweep=sweep)
    if isinstance(solver, str):
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r}; accepted: 'auto', 'rk4', 'leapfrog', 'newmark', "
                             f"{', '.join(map(repr, SOLVERS))}")
        return solver, named_solver(solver, scene, model, newton_stages=sweep or not is_concrete((scene, rtol)))
    if isinstance(solver, dfx.AbstractSolver):
        return type(solver).__name__, solver
    raise ValueError(f"solver must be a name or a diffrax solver; got {solver!r}")
