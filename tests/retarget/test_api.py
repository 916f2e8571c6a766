"""The public entry points: single-arm IK (arm_ik) and whole motions onto a robot (to_robot).

References: the robot's own forward kinematics of the whole tree (kinematics.forward_kinematics)
at the returned configuration, targets generated from in-limit configurations (so reachable by
construction), and the residual/objective of Eq. 7/8 evaluated independently in NumPy for the
posture trade-off.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from kinematics import frame_poses
from retarget import arm_ik, robot_model, to_robot


@functools.cache
def armar():
    return robot_model("armar3b")


def _tcp_world(robot, q, arm):
    frame = robot.joint_map.arms[[a.name for a in robot.arms].index(arm)].tcp
    return np.asarray(frame_poses(robot.tree, jnp.asarray(q), (frame,)))[..., 0, :3, 3]


def _random_arm_q(robot, arm, rng, k):
    ch = robot.arm(arm)
    lo, hi = np.asarray(ch.lower), np.asarray(ch.upper)
    return lo + (hi - lo) * rng.uniform(0.2, 0.8, size=(k, len(lo)))


def test_zero_posture_weight_meets_reachable_targets_under_jit_and_vmap():
    robot = armar()
    rng = np.random.default_rng(1)
    ch = robot.arm("right")
    q_rob = np.tile(np.clip(np.asarray(robot.reference), np.asarray(robot.tree.lower),
                            np.asarray(robot.tree.upper)), (6, 1))  # fmt: skip
    q_rob[:, list(ch.joint_index)] = _random_arm_q(robot, "right", rng, 6)
    targets = _tcp_world(robot, q_rob, "right")  # reachable by construction
    solve = jax.jit(jax.vmap(lambda t: arm_ik(robot, "right", t, posture_weight=0.0)))
    out = solve(jnp.asarray(targets))
    lo, hi = np.asarray(ch.lower), np.asarray(ch.upper)
    assert np.all(np.asarray(out.q) >= lo - 1e-12) and np.all(np.asarray(out.q) <= hi + 1e-12)
    # the independent whole-tree FK of the returned robot configuration is on the target
    err = np.linalg.norm(_tcp_world(robot, np.asarray(out.q_robot), "right") - targets, axis=-1)
    assert err.max() < 1e-6, err
    np.testing.assert_allclose(np.asarray(out.tcp_error), err, atol=1e-9)
    assert np.all(np.asarray(out.reachable))
    # only the arm's joints moved
    others = np.setdiff1d(np.arange(robot.num_joints), ch.joint_index)
    np.testing.assert_array_equal(np.asarray(out.q_robot)[:, others], q_rob[:, others])
    # the plain call meets the target too (with w = 0 the redundant arm's solution is not unique)
    one = arm_ik(robot, "right", targets[0], posture_weight=0.0)
    assert np.linalg.norm(_tcp_world(robot, np.asarray(one.q_robot), "right") - targets[0]) < 1e-6


def test_posture_weight_trades_tcp_for_posture():
    """Raising w moves the optimum towards the posture and away from the target, and each
    solution is a bounded stationary point of the objective (projected gradient ~ 0)."""
    robot = armar()
    ch = robot.arm("left")
    rng = np.random.default_rng(2)
    q_goal = _random_arm_q(robot, "left", rng, 1)[0]
    q_rob = np.clip(np.asarray(robot.reference), np.asarray(robot.tree.lower), np.asarray(robot.tree.upper))
    qq = q_rob.copy()
    qq[list(ch.joint_index)] = q_goal
    target = _tcp_world(robot, qq, "left")
    posture = np.clip(np.asarray(ch.reference), np.asarray(ch.lower), np.asarray(ch.upper))
    tcp_err, joint_dev = [], []
    for w in (0.0, 0.1, 1.0, 10.0):
        out = arm_ik(robot, "left", target, posture, posture_weight=w)
        tcp_err.append(float(out.tcp_error))
        joint_dev.append(float(np.linalg.norm(np.asarray(out.q) - posture)))
        # projected gradient of the Eq. 8 objective by central finite differences of whole-tree FK
        n, length = ch.num_joints, float(ch.length)

        def obj(q, w=w):
            full = q_rob.copy()
            full[list(ch.joint_index)] = q
            dp = _tcp_world(robot, full, "left") - target
            return np.sum(dp**2) / (3 * (2 * length) ** 2) + w * np.sum((q - posture) ** 2) / (n * np.pi**2)

        q = np.asarray(out.q)
        h = 1e-6
        g = np.array([(obj(q + h * e) - obj(q - h * e)) / (2 * h) for e in np.eye(n)])
        proj = q - np.clip(q - g, np.asarray(ch.lower), np.asarray(ch.upper))
        assert np.linalg.norm(proj) < 1e-6, (w, proj)
    assert tcp_err[0] < 1e-6
    assert all(a <= b + 1e-9 for a, b in zip(tcp_err, tcp_err[1:]))
    assert all(a >= b - 1e-9 for a, b in zip(joint_dev, joint_dev[1:]))
    assert tcp_err[-1] > 1e-3  # a heavy posture term visibly costs TCP accuracy


def test_unreachable_target_is_reported_not_raised():
    robot = armar()
    out = arm_ik(robot, "left", np.array([0.0, 0.0, 5.0]), posture_weight=0.0)
    assert not bool(out.reachable) and float(out.tcp_error) > 1.0
    ch = robot.arm("left")
    assert np.all(np.asarray(out.q) >= np.asarray(ch.lower) - 1e-12)
    assert np.all(np.asarray(out.q) <= np.asarray(ch.upper) + 1e-12)


def test_arm_ik_bad_input():
    robot = armar()
    with pytest.raises(ValueError, match="no arm 'middle'"):
        arm_ik(robot, "middle", np.zeros(3))
    with pytest.raises(ValueError, match="target must have shape"):
        arm_ik(robot, "left", np.zeros(2))
    with pytest.raises(ValueError, match="posture must have shape"):
        arm_ik(robot, "left", np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="posture_weight"):
        arm_ik(robot, "left", np.zeros(3), posture_weight=np.ones(2))


def test_to_robot_resolves_robots_and_reports_bad_input(tmp_path, shared_data):
    path = shared_data / "mmm" / "wave_left01.xml"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    with pytest.raises(FileNotFoundError, match="neither a shipped model"):
        to_robot(str(path), robot=str(tmp_path / "nothing.urdf"))
    urdf = tmp_path / "r.urdf"
    urdf.write_text('<robot name="r"><link name="a"/></robot>')
    with pytest.raises(ValueError, match="needs joint_map"):
        to_robot(str(path), robot=str(urdf))
    with pytest.raises(ValueError, match="unknown retargeting method"):
        to_robot(str(path), method="magic")
    with pytest.raises(FileNotFoundError):
        to_robot(str(tmp_path / "missing.xml"))
    with pytest.raises(ValueError, match="do not pass joint_map"):
        to_robot(str(path), robot=armar(), joint_map="armar3b")
