"""The hybrid Ritz + bead model (seed §2.3): statics against docs/references.md §4, the libration frequencies √3ω and 2ω and the
first axial frequency (docs/references.md §3, §5) from the Jacobian, the exactness of a bead cut and of a bead
merge on a straight line, station keeping against ritz:3 and bead:20, the 'hybrid:m,N' spec, a deployment against
the Ritz model and the dumbbell's steady angle, a retrieval through six merges against the Ritz model, and the
gradient through bead cuts against finite differences. (Under a closed-loop reel: tests/test_controllers.py.)"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import jtether as jt
from helpers import (OMEGA, THETA_STAR, assert_gradient_matches, axial_beta, check_case, exact_hooke,
                     eigenvalues_with_roundoff, exponential_deployment, exponential_deployment_t1, hanging_line,
                     jacobian, jacobian_eigenvalues, libration_scene)
from jtether._models._hybrid import basis_at

RITZ = jt.Ritz(3)
DEPLOY_T1 = exponential_deployment_t1(500.0)  # 500 m → 2 km, as in tests/test_ritz.py
DEPLOY_TOL = dict(rtol=1e-7, atol=1e-7)

RETRIEVAL_KAPPA = -0.3 * OMEGA


def retrieval_scene():
    # Exponential retrieval 2 km → 500 m at L̇/L = −0.3ω, ρL/M = 0.04 at the start, started at the dumbbell's
    # steady angle sin 2θ* = 4κ/(3ω) (docs/references.md §3; for κ < 0 the libration about it grows as the line shortens).
    theta = 0.5 * np.arcsin(4 * RETRIEVAL_KAPPA / (3 * OMEGA))
    return jt.Scene(jt.HillFrame(OMEGA), jt.Tether(2000.0, 1e-3, 1e4, jt.KelvinVoigt(1.0)), jt.EndBody(50.0),
                    initial=jt.Equilibrium(theta), deployer=jt.Exponential(RETRIEVAL_KAPPA, 500.0))


def static_end_error(n_segments):
    scene = check_case()
    model = jt.Hybrid.for_scene(scene, 3, n_segments)
    nodes = eqx.filter_jit(lambda sc: model.observe(0.0, model.initial_state(sc), sc))(scene)
    z_exact, _ = exact_hooke(1.0)
    return abs(float(nodes.positions[0, 2]) / z_exact - 1)


def test_static_end_height_converges_with_bead_spacing():
    # The beads lump the tether mass (second order in ℓ, as tests/test_static.py shows for the bead model); the
    # Ritz segment is spectral. Measured: 2.2e-4 at ℓ = L/8 (6 beads), 6.4e-5 at L/16 (14 beads), order 1.8
    # (the Ritz segment, 1–2ℓ long, takes a share of the line that changes with ℓ, so the order is not exactly 2).
    e8, e16 = static_end_error(8), static_end_error(16)
    assert e16 < 1e-4 and 1.5 < np.log2(e8 / e16) < 2.5, (e8, e16)


def test_small_amplitude_libration_frequencies():
    # The two slowest oscillations of the linearised hybrid at the vertical equilibrium (light tether, ρL/M = 1e-3,
    # libration_scene): out of plane 2ω holds for any mass distribution along a straight line (exact: measured
    # 1e-12); in plane √3ω shifts with the tether's mass and stretch (measured −2.6e-5 for hybrid:3,4, the same
    # for 3,8; the 1e-3 of the foundation tests would not bite, so the bound is 1e-4). Nothing grows (Re λ ≤ 0).
    # Round-off: the eigenvalues' own bounds (helpers.eigenvalues_with_roundoff: ~1e-9 s⁻¹ for the slow pairs, the
    # Jacobian's norm being set by the damped axial modes, αΩ² ~ 1e7 s⁻¹ before balancing), i.e. ~5e-7 of 2ω.
    eig, roundoff = eigenvalues_with_roundoff(jacobian(jt.Hybrid.for_scene(libration_scene(), 3, 4),
                                                       libration_scene()))
    up = eig.imag > 1e-12
    order = np.argsort(eig.imag[up])
    slow, bound = eig.imag[up][order] / OMEGA, roundoff[up][order] / OMEGA
    assert abs(slow[0] / np.sqrt(3) - 1) < 1e-4 and abs(slow[1] - 2) < bound[1], (slow[:2], bound[:2])
    assert slow[2] > 50  # the rest are axial and transverse string modes, far above
    assert np.all(eig.real < roundoff), np.max(eig.real - roundoff)


def axial_error(n_segments):
    """Relative error of the first axial frequency of a heavy line (ρL/M = 1) hanging in uniform gravity against
    docs/references.md §5, β₁ tan β₁ = ρL/M."""
    scene, c_over_L = hanging_line(1.0)
    eig = jacobian_eigenvalues(jt.Hybrid.for_scene(scene, 3, n_segments), scene)
    exact = axial_beta(1.0) * c_over_L
    omega = eig.imag[eig.imag > 0]
    return omega[np.argmin(np.abs(omega - exact))] / exact - 1


def test_first_axial_frequency_converges_with_bead_spacing():
    # The beads lump mass, so the frequency falls below the exact one with an error second order in ℓ (as the bead
    # model's, tests/test_static.py), the spectral Ritz segment adding nothing visible. Measured: −6.8e-4 at
    # ℓ = L/8, −1.9e-4 at L/16 (order 1.85; the Ritz segment's share of the line changes with ℓ, as in the statics).
    e8, e16 = axial_error(8), axial_error(16)
    assert -5e-4 < e16 < 0 and e8 < e16 and 1.5 < np.log2(e8 / e16) < 2.5, (e8, e16)


def test_bead_cut_carries_the_curve_over_exactly():
    # Cutting a bead re-expands the Ritz polynomial on [0, σ*]: the new segment must be the old curve there, in
    # position and material velocity, and the new bead the old hybrid point (to round-off).
    scene = exponential_deployment(500.0)
    model = jt.Hybrid.for_scene(scene, 3, 8)
    (y, n) = model.initial_state(scene)
    y = (y[0] + 0.01 * jnp.arange(9.0).reshape(3, 3) ** 2 / 9, y[1] + 0.02, *y[2:])  # a curved, moving segment
    t = jnp.asarray(1000.0)
    eta, _, _ = model._lengths(t, y, n, scene)
    y_new, n_new = model.insert(t, y, n, scene)
    ell = model.segment_length
    before = model.observe(t, y, (scene, n))
    after = model.observe(t, y_new, (scene, n_new))
    sigma = np.linspace(0.0, 1.0, 7)
    old = model.ritz.at(*model._unscale(y, scene)[:2], model._lengths(t, y, n, scene), scene,
                        (eta - ell) / eta * sigma)
    new = model.ritz.at(*model._unscale(y_new, scene)[:2], model._lengths(t, y_new, n_new, scene), scene, sigma)
    assert n_new == n + 1
    assert np.allclose(new["r"], old["r"], rtol=0, atol=1e-9) and np.allclose(new["v"], old["v"], rtol=0, atol=1e-10)
    assert np.allclose(after.positions[n], before.positions[n], rtol=0, atol=1e-9)  # old c is bead n now


def straight_line_state(model, scene, t, strain=1e-3, spin=(0.0, 2e-3, 0.0)):
    """A straight line along a fixed direction, uniformly stretched, in rigid rotation at `spin` [rad/s] while it
    slides in or out at the profile's L̇(1 + ε): position and material velocity are linear in the natural
    distance from the exit, so the Ritz space holds it exactly on any segment."""
    (y, n) = model.initial_state(scene)
    length, time = model.scales(scene)
    eta, rate, _ = model._lengths(t, y, n, scene)
    e = jnp.array([0.3, 0.1, 0.9]) / np.linalg.norm([0.3, 0.1, 0.9])
    spin, slide = jnp.asarray(spin), rate * (1 + strain) * e
    nodes = jnp.asarray(np.linspace(0.1, 0.9, model.order))
    phi, dphi = basis_at(model.order, nodes)
    r = ((1 + strain) * eta * nodes)[:, None] * e
    r_t = jnp.cross(spin, r) + slide - (rate * (1 - nodes) / eta)[:, None] * ((1 + strain) * eta * e)
    q, qd = jnp.linalg.solve(phi, r), jnp.linalg.solve(phi, r_t)
    beads = (jnp.arange(model.capacity_beads) < n)[:, None]
    distance = eta + (n - jnp.arange(model.capacity_beads)) * model.segment_length
    rb = jnp.where(beads, ((1 + strain) * distance)[:, None] * e, 0.0)
    vb = jnp.where(beads, jnp.cross(spin, rb) + slide, 0.0)
    exact = lambda s, ell: (((1 + strain) * ell * s)[:, None] * e,  # noqa: E731
                            jnp.cross(spin, ((1 + strain) * ell * s)[:, None] * e) + slide)
    return (q / length, qd * (time / length), rb / length, vb * (time / length), y[4]), n, exact


def test_bead_merge_reproduces_a_straight_line_exactly():
    # The merged curve is the L² projection of the old segment and the link (docs/ritz.md §7): a straight,
    # uniformly stretched line in rigid rotation, sliding at L̇(1 + ε), lies in the Ritz space on the merged
    # segment too, so the projection must return it to round-off; mass is conserved (ρL before and after).
    # Measured: 2.8e-14 m (on 289 m), 1.1e-16 m/s and the mass to the bit; the bounds are ≥ 100× that, room for the
    # projection's small linear solve to round differently under other LAPACK kernels.
    scene = retrieval_scene()
    model = jt.Hybrid.for_scene(scene, 3, 8)
    t = jnp.asarray(300.0)
    y, n, exact = straight_line_state(model, scene, t)
    y_new, n_new = model.remove(t, y, n, scene)
    eta, _, _ = model._lengths(t, y_new, n_new, scene)
    assert n_new == n - 1 and np.isclose(float(eta), float(model._lengths(t, y, n, scene)[0]) + model.segment_length)
    sigma = np.linspace(0.0, 1.0, 9)
    new = model.ritz.at(*model._unscale(y_new, scene)[:2], model._lengths(t, y_new, n_new, scene), scene, sigma)
    r_exact, v_exact = exact(sigma, eta)
    assert np.max(np.abs(np.asarray(new["r"] - r_exact))) < 1e-10  # m, on a 2 km line
    assert np.max(np.abs(np.asarray(new["v"] - v_exact))) < 1e-12  # m/s, on speeds of ~1 m/s
    assert np.isclose(float(model.tether_mass(t, y_new, (scene, n_new))), float(model.tether_mass(t, y, (scene, n))),
                      rtol=1e-14)


@pytest.mark.slow
def test_deployment_agrees_with_ritz_and_holds_the_steady_angle():
    # 500 m → 2 km with hybrid:3,8 (ℓ = 250 m, six cuts) against ritz:3 on the same scene. Both represent the
    # tether-mass effect (relative size ρL/M ≤ 2e-3) with small discretisation errors, so they agree far better
    # than with the dumbbell: measured 2.7e-6 rad, 2.5 mm end body, 2.6e-5 platform tension (read at different
    # points: the tension varies by < 2e-3 along the line, the tolerance is 1e-3). |θ − θ*| as for the Ritz model.
    # The energy budget (with the remesh term) closes to the integrator's tolerance (the exit force is the weak
    # form's reaction, docs/ritz.md §4): measured 5.5e-10 of |E| at rtol 1e-7, tolerance 1e-8.
    scene = exponential_deployment(500.0)
    model = jt.Hybrid.for_scene(scene, 3, 8)
    hybrid = jt.simulate(scene, model, t1=DEPLOY_T1, n_saves=101, **DEPLOY_TOL)
    ritz = jt.simulate(scene, RITZ, t1=DEPLOY_T1, n_saves=101, **DEPLOY_TOL)
    assert hybrid.stats["inserted"] == 6
    assert np.max(np.abs(np.asarray(hybrid.theta) - THETA_STAR)) < 2e-3 * THETA_STAR
    assert np.max(np.abs(np.asarray(hybrid.theta - ritz.theta))) < 2e-5
    assert np.max(np.linalg.norm(np.asarray(hybrid.end_position - ritz.end_position), axis=-1)) < 0.04
    assert np.max(np.abs(np.asarray(hybrid.tension_platform / ritz.tension_platform) - 1)) < 1e-3
    energy, work, lost, remesh = (np.asarray(a) for a in (hybrid.energy, hybrid.deployer_work, hybrid.dissipated,
                                                          hybrid.remesh_energy))
    scale = np.max(np.abs(energy))
    assert np.max(np.abs(energy - energy[0] + lost - work - remesh)) < 1e-8 * scale


def test_hybrid_spec_needs_the_scene():
    scene = check_case()
    assert jt.model_from_spec("hybrid:3,4", scene) == jt.Hybrid.for_scene(scene, 3, 4)
    with pytest.raises(ValueError, match="needs integers"):
        jt.model_from_spec("hybrid:3", scene)
    with pytest.raises(ValueError, match="pass a concrete scene"):
        jt.model_from_spec("hybrid:3,4")


def station_keeping_check(models):
    # A heavy tether (ρL/M = 1), 2 km at 400 km, 5.7° off the vertical, Kelvin–Voigt α = 1 s, 3000 s: the hybrid
    # (Ritz segment + 3 beads of 500 m), ritz:3 (spectral: its error on this scene is ~5e-6 m, docs/ritz.md) and
    # bead:20 (second order in ℓ: ~2e-5 m at ρL/M = 1, experiments/ritz_vs_bead.py). Measured spread 5e-5 m in the
    # end-body position and 3.5e-4 of the platform tension; the bounds are twice that.
    scene = jt.Scene(field=jt.HillFrame(OMEGA), tether=jt.Tether(2000.0, 5e-3, 1e4, jt.KelvinVoigt(1.0)),
                     end_body=jt.EndBody(10.0), initial=jt.Equilibrium(0.1))
    runs = {m: jt.simulate(scene, m, t1=3000.0, solver="kvaerno5", rtol=1e-8, atol=1e-8, n_saves=11)
            for m in ("ritz:3", *models)}
    reference = runs["ritz:3"]
    for m in models:
        np.testing.assert_allclose(np.asarray(runs[m].positions[:, 0]), np.asarray(reference.positions[:, 0]),
                                   atol=1e-4)
        np.testing.assert_allclose(np.asarray(runs[m].tension_platform), np.asarray(reference.tension_platform),
                                   rtol=7e-4)


@pytest.mark.slow
def test_station_keeping_agrees_with_ritz():
    station_keeping_check(["hybrid:3,4"])


@pytest.mark.slow
def test_station_keeping_bead_agrees_with_ritz():
    # bead:20 under Kvaerno5 on this heavy line made this the slowest test of the default run (141 s of the 39 min
    # baseline; its implicit steps factor a 121-state Jacobian). The hybrid's agreement with ritz:3 on the same
    # scene stays in the default run (test_station_keeping_agrees_with_ritz).
    station_keeping_check(["bead:20"])


RETRIEVAL_T1 = 0.999 * np.log(4.0) / abs(RETRIEVAL_KAPPA)  # just before the profile stops at 500 m


@pytest.mark.slow  # 45 s; the default run keeps the exact bead merge (a unit test) and the deployment against ritz
@pytest.mark.xdist_group("hybrid_retrieval")
def test_retrieval_merges_beads_and_agrees_with_ritz():
    # 2 km → 500 m with hybrid:3,8 (ℓ = 250 m): seven beads at the start, one at the end, so six merges. Against
    # ritz:6 (spectral; ritz:3 and bead:20 are within 1.0 and 1.6 cm of it) the hybrid's end body is 7.9 cm off
    # and θ 7.4e-5 rad: the bead part's lumping error, second order in ℓ (bead:20's 1.6 cm × (250/100)² = 10 cm);
    # ritz:3 is used here (within 1 cm of ritz:6). Bounds: twice the measured. The budget, across the merges,
    # closes to the solver tolerance (docs/ritz.md §4): measured 1.9e-10 of the work at rtol 1e-8, bound 1e-8.
    scene = retrieval_scene()
    kw = dict(t1=RETRIEVAL_T1, solver="kvaerno5", rtol=1e-8, atol=1e-8, n_saves=41)
    hybrid = jt.simulate(scene, "hybrid:3,8", **kw)
    ritz = jt.simulate(scene, RITZ, **kw)
    assert hybrid.stats["removed"] == 6 and hybrid.stats["inserted"] == 0
    assert np.max(np.linalg.norm(np.asarray(hybrid.end_position - ritz.end_position), axis=-1)) < 0.16
    assert np.max(np.abs(np.asarray(hybrid.theta - ritz.theta))) < 1.5e-4
    np.testing.assert_allclose(np.asarray(hybrid.tether_mass), float(scene.tether.density) * np.asarray(hybrid.length),
                               rtol=1e-12)
    energy, work, lost, remesh = (np.asarray(a) for a in (hybrid.energy, hybrid.deployer_work, hybrid.dissipated,
                                                          hybrid.remesh_energy))
    assert np.max(np.abs(energy - energy[0] + lost - work - remesh)) < 1e-8 * np.max(np.abs(work))


def test_shortest_length_is_refused_before_compiling():
    # With only the end body left as a bead no merge is possible: the profile must stay above (1 + remove_below)ℓ.
    with pytest.raises(ValueError, match=r"shorter than the hybrid model's shortest length .* n_segments ≥ 6"):
        jt.Hybrid.for_scene(retrieval_scene(), 3, 4)


@pytest.mark.slow
def test_gradient_through_bead_cuts():
    # d(final θ)/d(profile coefficients) through a deployment 300 m → 850 m with hybrid:2,6 (ℓ = 142 m, four cuts),
    # against central differences to 1e-4 (the tolerance argument of tests/test_gradients.py, at rtol 1e-9).
    def scene_of(c):
        return jt.Scene(jt.HillFrame(OMEGA), jt.Tether(300.0, 1e-4, 1e4, jt.KelvinVoigt(1.0)), jt.EndBody(100.0),
                        initial=jt.Equilibrium(0.05), deployer=jt.SmoothProfile(5000.0, 850.0, c))

    c0 = np.asarray(jt.SmoothProfile.linear_like(5000.0, 850.0, 2).coefficients)
    model = jt.Hybrid.for_scene(scene_of(jnp.asarray(c0)), 2, 6)
    kw = dict(solver="kvaerno5", t1=5500.0, n_saves=3, rtol=1e-9, atol=1e-9, max_steps=8192)
    assert jt.simulate(scene_of(c0), model, **kw).stats["inserted"] == 4
    assert_gradient_matches(lambda c: jt.simulate(scene_of(c), model, **kw).theta[-1], c0)
