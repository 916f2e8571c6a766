"""Any robot: the same MMM -> robot pipeline on the Unitree G1 URDF of example-robot-data.

Skipped when the ``example-robot-data`` distribution is not installed. References: the G1's own
forward kinematics (kinematics.forward_kinematics of the parsed URDF) against the MMM model's for
the same posture, with the MMM axes rotated into the robot's (x forward, y left, z up), and
Eq. 2 for the one-to-one baseline.
"""

import functools
import importlib.metadata

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from kinematics import forward_kinematics, frame_poses, mmm_model
from retarget import SolverConfig, map_configuration, robot_model, to_robot
from retarget._retarget import mapping_tree


G1_URDF = "g1_description/urdf/g1_29dof_rev_1_0.urdf"


@functools.cache
def _g1_path():
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    for f in dist.files or ():
        if str(f).endswith(G1_URDF):
            return str(dist.locate_file(f))
    return None


@pytest.fixture
def g1_path():
    path = _g1_path()
    if path is None:
        pytest.skip("example-robot-data (Unitree G1 URDF) is not installed")
    return path


@functools.cache
def _g1(path):
    from kinematics import tree_from_urdf

    return robot_model("g1", tree_from_urdf(path))


def _relative(poses, zero, child, parent):
    return zero[parent, :3, :3] @ poses[parent, :3, :3].T @ poses[child, :3, :3] @ zero[child, :3, :3].T


def test_g1_map_reproduces_segment_rotations(g1_path):
    robot = _g1(g1_path)
    a = np.asarray(robot.axes)
    np.testing.assert_allclose(a @ np.array([0, 1.0, 0]), [1, 0, 0])  # MMM forward = G1 x
    # the reference pose hangs like the MMM zero pose: upper arm and forearm point down
    t = robot.tree
    rp = np.asarray(forward_kinematics(t, robot.reference))
    for s in ("left", "right"):
        for f0, f1 in ((f"{s}_shoulder_roll_link", f"{s}_elbow_link"), (f"{s}_elbow_link", f"{s}_wrist_pitch_link")):
            v = rp[t.frame_index(f1), :3, 3] - rp[t.frame_index(f0), :3, 3]
            assert np.degrees(np.arccos(-v[2] / np.linalg.norm(v))) < 10.0
    # random arm postures: the G1 upper arm and forearm rotations equal the MMM's (axes rotated)
    mm = mmm_model(1.7)
    tree = mapping_tree(robot, 1.7)
    rng = np.random.default_rng(0)
    names = {"RSx_joint": (-0.8, 1.2), "RSz_joint": (-0.6, 0.3), "RSy_joint": (-0.5, 0.8),
             "REx_joint": (0.2, 1.8), "REz_joint": (-0.5, 0.5)}  # fmt: skip
    q = np.zeros((20, mm.tree.num_joints))
    for n, (lo, hi) in names.items():
        q[:, mm.tree.joint_index(n)] = rng.uniform(lo, hi, 20)
    qr = q[:, [mm.tree.joint_index(n) for n in tree.joint_names]]
    ref = np.asarray(jax.jit(jax.vmap(lambda x: map_configuration(robot, tree, x)))(jnp.asarray(qr)))
    mf = ("collarSegment_joint", "RSy_joint", "REz_joint")
    rf = ("torso_link", "right_shoulder_yaw_link", "right_wrist_roll_link")
    pm = np.asarray(frame_poses(mm.tree, jnp.asarray(q), mf))
    pm0 = np.asarray(frame_poses(mm.tree, jnp.zeros(mm.tree.num_joints), mf))
    pr = np.asarray(frame_poses(t, jnp.asarray(ref), rf))
    pr0 = np.asarray(frame_poses(t, robot.reference, rf))
    for k in range(20):
        # the shoulder's three joints reproduce the upper-arm rotation exactly; the forearm adds the
        # linear elbow and forearm-rotation entries, exact up to the G1's own axis misalignment
        # (its shoulder frames are rolled by +0.27931 and -0.27925 rad: the elbow axis is 6e-5 rad
        # off the MMM's)
        for c, tol in ((1, 1e-9), (2, 1e-3)):
            np.testing.assert_allclose(_relative(pr[k], pr0, c, 0), a @ _relative(pm[k], pm0, c, 0) @ a.T,
                                       atol=tol)  # fmt: skip


def test_g1_retargets_a_real_motion(g1_path, shared_data):
    path = shared_data / "mmm" / "wave_left01.xml"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    from retarget import read_mmm

    m = read_mmm(path)
    sel = np.linspace(0, len(m.timestamps) - 1, 16).astype(int)
    m = m._replace(timestamps=m.timestamps[sel], root_position=m.root_position[sel],
                   root_rotation=m.root_rotation[sel], joint_angles=m.joint_angles[sel])  # fmt: skip
    robot = _g1(g1_path)
    cfg = SolverConfig(tcp_weight=3.0)
    opt = to_robot(m, robot, config=cfg)
    one = to_robot(m, robot, config=cfg, method="one_to_one")
    lo, hi = np.asarray(robot.tree.lower), np.asarray(robot.tree.upper)
    for res in (opt, one):
        assert res.q.shape == (16, robot.num_joints)
        assert np.all(res.q >= lo - 1e-12) and np.all(res.q <= hi + 1e-12)
    np.testing.assert_allclose(one.q, np.clip(one.reference, lo, hi))  # Eq. 2
    # the reported TCPs are the G1 hands at the solution (independent whole-tree FK)
    hands = np.asarray(frame_poses(robot.tree, jnp.asarray(opt.q), ("left_rubber_hand", "right_rubber_hand")))
    np.testing.assert_allclose(opt.tcp, hands[..., :3, 3], atol=1e-12)
    ok = opt.reachable
    assert ok.mean() > 0.8
    assert opt.tcp_error[ok].mean() < 0.5 * one.tcp_error[ok].mean()
