"""Coupling terms: obstacle avoidance (Hoffmann et al. 2009) and joint-limit barriers."""

import dmp_reference as ref
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dmp


NS = 300


def _straight_dmp(d=3):
    return dmp.DMP(jnp.zeros((12, d)), jnp.zeros(d), jnp.ones(d), jnp.array(1.0))


def test_obstacle_term_matches_the_rotation_formula():
    rng = np.random.default_rng(0)
    obs = dmp.ObstacleAvoidance(jnp.array([0.3, 0.1, -0.2]))
    for _ in range(20):
        y, z = rng.normal(size=3), rng.normal(size=3)
        o = np.asarray(obs.position)
        r = np.cross(o - y, z)
        axis = r / np.linalg.norm(r)
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rot90 = np.eye(3) + np.sin(np.pi / 2) * k + (1 - np.cos(np.pi / 2)) * k @ k  # Rodrigues
        phi = np.arccos(np.dot(o - y, z) / (np.linalg.norm(o - y) * np.linalg.norm(z)))
        expect = 1000.0 * rot90 @ z * phi * np.exp(-20.0 / np.pi * phi)
        np.testing.assert_allclose(obs(jnp.asarray(y), jnp.asarray(z)), expect, rtol=1e-10)
    # no turning direction at z = 0: zero term, finite gradient
    np.testing.assert_array_equal(obs(jnp.ones(3), jnp.zeros(3)), 0.0)
    g = jax.grad(lambda z: jnp.sum(obs(jnp.ones(3), z)))(jnp.zeros(3))
    assert np.all(np.isfinite(g))


def test_obstacle_on_the_straight_path_is_avoided_and_matches_numpy():
    d = _straight_dmp()
    y0, g = jnp.zeros(3), jnp.array([1.0, 0.0, 0.0])
    obs = dmp.ObstacleAvoidance(jnp.array([0.5, 0.02, 0.0]))  # 2 cm off the straight line
    free = dmp.rollout(d, y0, g, num_steps=NS)
    avoid = dmp.rollout(d, y0, g, num_steps=NS, couplings=(obs,))

    def dist(y):
        return np.min(np.linalg.norm(np.asarray(y) - np.asarray(obs.position), axis=1))

    assert dist(free.y) < 0.021
    assert dist(avoid.y) > 0.05
    np.testing.assert_allclose(avoid.y[-1], g, atol=1e-3)  # still reaches the goal
    def numpy_obstacle(y, z):  # the same formula as the test above, in NumPy
        o = np.asarray(obs.position)
        r = np.cross(o - y, z)
        rn = np.linalg.norm(r)
        if rn == 0:
            return np.zeros(3)
        phi = np.arctan2(rn, np.dot(o - y, z))
        return 1000.0 * np.cross(r / rn, z) * phi * np.exp(-20.0 / np.pi * phi)

    y, _, _ = ref.rollout(np.zeros((12, 3)), np.zeros(3), np.ones(3), 1.0, np.zeros(3),
                          np.asarray(g), num_steps=NS, dt=1.0 / (NS - 1), integrator="rk4",
                          couplings=(numpy_obstacle,))  # fmt: skip
    np.testing.assert_allclose(avoid.y, y, atol=1e-9)


def test_joint_limits_keep_the_dof_inside():
    d = _straight_dmp()
    lim = dmp.JointLimits(-jnp.ones(3), jnp.array([0.5, 1.0, 1.0]), margin=0.2, gain=2.0)
    goal = jnp.array([0.8, 0.3, -0.2])  # beyond the upper limit of DoF 0
    free = dmp.rollout(d, jnp.zeros(3), goal, num_steps=NS)
    held = dmp.rollout(d, jnp.zeros(3), goal, num_steps=NS, couplings=(lim,))
    assert np.max(free.y[:, 0]) > 0.79
    assert np.max(held.y[:, 0]) < 0.5
    np.testing.assert_allclose(held.y[-1, 1:], goal[1:], atol=1e-3)  # the other DoFs are free
    np.testing.assert_array_equal(lim(jnp.zeros(3), jnp.zeros(3)), 0.0)


def test_coupling_parameters_are_differentiable():
    d = _straight_dmp()

    def loss(o):
        tr = dmp.rollout(d, jnp.zeros(3), jnp.array([1.0, 0.0, 0.0]), num_steps=NS,
                         couplings=(dmp.ObstacleAvoidance(o),))  # fmt: skip
        return jnp.sum(tr.y[:, 1] ** 2)

    o = jnp.array([0.5, 0.05, 0.01])
    v = jnp.array([0.2, -1.0, 0.5])
    _, directional = jax.jvp(loss, (o,), (v,))
    fd = (loss(o + 1e-6 * v) - loss(o - 1e-6 * v)) / 2e-6
    np.testing.assert_allclose(directional, fd, rtol=1e-5)


def test_coupling_shape_errors():
    d = _straight_dmp(2)
    with pytest.raises(ValueError, match="3-D position"):
        dmp.rollout(d, num_steps=10, couplings=(dmp.ObstacleAvoidance(jnp.zeros(3)),))
    with pytest.raises(ValueError, match="JointLimits"):
        dmp.rollout(d, num_steps=10, couplings=(dmp.JointLimits(jnp.zeros(3), jnp.ones(3)),))
