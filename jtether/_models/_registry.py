"""The model registry: a spec prefix ('bead', 'ritz', …) and how to build the model from the rest of the spec.
Spec parsing, the accepted-spec messages and the command line's help all read it, so a new model is one file that
calls `register` plus its import in `_models/__init__.py`."""

from typing import Callable, NamedTuple

from .._scene import Scene
from ._base import AbstractTetherModel


class ModelSpec(NamedTuple):
    """A registered family of models.

    - `prefix`: the spec's name before ':', e.g. 'bead'.
    - `usages`: the spec as users write it, e.g. ('bead:N',) or ('dumbbell', 'dumbbell:elastic').
    - `summary`: one line for messages and help, e.g. 'N equal segments (lumped masses)'.
    - `build`: `(argument, scene) -> model`, the argument being the text after ':' ('' if none); raises
      `ValueError` naming the accepted form for a bad argument.
    """

    prefix: str
    usages: tuple[str, ...]
    summary: str
    build: Callable[[str, Scene | None], AbstractTetherModel]


_REGISTRY: dict[str, ModelSpec] = {}


def register(prefix: str, usages: str | tuple[str, ...], summary: str,
             build: Callable[[str, Scene | None], AbstractTetherModel]):
    """Register a model family under `prefix` (see `ModelSpec`)."""
    if prefix in _REGISTRY:
        raise ValueError(f"model prefix {prefix!r} is registered twice")
    _REGISTRY[prefix] = ModelSpec(prefix, (usages,) if isinstance(usages, str) else tuple(usages), summary, build)


def registered() -> tuple[ModelSpec, ...]:
    """The registered model families, in registration order."""
    return tuple(_REGISTRY.values())


def accepted_specs() -> str:
    """The accepted specs as a message fragment: "'bead:N', 'ritz:m', …"."""
    return ", ".join(repr(usage) for entry in _REGISTRY.values() for usage in entry.usages)


def model_from_spec(spec: str, scene: Scene | None = None) -> AbstractTetherModel:
    """The model a spec names ('bead:20', 'ritz:6', …; `accepted_specs()` lists them). Some models size
    themselves from the `scene` (a hybrid's bead spacing is L_max/N), which must then be given with concrete
    values."""
    if not isinstance(spec, str):
        raise ValueError(f"a model spec must be a string; got {spec!r}")
    prefix, _, argument = spec.partition(":")
    entry = _REGISTRY.get(prefix)
    if entry is None:
        raise ValueError(f"unknown model {spec!r}; accepted: {accepted_specs()}")
    return entry.build(argument, scene)


def integer_argument(spec_usage: str, argument: str, name: str, low: int = 1) -> int:
    """`argument` as an integer ≥ `low`, or a `ValueError` naming the spec's accepted form."""
    try:
        value = int(argument)
    except ValueError:
        value = None
    if value is None or value < low:
        raise ValueError(f"model '{spec_usage}' needs an integer {name} ≥ {low}; got {argument!r}")
    return value
