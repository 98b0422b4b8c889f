"""The fixed-step `SubsteppedRK4` solver (jtether/_solvers.py): fourth-order convergence, the stability-limit step
that `solver="rk4"` picks, and its refusals; and the automatic choice `default_solver` (which solver `"auto"` picks
for the benchmark's scene classes, docs/benchmark.md "The automatic choice"), checked without running a solve.

Physics/maths checked: halving the RK4 substep divides the global error by 2⁴ = 16 (up to the O(h⁵) terms: the
ratio must lie in [12, 20]); at the default step (0.9 × 2√2/ω_max) the run is stable and accurate to the solver
error the work-precision benchmark measured (1.7e-8 of L on S4a), here bounded by 1e-6 of L.
"""

import math
from pathlib import Path

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jtether as jt
from helpers import OMEGA, central_difference, jacobian_eigenvalues, libration_scene

SCENES = Path(__file__).resolve().parents[1] / "examples" / "scenes"

LINE = jt.Scene(field=jt.UniformGravity(9.81), tether=jt.Tether(100.0, 0.1, 1e5, jt.Dashpot(1e-3)),
                end_body=jt.EndBody(10.0), initial=jt.StraightLine(direction=(1.0, 0.0, 0.0)))
T1 = 1.0


@pytest.fixture(scope="module")
def reference():
    return jt.simulate(LINE, "bead:4", t1=T1, solver="dopri8", rtol=1e-13, atol=1e-13, n_saves=2)


def end_error(traj, reference):
    return float(np.linalg.norm(np.asarray(traj.positions[-1, 0] - reference.positions[-1, 0])) / 100.0)


def test_fourth_order(reference):
    runs = [jt.simulate(LINE, "bead:4", t1=T1, solver=jt.SubsteppedRK4(n), n_saves=2) for n in (400, 800)]
    errors = [end_error(run, reference) for run in runs]
    assert 12.0 < errors[0] / errors[1] < 20.0, errors
    # The substep count is traced: the second refinement is served by the first one's executable.
    assert runs[1].stats["compile_seconds"] == 0.0


# `-m slow` (the vmapped run's own compile, ~10 s of the default run on the slowed 2-core machine); the default run
# keeps the compile reuse across substep counts (test_fourth_order).
@pytest.mark.slow
def test_substep_count_is_traced():
    # Both refinements in one vmapped run, the same numbers as run one by one.
    runs = [jt.simulate(LINE, "bead:4", t1=T1, solver=jt.SubsteppedRK4(n), n_saves=2) for n in (400, 800)]
    ends = jax.vmap(lambda n: jt.simulate(LINE, "bead:4", t1=T1, solver=jt.SubsteppedRK4(n),
                                          n_saves=2).positions[-1, 0])(jnp.array([400, 800]))
    np.testing.assert_allclose(np.asarray(ends), [np.asarray(run.positions[-1, 0]) for run in runs], rtol=1e-12)


def test_default_step_is_stable_and_accurate(reference):
    # Stable and within 1e-6; not within the default rtol 1e-8, which the released line's axial modes keep rk4's
    # stability step from reaching, and its error estimate says so.
    with pytest.warns(UserWarning, match="rk4's largest local error estimate"):
        traj = jt.simulate(LINE, "bead:4", t1=T1, solver="rk4", n_saves=2)
    h = jt.stable_substep(jt.Bead(4).max_frequency(LINE))
    assert traj.settings["solver"] == "rk4" and traj.stats["num_steps"] == 1
    assert end_error(traj, reference) < 1e-6, (end_error(traj, reference), h)


def test_rk4_refusals():
    deploying = jt.Scene(field=jt.HillFrame.from_altitude(400e3), tether=jt.Tether(100.0, 1e-3, 1e4, jt.Hooke()),
                         end_body=jt.EndBody(10.0), deployer=jt.UniformRate(1.0, 200.0))
    with pytest.raises(ValueError, match="variable length"):
        jt.simulate(deploying, "bead:4", t1=10.0, solver="rk4")
    with pytest.raises(ValueError, match="ts must increase strictly from t0 to t1"):
        jt.simulate(LINE, "bead:4", t1=T1, solver="rk4", ts=[0.5, 1.0])
    with pytest.raises(ValueError, match="substeps"):
        jt.SubsteppedRK4(0)
    with pytest.raises(ValueError, match="loop must be 'checkpointed' or 'lax'"):
        jt.SubsteppedRK4(4, loop="bounded")
    with pytest.raises(ValueError, match="DirectAdjoint is not supported"):
        jt.simulate(LINE, "bead:4", t1=T1, solver=jt.SubsteppedRK4(4), n_saves=2, adjoint=dfx.DirectAdjoint())


