"""Velocities and accelerations of a sampled demonstration by local polynomial fits.

A generalised Savitzky-Golay filter: around each sample ``i`` a polynomial of degree ``p`` is
fitted by least squares to the ``2w + 1`` nearest samples (a window shifted inwards at the ends),
in the local variable ``u = (t - t_i) / h``, and its first two derivatives at ``t_i`` are read off.
It works for any (also non-uniform) sampling. With ``w = 1, p = 2`` it is the classic 3-point
second-order scheme; wider windows (``w > p / 2``) average out measurement noise.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float


@jax.jit(static_argnames=("half_window", "degree"))
def local_polynomial_derivatives(
    times: Float[Array, " T"],
    values: Float[Array, "T D"],
    *,
    half_window: int = 2,
    degree: int = 3,
) -> tuple[Float[Array, "T D"], Float[Array, "T D"]]:
    """First and second time derivatives of ``values`` sampled at ``times``.

    Args:
        times: strictly increasing sample times (s), any spacing.
        values: samples, one row per time.
        half_window: ``w``; each fit uses ``2 w + 1`` samples.
        degree: polynomial degree ``p`` (at least 2, at most ``2 w``).

    Returns:
        ``(first, second)`` derivatives, each of the shape of ``values``.
    """
    times = jnp.asarray(times)
    values = jnp.asarray(values)
    n = times.shape[0]
    size = 2 * half_window + 1
    if degree < 2 or degree > 2 * half_window:
        raise ValueError(
            f"degree must be in [2, 2 * half_window] = [2, {2 * half_window}], got {degree}"
        )
    if n < size:
        raise ValueError(f"need at least {size} samples for half_window={half_window}, got {n}")
    powers = jnp.arange(degree + 1)
    factorials = jnp.asarray([math.factorial(k) for k in range(degree + 1)], dtype=times.dtype)

    def one(i):
        start = jnp.clip(i - half_window, 0, n - size)
        idx = start + jnp.arange(size)
        dt = times[idx] - times[i]
        h = jnp.max(jnp.abs(dt))
        u = dt / h
        vander = u[:, None] ** powers[None, :] / factorials  # Taylor basis u^k / k!
        # normal equations of a small, well-scaled fit (u in [-2, 2])
        gram = vander.T @ vander
        coef = _small_spd_solve(gram, vander.T @ values[idx])  # (p + 1, D)
        return coef[1] / h, coef[2] / (h * h)

    return jax.vmap(one)(jnp.arange(n))


def _small_spd_solve(a: Float[Array, "K K"], b: Float[Array, "K D"]) -> Float[Array, "K D"]:
    """``a x = b`` for a small symmetric positive definite ``a`` by a Cholesky factorisation
    unrolled over its static size: elementwise operations only. Vmapped over every sample of a
    demonstration (or of 27 at once in ``learn_library``) a LAPACK call would become one large
    batched kernel, and jaxlib 0.10 deadlocks a 2-core machine when two of those run at once
    (tests/hlo_lapack.py)."""
    k = a.shape[0]

    def total(terms, like):
        return sum(terms, jnp.zeros_like(like))

    low: dict[tuple[int, int], Array] = {}
    for j in range(k):
        low[j, j] = jnp.sqrt(a[j, j] - total((low[j, p] ** 2 for p in range(j)), a[j, j]))
        for i in range(j + 1, k):
            low[i, j] = (a[i, j] - total((low[i, p] * low[j, p] for p in range(j)), a[i, j])) / low[j, j]
    y: list[Array] = []
    for i in range(k):  # L y = b
        y.append((b[i] - total((low[i, p] * y[p] for p in range(i)), b[i])) / low[i, i])
    x: list[Array] = [b[0]] * k
    for i in reversed(range(k)):  # L^T x = y
        x[i] = (y[i] - total((low[p, i] * x[p] for p in range(i + 1, k)), b[i])) / low[i, i]
    return jnp.stack(x)
