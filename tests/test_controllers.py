"""Deployers with length dynamics: the tension control law through a capstan reel, the capstan reel with a brake,
and the linear rate controller (seed Eqs. 2.16, 2.34; derivations in docs/models.md, "Length dynamics").

Physics checked:
- the linearised closed loops of the rigid dumbbell about L = L_c, θ = 0 (characteristic quartics derived in
  docs/models.md): the Jacobian of the vector field has exactly their roots, and the tension law's stability
  region a > 3, b > 0;
- the rate controller with length gains alone: L − L_c obeys ẍ + g₁ω ẋ + g₀ω² x = 0 (closed form);
- a free-space reel with no torque on the rigid dumbbell conserves energy (end body + reel) and the end body's
  angular momentum about the platform;
- a tension-law retrieval: rigid dumbbell, elastic dumbbell and bead model agree (light tether), the bead
  model's energy budget closes across its removals, and the length reaches its target;
- running out of stored tether stops the run with an error saying so; scene files round-trip; gradients of a
  closed-loop outcome with respect to the control gains equal central differences.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jtether as jt
from helpers import OMEGA, central_difference, jacobian_eigenvalues as model_eigenvalues

ORBIT = 2 * np.pi / OMEGA
END_MASS = 50.0


def hill_scene(deployer, *, length=2000.0, density=1e-5, EA=1e4, theta=0.1, law=None):
    return jt.Scene(
        field=jt.HillFrame(OMEGA),
        tether=jt.Tether(length, density, EA, jt.KelvinVoigt(0.1) if law is None else law),
        end_body=jt.EndBody(END_MASS),
        initial=jt.Equilibrium(theta),
        deployer=deployer,
    )


def tension_reel(a=4.0, b=2.0, target=1000.0, inertia=0.02, radius=0.1, stored=5000.0):
    return jt.Reel(inertia, radius, stored, jt.TensionLaw(a, b, target), min_length=5.0)


def jacobian_eigenvalues(scene):
    """Eigenvalues [in units of ω] of the rigid dumbbell's vector field at the scene's initial state."""
    return model_eigenvalues(jt.RigidDumbbell(), scene) / OMEGA


def assert_roots_among(roots, eigenvalues, tol=1e-7):
    for root in roots:
        assert np.min(np.abs(eigenvalues - root)) < tol * max(1.0, abs(root)), (root, eigenvalues)


@pytest.mark.parametrize("a, b, c, d", [(4.0, 2.0, 0.0, 0.0), (10.0, 0.5, 0.0, 0.0), (2.5, 1.0, 0.0, 0.0),
                                        (4.4, 4.4, 0.4, 3.4)])
def test_tension_law_linearised_closed_loop(a, b, c, d):
    # At L = L_c, θ = 0 the commanded tension 3mω²L_c holds the end body still. With κ = m/(m + μ) (μ = I/R²,
    # the reel's rim mass), the in-plane loop's characteristic polynomial in s/ω is
    #   s⁴ + κb s³ + (κ(a − 3) + 3 + 2κ(d + 2)) s² + κ(3b + 2c) s + 3κ(a − 3);
    # for c = d = 0 it is Hurwitz exactly when a > 3 and b > 0.
    law = jt.TensionLaw(a, b, 1000.0, c=c, d=d)
    reel = jt.Reel(0.5 * 0.1**2, 0.1, 5000.0, law, min_length=5.0)  # μ = 0.5 kg
    scene = hill_scene(reel, length=1000.0, density=0.0, theta=0.0)
    kappa = END_MASS / (END_MASS + 0.5)
    roots = np.roots([1.0, kappa * b, kappa * (a - 3) + 3 + 2 * kappa * (d + 2), kappa * (3 * b + 2 * c),
                      3 * kappa * (a - 3)])
    eigenvalues = jacobian_eigenvalues(scene)
    assert_roots_among(roots, eigenvalues)
    # The remaining eigenvalues: out-of-plane libration ±2i and the work accumulator's 0.
    assert_roots_among([2j, -2j, 0.0], eigenvalues)
    if c == d == 0:
        assert (np.max(roots.real) < 0) == (a > 3 and b > 0)


def test_rate_controller_linearised_closed_loop():
    # L̈ = −ω²L_c(g₀u + g₁u̇/ω + g₂θ + g₃θ̇/ω), u = L/L_c − 1, with θ̈ = −3ω²θ + 2ωu̇ in the Hill frame:
    #   (s² + g₁s + g₀)(s² + 3) + 2s(g₂ + g₃s) = 0.
    gains = np.array([1.0, 2.0, -0.5, 0.3])
    controller = jt.LinearRateController(gains, 1000.0, min_length=10.0, max_length=5000.0)
    scene = hill_scene(controller, length=1000.0, density=0.0, theta=0.0)
    g0, g1, g2, g3 = gains
    roots = np.roots([1.0, g1, 3 + g0 + 2 * g3, 3 * g1 + 2 * g2, 3 * g0])
    assert_roots_among(roots, jacobian_eigenvalues(scene))
    # Libration feedback g₂ < 0 damps the libration pair: near θ's frequency w it makes L̇ ≈ (g₂/w²)L_cθ̇, and
    # θ̈ = −3ω²θ + 2ωL̇/L then carries a damping term. The least-damped pair moves left of where g₂ = 0 puts it.
    undamped = np.roots([1.0, g1, 3 + g0 + 2 * g3, 3 * g1, 3 * g0])
    assert np.max(roots.real) < np.max(undamped.real) < 0


def test_rate_controller_length_gains_give_damped_oscillator():
    # Length gains alone: x = L − L_c obeys ẍ + g₁ω ẋ + g₀ω² x = 0, whatever the libration does.
    g0, g1 = 2.0, 0.8
    controller = jt.LinearRateController([g0, g1, 0.0, 0.0], 1500.0, min_length=10.0, max_length=5000.0,
                                         initial_rate=0.3)
    scene = hill_scene(controller, length=1000.0, theta=0.1)
    traj = jt.simulate(scene, "dumbbell", t1=ORBIT, solver="kvaerno5", rtol=1e-9, atol=1e-9, n_saves=101)
    t = np.asarray(traj.t)
    zeta, wn = g1 / (2 * np.sqrt(g0)), np.sqrt(g0) * OMEGA
    wd = wn * np.sqrt(1 - zeta**2)
    x0, v0 = 1000.0 - 1500.0, 0.3
    x = np.exp(-zeta * wn * t) * (x0 * np.cos(wd * t) + (v0 + zeta * wn * x0) / wd * np.sin(wd * t))
    # The solver's tolerance on the scaled state (lengths in L₀) bounds the error: 1e-9·1000 m, ×100 for the run.
    np.testing.assert_allclose(np.asarray(traj.length) - 1500.0, x, atol=1e-4)


def test_free_reel_conserves_energy_and_angular_momentum():
    # Free space, no torque, massless rigid link: the end body's angular momentum m L² θ̇ about the platform is
    # conserved (the link is central), and so is ½m|v|² + ½μL̇² (the reel's kinetic energy, μ = I/R²).
    inertia, radius, mass = 0.1, 0.1, 10.0
    reel = jt.Reel(inertia, radius, 1000.0, jt.BrakeTorque(0.0, 0.0), min_length=10.0, initial_rate=0.2)
    scene = jt.Scene(
        field=jt.FreeSpace(), tether=jt.Tether(100.0, 0.0, 1e4, jt.Hooke()), end_body=jt.EndBody(mass),
        initial=jt.StraightLine(direction=(0.0, 0.0, 1.0), velocity=(1.0, 0.0, 0.0)), deployer=reel,
    )
    traj = jt.simulate(scene, "dumbbell", t1=200.0, solver="tsit5", rtol=1e-10, atol=1e-10, n_saves=51)
    r, v = np.asarray(traj.positions[:, 0]), np.asarray(traj.velocities[:, 0])
    length = np.linalg.norm(r, axis=1)
    np.testing.assert_allclose(length, np.asarray(traj.length), rtol=1e-12)
    radial_speed = np.sum(r * v, axis=1) / length
    energy = 0.5 * mass * np.sum(v**2, axis=1) + 0.5 * (inertia / radius**2) * radial_speed**2
    momentum = mass * np.cross(r, v)[:, 1]
    assert length[-1] > 150.0  # the centrifugal pull spooled tether out
    np.testing.assert_allclose(energy, energy[0], rtol=1e-8)
    np.testing.assert_allclose(momentum, momentum[0], rtol=1e-8)


RETRIEVAL = dict(t1=2 * ORBIT, solver="kvaerno5", rtol=1e-8, atol=1e-8, n_saves=201)


@pytest.fixture(scope="module")
def tension_law_retrieval():
    scene = hill_scene(tension_reel())
    runs = {model: jt.simulate(scene, model, **RETRIEVAL)
            for model in ("dumbbell", "dumbbell:elastic", "bead:5", "ritz:3")}
    return scene, runs


@pytest.mark.slow  # the fixture's four Kvaerno5 runs: 87 s of the default run's 14 min on a slowed machine
def test_tension_law_retrieval_models_agree(tension_law_retrieval):
    # ρL/m = 4e-4 and the static stretch 3mω²L/EA ≈ 2e-5: the three models differ by the tether's inertia and
    # stretch, ~1e-3 of L at most; the closed loop (a = 4, b = 2) brings L to L_c = 1000 m within 2 %.
    _, runs = tension_law_retrieval
    rigid = runs["dumbbell"]
    for model in ("dumbbell:elastic", "bead:5", "ritz:3"):
        other = runs[model]
        np.testing.assert_allclose(np.asarray(other.length), np.asarray(rigid.length), rtol=2e-3)
        np.testing.assert_allclose(np.asarray(other.theta), np.asarray(rigid.theta), atol=3e-3)
    assert abs(float(rigid.length[-1]) - 1000.0) < 20.0
    assert runs["bead:5"].stats["removed"] >= 1


@pytest.mark.slow  # shares the fixture above
def test_tension_law_retrieval_bookkeeping(tension_law_retrieval):
    # Energy budget (docs/references.md §2) across the removals, to the solver tolerance; deployed mass = ρL. (The Ritz
    # model's too: its exit force is the weak form's reaction, docs/ritz.md §4.)
    scene, runs = tension_law_retrieval
    for model, tolerance in (("dumbbell:elastic", 1e-6), ("bead:5", 1e-6), ("ritz:3", 1e-6)):
        traj = runs[model]
        budget = np.asarray(traj.energy - traj.energy[0] + traj.dissipated - traj.deployer_work - traj.remesh_energy)
        assert np.max(np.abs(budget)) < tolerance * np.max(np.abs(np.asarray(traj.deployer_work)))
        np.testing.assert_allclose(np.asarray(traj.tether_mass), float(scene.tether.density) * np.asarray(traj.length),
                                   rtol=1e-12)


@pytest.mark.slow
def test_tension_law_retrieval_hybrid_agrees(tension_law_retrieval):
    # The hybrid under the closed-loop reel (L, L̇ as states, L̈ from the Ritz segment's exit tension): the same
    # bounds as the other models above, and its budget across the bead merges to the solver tolerance (measured
    # 9.3e-8 of the work with the exit force read from the Ritz segment's slope; L within 9.4e-4, θ within 2.7e-4
    # rad of the rigid dumbbell).
    scene, runs = tension_law_retrieval
    hybrid = jt.simulate(scene, "hybrid:3,14", **RETRIEVAL)
    rigid = runs["dumbbell"]
    np.testing.assert_allclose(np.asarray(hybrid.length), np.asarray(rigid.length), rtol=2e-3)
    np.testing.assert_allclose(np.asarray(hybrid.theta), np.asarray(rigid.theta), atol=3e-3)
    assert hybrid.stats["removed"] >= 1
    budget = np.asarray(hybrid.energy - hybrid.energy[0] + hybrid.dissipated - hybrid.deployer_work
                        - hybrid.remesh_energy)
    assert np.max(np.abs(budget)) < 1e-6 * np.max(np.abs(np.asarray(hybrid.deployer_work)))
    np.testing.assert_allclose(np.asarray(hybrid.tether_mass), float(scene.tether.density) * np.asarray(hybrid.length),
                               rtol=1e-12)


@pytest.mark.slow
def test_hybrid_stops_at_its_shortest_length():
    # hybrid:3,7 has ℓ = 1000 m: with the end body the only bead left it cannot go below 1.5ℓ = 1500 m, so the
    # retrieval to 1000 m stops there with an error that says so (the limit event, before any NaN). Slow: 34 s of
    # compile for one error message; the default run keeps the limit event under a reel (the dumbbells below) and
    # the hybrid's shortest length for prescribed profiles (test_hybrid.py).
    with pytest.raises(jt.SimulationError, match="fell to 1500 m, the shortest hybrid:3,7 represents"):
        jt.simulate(hill_scene(tension_reel()), "hybrid:3,7", **RETRIEVAL)


@pytest.mark.parametrize("model", ["dumbbell", pytest.param("dumbbell:elastic", marks=pytest.mark.slow)])
def test_reel_length_limit_stops_with_error(model):
    # The retrieval above passes 1500 m on its way to 1000 m; a reel that may not go below 1500 m stops there. The
    # elastic dumbbell's case (16 s, its own compile) runs with -m slow: the limit is the deployer's, not the model's.
    reel = eqx.tree_at(lambda r: r.min_length, tension_reel(), jnp.asarray(1500.0))
    with pytest.raises(jt.SimulationError, match=r"deployer's range \[1500, 7000\] m"):
        jt.simulate(hill_scene(reel), model, **RETRIEVAL)


@pytest.mark.parametrize("deployer", [
    jt.LinearRateController([1.0, 2.0, 0.5, 0.0], 1000.0, min_length=10.0, max_length=5000.0, initial_rate=-1.0),
    tension_reel(),
    jt.Reel(0.02, 0.1, 500.0, jt.BrakeTorque(0.01, 0.002), min_length=5.0, initial_rate=0.5),
])
def test_scene_file_round_trip(deployer):
    scene = hill_scene(deployer)
    parsed = jt.parse_scene(jt.dump_scene(scene)).scene
    assert type(parsed.deployer) is type(deployer)
    leaves = jax.tree_util.tree_leaves(deployer)
    assert all(np.allclose(x, y) for x, y in zip(leaves, jax.tree_util.tree_leaves(parsed.deployer), strict=True))


BASE = """
[field]
kind = "hill"
altitude = 400e3
[tether]
length = 2000.0
density = 1e-5
EA = 1e4
[end_body]
mass = 50.0
"""


@pytest.mark.parametrize("deployment, message", [
    ('kind = "rate_controller"\ngains = [1, 2]\ntarget_length = 1e3\nmin_length = 10\nmax_length = 5e3',
     "deployment.gains must have shape"),
    ('kind = "reel"\ninertia = -1\nradius = 0.1\nstored_length = 100\nmin_length = 1', "deployment.inertia"),
    ('kind = "reel"\ninertia = 1\nradius = 0.1\nstored_length = 100\nmin_length = 1\nfriction = -2',
     "deployment.friction"),
    ('kind = "tension_law"\na = 4\nb = 2\ntarget_length = 1e3\ninertia = 1\nradius = 0.1\nstored_length = 100\n'
     'min_length = 1\ntorque = 3', "unknown key 'deployment.torque'"),
    ('kind = "rate_controller"\ngains = [1, 2, 0, 0]\ntarget_length = 1e3\nmin_length = 3000\nmax_length = 5e3',
     "must lie strictly inside"),
])
def test_scene_file_rejects_bad_deployers(deployment, message):
    with pytest.raises(ValueError, match=message):
        jt.parse_scene(BASE + "[deployment]\n" + deployment)


def test_tension_law_needs_hill_frame():
    with pytest.raises(ValueError, match="field.kind = 'hill'"):
        jt.Scene(field=jt.UniformGravity(9.81), tether=jt.Tether(100.0, 1e-3, 1e4, jt.Hooke()),
                 end_body=jt.EndBody(10.0), deployer=tension_reel(target=100.0, stored=50.0))


@pytest.mark.slow
def test_gradient_through_tension_law_retrieval():
    # d(final libration angle)/d(a, b) through a closed-loop retrieval with the elastic dumbbell (the padded,
    # event-driven solve with L, L̇ as states) against central differences, 1e-4 relative (see test_gradients.py
    # for the tolerance argument at rtol 1e-9). Slow (60 s, the default run's second longest): the default run
    # keeps a gradient through the padded solve (tests/test_gradients.py, insertions and a removal) and through a
    # tension law in a reel (tests/test_feedback_laws.py).
    base = hill_scene(tension_reel())
    model = jt.DeployingBead.elastic_dumbbell(base)

    def final_theta(gains):
        reel = eqx.tree_at(lambda r: (r.torque.a, r.torque.b), base.deployer, (gains[0], gains[1]))
        scene = eqx.tree_at(lambda s: s.deployer, base, reel)
        traj = jt.simulate(scene, model, t1=0.5 * ORBIT, solver="kvaerno5", rtol=1e-9, atol=1e-9, n_saves=3,
                           max_steps=8192)
        return traj.theta[-1]

    x = jnp.array([4.0, 2.0])
    grad = np.asarray(eqx.filter_jit(jax.grad(final_theta))(x))
    fd = central_difference(eqx.filter_jit(final_theta), x)
    np.testing.assert_allclose(grad, fd, rtol=1e-4)
