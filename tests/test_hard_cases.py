"""Hard cases for numerical stability (issue 5), fast versions: each must reach t1 without NaN with the energy
budget (`Trajectory.budget` = energy + dissipated − deployer work − remesh energy) closed, or stop with a clear
`SimulationError`. jtether clamps no force anywhere (the Kelvin–Voigt law is not clamped at zero while taut, see
`jtether/_laws.py`), so none of these depends on clamping. The closed form of the snap is derived in
docs/benchmark.md §Hard cases."""

import math

import numpy as np
import pytest

import jtether as jt
from helpers import OMEGA


def budget_drift(traj):
    b = np.asarray(traj.budget)
    return float(np.max(np.abs(b - b[0])))


def assert_finite(traj):
    for name in ("positions", "velocities", "tensions", "energy", "budget"):
        assert np.all(np.isfinite(np.asarray(getattr(traj, name)))), name


# ---------------------------------------------------------------------------------------------- stiff, light
# EA 1e7 N on 1e-3 kg/m, 10 m segments (bead:10 on 100 m), 10 kg end mass in orbit at 400 km, 10° off the vertical:
# highest frequency 2√(EA/(ℓ·ρℓ)) = 2e4 rad/s, a stiffness ratio ≈ 1.8e7 against the orbit, and α = 1e-4 s damps
# that mode exactly critically (αΩ = 2).
STIFF_LIGHT = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(100.0, 1e-3, 1e7, jt.KelvinVoigt(1e-4)), jt.EndBody(10.0),
                       initial=jt.Equilibrium(math.radians(10.0)))


@pytest.fixture(scope="module")
def stiff_light():
    # rk4 at its stability step (1.3e-4 s: 7 857 substeps a save interval), the automatic rule's choice here
    # (tests/test_solvers.py::test_auto_picks_rk4_for_the_stiff_light_hard_case).
    return jt.simulate(STIFF_LIGHT, jt.Bead(10), t1=20.0, n_saves=21, solver="rk4", rtol=1e-6, atol=1e-6)


def test_stiff_light_tether_completes(stiff_light):
    assert jt.stiffness_ratio(STIFF_LIGHT, jt.Bead(10)) > 1e7
    traj = stiff_light
    assert traj.stats["result"] == "successful"
    assert_finite(traj)
    # Budget (Jacobi energy + dissipated) to 1e-10 of M(Lω)² (0.13 J). What could move it: round-off, ~1e-16 of
    # the scale a substep over 1.6e5 substeps (random walk ~4e-14); RK4's error on the libration, (ω_s h)⁴ω_s t/120
    # ~ 1e-30; and the axial modes' numerical damping at the stability step, which the budget does not see, bounded
    # by all the energy they hold: the 10° start over-stretches the line by ~3 % of its static strain 4e-10,
    # ½EA(Δε)²L ≈ 7e-14 J ≈ 6e-13 of the scale. Measured over 60 s: 1.1e-13 of the scale.
    scale = 10.0 * (100.0 * OMEGA) ** 2
    assert budget_drift(traj) < 1e-10 * scale, (budget_drift(traj), scale)
    # The libration moves on as it should: θ ≈ 10° cos(√3ωt), 0.008° below 10° at 20 s.
    assert abs(np.degrees(float(traj.theta[-1])) - 10.0) < 0.1


# `-m slow` (Kvaerno5's compile, ~15 s of the default run's budget on the slowed 2-core machine); the default run
# keeps the structured stage solve's own checks (tests/test_block_solve.py) and rk4's run above.
@pytest.mark.slow
def test_stiff_light_tether_under_kvaerno5_agrees_with_rk4(stiff_light):
    # Kvaerno5 runs it too, now that its stage Newton stops on its update (jtether/_newton.py): with optimistix's
    # residual test, which round-off keeps above atol on this stiffness, it rejected more steps than it accepted
    # and reached only ~0.02 s of 60 s in 1 500 steps. The same 20 s must agree with rk4 to the tolerance asked:
    # θ to 1e-6 rad at rtol = atol = 1e-6 on positions in units of L (measured 2.4e-11 rad), well within 300 steps
    # (measured 11 over 60 s).
    implicit = jt.simulate(STIFF_LIGHT, jt.Bead(10), t1=20.0, n_saves=21, solver="kvaerno5", rtol=1e-6, atol=1e-6,
                           max_steps=300)
    assert implicit.stats["result"] == "successful" and implicit.stats["num_steps"] < 300
    np.testing.assert_allclose(np.asarray(implicit.theta), np.asarray(stiff_light.theta), rtol=0, atol=1e-6)


