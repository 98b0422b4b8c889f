"""The TOML scene format: reading, validating and writing scene files (documented in docs/scenes.md)."""

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from . import _defaults
from ._fields import (EARTH_MU, EARTH_RADIUS, ExponentialAtmosphere, FreeSpace, HillFrame, MagneticDipole,
                      UniformGravity)
from ._laws import Dashpot, Hooke, KelvinVoigt, Smoothed
from ._controllers import BrakeTorque, LinearRateController, Reel, TensionLaw
from ._deployers import Exponential, FixedLength, SmoothProfile, UniformRate
from ._forces import ConstantForce, LinearFeedback, Saturated, ScheduledForce
from ._scene import EndBody, Equilibrium, ExplicitNodes, Platform, Scene, StraightLine, Tether
from ._tether_loads import ConstantCurrent, ScheduledCurrent
from ._uncertainty import Uncertainty, parse_uncertainty

_NUMBER = (int, float)

# section -> kind -> (required keys, optional keys); a section without kinds uses the kind None.
_SCHEMA: dict[str, dict[str | None, tuple[set[str], set[str]]]] = {
    "field": {
        "hill": (set(), {"mean_motion", "altitude", "semi_major_axis", "eccentricity", "true_anomaly_deg", "j2",
                          "inclination_deg", "argument_of_perigee_deg"}),
        "uniform_gravity": (set(), {"g"}),
        "free_space": (set(), set()),
    },
    "tether": {None: ({"length", "density", "EA"}, {"law", "alpha", "eps0", "T0", "drag_diameter", "current"})},
    "platform": {"fixed": (set(), set()), "free": ({"mass"}, {"force", "drag_area"})},
    "end_body": {None: ({"mass"}, {"force", "drag_area"})},
    "atmosphere": {None: ({"density", "scale_height"}, {"corotation"})},
    "magnetic_field": {None: (set(), {"moment", "inclination_deg", "tilt_deg", "tilt_longitude_deg",
                                      "argument_of_latitude_deg", "rotation"})},
    "initial": {
        "equilibrium": (set(), {"theta_deg", "phi_deg", "theta_rate", "phi_rate"}),
        "straight": ({"direction"}, {"strain", "velocity"}),
        "nodes": ({"positions", "velocities"}, set()),
    },
    "deployment": {
        "fixed": (set(), set()),
        "uniform": ({"rate", "final_length"}, set()),
        "exponential": ({"kappa", "final_length"}, set()),
        "profile": ({"duration", "final_length"}, {"coefficients"}),
        "rate_controller": ({"gains", "target_length", "min_length", "max_length"}, {"initial_rate"}),
        "reel": ({"inertia", "radius", "stored_length", "min_length"}, {"torque", "friction", "initial_rate"}),
        "tension_law": ({"a", "b", "target_length", "inertia", "radius", "stored_length", "min_length"},
                        {"initial_rate", "mass", "c", "d"}),
    },
    "run": {None: (set(), {"t1", "orbits", "n_saves", "model", "accuracy", "solver", "rtol", "atol", "max_steps"})},
}
# The body forces, [end_body.force] and [platform.force] (a free platform's): kind -> (required, optional keys).
_FORCE_SCHEMA: dict[str, tuple[set[str], set[str]]] = {
    "constant": ({"force"}, {"limit"}),
    "schedule": ({"times", "forces"}, {"limit"}),
    "feedback": ({"position_gain", "velocity_gain"}, {"reference", "reference_rate", "of", "limit"}),
}
# A conducting tether's current, [tether.current] (or a number, tether.current = I): kind -> (required, optional).
_CURRENT_SCHEMA: dict[str, tuple[set[str], set[str]]] = {
    "constant": ({"current"}, set()),
    "schedule": ({"times", "currents"}, set()),
}
_REQUIRED_SECTIONS = {"field", "tether", "end_body"}
# [uncertainty] maps scene paths to distributions, so it has no fixed keys: _uncertainty.parse_uncertainty checks it.
_FREE_SECTIONS = {"uncertainty"}
_TOP_LEVEL = {"name", "description"}
_LAWS = {"hooke": Hooke, "kelvin_voigt": KelvinVoigt, "dashpot": Dashpot, "smoothed": Smoothed}


