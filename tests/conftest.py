"""Shared test configuration: float64 everywhere (precision tests compare to 1e-9), explicit keys."""

import gc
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


RELEASE_ABOVE_BYTES = 3 << 30
"""A test worker's resident memory above which its compiled programs are dropped (see below)."""


def _resident_bytes() -> int:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):  # not Linux: never release
        return 0


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """After a test module, drop JAX's in-memory caches of traced and compiled programs once the
    worker holds more than RELEASE_ABOVE_BYTES: a pytest-xdist worker otherwise keeps every
    program of the modules it ran (6 GB a worker by the end of the suite here, 13 GB for the run).
    Dropping them after every module halved that and made the suite 45 % slower (recompiling
    programs too quick to compile for the persistent cache above), hence the threshold."""
    yield
    if _resident_bytes() > RELEASE_ABOVE_BYTES:
        jax.clear_caches()
        gc.collect()
