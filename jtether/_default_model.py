"""The default model of a scene: the cheapest model whose estimated discretisation (lumping) error meets the
accuracy asked. The estimates are fits to `experiments/model_resolution.py` and, for hermite:n under a changing
length, `experiments/hermite_auto.py` (docs/benchmark.md, "The default model"); each is a relative end-body error
at t1, as a fraction of the longest deployed length."""

import math
import warnings

import numpy as np

from ._choice import HEAVY_DAMPING_FIXED, KENCARP_MIN_RTOL, STIFFNESS_RATIO_IMPLICIT, damping_factor, stiffness_ratio
from ._defaults import ACCURACY
from ._fields import FreeSpace, HillFrame, UniformGravity
from ._models import AbstractTetherModel, model_from_spec
from ._models._base import scales
from ._scene import Equilibrium, Scene, StraightLine
from ._tautness import RigidDeployment, rigid_deployment
from ._validation import check_real, is_concrete

# Each estimate is a relative end-body error at t1 (a fraction of the longest deployed length), a sum of terms
# fitted as upper envelopes to `experiments/model_resolution.py`; μ = ρL/M, ε = static platform tension/EA, N the
# bead count. Bead terms are divided by N² (fixed length) or N (variable). The fits bound the calibration data to
# within 4 % (worst: S4a at μ = 0.1, measured 1.04× the estimate); the `SAFETY` margin covers that.
#
# Libration in orbit (S1-soft, S1-stiff; θ0 0–30°, 0.5–3 orbits, μ 0.04–0.4, EA 2e4–2e6 N): a straight line is an
# exact libration of the continuum, so the error comes from stretch coupling, ∝ ε: factor·(a + b·x) with x =
# amplitude × (run time / slow time), factor ε (rigid dumbbell), μ·ε (elastic dumbbell), μ·ε/N² (beads).
RIGID_LIBRATION = (0.95, 0.75)
ELASTIC_LIBRATION = (0.28, 0.23)
BEAD_LIBRATION = (0.14, 0.10)
# Axial ringing of a start off the static strain (S4b and variants: 1e-3 and zero initial strain, 5 and 10 s,
# μ 0.1–1): c·μ·Δε·x_ax, Δε the initial strain's distance from the mean static strain and x_ax the ringing's
# accumulated phase, U·exp(−ζU) with U = Ω₁·(run time), capped at its maximum 1/(eζ), ζ = αΩ₁/2.
ELASTIC_RINGING = 0.02
BEAD_RINGING = 0.05
# Swinging in uniform gravity (S4a and variants: released at 45° and 90°, 2.5 and 5 s; equilibrium starts at
# 20° and 60°): a swinging line bows, so the error is ∝ μ and the amplitude A [rad]: beads μ·A·(a + b·τ)/N²,
# dumbbells μ·A·c·τ², τ = run time / √(L/g).
BEAD_SWING = (0.05, 0.055)
DUMBBELL_SWING = 0.047
# Variable length (S2, S3; bead:2–32): insertions and removals make the chain first order in ℓ: c·μ/N with
# μ = ρL_max/M.
BEAD_VARIABLE = 1.3
# Hermite elements under a changing length (experiments/hermite_auto.py: taut deployments and retrievals in orbit,
# hermite:1–6 against hermite:8, μ = ρL_max/M 0.05–1): the largest end-body error over the saves, an upper
# envelope c·μ/n⁴ of the calibration scenes (the elements' h⁴; on a quiet line the nodes superconverge, h⁵), with
# one c for deployments and one for runs that reel in (retrieval pumps the line's transverse waves).
HERMITE_DEPLOYMENT = 4.0e-4
HERMITE_RETRIEVAL = 7.0e-3
HERMITE_ORDER = 4
MAX_ELEMENTS_VARIABLE = 8
# Where `model="auto"` sets the tolerance too (rtol not given, the solver automatic), the elements take what their
# estimate (times SAFETY) needs, at most this share of the accuracy asked, and the solver the rest: rtol = atol is
# the rest over SAFETY × the automatic solver's largest end-body error per unit rtol on the calibration scenes
# (experiments/hermite_auto.py, `--solver-error`: over the saves, against the same model at rtol 1e-9, over L_max;
# auto's picks at 1e-4 and 1e-6 at rtol 1e-5, 1e-6, 1e-7), one for deployments and one for runs that reel in.
# Measured: exponential deployments 0.09–0.22, the smooth rest-to-rest one 2.33 (it librates; its error hardly
# falls from rtol 1e-5 to 1e-6), retrievals 0.55–0.69; held out 0.09, 0.21 and 3.35 (the smooth 500 m → 3 km:
# within the margin) and 0.85 (a retrieval). Never looser than 1e-5: at 1e-4 the solver's error let S2-taut's
# hermite:2 go slack at t = 520 s, after which it ground on (30 000 steps, 57 % rejected, t1 not reached).
HERMITE_MODEL_SHARE = 0.7
HERMITE_SOLVER_DEPLOYMENT = 2.4
HERMITE_SOLVER_RETRIEVAL = 0.7
HERMITE_LOOSEST_RTOL = 1e-5
# The Hermite fit covers a prescribed profile in orbit whose rigid dumbbell (jtether/_tautness.py) keeps its
# tension above `TAUT_MARGIN` of the static one and stays within this angle of the local vertical.
HERMITE_MAX_ANGLE = math.radians(30.0)
# The strain model's chain (`Lumping('midpoint')`: beads at the segments' midpoints, the end body alone) at a fixed
# length: its end-body error was 0.42–0.50 of bead:N's, and at most 0.51 of bead:N's estimate, on the 8
# fixed-length orbit scenes of the calibration (S1-soft, S1-stiff and the S1-soft variants, N = 4–32:
# experiments/strain_niche.py, part `lumping`): the midpoint rule's error is half the trapezoid's, of the other
# sign. Under a changing length its error was 0.9–1.6 of bead:N's (S2, S2-taut, S3-taut, N = 4–16:
# experiments/strain_lumping.py) and at most 0.95 of bead:N's estimate, which it keeps there.
MIDPOINT_FIXED = 0.55
# The direction the static line hangs in: +z (down) on the ground, ±z (the local vertical) in orbit.
VERTICAL = np.array([0.0, 0.0, 1.0])
# The estimates are multiplied by this margin before they are compared with the accuracy asked.
SAFETY = 1.5
MAX_BEADS_FIXED = 64
# Under a changing length the cap is lower: on S2, bead:16 runs in 2.0 s (Tsit5, 54 k steps) while bead:32 (its
# short exit segment damped at 10× its frequency: Kvaerno5) ran over 8 min, for an error only 2× smaller.
MAX_BEADS_VARIABLE = 16
MIN_BEADS = 2
# An equilibrium start stays taut while the rigid dumbbell's least tension over its libration is above this
# fraction of the static one (in orbit 3cos²A of 3, on the ground cos A of 1, for amplitude A).
TAUT_MARGIN = 0.2