@dataclasses.dataclass(frozen=True)
class RunSettings:
    """How to run a scene, as a scene file's optional `[run]` section gives it (the CLI overrides each)."""

    t1: float | None = None
    n_saves: int = _defaults.N_SAVES
    model: str = "auto"
    accuracy: float = _defaults.ACCURACY
    solver: str = "auto"
    rtol: float | None = None  # None: `simulate`'s default (1e-8, or auto's tolerance rule)
    atol: float | None = None
    max_steps: int = _defaults.MAX_STEPS


@dataclasses.dataclass(frozen=True)
class SceneFile:
    """A parsed scene file: the scene, the run settings, the text it came from, and the `[uncertainty]` of a Monte
    Carlo sweep (None when the file has none)."""

    scene: Scene
    run: RunSettings
    text: str
    name: str = ""
    uncertainty: Uncertainty | None = None


def _number(key, value, *, low=None, low_open=False, high=None, high_open=False, integer=False):
    if isinstance(value, bool) or not isinstance(value, _NUMBER) or (integer and not isinstance(value, int)):
        kind = "an integer" if integer else "a number"
        raise ValueError(f"{key} must be {kind}; got {value!r}")
    value = float(value) if not integer else int(value)
    if not math.isfinite(value):
        raise ValueError(f"{key} must be finite; got {value!r}")
    if low is not None and (value <= low if low_open else value < low):
        raise ValueError(f"{key} must be {'>' if low_open else '≥'} {low:g}; got {value!r}")
    if high is not None and (value >= high if high_open else value > high):
        raise ValueError(f"{key} must be {'<' if high_open else '≤'} {high:g}; got {value!r}")
    return value


def _vector(key, value, shape):
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{key} must be an array of numbers of shape {shape}; got {value!r}") from None
    if arr.ndim != len(shape) or any(s is not None and a != s for a, s in zip(arr.shape, shape)):
        raise ValueError(f"{key} must have shape {shape}; got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{key} must be finite")
    return arr


def _check_section(data: dict, section: str, kinds=None, name: str | None = None) -> tuple[str | None, dict]:
    """The kind and table of `data[section]`, checked against `kinds` (default: the section's schema); `name`
    is what messages call it (default: the section)."""
    name = name or section
    table = data.get(section, {})
    if not isinstance(table, dict):
        raise ValueError(f"[{name}] must be a table")
    kinds = _SCHEMA[section] if kinds is None else kinds
    if None in kinds:
        kind = None
        if "kind" in table:
            raise ValueError(f"unknown key '{name}.kind': [{name}] has no kinds")
    else:
        default = {"platform": "fixed", "initial": "equilibrium", "deployment": "fixed"}.get(name)
        kind = table.get("kind", default)
        if kind is not None and not isinstance(kind, str):
            raise ValueError(f"{name}.kind must be a string, one of {sorted(k for k in kinds)}; got {kind!r}")
        if kind is None:
            raise ValueError(f"missing required key '{name}.kind' (one of {sorted(kinds)})")
        if kind not in kinds:
            raise ValueError(f"{name}.kind must be one of {sorted(kinds)}; got {kind!r}")
    required, optional = kinds[kind]
    allowed = required | optional | ({"kind"} if kind is not None else set())
    for key in table:
        if key not in allowed:
            raise ValueError(
                f"unknown key '{name}.{key}'" + (f" for kind {kind!r}" if kind else "") + f"; accepted keys: "
                f"{sorted(allowed)}"
            )
    for key in sorted(required):
        if key not in table:
            raise ValueError(f"missing required key '{name}.{key}'")
    return kind, table


