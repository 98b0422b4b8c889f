"""The numpy peer of the benchmark (experiments/peers) integrates the same equations as jtether's bead model."""

import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import jtether as jt

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from experiments.peers.numpy_bead import NumpyBead  # noqa: E402

SCENES = Path(__file__).resolve().parents[1] / "examples" / "scenes"


def _perturbed_state(peer, seed=0):
    # Node displacements of 1e-3 of a segment: some segments slack, some taut, all strain rates non-zero.
    rng = np.random.default_rng(seed)
    y = peer.y0()
    n = peer.n
    scale = np.concatenate([np.full(3 * n, peer.ell0), np.full(3 * n, peer.ell0 / peer.time_scale)])
    return y + 1e-3 * scale * rng.standard_normal(y.shape)


@pytest.mark.parametrize("name, n", [("s1_stiff", 10), ("s1_soft", 4), ("s4a_swing", 20), ("s4b_hang", 8)])
def test_numpy_rhs_equals_jtether_vector_field(name, n):
    scene = jt.load_scene(SCENES / f"{name}.toml").scene
    peer = NumpyBead(scene, n)
    y = _perturbed_state(peer)
    r, v = peer.split(y)
    L, T = peer.length, peer.time_scale
    state = (jnp.asarray(r / L), jnp.asarray(v * T / L))
    if scene.tether.law.damped:
        state = state + (jnp.asarray(0.0),)
    out = peer.model.vector_field(0.0, state, scene)
    np.testing.assert_allclose(np.asarray(out[0]) * L, v, rtol=1e-14, atol=0)
    accel = peer.accel(r, v)
    # Round-off: each acceleration is a difference of two tension terms ~ EA·ε/m, and ε = ℓ/ℓ0 − 1 ~ 1e-3 loses
    # three digits; so the bound is 1e-11 at that force scale (observed: 1e-13 to 1e-12).
    force_scale = np.max(np.abs(peer.tensions(y))) / peer.masses.min()
    assert np.max(np.abs(np.asarray(out[1]) * L / T - accel)) < 1e-11 * force_scale
    # and the same initial state
    y0 = peer.model.initial_state(scene)
    np.testing.assert_allclose(peer.y0()[: 3 * n], np.asarray(y0[0]).ravel() * L, rtol=0, atol=1e-12 * L)
    # Tensions as jtether observes them
    np.testing.assert_allclose(np.asarray(peer.model.observe(0.0, state, scene).tensions), peer.tensions(y),
                               rtol=1e-10, atol=1e-10 * force_scale)


@pytest.mark.parametrize("name", ["s1_stiff", "s4a_swing"])
def test_numpy_jacobian_matches_finite_differences(name):
    scene = jt.load_scene(SCENES / f"{name}.toml").scene
    peer = NumpyBead(scene, 6)
    y = _perturbed_state(peer, seed=1)
    J = peer.jac(0.0, y).toarray()
    n = peer.n
    scale = np.concatenate([np.full(3 * n, peer.ell0), np.full(3 * n, peer.ell0 / peer.time_scale)])
    fd = np.empty_like(J)
    for j in range(y.size):
        e = np.zeros_like(y)
        e[j] = 1e-7 * scale[j]
        fd[:, j] = (peer.rhs(0.0, y + e) - peer.rhs(0.0, y - e)) / (2 * e[j])
    assert np.max(np.abs(J - fd)) < 1e-6 * np.max(np.abs(J))


# -- the variable-length peer (experiments/peers/numpy_deploying_bead.py) -----------------------------------------
from experiments.peers.numpy_deploying_bead import NumpyDeployingBead  # noqa: E402


@pytest.mark.parametrize("name", ["s2_deploy", "s3_retrieve"])
def test_numpy_profile_equals_jtether_rates(name):
    scene = jt.load_scene(SCENES / f"{name}.toml").scene
    peer = NumpyDeployingBead(scene, 4)
    L0 = scene.tether.length
    for t in np.linspace(-10.0, 6100.0, 23):
        length, rate, _ = scene.deployer.rates(jnp.asarray(t), L0)
        ours = peer.profile.rates(float(t))
        assert abs(ours[0] - float(length)) <= 1e-12 * float(scene.deployer.final_length + L0)
        assert abs(ours[1] - float(rate)) <= 1e-12 * abs(float(scene.deployer.final_length - L0)) / 6000.0


