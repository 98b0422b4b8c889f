"""jtether: a differentiable JAX simulator of tethered space systems."""

import jax

# float64 everywhere by default: strains of stiff tethers are small differences of large positions.
jax.config.update("jax_enable_x64", True)

from ._controllers import (  # noqa: E402
    AbstractLengthDynamics as AbstractLengthDynamics,
    AbstractRateController as AbstractRateController,
    AbstractTorqueLaw as AbstractTorqueLaw,
    BrakeTorque as BrakeTorque,
    DeployerReading as DeployerReading,
    LinearRateController as LinearRateController,
    Reel as Reel,
    TensionLaw as TensionLaw,
)
from ._deployers import (  # noqa: E402
    AbstractDeployer as AbstractDeployer,
    AbstractProfile as AbstractProfile,
    Exponential as Exponential,
    FixedLength as FixedLength,
    SmoothProfile as SmoothProfile,
    UniformRate as UniformRate,
)
from ._fields import (  # noqa: E402
    AbstractField as AbstractField,
    ExponentialAtmosphere as ExponentialAtmosphere,
    FreeSpace as FreeSpace,
    HillFrame as HillFrame,
    UniformGravity as UniformGravity,
)
from ._forces import (  # noqa: E402
    AbstractBodyForce as AbstractBodyForce,
    BodyReading as BodyReading,
    ConstantForce as ConstantForce,
    LinearFeedback as LinearFeedback,
    Saturated as Saturated,
    ScheduledForce as ScheduledForce,
    StateFeedback as StateFeedback,
    SumOfForces as SumOfForces,
)
from ._laws import (  # noqa: E402
    AbstractTensionLaw as AbstractTensionLaw,
    Dashpot as Dashpot,
    Hooke as Hooke,
    KelvinVoigt as KelvinVoigt,
    Smoothed as Smoothed,
)
# Every model class, the model interface, `Nodes`, `model_from_spec` and `registered_models` (a new model is
# re-exported here by its registration in `_models/__init__.py`).
from ._models import *  # noqa: E402, F403
from ._montecarlo import (  # noqa: E402
    MonteCarloResult as MonteCarloResult,
    monte_carlo as monte_carlo,
    run_samples as run_samples,
)
from ._scene import (  # noqa: E402
    AbstractInitialCondition as AbstractInitialCondition,
    EndBody as EndBody,
    Equilibrium as Equilibrium,
    ExplicitNodes as ExplicitNodes,
    Platform as Platform,
    Scene as Scene,
    StraightLine as StraightLine,
    Tether as Tether,
)
from ._choice import (  # noqa: E402
    default_solver as default_solver,
    max_rate as max_rate,
    stiffness_ratio as stiffness_ratio,
)
from ._default_model import (  # noqa: E402
    default_model as default_model,
    model_error_estimate as model_error_estimate,
    slack_reason as slack_reason,
)
from ._results import RESULTS as RESULTS, SimulationError as SimulationError  # noqa: E402
from ._scene_file import (  # noqa: E402
    RunSettings as RunSettings,
    SceneFile as SceneFile,
    dump_scene as dump_scene,
    load_scene as load_scene,
    parse_scene as parse_scene,
)
from ._simulate import simulate as simulate  # noqa: E402
from ._solvers import (  # noqa: E402
    SubsteppedLeapfrog as SubsteppedLeapfrog,
    SubsteppedRK4 as SubsteppedRK4,
    leapfrog_amplification as leapfrog_amplification,
    leapfrog_substep as leapfrog_substep,
    stable_substep as stable_substep,
)
from ._trajectory import Trajectory as Trajectory  # noqa: E402
from ._uncertainty import (  # noqa: E402
    AbstractDistribution as AbstractDistribution,
    LogNormal as LogNormal,
    Normal as Normal,
    Uncertainty as Uncertainty,
    Uniform as Uniform,
    parse_uncertainty as parse_uncertainty,
    sample as sample,
)

__version__ = "0.1.0"