def _parse_field(table, kind):
    if kind == "hill":
        given = [key for key in ("mean_motion", "altitude", "semi_major_axis") if key in table]
        if len(given) != 1:
            raise ValueError("[field] of kind 'hill' needs exactly one of 'field.mean_motion' [rad/s], "
                             "'field.altitude' [m] (the perigee's, if eccentric) or 'field.semi_major_axis' [m]; "
                             f"got {given or 'none'}")
        eccentricity = (_number("field.eccentricity", table["eccentricity"], low=0.0, high=1.0, high_open=True)
                        if "eccentricity" in table else None)
        orbit = {"eccentricity": eccentricity,
                 "true_anomaly": math.radians(_number("field.true_anomaly_deg", table.get("true_anomaly_deg", 0.0)))}
        if orbit["true_anomaly"] != 0.0 and eccentricity is None:
            raise ValueError("field.true_anomaly_deg needs field.eccentricity (a circular orbit has no perigee)")
        j2 = table.get("j2", False)
        if not isinstance(j2, bool):
            raise ValueError(f"field.j2 must be true or false; got {j2!r}")
        orbit.update(j2=j2, inclination=math.radians(_number("field.inclination_deg", table.get("inclination_deg", 0.0),
                                                              low=0.0, high=180.0)),
                     argument_of_perigee=math.radians(_number("field.argument_of_perigee_deg",
                                                              table.get("argument_of_perigee_deg", 0.0))))
        if "altitude" in table:
            return HillFrame.from_altitude(_number("field.altitude", table["altitude"], low=0.0, low_open=True),
                                           **orbit)
        if "mean_motion" in table:
            n = _number("field.mean_motion", table["mean_motion"], low=0.0, low_open=True)
        else:
            n = math.sqrt(EARTH_MU / _number("field.semi_major_axis", table["semi_major_axis"], low=EARTH_RADIUS,
                                             low_open=True) ** 3)
        perigee = (EARTH_MU / n**2) ** (1 / 3) * (1.0 - (eccentricity or 0.0))
        if perigee <= EARTH_RADIUS:
            raise ValueError(f"the orbit's perigee, a(1 − e) = {perigee:.6g} m, must lie above the Earth's radius "
                             f"{EARTH_RADIUS:.0f} m")
        return HillFrame(n, **orbit)
    if kind == "uniform_gravity":
        return UniformGravity(_number("field.g", table.get("g", 9.80665), low=0.0, low_open=True))
    return FreeSpace()


def _gain(key, value):
    if isinstance(value, _NUMBER) and not isinstance(value, bool):
        return _number(key, value)
    return _vector(key, value, (3, 3))


def _parse_force(section, table):
    """A body force from its sub-table [`section`] (e.g. 'end_body.force'), or None without one."""
    if "force" not in table:
        return None
    kind, force_table = _check_section(table, "force", _FORCE_SCHEMA, section)
    key = lambda name: f"{section}.{name}"  # noqa: E731
    if kind == "constant":
        force = ConstantForce(_vector(key("force"), force_table["force"], (3,)))
    elif kind == "schedule":
        times = _vector(key("times"), force_table["times"], (None,))
        if times.shape[0] < 1 or np.any(np.diff(times) <= 0):
            raise ValueError(f"{key('times')} must be one or more strictly increasing times [s]; got {times.tolist()}")
        forces = _vector(key("forces"), force_table["forces"], (times.shape[0], 3))
        force = ScheduledForce(times, forces)
    else:
        of = force_table.get("of", "chord")
        if of not in ("chord", "position"):
            raise ValueError(f"{key('of')} must be 'chord' or 'position'; got {of!r}")
        force = LinearFeedback(_gain(key("position_gain"), force_table["position_gain"]),
                               _gain(key("velocity_gain"), force_table["velocity_gain"]),
                               _vector(key("reference"), force_table.get("reference", [0.0, 0.0, 0.0]), (3,)),
                               _vector(key("reference_rate"), force_table.get("reference_rate", [0.0, 0.0, 0.0]), (3,)),
                               of)
    if "limit" in force_table:
        force = Saturated(force, _number(key("limit"), force_table["limit"], low=0.0, low_open=True))
    return force


