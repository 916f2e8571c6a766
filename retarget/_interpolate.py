"""Smooth robot output: interpolation to the control rate within joint velocity limits (paper B,
Sec. II: "by interpolation between the consecutive posture frames, a smooth imitated movement is
generated").

Posture frames arrive at the capture rate (15-100 Hz); a robot's joint controllers run faster
(ARMAR-III: 100 Hz and up). :func:`interpolate_trajectory` resamples a joint trajectory at the
control rate with a C1 piecewise-cubic Hermite spline (Catmull-Rom tangents: central differences
of the frames, one-sided at the ends; it passes through every posture frame) and then runs it
through a velocity limiter, ``y[k+1] = y[k] + clip(x[k+1] - y[k], -v dt, v dt)`` (a ``lax.scan``),
so that no joint ever moves faster than its limit; where the motion is too fast the robot lags and
catches up, and the result reports by how much. Positions are clipped into the joint limits.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float


class Trajectory(NamedTuple):
    """A joint trajectory at the control rate (:func:`interpolate_trajectory`)."""

    times: Float[Array, " N"]
    """Sample times (s)."""
    q: Float[Array, "N J"]
    """Joint positions, within the velocity (and position) limits."""
    spline: Float[Array, "N J"]
    """The interpolated trajectory before velocity limiting."""
    max_lag: Float[Array, " J"]
    """Largest |q - spline| per joint (rad): how far the limiter held a joint back."""


def hermite_resample(
    times: Float[ArrayLike, " T"], q: Float[ArrayLike, "T J"], new_times: Float[ArrayLike, " N"]
) -> Float[Array, "N J"]:
    """C1 cubic Hermite interpolation with Catmull-Rom tangents (exact at the samples).

    Times outside [times[0], times[-1]] hold the end value.
    """
    t = jnp.asarray(times)
    x = jnp.asarray(q)
    s = jnp.clip(jnp.asarray(new_times), t[0], t[-1])
    if t.shape[0] == 1:
        return jnp.broadcast_to(x[:1], (s.shape[0],) + x.shape[1:])
    dt = jnp.diff(t)
    slope = jnp.diff(x, axis=0) / dt[:, None]
    inner = (x[2:] - x[:-2]) / (t[2:] - t[:-2])[:, None]
    m = jnp.concatenate([slope[:1], inner, slope[-1:]], axis=0)
    k = jnp.clip(jnp.searchsorted(t, s, side="right") - 1, 0, t.shape[0] - 2)
    h = dt[k][:, None]
    u = ((s - t[k]) / dt[k])[:, None]
    h00 = 2 * u**3 - 3 * u**2 + 1
    h10 = u**3 - 2 * u**2 + u
    h01 = -2 * u**3 + 3 * u**2
    h11 = u**3 - u**2
    return h00 * x[k] + h10 * h * m[k] + h01 * x[k + 1] + h11 * h * m[k + 1]


def velocity_limit(
    q: Float[ArrayLike, "N J"], dt: float, velocity_limits: Float[ArrayLike, " J"]
) -> Float[Array, "N J"]:
    """Track ``q`` with every joint's step bounded by ``velocity_limits * dt`` (starts at q[0])."""
    q = jnp.asarray(q)
    step = jnp.asarray(velocity_limits, q.dtype) * dt

    def body(y, x):
        y = y + jnp.clip(x - y, -step, step)
        return y, y

    _, ys = jax.lax.scan(body, q[0], q[1:])
    return jnp.concatenate([q[:1], ys], axis=0)


def interpolate_trajectory(
    times: Float[ArrayLike, " T"],
    q: Float[ArrayLike, "T J"],
    rate: float,
    velocity_limits: Float[ArrayLike, " J"] | None = None,
    *,
    lower: Float[ArrayLike, " J"] | None = None,
    upper: Float[ArrayLike, " J"] | None = None,
) -> Trajectory:
    """Resample posture frames to the control ``rate`` within joint velocity (and position) limits.

    Args:
        times: frame times (s), strictly increasing.
        q: joint positions per frame.
        rate: control rate (Hz).
        velocity_limits: |dq/dt| bound per joint (rad/s; inf = none), e.g. the robot tree's
            ``velocity_limits``; None: no limiter.
        lower, upper: position limits (clipped after interpolation), optional.

    Returns:
        The :class:`Trajectory` at times ``t0 + k / rate`` up to the last frame.

    Raises:
        ValueError: bad shapes, non-increasing times, a non-positive rate or limit.
    """
    t = np.asarray(times, dtype=np.float64)
    x = np.asarray(q)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"times must be a non-empty 1-D array, got shape {t.shape}")
    if x.ndim != 2 or x.shape[0] != t.size:
        raise ValueError(f"q must have shape [{t.size}, J], got {x.shape}")
    if np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
        raise ValueError("times must be finite and strictly increasing")
    if not (isinstance(rate, (int, float, np.floating)) and math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be a positive number of Hz, got {rate!r}")
    n = int(math.floor((t[-1] - t[0]) * rate + 1e-9)) + 1
    new_t = jnp.asarray(t[0] + np.arange(n) / float(rate))
    spline = hermite_resample(t, x, new_t)
    if lower is not None or upper is not None:
        lo = -jnp.inf if lower is None else jnp.asarray(lower)
        hi = jnp.inf if upper is None else jnp.asarray(upper)
        spline = jnp.clip(spline, lo, hi)
    if velocity_limits is None:
        return Trajectory(new_t, spline, spline, jnp.zeros(x.shape[1], spline.dtype))
    v = np.asarray(velocity_limits, dtype=np.float64)
    if v.shape != (x.shape[1],) or np.any(~(v > 0)):
        raise ValueError(f"velocity_limits must be {x.shape[1]} positive numbers (inf allowed), got {v}")
    out = velocity_limit(spline, 1.0 / float(rate), jnp.asarray(v, spline.dtype))
    return Trajectory(new_t, out, spline, jnp.max(jnp.abs(out - spline), axis=0))
