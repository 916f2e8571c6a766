"""Shared test configuration: float64 everywhere (precision tests compare to 1e-9), explicit keys."""

import os
import pathlib
import tempfile

import jax
import pytest

# as the jaxmocap command does (jaxmocap/_xla_flags.py): no Eigen thread pool (the small kernels of
# these tests are several times slower with it on 2-core machines), XLA:CPU's faster-compiling
# emitters (the suite is compile-bound); read when JAX's backend starts, after this
from jaxmocap._xla_flags import set_default_xla_flags


set_default_xla_flags()


jax.config.update("jax_enable_x64", True)
# many test modules compile the same programs (the capture chain, the retargeting solver): a
# persistent compilation cache shared by the pytest-xdist workers compiles each once per run
jax.config.update("jax_compilation_cache_dir",
                  os.environ.get("JAXMOCAP_TEST_JAX_CACHE", os.path.join(tempfile.gettempdir(), "jaxmocap_test_jax_cache")))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 2.0)

SHARED_DATA = pathlib.Path(
    os.environ.get("JAXMOCAP_SHARED_DATA", pathlib.Path(__file__).resolve().parents[2] / "shared" / "data")
)


@pytest.fixture
def getkey():
    """A fresh, deterministic PRNG key per call."""
    state = {"key": jax.random.key(0)}

    def _next():
        state["key"], sub = jax.random.split(state["key"])
        return sub

    return _next


@pytest.fixture
def shared_data():
    """Path to ../shared/data; tests that need it skip cleanly when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared data not found at {SHARED_DATA}")
    return SHARED_DATA