def _static_tensions(scene: Scene) -> tuple[float, float]:
    """(platform, mean) static tension [N] of the continuum along the vertical: T(s) = 3ω²[ML + ρ(L² − s²)/2]
    in orbit (mean 3ω²L(M + ρL/3)), g(M + ρ(L − s)) on the ground (mean g(M + ρL/2)), 0 in free space."""
    L, rho, M = float(scene.tether.length), float(scene.tether.density), float(scene.end_body.mass)
    field = scene.field
    if isinstance(field, HillFrame):
        k = 3.0 * float(field.mean_motion) ** 2 * L
        return k * (M + rho * L / 2.0), k * (M + rho * L / 3.0)
    if isinstance(field, UniformGravity):
        g = float(field.g)
        return g * (M + rho * L), g * (M + rho * L / 2.0)
    return 0.0, 0.0


def _ringing_phase(scene: Scene, span: float) -> float:
    """x_ax: the first axial mode's accumulated phase U = Ω₁·span times its decay exp(−ζU), at most 1/(eζ);
    Ω₁ ≈ √(EA/(L(M + ρL/3))) (Rayleigh), ζ = αΩ₁/2."""
    L, rho, M = float(scene.tether.length), float(scene.tether.density), float(scene.end_body.mass)
    omega = math.sqrt(float(scene.tether.EA) / (L * (M + rho * L / 3.0)))
    zeta = 0.5 * float(getattr(scene.tether.law, "alpha", 0.0)) * omega
    u = omega * span
    if zeta <= 0.0:
        return u
    return u * math.exp(-zeta * u) if zeta * u <= 1.0 else 1.0 / (math.e * zeta)


