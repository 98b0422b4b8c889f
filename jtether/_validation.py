"""Python-side checks of user input, run before anything is traced or compiled."""


import jax
import numpy as np


def is_concrete(value) -> bool:
    """True unless `value` is (or contains) a JAX tracer; checks are skipped under tracing."""
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(value))


def check_real(name: str, value, *, low=None, high=None, low_open=False, high_open=False) -> None:
    """Raise `ValueError` naming `name` and the accepted range unless `value` is a finite real in it."""
    if not is_concrete(value):
        return
    arr = np.asarray(value, dtype=float)
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    interval = f"{'(' if low_open or low is None else '['}{lo}, {hi}{')' if high_open or high is None else ']'}"
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite number in {interval}; got {value!r}")
    bad = np.zeros(arr.shape, bool)
    if low is not None:
        bad |= (arr <= low) if low_open else (arr < low)
    if high is not None:
        bad |= (arr >= high) if high_open else (arr > high)
    if np.any(bad):
        raise ValueError(f"{name} must lie in {interval}; got {value!r}")


def check_positive(name: str, value) -> None:
    check_real(name, value, low=0.0, low_open=True)


def check_nonnegative(name: str, value) -> None:
    check_real(name, value, low=0.0)


def check_integer(name: str, value, *, low: int) -> None:
    """Raise `ValueError` naming `name` unless `value` is an integer (not a bool) ≥ `low`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer ≥ {low}; got {value!r}")
