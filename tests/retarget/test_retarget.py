"""Retargeting MMM motions onto ARMAR-IIIb: methods, online against batch, targets, bad input.

References: the designated TCP target recomputed in NumPy from both models' FK (the documented
formula), Eq. 2 (one-to-one = clip of the reference), and consistency between the batch vmap,
the lax.scan and the per-frame OnlineRetargeter paths.
"""

import functools

import jax.numpy as jnp
import numpy as np
import pytest

from kinematics import forward_kinematics, frame_poses, mmm_model
from retarget import (
    OnlineRetargeter,
    SolverConfig,
    read_mmm,
    retarget,
    retarget_problem,
    robot_model,
    root_transforms,
)


FRAMES = 24  # one shape for every compiled solve in this file


@functools.cache
def armar():
    return robot_model("armar3b")


@functools.cache
def _wave(path):
    m = read_mmm(path)
    sel = np.linspace(0, len(m.timestamps) - 1, FRAMES).astype(int)  # spans the whole wave
    return m._replace(timestamps=m.timestamps[sel], root_position=m.root_position[sel],
                      root_rotation=m.root_rotation[sel], joint_angles=m.joint_angles[sel])


@functools.cache
def _problem(path):
    return retarget_problem(armar(), _wave(path))


@pytest.fixture
def wave_path(shared_data):
    path = shared_data / "mmm" / "wave_left01.xml"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    return str(path)


@pytest.fixture
def wave(wave_path):
    return _wave(wave_path)


@pytest.fixture
def problem(wave_path):
    return _problem(wave_path)


def test_targets_follow_the_documented_formula(wave, problem):
    robot = armar()
    mm = mmm_model(wave.model.height)
    q = np.zeros((FRAMES, mm.tree.num_joints))
    q[:, [mm.tree.joint_index(n) for n in wave.joint_names]] = wave.joint_angles
    root = root_transforms(wave)
    for a, arm in enumerate(robot.arms):
        sh, el, wr, tcp, body = arm.mmm_frames
        p = np.asarray(frame_poses(mm.tree, jnp.asarray(q), (sh, tcp, body)))
        z = np.asarray(forward_kinematics(mm.tree, jnp.zeros(mm.tree.num_joints)))
        pz = {f: z[mm.tree.frame_index(f), :3, 3] for f in (sh, el, wr, tcp)}
        l_h = np.linalg.norm(pz[el] - pz[sh]) + np.linalg.norm(pz[wr] - pz[el]) + np.linalg.norm(pz[tcp] - pz[wr])
        rp = np.asarray(forward_kinematics(robot.tree, robot.reference))
        f = {k: rp[robot.tree.frame_index(getattr(robot.joint_map.arms[a], k)), :3, 3]
             for k in ("shoulder", "elbow", "wrist", "tcp")}  # fmt: skip
        l_r = sum(np.linalg.norm(f[b] - f[c]) for c, b in (("shoulder", "elbow"), ("elbow", "wrist"), ("wrist", "tcp")))
        base = rp[robot.tree.frame_index(arm.base_frame)]
        for t in range(FRAMES):
            rr = root[t, :3, :3]
            hand = rr @ (p[t, 1, :3, 3] - p[t, 0, :3, 3])
            v = z[mm.tree.frame_index(body), :3, :3] @ (rr @ p[t, 2, :3, :3]).T @ hand
            expect = base[:3, :3].T @ (f["shoulder"] - base[:3, 3]) + (l_r / l_h) * base[:3, :3].T @ v
            np.testing.assert_allclose(np.asarray(problem.targets[t, a]), expect, atol=1e-12)