def _amplitude(scene: Scene) -> float:
    """Swing or libration amplitude [rad]: the start's angle from the vertical plus its angular rates times the
    slow time (a straight line moving at v contributes |v|/L per unit rate)."""
    ic = scene.initial
    _, slow = scales(scene)
    slow = float(slow)
    if isinstance(ic, Equilibrium):
        return math.hypot(float(ic.theta), float(ic.phi)) + slow * math.hypot(float(ic.theta_rate), float(ic.phi_rate))
    if isinstance(ic, StraightLine):
        direction = np.asarray(ic.direction, float)
        cosine = direction @ VERTICAL / np.linalg.norm(direction)
        if isinstance(scene.field, HillFrame):
            cosine = abs(cosine)  # either end of the local vertical is an equilibrium in orbit
        angle = math.acos(min(1.0, max(-1.0, cosine)))
        return angle + slow * float(np.linalg.norm(np.asarray(ic.velocity, float))) / float(scene.tether.length)
    raise TypeError(f"no amplitude for an initial condition of type {type(ic).__name__}")


def _continuum_coverage(scene: Scene, t0: float, t1: float) -> tuple[RigidDeployment | None, str | None]:
    """(the rigid look-ahead or None, why the Hermite fit does not cover the scene or None): `continuum_reason`."""
    if not isinstance(scene.field, HillFrame):
        return None, "the Hermite fit covers deployments in orbit"
    rigid = rigid_deployment(scene, float(t0), float(t1))
    if rigid is None:
        return None, ("the length follows the motion (a deployer with length dynamics) or the start is explicit: "
                      "no a-priori test that the line stays taut")
    if rigid.least_tension_ratio <= TAUT_MARGIN:
        return rigid, (f"under this profile the rigid dumbbell's tension falls to "
                       f"{max(rigid.least_tension_ratio, -99):.2g} of the static one at t = {rigid.least_at:.6g} s: "
                       "the line can go slack")
    if rigid.largest_angle > HERMITE_MAX_ANGLE:
        return rigid, (f"under this profile the rigid dumbbell swings {math.degrees(rigid.largest_angle):.0f} deg "
                       f"from the local vertical (the Hermite fit covers up to {math.degrees(HERMITE_MAX_ANGLE):.0f} "
                       "deg)")
    return rigid, None


def continuum_reason(scene: Scene, t0: float, t1: float) -> str | None:
    """Why the Hermite elements' fit does not cover this variable-length scene from `t0` to `t1`, or None where it
    does: a prescribed profile in orbit under which the rigid dumbbell (`rigid_deployment`) keeps its tension
    above `TAUT_MARGIN` of the static one and its angle within `HERMITE_MAX_ANGLE` of the local vertical."""
    return _continuum_coverage(scene, t0, t1)[1]


