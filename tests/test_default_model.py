"""The default model rule (`jt.default_model`, docs/benchmark.md "The default model") and `max_rate`'s slack mode.

The rule's estimates are fits to experiments/model_resolution.py. These tests check its logic without solving
(the slack classes, minimality of the choice, the refusals and warnings), and, on a scene used in no fit, that
the model `simulate(model="auto")` picks meets the accuracy asked, with an estimate that bounds the measured
error and is not loose by more than 2×.
"""

import math
import warnings
from pathlib import Path

import equinox as eqx
import numpy as np
import pytest

import jtether as jt
from helpers import jacobian_eigenvalues
from jtether import _default_model as rule

SCENES = Path(__file__).resolve().parents[1] / "examples" / "scenes"


def scene_file(name):
    return jt.load_scene(SCENES / f"{name}.toml")


def hanging(strain):
    """A 200 m line hanging at rest, straight, at `strain` (static mean 4.3e-4, least 3.9e-4)."""
    return jt.Scene(field=jt.UniformGravity(),
                    tether=jt.Tether(length=200.0, density=0.02, EA=5e5, law=jt.KelvinVoigt(alpha=5e-3)),
                    end_body=jt.EndBody(mass=20.0), initial=jt.StraightLine(direction=(0, 0, 1.0), strain=strain))


def test_slack_classes():
    """Taut: equilibrium starts below the libration bound; a straight start at rest along the vertical whose
    axial oscillation stays above zero strain. Slack otherwise, with the reason."""
    assert jt.slack_reason(scene_file("s1_soft").scene) is None
    assert jt.slack_reason(scene_file("s4b_hang").scene) is None
    assert "swing" in jt.slack_reason(scene_file("s4a_swing").scene)
    assert "length changes" in jt.slack_reason(scene_file("s2_deploy").scene)
    assert jt.slack_reason(hanging(4.3e-4)) is None
    assert "recoil" in jt.slack_reason(hanging(2e-3))
    assert "drops into its stretch" in jt.slack_reason(hanging(0.0))
    # In orbit the rigid dumbbell's least tension over a libration of amplitude A is 3cos²A of the static 3.
    orbit = scene_file("s1_soft").scene
    wide = eqx.tree_at(lambda s: s.initial, orbit, jt.Equilibrium(theta=math.radians(70.0)))
    assert jt.slack_reason(wide) is not None
    assert jt.slack_reason(eqx.tree_at(lambda s: s.initial, orbit, jt.Equilibrium(theta=math.radians(60.0)))) is None


@pytest.mark.parametrize("name", ["s1_soft", "s1_stiff", "s4b_hang"])
def test_choice_is_the_cheapest_that_meets_the_accuracy(name):
    """The chosen model's estimate (times the margin) meets the accuracy, and every cheaper candidate's does
    not: the rigid dumbbell, then the elastic one, then bead:N with fewer beads."""
    sf = scene_file(name)
    scene, t1 = sf.scene, float(sf.run.t1)
    cheaper = [jt.RigidDumbbell(), jt.ElasticDumbbell()]
    for accuracy in (1e-3, 1e-4, 1e-5, 1e-6):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # none of these is beyond the bead cap
            model = jt.default_model(scene, t1, accuracy)
        assert rule.SAFETY * jt.model_error_estimate(scene, model, t1) <= accuracy
        if isinstance(model, jt.Bead):
            if model.n_segments > rule.MIN_BEADS:
                assert rule.SAFETY * jt.model_error_estimate(scene, jt.Bead(model.n_segments - 1), t1) > accuracy
            tried = cheaper
        else:
            tried = cheaper[: [type(m) for m in cheaper].index(type(model))]
        for candidate in tried:
            try:
                candidate.check_scene(scene)
            except ValueError:
                continue
            assert rule.SAFETY * jt.model_error_estimate(scene, candidate, t1) > accuracy


