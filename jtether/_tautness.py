"""An a-priori look at a prescribed deployment: the rigid dumbbell (a massless rod of the deployed length L(t) from
the platform at the origin to the end body) driven by the scene's length profile, integrated here in plain
Python (the profile sampled by one small compiled function per profile type). `model="auto"` reads its least tension and its largest angle from the vertical to decide
whether a continuum model's fit covers the scene (jtether/_default_model.py).

With r = L e (|e| = 1), w = ė ⊥ e and f(r, ṙ) the field's specific force,

    ẇ = (f_⊥ − 2L̇ w)/L − |w|² e,        T/M = f·e − L̈ + L|w|²,

the tangential balance and the tension that keeps |r| = L (in a circular Hill frame the steady in-plane angle of
L̇/L = κ is sin 2θ = 4κ/(3ω)). Where L̇ jumps (a profile's kink) the end body's radial velocity follows through a
tension impulse and e, w carry on; a jump up (the line paid out faster than the end body moves) slackens it.
"""

import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._deployers import AbstractProfile
from ._fields import HillFrame, UniformGravity
from ._scene import Equilibrium, Scene, StraightLine

# Steps per unit of the fastest rate (ω, |L̇|/L, √|L̈/L|): RK4 at hω ≤ 0.05 errs ~1e-7 in the angle over an orbit.
STEP_FRACTION = 0.05
MIN_STEPS = 200
MAX_STEPS = 20_000


class RigidDeployment(NamedTuple):
    """What the rigid dumbbell does under the profile: its least tension over the static one at the same length
    (3ω²LM in orbit, gM on the ground; −inf at a jump up of L̇), the time of it [s], its largest angle from
    the local vertical [rad], and whether the profile reels in (L̇ < 0) anywhere in the run."""

    least_tension_ratio: float
    least_at: float
    largest_angle: float
    retrieves: bool


def _field_force(scene: Scene):
    """(f(r, v), the static tension per unit end mass at a length, the mean motion or None) in Python floats: the
    circular frames of `HillFrame.acceleration` and `UniformGravity` (an eccentric or J2 frame read at its mean
    motion), written out because an eager call of the JAX field costs ~100 µs, the whole look-ahead ~20 ms."""
    field = scene.field
    if isinstance(field, HillFrame):
        n = float(field.mean_motion)

        def force(r, v):
            return (2.0 * n * v[2], -n * n * r[1], -2.0 * n * v[0] + 3.0 * n * n * r[2])

        return force, lambda length: 3.0 * n * n * length, n
    if isinstance(field, UniformGravity):
        g = float(field.g)
        return (lambda r, v: (0.0, 0.0, g)), (lambda length: g), None
    return None


def _start(scene: Scene, rate0: float, length0: float):
    ic = scene.initial
    if isinstance(ic, Equilibrium):
        th, ph = float(ic.theta), float(ic.phi)
        e = (math.sin(th) * math.cos(ph), math.sin(ph), math.cos(th) * math.cos(ph))
        de_th = (math.cos(th) * math.cos(ph), 0.0, -math.sin(th) * math.cos(ph))
        de_ph = (-math.sin(th) * math.sin(ph), math.cos(ph), -math.cos(th) * math.sin(ph))
        w = tuple(float(ic.theta_rate) * a + float(ic.phi_rate) * b for a, b in zip(de_th, de_ph))
        return e, w
    if isinstance(ic, StraightLine):
        d = np.asarray(ic.direction, float)
        e = d / np.linalg.norm(d)
        v = np.asarray(ic.velocity, float)
        w = (v - (v @ e) * e) / length0
        return tuple(e), tuple(w)
    return None


# Profile samples are taken in chunks of one size, so that one compile per profile type serves every call.
CHUNK = 1024


@eqx.filter_jit
def _chunk(profile, times, length0):
    return jax.vmap(lambda t: jnp.stack(profile.rates(t, length0)))(times)


