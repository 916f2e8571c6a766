"""Shared test configuration: float64 everywhere (precision tests compare to 1e-9), explicit keys."""

import os
import pathlib

import jax
import pytest


jax.config.update("jax_enable_x64", True)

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