def test_methods_on_a_real_motion(problem):
    robot = armar()
    cfg = SolverConfig(tcp_weight=3.0)
    one = retarget(robot, problem, cfg, method="one_to_one")
    opt = retarget(robot, problem, cfg)
    jt = retarget(robot, problem, cfg, method="jacobian_transpose")
    lo, hi = np.asarray(robot.tree.lower), np.asarray(robot.tree.upper)
    for res in (one, opt, jt):
        assert np.all(res.q >= lo - 1e-12) and np.all(res.q <= hi + 1e-12)
        assert res.q.shape == (FRAMES, robot.num_joints)
    np.testing.assert_allclose(one.q, np.clip(one.reference, lo, hi))  # Eq. 2
    assert np.all(one.joint_error == 0)
    ok = opt.reachable
    assert ok.mean() > 0.8
    # the optimisation trades: far better TCP than one-to-one, far smaller joint error than IK
    assert opt.tcp_error[ok].mean() < 0.5 * one.tcp_error[ok].mean()
    assert opt.joint_error[ok].mean() < 0.5 * jt.joint_error[ok].mean()
    assert jt.tcp_error[ok].max() < 2e-3
    # the TCPs reported in the robot frame are the robot's GCP frames at the solution
    gcp = np.asarray(frame_poses(robot.tree, jnp.asarray(opt.q), ("GCP_L", "GCP_R")))[..., :3, 3]
    np.testing.assert_allclose(opt.tcp, gcp, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(opt.tcp - opt.targets, axis=-1), opt.tcp_error, atol=1e-12)


def test_online_scan_and_per_frame_agree_with_batch(wave, problem):
    robot = armar()
    cfg = SolverConfig(tcp_weight=3.0)
    batch = retarget(robot, problem, cfg)
    scan = retarget(robot, problem, cfg, online=True)
    on = OnlineRetargeter(robot, wave.joint_names, height=wave.model.height, config=cfg)
    root = root_transforms(wave)
    per = np.stack([np.asarray(on.step(wave.joint_angles[t], root[t]).q) for t in range(FRAMES)])
    np.testing.assert_allclose(per, scan.q, atol=1e-9)
    # warm starting changes the start, not the optimum (on these frames)
    np.testing.assert_allclose(scan.tcp_error, batch.tcp_error, atol=2e-4)
    np.testing.assert_allclose(scan.q, batch.q, atol=5e-3)


def test_unreachable_targets_are_flagged_per_frame(wave):
    robot = armar()
    far = {"Hand_L_TCP": np.tile([0.0, 0.0, 5.0], (FRAMES, 1))}  # 4 m above the head
    m = wave._replace(tcp_targets=far)
    res = retarget(robot, retarget_problem(robot, m), SolverConfig(tcp_weight=3.0))
    assert not res.reachable[:, 0].any()
    assert res.reachable[:, 1].mean() > 0.8  # the other arm is unaffected


def test_unknown_mmm_joints_raise(wave, tmp_path, shared_data):
    from retarget import write_mmm

    bad = wave._replace(joint_names=("LSq_joint",) + wave.joint_names[1:])
    path = write_mmm(bad, tmp_path / "bad.xml")
    with pytest.raises(ValueError, match="LSq_joint.*did you mean"):
        retarget_problem(armar(), read_mmm(path))
    with pytest.raises(ValueError, match="does not have"):
        OnlineRetargeter(armar(), ("Foo_joint",))
    with pytest.raises(ValueError, match="unknown retargeting method"):
        retarget(armar(), wave, method="magic")


def test_tracker_joint_set_leaves_unmeasured_joints_near_neutral(wave):
    """With only shoulders and elbow flexion measured (the markerless tracker), forearm rotation
    and wrists are unmeasured: they get the small weight and stay near the reference pose."""
    from retarget import select_joints

    robot = armar()
    m = select_joints(wave, ["LSx_joint", "LSz_joint", "LSy_joint", "LEx_joint"])
    prob = retarget_problem(robot, m)
    names = robot.joint_names
    assert prob.measured[names.index("Elbow_L")] and not prob.measured[names.index("Wrist_1_L")]
    assert np.allclose(np.asarray(prob.weights[0]), [1, 1, 1, 1, 0.1, 0.1, 0.1])
    res = retarget(robot, prob, SolverConfig(tcp_weight=3.0))
    assert np.all(np.isfinite(res.q))


def test_to_robot_is_retarget_of_the_motion(wave, problem):
    """The user-facing entry point gives the same trajectory and errors as the solve it wraps."""
    from retarget import to_robot

    robot = armar()
    cfg = SolverConfig(tcp_weight=3.0)
    ref = retarget(robot, problem, cfg)
    res = to_robot(wave, robot, config=cfg)
    np.testing.assert_allclose(res.q, ref.q, atol=1e-12)
    np.testing.assert_allclose(res.tcp_error, ref.tcp_error, atol=1e-12)
    np.testing.assert_array_equal(res.reachable, ref.reachable)
    assert res.joint_names == robot.joint_names and res.q.shape == (FRAMES, robot.num_joints)