def _rates_at(profile: AbstractProfile, times, length0: float) -> np.ndarray:
    """(L, L̇, L̈) at `times`, shape (len(times), 3)."""
    times = np.atleast_1d(np.asarray(times, float))
    padded = np.concatenate([times, np.full(-len(times) % CHUNK, times[-1])])
    parts = [np.asarray(_chunk(profile, jnp.asarray(padded[i:i + CHUNK]), length0))
             for i in range(0, len(padded), CHUNK)]
    return np.concatenate(parts)[: len(times)]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def rigid_deployment(scene: Scene, t0: float, t1: float) -> RigidDeployment | None:
    """The rigid dumbbell under the scene's prescribed profile from `t0` to `t1` (its start from the scene's
    initial condition at t0), or None where it says nothing: no profile (a fixed length, or length dynamics whose
    L(t) depends on the motion), a field with no vertical gradient, or an explicit initial state."""
    if not isinstance(scene.deployer, AbstractProfile):
        return None
    forces = _field_force(scene)
    if forces is None:
        return None
    force, static, n = forces
    length0 = float(scene.tether.length)
    profile = scene.deployer

    def rates(times):
        return _rates_at(profile, jnp.asarray(times, float), length0)
    kinks = sorted(float(k) for k in np.asarray(profile.kink_times(length0)) if t0 < float(k) < t1)
    first = np.asarray(rates(jnp.asarray([t0])))[0]
    start = _start(scene, float(first[1]), float(first[0]))
    if start is None:
        return None
    e, w = start
    mass = float(scene.end_body.mass)
    least, least_at, largest, retrieves = math.inf, t0, 0.0, False
    edges = [t0, *kinks, t1]
    for a, b in zip(edges[:-1], edges[1:]):
        coarse = np.asarray(rates(jnp.linspace(a, b, 65)))
        fastest = max(n or 0.0, float(np.max(np.abs(coarse[:, 1]) / coarse[:, 0])),
                      float(np.max(np.sqrt(np.abs(coarse[:, 2]) / coarse[:, 0]))))
        if n is None:  # on the ground the pendulum's own rate √(g/L)
            fastest = max(fastest, float(np.max(np.sqrt(static(1.0) / coarse[:, 0]))))
        steps = int(min(MAX_STEPS, max(MIN_STEPS, math.ceil((b - a) * fastest / STEP_FRACTION))))
        h = (b - a) / steps
        # The ends just inside the piece: at a kink itself the profile reads the rate on one side.
        times = np.linspace(a, b, 2 * steps + 1)
        times[0] += 1e-9 * max(1.0, abs(a)) if a > t0 else 0.0
        times[-1] -= 1e-9 * max(1.0, abs(b)) if b < t1 else 0.0
        grid = np.asarray(rates(jnp.asarray(times))).tolist()
        retrieves = retrieves or min(row[1] for row in grid) < 0.0
        if a > t0:
            before = float(np.asarray(rates(jnp.asarray([a - 1e-9 * max(1.0, abs(a))])))[0, 1])
            if grid[0][1] - before > 1e-12 * max(1.0, abs(before)):
                return RigidDeployment(-math.inf, a, largest, retrieves)

        def rate(k, e, w):
            length, ldot, lddot = grid[k]
            r = (length * e[0], length * e[1], length * e[2])
            v = tuple(ldot * ei + length * wi for ei, wi in zip(e, w))
            f = force(r, v)
            fe, ww = _dot(f, e), _dot(w, w)
            dw = tuple((fi - fe * ei - 2.0 * ldot * wi) / length - ww * ei for fi, ei, wi in zip(f, e, w))
            return w, dw, mass * (fe - lddot + length * ww)

        for i in range(steps):
            k = 2 * i
            de1, dw1, tension = rate(k, e, w)
            ratio = tension / (mass * static(grid[k][0]))
            if ratio < least:
                least, least_at = ratio, a + i * h
            largest = max(largest, math.acos(max(-1.0, min(1.0, abs(e[2]) if n is not None else e[2]))))
            e2 = tuple(x + 0.5 * h * d for x, d in zip(e, de1))
            w2 = tuple(x + 0.5 * h * d for x, d in zip(w, dw1))
            de2, dw2, _ = rate(k + 1, e2, w2)
            e3 = tuple(x + 0.5 * h * d for x, d in zip(e, de2))
            w3 = tuple(x + 0.5 * h * d for x, d in zip(w, dw2))
            de3, dw3, _ = rate(k + 1, e3, w3)
            e4 = tuple(x + h * d for x, d in zip(e, de3))
            w4 = tuple(x + h * d for x, d in zip(w, dw3))
            de4, dw4, _ = rate(k + 2, e4, w4)
            e = tuple(x + h / 6.0 * (p + 2.0 * q + 2.0 * r + s) for x, p, q, r, s in zip(e, de1, de2, de3, de4))
            w = tuple(x + h / 6.0 * (p + 2.0 * q + 2.0 * r + s) for x, p, q, r, s in zip(w, dw1, dw2, dw3, dw4))
            norm = math.sqrt(_dot(e, e))  # back onto the sphere, and w back into its tangent plane
            e = tuple(x / norm for x in e)
            we = _dot(w, e)
            w = tuple(x - we * y for x, y in zip(w, e))
        _, _, tension = rate(2 * steps, e, w)
        largest = max(largest, math.acos(max(-1.0, min(1.0, abs(e[2]) if n is not None else e[2]))))
        ratio = tension / (mass * static(grid[-1][0]))
        if ratio < least:
            least, least_at = ratio, b
    return RigidDeployment(least, least_at, largest, retrieves)