def line_of(p):
    """LINE with axial stiffness EA = p[0] [N] and end mass p[1] [kg]."""
    return jt.Scene(field=LINE.field, tether=jt.Tether(100.0, 0.1, p[0], jt.Dashpot(1e-3)),
                    end_body=jt.EndBody(p[1]), initial=LINE.initial)


# rk4's reverse mode is `-m slow` (38 s on the slowed 2-core machine, its checkpointed loop's compile); the default run
# keeps the leapfrog's forward mode.
@pytest.mark.parametrize("name", [pytest.param("rk4", marks=pytest.mark.slow), "leapfrog"])
def test_fixed_step_gradients_equal_central_differences(name):
    # At a fixed substep count a run is a smooth map of the scene's values, and AD gives that map's derivative:
    # reverse mode (the default adjoint) through rk4's checkpointed substep loop, forward mode (diffrax.ForwardMode)
    # through the leapfrog's plain loop, d(platform tension at 1 s)/d(EA, end mass). Central differences at h = 1e-4
    # relative differ from it by O(h²) ~ 1e-8 relative and by round-off / h ~ 1e-12: 1e-6 is a wrong gradient.
    # The substep counts of the order tests above: the forward runs reuse their executable.
    m = jt.Bead(4)
    solver = jt.SubsteppedRK4(400) if name == "rk4" else leapfrog(m, 1000)
    adjoint = None if name == "rk4" else dfx.ForwardMode()
    differentiate = jax.grad if name == "rk4" else jax.jacfwd

    def tension(p):
        return jt.simulate(line_of(p), m, t1=T1, solver=solver, n_saves=2, adjoint=adjoint).tension_platform[-1]

    p0 = np.array([1e5, 10.0])
    grad = np.asarray(eqx.filter_jit(differentiate(tension))(jnp.asarray(p0)))
    fd = central_difference(tension, p0)
    assert np.all(np.abs(grad - fd) < 1e-6 * np.abs(fd)), (grad, fd)


# ------------------------------------------------------------------------------------------------------ the leapfrog
# `SubsteppedLeapfrog` (solver="leapfrog"): kick–drift–kick with the forces of the last kick evaluated at an Euler
# predictor of the new velocities (λ = 1), one force evaluation per substep. Its global error is O(h²): the ratio
# per halving is 4 up to the O(h³) terms, here required in [3.4, 4.6] (measured 4.0001 on LINE, 3.996 on S1-stiff,
# experiments/results/leapfrog_check.json); the plain staggered form (λ = ½) lags the velocity forces by h/2 and
# is first order (ratio in [1.7, 2.3]; measured 2.03–2.06). LINE's Dashpot makes the forces velocity dependent.
def leapfrog(model, substeps, predictor=1.0):
    return jt.SubsteppedLeapfrog(model.drift, substeps, predictor)


@pytest.mark.parametrize("predictor, low, high", [(1.0, 3.4, 4.6), (0.5, 1.7, 2.3)])
def test_leapfrog_order(reference, predictor, low, high):
    m = jt.Bead(4)
    errors = [end_error(jt.simulate(LINE, m, t1=T1, solver=leapfrog(m, n, predictor), n_saves=2), reference)
              for n in (1000, 2000)]
    assert low < errors[0] / errors[1] < high, errors


# Kelvin–Voigt on LINE at αΩ_max = 0.6 (S1-stiff: 0.63): the damped top mode bounds the leapfrog at hΩ = 1.11.
KV_LINE = jt.Scene(field=LINE.field, tether=jt.Tether(100.0, 0.1, 1e5, jt.KelvinVoigt(0.6 / 80.0)),
                   end_body=LINE.end_body, initial=LINE.initial)


