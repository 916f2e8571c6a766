"""The XLA options of the command and the tests: JAX starts with them on the installed jaxlib,
and a jaxlib they were not measured with gets only the flag every release knows."""

import os
import subprocess
import sys

from jaxmocap._xla_flags import cpu_flags, set_default_xla_flags


def test_flags_by_jaxlib_release():
    assert cpu_flags("0.10.2") == "--xla_cpu_multi_thread_eigen=false --xla_cpu_use_fusion_emitters=false"
    for other in ("0.11.0", "0.4.30", "", "1.0.10"):
        assert cpu_flags(other) == "--xla_cpu_multi_thread_eigen=false"


def test_jax_starts_and_computes_with_the_flags():
    # XLA stops the process on a flag it does not know: run it apart
    code = "import jax.numpy as jnp; print(float(jnp.sum(jnp.arange(4.0) ** 2)))"
    env = dict(os.environ, XLA_FLAGS=cpu_flags())
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "14.0"


def test_a_users_own_flags_win(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
    assert set_default_xla_flags() == "--xla_force_host_platform_device_count=2"
    monkeypatch.delenv("XLA_FLAGS")
    assert set_default_xla_flags() == cpu_flags()
