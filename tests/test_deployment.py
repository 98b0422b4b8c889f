"""Variable length: deployment and retrieval with beads inserted and removed (docs/references.md §3 for the dumbbell)."""

import warnings
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import jtether as jt
from helpers import OMEGA, THETA_STAR, exponential_deployment, exponential_deployment_t1


def tether(length):
    # Light and stiff, heavy end mass: ρL/M ≤ 2e-3 over the run, so the bead model should follow the dumbbell.
    return jt.Tether(length, 1e-4, 1e4, jt.KelvinVoigt(1.0))


def deployment_scene():
    # 100 m → 2 km at L̇/L = 0.3ω from the dumbbell's steady angle θ* (the line of `tether`).
    return exponential_deployment(100.0)


RETRIEVAL_RATE = -0.1  # m/s


def retrieval_scene():
    # Started 1° from the quasi-steady offset 2L̇/(3ωL) of the linearised dumbbell (−1.7° at 2 km).
    theta0 = 2 * RETRIEVAL_RATE / (3 * OMEGA * 2000.0) + np.radians(1.0)
    return jt.Scene(jt.HillFrame(OMEGA), tether(2000.0), jt.EndBody(100.0), initial=jt.Equilibrium(theta0),
                    deployer=jt.UniformRate(RETRIEVAL_RATE, 800.0))


DEPLOY_T1 = exponential_deployment_t1(100.0)  # just before the kink where the deployment stops
RETRIEVE_T1 = 0.999 * 1200.0 / abs(RETRIEVAL_RATE)


@pytest.fixture(scope="module")
def deployment_runs():
    scene = deployment_scene()
    # rtol 1e-8: the budget closes to 1.4e-9 of the deployer work (3e-11 at 1e-9, for twice the run time).
    kw = dict(t1=DEPLOY_T1, n_saves=101, rtol=1e-8, atol=1e-8)
    return scene, jt.simulate(scene, "bead:10", **kw), jt.simulate(scene, "dumbbell", **kw)


@pytest.fixture(scope="module")
def retrieval_runs():
    scene = retrieval_scene()
    kw = dict(t1=RETRIEVE_T1, n_saves=401, rtol=1e-8, atol=1e-8)
    return scene, jt.simulate(scene, "bead:10", **kw), jt.simulate(scene, "dumbbell", **kw)


def test_exponential_deployment_holds_the_steady_angle(deployment_runs):
    # sin 2θ* = 4κ/(3ω): started at θ*, both models must stay there (the dumbbell to its integration error; the
    # bead model to its tether-mass and elasticity effects, asked within 1e-3 rad).
    _, bead, dumbbell = deployment_runs
    assert np.max(np.abs(np.asarray(dumbbell.theta) - THETA_STAR)) < 1e-6
    assert np.max(np.abs(np.asarray(bead.theta) - THETA_STAR)) < 1e-3


def test_insertion_counts_follow_the_thresholds(deployment_runs, retrieval_runs):
    # With n active segments, a bead is inserted when L > (n − 1 + 1.5)ℓ and removed when L < (n − 1 + 0.4)ℓ:
    # so at the final length L_f a monotone deployment ends with the least n such that L_f ≤ (n + 0.5)ℓ, and a
    # monotone retrieval with the greatest n such that L_f ≥ (n − 0.6)ℓ.
    for scene, bead, _ in (deployment_runs, retrieval_runs):
        model = jt.DeployingBead.for_scene(scene, 10)
        ell = model.segment_length
        start = model.initial_active
        final_length = float(bead.length[-1])
        if float(bead.length[-1]) > float(bead.length[0]):
            final = max(start, int(np.ceil(final_length / ell - model.insert_above + 1)))
            assert (bead.stats["inserted"], bead.stats["removed"]) == (final - start, 0)
        else:
            final = min(start, int(np.floor(final_length / ell - model.remove_below)) + 1)
            assert (bead.stats["inserted"], bead.stats["removed"]) == (0, start - final)
        assert abs(bead.stats["inserted"] - bead.stats["removed"]) >= 5
        n_active = np.asarray(bead.active.sum(-1)) - 1
        assert n_active[-1] == final
        eta = np.asarray(bead.length) - (n_active - 1) * ell
        assert np.all(eta <= model.insert_above * ell * (1 + 1e-9))
        assert np.all((eta >= model.remove_below * ell * (1 - 1e-9)) | (n_active == 1))


