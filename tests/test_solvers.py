"""The fixed-step `SubsteppedRK4` solver (jtether/_solvers.py): fourth-order convergence, the stability-limit step
that `solver="rk4"` picks, and its refusals.

Physics/maths checked: halving the RK4 substep divides the global error by 2⁴ = 16 (up to the O(h⁵) terms: the
ratio must lie in [12, 20]); at the default step (0.9 × 2√2/ω_max) the run is stable and accurate to the solver
error the work-precision benchmark measured (1.7e-8 of L on S4a), here bounded by 1e-6 of L.
"""

import numpy as np
import pytest

import jtether as jt

LINE = jt.Scene(field=jt.UniformGravity(9.81), tether=jt.Tether(100.0, 0.1, 1e5, jt.Dashpot(1e-3)),
                end_body=jt.EndBody(10.0), initial=jt.StraightLine(direction=(1.0, 0.0, 0.0)))
T1 = 1.0


@pytest.fixture(scope="module")
def reference():
    return jt.simulate(LINE, "bead:4", t1=T1, solver="dopri8", rtol=1e-13, atol=1e-13, n_saves=2)


def end_error(traj, reference):
    return float(np.linalg.norm(np.asarray(traj.positions[-1, 0] - reference.positions[-1, 0])) / 100.0)


def test_fourth_order(reference):
    errors = [end_error(jt.simulate(LINE, "bead:4", t1=T1, solver=jt.SubsteppedRK4(n), n_saves=2), reference)
              for n in (400, 800)]
    assert 12.0 < errors[0] / errors[1] < 20.0, errors


def test_default_step_is_stable_and_accurate(reference):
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


def test_monte_carlo_refuses_a_step_sized_for_the_nominal_scene():
    # A sample stiffer than the nominal scene would run past RK4's stability limit (measured: EA up to 2× nominal
    # gave peak tensions 7× off, without a NaN): the sweep asks for a solver sized for its stiffest sample.
    import jax

    uncertainty = jt.Uncertainty({"tether.EA": jt.Uniform(5e4, 2e5)})
    with pytest.raises(ValueError, match="stiffest sample"):
        jt.monte_carlo(LINE, "bead:4", uncertainty, 4, jax.random.PRNGKey(0), t1=T1, solver="rk4")