# ---------------------------------------------------------------------------------------------- snap
SNAP = dict(L=10.0, EA=1e4, M=10.0, alpha=0.02, v0=1.0, gap=0.1)


def snap_closed_form(L, EA, M, alpha, v0, **_):
    """Tension-only Kelvin–Voigt spring (k = EA/L, c = EA·α/L) catching a mass m moving at v0: peak tension,
    its time after contact, contact duration and rebound speed (docs/benchmark.md)."""
    k, c = EA / L, EA * alpha / L
    w = math.sqrt(k / M)
    zeta = c / (2 * M * w)
    sigma, wd = zeta * w, w * math.sqrt(1 - zeta**2)
    phi = math.atan2(c * wd, k - c * sigma)
    amplitude = v0 / wd * math.hypot(k - c * sigma, c * wd)
    t_peak = max((math.atan2(wd, sigma) - phi) / wd, 0.0)
    peak = amplitude * math.exp(-sigma * t_peak) * math.sin(wd * t_peak + phi)
    return dict(peak=peak, t_peak=t_peak, contact=math.pi / wd, rebound=v0 * math.exp(-sigma * math.pi / wd),
                zeta=zeta)


@pytest.fixture(scope="module")
def snap():
    p = SNAP
    # A massless tether (bead:1, density 0) in free space: exactly the spring–mass of the closed form. The end
    # body starts 0.1 m inside the natural length (slack), moving outward at 1 m/s.
    r0 = np.array([[p["L"] - p["gap"], 0.0, 0.0], [0.0, 0.0, 0.0]])
    v0 = np.array([[p["v0"], 0.0, 0.0], [0.0, 0.0, 0.0]])
    scene = jt.Scene(jt.FreeSpace(), jt.Tether(p["L"], 0.0, p["EA"], jt.KelvinVoigt(p["alpha"])),
                     jt.EndBody(p["M"]), initial=jt.ExplicitNodes(r0, v0))
    t1 = 0.8
    traj = jt.simulate(scene, "bead:1", t1=t1, n_saves=8001, solver="tsit5", rtol=1e-10, atol=1e-10)
    return scene, traj


def test_snap_matches_kelvin_voigt_impact_closed_form(snap):
    _, traj = snap
    p = SNAP
    exact = snap_closed_form(**p)
    assert_finite(traj)
    t = np.asarray(traj.t)
    tension = np.asarray(traj.tensions)[:, 0]
    i = int(np.argmax(tension))
    t_contact = p["gap"] / p["v0"]
    # Peak tension (sampled every 1e-4 s: sampling error ≤ (ω·dt)²/2 ≈ 5e-7 relative) and its time.
    assert abs(tension[i] - exact["peak"]) < 1e-5 * exact["peak"], (tension[i], exact)
    assert abs(t[i] - t_contact - exact["t_peak"]) < 2e-4
    # Rebound: after contact the body flies free inward at e·v0, e = exp(−ζπ/√(1−ζ²)). Measured 2.3e-6 relative:
    # the solver steps across the two slack/taut kinks rather than locating them.
    rebound = -float(np.asarray(traj.end_velocity)[-1, 0])
    assert abs(rebound - exact["rebound"]) < 1e-5 * exact["rebound"], (rebound, exact["rebound"])
    # The line is slack again after the contact time.
    after = t > t_contact + exact["contact"] + 1e-3
    assert np.all(tension[after] == 0.0)
    # Energy: kinetic lost = dissipated (to the integrator's tolerance across the slack/taut kinks: measured
    # 1.3e-7 J of 5 J at rtol 1e-10).
    assert budget_drift(traj) < 1e-6 * 0.5 * p["M"] * p["v0"] ** 2


def test_snap_under_the_automatic_solver_warns(snap):
    # Issue 13 item 1: the automatic solver steps across the snap's kinks; on this scene it ended 110–650 × rtol
    # off (experiments/auto_tolerance.py), and free space is a class no measurement covers, so the run says so
    # and lists the slack spells. A named solver (the fixture's Tsit5) is the user's choice and does not warn.
    scene, fixture = snap
    assert "slack_spells" not in fixture.settings
    with pytest.warns(UserWarning, match="no measurement covers .*free space.*110–650 × rtol"):
        traj = jt.simulate(scene, "bead:1", t1=0.8, n_saves=81, rtol=1e-8, atol=1e-8)
    first, last = traj.settings["slack_spells"][0]
    assert first == 0.0 and last <= SNAP["gap"] / SNAP["v0"] + 1e-9  # slack until contact


