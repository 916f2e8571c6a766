"""The XLA:CPU options the ``jaxmocap`` command and the test suite start JAX with.

Both are read when JAX's CPU backend starts (its first computation), and a user's own
``XLA_FLAGS`` win. Measured on this project's programs, 2-core x86-64, jaxlib 0.10.2:

- ``--xla_cpu_multi_thread_eigen=false``: XLA's Eigen thread pool makes the many small fused
  kernels 3-12x slower here (DESIGN.md).
- ``--xla_cpu_use_fusion_emitters=false``: XLA:CPU's older elemental emitters compile the capture
  chain's chunk in 21.8 s instead of 31.4 s on one core (14.0 instead of 17.2 s on two), for
  19.6 instead of 18.5 ms a frame; ``jaxmocap demo --quick`` on an empty compilation cache took
  50 s instead of 72. Short runs are compile-bound, so the command takes it. XLA is retiring
  that route and stops on a flag it does not know, so it is set only for the jaxlib releases it
  was measured with.
"""

from __future__ import annotations

import importlib.metadata
import os


LEGACY_EMITTER_JAXLIB = ("0.10.",)
"""jaxlib releases (prefixes) that know ``--xla_cpu_use_fusion_emitters``."""


def cpu_flags(jaxlib_version: str | None = None) -> str:
    """The flags for the installed jaxlib (or ``jaxlib_version``)."""
    if jaxlib_version is None:
        try:
            jaxlib_version = importlib.metadata.version("jaxlib")
        except importlib.metadata.PackageNotFoundError:
            jaxlib_version = ""
    flags = ["--xla_cpu_multi_thread_eigen=false"]
    if jaxlib_version.startswith(LEGACY_EMITTER_JAXLIB):
        flags.append("--xla_cpu_use_fusion_emitters=false")
    return " ".join(flags)


def set_default_xla_flags() -> str:
    """Set ``XLA_FLAGS`` to :func:`cpu_flags` unless it is set; returns what is in effect."""
    return os.environ.setdefault("XLA_FLAGS", cpu_flags())