def _deploying_state(peer, n, t, seed):
    # The straight line of n active segments at time t, every node displaced by 1e-3 of a segment and moving.
    rng = np.random.default_rng(seed)
    eta, _ = peer.eta(t, n)
    sigma = np.cumsum(peer.ell0(eta, n)[::-1])[::-1]  # natural distance of each node from the platform
    e = np.array([0.3, 0.1, 1.0]) / np.linalg.norm([0.3, 0.1, 1.0])
    r = (1.0 + 2e-3) * sigma[:, None] * e + 1e-3 * peer.ell * rng.standard_normal((n, 3))
    v = 1e-3 * peer.ell / peer.time_scale * rng.standard_normal((n, 3))
    return r, v


@pytest.mark.parametrize("name, t, n", [("s2_deploy", 2000.0, 2), ("s2_deploy", 4000.0, 3), ("s3_retrieve", 1000.0, 4),
                                        ("s3_retrieve", 5000.0, 1)])
def test_numpy_deploying_rhs_equals_jtether_vector_field(name, t, n):
    scene = jt.load_scene(SCENES / f"{name}.toml").scene
    peer = NumpyDeployingBead(scene, 4)
    r, v = _deploying_state(peer, n, t, seed=n)
    L, T = peer.length_scale, peer.time_scale
    cap = peer.capacity
    q = np.zeros((cap, 3))
    p = np.zeros((cap, 3))
    q[:n], p[:n] = r / L, v * T / L
    state = (jnp.asarray(q), jnp.asarray(p), jnp.zeros(2))
    dq, dp, _ = peer.model.vector_field(jnp.asarray(t), state, (scene, jnp.asarray(n)))
    np.testing.assert_allclose(np.asarray(dq)[:n] * L, v, rtol=1e-14, atol=0)
    assert np.all(np.asarray(dp)[n:] == 0) and np.all(np.asarray(dq)[n:] == 0)
    accel = peer.accel(t, r, v, n)
    ours = np.asarray(dp)[:n] * L / T
    assert np.max(np.abs(ours - accel)) <= 1e-12 * np.max(np.abs(accel))
    # tensions as jtether observes them
    tensions = np.asarray(peer.model.observe(jnp.asarray(t), state, (scene, jnp.asarray(n))).tensions)[:n]
    np.testing.assert_allclose(tensions, peer.tensions(t, np.concatenate([r.ravel(), v.ravel()]), n), rtol=1e-12)


def test_numpy_deploying_peer_follows_jtether_through_an_insertion():
    # 13.9 m → 40 m in 3 s under jtether's smooth profile, in uniform gravity: with bead:4 (ℓ = 10 m) the line
    # starts as one segment and the first insertion (η = L > 15 m) falls at t ≈ 0.25 s, inside the 0.4 s run.
    scene = jt.Scene(jt.UniformGravity(), jt.Tether(13.9, 0.05, 2e4, jt.KelvinVoigt(0.01)), jt.EndBody(10.0),
                     deployer=jt.SmoothProfile.linear_like(3.0, 40.0))
    peer = NumpyDeployingBead(scene, 4)
    t1, tol = 0.4, 1e-11
    y, n, _, st = peer.solve_ivp("DOP853", t1, tol, tol)
    tr = jt.simulate(scene, "bead:4", t1=t1, n_saves=2, solver="dopri8", rtol=tol, atol=tol)
    assert st["inserted"] == 1 and tr.stats["inserted"] == 1 and n == 2
    r_peer = peer.split(y, n)[0]
    r_jt = np.asarray(tr.positions[-1])[:n]
    # Both integrate the same equations at rtol = atol = 1e-11 (in L_max and L_max/T); with ~30 steps and the
    # insertion time located to ~1e-9 relative by both root finders (a time shift of the remesh perturbs the state
    # by far less: the inserted bead lies on the segment either way), 100× the tolerance bounds the difference
    # (measured: 1e-11 of L_max).
    assert np.max(np.abs(r_peer - r_jt)) < 1e-9 * peer.length_scale