def test_leapfrog_step_bound():
    # The damped-oscillator model of the bound: hΩ = 2 undamped; the step map's spectral radius is 1 up to the
    # bound and above 1 past it.
    assert math.isclose(jt.leapfrog_substep(1.0, 0.0, safety=1.0), 2.0, rel_tol=1e-9)
    bound = jt.leapfrog_substep(1.0, 0.6, safety=1.0)
    assert 1.0 < bound < 1.3
    assert jt.leapfrog_amplification(0.99 * bound, 0.6) <= 1.0 + 1e-12 < jt.leapfrog_amplification(1.01 * bound, 0.6)
    m = jt.Bead(4)
    omega = m.max_frequency(KV_LINE)
    assert math.isclose(omega, 80.0, rel_tol=1e-12)
    # solver="leapfrog": one diffrax step per save interval at 0.9 × the bound for Ω_max and αΩ_max where
    # stability binds (rtol 1e-3), shorter where the slow mode's phase error (hω_s)²/24 per radian needs it (1e-8).
    traj = jt.simulate(KV_LINE, m, t1=5.0, solver="leapfrog", n_saves=2, rtol=1e-3)
    assert traj.settings["solver"] == "leapfrog" and traj.stats["num_steps"] == 1
    assert traj.settings["substeps"] == math.ceil(5.0 / jt.leapfrog_substep(omega, 0.6))
    from jtether._choice import _leapfrog_substeps

    h_stable, h_accurate = _leapfrog_substeps(KV_LINE, m, np.array([0.0, 5.0]), 1e-8)
    from jtether._choice import SLOW_FREQUENCY_FACTOR, scales

    omega_slow = SLOW_FREQUENCY_FACTOR / float(scales(KV_LINE)[1])
    assert math.isclose((h_accurate * omega_slow) ** 2 / 24.0 * omega_slow * 5.0, 1e-8, rel_tol=1e-9)
    assert h_accurate < h_stable
    assert jt.simulate(KV_LINE, m, t1=5.0, solver="leapfrog", n_saves=2, rtol=1e-8).settings["substeps"] == \
        math.ceil(5.0 / h_accurate)


def substep_spectral_radius(scene, model, h):
    """(spectral radius, its round-off bound) of the linearised one-substep map (y, carried rate) ↦ (y', rate') of
    the solver itself, at the scene's initial state. The line starts at rest and straight, so its lateral and
    rigid modes have zero frequency: the map has eigenvalue 1 in Jordan blocks, whose computed eigenvalues move by
    up to √(u·‖J‖) (u the unit round-off; a 2×2 block's perturbation), which differs between LAPACK kernels
    (1 + 1.6e-9 on an AMD EPYC, < 1 + 1e-9 on Intel). A growing mode must exceed that bound."""
    import jax.flatten_util

    # The plain substep loop, which forward mode differentiates (the engine picks it under diffrax.ForwardMode).
    solver, term = leapfrog(model, 1).for_adjoint(dfx.ForwardMode()), dfx.ODETerm(model.vector_field)
    y0 = model.initial_state(scene)
    z0, unravel = jax.flatten_util.ravel_pytree((y0, solver.init(term, 0.0, h, y0, scene)))

    def step(z):
        y, g = unravel(z)
        y1, _, _, g1, _ = solver.step(term, 0.0, h, y, scene, g, False)
        return jax.flatten_util.ravel_pytree((y1, g1))[0]

    jac = np.asarray(jax.jacfwd(step)(z0))
    roundoff = math.sqrt(np.finfo(float).eps * np.linalg.norm(jac, 2))
    return float(np.max(np.abs(np.linalg.eigvals(jac)))), roundoff


