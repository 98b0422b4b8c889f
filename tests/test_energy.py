"""Free motion (Clohessy–Wiltshire) and the energy budget (docs/references.md §1, §2)."""

import numpy as np

import jtether as jt
from helpers import OMEGA, libration_scene


def cw(t, r0, v0, w):
    c, s = np.cos(w * t), np.sin(w * t)
    x0, y0, z0 = r0
    vx, vy, vz = v0
    x = x0 + 6 * (w * t - s) * z0 + (4 * s - 3 * w * t) * vx / w + 2 * (1 - c) * vz / w
    y = y0 * c + vy * s / w
    z = (4 - 3 * c) * z0 - 2 * (1 - c) * vx / w + s * vz / w
    return np.stack([x, y, z], axis=-1)


def test_free_point_follows_clohessy_wiltshire():
    # A slack tether (Hooke, tension-only) much longer than the excursion leaves the end body free: its motion
    # over one orbit must be the CW solution to the integrator's accuracy (Dopri8 at rtol 1e-13).
    r0, v0 = np.array([120.0, -40.0, 250.0]), np.array([0.05, 0.02, -0.1])
    nodes = jt.ExplicitNodes(np.stack([r0, np.zeros(3)]), np.stack([v0, np.zeros(3)]))
    scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(1e5, 0.0, 1e3, jt.Hooke()), jt.EndBody(10.0), initial=nodes)
    t1 = 2 * np.pi / OMEGA
    traj = jt.simulate(scene, "dumbbell:elastic", t1=t1, n_saves=101, solver="dopri8", rtol=1e-13, atol=1e-13)
    assert np.max(np.asarray(traj.tensions)) == 0.0  # stayed slack throughout
    exact = cw(np.asarray(traj.t), r0, v0, OMEGA)
    error = np.max(np.linalg.norm(np.asarray(traj.end_position) - exact, axis=-1))
    assert error / np.max(np.linalg.norm(exact, axis=-1)) < 1e-9


def test_jacobi_energy_conserved_without_damping():
    # Hooke law, taut throughout, 5° libration for one orbit: the Jacobi integral is exact for the bead
    # equations, so its drift measures only the integrator's error. rk4 (the automatic choice here: stiffness
    # ratio 7e3, undamped): at its stability step (0.32 s) RK4's libration error is ~1e-16 per orbit, below rtol
    # 1e-11, and the axial modes, started from equilibrium, hold almost no energy. Measured drift 1.3e-15
    # (Kvaerno5 at rtol 1e-11: 1.4e-11).
    scene = libration_scene(theta_deg=5.0, EA=1e2, law=jt.Hooke())
    traj = jt.simulate(scene, "bead:4", t1=2 * np.pi / OMEGA, n_saves=201, solver="rk4", rtol=1e-11, atol=1e-11)
    assert float(np.min(np.asarray(traj.tensions))) > 0.0
    energy = np.asarray(traj.energy)
    drift = np.max(np.abs(energy - energy[0])) / abs(energy[0])
    assert drift < 1e-8, drift
    assert np.all(np.asarray(traj.dissipated) == 0.0)


def test_energy_budget_closes_with_damping():
    # Kelvin–Voigt damping: the Jacobi energy lost must equal the integrated damping power (carried as a state
    # by the model), to the integrator's tolerance; and the loss must be large enough for the check to bite.
    scene = libration_scene(theta_deg=20.0, EA=1e2, alpha=20.0)
    traj = jt.simulate(scene, "bead:4", t1=2 * np.pi / OMEGA, n_saves=201, rtol=1e-10, atol=1e-10)
    energy, dissipated = np.asarray(traj.energy), np.asarray(traj.dissipated)
    scale = abs(energy[0])
    loss = (energy[0] - energy[-1]) / scale
    budget = np.max(np.abs(energy + dissipated - energy[0])) / scale
    assert np.all(np.diff(dissipated) >= -1e-15 * scale)  # damping only dissipates
    assert loss > 1e-5, loss
    assert budget < 1e-3 * loss and budget < 1e-8, (budget, loss)