def _parse_current(table):
    """The tether's current from `tether.current`: a number [A] or a [tether.current] table; None without."""
    if "current" not in table:
        return None
    value = table["current"]
    if isinstance(value, _NUMBER) and not isinstance(value, bool):
        return ConstantCurrent(_number("tether.current", value))
    kind, current_table = _check_section(table, "current", _CURRENT_SCHEMA, "tether.current")
    if kind == "constant":
        return ConstantCurrent(_number("tether.current.current", current_table["current"]))
    times = _vector("tether.current.times", current_table["times"], (None,))
    if times.shape[0] < 1 or np.any(np.diff(times) <= 0):
        raise ValueError(f"tether.current.times must be one or more strictly increasing times [s]; got "
                         f"{times.tolist()}")
    return ScheduledCurrent(times, _vector("tether.current.currents", current_table["currents"], times.shape))


def _parse_magnetic_field(table, field):
    angle = lambda key: math.radians(_number(f"magnetic_field.{key}", table[key]))  # noqa: E731
    keys = {"inclination_deg": "inclination", "tilt_deg": "tilt", "tilt_longitude_deg": "tilt_longitude",
            "argument_of_latitude_deg": "argument_of_latitude"}
    arguments = {name: angle(key) for key, name in keys.items() if key in table}
    if field.j2:  # the dipole is seen from the J2 frame's own orbit
        arguments.setdefault("inclination", float(field.inclination))
        arguments.setdefault("argument_of_latitude", float(field.argument_of_perigee + field.true_anomaly))
    if "moment" in table:
        arguments["moment"] = _number("magnetic_field.moment", table["moment"], low=0.0, low_open=True)
    if "rotation" in table:
        arguments["rotation"] = _number("magnetic_field.rotation", table["rotation"])
    return MagneticDipole(**arguments)


def _drag_area(section, table):
    return _number(f"{section}.drag_area", table["drag_area"], low=0.0) if "drag_area" in table else None


def _parse_law(table):
    name = table.get("law", "hooke")
    if not isinstance(name, str) or name not in _LAWS:
        raise ValueError(f"tether.law must be one of {sorted(_LAWS)}; got {name!r}")
    extra = {"hooke": set(), "kelvin_voigt": {"alpha"}, "dashpot": {"alpha"}, "smoothed": {"alpha", "eps0", "T0"}}
    for key in ("alpha", "eps0", "T0"):
        if key in table and key not in extra[name]:
            raise ValueError(f"tether.{key} does not apply to law {name!r}; it takes {sorted(extra[name]) or 'none'}")
    if name == "hooke":
        return Hooke()
    alpha = _number("tether.alpha", table.get("alpha", 0.0), low=0.0)
    if name == "kelvin_voigt":
        return KelvinVoigt(alpha)
    if name == "dashpot":
        return Dashpot(alpha)
    if "T0" not in table:
        raise ValueError("missing required key 'tether.T0' [N] for law 'smoothed'")
    return Smoothed(alpha, _number("tether.eps0", table.get("eps0", 0.0), low=-0.5, high=0.5),
                    _number("tether.T0", table["T0"], low=0.0, low_open=True))


def _parse_initial(table, kind):
    if kind == "equilibrium":
        theta = _number("initial.theta_deg", table.get("theta_deg", 0.0), low=-180.0, high=180.0)
        phi = _number("initial.phi_deg", table.get("phi_deg", 0.0), low=-89.999, high=89.999)
        return Equilibrium(math.radians(theta), math.radians(phi),
                           _number("initial.theta_rate", table.get("theta_rate", 0.0)),
                           _number("initial.phi_rate", table.get("phi_rate", 0.0)))
    if kind == "straight":
        direction = _vector("initial.direction", table["direction"], (3,))
        norm = np.linalg.norm(direction)
        if norm == 0:
            raise ValueError("initial.direction must be a non-zero 3-vector")
        return StraightLine(direction / norm, _number("initial.strain", table.get("strain", 0.0), low=-1.0,
                                                      low_open=True),
                            _vector("initial.velocity", table.get("velocity", [0.0, 0.0, 0.0]), (3,)))
    positions = _vector("initial.positions", table["positions"], (None, 3))
    velocities = _vector("initial.velocities", table["velocities"], (None, 3))
    return ExplicitNodes(positions, velocities)