def test_beyond_the_fits_the_rule_warns_and_takes_the_cap():
    sa, s2 = scene_file("s4a_swing"), scene_file("s2_deploy")
    with pytest.warns(UserWarning, match="no bead count up to 64"):
        assert jt.default_model(sa.scene, 5.0, 1e-6).spec == "bead:64"
    with pytest.warns(UserWarning, match="no bead count up to 16"):
        assert jt.default_model(s2.scene, 6000.0, 1e-6).spec == "bead:16"
    with pytest.warns(UserWarning, match="no calibrated error estimate.*recoil"):
        assert jt.default_model(hanging(2e-3), 8.0, 1e-3).spec == "bead:64"
    with pytest.raises(ValueError, match="no error estimate for dumbbell:elastic where the line can go slack"):
        jt.model_error_estimate(sa.scene, "dumbbell:elastic", 5.0)
    with pytest.raises(ValueError, match="no error estimate for ritz:3"):
        jt.model_error_estimate(scene_file("s1_soft").scene, "ritz:3", 100.0)


@pytest.mark.parametrize("accuracy", [0.0, -1e-6, float("nan"), 2.0])
def test_bad_accuracy_is_refused_before_compiling(accuracy):
    scene = scene_file("s1_soft").scene
    with pytest.raises(ValueError, match="accuracy"):
        jt.simulate(scene, t1=10.0, accuracy=accuracy)


def test_scene_file_accuracy():
    text = (SCENES / "s1_soft.toml").read_text()
    assert jt.parse_scene(text.replace("[run]", "[run]\naccuracy = 1e-4")).run.accuracy == 1e-4
    with pytest.raises(ValueError, match="run.accuracy"):
        jt.parse_scene(text.replace("[run]", "[run]\naccuracy = 0.0"))


@pytest.mark.slow
def test_auto_model_meets_the_accuracy_on_a_held_out_scene():
    """Slow (30 s; the default run is at its 10-minute budget: 9 min 25 s and 10 min 10 s on two fresh clones).
    A scene in no fit (5 km at 800 km, ρL/M = 1, out-of-plane start, 2 orbits; H1 of model_resolution.py):
    simulate(model='auto', accuracy=1e-5) picks bead:2; its end body at t1 is within 1e-5 of L of the continuum
    (Richardson from bead:4 and bead:8, whose own error is O(1e-9)); the estimate is above the measured error and
    within 2× of it (measured there: 1.22×)."""
    scene = jt.Scene(field=jt.HillFrame.from_altitude(800e3),
                     tether=jt.Tether(length=5000.0, density=2e-3, EA=5e4, law=jt.KelvinVoigt(alpha=0.2)),
                     end_body=jt.EndBody(mass=10.0),
                     initial=jt.Equilibrium(theta=math.radians(20.0), phi=math.radians(10.0)))
    t1, accuracy = 2 * 2 * math.pi / float(scene.field.mean_motion), 1e-5
    auto = jt.simulate(scene, t1=t1, n_saves=2, accuracy=accuracy)
    assert auto.settings["model"] == "bead:2" and auto.settings["model_rule"] == "auto"
    ends = {n: np.asarray(jt.simulate(scene, f"bead:{n}", t1=t1, n_saves=2, solver="dopri8", rtol=1e-11,
                                      atol=1e-11).end_position[-1]) for n in (4, 8)}
    continuum = ends[8] + (ends[8] - ends[4]) / 3.0
    error = float(np.linalg.norm(np.asarray(auto.end_position[-1]) - continuum) / 5000.0)
    estimate = auto.settings["model_error_estimate"]
    assert error <= accuracy
    assert error <= estimate <= 2.0 * error


def test_max_rate_bounds_the_slack_mode_of_a_dashpot():
    """A dashpot law damps a slack segment without stiffness, so its mode decays at α·λ(K/m), above the taut
    root when αΩ > 1; `max_rate` must bound it (rk4's step is sized from it). Jacobian of bead:4 with every
    segment compressed 1 %, αΩ_max = 1.5."""
    base = scene_file("s4a_swing").scene
    model = jt.Bead(4)
    omega = model.max_frequency(base)
    scene = eqx.tree_at(lambda s: s.tether.law, base, jt.Dashpot(alpha=1.5 / omega))
    nodes = np.zeros((5, 3))
    nodes[:, 2] = np.linspace(99.0, 0.0, 5)  # end body first, platform last: 99 m of a 100 m line
    state = eqx.tree_at(lambda s: s.initial, scene, jt.ExplicitNodes(positions=nodes, velocities=np.zeros((5, 3))))
    # The state is scaled, the time is not: the Jacobian's eigenvalues are rates in 1/s.
    fastest = float(np.max(np.abs(jacobian_eigenvalues(model, state))))
    assert fastest <= jt.max_rate(scene, model) * (1 + 1e-9)
    # α·λ_max(K/m) = (1.5/Ω)(2 + √2)k/m ≈ 1.28Ω here; the taut root is Ω (αΩ ≤ 2): the slack mode binds.
    assert fastest > 1.2 * omega