def test_mass_conservation_and_energy_budget(deployment_runs, retrieval_runs):
    for scene, bead, _ in (deployment_runs, retrieval_runs):
        # The nodes plus the half segment at the deployer carry exactly ρL(t): round-off only.
        rho_L = float(scene.tether.density) * np.asarray(bead.length)
        assert np.max(np.abs(np.asarray(bead.tether_mass) - rho_L)) < 1e-13 * rho_L.max()
        # Energy budget: Jacobi energy change = −dissipation + deployer work + remesh jumps, to solver tolerance.
        budget = np.asarray(bead.budget)
        work = np.max(np.abs(np.asarray(bead.deployer_work)))
        assert np.max(np.abs(budget - budget[0])) < 1e-7 * work
        # The energy jumps at insertions/removals are a discretisation error: small against the deployer work.
        assert abs(float(bead.remesh_energy[-1])) < 1e-3 * work
        active = np.asarray(bead.active[:, 1:])  # segments that exist
        assert np.all(np.isfinite(np.asarray(bead.tensions)))
        assert np.min(np.where(active, np.asarray(bead.tensions), np.inf)) > 0.0


def test_retrieval_libration_grows_as_one_over_length(retrieval_runs):
    # Linearised dumbbell at uniform rate (L'' = 0): θ = [2L̇/(3ω) + A cos(√3ωt + c)]/L, so
    # u = θL − 2L̇/(3ω) oscillates with constant amplitude while θ grows as 1/L (here 2.5-fold, to 2.5° about
    # an offset of 4.2°: the nonlinear terms, ~θ²/6, stay near 0.2%).
    scene, bead, dumbbell = retrieval_runs
    rate = float(scene.deployer.rate)
    for traj, tol in ((dumbbell, 0.01), (bead, 0.02)):
        u = np.asarray(traj.theta) * np.asarray(traj.length) - 2 * rate / (3 * OMEGA)
        half = len(u) // 2
        first, last = np.max(np.abs(u[:half])), np.max(np.abs(u[half:]))
        assert abs(last / first - 1) < tol, (first, last)
    assert np.max(np.abs(np.asarray(bead.theta - dumbbell.theta))) < 0.05 * np.max(np.abs(np.asarray(dumbbell.theta)))


def test_capacity_too_small_is_refused():
    with pytest.raises(ValueError, match=r"capacity 3 is too small.*needs capacity ≥ 10"):
        jt.simulate(deployment_scene(), "bead:10", t1=100.0, capacity=3)


@pytest.mark.slow
def test_deployment_from_one_segment_at_speed():
    # Slow (20 s): tests/test_hard_cases.py's deployment from one segment (10 m → 100 m, a bead every 3 s) runs by
    # default. 10 m deployed, paid out at 5 m/s to 100 m with 10 m segments: a bead every 2 s from the first second.
    scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(10.0, 1e-3, 1e4, jt.KelvinVoigt(0.01)), jt.EndBody(10.0),
                     deployer=jt.UniformRate(5.0, 100.0))
    # The line outruns the gravity gradient's pull (3mω²L ≤ 4 mN) and goes slack after 19 s: auto says so.
    with pytest.warns(UserWarning, match="the line was slack at the saves"):
        traj = jt.simulate(scene, "bead:10", t1=30.0, n_saves=61, rtol=1e-7, atol=1e-7)
    assert np.all(np.isfinite(np.asarray(traj.positions)))
    assert traj.stats["inserted"] == 9 and float(traj.length[-1]) == 100.0
    # The end body keeps (almost) the pay-out speed: nothing brakes it but the tiny gravity gradient.
    assert abs(float(np.linalg.norm(traj.end_velocity[-1])) - 5.0) < 0.5


