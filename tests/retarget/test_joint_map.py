"""Joint maps: the shipped ARMAR-IIIb map, the mapping's exactness, and clear errors.

References: both models' own forward kinematics (kinematics.forward_kinematics): the robot's
upper-arm, forearm and hand rotations relative to the arm base must equal the MMM's relative to the
chest for the same posture; axis directions at the reference pose give the linear entries' signs.
"""

import copy
import functools
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from kinematics import forward_kinematics, frame_poses, mmm_model
from retarget import (
    joint_map_from_dict,
    list_joint_maps,
    load_joint_map,
    map_configuration,
    measured_joints,
    robot_model,
)
from retarget._joint_map import _joint_map_dir
from retarget._retarget import mapping_tree


@functools.cache
def armar():
    return robot_model("armar3b")


@functools.cache
def armar_dict():
    return json.loads(_joint_map_dir().joinpath("armar3b.json").read_text())


def test_shipped_map_loads():
    assert "armar3b" in list_joint_maps()
    jm = load_joint_map("armar3b")
    assert [a.name for a in jm.arms] == ["left", "right"]
    robot = armar()
    assert [len(a.joint_index) for a in robot.arms] == [7, 7]
    tree = mapping_tree(robot, 1.8)
    np.testing.assert_allclose(np.asarray(map_configuration(robot, tree, jnp.zeros(tree.num_joints))),
                               np.asarray(robot.reference), atol=1e-12)


def _relative(poses, zero, child, parent):
    """Rotation of ``child`` relative to ``parent`` and to the zero/reference pose."""
    return zero[parent, :3, :3] @ poses[parent, :3, :3].T @ poses[child, :3, :3] @ zero[child, :3, :3].T


def test_mapping_reproduces_segment_rotations():
    robot = armar()
    mm = mmm_model(1.8)
    tree = mapping_tree(robot, 1.8)  # the MMM cut to what the mapping reads (same poses)
    rng = np.random.default_rng(0)
    names = {"LSx_joint": (-0.8, 1.2), "LSz_joint": (-0.6, 0.6), "LSy_joint": (0.1, 1.2), "LEx_joint": (0.2, 1.8),
             "LEz_joint": (-0.5, 0.5), "LWx_joint": (-0.3, 0.2), "LWy_joint": (-0.6, 0.6)}
    q = np.zeros((50, mm.tree.num_joints))
    for n, (lo, hi) in names.items():
        q[:, mm.tree.joint_index(n)] = rng.uniform(lo, hi, 50)
    qr = q[:, [mm.tree.joint_index(n) for n in tree.joint_names]]
    ref = np.asarray(jax.jit(jax.vmap(lambda x: map_configuration(robot, tree, x)))(jnp.asarray(qr)))
    mf = ("collarSegment_joint", "LSy_joint", "LEz_joint", "LWy_joint")
    rf = ("Left_Arm_Base", "Upperarm_L", "Underarm_L", "Wrist_2_L")
    pm = np.asarray(frame_poses(mm.tree, jnp.asarray(q), mf))
    pm0 = np.asarray(frame_poses(mm.tree, jnp.zeros(mm.tree.num_joints), mf))
    pr = np.asarray(frame_poses(robot.tree, jnp.asarray(ref), rf))
    pr0 = np.asarray(frame_poses(robot.tree, robot.reference, rf))
    for t in range(50):
        # shoulder (3 DoF) and forearm (shoulder + elbow, both exact): rotations agree
        for c in (1, 2):
            np.testing.assert_allclose(_relative(pr[t], pr0, c, 0), _relative(pm[t], pm0, c, 0), atol=1e-9)
        # the two-joint wrist keeps the hand's pointing direction (its twist is dropped)
        hand_r = _relative(pr[t], pr0, 3, 0) @ np.array([0, 0, -1.0])
        hand_m = _relative(pm[t], pm0, 3, 0) @ np.array([0, 0, -1.0])
        np.testing.assert_allclose(hand_r, hand_m, atol=1e-9)