def damped_s1_stiff():
    """S1-stiff's line with S2-taut's damping (Kelvin–Voigt α = 0.1 s): bead:N's top axial mode is overdamped
    from N = 4 (αΩ_max > 2)."""
    sf = scene_file("s1_stiff")
    return eqx.tree_at(lambda s: s.tether.law, sf.scene, jt.KelvinVoigt(0.1)), float(sf.run.t1)


def test_strain_estimate_is_the_midpoint_share_of_the_beads():
    # The strain chain's beads sit at the segments' midpoints: at a fixed length in orbit its estimate is
    # MIDPOINT_FIXED (0.55) of bead:N's (measured 0.42–0.50 of bead:N's error, experiments/strain_niche.py); under
    # a changing length bead:N's own; on the ground none (not calibrated there).
    scene, t1 = damped_s1_stiff()
    for n in (4, 10):
        assert math.isclose(jt.model_error_estimate(scene, f"strain:{n}", t1),
                            rule.MIDPOINT_FIXED * jt.model_error_estimate(scene, f"bead:{n}", t1), rel_tol=1e-12)
    deploying = scene_file("s2_taut")
    assert jt.model_error_estimate(deploying.scene, "strain:8", deploying.run.t1) == jt.model_error_estimate(
        deploying.scene, "bead:8", deploying.run.t1)
    with pytest.raises(ValueError, match="on the ground"):
        jt.model_error_estimate(scene_file("s4b_hang").scene, "strain:8", 5.0)


def test_auto_takes_the_strain_model_where_the_bead_chain_is_overdamped():
    # docs/benchmark.md "Where the strain model is the cheapest": with the solver automatic too (rtol given) and
    # at rtol ≥ 1e-8, an overdamped bead:N gives way to strain:M under KenCarp4, M from the strain estimate.
    scene, t1 = damped_s1_stiff()
    assert jt.default_model(scene, t1, 1e-9).spec == "bead:14"  # the solver is the caller's
    assert jt.default_model(scene, t1, 1e-9, rtol=1e-8).spec == "strain:10"
    assert jt.default_model(scene, t1, 1e-9, rtol=1e-10).spec == "bead:14"  # KenCarp4 loses to rk4 there
    strain = jt.default_model(scene, t1, 1e-9, rtol=1e-8)
    assert 1.5 * jt.model_error_estimate(scene, strain, t1) <= 1e-9
    assert 1.5 * jt.model_error_estimate(scene, f"strain:{strain.n_segments - 1}", t1) > 1e-9  # the fewest
    assert jt.default_solver(scene, strain, np.linspace(0.0, t1, 101), 1e-8)[0] == "kencarp4"
    # Light damping (S1-stiff as it is: bead:14's top mode is not overdamped) keeps the beads, as does a scene
    # the strain model refuses (a free platform).
    light = scene_file("s1_stiff").scene
    assert jt.default_model(light, t1, 1e-9, rtol=1e-8).spec == "bead:14"
    free = eqx.tree_at(lambda s: s.platform, scene, jt.Platform(False, 1e4))
    assert jt.default_model(free, t1, 1e-9, rtol=1e-8).spec.startswith("bead:")
    with pytest.raises(ValueError, match="rtol"):
        jt.default_model(scene, t1, 1e-9, rtol=float("nan"))


