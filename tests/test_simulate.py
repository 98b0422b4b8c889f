"""simulate, the trajectory file, and the models' equations against docs/references.md §3 (the command line's run
of the default scene is checked with the README's examples, tests/test_readme.py)."""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jtether as jt
from jtether import _choice, _solve
from helpers import OMEGA, libration_scene


def test_repeated_calls_do_not_recompile():
    first = jt.simulate(libration_scene(theta_deg=2.0), "bead:3", t1=500.0, n_saves=11)
    cached = len(_solve._COMPILED)
    # New values of every physical parameter, same shapes: served by the same executable.
    other = libration_scene(theta_deg=4.0, EA=2e4, mass=50.0, density=2e-4, length=800.0, alpha=3.0)
    second = jt.simulate(other, "bead:3", t1=700.0, n_saves=11, rtol=1e-7, atol=1e-9)
    assert len(_solve._COMPILED) == cached
    assert second.stats["compile_seconds"] == 0.0
    assert not np.allclose(first.positions, second.positions)


def test_save_load_and_reproduce(tmp_path):
    scene_file = jt.parse_scene(jt.dump_scene(libration_scene(theta_deg=3.0)))
    traj = jt.simulate(scene_file, "bead:3", t1=500.0, n_saves=11)
    path = tmp_path / "out" / "run.npz"
    traj.save(path)
    assert sorted(p.name for p in path.parent.iterdir()) == ["run.npz"]  # no temporary left behind
    loaded = jt.Trajectory.load(path)
    assert np.array_equal(loaded.positions, traj.positions) and loaded.settings == traj.settings
    with np.load(path) as data:
        for key in ("t", "nodes", "active", "end_position", "length", "tension_platform", "energy"):
            assert key in data
    # Everything needed to rerun is in the file: the scene text and the solver settings.
    s = loaded.settings
    again = jt.simulate(jt.parse_scene(loaded.scene_toml), s["model"], t1=s["t1"], t0=s["t0"], n_saves=s["n_saves"],
                        solver=s["solver"], rtol=s["rtol"], atol=s["atol"], max_steps=s["max_steps"])
    assert np.array_equal(np.asarray(again.positions), np.asarray(traj.positions))


def test_solver_failure_says_where_and_why():
    with pytest.raises(jt.SimulationError, match=r"stopped at t = .* after 5 steps .*maximum number of solver steps"):
        jt.simulate(libration_scene(theta_deg=2.0), "bead:3", t1=500.0, n_saves=11, max_steps=5)
    traj = jt.simulate(libration_scene(theta_deg=2.0), "bead:3", t1=500.0, n_saves=11, max_steps=5, throw=False)
    assert "maximum number" in traj.stats["result"]


def test_a_non_finite_initial_state_ends_the_solve_at_once_and_says_so():
    # No step size mends a NaN state: an adaptive controller alone rejected every step from one until max_steps
    # (100 000 rejected steps, 6.7 s, reported as "maximum number of steps"). The engine's controller ends the
    # solve at its first step with diffrax's `nonfinite`; a concrete run reports the initial state (the message of
    # `RESULTS.initial_state_not_finite`), a traced one raises diffrax's "Nonfinite values detected". Here a NaN
    # that the concrete input checks cannot see: a traced initial direction under jit.
    from jtether._solve import StopIfNotFinite

    sol = dfx.diffeqsolve(dfx.ODETerm(lambda t, y, args: -y), dfx.Tsit5(), 0.0, 1.0, 0.1, jnp.array([jnp.nan]),
                          stepsize_controller=StopIfNotFinite(dfx.PIDController(rtol=1e-6, atol=1e-6)),
                          max_steps=1000, throw=False)
    assert sol.result == dfx.RESULTS.nonfinite and int(sol.stats["num_steps"]) == 1
    scene = libration_scene(theta_deg=2.0)

    @jax.jit
    def final_theta(direction):
        s = eqx.tree_at(lambda s: s.initial, scene, jt.StraightLine(direction=direction))
        return jt.simulate(s, "bead:3", t1=500.0, n_saves=11, solver="tsit5").theta[-1]

    with pytest.raises(Exception, match="Nonfinite .* values detected during solve"):
        jax.block_until_ready(final_theta(jnp.array([jnp.nan, 0.0, 1.0])))


def test_default_solver_follows_stiffness():
    stiff = libration_scene()
    assert jt.stiffness_ratio(stiff, jt.Bead(5)) > _choice.STIFFNESS_RATIO_IMPLICIT
    assert jt.default_solver(stiff, jt.Bead(5))[0] == "kvaerno5"
    assert jt.default_solver(stiff, jt.RigidDumbbell())[0] == "tsit5"


