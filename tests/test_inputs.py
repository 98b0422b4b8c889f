"""Bad input gets a clear error naming the parameter and the accepted range, before anything compiles."""

import math

import jax
import numpy as np
import pytest

import jtether as jt
from helpers import LIBRATION_TOML

GOOD = LIBRATION_TOML + "\n[run]\norbits = 0.5\n"


def with_line(text, section, line):
    return text.replace(f"[{section}]\n", f"[{section}]\n{line}\n")


def test_good_scene_parses_and_round_trips():
    parsed = jt.parse_scene(GOOD)
    assert math.isclose(float(parsed.scene.initial.theta), math.radians(5.0))
    assert math.isclose(parsed.run.t1, 0.5 * 2 * math.pi / float(parsed.scene.field.mean_motion))
    again = jt.parse_scene(jt.dump_scene(parsed.scene, parsed.run))
    assert jt.dump_scene(again.scene, again.run) == jt.dump_scene(parsed.scene, parsed.run)


@pytest.mark.parametrize(
    "text, message",
    [
        (with_line(GOOD, "tether", "colour = 1"), "unknown key 'tether.colour'"),
        (GOOD + "\n[extra]\n", "unknown key 'extra'"),
        (GOOD.replace("EA = 1e4\n", ""), "missing required key 'tether.EA'"),
        (GOOD.replace("[end_body]\nmass = 100.0\n", ""), "missing required section [end_body]"),
        (GOOD.replace("length = 1000.0", "length = -1.0"), "tether.length must be > 0"),
        (GOOD.replace("length = 1000.0", "length = 0.0"), "tether.length must be > 0"),
        (GOOD.replace("length = 1000.0", "length = nan"), "tether.length must be finite"),
        (GOOD.replace("EA = 1e4", "EA = 0"), "tether.EA must be > 0"),
        (GOOD.replace("density = 1e-4", "density = -1e-4"), "tether.density must be ≥ 0"),
        (GOOD.replace("mass = 100.0", "mass = -3"), "end_body.mass must be > 0"),
        (GOOD.replace("alpha = 4.0", "alpha = -0.5"), "tether.alpha must be ≥ 0"),
        (GOOD.replace('law = "kelvin_voigt"', 'law = "rubber"'), "tether.law must be one of"),
        (GOOD.replace('law = "kelvin_voigt"', 'law = "hooke"'), "tether.alpha does not apply to law 'hooke'"),
        (GOOD.replace('law = "kelvin_voigt"', 'law = "smoothed"'), "missing required key 'tether.T0'"),
        (GOOD.replace('kind = "hill"', 'kind = "mars"'), "field.kind must be one of"),
        (GOOD.replace("altitude = 400e3", ""), "exactly one of 'field.mean_motion'"),
        (GOOD.replace("altitude = 400e3", "altitude = -5.0"), "field.altitude must be > 0"),
        (GOOD.replace("theta_deg = 5.0", "theta_deg = 500.0"), "initial.theta_deg must be ≤ 180"),
        (GOOD.replace("theta_deg = 5.0", 'theta_deg = "five"'), "initial.theta_deg must be a number"),
        (GOOD.replace("orbits = 0.5", "orbits = 0.5\nt1 = 3.0"), "at most one of 'run.t1'"),
        (GOOD.replace("orbits = 0.5", "n_saves = 1"), "run.n_saves must be ≥ 2"),
        (GOOD.replace('kind = "equilibrium"\ntheta_deg = 5.0', 'kind = "straight"'),
         "missing required key 'initial.direction'"),
        (GOOD + '\n[platform]\nkind = "free"\n', "missing required key 'platform.mass'"),
        ("[field\n", "not valid TOML"),
    ],
)
def test_bad_scene_files(text, message):
    with pytest.raises(ValueError) as info:
        jt.parse_scene(text)
    assert message in str(info.value)


def test_free_space_equilibrium_is_refused():
    text = GOOD.replace('kind = "hill"\naltitude = 400e3', 'kind = "free_space"').replace("orbits = 0.5", "t1 = 1.0")
    with pytest.raises(ValueError, match="equilibrium.*needs a field"):
        jt.parse_scene(text)


