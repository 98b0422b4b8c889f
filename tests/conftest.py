"""float64 for every test (jtether enables it on import; set here before anything traces). Shared scenes and
numerical helpers are in tests/helpers.py."""

import jax

jax.config.update("jax_enable_x64", True)

import jtether  # noqa: E402, F401
