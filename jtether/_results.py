"""Every outcome of a run, with its message: diffrax's results and jtether's own, in one enumeration shared by
`simulate` and Monte Carlo."""

import diffrax as dfx
import jax.numpy as jnp
import numpy as np


class RESULTS(dfx.RESULTS):  # pyright: ignore[reportGeneralTypeIssues]
    """diffrax's `RESULTS` plus the ways a tether run can end early."""

    capacity_exceeded = "a bead insertion needed more node rows than the model's capacity"
    remesh_attempts_exhausted = "more insertions, removals and kinks than max_remesh allows"
    length_limit_reached = "the deployed length reached the end of the deployer's range"
    state_not_finite = "the state became non-finite (NaN or inf)"


# The enumeration's integer codes, for files (Monte Carlo chunks) and for reading batched results: this module is
# the one place that knows how an item is represented.
_NAMES = {int(item._value): name for name, item in RESULTS._name_to_item.items()}  # pyright: ignore


def code(result: RESULTS) -> jnp.ndarray:
    """The integer code of `result` (an array under `vmap`)."""
    return jnp.asarray(result._value)  # pyright: ignore


def name(result_code: int) -> str:
    """The name of the result with integer code `result_code`, e.g. 'max_steps_reached'."""
    return _NAMES[int(result_code)]


def message(result_code: int) -> str:
    """The message of the result with integer code `result_code` ('' for success)."""
    return RESULTS[getattr(RESULTS, name(result_code))]


def is_success(result_code) -> np.ndarray:
    return np.asarray(result_code) == int(code(RESULTS.successful))


class SimulationError(RuntimeError):
    """A solve that did not reach t1: says where it stopped, after how many steps, and why."""
