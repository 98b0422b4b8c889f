"""float64 for every test (jtether enables it on import; set here before anything traces). Shared scenes and
numerical helpers are in tests/helpers.py.

Scheduling over the two xdist workers (`--dist loadgroup`, pyproject.toml): a test runs in its module's group, so
a module's tests share its fixtures and jtether's compile cache (both per process), unless it names its own
`xdist_group` (a compile-bound test with nothing to share). Groups are handed out heaviest first (longest
processing time first: the last group to start is then a short one), from the costs measured below; the others
follow in file order.

Compiled executables are shared between the workers, and with the scripts and commands the tests start, through
JAX's persistent compilation cache in a directory made afresh for each run and removed after it: many tests build
the same computation again (a central difference, the same scene in another module or process), and the suite is
bound by compiles. A fresh directory keeps every run's timing that of a fresh clone. (With JAX_COMPILATION_CACHE_DIR
already set, the run uses that cache as it is and leaves it in place.)"""

import os
import shutil
import tempfile

import jax
import pytest

CACHE_VARIABLE = "JAX_COMPILATION_CACHE_DIR"
if CACHE_VARIABLE not in os.environ:  # the first process (the controller): workers and subprocesses inherit these
    os.environ[CACHE_VARIABLE] = tempfile.mkdtemp(prefix="jtether-test-compiles-")
    os.environ["JTETHER_TEST_CACHE_OWNER"] = str(os.getpid())
    # Measured: small compiles repeat too, so every entry is kept (in the run's own directory only; a cache the
    # user set up keeps its own thresholds).
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    os.environ["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "-1"
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", os.environ[CACHE_VARIABLE])
if "JTETHER_TEST_CACHE_OWNER" in os.environ:
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)

import jtether  # noqa: E402, F401

# Measured seconds of each group on the 2-core CI machine (pytest --durations, with the other worker busy).
HEAVY_GROUPS = {
    "test_controllers": 45, "test_hybrid": 50, "test_deployment": 100, "test_simulate": 85,
    "test_hard_cases": 85, "test_solvers": 50,
    "hybrid_retrieval": 55, "test_montecarlo": 60, "test_ritz": 43, "test_forces": 40, "test_readme": 15,
    "test_default_model": 28, "test_static": 28, "test_orbits": 50, "test_tether_loads": 35,
    "test_feedback_laws": 30, "test_block_solve": 36, "test_j2": 50, "test_hermite": 55, "taut_scenes": 14, "test_strain": 75,
    "cli_compile_cache": 20, "test_chord_esdirk": 40,
}


def _group(item) -> str:
    mark = item.get_closest_marker("xdist_group")
    return mark.args[0] if mark else item.module.__name__


def pytest_unconfigure(config):
    if os.environ.get("JTETHER_TEST_CACHE_OWNER") == str(os.getpid()):
        shutil.rmtree(os.environ[CACHE_VARIABLE], ignore_errors=True)


def pytest_collection_modifyitems(config, items):
    for item in items:
        if not item.get_closest_marker("xdist_group"):
            item.add_marker(pytest.mark.xdist_group(_group(item)))
    items.sort(key=lambda item: -HEAVY_GROUPS.get(_group(item), 0))  # stable: file order within a cost
