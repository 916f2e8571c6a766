"""Gradients of the tracking loss through the arm filter, against finite differences (float64)."""

import dataclasses

import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np
import pytest

import kinematics as kin
from jaxmocap.cameras import armar_head_rig
from jaxmocap.tracker import (
    FrameObservation,
    SensitivityParams,
    TrackerConfig,
    differentiable_config,
    filter_params,
    sensitivity_params,
    track_arms,
    tracking_loss,
)
from tests.helpers import ideal_edge_maps, tracker_test_pose


T = 3
# small images, few particles and two annealing runs: the gradient check is about the algebra, and
# reverse-mode through the scan compiles slowly
SMALL = dict(num_particles=16, num_runs=2)


@pytest.fixture(scope="module")
def problem():
    rig = armar_head_rig(width=240, height=180)
    dims = kin.HumanBodyDimensions.from_height(1.75)
    grads, pts = [], []
    for t in range(T):
        pose = tracker_test_pose()
        pose = dataclasses.replace(pose, left_arm=pose.left_arm.at[0].add(0.05 * t),
                                   right_arm=pose.right_arm.at[3].add(-0.05 * t))
        g, p = ideal_edge_maps(rig, dims, pose)
        grads.append(g)
        pts.append(p)
    grads, pts = jnp.stack(grads).astype(jnp.float64), jnp.stack(pts).astype(jnp.float64)
    # the measured hands 15 mm off the truth, so the distance cue is active but not exact
    hands = pts[:, jnp.array([3, 6])] + jnp.array([0.012, -0.009, 0.0])
    obs = FrameObservation(grads, pts[:, 0], hands, jnp.ones((T, 2), bool), jnp.broadcast_to(jnp.eye(3), (T, 3, 3)),
                           jnp.ones(T, bool))  # fmt: skip
    return rig, dims, obs, pts[:, jnp.array([2, 5])]


def test_params_as_arrays_change_nothing(problem):
    """The paper's filter with its parameters passed as arrays is the same filter, bit for bit."""
    rig, dims, obs, _ = problem
    cfg = TrackerConfig(**SMALL)
    _, a = jax.jit(lambda o: track_arms(cfg, dims, rig, o, key=jr.key(3)))(obs)
    _, b = jax.jit(lambda o: track_arms(cfg, dims, rig, o, key=jr.key(3), params=filter_params(cfg, jnp.float64)))(obs)
    np.testing.assert_array_equal(np.asarray(a.estimate), np.asarray(b.estimate))


def test_pathwise_gradient_matches_finite_differences(problem):
    """At a fixed key the loss is smooth between resampling-index switches; its gradient must
    match central differences with a tiny step (which crosses no switch) to 1e-4 relative."""
    rig, dims, obs, elbows = problem
    cfg = differentiable_config(TrackerConfig(**SMALL))
    theta = sensitivity_params(cfg)
    f = lambda th: tracking_loss(th, cfg, dims, rig, obs, elbows, key=jr.key(7))  # noqa: E731
    loss, grad = jax.jit(f), jax.jit(jax.grad(f))(theta)
    for i, name in enumerate(SensitivityParams._fields):
        g = float(grad[i])
        assert np.isfinite(g), name
        h = 1e-6 * max(abs(float(theta[i])), 1e-3)
        fd = float(loss(theta._replace(**{name: theta[i] + h})) - loss(theta._replace(**{name: theta[i] - h}))) / (2 * h)
        assert abs(g - fd) <= 1e-4 * max(abs(fd), 1e-3), (name, g, fd)
    # the relaxed parameters really enter the loss (not a pass by all-zero gradients)
    assert abs(float(grad.t_d)) > 0 and abs(float(grad.ik_fraction)) > 0 and abs(float(grad.s_g)) > 0


def test_loss_checks_shapes(problem):
    rig, dims, obs, elbows = problem
    cfg = differentiable_config(TrackerConfig(**SMALL))
    with pytest.raises(ValueError, match="true_elbows must be"):
        tracking_loss(sensitivity_params(cfg), cfg, dims, rig, obs, elbows[:-1], key=jr.key(0))


def test_soft_resampling_carries_importance_weights():
    """Soft resampling draws from q = a w + (1 - a)/P and carries w/q: the carried weights
    reproduce the original weights (sum over draws of (w/q) 1[i] / P -> w_i), and a = 1 is plain
    systematic resampling with nothing carried."""
    from jaxmocap.tracker._filter import _resample

    w = np.array([0.05, 0.1, 0.15, 0.3, 0.4])
    parts = jnp.arange(5.0)[:, None]
    cfg = TrackerConfig(num_particles=5, resampling="soft", soft_resampling_mix=0.5)
    acc = np.zeros(5)
    for i in range(400):
        p, carried = _resample(cfg, jr.key(i), parts, jnp.log(jnp.asarray(w)))
        idx = np.asarray(p[:, 0]).astype(int)
        np.add.at(acc, idx, np.exp(np.asarray(carried)))
    np.testing.assert_allclose(acc / acc.sum(), w, atol=0.01)
    plain = TrackerConfig(num_particles=5, resampling="soft", soft_resampling_mix=1.0)
    p, carried = _resample(plain, jr.key(0), parts, jnp.log(jnp.asarray(w)))
    np.testing.assert_allclose(np.asarray(carried), 0.0, atol=1e-12)