@pytest.mark.slow  # 19 s of compiles; a guard on the compile cache, not on the physics
def test_variable_length_runs_reuse_their_compile():
    from jtether import _solve

    scene = jt.Scene(jt.HillFrame(OMEGA), tether(100.0), jt.EndBody(100.0), deployer=jt.UniformRate(0.5, 300.0))
    first = jt.simulate(scene, "bead:3", t1=200.0, n_saves=5)
    cached = len(_solve._COMPILED)
    other = jt.Scene(jt.HillFrame(OMEGA), tether(100.0), jt.EndBody(80.0), deployer=jt.UniformRate(0.6, 300.0))
    second = jt.simulate(other, "bead:3", t1=200.0, n_saves=5)
    assert len(_solve._COMPILED) == cached and second.stats["compile_seconds"] == 0.0
    # Both pass 1.5ℓ = 150 m (ℓ = 100 m) and no further: the cached executable ran the insertion too.
    assert first.stats["inserted"] == second.stats["inserted"] == 1
    assert not np.allclose(first.positions, second.positions)


def test_tolerance_is_relative_to_the_deployed_length():
    # A taut deployment 100 m → 4 km (S2-taut's line and rate, bead:4: ℓ = 1 km). Its state is scaled by the
    # longest length, so an atol in those units would be 40× looser on the first 100 m than asked (there the line
    # stretches 0.5 mm): applied relative to the deployed length at each solve, the automatic solver (Tsit5: the
    # top mode lightly damped) at rtol = atol = 1e-5 keeps the end body within 10 × rtol of L(t) at every save of a
    # run at 1e-8 (whose own error is ~1e-10 of L; measured 1.1e-6 of L, 0.11 × rtol, where the atol in the scaled
    # units gave 5.2e-4, 52 × rtol, with the line slack at the first save) and the line taut.
    scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(100.0, 3.3e-4, 2e4, jt.KelvinVoigt(0.1)), jt.EndBody(25.0),
                     initial=jt.Equilibrium(0.5 * np.arcsin(0.4)), deployer=jt.Exponential(0.3 * OMEGA, 4000.0))
    kw = dict(t1=0.999 * np.log(40.0) / (0.3 * OMEGA), n_saves=21)
    reference = jt.simulate(scene, "bead:4", rtol=1e-8, atol=1e-8, **kw)
    traj = jt.simulate(scene, "bead:4", rtol=1e-5, atol=1e-5, **kw)
    assert traj.settings["solver"] == "tsit5"
    error = np.linalg.norm(np.asarray(traj.positions[:, 0] - reference.positions[:, 0]), axis=-1)
    assert np.max(error / np.asarray(reference.length)) < 10 * 1e-5
    assert np.min(np.asarray(traj.tension_platform)[1:]) > 0.0


def test_a_slack_run_of_changing_length_warns():
    # S2-taut's deployment at L̇/L = 2ω instead of 0.3ω: the pay-out's acceleration κ²L exceeds what the gravity
    # gradient (3ω²L at most) can give the end body, so the line is slack from the start. With no error estimate
    # over a run of changing length, the automatic solver says so where the saves show a slack spell (every
    # tolerance miss measured on deployments and retrievals had one) and records the spells; S2-taut itself, taut,
    # gives no warning.
    taut_file = jt.load_scene(Path(__file__).parent.parent / "examples" / "scenes" / "s2_taut.toml")
    fast = eqx.tree_at(lambda s: s.deployer.kappa, taut_file.scene, jnp.asarray(2.0 * OMEGA))
    with pytest.warns(UserWarning, match=r"the line was slack at the saves .* first from t = 0 s"):
        slack = jt.simulate(fast, "dumbbell", t1=0.99 * np.log(200.0) / (2.0 * OMEGA), n_saves=41)
    assert slack.settings["slack_spells"][0][1] > 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        taut = jt.simulate(taut_file.scene, "dumbbell", t1=taut_file.run.t1, n_saves=41)
    assert taut.settings["slack_spells"] == []