# ---------------------------------------------------------------------------------------------- deployment
@pytest.fixture(scope="module")
def short_deploy():
    # From 10 m (one segment of ℓ = 100 m/10) to 100 m at 3 m/s in orbit: the first bead is inserted almost at
    # once, the segment at the deployer is short and stiff.
    scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(10.0, 1e-3, 1e4, jt.KelvinVoigt(0.05)), jt.EndBody(5.0),
                     initial=jt.Equilibrium(), deployer=jt.UniformRate(3.0, 100.0))
    traj = jt.simulate(scene, "bead:10", t1=40.0, n_saves=41, solver="kvaerno5", rtol=1e-8, atol=1e-8)
    return scene, traj


def test_deployment_from_one_segment_closes_budget(short_deploy):
    _, traj = short_deploy
    assert_finite(traj)
    assert traj.stats["result"] == "successful"
    assert traj.stats["inserted"] >= 8
    assert abs(float(traj.length[-1]) - 100.0) < 1e-9
    work = float(np.max(np.abs(np.asarray(traj.deployer_work))))
    assert work > 0
    assert budget_drift(traj) < 1e-5 * max(work, abs(float(traj.energy[0]))), (budget_drift(traj), work)


# ---------------------------------------------------------------------------------------------- retrieval
@pytest.fixture(scope="module")
def short_retrieve():
    # Retrieval from 1 km to 250 m (2.5 segments of 100 m) at 2 m/s, 5° in-plane libration to start with.
    scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(1000.0, 1e-3, 1e4, jt.KelvinVoigt(0.1)), jt.EndBody(10.0),
                     initial=jt.Equilibrium(math.radians(5.0)), deployer=jt.UniformRate(-2.0, 250.0))
    traj = jt.simulate(scene, "bead:10", t1=400.0, n_saves=41, solver="kvaerno5", rtol=1e-8, atol=1e-8)
    return scene, traj


def test_retrieval_to_a_few_segments_closes_budget(short_retrieve):
    _, traj = short_retrieve
    assert_finite(traj)
    assert traj.stats["result"] == "successful"
    assert traj.stats["removed"] >= 6
    assert abs(float(traj.length[-1]) - 250.0) < 1e-9
    work = float(np.max(np.abs(np.asarray(traj.deployer_work))))
    assert budget_drift(traj) < 1e-5 * max(work, abs(float(traj.energy[0]))), (budget_drift(traj), work)
    # Retrieval feeds the libration (Coriolis): the angle leaves its initial 5° band.
    assert np.max(np.abs(np.asarray(traj.theta))) > math.radians(5.0)


# ---------------------------------------------------------------------------------------------- initial shock
@pytest.fixture(scope="module")
def starts():
    tether = jt.Tether(1000.0, 1e-3, 1e4, jt.Hooke())
    common = dict(field=jt.HillFrame(OMEGA), tether=tether, end_body=jt.EndBody(10.0))
    eq = jt.Scene(**common, initial=jt.Equilibrium())
    unstretched = jt.Scene(**common, initial=jt.StraightLine(np.array([0.0, 0.0, 1.0])))
    kw = dict(t1=200.0, n_saves=4001, solver="tsit5", rtol=1e-9, atol=1e-9)
    return jt.simulate(eq, "bead:10", **kw), jt.simulate(unstretched, "bead:10", **kw)


def test_unstretched_start_shock_against_equilibrium_start(starts):
    eq, shock = starts
    for traj in (eq, shock):
        assert_finite(traj)
        assert traj.stats["result"] == "successful"
        scale = 10.0 * (1000.0 * OMEGA) ** 2
        assert budget_drift(traj) < 1e-6 * scale, budget_drift(traj)
    static = float(eq.tension_platform[0])
    # From equilibrium the tension stays static: measured within 2.1e-4 of it over 200 s at rtol 1e-9 ...
    assert np.max(np.abs(np.asarray(eq.tension_platform) - static)) < 1e-3 * static
    # ... from the unstretched line the sudden gravity-gradient load overshoots: an undamped spring loaded
    # suddenly peaks near twice its static stretch (the distributed tether mass lowers the factor a little).
    peak = float(np.max(np.asarray(shock.tension_platform)))
    assert 1.5 * static < peak < 2.1 * static, (peak / static)
