"""The command's persistent compilation cache: where it goes, how to turn it off, and that a
folder the caller configured is kept."""

import jax
import pytest

from jaxmocap._cli import COMPILE_CACHE_ENV, enable_compile_cache


@pytest.fixture
def no_cache_dir():
    before = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", None)
    yield
    jax.config.update("jax_compilation_cache_dir", before)


def test_cache_goes_to_the_env_folder_or_the_user_cache(no_cache_dir, monkeypatch, tmp_path):
    monkeypatch.setenv(COMPILE_CACHE_ENV, str(tmp_path / "xla"))
    assert enable_compile_cache() == str(tmp_path / "xla")
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "xla")
    jax.config.update("jax_compilation_cache_dir", None)
    monkeypatch.delenv(COMPILE_CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "home_cache"))
    assert enable_compile_cache() == str(tmp_path / "home_cache" / "jaxmocap" / "xla")


def test_cache_off_and_caller_folder_kept(no_cache_dir, monkeypatch, tmp_path):
    monkeypatch.setenv(COMPILE_CACHE_ENV, "off")
    assert enable_compile_cache() is None
    assert jax.config.jax_compilation_cache_dir is None
    monkeypatch.delenv(COMPILE_CACHE_ENV)
    jax.config.update("jax_compilation_cache_dir", str(tmp_path / "mine"))
    assert enable_compile_cache() == str(tmp_path / "mine")