@pytest.mark.parametrize(
    "build, message",
    [
        (lambda: jt.Tether(-1.0, 1e-4, 1e4, jt.Hooke()), "tether.length"),
        (lambda: jt.Tether(1.0, 1e-4, np.nan, jt.Hooke()), "tether.EA"),
        (lambda: jt.EndBody(0.0), "end_body.mass"),
        (lambda: jt.HillFrame(-1e-3), "field.mean_motion"),
        (lambda: jt.UniformGravity(0.0), "field.g"),
        (lambda: jt.KelvinVoigt(-1.0), "tether.alpha"),
        (lambda: jt.Smoothed(0.0, 0.0, -1.0), "tether.T0"),
        (lambda: jt.Platform(False, -2.0), "platform.mass"),
        (lambda: jt.Equilibrium(0.0, np.pi / 2), "initial.phi"),
        (lambda: jt.StraightLine(np.array([1.0, 1.0, 0.0])), "unit vector"),
        (lambda: jt.Bead(0), "n_segments"),
        (lambda: jt.model_from_spec("bead:x"), "bead:N"),
        (lambda: jt.model_from_spec("fem:4"), "unknown model"),
    ],
)
def test_bad_python_objects(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def _scene():
    return jt.parse_scene(GOOD).scene


def test_simulate_rejects_bad_settings_before_compiling():
    scene = _scene()
    for kwargs, message in [
        (dict(t1=-1.0), "t1 must lie in"),
        (dict(t1=10.0, rtol=0.0), "rtol"),
        (dict(t1=10.0, max_steps=0), "max_steps"),
        (dict(t1=10.0, solver="euler"), "unknown solver"),
        (dict(t1=10.0, n_saves=1), "n_saves"),
    ]:
        with pytest.raises(ValueError, match=message):
            jt.simulate(scene, "bead:3", **kwargs)


def test_model_scene_mismatch():
    scene = _scene()
    nodes = jt.ExplicitNodes(np.zeros((3, 3)), np.zeros((3, 3)))
    bad = jt.Scene(scene.field, scene.tether, scene.end_body, initial=nodes)
    with pytest.raises(ValueError, match="has 3 rows but model bead:4 has 5 nodes"):
        jt.simulate(bad, "bead:4", t1=1.0)
    free = jt.Scene(scene.field, scene.tether, scene.end_body, jt.Platform(False, 1e3))
    with pytest.raises(ValueError, match="rigid dumbbell needs platform.kind = 'fixed'"):
        jt.simulate(free, "dumbbell", t1=1.0)
    massless = jt.Scene(scene.field, jt.Tether(1e3, 0.0, 1e4, jt.Hooke()), scene.end_body)
    with pytest.raises(ValueError, match="tether.density must be > 0 for the bead model"):
        jt.simulate(massless, "bead:4", t1=1.0)


def test_deployment_inputs():
    base = _scene()
    with pytest.raises(ValueError, match="final_length = 50 m must lie beyond the initial tether.length"):
        jt.Scene(base.field, base.tether, base.end_body, deployer=jt.UniformRate(1.0, 50.0))
    with pytest.raises(ValueError, match="deployment.rate must be non-zero"):
        jt.UniformRate(0.0, 50.0)
    nodes = jt.ExplicitNodes(np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="not supported with a deployment"):
        jt.Scene(base.field, base.tether, base.end_body, initial=nodes, deployer=jt.UniformRate(1.0, 2000.0))
    with pytest.raises(ValueError, match="deployment.kind must be one of"):
        jt.parse_scene(GOOD + '\n[deployment]\nkind = "catapult"\n')
    with pytest.raises(ValueError, match="missing required key 'deployment.final_length'"):
        jt.parse_scene(GOOD + '\n[deployment]\nkind = "uniform"\nrate = 1.0\n')


def test_smooth_profile_without_interior_coefficients_is_the_smoothstep():
    # c = (0, 0, 1, 1): s(τ) = 3τ² − 2τ³, so at τ = 1/4 of a 100 m → 200 m profile over 100 s: L = 115.625 m,
    # L̇ = 100·6τ(1 − τ)/100 = 1.125 m/s, L̈ = 100·(6 − 12τ)/100² = 0.03 m/s². A non-finite coefficient is still refused.
    rates = jt.SmoothProfile(100.0, 200.0, []).rates(25.0, 100.0)
    np.testing.assert_allclose(np.array(rates, float), [115.625, 1.125, 0.03], rtol=1e-14)
    with pytest.raises(ValueError, match="deployment.coefficients must be a finite number"):
        jt.SmoothProfile(100.0, 200.0, [0.5, float("nan")])


def test_longest_length_bounds_every_deployer_and_traces():
    # The Galerkin models' state unit: the greatest length the deployer reaches, by traced arithmetic, so that a
    # gradient's run is scaled as its forward run. Exact for the ramps, the reel's limits and a Bézier profile with
    # coefficients in [0, 1]; with overshooting coefficients the control polygon's top bounds the sampled maximum.
    assert float(jt.UniformRate(1.0, 2000.0).longest_length(100.0)) == 2000.0
    assert float(jt.UniformRate(-0.1, 800.0).longest_length(2000.0)) == 2000.0
    assert float(jt.Exponential(1e-4, 5000.0).longest_length(100.0)) == 5000.0
    assert float(jt.SmoothProfile(100.0, 200.0, [0.2, 0.7]).longest_length(100.0)) == 200.0
    overshoot = jt.SmoothProfile(100.0, 200.0, [0.4, 1.6])
    sampled = overshoot.length_range(100.0)[1]
    assert 200.0 < sampled <= float(overshoot.longest_length(100.0)) == 260.0
    controller = jt.LinearRateController([4.0, 2.0, 0.0, 0.0], 1500.0, min_length=100.0, max_length=3000.0)
    assert float(controller.longest_length(1000.0)) == 3000.0
    assert float(jt.FixedLength().longest_length(1000.0)) == 1000.0
    traced = jax.jit(lambda final: jt.Exponential(1e-4, final).longest_length(100.0))(5000.0)
    assert float(traced) == 5000.0
    scene = jt.Scene(jt.HillFrame(1e-3), jt.Tether(100.0, 1e-4, 1e4), jt.EndBody(10.0),
                     deployer=jt.Exponential(1e-4, 5000.0))
    assert float(jt.Hermite(2).scales(scene)[0]) == float(jt.Ritz(3).scales(scene)[0]) == 5000.0
