"""Libration of a tethered end body about the local vertical (docs/references.md §3).

Small-amplitude frequencies are √3ω in-plane and 2ω out-of-plane for any mass distribution along a straight
inextensible line. The exact in-plane period from rest at θ0 is 4K(sin²θ0)/(√3ω). Out of plane there is no such
closed form: the Coriolis term 2 tanφ φ̇(θ̇ − ω) drives θ once φ is finite.
"""

import numpy as np
import pytest
from scipy.special import ellipk

import jtether as jt
from helpers import OMEGA, libration_scene, zero_crossing_period

IN_PLANE_PERIOD = 2 * np.pi / (np.sqrt(3) * OMEGA)
OUT_OF_PLANE_PERIOD = 2 * np.pi / (2 * OMEGA)
N_SAVES = 2001


def exact_in_plane_period(theta0):
    return 4 * ellipk(np.sin(theta0) ** 2) / (np.sqrt(3) * OMEGA)


def run(scene, model, periods, period, **kw):
    return jt.simulate(scene, model, t1=periods * period, n_saves=N_SAVES, **kw)


@pytest.mark.parametrize("angle", ["theta", "phi"])
def test_bead_small_amplitude_frequencies(angle):
    # 1° from the static equilibrium: the nonlinear period shift is sin²(1°)/4 = 8e-5, and the coupling to the
    # axial mode (≈ 290 ω) shifts the frequency by ~(√3ω/Ω_axial)² ≈ 4e-5; both well under the 1e-3 asked.
    scene = libration_scene(**{f"{angle}_deg": 1.0})
    period = IN_PLANE_PERIOD if angle == "theta" else OUT_OF_PLANE_PERIOD
    # Kvaerno5 (implicit): α = 4 s makes the axial modes stiff (what 'auto' picks here is
    # tests/test_solvers.py::test_auto_picks_kvaerno5_for_heavy_damping).
    traj = run(scene, "bead:5", 2.2, period, solver="kvaerno5", rtol=1e-8, atol=1e-8)
    measured = zero_crossing_period(traj.t, getattr(traj, angle))
    assert abs(measured / period - 1) < 1e-3


def test_bead_exact_period_at_60_degrees():
    # Light tether (ρL/M = 1e-3) and stiff (ε ≈ 4e-5): the bowing of the tether and its stretch each change the
    # period by about their own size, ~1e-4 (measured 4.5e-5), inside the 1e-3 asked.
    theta0 = np.radians(60.0)
    scene = libration_scene(theta_deg=60.0)
    exact = exact_in_plane_period(theta0)
    traj = run(scene, "bead:5", 2.2, exact, solver="kvaerno5", rtol=1e-8, atol=1e-8)
    assert abs(zero_crossing_period(traj.t, traj.theta) / exact - 1) < 1e-3


@pytest.mark.parametrize(
    "angle, amplitude_deg, period",
    [
        # At 0.05° the nonlinear period shift is sin²(0.05°)/4 = 2e-7.
        ("theta", 0.05, IN_PLANE_PERIOD),
        ("phi", 0.05, OUT_OF_PLANE_PERIOD),
        ("theta", 60.0, exact_in_plane_period(np.radians(60.0))),
    ],
)
def test_rigid_dumbbell_periods(angle, amplitude_deg, period):
    # The rigid dumbbell is the pendulum equation itself: only the integration error (rtol 1e-12) and the
    # zero-crossing interpolation (third order in the save spacing, ~1e-9) remain, far below 1e-6.
    scene = libration_scene(**{f"{angle}_deg": amplitude_deg})
    traj = run(scene, "dumbbell", 2.2, period, solver="dopri8", rtol=1e-12, atol=1e-12)
    measured = zero_crossing_period(traj.t, getattr(traj, angle))
    assert abs(measured / period - 1) < 1e-6