def test_leapfrog_stable_at_its_default_step_and_not_past_the_bound():
    # 2 s of the released line (every axial mode excited) at the default step matches Dopri8 at 1e-13 to the
    # method's error (second order: |x_h − x_ref| ≈ (4/3)|x_h − x_h/2|, allowed 2× that). The linearised step map
    # of the chain is bounded (ρ ≤ 1 + the round-off of its defective unit eigenvalues, ~1e-6 here: this point has
    # no growing physical mode) at the default step and
    # unstable (ρ > 1) at 1.1 × the bound of the chain's *actual* top eigenvalue λ (ω = |λ| = 74 s⁻¹,
    # c = −2 Re λ; `max_frequency`'s 80 s⁻¹ is an upper estimate, which is why the default has extra margin here).
    m = jt.Bead(4)
    ref = jt.simulate(KV_LINE, m, t1=2.0, solver="dopri8", rtol=1e-13, atol=1e-13, n_saves=2)
    h = jt.leapfrog_substep(80.0, 0.6)
    k = math.ceil(2.0 / h)
    x = [np.asarray(jt.simulate(KV_LINE, m, t1=2.0, solver=leapfrog(m, n), n_saves=2).positions[-1, 0])
         for n in (k, 2 * k)]
    x_ref = np.asarray(ref.positions[-1, 0])
    error, richardson = np.linalg.norm(x[0] - x_ref), 4.0 / 3.0 * np.linalg.norm(x[0] - x[1])
    assert error < 2.0 * richardson + 1e-10 and error < 1e-4 * 100.0, (error, richardson)
    lam = jacobian_eigenvalues(m, KV_LINE)
    top = lam[np.argmax(np.abs(lam))]
    h_top = jt.leapfrog_substep(abs(top), -2.0 * top.real / abs(top), safety=1.0)
    assert h < h_top
    for step in (2.0 / k, 0.99 * h_top):
        radius, roundoff = substep_spectral_radius(KV_LINE, m, step)
        assert radius <= 1.0 + roundoff, (step, radius, roundoff)
    assert substep_spectral_radius(KV_LINE, m, 1.1 * h_top)[0] > 1.01


def test_leapfrog_agrees_with_tsit5_in_orbit():
    # A 10° libration in the Hill frame (Coriolis and Kelvin–Voigt forces, αΩ_max = 0.5) for 100 s at the default
    # step, against Tsit5 at rtol 1e-12: within the leapfrog's own error (Richardson estimate as above) and 1e-6
    # of L.
    scene = libration_scene(theta_deg=10.0, alpha=0.5 / 80.0)
    m = jt.Bead(4)
    ref = np.asarray(jt.simulate(scene, m, t1=100.0, solver="tsit5", rtol=1e-12, atol=1e-12, n_saves=2)
                     .positions[-1, 0])
    lf = jt.simulate(scene, m, t1=100.0, solver="leapfrog", n_saves=2)
    half = jt.simulate(scene, m, t1=100.0, solver=leapfrog(m, 2 * lf.settings["substeps"]), n_saves=2)
    x, x2 = np.asarray(lf.positions[-1, 0]), np.asarray(half.positions[-1, 0])
    error, richardson = np.linalg.norm(x - ref) / 1000.0, 4.0 / 3.0 * np.linalg.norm(x - x2) / 1000.0
    assert error < 2.0 * richardson + 1e-11 and error < 1e-6, (error, richardson)


def test_leapfrog_refusals():
    deploying = jt.Scene(field=jt.HillFrame.from_altitude(400e3), tether=jt.Tether(100.0, 1e-3, 1e4, jt.Hooke()),
                         end_body=jt.EndBody(10.0), deployer=jt.UniformRate(1.0, 200.0))
    with pytest.raises(ValueError, match="variable length"):
        jt.simulate(deploying, "bead:4", t1=10.0, solver="leapfrog")
    orbit = libration_scene(theta_deg=1.0, alpha=1e-3)
    for spec in ("dumbbell", "hybrid:2,4"):  # no drift split (ritz:m and hermite:n have one)
        with pytest.raises(ValueError, match="leapfrog"):
            jt.simulate(orbit, spec, t1=10.0, solver="leapfrog")
        with pytest.raises(ValueError, match="'newmark' solver needs a state"):
            jt.simulate(orbit, spec, t1=10.0, solver="newmark")
    with pytest.raises(ValueError, match="ts must increase strictly from t0 to t1"):
        jt.simulate(LINE, "bead:4", t1=T1, solver="leapfrog", ts=[0.5, 1.0])
    with pytest.raises(ValueError, match="substeps"):
        jt.SubsteppedLeapfrog(jt.Bead(4).drift, 0)
    uncertainty = jt.Uncertainty({"tether.EA": jt.Uniform(5e4, 2e5)})
    with pytest.raises(ValueError, match="stiffest sample"):
        jt.monte_carlo(LINE, "bead:4", uncertainty, 4, jax.random.PRNGKey(0), t1=T1, solver="leapfrog")
    # Nor the automatic choice where it refuses the model (the dumbbell: no drift split).
    assert jt.default_solver(orbit, jt.RigidDumbbell(), np.linspace(0.0, 1.0, 11), 1e-6)[0] != "leapfrog"