@pytest.mark.slow
def test_auto_strain_pick_meets_the_accuracy():
    # The damped S1-stiff at accuracy 1e-8 with the solver automatic (rtol 1e-8): strain:4 under KenCarp4; its end
    # body at t1 within 1e-8 of L of hermite:4 under Kvaerno5 at rtol 1e-11 (the converged line: lumping ~1e-10).
    # Slow: the hermite reference.
    scene, t1 = damped_s1_stiff()
    auto = jt.simulate(scene, t1=t1, n_saves=2, accuracy=1e-8, rtol=1e-8, atol=1e-8)
    assert (auto.settings["model"], auto.settings["solver"]) == ("strain:4", "kencarp4")
    reference = jt.simulate(scene, "hermite:4", t1=t1, n_saves=2, solver="kvaerno5", rtol=1e-11, atol=1e-11)
    error = float(np.linalg.norm(np.asarray(auto.end_position[-1] - reference.end_position[-1]))) / 20000.0
    assert error <= 1e-8, error


# ------------------------------------------------------------------------------- variable length: hermite:n
def exponential_deployment(ratio, length=200.0, final=5000.0, density=5e-4, mass=50.0, theta=None, deployer=None):
    """An exponential profile at L̇/L = ratio·ω from the massless dumbbell's steady angle (sin 2θ = 4κ/(3ω))."""
    omega = float(jt.HillFrame.from_altitude(400e3).mean_motion)
    kappa = ratio * omega
    theta = 0.5 * math.asin(4.0 * kappa / (3.0 * omega)) if theta is None else theta
    return jt.Scene(field=jt.HillFrame(omega), tether=jt.Tether(length, density, 2e4, jt.KelvinVoigt(0.1)),
                    end_body=jt.EndBody(mass), initial=jt.Equilibrium(theta=theta),
                    deployer=deployer or jt.Exponential(kappa, final))


def test_rigid_deployment_holds_the_steady_angle_and_its_tension():
    """At L̇/L = κ from the steady angle the rigid dumbbell keeps θ* (sin 2θ* = 4κ/(3ω)) and its tension is
    M L(3ω²cos²θ* − κ²), i.e. cos²θ* − κ²/(3ω²) of the static 3ω²LM: deployment or retrieval. RK4 at hω ≤ 0.05
    errs ~1e-9 over these runs; the checks allow 1e-7."""
    from jtether._tautness import rigid_deployment

    for ratio in (0.3, -0.2):
        scene = exponential_deployment(ratio, length=1000.0, final=8000.0 if ratio > 0 else 300.0)
        t1 = math.log((8000.0 if ratio > 0 else 300.0) / 1000.0) / (ratio * float(scene.field.mean_motion)) - 30.0
        rigid = rigid_deployment(scene, 0.0, t1)
        steady = 0.5 * math.asin(4.0 * ratio / 3.0)
        assert abs(rigid.largest_angle - abs(steady)) < 1e-7
        assert abs(rigid.least_tension_ratio - (math.cos(steady) ** 2 - ratio**2 / 3.0)) < 1e-7


def test_rigid_deployment_sees_slack_and_tumbling():
    """S2 (a profile accelerating faster than the gravity gradient can pull, from the vertical) goes slack at the
    start; S3 (an open-loop retrieval) tumbles; a retrieval whose reel stops inside the run jerks the line slack
    (L̇ jumps up); a closed-loop deployer has no profile to look at."""
    from jtether._tautness import rigid_deployment

    s2, s3 = scene_file("s2_deploy"), scene_file("s3_retrieve")
    assert rigid_deployment(s2.scene, 0.0, float(s2.run.t1)).least_tension_ratio < 0.0
    assert rigid_deployment(s3.scene, 0.0, float(s3.run.t1)).largest_angle > math.radians(80.0)
    stop = exponential_deployment(0.0, length=1000.0, theta=0.0, deployer=jt.UniformRate(-0.1, 700.0))
    jerk = rigid_deployment(stop, 0.0, 4000.0)
    assert jerk.least_tension_ratio == -math.inf and jerk.least_at == pytest.approx(3000.0)
    before = rigid_deployment(stop, 0.0, 2900.0)
    assert before.least_tension_ratio > 0.8 and before.largest_angle < math.radians(10.0), before
    reel = exponential_deployment(0.0, theta=0.0, deployer=jt.Reel(inertia=0.05, radius=0.15, stored_length=2000.0,
                                                                     min_length=50.0, initial_rate=-0.5,
                                                                     torque=jt.BrakeTorque(0.0)))
    assert rigid_deployment(reel, 0.0, 100.0) is None


