"""tree_from_mjcf against MuJoCo's own kinematics (mj_kinematics) and Jacobians (mj_jacBody).

The reference is the compiled MjModel run through MuJoCo's C kinematics: body poses xpos/xmat/xquat,
site poses site_xpos/site_xmat. Tests that need MuJoCo skip when it is not installed.
"""

import math
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from kinematics import forward_kinematics, jacobian, matrix_to_quaternion
from kinematics._mjcf import tree_from_mjcf


# Hinge and slide joints, default classes, degrees (the MJCF default), every orientation form
# (euler, quat, axisangle, xyaxes, zaxis), hinges with anchors off the body origin, joint refs,
# a body with three joints, limited and unlimited joints, sites, a branch and an unnamed body.
ARM_XML = """
<mujoco model="testbot">
  <compiler angle="degree" autolimits="true"/>
  <default>
    <joint axis="0 1 0"/>
    <geom size="0.02" mass="0.1"/>
    <default class="slider"><joint type="slide" axis="1 0 0"/></default>
  </default>
  <worldbody>
    <body name="base" pos="0.1 -0.2 0.3" euler="10 20 30">
      <geom/>
      <site name="base_site" pos="0 0 0.1" euler="0 90 0"/>
      <body name="link1" pos="0 0 0.2" quat="0.9 0.1 -0.2 0.3">
        <joint name="hinge1" range="-90 120"/>
        <geom/>
        <body name="link2" pos="0.3 0 0" axisangle="1 1 0 45">
          <joint name="hinge_off" pos="0.05 -0.02 0.1" axis="0 0 1" ref="15"/>
          <geom/>
          <body name="slider_body" pos="0.1 0.2 0" xyaxes="0 1 0 -1 0 0">
            <joint name="slide1" class="slider" range="-0.1 0.25" ref="0.05"/>
            <geom/>
            <body name="wrist" pos="0 0 0.15" zaxis="1 1 1">
              <joint name="wrist_a" axis="1 0 0" pos="0 0.03 0" range="-45 45"/>
              <joint name="wrist_b" axis="0 1 1" pos="0.02 0 0" ref="-20"/>
              <joint name="wrist_c" type="slide" axis="0 0 1" pos="0.5 0.5 0.5"/>
              <geom/>
              <site name="tool" pos="0 0 0.05" quat="0 1 0 0"/>
            </body>
          </body>
        </body>
      </body>
      <body name="branch" pos="-0.1 0 0" euler="0 0 -45">
        <joint name="branch_hinge" axis="1 0 0" range="-30 30"/>
        <geom/>
        <body pos="0 0.1 0">
          <geom/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

FREE_XML = """
<mujoco model="floating">
  <worldbody>
    <body name="torso" pos="0 0 1" quat="0.8 0 0.6 0">
      <freejoint name="root"/>
      <geom size="0.1"/>
      <body name="arm" pos="0.2 0 0">
        <joint name="shoulder" axis="0 1 0" pos="-0.05 0 0"/>
        <geom size="0.05"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

