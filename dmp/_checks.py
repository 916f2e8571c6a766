"""Input validation shared by the DMP functions.

Shapes are checked at trace time (ValueError). Values (NaN, time stamps) are checked with NumPy
when the arrays are concrete, raising ValueError; under ``jit``/``vmap`` the same checks become
``eqx.error_if`` run-time errors.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array


def is_concrete(*xs) -> bool:
    """True when none of ``xs`` is a JAX tracer (we are not inside jit/vmap/grad)."""
    return not any(isinstance(x, jax.core.Tracer) for x in xs)


def as_float_array(x, name: str) -> Array:
    """``jnp.asarray`` in the default float dtype, with a clear error for non-numeric input."""
    try:
        arr = jnp.asarray(x)
    except TypeError as e:
        raise ValueError(f"{name} must be a numeric array, got {type(x).__name__}") from e
    if not jnp.issubdtype(arr.dtype, jnp.floating):
        arr = arr.astype(jnp.result_type(float))
    return arr


def float_leaf(x) -> Array:
    """Field converter: a float array without JAX's weak type (so that jit caches are shared)."""
    arr = jnp.asarray(x)
    dtype = arr.dtype if jnp.issubdtype(arr.dtype, jnp.floating) else jnp.result_type(float)
    return jnp.asarray(arr, dtype=dtype)


def check_vector(x, dim: int, name: str) -> Array:
    """A length-``dim`` vector, or a ValueError naming ``name`` and both shapes."""
    x = as_float_array(x, name)
    if x.shape != (dim,):
        raise ValueError(f"{name} must have shape ({dim},), got {tuple(x.shape)}")
    return x


def check_demonstration(times, values, *, min_samples: int, name: str, width: int | None = None):
    """Validate a demonstration ``(times (T,), values (T, D))``.

    Args:
        times: time stamps, strictly increasing.
        values: samples, one row per time stamp, all finite.
        min_samples: the smallest allowed ``T`` (e.g. the number of basis functions).
        name: what to call the demonstration in messages.
        width: required ``D`` (None: any).

    Returns:
        ``(times, values)`` as float arrays.
    """
    times = as_float_array(times, f"{name} times")
    values = as_float_array(values, f"{name} samples")
    if times.ndim != 1:
        raise ValueError(f"{name} times must be 1-D, got shape {tuple(times.shape)}")
    if values.ndim != 2:
        raise ValueError(f"{name} samples must be 2-D (T, D), got shape {tuple(values.shape)}")
    if values.shape[0] != times.shape[0]:
        raise ValueError(
            f"{name}: {times.shape[0]} time stamps but {values.shape[0]} samples"
        )
    if width is not None and values.shape[1] != width:
        raise ValueError(f"{name} samples must have {width} columns, got {values.shape[1]}")
    n = times.shape[0]
    if n < min_samples:
        raise ValueError(
            f"{name} has {n} samples; at least {min_samples} are needed "
            "(no fewer samples than basis functions, and enough for the derivative window)"
        )
    if is_concrete(times, values):
        t_np, v_np = np.asarray(times), np.asarray(values)
        if not np.all(np.isfinite(t_np)):
            raise ValueError(f"{name} times contain NaN or inf")
        bad = ~np.isfinite(v_np)
        if np.any(bad):
            row = int(np.argwhere(bad)[0, 0])
            raise ValueError(f"{name} samples contain NaN or inf (first at sample {row})")
        steps = np.diff(t_np)
        if np.any(steps <= 0):
            k = int(np.argmax(steps <= 0))
            raise ValueError(
                f"{name} times must be strictly increasing; t[{k + 1}] = {t_np[k + 1]} "
                f"<= t[{k}] = {t_np[k]}"
            )
    else:
        values = eqx.error_if(values, ~jnp.all(jnp.isfinite(values)), f"{name} contains NaN/inf")
        times = eqx.error_if(
            times, ~jnp.all(jnp.diff(times) > 0), f"{name} times must be strictly increasing"
        )
    return times, values