def test_reference_pose_hangs_like_the_mmm_zero_pose():
    robot = armar()
    t = robot.tree
    poses = np.asarray(forward_kinematics(t, robot.reference))
    p = lambda f: poses[t.frame_index(f), :3, 3]  # noqa: E731
    for s, medial in (("L", 1.0), ("R", -1.0)):
        upper = p(f"Elbow_{s}") - p(f"Shoulder_1_{s}")
        fore = p(f"Wrist_1_{s}") - p(f"Elbow_{s}")
        for v, tol in ((upper, 4.0), (fore, 2.0)):
            ang = np.degrees(np.arccos(-v[2] / np.linalg.norm(v)))
            assert ang < tol
        palm = p(f"GCP_{s}") - p(f"Hand_{s}_Base")  # the grasp centre lies on the palm side
        assert medial * palm[0] > 0.8 * np.linalg.norm(palm[:2])


def test_linear_signs_follow_the_axes():
    robot = armar()
    t = robot.tree
    mm = mmm_model(1.0)
    rp = np.asarray(forward_kinematics(t, robot.reference))
    mp = np.asarray(forward_kinematics(mm.tree, jnp.zeros(mm.tree.num_joints)))
    for e in robot.joint_map.linear:
        fr, fm = t.joint_frame(e.robot), mm.tree.joint_frame(e.mmm)
        ar = rp[fr, :3, :3] @ np.asarray(t.axes[fr])
        am = mp[fm, :3, :3] @ np.asarray(mm.tree.axes[fm])
        assert np.dot(ar, am) * e.sign > 0.99, e


def test_measured_joints():
    robot = armar()
    m = measured_joints(robot, ["LSx_joint", "LSz_joint", "LSy_joint", "LEx_joint"])
    names = robot.joint_names
    assert m[names.index("Shoulder_1_L")] and m[names.index("Elbow_L")]
    assert not m[names.index("Underarm_L")] and not m[names.index("Wrist_1_L")]
    assert not m[names.index("Elbow_R")] and not m[names.index("Cameras")]


def _bad(edit):
    d = copy.deepcopy(armar_dict())
    edit(d)
    return d


def test_bad_joint_maps_give_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="Elbow_X.*did you mean"):
        robot_model(joint_map_from_dict(_bad(lambda d: d["joints"][0].update(robot="Elbow_X"))))
    with pytest.raises(ValueError, match="MMM model has no 'LEq_joint'"):
        robot_model(joint_map_from_dict(_bad(lambda d: d["joints"][0].update(mmm="LEq_joint"))))
    with pytest.raises(ValueError, match="set by both"):
        joint_map_from_dict(_bad(lambda d: d["fixed"].update(Elbow_L=0.0)))
    with pytest.raises(ValueError, match="sign must be 1 or -1"):
        joint_map_from_dict(_bad(lambda d: d["joints"][0].update(sign=2)))
    # Shoulder_2 then Shoulder_1 then Upperarm at Shoulder_2 = 0: the Upperarm axis is 15 deg off
    # the plane perpendicular to Shoulder_1's, so the split has no closed form
    with pytest.raises(ValueError, match="perpendicular"):
        robot_model(joint_map_from_dict(_bad(lambda d: d["rotations"][2].update(
            robot=["Shoulder_2_L", "Shoulder_1_L", "Upperarm_L"], offset=[0, 0, 0]))))
    with pytest.raises(ValueError, match="kinematic order"):
        robot_model(joint_map_from_dict(_bad(lambda d: d["arms"]["left"].update(
            joints=list(reversed(d["arms"]["left"]["joints"]))))))
    with pytest.raises(ValueError, match="unknown key"):
        joint_map_from_dict(_bad(lambda d: d.update(extra_field=1)))
    with pytest.raises(FileNotFoundError):
        load_joint_map(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_joint_map(bad)