def test_monte_carlo_refuses_a_step_sized_for_the_nominal_scene():
    # A sample stiffer than the nominal scene would run past RK4's stability limit (measured: EA up to 2× nominal
    # gave peak tensions 7× off, without a NaN): the sweep asks for a solver sized for its stiffest sample.
    uncertainty = jt.Uncertainty({"tether.EA": jt.Uniform(5e4, 2e5)})
    with pytest.raises(ValueError, match="stiffest sample"):
        jt.monte_carlo(LINE, "bead:4", uncertainty, 4, jax.random.PRNGKey(0), t1=T1, solver="rk4")


# ---------------------------------------------------------------------------------------------- the automatic choice
def auto(scene, model, t1, n_saves=101, rtol=1e-8, **kw):
    if isinstance(model, str):
        model = jt.model_from_spec(model, scene)
    if scene.variable_length and isinstance(model, jt.Bead):
        model = jt.DeployingBead.for_scene(scene, model.n_segments)
    return jt.default_solver(scene, model, np.linspace(0.0, t1, n_saves), rtol, **kw)


def benchmark_scene(name):
    sf = jt.load_scene(SCENES / f"{name}.toml")
    return sf.scene, sf.run.t1


@pytest.mark.parametrize("name, model", [("s4a_swing", "bead:20"), ("s4b_hang", "bead:20"), ("s1_soft", "bead:10")])
def test_auto_picks_rk4_for_stability_bound_fixed_length(name, model):
    # Lightly damped (αΩ_max ≤ 0.7) and stiff (ratio 1.3e3–5.6e3) at rtol 1e-8: rk4 at the stability step, as
    # measured cheapest (fixed_step.json), with one diffrax step per save interval and the step of
    # `stable_substep(max_rate)`; the leapfrog's slow-mode step (second order, √rtol) is shorter than a quarter of
    # it here (S4 0.44 ms against 6.4 ms, S1-soft 61 ms against 402 ms).
    scene, t1 = benchmark_scene(name)
    m = jt.model_from_spec(model, scene)
    name_, solver = auto(scene, m, t1, rtol=1e-8)
    assert name_ == "rk4" and isinstance(solver, jt.SubsteppedRK4)
    assert jt.max_rate(scene, m) == m.max_frequency(scene)
    assert solver.substeps == math.ceil((t1 / 100) / jt.stable_substep(m.max_frequency(scene)))


def test_auto_picks_the_leapfrog_where_it_needs_fewer_evaluations():
    # The leapfrog (one force evaluation a substep, LEAPFROG_EVALUATION_COST = 1.1 of rk4's) against rk4 (four),
    # each at its stability step or its slow-mode accuracy step (rtol^½ for the leapfrog, rtol^¼ for rk4). S1-stiff
    # (bead:10, one orbit): stability-bound for both at 1e-8 (15.7 ms against 40.2 ms: 70 against 99.5 evaluations
    # a second), so the leapfrog; at 1e-10 its accuracy step is 6.1 ms (180 a second), so rk4. S4a at 1e-6: the
    # leapfrog (3.05 ms stable against rk4's 6.36 ms), at 1e-8 rk4.
    stiff, t1 = benchmark_scene("s1_stiff")
    names = [auto(stiff, "bead:10", t1, rtol=r)[0] for r in (1e-6, 1e-8, 1e-10)]
    assert names == ["leapfrog", "leapfrog", "rk4"], names
    name_, solver = auto(stiff, "bead:10", t1, rtol=1e-8)
    assert isinstance(solver, jt.SubsteppedLeapfrog)
    m = jt.model_from_spec("bead:10", stiff)
    alpha_omega = float(stiff.tether.law.alpha) * m.max_frequency(stiff)
    assert solver.substeps == math.ceil((t1 / 100) / jt.leapfrog_substep(m.max_frequency(stiff), alpha_omega))
    s4a, t1_s4 = benchmark_scene("s4a_swing")
    assert [auto(s4a, "bead:20", t1_s4, rtol=r)[0] for r in (1e-6, 1e-8)] == ["leapfrog", "rk4"]


