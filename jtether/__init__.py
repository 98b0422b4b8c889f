"""jtether: a differentiable JAX simulator of tethered space systems.

The public names below are imported on first use, so that `import jtether` (and the command line's `--help`) does
not pay for JAX; `dir(jtether)` lists them all."""

import importlib
import os
import sys

# float64 everywhere by default: strains of stiff tethers are small differences of large positions. JAX reads the
# variable when it is first imported; if it already is, its configuration is updated instead.
if "jax" in sys.modules:
    sys.modules["jax"].config.update("jax_enable_x64", True)
else:
    os.environ["JAX_ENABLE_X64"] = "1"

__version__ = "0.1.0"

# Each private module and the public names it exports. Every model class, the model interface, `Nodes`,
# `model_from_spec` and `registered_models` come from `_models` (a new model is exported by its registration in
# `_models/__init__.py`).
_EXPORTS: dict[str, tuple[str, ...]] = {
    "_chord_esdirk": ("ChordKvaerno3", "ChordKvaerno5"),
    "_controllers": ("AbstractLengthDynamics", "AbstractRateController", "AbstractTorqueLaw", "BrakeTorque",
                     "DeployerReading", "FeedbackRateController", "FeedbackTensionLaw", "LinearRateController",
                     "Reel", "TensionLaw"),
    "_deployers": ("AbstractDeployer", "AbstractProfile", "Exponential", "FixedLength", "SmoothProfile",
                   "UniformRate"),
    "_fields": ("AbstractField", "ExponentialAtmosphere", "FreeSpace", "HillFrame", "MagneticDipole",
                "UniformGravity"),
    "_forces": ("AbstractBodyForce", "BodyReading", "ConstantForce", "LinearFeedback", "Saturated", "ScheduledForce",
                "StateFeedback", "SumOfForces"),
    "_laws": ("AbstractTensionLaw", "Dashpot", "Hooke", "KelvinVoigt", "Smoothed"),
    "_montecarlo": ("MonteCarloResult", "monte_carlo", "run_samples"),
    "_newmark": ("Newmark",),
    "_scene": ("AbstractInitialCondition", "EndBody", "Equilibrium", "ExplicitNodes", "Platform", "Scene",
               "StraightLine", "Tether"),
    "_choice": ("default_solver", "fallback_solver", "max_rate", "stiffness_ratio"),
    "_default_model": ("continuum_reason", "default_model", "default_rtol", "model_error_estimate", "slack_class",
                       "slack_reason"),
    "_results": ("RESULTS", "SimulationError"),
    "_scene_file": ("RunSettings", "SceneFile", "dump_scene", "load_scene", "parse_scene"),
    "_simulate": ("simulate",),
    "_solvers": ("SubsteppedLeapfrog", "SubsteppedRK4", "leapfrog_amplification", "leapfrog_substep",
                 "stable_substep"),
    "_tether_loads": ("AbstractCurrent", "ConstantCurrent", "FeedbackCurrent", "ScheduledCurrent"),
    "_trajectory": ("Trajectory",),
    "_uncertainty": ("AbstractDistribution", "LogNormal", "Normal", "Uncertainty", "Uniform", "parse_uncertainty",
                     "sample"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}


def _model_names() -> list[str]:
    models = importlib.import_module("._models", __name__)
    return [name for name in vars(models) if not name.startswith("_")]


def __getattr__(name: str):
    if name == "__all__":  # for `from jtether import *`
        return sorted({*_MODULE_OF, *_model_names()})
    module = _MODULE_OF.get(name)
    if module is not None:
        value = getattr(importlib.import_module(f".{module}", __name__), name)
    elif not name.startswith("_") and name in _model_names():
        value = getattr(importlib.import_module("._models", __name__), name)
    else:
        raise AttributeError(f"module 'jtether' has no attribute {name!r}")
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_MODULE_OF, *_model_names()})
