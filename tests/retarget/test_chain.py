"""The folded serial arm chain against kinematics' tree FK, its Jacobian and brute-force grids."""

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np

from kinematics import frame_positions, jacobian
from retarget import chain_tcp, chain_tcp_jacobian, grid_tcps, robot_model


@functools.cache
def armar():
    return robot_model("armar3b")


def _random_q(arm, rng, n):
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    return rng.uniform(lo, hi, size=(n, len(lo)))


def test_chain_matches_tree_fk_and_jacobian():
    rng = np.random.default_rng(0)
    for arm in armar().arms:
        q = _random_q(arm, rng, 64)
        ref_p = np.asarray(frame_positions(arm.chain, jnp.asarray(q), ("tcp",)))[:, 0]
        ref_j = np.asarray(jacobian(arm.chain, jnp.asarray(q), "tcp"))[:, :3]
        p, jac = jax.jit(jax.vmap(lambda x: chain_tcp_jacobian(arm.serial, x)))(jnp.asarray(q))
        np.testing.assert_allclose(np.asarray(p), ref_p, atol=1e-12)
        np.testing.assert_allclose(np.asarray(jac), ref_j, atol=1e-12)
        # the custom JVP is the same derivative as autodiff of the tree FK
        jf = jax.jacfwd(lambda x: chain_tcp(arm.serial, x))(jnp.asarray(q[0]))
        jt = jax.jacfwd(lambda x: frame_positions(arm.chain, x, ("tcp",))[0])(jnp.asarray(q[0]))
        np.testing.assert_allclose(np.asarray(jf), np.asarray(jt), atol=1e-12)


def test_chain_tcp_in_the_robot_frame():
    """Base pose (full robot FK) times the chain TCP is the robot's own GCP frame."""
    robot = armar()
    rng = np.random.default_rng(1)
    arm = robot.arms[1]
    q = np.tile(np.asarray(robot.reference), (8, 1))
    q[:, list(arm.joint_index)] = _random_q(arm, rng, 8)
    q = np.clip(q, np.asarray(robot.tree.lower), np.asarray(robot.tree.upper))
    base = robot.tree.frame_index(arm.base_frame)
    from kinematics import forward_kinematics

    poses = np.asarray(forward_kinematics(robot.tree, jnp.asarray(q)))
    local = np.asarray(jax.vmap(lambda x: chain_tcp(arm.serial, x))(jnp.asarray(q[:, list(arm.joint_index)])))
    world = np.einsum("tij,tj->ti", poses[:, base, :3, :3], local) + poses[:, base, :3, 3]
    np.testing.assert_allclose(world, poses[:, robot.tree.frame_index("GCP_R"), :3, 3], atol=1e-12)


def test_grid_tcps_equals_brute_force():
    arm = armar().arms[0]
    rng = np.random.default_rng(2)
    centre = _random_q(arm, rng, 1)[0]
    values = centre[:, None] + rng.uniform(-0.2, 0.2, size=(7, 3))
    got = np.asarray(jax.jit(grid_tcps)(arm.serial, jnp.asarray(values)))  # [3, 3^7]
    configs = np.array([[values[k, c] for k, c in enumerate(d)] for d in itertools.product(range(3), repeat=7)])
    ref = np.asarray(frame_positions(arm.chain, jnp.asarray(configs), ("tcp",)))[:, 0]
    np.testing.assert_allclose(got.T, ref, atol=1e-12)
