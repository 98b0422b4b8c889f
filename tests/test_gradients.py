"""Reverse-mode gradients through whole runs, bead insertions and removals included, against central finite
differences (docs/references.md: none; the check is AD against the model's own forward map).

Tolerance 1e-4 relative, as asked. The forward runs use rtol = atol = 1e-9, so the solver noise in a central
difference with step h ~ 1e-4 (relative) is about 1e-9/1e-4 = 1e-5, below it; the step is small enough that no
insertion moves across a save time or changes count.

Tighter tolerances are checked in tests/test_gradients_tight.py (rtol 1e-9 to 1e-12, forward and reverse mode, to
1e-6): the mismatch once seen there was a run truncated at max_steps and differentiated silently, which now
raises, and a stage Newton whose residual test made tight runs take 4× the steps (jtether/_newton.py).
"""

import jax.numpy as jnp
import numpy as np
import pytest

import jtether as jt
from helpers import OMEGA, assert_gradient_matches

TOL = dict(rtol=1e-9, atol=1e-9, max_steps=8192)


@pytest.mark.slow
def test_gradient_station_keeping():
    # d(final in-plane angle)/d(θ0, EA, end mass) for a soft fixed-length bead chain. Slow (24 s): reverse mode
    # through Kvaerno5 stays in the default run through the remeshing bead below and the closed-loop retrieval of
    # tests/test_controllers.py, the fixed-length bead's vector field in every bead test.
    def final_theta(p):
        theta0, EA, mass = p[0], p[1], p[2]
        scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(1000.0, 1e-3, EA, jt.KelvinVoigt(2.0)), jt.EndBody(mass),
                         initial=jt.Equilibrium(theta0))
        return jt.simulate(scene, jt.Bead(3), solver="kvaerno5", t1=1500.0, n_saves=3, **TOL).theta[-1]

    assert_gradient_matches(final_theta, [0.1, 300.0, 20.0])


def _deploying(scene_of, p0, n_segments=3):
    model = jt.DeployingBead.for_scene(scene_of(jnp.asarray(p0, float)), n_segments)
    return model


@pytest.mark.slow
def test_gradient_through_insertions_and_a_removal():
    # Slow (90 s on the slowed 2-core machine, the reverse-mode compile through the remeshing scan most of it).
    # Out and back in one run: a smooth profile from 100 m that overshoots to 382 m and comes back to 300 m over
    # 10⁴ s (Bézier coefficients above 1; bead:3 sized for the peak, ℓ = 127 m: two insertions on the way out,
    # one removal on the way in), d(final θ)/d(profile coefficients, end mass). The line stays taut (least
    # tension 0.03 N against 0.04 N at rest) and θ within [−0.13, 0.37] rad.
    def scene_of(p):
        return jt.Scene(jt.HillFrame(OMEGA), jt.Tether(100.0, 1e-4, 1e4, jt.KelvinVoigt(1.0)), jt.EndBody(p[2]),
                        initial=jt.Equilibrium(0.05), deployer=jt.SmoothProfile(1e4, 300.0, p[:2]))

    p0 = np.array([2.0, 2.0, 100.0])
    model = _deploying(scene_of, p0)

    def run(p):  # 101 saves, to see the tension; the same compiled run serves the forward checks and differences
        return jt.simulate(scene_of(p), model, solver="kvaerno5", t1=10500.0, n_saves=101, **TOL)

    def final_theta(p):
        return run(p).theta[-1]

    forward = run(p0)
    assert (forward.stats["inserted"], forward.stats["removed"]) == (2, 1)
    assert float(np.min(forward.tension_platform)) > 0.0 and float(np.min(forward.tension_end_body)) > 0.0
    assert_gradient_matches(final_theta, p0)


@pytest.mark.slow
def test_gradient_deployment_through_insertions():
    # A smooth profile 100 m → 600 m (bead:3, ℓ = 200 m: two insertions), d(final θ)/d(profile coefficients).
    def scene_of(c):
        return jt.Scene(jt.HillFrame(OMEGA), jt.Tether(100.0, 1e-4, 1e4, jt.KelvinVoigt(1.0)), jt.EndBody(100.0),
                        initial=jt.Equilibrium(0.05), deployer=jt.SmoothProfile(5000.0, 600.0, c))

    c0 = np.asarray(jt.SmoothProfile.linear_like(5000.0, 600.0, 2).coefficients)
    model = _deploying(scene_of, c0)

    def final_theta(c):
        traj = jt.simulate(scene_of(c), model, solver="kvaerno5", t1=5500.0, n_saves=3, **TOL)
        return traj.theta[-1]

    assert jt.simulate(scene_of(c0), model, solver="kvaerno5", t1=5500.0, n_saves=3, **TOL).stats["inserted"] == 2
    assert_gradient_matches(final_theta, c0)


@pytest.mark.slow
def test_gradient_retrieval_through_removals():
    # Uniform retrieval 600 m → 260 m (two removals), d(final θ)/d(rate, end mass).
    def scene_of(p):
        return jt.Scene(jt.HillFrame(OMEGA), jt.Tether(600.0, 1e-4, 1e4, jt.KelvinVoigt(1.0)), jt.EndBody(p[1]),
                        initial=jt.Equilibrium(0.05), deployer=jt.UniformRate(p[0], 250.0))

    p0 = np.array([-0.1, 100.0])
    model = _deploying(scene_of, p0)

    def final_theta(p):
        return jt.simulate(scene_of(p), model, solver="kvaerno5", t1=3400.0, n_saves=3, **TOL).theta[-1]

    assert jt.simulate(scene_of(p0), model, solver="kvaerno5", t1=3400.0, n_saves=3, **TOL).stats["removed"] == 2
    assert_gradient_matches(final_theta, p0)
