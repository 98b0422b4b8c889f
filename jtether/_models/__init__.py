from ._base import AbstractTetherModel as AbstractTetherModel, Nodes as Nodes
from ._bead import Bead as Bead
from ._chain import AbstractChain as AbstractChain
from ._dumbbell import ElasticDumbbell as ElasticDumbbell, RigidDumbbell as RigidDumbbell
from ._deploying_bead import DeployingBead as DeployingBead
from ._ritz import Ritz as Ritz
from ._hybrid import Hybrid as Hybrid
