"""KinematicTree against pytorch-kinematics, finite differences and closed forms."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kinematics as k
from tests.helpers import finite_difference_jacobian, pk_chain_float64, pk_fk_all


# A branched arm with rotated origins, all joint types and unlimited (continuous) joints.
TEST_URDF = """<?xml version="1.0"?>
<robot name="branchy">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="tool"/>
  <link name="b1"/><link name="b2"/><link name="slider"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0.1 0 0.3" rpy="0.3 -0.2 1.1"/><axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="2.0" velocity="1.5" effort="10"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0.05 0.25" rpy="1.5707963267948966 0 0"/><axis xyz="0 1 1"/>
    <limit lower="-1.0" upper="1.5" velocity="1" effort="10"/></joint>
  <joint name="j3" type="continuous"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.2 0 0" rpy="0 0.7 0"/><axis xyz="1 0 0"/></joint>
  <joint name="tool_fixed" type="fixed"><parent link="l3"/><child link="tool"/>
    <origin xyz="0.05 0.01 -0.02" rpy="0.1 0.2 0.3"/></joint>
  <joint name="jb1" type="revolute"><parent link="l1"/><child link="b1"/>
    <origin xyz="-0.1 0.1 0" rpy="0 0 -0.5"/><axis xyz="0.3 -0.4 0.5"/>
    <limit lower="-0.5" upper="0.5" velocity="2" effort="1"/></joint>
  <joint name="jp" type="prismatic"><parent link="b1"/><child link="slider"/>
    <origin xyz="0 0 0.1" rpy="0.2 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.2" velocity="0.5" effort="1"/></joint>
  <joint name="jb2" type="revolute"><parent link="slider"/><child link="b2"/>
    <origin xyz="0.03 0 0.0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