def _parse_deployment(table, kind):
    if kind == "fixed":
        return FixedLength()
    positive = {key: _number(f"deployment.{key}", table[key], low=0.0, low_open=True)
                for key in ("target_length", "min_length", "max_length", "inertia", "radius", "stored_length")
                if key in table}
    initial_rate = _number("deployment.initial_rate", table.get("initial_rate", 0.0))
    if kind == "rate_controller":
        gains = _vector("deployment.gains", table["gains"], (4,))
        return LinearRateController(gains, positive["target_length"], positive["min_length"],
                                    positive["max_length"], initial_rate)
    if kind in ("reel", "tension_law"):
        if kind == "reel":
            torque = BrakeTorque(_number("deployment.torque", table.get("torque", 0.0)),
                                 _number("deployment.friction", table.get("friction", 0.0), low=0.0))
        else:
            mass = table.get("mass")
            torque = TensionLaw(_number("deployment.a", table["a"]), _number("deployment.b", table["b"]),
                                positive["target_length"],
                                None if mass is None else _number("deployment.mass", mass, low=0.0, low_open=True),
                                _number("deployment.c", table.get("c", 0.0)), _number("deployment.d", table.get("d", 0.0)))
        return Reel(positive["inertia"], positive["radius"], positive["stored_length"], torque,
                    positive["min_length"], initial_rate)
    final = _number("deployment.final_length", table["final_length"], low=0.0, low_open=True)
    if kind == "uniform":
        rate = _number("deployment.rate", table["rate"])
        if rate == 0:
            raise ValueError("deployment.rate must be non-zero [m/s] (> 0 deploys, < 0 retrieves)")
        return UniformRate(rate, final)
    if kind == "exponential":
        kappa = _number("deployment.kappa", table["kappa"])
        if kappa == 0:
            raise ValueError("deployment.kappa must be non-zero [1/s] (> 0 deploys, < 0 retrieves)")
        return Exponential(kappa, final)
    duration = _number("deployment.duration", table["duration"], low=0.0, low_open=True)
    if "coefficients" not in table:
        return SmoothProfile.linear_like(duration, final)
    return SmoothProfile(duration, final, _vector("deployment.coefficients", table["coefficients"], (None,)))


def _parse_run(table, field) -> RunSettings:
    if "t1" in table and "orbits" in table:
        raise ValueError("give at most one of 'run.t1' [s] and 'run.orbits'")
    t1 = None
    if "t1" in table:
        t1 = _number("run.t1", table["t1"], low=0.0, low_open=True)
    if "orbits" in table:
        if not isinstance(field, HillFrame):
            raise ValueError("'run.orbits' needs a field of kind 'hill'; give 'run.t1' [s] instead")
        t1 = _number("run.orbits", table["orbits"], low=0.0, low_open=True) * 2 * math.pi / float(field.mean_motion)
    kwargs: dict[str, Any] = {"t1": t1}
    if "n_saves" in table:
        kwargs["n_saves"] = _number("run.n_saves", table["n_saves"], low=2, integer=True)
    for key in ("model", "solver"):
        if key in table:
            if not isinstance(table[key], str):
                raise ValueError(f"run.{key} must be a string; got {table[key]!r}")
            kwargs[key] = table[key]
    for key in ("rtol", "atol", "accuracy"):
        if key in table:
            kwargs[key] = _number(f"run.{key}", table[key], low=0.0, low_open=True, high=1.0)
    if "max_steps" in table:
        kwargs["max_steps"] = _number("run.max_steps", table["max_steps"], low=1, integer=True)
    return RunSettings(**kwargs)