BALL_XML = """
<mujoco>
  <worldbody>
    <body name="upper">
      <joint name="hip" type="hinge"/>
      <geom size="0.1"/>
      <body name="lower" pos="0 0 -0.4">
        <joint name="knee_ball" type="ball"/>
        <geom size="0.1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture
def mujoco():
    return pytest.importorskip("mujoco")


def _random_q(mj, m, tree, n, seed=0):
    """Uniform samples within the limits; unlimited hinges in [-2pi, 2pi], slides in [-0.5, 0.5]."""
    rng = np.random.default_rng(seed)
    q = np.empty((n, tree.num_joints))
    for i, name in enumerate(tree.joint_names):
        j = mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, name)
        if m.jnt_limited[j]:
            lo, hi = m.jnt_range[j]
        elif int(m.jnt_type[j]) == int(mj.mjtJoint.mjJNT_HINGE):
            lo, hi = -2 * math.pi, 2 * math.pi
        else:
            lo, hi = -0.5, 0.5
        q[:, i] = rng.uniform(lo, hi, n)
    return q


def _mujoco_poses(mj, m, tree, qs, qpos_base=None):
    """Body and site world poses from mj_kinematics for each configuration (q in tree order)."""
    d = mj.MjData(m)
    adr = [int(m.jnt_qposadr[mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, n)]) for n in tree.joint_names]
    xpos, xmat, xquat, spos, smat = [], [], [], [], []
    for q in qs:
        d.qpos[:] = m.qpos0 if qpos_base is None else qpos_base
        d.qpos[adr] = q
        mj.mj_kinematics(m, d)
        xpos.append(d.xpos.copy())
        xmat.append(d.xmat.reshape(-1, 3, 3).copy())
        xquat.append(d.xquat.copy())
        spos.append(d.site_xpos.copy())
        smat.append(d.site_xmat.reshape(-1, 3, 3).copy())
    return tuple(np.array(a) for a in (xpos, xmat, xquat, spos, smat))


def _names(mj, m, obj, count):
    return [mj.mj_id2name(m, obj, i) for i in range(count)]


def test_fk_matches_mj_kinematics(mujoco):
    tree = tree_from_mjcf(ARM_XML)
    m = mujoco.MjModel.from_xml_string(ARM_XML)
    assert tree.name == "testbot"
    # q is MuJoCo's qpos, joints in MuJoCo's joint order
    assert list(tree.joint_names) == _names(mujoco, m, mujoco.mjtObj.mjOBJ_JOINT, m.njnt)
    assert tree.joint_types.count("revolute") == 5 and tree.joint_types.count("prismatic") == 2
    qs = _random_q(mujoco, m, tree, 1000)
    xpos, xmat, xquat, spos, smat = _mujoco_poses(mujoco, m, tree, qs)
    poses = np.asarray(forward_kinematics(tree, jnp.asarray(qs)))
    bodies = [tree.frame_index(n) for n in ["world", "base", "link1", "link2", "slider_body",
                                            "wrist", "branch", "body7"]]  # fmt: skip
    body_names = _names(mujoco, m, mujoco.mjtObj.mjOBJ_BODY, m.nbody)
    assert body_names == [tree.frame_names[b] for b in bodies[:7]] + [None]  # body 7 is unnamed
    np.testing.assert_allclose(poses[:, bodies][..., :3, 3], xpos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(poses[:, bodies][..., :3, :3], xmat, rtol=0, atol=1e-9)
    quat = np.asarray(matrix_to_quaternion(jnp.asarray(poses[:, bodies][..., :3, :3])))
    np.testing.assert_allclose(np.abs(np.sum(quat * xquat, -1)), 1.0, rtol=0, atol=1e-9)
    sites = [tree.frame_index("base_site"), tree.frame_index("tool")]
    np.testing.assert_allclose(poses[:, sites][..., :3, 3], spos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(poses[:, sites][..., :3, :3], smat, rtol=0, atol=1e-9)
    # the off-anchor hinges and the three-joint body produce intermediate frames
    assert tree.parents[tree.frame_index("link2")] == tree.frame_index("link2/hinge_off")
    # (the last joint of wrist is a slide, so it moves the body frame itself)
    wrist = tree.frame_index("wrist")
    assert tree.ancestors(wrist)[-3:] == (
        tree.frame_index("wrist/wrist_a"),
        tree.frame_index("wrist/wrist_b"),
        wrist,
    )
    assert tree.joint_names[tree.frame_joints[wrist]] == "wrist_c"


def test_jit_vmap_and_float32(mujoco):
    tree = tree_from_mjcf(ARM_XML)
    m = mujoco.MjModel.from_xml_string(ARM_XML)
    qs = jnp.asarray(_random_q(mujoco, m, tree, 64, seed=1))
    ref = forward_kinematics(tree, qs)
    jitted = jax.jit(lambda t, q: forward_kinematics(t, q))(tree, qs)
    mapped = jax.vmap(lambda q: forward_kinematics(tree, q))(qs)
    np.testing.assert_allclose(jitted, ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mapped, ref, rtol=0, atol=1e-12)
    tree32 = tree_from_mjcf(ARM_XML, dtype=jnp.float32)
    assert tree32.origins.dtype == jnp.float32
    out32 = forward_kinematics(tree32, qs.astype(jnp.float32))
    np.testing.assert_allclose(out32, ref, rtol=0, atol=1e-5)


def test_jacobian_matches_mj_jac_body(mujoco):
    tree = tree_from_mjcf(ARM_XML)
    m = mujoco.MjModel.from_xml_string(ARM_XML)
    d = mujoco.MjData(m)
    assert m.nv == tree.num_joints  # hinge/slide only: one dof per joint, same order
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for q in _random_q(mujoco, m, tree, 20, seed=2):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        for body in ("tool", "wrist", "link2", "body7"):
            jac = np.asarray(jacobian(tree, jnp.asarray(q), body))
            if body == "tool":
                mujoco.mj_jacSite(
                    m, d, jacp, jacr, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, body)
                )
            else:  # body7 is unnamed: its id is 7
                b = 7 if body == "body7" else mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body)
                mujoco.mj_jacBody(m, d, jacp, jacr, b)
            assert np.abs(jacp).max() > 0.01
            np.testing.assert_allclose(jac[:3], jacp, rtol=0, atol=1e-9)
            np.testing.assert_allclose(jac[3:], jacr, rtol=0, atol=1e-9)


def test_limits_in_si_units(mujoco):
    tree = tree_from_mjcf(ARM_XML)
    lim = {n: (float(lo), float(hi)) for n, lo, hi in zip(tree.joint_names, tree.lower, tree.upper)}
    deg = math.pi / 180
    assert lim["hinge1"] == pytest.approx((-90 * deg, 120 * deg), abs=1e-15)
    assert lim["slide1"] == pytest.approx((-0.1, 0.25), abs=1e-15)
    assert lim["wrist_a"] == pytest.approx((-45 * deg, 45 * deg), abs=1e-15)
    assert lim["branch_hinge"] == pytest.approx((-30 * deg, 30 * deg), abs=1e-15)
    for unlimited in ("hinge_off", "wrist_b", "wrist_c"):
        assert lim[unlimited] == (-math.inf, math.inf)
    assert bool(jnp.all(jnp.isinf(tree.velocity_limits)))


def test_path_and_string_agree_and_sites_optional(mujoco, tmp_path):
    path = tmp_path / "arm.xml"
    path.write_text(ARM_XML)
    a = tree_from_mjcf(ARM_XML)
    for source in (path, str(path)):
        b = tree_from_mjcf(source)
        assert b.frame_names == a.frame_names and b.parents == a.parents
        np.testing.assert_array_equal(b.origins, a.origins)
    c = tree_from_mjcf(path, sites=False)
    assert "tool" not in c.frame_names and "base_site" not in c.frame_names
    assert c.num_frames == a.num_frames - 2
    q = jnp.linspace(-0.3, 0.4, a.num_joints)
    keep = [a.frame_index(n) for n in c.frame_names]
    np.testing.assert_allclose(
        forward_kinematics(c, q), forward_kinematics(a, q)[np.array(keep)], atol=1e-15
    )


def test_free_joint_rejected_or_fixed(mujoco):
    with pytest.raises(ValueError, match=r"'root'.*'torso'.*free joint.*free_joint='fixed'"):
        tree_from_mjcf(FREE_XML)
    tree = tree_from_mjcf(FREE_XML, free_joint="fixed")
    assert tree.joint_names == ("shoulder",)
    m = mujoco.MjModel.from_xml_string(FREE_XML)
    qs = _random_q(mujoco, m, tree, 50, seed=3)
    xpos, xmat, *_ = _mujoco_poses(mujoco, m, tree, qs)  # free joint at qpos0 = default pose
    poses = np.asarray(forward_kinematics(tree, jnp.asarray(qs)))
    idx = [tree.frame_index(n) for n in ("world", "torso", "arm")]
    np.testing.assert_allclose(poses[:, idx][..., :3, 3], xpos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(poses[:, idx][..., :3, :3], xmat, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="free_joint must be"):
        tree_from_mjcf(FREE_XML, free_joint="floating")


def test_ball_joint_rejected(mujoco):
    with pytest.raises(ValueError, match=r"joint 'knee_ball' in body 'lower' is a ball joint"):
        tree_from_mjcf(BALL_XML)


def test_bad_input(mujoco, tmp_path):
    missing = tmp_path / "nope.xml"
    with pytest.raises(FileNotFoundError, match="nope.xml"):
        tree_from_mjcf(missing)
    with pytest.raises(FileNotFoundError, match="nope.xml"):
        tree_from_mjcf(str(missing))
    with pytest.raises(ValueError, match="empty"):
        tree_from_mjcf("   ")
    with pytest.raises(ValueError, match=r"<MJCF string>: MuJoCo could not load"):
        tree_from_mjcf("<mujoco><worldbody><body></worldbody></mujoco>")
    bad = tmp_path / "bad.xml"
    bad.write_text(
        "<mujoco><worldbody><body><joint type='hinge' range='1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(ValueError, match="bad.xml: MuJoCo could not load"):
        tree_from_mjcf(bad)
    assert bad.read_text().startswith("<mujoco>")  # never touches the user's file


def test_missing_mujoco_gives_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # makes `import mujoco` raise ImportError
    with pytest.raises(ImportError, match=r"pip install 'jaxmocap\[mjcf\]'"):
        tree_from_mjcf(ARM_XML)