def slack_class(scene: Scene) -> tuple[str, str | None]:
    """(class, reason): 'variable' (a changing length); 'taut' (reason None); 'slack' where the line can go slack
    in a way the fits cover (a swing in uniform gravity, S4a; an under-stretched straight start dropping into its
    static stretch, S4b at zero strain); or 'uncalibrated' where it can go slack in a way no fit covers (an
    over-stretched start recoiling through zero strain, which sends snap loads along the line; slack in orbit or
    free space; explicit starts)."""
    if scene.variable_length:
        return "variable", "the length changes: pay-out can outrun the tension (S2 ends slack)"
    field, ic = scene.field, scene.initial
    if isinstance(field, FreeSpace):
        return "uncalibrated", "free space: nothing holds the line taut"
    ground = isinstance(field, UniformGravity)
    if isinstance(ic, Equilibrium):
        amplitude = _amplitude(scene)
        cosine = math.cos(min(amplitude, math.pi / 2))
        least = cosine if ground else cosine**2
        if least > TAUT_MARGIN:
            return "taut", None
        return ("slack" if ground else "uncalibrated",
                f"a libration of amplitude {math.degrees(amplitude):.0f} deg brings the rigid dumbbell's tension to "
                f"{least:.2f} of the static one")
    if isinstance(ic, StraightLine):
        if _amplitude(scene) >= math.radians(1.0):
            return ("slack" if ground else "uncalibrated",
                    "the start is not a line at rest along the vertical: its swing can slacken the line")
        # An axial oscillation about the mean static strain with amplitude |ε0 − ε̄| stays taut while it stays
        # below the least static strain (at the end body).
        platform, mean = _static_tensions(scene)
        EA, strain = float(scene.tether.EA), float(ic.strain)
        least = float(scene.end_body.mass) / (float(scene.end_body.mass) + float(scene.tether.density) * float(
            scene.tether.length)) * platform / EA
        swing = abs(strain - mean / EA)
        if swing <= (1.0 - TAUT_MARGIN) * least:
            return "taut", None
        if strain < mean / EA:
            return "slack", (f"the start's strain {strain:g} is far enough below the static {mean / EA:.2g} for "
                             "the line to slacken as it drops into its stretch")
        return "uncalibrated", (f"the start's strain {strain:g} is far enough above the static {mean / EA:.2g} "
                                "for the line to recoil through zero strain")
    return "uncalibrated", "an explicit initial state, which the rule does not analyse"


def slack_reason(scene: Scene) -> str | None:
    """Why segments of this scene's tether may go slack, or None where the rule predicts they stay taut: a fixed
    length in orbit or on the ground started from equilibrium, with the rigid dumbbell's least tension over
    its libration or swing above `TAUT_MARGIN` of the static one; or from a straight line at rest along the
    vertical whose axial oscillation about the static strain stays below (1 − `TAUT_MARGIN`) of its least
    static strain."""
    return slack_class(scene)[1]