</robot>
"""


@pytest.fixture
def tree():
    return k.KinematicTree.from_urdf(TEST_URDF)


def _random_q(tree, n, seed=0):
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(tree.lower), tree.lower, -np.pi)
    hi = np.where(np.isfinite(tree.upper), tree.upper, np.pi)
    return rng.uniform(lo, hi, size=(n, tree.num_joints))


def test_structure(tree):
    assert tree.frame_names == ("base", "l1", "l2", "l3", "tool", "b1", "slider", "b2")
    assert tree.joint_names == ("j1", "j2", "j3", "jb1", "jp", "jb2")
    assert tree.joint_types[tree.frame_index("slider")] == "prismatic"
    assert np.isinf(tree.lower[tree.joint_index("j3")])
    np.testing.assert_allclose(np.linalg.norm(tree.axes, axis=1), 1.0)
    assert tree.joints_affecting("tool") == (0, 1, 2)
    assert tree.joints_affecting("b2") == (0, 3, 4, 5)


def test_fk_matches_pytorch_kinematics(tree, monkeypatch):
    chain = pk_chain_float64(TEST_URDF, monkeypatch)
    assert chain.get_joint_parameter_names() == list(tree.joint_names)
    q = _random_q(tree, 1000)
    ours = np.asarray(jax.jit(k.forward_kinematics)(tree, q))
    ref = pk_fk_all(chain, tree.frame_names, q)
    assert np.abs(ours - ref).max() < 1e-12


def test_fk_closed_form_single_joint():
    urdf = """<robot name="one"><link name="a"/><link name="b"/>
      <joint name="j" type="revolute"><parent link="a"/><child link="b"/>
      <origin xyz="1 2 3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1" effort="1"/>
      </joint></robot>"""
    t = k.KinematicTree.from_urdf(urdf)
    T = k.forward_kinematics(t, jnp.array([0.5]))
    c, s = np.cos(0.5), np.sin(0.5)
    np.testing.assert_allclose(T[1], [[c, -s, 0, 1], [s, c, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]], atol=1e-15)


def test_batching_jit_vmap_and_subsets(tree):
    q = _random_q(tree, 24, seed=1)
    full = np.asarray(k.forward_kinematics(tree, q))
    np.testing.assert_allclose(k.forward_kinematics(tree, q.reshape(4, 6, -1)), full.reshape(4, 6, -1, 4, 4))
    np.testing.assert_allclose(jax.vmap(lambda x: k.forward_kinematics(tree, x))(q), full, atol=1e-15)
    np.testing.assert_allclose(k.forward_kinematics(tree, q[3]), full[3], atol=1e-15)
    sub = jax.jit(k.frame_poses, static_argnums=2)(tree, q, ("tool", "b2"))
    np.testing.assert_allclose(sub, full[:, [4, 7]], atol=1e-15)
    pos = k.frame_positions(tree, q, ["l2"])
    np.testing.assert_allclose(pos[:, 0], full[:, 2, :3, 3], atol=1e-15)


@pytest.mark.parametrize("frame", ["tool", "b2", "slider", "l1"])
def test_jacobian_matches_finite_differences(tree, frame):
    fi = tree.frame_index(frame)
    point = np.array([0.02, -0.03, 0.04])
    for q in _random_q(tree, 5, seed=2):
        jac = np.asarray(jax.jit(k.jacobian, static_argnums=2)(tree, q, frame, point))

        def pos(x):
            T = np.asarray(k.forward_kinematics(tree, x))[fi]
            return T[:3, :3] @ point + T[:3, 3]

        np.testing.assert_allclose(jac[:3], finite_difference_jacobian(pos, q), atol=1e-8)
        # angular part: omega from dR R^T
        R0 = np.asarray(k.forward_kinematics(tree, q))[fi, :3, :3]

        def rot_vec(x):
            R = np.asarray(k.forward_kinematics(tree, x))[fi, :3, :3]
            return np.asarray(k.matrix_to_axis_angle(R @ R0.T))

        np.testing.assert_allclose(jac[3:], finite_difference_jacobian(rot_vec, q), atol=1e-8)
        # and against autodiff of FK (jacfwd == geometric Jacobian for positions)
        auto = jax.jacfwd(lambda x: k.frame_poses(tree, x, [fi])[0, :3, :3] @ point + k.frame_poses(tree, x, [fi])[0, :3, 3])(q)
        np.testing.assert_allclose(jac[:3], auto, atol=1e-12)


def test_limits(tree):
    q = np.full(tree.num_joints, 10.0)
    c = np.asarray(k.clamp_to_limits(tree, q))
    expected = np.minimum(10.0, np.asarray(tree.upper))
    np.testing.assert_allclose(c, expected)
    assert not bool(np.all(k.within_limits(tree, q)))
    assert bool(np.all(k.within_limits(tree, c)))
    np.testing.assert_allclose(tree.velocity_limits[tree.joint_index("j1")], 1.5)
    assert np.all(np.asarray(k.within_limits(tree, tree.zero_configuration())))


def test_no_nan_gradients_of_fk(tree):
    q = jnp.asarray(_random_q(tree, 100, seed=3))
    q = q.at[0].set(0.0)
    g = jax.vmap(jax.grad(lambda x: jnp.sum(k.forward_kinematics(tree, x) ** 2)))(q)
    assert np.all(np.isfinite(g))


def test_bad_input(tree, tmp_path):
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 6\)"):
        k.forward_kinematics(tree, jnp.zeros(5))
    with pytest.raises(ValueError, match="no frame named 'hand'"):
        k.jacobian(tree, jnp.zeros(6), "hand")
    with pytest.raises(ValueError, match="no joint named 'elbow'"):
        tree.configuration_from_dict({"elbow": 1.0})
    with pytest.raises(FileNotFoundError, match="missing.urdf"):
        k.KinematicTree.from_urdf(str(tmp_path / "missing.urdf"))
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'><joint></robot>")
    with pytest.raises(ValueError, match="could not parse URDF"):
        k.KinematicTree.from_urdf(str(bad))
    with pytest.raises(ValueError, match="exactly one root"):
        k.KinematicTree.from_urdf("<robot name='x'><link name='a'/><link name='b'/></robot>")
    with pytest.raises(ValueError, match="unsupported type 'planar'"):
        k.KinematicTree.from_urdf(
            "<robot name='x'><link name='a'/><link name='b'/><joint name='p' type='planar'>"
            "<parent link='a'/><child link='b'/></joint></robot>"
        )


@pytest.mark.parametrize("n", [257, 1000])
def test_chunked_batches_match_unchunked(tree, n):
    """Large batches run in chunks (padded when no divisor fits); results equal per-config FK."""
    q = _random_q(tree, n, seed=7)
    big = np.asarray(k.forward_kinematics(tree, q))
    small = np.concatenate([np.asarray(k.forward_kinematics(tree, q[i : i + 100])) for i in range(0, n, 100)])
    np.testing.assert_allclose(big, small, atol=1e-15)
