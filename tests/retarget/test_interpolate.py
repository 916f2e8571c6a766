"""Interpolation to the control rate within velocity limits, against closed forms."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.interpolate import CubicHermiteSpline

from retarget import hermite_resample, interpolate_trajectory, velocity_limit


def test_hermite_matches_scipy_and_passes_through_frames():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.02, 0.06, 20))
    q = rng.normal(size=(20, 3))
    m = np.gradient(q, t, axis=0, edge_order=1)
    m[1:-1] = (q[2:] - q[:-2]) / (t[2:] - t[:-2])[:, None]
    m[0] = (q[1] - q[0]) / (t[1] - t[0])
    m[-1] = (q[-1] - q[-2]) / (t[-1] - t[-2])
    s = np.linspace(t[0], t[-1], 333)
    ref = CubicHermiteSpline(t, q, m, axis=0)(s)
    got = np.asarray(jax.jit(hermite_resample)(t, q, s))
    np.testing.assert_allclose(got, ref, atol=1e-12)
    np.testing.assert_allclose(np.asarray(hermite_resample(t, q, t)), q, atol=1e-12)


def test_velocity_limits_hold_and_slow_motion_is_untouched():
    t = np.arange(0, 2.0, 1 / 30)
    fast = np.stack([np.sin(2 * np.pi * 2 * t), 0.1 * np.sin(2 * np.pi * 0.2 * t)], 1)  # 12.6 and 0.13 rad/s
    out = interpolate_trajectory(t, fast, 200.0, np.array([1.0, 1.0]))
    v = np.abs(np.diff(np.asarray(out.q), axis=0)) * 200.0
    assert np.all(v <= 1.0 + 1e-9)
    assert float(out.max_lag[0]) > 0.1  # the fast joint lags
    np.testing.assert_allclose(np.asarray(out.q[:, 1]), np.asarray(out.spline[:, 1]), atol=1e-12)
    assert float(out.max_lag[1]) < 1e-12
    np.testing.assert_allclose(np.diff(np.asarray(out.times)), 1 / 200.0, atol=1e-12)


def test_velocity_limit_is_a_rate_limiter():
    x = jnp.array([[0.0], [1.0], [1.0], [1.0], [-1.0]])
    y = np.asarray(velocity_limit(x, 0.5, jnp.array([1.0])))  # at most 0.5 per step
    np.testing.assert_allclose(y[:, 0], [0.0, 0.5, 1.0, 1.0, 0.5])


def test_position_limits_and_bad_input():
    t = np.array([0.0, 0.1, 0.2])
    q = np.array([[0.0], [2.0], [0.0]])
    out = interpolate_trajectory(t, q, 100.0, lower=np.array([-1.0]), upper=np.array([1.0]))
    assert float(jnp.max(out.q)) <= 1.0
    with pytest.raises(ValueError, match="strictly increasing"):
        interpolate_trajectory(t[::-1], q, 100.0)
    with pytest.raises(ValueError, match="rate"):
        interpolate_trajectory(t, q, 0.0)
    with pytest.raises(ValueError, match="velocity_limits"):
        interpolate_trajectory(t, q, 100.0, np.array([0.0]))