def model_error_estimate(scene: Scene, model: AbstractTetherModel | str, t1: float, t0: float = 0.0) -> float:
    """The estimated relative end-body error at `t1` of `model` (a model or a spec: 'bead:N', 'strain:N',
    'dumbbell', 'dumbbell:elastic') against the continuum, as a fraction of the longest deployed length: the fits
    at the top of this module, without the `SAFETY` margin (docs/benchmark.md, "The default model"). The fit is
    chosen by the model's `lumping` (a rigid link, an elastic link, N beads, or N beads at the segments' midpoints:
    `MIDPOINT_FIXED` of the beads' at a fixed length in orbit). Raises ValueError for models with no
    `lumping` (Ritz, hybrid), for the links where the line can go slack or the length changes, and where the line
    can go slack in a way no fit covers (`slack_reason` says why)."""
    if not is_concrete((scene, t0, t1)):
        raise ValueError("model_error_estimate reads the scene's values, which are traced here")
    model = model_from_spec(model, scene) if isinstance(model, str) else model
    L, rho, M = float(scene.tether.length), float(scene.tether.density), float(scene.end_body.mass)
    lumping = model.lumping
    beads = lumping.segments if lumping is not None and lumping.kind in ("beads", "midpoint") else None
    kind, reason = slack_class(scene)
    if lumping is not None and lumping.kind == "elements":
        if kind != "variable":
            raise ValueError(f"no error estimate for {model.spec} at a fixed length (its fit covers changing "
                             "lengths; at a fixed length the rule uses the dumbbells and bead:N)")
        rigid, why = _continuum_coverage(scene, t0, t1)
        if why is not None:
            raise ValueError(f"no error estimate for {model.spec} on this scene: {why}")
        _, longest = scene.deployer.length_range(L)
        c = HERMITE_RETRIEVAL if rigid.retrieves else HERMITE_DEPLOYMENT
        return c * rho * longest / M / lumping.segments**HERMITE_ORDER
    if kind == "variable":
        if beads is None:
            raise ValueError(f"no error estimate for {model.spec} under a changing length; the rule covers bead:N, "
                             "strain:N and hermite:n")
        _, longest = scene.deployer.length_range(L)
        return BEAD_VARIABLE * rho * longest / M / beads
    if lumping is not None and lumping.kind == "midpoint":
        if isinstance(scene.field, UniformGravity):
            raise ValueError(f"no calibrated error estimate for {model.spec} on the ground (its fit covers orbits)")
        return MIDPOINT_FIXED * model_error_estimate(scene, model_from_spec(f"bead:{beads}"), t1, t0)
    if lumping is None:
        raise ValueError(f"no error estimate for {model.spec}; the rule covers 'dumbbell', 'dumbbell:elastic', "
                         "'bead:N' and 'strain:N'")
    rigid = lumping.kind == "rigid"
    if kind == "uncalibrated":
        raise ValueError(f"no calibrated error estimate for this scene: {reason}")
    if kind == "slack" and beads is None:
        raise ValueError(f"no error estimate for {model.spec} where the line can go slack ({reason})")
    mu = rho * L / M
    platform, mean = _static_tensions(scene)
    EA = float(scene.tether.EA)
    strain = platform / EA
    ic = scene.initial
    mismatch = abs(mean / EA - float(ic.strain)) if isinstance(ic, StraightLine) else 0.0
    span = float(t1) - float(t0)
    ringing = mismatch * _ringing_phase(scene, span)
    _, slow = scales(scene)
    tau = span / float(slow)
    amplitude = _amplitude(scene)
    if isinstance(scene.field, UniformGravity):
        if beads is not None:
            swing = amplitude * (BEAD_SWING[0] + BEAD_SWING[1] * tau)
            return mu * (BEAD_LIBRATION[0] * strain + BEAD_RINGING * ringing + swing) / beads**2
        swing = mu * amplitude * DUMBBELL_SWING * tau**2
        if rigid:
            return RIGID_LIBRATION[0] * strain + swing
        return mu * (ELASTIC_LIBRATION[0] * strain + ELASTIC_RINGING * ringing) + swing
    x = amplitude * tau
    if rigid:
        return strain * (RIGID_LIBRATION[0] + RIGID_LIBRATION[1] * x)
    if beads is None:
        return mu * (strain * (ELASTIC_LIBRATION[0] + ELASTIC_LIBRATION[1] * x) + ELASTIC_RINGING * ringing)
    return mu * (strain * (BEAD_LIBRATION[0] + BEAD_LIBRATION[1] * x) + BEAD_RINGING * ringing) / beads**2