def test_auto_takes_hermite_for_a_taut_deployment():
    """A taut prescribed deployment in orbit gets hermite:n, the fewest elements whose estimate c·μ/n^p (times the
    margin) meets the elements' share of the accuracy (the rest is the solver's); a slack or tumbling one, or a
    closed-loop deployer, keeps the bead rule (with its warning); a free platform's taut deployment takes the same
    n, an uncovered one hermite:4 with a warning."""
    s2t = scene_file("s2_taut")
    t1 = float(s2t.run.t1)
    for accuracy in (1e-4, 1e-6, 1e-7):
        model = jt.default_model(s2t.scene, t1, accuracy)
        n, share = model.lumping.segments, rule.HERMITE_MODEL_SHARE * accuracy
        assert model.spec.startswith("hermite:")
        assert rule.SAFETY * jt.model_error_estimate(s2t.scene, model, t1) <= share
        if n > 1:
            assert rule.SAFETY * jt.model_error_estimate(s2t.scene, f"hermite:{n - 1}", t1) > share
    free = scene_file("s2_free")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert jt.default_model(free.scene, t1, 1e-6).spec == jt.default_model(s2t.scene, t1, 1e-6).spec
    s2 = scene_file("s2_deploy")
    with pytest.warns(UserWarning, match="no bead count up to 16.*hermite:n is not taken because .* slack"):
        assert jt.default_model(s2.scene, 6000.0, 1e-6).spec == "bead:16"
    with pytest.raises(ValueError, match="tension falls to .* slack"):
        jt.model_error_estimate(s2.scene, "hermite:4", 6000.0)
    s3 = scene_file("s3_retrieve")
    with pytest.raises(ValueError, match="swings .* deg from the local vertical"):
        jt.model_error_estimate(s3.scene, "hermite:4", float(s3.run.t1))
    with pytest.raises(ValueError, match="at a fixed length"):
        jt.model_error_estimate(scene_file("s1_soft").scene, "hermite:4", 100.0)
    slack_free = eqx.tree_at(lambda s: s.platform, s2.scene, jt.Platform(False, 1000.0))
    with pytest.warns(UserWarning, match="free platform .* does not cover this scene .* slack"):
        assert jt.default_model(slack_free, 6000.0, 1e-6).spec == "hermite:4"


def test_auto_sets_the_tolerance_of_a_hermite_pick_only():
    """Where model, solver and rtol are all automatic and the model is hermite:n on a covered changing length, the
    run's rtol = atol is what the accuracy leaves after the elements' estimate, over the solver's measured error
    per unit rtol (`jt.default_rtol`: a retrieval's coefficient on S3-taut, a deployment's on S2-taut), and the
    settings say so; a given rtol or atol, a named solver or model, a bead pick and a fixed length keep the
    defaults (the plans are built; nothing is compiled here)."""
    from jtether._defaults import ATOL, RTOL
    from jtether._prepare import prepare

    for name, per_rtol in (("s3_taut", rule.HERMITE_SOLVER_RETRIEVAL), ("s2_taut", rule.HERMITE_SOLVER_DEPLOYMENT)):
        scene = scene_file(name).scene
        t1 = float(scene_file(name).run.t1)
        model = jt.default_model(scene, t1, 1e-6)
        left = 1e-6 - rule.SAFETY * jt.model_error_estimate(scene, model, t1)
        assert model.spec.startswith("hermite:") and left >= (1.0 - rule.HERMITE_MODEL_SHARE) * 1e-6
        expected = left / (rule.SAFETY * per_rtol)
        assert jt.default_rtol(scene, model, t1, 1e-6) == pytest.approx(expected, rel=1e-12)
        settings = prepare(scene, "auto", t1=t1, accuracy=1e-6).settings
        assert settings["rtol"] == settings["atol"] == pytest.approx(expected, rel=1e-12)
        assert "default_rtol" in settings["tolerance_rule"]
    assert jt.default_rtol(scene, model, t1, 0.5) == rule.HERMITE_LOOSEST_RTOL
    assert prepare(scene, "auto", t1=t1, accuracy=1e-6, atol=1e-9).settings["atol"] == 1e-9
    for options in (dict(rtol=1e-7), dict(solver="kvaerno5"), dict(model=model.spec)):
        settings = prepare(scene, **dict(dict(model="auto"), **options), t1=t1, accuracy=1e-6).settings
        assert settings["rtol"] == options.get("rtol", RTOL) and settings["atol"] == ATOL
        assert "tolerance_rule" not in settings
    assert jt.default_rtol(scene, jt.model_from_spec("bead:10"), t1) is None
    assert jt.default_rtol(scene_file("s1_soft").scene, jt.model_from_spec("hermite:4"), 100.0) is None
    assert prepare(scene_file("s1_soft").scene, "auto", t1=100.0).settings["rtol"] == RTOL


