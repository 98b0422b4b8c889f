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