@pytest.mark.parametrize("name", ["s2_deploy", "s3_retrieve"])
def test_auto_picks_tsit5_for_variable_length(name):
    scene, t1 = benchmark_scene(name)
    for model in ("bead:4", "bead:10", "dumbbell"):
        for rtol in (1e-5, 1e-9):
            assert auto(scene, model, t1, rtol=rtol)[0] == "tsit5", (model, rtol)


def test_auto_picks_kvaerno5_for_a_stiff_model_in_one_solve_over_a_changing_length():
    # hermite:n runs one solve over the whole deployment (no remeshing restarts): stability-bound and stiff, it gets
    # Kvaerno5 even where its exit element is lightly damped: S3-taut with α = 0.05 s, damping factor 4.8 <
    # HEAVY_DAMPING_VARIABLE, where bead:N's rule would give Tsit5 (measured on an earlier S3-taut of that factor:
    # 1.3 s against 12 s at rtol 1e-6 on the 10 km → 2 km part). S3-taut itself (α = 0.1 s) reads 10.0.
    s3_taut, t1_s3 = benchmark_scene("s3_taut")
    light = eqx.tree_at(lambda s: s.tether.law.alpha, s3_taut, 0.05)
    for name, (scene, t1) in [("s2_taut", benchmark_scene("s2_taut")), ("s3_taut", (s3_taut, t1_s3)),
                              ("s3_taut, α = 0.05 s", (light, t1_s3))]:
        model = jt.model_from_spec("hermite:2", scene)
        assert jt.stiffness_ratio(scene, model) > 2e5
        for rtol in (1e-5, 1e-8):
            assert auto(scene, model, t1, rtol=rtol)[0] == "kvaerno5", (name, rtol)


def test_auto_picks_kencarp4_for_a_model_with_a_stiff_part():
    # strain:10 declares its axial part stiff (experiments/results/strain_auto.json, one run): on S1-stiff (ratio
    # 5.6e4) KenCarp4 at rtol 1e-6 and 1e-8 (0.12 s and 0.41 s against rk4's 0.98 s and 1.09 s), rk4 at 1e-10
    # (1.0 s against 2.0 s); on S1-soft (5.6e3) a fixed step at every rtol (the leapfrog at 1e-6: fewer force
    # evaluations than rk4, test_auto_picks_the_leapfrog_where_it_needs_fewer_evaluations); on S2-taut (a
    # deployment) KenCarp4 at any rtol
    # (0.11 s against Tsit5's 56 s at 1e-6). bead:10 on the same scenes is unchanged (it declares no stiff part).
    stiff, t1 = benchmark_scene("s1_stiff")
    assert [auto(stiff, "strain:10", t1, rtol=r)[0] for r in (1e-6, 1e-8, 1e-10)] == ["kencarp4", "kencarp4", "rk4"]
    assert auto(stiff, "strain:10", t1, rtol=1e-8, sweep=True)[0] == "kencarp4"
    assert auto(stiff, "bead:10", t1, rtol=1e-6)[0] == "leapfrog"  # a fixed step (the test above)
    soft, t1_soft = benchmark_scene("s1_soft")
    assert [auto(soft, "strain:10", t1_soft, rtol=r)[0] for r in (1e-6, 1e-8)] == ["leapfrog", "rk4"]
    deploying, t1_deploying = benchmark_scene("s2_taut")
    model = jt.model_from_spec("strain:10", deploying).sized_for(deploying)
    assert [auto(deploying, model, t1_deploying, rtol=r)[0] for r in (1e-5, 1e-10)] == ["kencarp4", "kencarp4"]