def test_auto_without_an_estimate_runs_and_says_so():
    """Where the rule warns that no fit covers the scene, the run goes on with the model it named (the plan is
    built; nothing is compiled here), its settings carry no estimate, and `jtether run`'s model line says so."""
    from jtether._prepare import prepare
    from jtether.cli import _model_note

    scene = jt.Scene(jt.FreeSpace(), jt.Tether(100.0, 1e-3, 1e4), jt.EndBody(10.0),
                     initial=jt.StraightLine(direction=(1.0, 0.0, 0.0)))
    with pytest.warns(UserWarning, match="no calibrated error estimate"):
        plan = prepare(scene, "auto", t1=1.0, n_saves=2)
    assert plan.settings["model"] == "bead:64" and plan.settings["model_error_estimate"] is None
    assert "no error estimate covers this scene" in _model_note(plan.settings)


@pytest.mark.slow
def test_auto_hermite_meets_the_accuracy_on_a_held_out_deployment():
    """Slow (two Kvaerno5 runs of a 2.3 h deployment). A deployment in no fit (300 m → 8 km at L̇/L = 0.4ω,
    μ = 0.4; experiments/hermite_auto.py's first held-out scene): simulate(model='auto', accuracy=1e-5), the
    solver and its tolerance automatic too, picks hermite:3 at the rtol `default_rtol` leaves it (1.95e-6); its end
    body stays within 1e-5 of L_max of hermite:6's at rtol 1e-9 over the run (measured against hermite:8: 3.0e-7
    for hermite:3 at rtol 1e-9, 7.6e-9 for hermite:6; the solver's error per unit rtol here, hermite:2 and 5 at
    rtol 1e-5 … 1e-7: 0.02–0.09),
    and the estimate plus the solver's share bounds the error."""
    omega = float(jt.HillFrame.from_altitude(400e3).mean_motion)
    kappa = 0.4 * omega
    scene = jt.Scene(field=jt.HillFrame(omega), tether=jt.Tether(300.0, 2e-3, 3e4, jt.KelvinVoigt(0.1)),
                     end_body=jt.EndBody(40.0), initial=jt.Equilibrium(theta=0.5 * math.asin(4.0 * kappa / (3.0 * omega))),
                     deployer=jt.Exponential(kappa, 8000.0))
    t1, accuracy = math.log(8000.0 / 300.0) / kappa - 20.0, 1e-5
    auto = jt.simulate(scene, t1=t1, n_saves=31, accuracy=accuracy)
    assert auto.settings["model"] == "hermite:3" and auto.settings["solver"] == "kvaerno5"
    assert auto.settings["rtol"] == jt.default_rtol(scene, jt.Hermite(3), t1, accuracy) and "tolerance_rule" in auto.settings
    reference = jt.simulate(scene, "hermite:6", t1=t1, n_saves=31, solver="kvaerno5", rtol=1e-9, atol=1e-9)
    error = float(np.max(np.linalg.norm(np.asarray(auto.end_position - reference.end_position), axis=-1))) / 8000.0
    bound = rule.SAFETY * (auto.settings["model_error_estimate"]
                           + rule.HERMITE_SOLVER_DEPLOYMENT * auto.settings["rtol"])
    assert error <= min(accuracy, bound), (error, auto.settings)