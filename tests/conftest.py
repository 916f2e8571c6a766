"""Shared test configuration: float64 everywhere (precision tests compare to 1e-9), explicit keys."""

import os
import pathlib
import tempfile

# as the jaxmocap command and the benchmarks do (README, performance notes): XLA's Eigen thread
# pool makes the small kernels of these tests several times slower on 2-core machines
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

import jax  # noqa: E402
import pytest  # noqa: E402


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
