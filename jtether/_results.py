"""Every outcome of a run, with its message: diffrax's results and jtether's own, in one enumeration shared by
`simulate` and Monte Carlo."""

import diffrax as dfx
import jax.numpy as jnp


class RESULTS(dfx.RESULTS):  # pyright: ignore[reportGeneralTypeIssues]
    """diffrax's `RESULTS` plus the ways a tether run can end early."""

    capacity_exceeded = "a bead insertion needed more node rows than the model's capacity"
    remesh_attempts_exhausted = "more insertions, removals and kinks than max_remesh allows"
    length_limit_reached = "the deployed length reached the end of the deployer's range"
    state_not_finite = "the state became non-finite (NaN or inf)"
    initial_state_not_finite = ("the initial state is not finite (NaN or inf): the scene's initial condition (an "
                                "equilibrium's statics solve) gave no finite state")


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


def describe(result_code: int, *, capacity=None, max_remesh=None, length_reason=None) -> str:
    """The reason a run stopped, in words ('' for success): the result's message, with what the run knows of
    its sizes (the model's `capacity`, the scan's `max_remesh`) and the model's `length_reason`."""
    item = name(result_code)
    if item == "successful":
        return ""
    if item == "capacity_exceeded" and capacity is not None:
        return (f"a bead insertion needed more than the capacity of {capacity} node rows; pass a larger capacity (or "
                "fewer segments)")
    if item == "remesh_attempts_exhausted" and max_remesh is not None:
        return (f"more than max_remesh = {max_remesh} insertions, removals and kinks; pass a larger max_remesh or "
                "more save times")
    if item == "length_limit_reached" and length_reason is not None:
        return length_reason
    return message(result_code)


class SimulationError(RuntimeError):
    """A solve that did not reach t1: says where it stopped, after how many steps, and why."""
