"""The shipped ARMAR-IIIb model vs its Simox source, pytorch-kinematics, finite differences."""

import importlib.util
import math
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kinematics as k
from kinematics._armar3 import (
    ARMAR3B_URDF,
    CAMERA_FRAMES,
    HEAD_JOINTS,
    LEFT_ARM_JOINTS,
    RIGHT_ARM_JOINTS,
    SIMOX_CAMERA_FRAMES,
    TORSO_JOINTS,
    Armar3b,
    armar3b,
)
from kinematics._simox import tree_from_simox
from tests.helpers import pk_chain_float64, pk_fk_all

FK = jax.jit(k.forward_kinematics)
POSES = jax.jit(k.frame_poses, static_argnums=2)
JAC = jax.jit(k.jacobian, static_argnums=2)


@pytest.fixture(scope="module")
def robot():
    return armar3b()


def random_q(tree, n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(np.asarray(tree.lower), np.asarray(tree.upper), size=(n, tree.num_joints))


def _load_generator():
    path = ARMAR3B_URDF.parents[2] / "tools" / "generate_models.py"
    spec = importlib.util.spec_from_file_location("generate_models", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ----------------------------------------------------------------------------- without shared data


def test_structure_and_groups(robot):
    t = robot.tree
    assert isinstance(robot, Armar3b) and robot.num_joints == 24 and t.num_frames == 57
    sizes = {g: len(robot.group(g)) for g in ("torso", "head", "left_arm", "right_arm")}
    assert sizes == {"torso": 3, "head": 7, "left_arm": 7, "right_arm": 7}
    assert sorted(robot.torso + robot.head + robot.left_arm + robot.right_arm) == list(range(24))
    for g, names in (
        ("torso", TORSO_JOINTS),
        ("head", HEAD_JOINTS),
        ("left_arm", LEFT_ARM_JOINTS),
        ("right_arm", RIGHT_ARM_JOINTS),
    ):
        assert tuple(t.joint_names[i] for i in robot.group(g)) == names
    assert all(t.joint_types[t.joint_frame(j)] == "revolute" for j in range(24))
    for f in (*CAMERA_FRAMES, *robot.tcp_frames, robot.base_frame):
        t.frame_index(f)
    assert armar3b() is robot  # cached
    with pytest.raises(ValueError, match="unknown ARMAR-IIIb joint group 'legs'"):
        robot.group("legs")
    r32 = armar3b(dtype=jnp.float32)
    assert r32.tree.origins.dtype == jnp.float32 and r32.num_joints == 24


def test_shipped_file_header():
    text = ARMAR3B_URDF.read_text()
    head = text[: text.index("<robot")]
    for fact in (
        "Simox",
        "LGPL-2.1",
        "2f26867286fa62987e004433d4d0c97ab1200cfe",
        "softbankrobotics-research/Simox",
        "ArmarIII.xml",
    ):
        assert fact in head, fact


def test_fk_matches_pytorch_kinematics_on_the_shipped_urdf(robot, monkeypatch):
    """The must-show: ARMAR-IIIb (all 57 frames) vs pytorch-kinematics, 1000 configurations."""
    t = robot.tree
    chain = pk_chain_float64(ARMAR3B_URDF.read_text(), monkeypatch)
    assert chain.get_joint_parameter_names() == list(t.joint_names)
    q = random_q(t, 1000, seed=1)
    ours = np.asarray(FK(t, q))
    ref = pk_fk_all(chain, t.frame_names, q)
    err = np.abs(ours - ref)
    assert err[..., :3, 3].max() <= 1e-9  # metres
    assert err[..., :3, :3].max() <= 1e-9  # rotation entries (rad-scale)


def test_zero_pose_tcp_in_platform_frame(robot):
    """SOURCE.md: zero-pose TCP R in the Platform frame at (0.3195, 0.513, 1.0775) m."""
    p = np.asarray(
        POSES(robot.tree, robot.tree.zero_configuration(), ("Platform", "TCP_R", "TCP_L"))
    )
    right = np.linalg.inv(p[0]) @ p[1]
    np.testing.assert_array_equal(np.round(right[:3, 3], 4), [0.3195, 0.513, 1.0775])
    left = np.linalg.inv(p[0]) @ p[2]
    np.testing.assert_allclose(left[:3, 3], right[:3, 3] * [-1, 1, 1], atol=1e-12)  # mirror image
    np.testing.assert_allclose(p[0], np.eye(4), atol=1e-15)  # root = platform (yaw frozen at 0)
    np.testing.assert_allclose(robot.tcp_poses(np.zeros(24)), p[[2, 1]], atol=1e-15)


def _log_so3(r):
    """Rotation vectors of rotation matrices (..., 3, 3), NumPy (angles well below pi here)."""
    c = np.clip((np.trace(r, axis1=-2, axis2=-1) - 1) / 2, -1, 1)
    angle = np.arccos(c)
    w = np.stack(
        [r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1
    )
    scale = np.where(angle < 1e-12, 0.5, angle / (2 * np.sin(np.maximum(angle, 1e-12))))
    return w * scale[..., None]


def test_tcp_jacobian_matches_finite_differences(robot):
    """Geometric Jacobian of both TCPs vs central differences of positions and rotations."""
    t = robot.tree
    qs = random_q(t, 4, seed=2)
    h = 1e-6
    steps = np.concatenate([np.eye(24), -np.eye(24)]) * h  # (48, 24)
    pert = (qs[:, None, :] + steps[None]).reshape(-1, 24)
    for side, frame in enumerate(robot.tcp_frames):
        jac = np.asarray(JAC(t, qs, frame))  # (4, 6, 24)
        p0 = np.asarray(POSES(t, qs, robot.tcp_frames))[:, side]
        p = np.asarray(POSES(t, pert, robot.tcp_frames))[:, side].reshape(4, 48, 4, 4)
        d_pos = (p[:, :24, :3, 3] - p[:, 24:, :3, 3]) / (2 * h)  # (4, 24, 3)
        rel_plus = p[:, :24, :3, :3] @ np.swapaxes(p0[:, None, :3, :3], -1, -2)
        rel_minus = p[:, 24:, :3, :3] @ np.swapaxes(p0[:, None, :3, :3], -1, -2)
        d_rot = (_log_so3(rel_plus) - _log_so3(rel_minus)) / (2 * h)
        np.testing.assert_allclose(jac[:, :3], np.swapaxes(d_pos, -1, -2), atol=1e-8)
        np.testing.assert_allclose(jac[:, 3:], np.swapaxes(d_rot, -1, -2), atol=1e-8)
        arm = robot.left_arm if side == 0 else robot.right_arm
        other = robot.right_arm if side == 0 else robot.left_arm
        assert np.abs(jac[..., list(other) + list(robot.head)]).max() == 0.0
        assert np.all(np.abs(jac[..., list(arm) + list(robot.torso)]).max(axis=(0, 1)) > 1e-3)


def test_camera_frames(robot):
    t = robot.tree
    n = 200
    qs = random_q(t, n, seed=5)
    qs[0] = 0.0  # the zero pose
    qs[1:100, [t.joint_index("Eye_Left"), t.joint_index("Eye_Right")]] = 0.0  # zero pans
    qs[100], qs[101] = 0.0, 0.0
    qs[100, t.joint_index("Eye_Left")], qs[101, t.joint_index("Eye_Left")] = -0.5, 0.3
    frames = (*SIMOX_CAMERA_FRAMES, *CAMERA_FRAMES, "Eye_Left")
    p = np.asarray(POSES(t, qs, frames))
    cams = np.asarray(robot.camera_poses(qs))
    np.testing.assert_allclose(cams, p[:, 2:4], atol=0)
    r = cams[..., :3, :3]
    np.testing.assert_allclose(
        r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=1e-14
    )
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-14)
    # OpenCV axes at the zero pose: x to the robot's right (+x), y down (-z), z forward (+y);
    # position in closed form from the Simox translations (mm): x = -+46.5,
    # y = 158 - 35 + 100 + 20, z = 890 + 485 + 118 + 120 + 54.5
    c0 = cams[0]
    np.testing.assert_allclose(c0[0, :3, :3], [[1, 0, 0], [0, 0, 1], [0, -1, 0]], atol=1e-15)
    np.testing.assert_allclose(
        c0[:, :3, 3], [[-0.0465, 0.243, 1.6675], [0.0465, 0.243, 1.6675]], atol=1e-15
    )
    # the cameras sit 20 mm ahead of the pan axes, which are 93 mm apart: with zero pans the right
    # camera is at (+93 mm, 0, 0) in the left camera frame, whatever the neck, tilt and torso
    rel = np.linalg.inv(cams[:100, 0]) @ cams[:100, 1]
    np.testing.assert_allclose(rel[:, :3, 3], np.broadcast_to([0.093, 0, 0], (100, 3)), atol=1e-14)
    np.testing.assert_allclose(rel[:, :3, :3], np.broadcast_to(np.eye(3), (100, 3, 3)), atol=1e-14)
    baseline = np.linalg.norm(cams[:, 1, :3, 3] - cams[:, 0, :3, 3], axis=-1)
    assert np.all((baseline > 0.07) & (baseline < 0.12))  # ARMAR-III's eyes are ~9 cm apart
    # the camera frames are Simox's eye camera frames rotated by Rz(+90 deg) about the optical axis
    rz90 = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    np.testing.assert_allclose(p[:, 2:4], p[:, :2] @ rz90, atol=1e-15)
    # an eye pan turns its camera about the eye's pan axis (world -z at the zero pose, through
    # the eye centre 20 mm behind the camera): a positive left pan looks to the robot's right
    eye = p[0, 4]
    np.testing.assert_allclose(eye[:3, 2], [0, 0, -1], atol=1e-15)
    for row, a in ((100, -0.5), (101, 0.3)):
        cam = cams[row, 0]
        rot = np.asarray(k.rotation_about_axis(eye[:3, 2], a))
        np.testing.assert_allclose(cam[:3, :3], rot @ c0[0, :3, :3], atol=1e-15)
        np.testing.assert_allclose(
            cam[:3, 3], eye[:3, 3] + rot @ (c0[0, :3, 3] - eye[:3, 3]), atol=1e-15
        )
        assert np.sign(cam[0, 2]) == np.sign(a)


def test_jit_and_vmap_of_model_methods(robot):
    qs = random_q(robot.tree, 6, seed=7)
    batched = robot.tcp_poses(qs)
    one = jax.vmap(robot.tcp_poses)(qs)
    np.testing.assert_allclose(one, batched, atol=1e-15)
    jitted = jax.jit(lambda m, x: m.tcp_poses(x))(robot, qs)
    np.testing.assert_allclose(jitted, batched, atol=1e-15)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 24\)"):
        robot.tcp_poses(np.zeros(7))


# ------------------------------------------------------------------------ against the source data


def test_matches_simox_parse(shared_data, robot):
    """Shipped URDF (read at run time) == tree_from_simox of the Simox files, 1000 configs."""
    full = tree_from_simox(shared_data / "armar3", sanitize_names=True)
    t = robot.tree
    q = random_q(t, 1000, seed=11)
    qf = np.zeros((1000, full.num_joints))  # dropped and frozen joints at 0
    qf[:, [full.joint_index(n) for n in t.joint_names]] = q
    names = [f for f in t.frame_names if f not in CAMERA_FRAMES]
    ours = np.asarray(FK(t, q))[:, [t.frame_index(f) for f in names]]
    ref = np.asarray(FK(full, qf))[:, [full.frame_index(f) for f in names]]
    assert np.abs(ours - ref).max() <= 1e-9
    # limits and velocities were carried over exactly
    for j, n in enumerate(t.joint_names):
        i = full.joint_index(n)
        ours_lim = [float(t.lower[j]), float(t.upper[j]), float(t.velocity_limits[j])]
        assert ours_lim == [
            float(full.lower[i]),
            float(full.upper[i]),
            float(full.velocity_limits[i]),
        ]


def test_limits_in_degrees_from_the_xml(shared_data, robot):
    """Joint limits of the 24 joints against the degrees written in the Simox files."""
    text = "".join(
        (shared_data / "armar3" / f).read_text()
        for f in (
            "ArmarIII.xml",
            "ArmarIII-Head.xml",
            "ArmarIII-LeftArm.xml",
            "ArmarIII-RightArm.xml",
        )
    )
    for j, name in enumerate(robot.tree.joint_names):
        node = re.search(
            r'<RobotNode name="{}">(.*?)</RobotNode>'.format(name.replace("_", "[ _]")),
            text,
            re.S,
        )
        lim = re.search(r'<Limits unit="degree" lo="([-\d.]+)" hi="([-\d.]+)"/>', node.group(1))
        lo, hi = (float(v) * math.pi / 180 for v in lim.groups())
        assert (
            abs(float(robot.tree.lower[j]) - lo) < 1e-15
            and abs(float(robot.tree.upper[j]) - hi) < 1e-15
        ), name


def _restore_right_angles(urdf_text):
    """The reference URDF writes rpy with 9 decimals; all ArmarIII angles are multiples of 15 deg:
    restore each value within 1e-9 of k * 15 deg to the exact multiple."""

    def fix(m):
        out = []
        for v in m.group(1).split():
            x, step = float(v), math.pi / 12
            n = round(x / step)
            out.append(repr(n * step) if abs(x - n * step) < 1e-9 else v)
        return 'rpy="' + " ".join(out) + '"'

    return re.sub(r'rpy="([^"]*)"', fix, urdf_text)


def test_matches_pytorch_kinematics_on_the_reference_urdf(shared_data, robot, monkeypatch):
    """Shipped model vs pytorch-kinematics FK of reference_ArmarIII_kinematics.urdf.

    pytorch-kinematics rounds rpy through float32 (~1.8e-7 m), so the chain is built with the
    float64 ``_convert_transform`` of tests/helpers.py. The reference file itself writes rpy with
    9 decimals (errors up to ~1.5e-9 m here): compared as is within 3e-9, and at 1e-9 after its
    angles are restored to the exact multiples of 15 deg. The eye camera frames are not compared:
    the reference dropped their Simox transform (see test_simox).
    """
    t = robot.tree
    raw = (shared_data / "armar3" / "reference_ArmarIII_kinematics.urdf").read_text()
    q = random_q(t, 1000, seed=12)
    names = [f for f in t.frame_names if f not in (*CAMERA_FRAMES, *SIMOX_CAMERA_FRAMES)]
    ours = np.asarray(FK(t, q))[:, [t.frame_index(f) for f in names]]
    for text, tol in ((_restore_right_angles(raw), 1e-9), (raw, 3e-9)):
        chain = pk_chain_float64(text, monkeypatch)
        pk_joints = chain.get_joint_parameter_names()
        qr = np.zeros((1000, len(pk_joints)))
        for j, n in enumerate(pk_joints):
            if n in t.joint_names:
                qr[:, j] = q[:, t.joint_index(n)]
        err = np.abs(ours - pk_fk_all(chain, names, qr)).max()
        assert err <= tol, (tol, err)


def test_generator_reproduces_the_shipped_file(shared_data):
    gen = _load_generator()
    assert gen.armar3b_urdf(shared_data) == ARMAR3B_URDF.read_text()
