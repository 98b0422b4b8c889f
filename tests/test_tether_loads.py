"""Loads along the tether: aerodynamic drag and the electrodynamic force I τ × B. Checked against the test's own
line integrals (scipy quadrature of an independently written load), closed-form equilibria of the rigid dumbbell
(docs/references.md §9), the sign of the electrodynamic drive, the local energy balance of every model and the
scene files."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

import jtether as jt
from helpers import OMEGA, budget_rates, convergence_order
from jtether._tether_loads import segment_loads

MU_EARTH, OMEGA_EARTH = 3.986004418e14, 7.2921159e-5
RADIUS = (MU_EARTH / OMEGA**2) ** (1 / 3)
AIR = jt.ExponentialAtmosphere(density=5e-11, scale_height=5e4)  # kg/m³ at the orbit, m: ~250 km
DIPOLE = jt.MagneticDipole()
B0 = float(DIPOLE.moment) / RADIUS**3  # T, the field at the reference point


def dipole(r, moment=float(DIPOLE.moment)):
    """The aligned dipole seen from an equatorial orbit, written in the orbit frame itself: the geocentric position
    is P = (x, y, z − R) and the moment points south, m̂ = +y (north is −y); B = μ(3(m̂·P̂)P̂ − m̂)/|P|³."""
    p = np.array([r[0], r[1], r[2] - RADIUS])
    m = np.array([0.0, 1.0, 0.0])
    d = np.linalg.norm(p)
    return moment * (3 * np.dot(m, p / d) * p / d - m) / d**3


def load(r, v, toward_end, drag_diameter=0.0, current=0.0, air=AIR):
    """Force per unit length [N/m]: cross-flow drag −½ρ_a C_d d |w_n| w_n, w = v − (ω − ω_E)(z − R, 0, −x),
    ρ_a = ρ₀ exp(z/H), w_n ⊥ the line; and I τ × B."""
    w = v - (OMEGA - OMEGA_EARTH) * np.array([r[2] - RADIUS, 0.0, -r[0]])
    wn = w - np.dot(w, toward_end) * toward_end
    rho = air.density * np.exp(r[2] / air.scale_height)
    return -0.5 * rho * drag_diameter * np.linalg.norm(wn) * wn + current * np.cross(toward_end, dipole(r))


def line_integrals(a, b, va, vb, **kw):
    """∫ f ds and ∫ r × f ds over the straight line from a to b (velocities linear along it), by scipy quad."""
    length = np.linalg.norm(b - a)
    tau = (a - b) / length  # toward the end body, which is a

    def f(xi):
        return load(a + xi * (b - a), va + xi * (vb - va), tau, **kw) * length

    total = np.array([quad(lambda x, k=k: f(x)[k], 0, 1, epsabs=0, epsrel=1e-13)[0] for k in range(3)])
    moment = np.array([quad(lambda x, k=k: np.cross(a + x * (b - a), f(x))[k], 0, 1, epsabs=0, epsrel=1e-13)[0]
                       for k in range(3)])
    return total, moment


def _scene(tether, end_body=None, **kw):
    return jt.Scene(jt.HillFrame(OMEGA), tether, end_body or jt.EndBody(50.0), atmosphere=AIR,
                    magnetic_field=DIPOLE, **kw)


# A 5 km line 20° off nadir, swinging at 1e-3 rad/s about the platform, in air and field.
END = 5000.0 * np.array([np.sin(0.35), 0.0, np.cos(0.35)])
END_VELOCITY = 1e-3 * 5000.0 * np.array([np.cos(0.35), 0.0, -np.sin(0.35)])
KW = dict(drag_diameter=1.2e-3, current=2.0)


def test_node_loads_keep_the_lines_force_and_moment():
    # The split of each segment's load between its ends (the virtual work of a linear element) keeps the line's
    # total force and moment about the platform: with 8 Gauss points on one 5 km segment to 1e-12 of scipy's
    # integrals (the load is smooth: the air density's exponential, the dipole's 1/r³); with one point on each of
    # n segments the midpoint rule converges at second order in 1/n.
    scene = _scene(jt.Tether(5000.0, 1e-3, 1e5, drag_diameter=KW["drag_diameter"], current=KW["current"]))
    total, moment = line_integrals(END, np.zeros(3), END_VELOCITY, np.zeros(3), **KW)
    assert abs(total[0]) > 1e-3 and abs(total[2]) > 1e-3  # the drag and the current both load the line here

    def chain_loads(n, points):
        s = np.linspace(1.0, 0.0, n + 1)[:, None]
        nodes = segment_loads(scene, 0.0, jnp.asarray(s * END), jnp.asarray(s * END_VELOCITY), KW["current"], points)
        nodes = np.asarray(nodes)
        return nodes.sum(0), np.cross(s * END, nodes).sum(0)

    one_total, one_moment = chain_loads(1, 8)
    assert np.max(np.abs(one_total - total)) < 1e-12 * np.max(np.abs(total))
    assert np.max(np.abs(one_moment - moment)) < 1e-12 * np.max(np.abs(moment))
    ns = [4, 8, 16, 32]
    errors = [np.max(np.abs(chain_loads(n, 1)[1] - moment)) for n in ns]
    order, residual = convergence_order(ns, errors)
    assert 1.9 < order < 2.1 and residual < 0.1, (order, residual, errors)


def _dumbbell_balance(L, m, **kw):
    """θ* where a rigid dumbbell at rest in the frame balances the line's load: the gravity gradient's torque
    3mω²L² sin θ cos θ about the platform equals that of the load, ê_θ·L∫(s/L) f ds (δr(s) = (s/L) δr_end)."""
    def torque(theta):
        e = np.array([np.sin(theta), 0.0, np.cos(theta)])
        e_theta = np.array([np.cos(theta), 0.0, -np.sin(theta)])
        equivalent = quad(lambda s: np.dot(e_theta, load(s * e, np.zeros(3), e, **kw)) * s / L, 0, L,
                          epsabs=0, epsrel=1e-13)[0]
        return 3 * m * OMEGA**2 * L * np.sin(theta) * np.cos(theta) - equivalent

    return brentq(torque, -0.6, 0.6, xtol=1e-15)


def _held(scene, theta_star):
    period = 2 * np.pi / (np.sqrt(3) * OMEGA)
    traj = jt.simulate(scene, "dumbbell", t1=period, n_saves=9, rtol=1e-10, atol=1e-10)
    return np.max(np.abs(np.asarray(traj.theta) - theta_star)), traj


@pytest.mark.parametrize("current", [-1.0, 1.0])
def test_electrodynamic_force_tilts_the_dumbbell_by_its_closed_form(current):
    # A 5 km line hanging below the platform in an equatorial orbit, the field northward (−y). The motional EMF of
    # the orbital velocity, (v × B)·τ along τ = +z (down), is negative: a passive tether drives its current up
    # (I < 0 here, generator mode) and I τ × B then points along −x, against the orbital velocity: electrodynamic
    # drag, and the line trails the vertical (θ* < 0); a current driven down (I > 0) thrusts and leads (θ* > 0),
    # the drag and thrust modes of the literature (docs/references.md §9). For a uniform load f, sin θ* ≈
    # f/(6mω²); the balance with the dipole's variation along the line is solved exactly, and the dumbbell
    # started there stays within 1e-8 rad for a libration period.
    m, L = 100.0, 5000.0
    emf_per_length = np.dot(np.cross(OMEGA * RADIUS * np.array([1.0, 0.0, 0.0]), dipole(np.zeros(3))), [0, 0, 1.0])
    assert emf_per_length < 0
    theta_star = _dumbbell_balance(L, m, current=current)
    assert np.sign(theta_star) == np.sign(current)
    assert abs(np.sin(theta_star) - current * B0 / (6 * m * OMEGA**2)) < 2e-2 * abs(np.sin(theta_star))
    scene = _scene(jt.Tether(L, 1e-4, 1e5, current=current), jt.EndBody(m), initial=jt.Equilibrium(theta_star))
    error, traj = _held(scene, theta_star)
    assert error < 1e-8, error
    assert np.sign(float(traj.force_work[-1])) != 0


def test_tether_drag_tilts_the_dumbbell_by_its_closed_form():
    # A 5 km line of C_d·d = 0.05 m (a tape) at ~250 km: at rest in the frame it meets the co-rotating air
    # sideways and trails (θ* < 0) where the gravity gradient's torque balances the drag's (solved exactly, the
    # density varying along the line); the dumbbell started there stays within 1e-8 rad.
    m, L, cd = 50.0, 5000.0, 0.05
    theta_star = _dumbbell_balance(L, m, drag_diameter=cd)
    assert -0.3 < theta_star < -0.01
    scene = _scene(jt.Tether(L, 1e-4, 1e5, drag_diameter=cd), jt.EndBody(m), initial=jt.Equilibrium(theta_star))
    error, _ = _held(scene, theta_star)
    assert error < 1e-8, error


MODELS = ["dumbbell", "dumbbell:elastic", "bead:3", "ritz:2", "hybrid:2,4"]
REELED = ["dumbbell+reel", "bead:3+reel"]
# The local balance of the hybrid (13–20 s of compile) under -m slow; its parts are the bead and Ritz models'.
LOCAL = [pytest.param(spec, marks=pytest.mark.slow) if spec.startswith("hybrid") else spec for spec in MODELS + REELED]


def loaded(spec):
    """A damped 1 km line swinging at 2e-3 rad/s with a scheduled current and a tape's drag; the rigid dumbbell
    and the bead chain deploy (or retrieve under a reel), the others keep their length."""
    current = jt.ScheduledCurrent([0.0, 1000.0, 2000.0], [0.0, 3.0, -1.0])
    tether = jt.Tether(1000.0, 1e-3, 1e5, jt.KelvinVoigt(1.0), drag_diameter=0.02, current=current)
    spec, _, reel = spec.partition("+")
    deployer = jt.UniformRate(0.25, 1500.0) if spec in ("bead:3", "dumbbell") else jt.FixedLength()
    if reel:
        deployer = jt.Reel(inertia=0.02, radius=0.1, stored_length=5000.0, min_length=100.0, initial_rate=-0.2,
                           torque=jt.TensionLaw(a=4.0, b=2.0, target_length=600.0))
    return _scene(tether, initial=jt.Equilibrium(0.05, theta_rate=2e-3), deployer=deployer)


@pytest.mark.parametrize("spec", LOCAL)
def test_every_model_books_the_loads_work(spec):
    # No solve, one compile per model: along the vector field, E + dissipated − deployer work − external work is
    # constant (its rate below 1e-12 of the loads' power), so the accumulator holds exactly the power the loads
    # put into the motion; a current of 0 A and no drag change no acceleration (to round-off).
    scene = loaded(spec)
    quiet = eqx.tree_at(lambda s: s.tether, scene, jt.Tether(1000.0, 1e-3, 1e5, jt.KelvinVoigt(1.0),
                                                              drag_diameter=0.0, current=0.0))
    bare = eqx.tree_at(lambda s: (s.atmosphere, s.magnetic_field, s.tether), scene,
                       (None, None, jt.Tether(1000.0, 1e-3, 1e5, jt.KelvinVoigt(1.0))),
                       is_leaf=lambda x: x is None)
    model = jt.model_from_spec(spec.partition("+")[0], scene).sized_for(scene)
    t = 1500.0

    @eqx.filter_jit
    def all_rates(scene, quiet, bare):
        return budget_rates(model, scene, t), budget_rates(model, quiet, t)[2], budget_rates(model, bare, t)[2]

    (budget_rate, work_rate, _), silent, free = all_rates(scene, quiet, bare)
    assert abs(float(work_rate)) > 1e-4  # the loads work here
    assert abs(float(budget_rate)) < 1e-12 * abs(float(work_rate)), (float(budget_rate), float(work_rate))
    silent, free = np.asarray(silent), np.asarray(free)
    assert np.max(np.abs(silent - free)) < 1e-13 * np.max(np.abs(free))


def test_dipole_field_at_the_poles_and_the_equator():
    # Where the dipole's field is known by inspection, at the reference point (|B| = μ/R³ = B0 at the magnetic
    # equator, 2B0 at its poles):
    # - an aligned dipole from an equatorial orbit: B0 northward, along the orbit normal, −y (the test's own
    #   frame-written dipole agrees everywhere on a 5 km line, to 1e-13);
    # - from a polar orbit at the ascending node the velocity points north: B0 along x; over the north pole the
    #   field points down into the Earth: 2B0 along z (nadir);
    # - a dipole tilted into the equator toward the ascending node's side (λ = 0, m̂ = −X): 2B0 inward (z) at
    #   u = 0, and half a sidereal turn of the Earth later 2B0 outward.
    frame = jt.HillFrame(OMEGA)

    def at(dipole, t=0.0, r=np.zeros(3)):
        return np.asarray(dipole.field(jnp.asarray(t), jnp.asarray(r)[None], frame)[0]) / B0

    assert np.allclose(at(DIPOLE), [0.0, -1.0, 0.0], atol=1e-14)
    for s in np.linspace(0.0, 1.0, 5):
        r = s * END + np.array([0.0, 300.0, 0.0])
        assert np.allclose(at(DIPOLE, r=r), dipole(r) / B0, rtol=1e-13, atol=1e-16)
    polar = jt.MagneticDipole(inclination=np.pi / 2)
    assert np.allclose(at(polar), [1.0, 0.0, 0.0], atol=1e-14)
    quarter = 0.25 * 2 * np.pi / OMEGA
    assert np.allclose(at(polar, quarter), [0.0, 0.0, 2.0], atol=1e-12)
    tilted = jt.MagneticDipole(tilt=np.pi / 2, argument_of_latitude=0.0, rotation=0.0)
    assert np.allclose(at(tilted), [0.0, 0.0, 2.0], atol=1e-14)
    half_turn = np.pi / OMEGA_EARTH
    turning = jt.MagneticDipole(tilt=np.pi / 2, argument_of_latitude=-OMEGA * half_turn)  # u = 0 again then
    assert np.allclose(at(turning, half_turn), [0.0, 0.0, -2.0], atol=1e-12)


@pytest.mark.parametrize("current", [2.5, jt.ScheduledCurrent([0.0, 100.0], [0.0, -3.0])])
def test_tether_loads_round_trip_through_a_scene_file(current):
    dipole = jt.MagneticDipole(inclination=np.radians(51.6), tilt=np.radians(9.4), tilt_longitude=1.0,
                               argument_of_latitude=0.5)
    scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(10.0, 0.1, 1e3, drag_diameter=1e-3, current=current),
                     jt.EndBody(1.0), atmosphere=AIR, magnetic_field=dipole)
    text = jt.dump_scene(scene)
    back = jt.parse_scene(text).scene
    leaves, structure = jax.tree_util.tree_flatten(back)
    expected, expected_structure = jax.tree_util.tree_flatten(scene)
    assert structure == expected_structure
    assert all(np.allclose(np.asarray(a), np.asarray(b), rtol=1e-15, atol=0) for a, b in zip(leaves, expected))
    assert "[magnetic_field]" in text


LOADED_TOML = """
[field]
kind = "hill"
mean_motion = 0.0011
[tether]
length = 1000.0
density = 0.001
EA = 1e5
{tether}
[end_body]
mass = 50.0
{extra}
"""


@pytest.mark.parametrize("tether, extra, message", [
    ("current = 1.0", "", "tether.current needs a magnetic field"),
    ("drag_diameter = -1.0", "", "tether.drag_diameter must be"),
    ("current = 1.0", "[magnetic_field]\nmoment = 0.0", "magnetic_field.moment must be"),
    ("current = 1.0", "[magnetic_field]\ntilt = 0.1", "unknown key 'magnetic_field.tilt'"),
    ("[tether.current]\nkind = 'schedule'\ntimes = [0.0, 0.0]\ncurrents = [1.0, 2.0]", "[magnetic_field]",
     "tether.current.times must be one or more strictly increasing"),
    ("[tether.current]\nkind = 'pulsed'", "[magnetic_field]", "tether.current.kind must be one of"),
])
def test_tether_load_inputs_are_checked_before_anything_runs(tether, extra, message):
    with pytest.raises(ValueError, match=message):
        jt.parse_scene(LOADED_TOML.format(tether=tether, extra=extra))


def test_tether_load_arguments_are_checked_at_construction():
    with pytest.raises(ValueError, match="magnetic field needs field.kind = 'hill'"):
        jt.Scene(jt.UniformGravity(), jt.Tether(10.0, 0.1, 1e3), jt.EndBody(1.0), magnetic_field=DIPOLE)
    with pytest.raises(ValueError, match="tether.current must be a number"):
        jt.Tether(10.0, 0.1, 1e3, current=jt.ConstantForce([1.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="magnetic_field.inclination must"):
        jt.MagneticDipole(inclination=4.0)
    with pytest.raises(ValueError, match="tether.current.current must be a finite number"):
        jt.ConstantCurrent(np.nan)


@pytest.mark.slow  # 7 solves, ~70 s of CPU; the default run checks each model's local balance above
@pytest.mark.parametrize("spec", MODELS + REELED)
def test_loads_work_closes_the_energy_budget_over_a_run(spec):
    # E + dissipated − deployer work − external work is conserved over 2000 s with the current switched on, up and
    # reversed, and the line's drag: the loads' work is what closes it, to the solver's tolerance (rtol 1e-9:
    # drift below 1e-6 of the work; measured 1e-10–5e-8). Tsit5, because the automatic choice (rk4 at its
    # stability step for the elastic dumbbell, Kvaerno5 under the reel) meets only 2e-6 here: its error estimate
    # misses the excited axial modes (the solvers issue); the hybrid's short links are too stiff for Tsit5, and
    # its Kvaerno5 run meets the bound.
    traj = jt.simulate(loaded(spec), spec.partition("+")[0], t1=2000.0, n_saves=21, rtol=1e-9, atol=1e-9,
                       solver="auto" if spec.startswith("hybrid") else "tsit5")
    work, budget = np.asarray(traj.force_work), np.asarray(traj.budget)
    assert np.max(np.abs(work)) > 0.1
    assert np.max(np.abs(budget - budget[0])) < 1e-6 * np.max(np.abs(work)), (budget - budget[0], work)
    without = budget + work
    assert np.max(np.abs(without - without[0])) > 1e-2 * np.max(np.abs(work))


@pytest.mark.slow  # 5 solves, ~75 s of CPU
def test_flexible_models_agree_under_the_electrodynamic_load():
    # A 5 km massive line (50 kg of tether, 100 kg end body) whose current ramps up to 3 A over 1000 s (slowly
    # against the string's first transverse period, so the line bows without ringing): the end body's position at
    # t = 3000 s by bead:8, 16, 32 converges at second order (measured 0.251 m, 0.068 m: ratio 3.7), and its
    # Richardson limit agrees with ritz:8 to a fraction of the finest bead step (measured 4.6e-3 m), ritz:6 with
    # ritz:8 closer than that step. The line bows (its midpoint leaves the chord by metres): a straight-line model
    # of the load would miss it.
    current = jt.ScheduledCurrent([0.0, 1000.0], [0.0, 3.0])
    scene = jt.Scene(jt.HillFrame(OMEGA), jt.Tether(5000.0, 1e-2, 1e5, jt.KelvinVoigt(2.0), current=current),
                     jt.EndBody(100.0), magnetic_field=DIPOLE)
    ends = {}
    for spec in ("bead:8", "bead:16", "bead:32", "ritz:6", "ritz:8"):
        traj = jt.simulate(scene, spec, t1=3000.0, n_saves=2, rtol=1e-10, atol=1e-10)
        ends[spec] = np.asarray(traj.positions[-1, 0])
        if spec == "bead:32":
            nodes = np.asarray(traj.positions[-1])
            chord = nodes[0] / np.linalg.norm(nodes[0])
            bow = np.linalg.norm(nodes[16] - np.dot(nodes[16], chord) * chord)
    steps = [np.linalg.norm(ends["bead:8"] - ends["bead:16"]), np.linalg.norm(ends["bead:16"] - ends["bead:32"])]
    assert 3.0 < steps[0] / steps[1] < 5.0, steps
    limit = ends["bead:32"] + (ends["bead:32"] - ends["bead:16"]) / 3
    assert np.linalg.norm(limit - ends["ritz:8"]) < steps[1] / 3, (limit, ends)
    assert np.linalg.norm(ends["ritz:6"] - ends["ritz:8"]) < steps[1], ends
    assert bow > 1.0, bow