def test_auto_picks_kvaerno5_for_heavy_damping():
    # α = 4 s on light beads (bead:5: Ω_max = 100 rad/s, αΩ = 400): the damping rate αΩ² = 4e4 s⁻¹ sets any
    # explicit step. Fixed length and a deployment alike go implicit.
    scene = libration_scene(theta_deg=1.0)
    rate = jt.max_rate(scene, jt.Bead(5))
    omega = jt.Bead(5).max_frequency(scene)
    assert math.isclose(rate, 4.0 * omega**2, rel_tol=1e-4)
    assert auto(scene, "bead:5", 6000.0)[0] == "kvaerno5"
    deploying = jt.Scene(scene.field, scene.tether, scene.end_body, deployer=jt.UniformRate(0.5, 1500.0))
    assert auto(deploying, "bead:5", 1000.0)[0] == "kvaerno5"
    # Light damping on the same stiff line: a fixed step at fixed length (the leapfrog: stability-bound, fewer
    # evaluations than rk4), Tsit5 for the deployment.
    light = jt.Scene(scene.field, jt.Tether(1000.0, 1e-4, 1e4, jt.KelvinVoigt(1e-3)), scene.end_body,
                     initial=scene.initial)
    assert jt.max_rate(light, jt.Bead(5)) == jt.Bead(5).max_frequency(light)
    assert auto(light, "bead:5", 6000.0)[0] == "leapfrog"
    light_deploying = jt.Scene(light.field, light.tether, light.end_body, deployer=jt.UniformRate(0.5, 1500.0))
    assert auto(light_deploying, "bead:5", 1000.0)[0] == "tsit5"
    # The Ritz model on the heavily damped line goes implicit too (tests/test_ritz.py's libration runs).
    assert auto(scene, jt.Ritz(3), 2.2 * 2 * math.pi / (math.sqrt(3) * OMEGA), n_saves=401)[0] == "kvaerno5"


def test_auto_picks_rk4_for_the_stiff_light_hard_case():
    # tests/test_hard_cases.py: EA 1e7 N on 1e-3 kg/m (bead:10 on 100 m), stiffness ratio 1.8e7, α = 1e-4 s
    # damping the top mode critically (αΩ = 2): explicit, at the damping-aware stability step.
    scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(100.0, 1e-3, 1e7, jt.KelvinVoigt(1e-4)), jt.EndBody(10.0),
                     initial=jt.Equilibrium(math.radians(10.0)))
    assert auto(scene, jt.Bead(10), 20.0, n_saves=21, rtol=1e-6)[0] == "rk4"


def test_rk4_step_is_damping_aware():
    # Past critical damping of the top mode the fast real root |s| ≈ αΩ² bounds RK4: 'rk4' takes that step.
    from jtether._choice import resolve_solver as _resolve_solver

    scene, model = libration_scene(theta_deg=1.0), jt.Bead(5)
    _, solver = _resolve_solver("rk4", scene, model, np.linspace(0.0, 1.0, 2))
    assert solver.substeps == math.ceil(1.0 / jt.stable_substep(jt.max_rate(scene, model)))
    assert solver.substeps > 300 * math.ceil(1.0 / jt.stable_substep(model.max_frequency(scene)))


def test_auto_when_the_stability_step_is_not_small_against_the_slow_motion():
    # The elastic dumbbell on S1-soft: Ω = 0.4 rad/s, ratio 354. At rtol 1e-7 rk4's stability step (6.4 s) keeps
    # the libration phase error below rtol over the orbit; at 1e-9 it does not (the accuracy step is 4.4 s), so
    # the run is accuracy-bound and an error-controlled explicit solver is chosen.
    scene, t1 = benchmark_scene("s1_soft")
    assert auto(scene, "dumbbell:elastic", t1, rtol=1e-7)[0] == "rk4"
    assert auto(scene, "dumbbell:elastic", t1, rtol=1e-9)[0] == "tsit5"
    assert auto(scene, "dumbbell", t1)[0] == "tsit5"  # ratio 2: never stiff