def test_rigid_dumbbell_matches_reference_equations():
    # docs/references.md §3 with L' = 0 at random states.
    scene = libration_scene()
    model = jt.RigidDumbbell()
    L, m, w = float(scene.tether.length), float(scene.end_body.mass), OMEGA
    _, T = jt._models._base.scales(scene)
    rng = np.random.default_rng(0)
    for theta, phi, dtheta, dphi in rng.uniform(-1, 1, (5, 4)) * [3.0, 1.4, 3 * w, 3 * w]:
        y = (jnp.asarray(theta), jnp.asarray(phi), jnp.asarray(dtheta * T), jnp.asarray(dphi * T))
        dy = model.vector_field(0.0, y, scene)
        ddtheta = 2 * np.tan(phi) * dphi * (dtheta - w) - 3 * w**2 * np.sin(theta) * np.cos(theta)
        ddphi = -np.sin(phi) * np.cos(phi) * ((dtheta - w) ** 2 + 3 * w**2 * np.cos(theta) ** 2)
        tension = m * L * (dphi**2 + np.cos(phi) ** 2 * (dtheta - w) ** 2
                           + w**2 * (3 * np.cos(theta) ** 2 * np.cos(phi) ** 2 - 1))
        assert np.allclose([float(dy[2]) / T, float(dy[3]) / T], [ddtheta, ddphi], rtol=1e-12, atol=1e-20)
        assert np.isclose(float(model.observe(0.0, y, scene).tensions[0]), tension, rtol=1e-12)


def test_elastic_dumbbell_approaches_rigid():
    # A stiff massless link stretches by ε ≈ T/EA ≈ 4e-7 here: end-body paths agree to about that, relative.
    # α = 0.44 s damps the link's axial mode (3.2 rad/s) at ζ ≈ 0.7; the release transient is gone after ~10 s
    # and the viscous lag of the tension behind the libration is αω ~ 1e-3 relative.
    scene = libration_scene(theta_deg=20.0, EA=1e6, alpha=0.44)
    kw = dict(t1=3000.0, n_saves=31, rtol=1e-10, atol=1e-10)
    rigid = jt.simulate(scene, "dumbbell", **kw)
    elastic = jt.simulate(scene, "dumbbell:elastic", **kw)
    error = np.max(np.abs(np.asarray(rigid.end_position - elastic.end_position))) / float(scene.tether.length)
    assert error < 1e-5, error
    assert np.allclose(rigid.tension_platform[1:], elastic.tension_platform[1:], rtol=1e-2)


def test_free_platform_equilibrium_and_hanging_line_stay_at_rest():
    base = libration_scene()
    free = jt.Scene(base.field, base.tether, base.end_body, jt.Platform(False, 500.0))
    model = jt.Bead(4)
    z = np.asarray(model.vertical_equilibrium(free))
    masses = np.asarray(model.node_masses(free))
    assert abs(np.sum(masses * z)) < 1e-12 * np.sum(masses) * float(base.tether.length)  # centre of mass at 0
    hanging = jt.Scene(jt.UniformGravity(), jt.Tether(100.0, 0.1, 1e5, jt.KelvinVoigt(0.01)), jt.EndBody(10.0))
    for scene, t1 in ((free, 600.0), (hanging, 5.0)):
        traj = jt.simulate(scene, model, t1=t1, n_saves=5, rtol=1e-10, atol=1e-10)
        drift = np.max(np.abs(np.asarray(traj.positions - traj.positions[0]))) / float(scene.tether.length)
        assert drift < 1e-8, drift


def test_straight_line_initial_condition():
    scene = jt.Scene(jt.FreeSpace(), jt.Tether(10.0, 0.1, 1e3, jt.Dashpot(0.01)), jt.EndBody(1.0),
                     initial=jt.StraightLine(jnp.array([1.0, 0.0, 0.0]), 1e-3, jnp.array([0.0, 0.5, 0.0])))
    y0 = jt.Bead(5).initial_state(scene)
    nodes = jt.Bead(5).observe(0.0, y0, scene)
    assert np.allclose(nodes.positions[:, 0], np.linspace(10.0, 0.0, 6) * (1 + 1e-3))
    assert np.allclose(nodes.tensions, 1e3 * 1e-3)
    assert np.allclose(nodes.velocities[:-1, 1], 0.5) and np.all(nodes.velocities[-1] == 0)