def _strain_in_place_of_beads(scene: Scene, beads: int, accuracy: float, t0: float, t1: float,
                              rtol: float) -> AbstractTetherModel | None:
    """strain:M for a taut fixed-length line in orbit where bead:`beads` has its top axial mode overdamped (the
    automatic solver then gives it Kvaerno5) and strain:M gets KenCarp4 at this rtol, M the fewest segments whose
    estimate meets the accuracy; None otherwise. Measured (experiments/strain_niche.py, part `damped`: S1-stiff's
    line with Kelvin–Voigt α = 0.1 s, docs/benchmark.md "Where the strain model is the cheapest")."""
    if not isinstance(scene.field, HillFrame) or rtol < KENCARP_MIN_RTOL:
        return None
    if damping_factor(scene, model_from_spec(f"bead:{beads}")) <= HEAVY_DAMPING_FIXED * (1.0 + 1e-6):
        return None
    c = model_error_estimate(scene, model_from_spec("strain:1"), t1, t0)
    segments = max(MIN_BEADS, math.ceil((SAFETY * c / accuracy) ** 0.5 - 1e-9))
    if segments > MAX_BEADS_FIXED:
        return None
    strain = model_from_spec(f"strain:{segments}")
    try:
        strain.check_scene(scene)
    except ValueError:
        return None  # e.g. a free platform, which the strain model does not have
    return strain if stiffness_ratio(scene, strain) > STIFFNESS_RATIO_IMPLICIT else None


def default_rtol(scene: Scene, model: AbstractTetherModel, t1: float, accuracy: float = ACCURACY,
                 t0: float = 0.0) -> float | None:
    """The rtol (= atol) `simulate(scene, model="auto", accuracy=...)` runs its choice at when neither rtol nor
    the solver is given: for hermite:n (a model lumped as elements) on a changing length the Hermite fit covers,
    what the accuracy leaves after the elements' estimate, (accuracy − `SAFETY`·estimate) / (`SAFETY`·c), c the
    automatic solver's end-body error per unit rtol measured on the calibration scenes
    (`HERMITE_SOLVER_DEPLOYMENT`, or `HERMITE_SOLVER_RETRIEVAL` for a run that reels in), with at least
    1 − `HERMITE_MODEL_SHARE` of the accuracy left to the solver and rtol at most `HERMITE_LOOSEST_RTOL`; None for
    every other choice, whose runs take the default rtol (`RTOL`, 1e-8)."""
    check_real("accuracy", accuracy, low=0.0, low_open=True, high=1.0)
    lumping = model.lumping
    if not (lumping is not None and lumping.kind == "elements" and scene.variable_length):
        return None
    rigid, why = _continuum_coverage(scene, t0, t1)
    if why is not None:
        return None
    left = max(accuracy - SAFETY * model_error_estimate(scene, model, t1, t0), (1.0 - HERMITE_MODEL_SHARE) * accuracy)
    per_rtol = HERMITE_SOLVER_RETRIEVAL if rigid.retrieves else HERMITE_SOLVER_DEPLOYMENT
    return min(HERMITE_LOOSEST_RTOL, left / (SAFETY * per_rtol))