def parse_scene(text: str) -> SceneFile:
    """Parse and validate the text of a TOML scene file (see docs/scenes.md)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"scene file is not valid TOML: {e}") from None
    for key in data:
        if key not in _SCHEMA and key not in _TOP_LEVEL and key not in _FREE_SECTIONS:
            raise ValueError(f"unknown key '{key}' at the top of the scene file; accepted: "
                             f"{sorted(set(_SCHEMA) | _TOP_LEVEL | _FREE_SECTIONS)}")
    for section in sorted(_REQUIRED_SECTIONS):
        if section not in data:
            raise ValueError(f"missing required section [{section}]")
    field_kind, field_table = _check_section(data, "field")
    field = _parse_field(field_table, field_kind)
    _, tether_table = _check_section(data, "tether")
    tether = Tether(
        _number("tether.length", tether_table["length"], low=0.0, low_open=True),
        _number("tether.density", tether_table["density"], low=0.0),
        _number("tether.EA", tether_table["EA"], low=0.0, low_open=True),
        _parse_law(tether_table),
        _number("tether.drag_diameter", tether_table["drag_diameter"], low=0.0) if "drag_diameter" in tether_table
        else None,
        _parse_current(tether_table),
    )
    platform_kind, platform_table = _check_section(data, "platform")
    platform = (
        Platform()
        if platform_kind == "fixed"
        else Platform(False, _number("platform.mass", platform_table["mass"], low=0.0, low_open=True),
                      _parse_force("platform.force", platform_table), _drag_area("platform", platform_table))
    )
    _, end_table = _check_section(data, "end_body")
    end_body = EndBody(_number("end_body.mass", end_table["mass"], low=0.0, low_open=True),
                       _parse_force("end_body.force", end_table), _drag_area("end_body", end_table))
    atmosphere = None
    if "atmosphere" in data:
        _, air = _check_section(data, "atmosphere")
        if field_kind != "hill":
            raise ValueError("[atmosphere] needs field.kind = 'hill' (its wind is the orbit's speed through the air)")
        atmosphere = ExponentialAtmosphere(
            _number("atmosphere.density", air["density"], low=0.0, low_open=True),
            _number("atmosphere.scale_height", air["scale_height"], low=0.0, low_open=True),
            *([_number("atmosphere.corotation", air["corotation"])] if "corotation" in air else []))
    magnetic_field = None
    if "magnetic_field" in data:
        _, magnetic_table = _check_section(data, "magnetic_field")
        if field_kind != "hill":
            raise ValueError("[magnetic_field] needs field.kind = 'hill' (the dipole is seen from the orbit)")
        magnetic_field = _parse_magnetic_field(magnetic_table, field)
    initial_kind, initial_table = _check_section(data, "initial")
    initial = _parse_initial(initial_table, initial_kind)
    deployment_kind, deployment_table = _check_section(data, "deployment")
    deployer = _parse_deployment(deployment_table, deployment_kind)
    _, run_table = _check_section(data, "run")
    scene = Scene(field, tether, end_body, platform, initial, deployer, atmosphere, magnetic_field)
    name = data.get("name", "")
    for key in _TOP_LEVEL:
        if not isinstance(data.get(key, ""), str):
            raise ValueError(f"{key} must be a string")
    uncertainty = parse_uncertainty(data["uncertainty"], scene) if "uncertainty" in data else None
    return SceneFile(scene, _parse_run(run_table, field), text, name, uncertainty)


def load_scene(path: str | Path) -> SceneFile:
    """Read and validate a TOML scene file."""
    return parse_scene(Path(path).read_text())


def _toml_value(value) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    arr = np.asarray(value)
    if arr.ndim == 0:
        return repr(float(arr))
    return "[" + ", ".join(_toml_value(v) for v in arr) + "]"


def _force_table(force) -> dict[str, Any] | str:
    """A body force as its scene-file table, or a note for a force that has none (a `StateFeedback`, a sum)."""
    limit = {}
    if isinstance(force, Saturated):
        limit, force = {"limit": float(np.asarray(force.limit))}, force.force
    if isinstance(force, ConstantForce):
        return {"kind": "constant", "force": np.asarray(force.force), **limit}
    if isinstance(force, ScheduledForce):
        return {"kind": "schedule", "times": np.asarray(force.times), "forces": np.asarray(force.forces), **limit}
    if isinstance(force, LinearFeedback):
        return {"kind": "feedback", "position_gain": np.asarray(force.position_gain),
                "velocity_gain": np.asarray(force.velocity_gain), "reference": np.asarray(force.reference),
                "reference_rate": np.asarray(force.reference_rate), "of": force.of, **limit}
    return f"{type(force).__name__}, a force a scene file cannot describe (not written)"


def dump_scene(scene: Scene, run: RunSettings | None = None, name: str = "") -> str:
    """Write `scene` (and optional run settings) as TOML text that `parse_scene` reads back to the same scene
    (but for a body force a scene file cannot describe, a `StateFeedback` or a `SumOfForces`, which it names in a
    comment and leaves out)."""
    f = lambda x: float(np.asarray(x))  # noqa: E731
    sections: dict[str, dict[str, Any]] = {}
    field = scene.field
    if isinstance(field, HillFrame):
        sections["field"] = {"kind": "hill", "mean_motion": f(field.mean_motion)}
        if field.eccentricity is not None:
            sections["field"].update(eccentricity=f(field.eccentricity),
                                     true_anomaly_deg=math.degrees(f(field.true_anomaly)))
        if field.j2:
            sections["field"].update(j2=True, inclination_deg=math.degrees(f(field.inclination)),
                                     argument_of_perigee_deg=math.degrees(f(field.argument_of_perigee)))
    elif isinstance(field, UniformGravity):
        sections["field"] = {"kind": "uniform_gravity", "g": f(field.g)}
    else:
        sections["field"] = {"kind": "free_space"}
    tether, law = scene.tether, scene.tether.law
    law_name = {Hooke: "hooke", KelvinVoigt: "kelvin_voigt", Dashpot: "dashpot", Smoothed: "smoothed"}[type(law)]
    sections["tether"] = {"length": f(tether.length), "density": f(tether.density), "EA": f(tether.EA),
                          "law": law_name}
    if law_name != "hooke":
        sections["tether"]["alpha"] = f(law.alpha)
    if law_name == "smoothed":
        sections["tether"].update(eps0=f(law.eps0), T0=f(law.T0))
    if tether.drag_diameter is not None:
        sections["tether"]["drag_diameter"] = f(tether.drag_diameter)
    if isinstance(tether.current, ConstantCurrent):
        sections["tether"]["current"] = f(tether.current.current)
    elif isinstance(tether.current, ScheduledCurrent):
        sections["tether.current"] = {"kind": "schedule", "times": np.asarray(tether.current.times),
                                      "currents": np.asarray(tether.current.currents)}
    elif tether.current is not None:
        sections["tether.current"] = (f"{type(tether.current).__name__}, a current a scene file cannot describe "
                                      "(not written)")
    sections["platform"] = {"kind": "fixed"} if scene.platform.fixed else {"kind": "free",
                                                                          "mass": f(scene.platform.mass)}
    if scene.platform.drag_area is not None:
        sections["platform"]["drag_area"] = f(scene.platform.drag_area)
    if scene.platform.force is not None:
        sections["platform.force"] = _force_table(scene.platform.force)
    sections["end_body"] = {"mass": f(scene.end_body.mass)}
    if scene.end_body.drag_area is not None:
        sections["end_body"]["drag_area"] = f(scene.end_body.drag_area)
    if scene.end_body.force is not None:
        sections["end_body.force"] = _force_table(scene.end_body.force)
    if scene.atmosphere is not None:
        air = scene.atmosphere
        sections["atmosphere"] = {"density": f(air.density), "scale_height": f(air.scale_height),
                                  "corotation": f(air.corotation)}
    if scene.magnetic_field is not None:
        dipole = scene.magnetic_field
        sections["magnetic_field"] = {"moment": f(dipole.moment), "rotation": f(dipole.rotation),
                                      **{f"{name}_deg": math.degrees(f(getattr(dipole, name))) for name in
                                         ("inclination", "tilt", "tilt_longitude", "argument_of_latitude")}}
    ic = scene.initial
    if isinstance(ic, Equilibrium):
        sections["initial"] = {"kind": "equilibrium", "theta_deg": math.degrees(f(ic.theta)),
                               "phi_deg": math.degrees(f(ic.phi)), "theta_rate": f(ic.theta_rate),
                               "phi_rate": f(ic.phi_rate)}
    elif isinstance(ic, StraightLine):
        sections["initial"] = {"kind": "straight", "direction": np.asarray(ic.direction),
                               "strain": f(ic.strain), "velocity": np.asarray(ic.velocity)}
    else:
        sections["initial"] = {"kind": "nodes", "positions": np.asarray(ic.positions),
                               "velocities": np.asarray(ic.velocities)}
    deployer = scene.deployer
    if isinstance(deployer, UniformRate):
        sections["deployment"] = {"kind": "uniform", "rate": f(deployer.rate), "final_length": f(deployer.final_length)}
    elif isinstance(deployer, Exponential):
        sections["deployment"] = {"kind": "exponential", "kappa": f(deployer.kappa),
                                  "final_length": f(deployer.final_length)}
    elif isinstance(deployer, SmoothProfile):
        sections["deployment"] = {"kind": "profile", "duration": f(deployer.duration),
                                  "final_length": f(deployer.final_length),
                                  "coefficients": np.asarray(deployer.coefficients)}
    elif isinstance(deployer, LinearRateController):
        sections["deployment"] = {"kind": "rate_controller", "gains": np.asarray(deployer.gains),
                                  "target_length": f(deployer.target_length), "min_length": f(deployer.min_length),
                                  "max_length": f(deployer.max_length), "initial_rate": f(deployer.initial_rate)}
    elif isinstance(deployer, Reel):
        table = {"inertia": f(deployer.inertia), "radius": f(deployer.radius),
                 "stored_length": f(deployer.stored_length), "min_length": f(deployer.min_length),
                 "initial_rate": f(deployer.initial_rate)}
        if isinstance(deployer.torque, TensionLaw):
            law = deployer.torque
            table = {"kind": "tension_law", "a": f(law.a), "b": f(law.b), "c": f(law.c), "d": f(law.d),
                     "target_length": f(law.target_length), **({} if law.mass is None else {"mass": f(law.mass)}),
                     **table}
        elif isinstance(deployer.torque, BrakeTorque):
            table = {"kind": "reel", "torque": f(deployer.torque.torque), "friction": f(deployer.torque.friction),
                     **table}
        else:
            table = (f"a reel driven by {type(deployer.torque).__name__}, a torque law a scene file cannot describe "
                     "(not written: the file's deployment is fixed)")
        sections["deployment"] = table
    elif not isinstance(deployer, FixedLength):
        sections["deployment"] = (f"{type(deployer).__name__}, a deployer a scene file cannot describe (not written: "
                                  "the file's deployment is fixed)")
    if run is not None:
        sections["run"] = {k: v for k, v in dataclasses.asdict(run).items() if v is not None}
    lines = [f"name = {_toml_value(name)}"] if name else []
    for section, table in sections.items():
        if isinstance(table, str):  # what a scene file cannot say, said as a comment
            lines.append(f"\n# [{section}]: {table}")
            continue
        lines.append(f"\n[{section}]")
        lines.extend(f"{key} = {_toml_value(value)}" for key, value in table.items())
    return "\n".join(lines).lstrip() + "\n"