def test_auto_without_usable_save_times_or_in_a_sweep():
    # No save times (or a sweep): rk4 is not available; S1-stiff (ratio 5.6e4 > 2e4) goes to Kvaerno5 at
    # rtol ≥ 1e-7, to Dopri8 at ≤ 1e-9; S4 (ratio 1.3e3) to Tsit5.
    scene, t1 = benchmark_scene("s1_stiff")
    model = jt.Bead(10)
    assert jt.default_solver(scene, model, None, 1e-7)[0] == "kvaerno5"
    assert jt.default_solver(scene, model, None, 1e-9)[0] == "dopri8"
    assert auto(scene, model, t1, rtol=1e-7, sweep=True)[0] == "kvaerno5"
    s4, t1_s4 = benchmark_scene("s4a_swing")
    assert auto(s4, "bead:20", t1_s4, sweep=True)[0] == "tsit5"
    # Save times that do not start at t0: simulate's 'auto' does not pick rk4 (which steps from save to save).
    from jtether._choice import resolve_solver as _resolve_solver

    assert _resolve_solver("auto", LINE, jt.Bead(4), np.linspace(0.0, T1, 11), 1e-6, t0=0.0, t1=T1)[0] == "leapfrog"
    assert _resolve_solver("auto", LINE, jt.Bead(4), np.array([0.5, T1]), 1e-6, t0=0.0, t1=T1)[0] == "tsit5"


def test_auto_in_monte_carlo_never_picks_rk4():
    # The sweep's 'auto' is decided on the nominal scene with sweep=True (checked before anything compiles).
    from jtether._prepare import prepare

    for name, expected in (("s1_stiff", "kvaerno5"), ("s4a_swing", "tsit5")):
        scene, t1 = benchmark_scene(name)
        settings = prepare(scene, "bead:10", t1=t1, n_saves=101, solver="auto", rtol=1e-7, atol=1e-7,
                           max_steps=1000, sweep=True).settings
        assert settings["solver"] == expected, (name, settings["solver"])


def test_auto_reruns_where_a_fixed_step_cannot_show_its_tolerance():
    # S4a (a 100 m line released horizontal in gravity, bead:20, 5 s): its swing excites axial modes that a
    # stability-bound step does not resolve. rk4's local error estimate (the embedded third-order difference
    # h(k₄ − k₅)/6 of the positions, in tether lengths) reads 2.9e-7, 16× its actual error (1.8e-8, against Dopri8
    # at 1e-12); the leapfrog's (the sum of the central-difference scheme's local errors h²/6·Δa) 1.7e-5, 20× its
    # error (8.5e-7). At rtol 1e-5 the automatic choice takes the leapfrog (fewer evaluations), whose estimate
    # exceeds rtol (its limit): it reruns with Dopri8; rk4 by name stands (limit 0.05 × rtol); at 1e-8 the choice
    # is rk4, which reruns with Dopri8, its error within 10× rtol; rk4 asked for by name at 1e-8 warns.
    f = jt.load_scene(SCENES / "s4a_swing.toml")
    run = lambda **kw: jt.simulate(f.scene, "bead:20", t1=5.0, n_saves=51, **kw)  # noqa: E731
    reference = run(solver="dopri8", rtol=1e-12, atol=1e-12)

    def error(traj):
        return float(np.max(np.linalg.norm(np.asarray(traj.positions[:, 0] - reference.positions[:, 0]), axis=-1))
                     / 100.0)

    loose = run(rtol=1e-5, atol=1e-5)
    assert loose.settings["solver"] == "dopri8" and "leapfrog's error estimate" in loose.settings["fallback"]
    assert 1e-5 < loose.stats["leapfrog_error_estimate"] < 3e-5 and error(loose) < 10 * 1e-5, error(loose)
    fixed = run(solver="rk4", rtol=1e-5, atol=1e-5)
    assert 1e-7 < fixed.stats["error_estimate"] < 5e-7 and error(fixed) < fixed.stats["error_estimate"]
    tight = run(rtol=1e-8, atol=1e-8)
    assert tight.settings["solver"] == "dopri8" and "rk4's largest local error estimate" in tight.settings["fallback"]
    assert error(tight) < 10 * 1e-8, error(tight)
    with pytest.warns(UserWarning, match="exceeds 0.05 × rtol"):
        run(solver="rk4", rtol=1e-8, atol=1e-8)
    # Below rtol 1e-8 the slack spells of this class were not measured within 10 × rtol (S4a run on to 20 s ended
    # 15 × rtol off at 1e-10): the line starts slack, so the run says so.
    with pytest.warns(UserWarning, match="below the 1e-08 down to which this class of slack spells"):
        run(rtol=1e-10, atol=1e-10)