def default_model(scene: Scene, t1: float, accuracy: float = ACCURACY, t0: float = 0.0,
                  rtol: float | None = None) -> AbstractTetherModel:
    """The model `simulate(scene, model="auto", accuracy=...)` uses: the cheapest of the rigid dumbbell, the
    elastic dumbbell and bead:N (N = 2 … 64; 16 under a changing length, beads of L_max/N) whose
    `model_error_estimate` times `SAFETY` is at most `accuracy` (a relative end-body error at t1). Where the
    line can go slack (`slack_reason`), only beads. Under a changing length: hermite:n (n ≤
    `MAX_ELEMENTS_VARIABLE`, the fewest whose estimate times `SAFETY` is within `HERMITE_MODEL_SHARE` of the
    accuracy, the rest being the solver's: `default_rtol`) where the Hermite fit
    covers the scene (`continuum_reason`: a prescribed profile in orbit that keeps the line taut and near the
    vertical), from a fixed or a free platform; otherwise bead:N, and a deployment from a free platform, which only
    the continuum models represent, gets hermite:4 and a warning that no estimate covers it. Where no count
    within the cap reaches the accuracy, or the scene is one no fit covers, the cap is used and a warning says
    why.

    `rtol`: the run's tolerance where its solver is chosen automatically too (`simulate` passes it then; None: the
    solver is the caller's). With it, a taut fixed-length line in orbit whose chosen bead:N has its top axial
    mode overdamped (αΩ_max > 2, where the automatic solver gives bead:N Kvaerno5) gets the strain model instead,
    strain:M with M from its own estimate (half the bead chain's: `MIDPOINT_FIXED`), where rtol ≥
    `KENCARP_MIN_RTOL` and strain:M's stiffness ratio exceeds `STIFFNESS_RATIO_IMPLICIT` (so that it runs under
    KenCarp4, its stiff axial part implicit)."""
    if not is_concrete((scene, t0, t1, accuracy)):
        raise ValueError("model='auto' reads the scene's values, which are traced here: under jax.grad/jit/vmap "
                         "pass the model (jt.default_model(scene, t1, accuracy) outside gives the same choice)")
    check_real("accuracy", accuracy, low=0.0, low_open=True, high=1.0)
    check_real("t1", t1, low=float(t0), low_open=True)
    if rtol is not None:
        check_real("rtol", rtol, low=0.0, low_open=True)
    kind, reason = slack_class(scene)
    if kind == "variable":
        why = continuum_reason(scene, t0, t1)
        if why is None:
            c = model_error_estimate(scene, model_from_spec("hermite:1"), t1, t0)
            share = HERMITE_MODEL_SHARE * accuracy
            n = max(1, math.ceil((SAFETY * c / share) ** (1.0 / HERMITE_ORDER) - 1e-9))
            if n > MAX_ELEMENTS_VARIABLE:
                warnings.warn(f"model='auto': no element count up to {MAX_ELEMENTS_VARIABLE} reaches the accuracy "
                              f"{accuracy:g} asked on this scene; using hermite:{MAX_ELEMENTS_VARIABLE}, estimated "
                              f"error {c / MAX_ELEMENTS_VARIABLE ** HERMITE_ORDER:.2g} (docs/hermite.md §7)",
                              stacklevel=3)
                n = MAX_ELEMENTS_VARIABLE
            return model_from_spec(f"hermite:{n}")
        if not scene.platform.fixed:
            warnings.warn(f"model='auto': a deployment from a free platform runs on the continuum models alone, and "
                          f"their error estimate does not cover this scene ({why}); using hermite:4. Check "
                          "convergence against hermite:n at other n (docs/hermite.md §8)", stacklevel=3)
            return model_from_spec("hermite:4")
    cap, order = (MAX_BEADS_VARIABLE, 1) if kind == "variable" else (MAX_BEADS_FIXED, 2)
    if kind == "uncalibrated":
        warnings.warn(f"model='auto': no calibrated error estimate for this scene ({reason}); using bead:{cap}. "
                      "Check convergence against bead:N at other N (docs/benchmark.md, 'The default model')",
                      stacklevel=3)
        return model_from_spec(f"bead:{cap}")
    if kind == "taut":
        for model in (model_from_spec("dumbbell"), model_from_spec("dumbbell:elastic")):
            try:
                model.check_scene(scene)
            except ValueError:
                continue  # e.g. the rigid dumbbell under a free platform or an initial strain
            if SAFETY * model_error_estimate(scene, model, t1, t0) <= accuracy:
                return model
    # bead:N's estimate is c/N^order: solve for N.
    c = model_error_estimate(scene, model_from_spec("bead:1"), t1, t0)
    n = max(MIN_BEADS, math.ceil((SAFETY * c / accuracy) ** (1.0 / order) - 1e-9))
    if kind == "taut" and rtol is not None:
        strain = _strain_in_place_of_beads(scene, min(n, cap), accuracy, t0, t1, float(rtol))
        if strain is not None:
            return strain
    if n > cap:
        elements = f"; hermite:n is not taken because {why}" if kind == "variable" else ""
        warnings.warn(f"model='auto': no bead count up to {cap} reaches the accuracy {accuracy:g} asked on this "
                      f"scene; using bead:{cap}, estimated error {c / cap**order:.2g}{elements} (docs/benchmark.md, "
                      "'The default model')", stacklevel=3)
        n = cap
    return model_from_spec(f"bead:{n}")
