"""The tether models. Each model file registers its spec prefix (`_registry.register`); importing it here is the
model's one registration line, and `jtether` re-exports every public name of this package."""

from ._base import AbstractTetherModel as AbstractTetherModel, Lumping as Lumping, Nodes as Nodes
from ._chain import AbstractChain as AbstractChain
from ._galerkin import AbstractGalerkin as AbstractGalerkin
from ._registry import ModelSpec as ModelSpec, model_from_spec as model_from_spec, registered as registered_models

from ._bead import Bead as Bead
from ._deploying_bead import DeployingBead as DeployingBead
from ._ritz import Ritz as Ritz
from ._hermite import Hermite as Hermite
from ._hybrid import Hybrid as Hybrid
from ._strain import AbstractStrain as AbstractStrain, DeployingStrain as DeployingStrain, Strain as Strain
from ._dumbbell import ElasticDumbbell as ElasticDumbbell, RigidDumbbell as RigidDumbbell
