"""Simox XML reader and URDF writer: closed forms, pytorch-kinematics, the ArmarIII data, errors."""

import math
import re
import xml.etree.ElementTree as ET

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kinematics as k
from kinematics._simox import find_simox_robot_file, tree_from_simox
from kinematics._urdf_writer import (
    add_fixed_frame,
    fix_joints,
    matrix_to_rpy,
    remove_frames,
    rename_frames,
    subtree,
    tree_to_urdf,
)
from tests.helpers import pk_chain_float64, pk_fk_all

# ----------------------------------------------------------------------------- independent NumPy


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def tr(x, y, z):
    m = np.eye(4)
    m[:3, 3] = [x, y, z]
    return m


def rot(axis, a):
    """Rotation about a unit axis as 4x4, via the matrix exponential of the cross matrix."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    m = np.eye(4)
    m[:3, :3] = np.eye(3) + math.sin(a) * kx + (1 - math.cos(a)) * kx @ kx
    return m


def dh(a, d, theta, alpha):
    """Simox DHParameter::transformation(): Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    return rz(theta) @ tr(0, 0, d) @ tr(a, 0, 0) @ rx(alpha)


def quat(x, y, z, w):
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    m = np.eye(4)
    m[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    return m


DEG = math.pi / 180
FK = jax.jit(k.forward_kinematics)  # eager FK of an unrolled tree dispatches thousands of tiny ops
POSES = jax.jit(k.frame_poses, static_argnums=2)
M4 = rx(0.3) @ rz(-0.7) @ tr(0.1, 0.2, 0.3)  # the arm base matrix, written out at full precision
Q_ELBOW = (0.1, -0.2, 0.3, 0.9)

MAIN_XML = """<?xml version="1.0" encoding="UTF-8" ?>
<Robot Type="TestBot" RootNode="Base">
  <RobotNode name="Base">
    <Child name="Link 1"/>
  </RobotNode>
  <RobotNode name="Link 1">
    <Transform>
      <DH a="10" d="20" theta="30" alpha="-90" unitsangle="degree" unitslength="mm"/>
      <Translation x="1" y="2" z="3" units="mm"/>
    </Transform>
    <Joint type="revolute">
      <Axis x="0" y="2" z="0"/>
      <Limits unit="degree" lo="-90" hi="45"/>
      <MaxVelocity value="90" unit="degree"/>
    </Joint>
    <Physics><Mass value="1" units="kg"/></Physics>
    <Child name="Slider"/>
    <ChildFromRobot><File importEEF="true">parts/arm.xml</File></ChildFromRobot>
  </RobotNode>
  <RobotNode name="Slider">
    <Transform>
      <rollpitchyaw roll="10" pitch="20" yaw="30" units="degree"/>
    </Transform>
    <Joint type="prismatic" offset="5">
      <TranslationDirection x="0" y="0" z="-1"/>
      <Limits unit="m" lo="0" hi="0.25"/>
      <MaxVelocity value="100" unitsLength="mm"/>
    </Joint>
  </RobotNode>
</Robot>
"""

ARM_XML = """<?xml version="1.0" encoding="UTF-8" ?>
<Robot Type="Arm" RootNode="Arm Base">
  <RobotNode name="Arm Base">
    <Transform>
      <Matrix4x4 units="m">
{rows}
      </Matrix4x4>
    </Transform>
    <Child name="Elbow"/>
  </RobotNode>
  <RobotNode name="Elbow">
    <Transform>
      <DH theta="0.5" d="0.1" a="0.2" alpha="0.25" units="radian" unitsLength="m"/>
      <Quaternion x="{q[0]}" y="{q[1]}" z="{q[2]}" w="{q[3]}"/>
    </Transform>
    <Joint type="revolute" offset="0.1">
      <Limits unit="radian" lo="-1" hi="1"/>
    </Joint>
    <Child name="Tool"/>
  </RobotNode>
  <RobotNode name="Tool">
    <TRANSFORM><translation X="0" Y="0" Z="50"/></TRANSFORM>
    <Sensor type="position" name="Marker">
      <Transform><Translation x="10" y="0" z="0" units="mm"/></Transform>
    </Sensor>
    <Child name="Wheel"/>
  </RobotNode>
  <RobotNode name="Wheel">
    <Transform><RollPitchYaw roll="0.2" pitch="90" yaw="-40" unitsAngle="degree"/></Transform>
    <Joint type="revolute">
      <Axis x="1" y="0" z="0"/>
      <Limits unit="degree" lo="-180" hi="180" limitless="true"/>
    </Joint>
  </RobotNode>
</Robot>
""".format(
    rows="\n".join(
        f"        <row{i + 1} "
        + " ".join(f'c{j + 1}="{float(M4[i, j])!r}"' for j in range(4))
        + "/>"
        for i in range(4)
    ),
    q=Q_ELBOW,
)


@pytest.fixture
def robot_dir(tmp_path):
    (tmp_path / "parts").mkdir()
    (tmp_path / "TestBot.xml").write_text(MAIN_XML)
    (tmp_path / "parts" / "arm.xml").write_text(ARM_XML)
    return tmp_path


def expected_poses(q):
    """Simox semantics written out by hand for the test robot: name -> 4x4 world pose."""
    q1, q2, q3, q4 = q
    p = {"Base": np.eye(4)}
    p["Link 1"] = dh(0.01, 0.02, 30 * DEG, -90 * DEG) @ tr(0.001, 0.002, 0.003) @ rot([0, 1, 0], q1)
    p["Slider"] = p["Link 1"] @ rz(30 * DEG) @ ry(20 * DEG) @ rx(10 * DEG) @ tr(0, 0, -(q2 + 0.005))
    p["Arm Base"] = p["Link 1"] @ M4
    p["Elbow"] = p["Arm Base"] @ dh(0.2, 0.1, 0.5, 0.25) @ quat(*Q_ELBOW) @ rz(q3 + 0.1)
    p["Tool"] = p["Elbow"] @ tr(0, 0, 0.05)
    p["Marker"] = p["Tool"] @ tr(0.01, 0, 0)
    p["Wheel"] = p["Tool"] @ rz(-40 * DEG) @ ry(90 * DEG) @ rx(0.2 * DEG) @ rot([1, 0, 0], q4)
    return p


def random_q(tree, n, seed=0):
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(tree.lower), tree.lower, -np.pi)
    hi = np.where(np.isfinite(tree.upper), tree.upper, np.pi)
    return rng.uniform(lo, hi, size=(n, tree.num_joints))


# ----------------------------------------------------------------------------- reader, closed form


def test_structure_units_and_limits(robot_dir):
    t = tree_from_simox(robot_dir / "TestBot.xml", include_sensors=True)
    assert t.name == "TestBot"
    assert t.frame_names == (
        "Base",
        "Link 1",
        "Slider",
        "Arm Base",
        "Elbow",
        "Tool",
        "Marker",
        "Wheel",
    )
    assert t.joint_names == ("Link 1", "Slider", "Elbow", "Wheel")
    assert t.joint_types == (
        "fixed",
        "revolute",
        "prismatic",
        "fixed",
        "revolute",
        "fixed",
        "fixed",
        "revolute",
    )
    np.testing.assert_allclose(t.axes[1], [0, 1, 0])  # <Axis 0 2 0> normalised
    np.testing.assert_allclose(t.axes[2], [0, 0, -1])
    np.testing.assert_allclose(t.axes[4], [0, 0, 1])  # default axis
    np.testing.assert_allclose(t.lower[:3], [-math.pi / 2, 0.0, -1.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(t.upper[:3], [math.pi / 4, 0.25, 1.0], rtol=0, atol=1e-15)
    assert np.isinf(t.lower[3]) and np.isinf(t.upper[3])  # limitless
    np.testing.assert_allclose(t.velocity_limits[:2], [math.pi / 2, 0.1], rtol=1e-15)
    assert np.isinf(t.velocity_limits[2])  # no <MaxVelocity>
    assert tree_from_simox(robot_dir).frame_names == t.frame_names[:6] + ("Wheel",)  # folder form
    s = tree_from_simox(robot_dir, sanitize_names=True)
    assert (
        s.frame_names[1] == "Link_1"
        and s.joint_names[0] == "Link_1"
        and "Arm_Base" in s.frame_names
    )


def test_fk_matches_simox_semantics(robot_dir):
    t = tree_from_simox(robot_dir / "TestBot.xml", include_sensors=True)
    qs = random_q(t, 50, seed=1)
    fk = np.asarray(FK(t, qs))
    worst = 0.0
    for q, poses in zip(qs, fk):
        exp = expected_poses(q)
        for i, name in enumerate(t.frame_names):
            worst = max(worst, float(np.abs(poses[i] - exp[name]).max()))
    assert worst < 1e-14
    # vmap of the single-example call gives the batched result
    np.testing.assert_allclose(
        jax.jit(jax.vmap(k.forward_kinematics, (None, 0)))(t, qs), fk, atol=1e-15
    )


def test_right_angles_are_exact(robot_dir):
    """Degrees that are multiples of 90 give exact 0/1 entries (DH alpha=-90 here)."""
    t = tree_from_simox(robot_dir / "TestBot.xml")
    r = np.asarray(t.origins[1, :3, :3])
    exp = rz(30 * DEG)[:3, :3] @ np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0.0]])
    assert np.array_equal(r, exp)


def test_fk_of_written_urdf_matches_pytorch_kinematics(robot_dir, monkeypatch):
    """The second robot of the must-show: Simox -> tree -> URDF -> pytorch-kinematics (float64)."""
    t = tree_from_simox(robot_dir / "TestBot.xml", include_sensors=True, sanitize_names=True)
    urdf = tree_to_urdf(t)
    chain = pk_chain_float64(urdf, monkeypatch)
    assert chain.get_joint_parameter_names() == list(t.joint_names)
    q = random_q(t, 1000, seed=2)
    ours = np.asarray(FK(t, q))
    ref = pk_fk_all(chain, t.frame_names, q)
    assert np.abs(ours - ref).max() <= 1e-9
    # and the URDF read back by kinematics.tree_from_urdf is the same tree
    back = k.tree_from_urdf(urdf)
    assert back.frame_names == t.frame_names and back.joint_names == t.joint_names
    assert back.joint_types == t.joint_types
    np.testing.assert_allclose(back.origins, t.origins, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(back.lower, t.lower)
    np.testing.assert_array_equal(back.upper, t.upper)
    np.testing.assert_array_equal(back.velocity_limits, t.velocity_limits)


# ----------------------------------------------------------------------------- URDF writer


def test_matrix_to_rpy_round_trip_including_gimbal_lock():
    rng = np.random.default_rng(0)
    mats = []
    for _ in range(3000):
        a = rng.normal(size=3)
        mats.append(rot(a, rng.uniform(0, math.pi))[:3, :3])
    for p in (math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-9, -math.pi / 2 + 1e-13):
        for _ in range(200):
            r, y = rng.uniform(-math.pi, math.pi, 2)
            mats.append((rz(y) @ ry(p) @ rx(r))[:3, :3])
    mats += [np.eye(3), rz(math.pi)[:3, :3], rx(math.pi)[:3, :3], ry(math.pi)[:3, :3]]
    worst = 0.0
    for m in mats:
        roll, pitch, yaw = matrix_to_rpy(m)
        assert -math.pi / 2 <= pitch <= math.pi / 2
        worst = max(worst, float(np.abs((rz(yaw) @ ry(pitch) @ rx(roll))[:3, :3] - m).max()))
        # the lead's URDF reader (independent code) reconstructs the same matrix
        worst = max(worst, float(np.abs(k.rpy_to_matrix((roll, pitch, yaw)) - m).max()))
    assert worst < 5e-15
    with pytest.raises(ValueError, match="not a rotation"):
        matrix_to_rpy(np.diag([1.0, 1.0, 1.1]))


def test_written_numbers_are_exact(robot_dir):
    t = tree_from_simox(robot_dir / "TestBot.xml", sanitize_names=True)
    urdf = tree_to_urdf(t, name="bot", comment="made for a test")
    assert urdf.startswith('<?xml version="1.0"?>\n<!--\nmade for a test\n-->\n<robot name="bot">')
    root = ET.fromstring(urdf)
    j = {e.get("name"): e for e in root.iter("joint")}
    xyz = [float(v) for v in j["Arm_Base"].find("origin").get("xyz").split()]
    assert xyz == list(np.asarray(t.origins[3, :3, 3]))  # bit-exact
    lim = j["Slider"].find("limit")
    assert float(lim.get("upper")) == 0.25 and float(lim.get("velocity")) == float(
        t.velocity_limits[1]
    )
    assert j["Wheel"].get("type") == "continuous"
    assert j["Elbow"].find("limit").get("velocity") == "0"  # unknown velocity


def test_writer_errors(robot_dir):
    t = tree_from_simox(robot_dir / "TestBot.xml")
    with pytest.raises(ValueError, match="must not contain '--'"):
        tree_to_urdf(t, comment="a -- b")
    moved_root = k.KinematicTree(
        origins=t.origins.at[0, 0, 3].set(1.0),
        axes=t.axes,
        lower=t.lower,
        upper=t.upper,
        velocity_limits=t.velocity_limits,
        frame_names=t.frame_names,
        parents=t.parents,
        joint_types=t.joint_types,
        frame_joints=t.frame_joints,
        joint_names=t.joint_names,
    )
    with pytest.raises(ValueError, match="root frame 'Base'"):
        tree_to_urdf(moved_root)
    one_sided = k.KinematicTree(
        origins=t.origins,
        axes=t.axes,
        lower=t.lower.at[0].set(-jnp.inf),
        upper=t.upper,
        velocity_limits=t.velocity_limits,
        frame_names=t.frame_names,
        parents=t.parents,
        joint_types=t.joint_types,
        frame_joints=t.frame_joints,
        joint_names=t.joint_names,
    )
    with pytest.raises(ValueError, match="joint 'Link 1' has limits"):
        tree_to_urdf(one_sided)
    sheared = k.KinematicTree(
        origins=t.origins.at[2, 0, 1].add(0.1),
        axes=t.axes,
        lower=t.lower,
        upper=t.upper,
        velocity_limits=t.velocity_limits,
        frame_names=t.frame_names,
        parents=t.parents,
        joint_types=t.joint_types,
        frame_joints=t.frame_joints,
        joint_names=t.joint_names,
    )
    with pytest.raises(ValueError, match="origin of frame 'Slider' is not a rigid transform"):
        tree_to_urdf(sheared)


# ----------------------------------------------------------------------------- tree edits


def test_fix_remove_subtree_add_rename_keep_poses(robot_dir):
    t = tree_from_simox(robot_dir / "TestBot.xml", include_sensors=True)
    q = random_q(t, 20, seed=3)
    q[:, t.joint_index("Elbow")] = 0.3
    full = np.asarray(FK(t, q))

    fixed = fix_joints(t, {"Elbow": 0.3})
    assert fixed.joint_names == ("Link 1", "Slider", "Wheel")
    assert fixed.joint_types[fixed.frame_index("Elbow")] == "fixed"
    qf = q[:, [0, 1, 3]]
    np.testing.assert_allclose(FK(fixed, qf), full, atol=1e-15)

    small = remove_frames(t, ["Tool", "Slider"])
    assert small.frame_names == ("Base", "Link 1", "Arm Base", "Elbow")
    assert small.joint_names == ("Link 1", "Elbow")
    np.testing.assert_allclose(FK(small, q[:, [0, 2]]), full[:, [0, 1, 3, 4]], atol=1e-15)

    sub = subtree(t, "Arm Base")
    assert sub.frame_names == ("Arm Base", "Elbow", "Tool", "Marker", "Wheel")
    rel = np.linalg.inv(full[:, 3:4]) @ full[:, 3:]
    np.testing.assert_allclose(FK(sub, q[:, [2, 3]]), rel, atol=1e-14)

    extra = add_fixed_frame(t, "Flange", "Tool", rz(0.4) @ tr(0, 0, 0.01))
    pose = np.asarray(POSES(extra, q, ("Flange",)))[:, 0]
    np.testing.assert_allclose(pose, full[:, 5] @ rz(0.4) @ tr(0, 0, 0.01), atol=1e-15)

    renamed = rename_frames(t, {"Elbow": "elbow", "Tool": "tool"})
    assert "elbow" in renamed.joint_names and renamed.frame_names[5] == "tool"

    with pytest.raises(ValueError, match="no joint named 'Knee'"):
        fix_joints(t, ["Knee"])
    with pytest.raises(ValueError, match="outside its limits"):
        fix_joints(t, {"Elbow": 2.0})
    with pytest.raises(ValueError, match="cannot remove the root"):
        remove_frames(t, ["Base"])
    with pytest.raises(ValueError, match="moved by a joint"):
        subtree(t, "Elbow")
    with pytest.raises(ValueError, match="exists already"):
        add_fixed_frame(t, "Tool", "Base", np.eye(4))
    with pytest.raises(ValueError, match="not a rigid transform"):
        add_fixed_frame(t, "X", "Base", np.diag([2.0, 1, 1, 1]))


# ----------------------------------------------------------------------------- errors


def _write(tmp_path, text, name="r.xml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _robot(body, root="A"):
    return f'<Robot Type="T" RootNode="{root}">{body}</Robot>'


RA = '<RobotNode name="A">'


@pytest.mark.parametrize(
    "body, match",
    [
        (
            '<RobotNode name="A"><Child name="B"/></RobotNode>',
            r"<Child name='B'> names no RobotNode",
        ),
        ('<RobotNode name="A"/><RobotNode name="A"/>', "defined twice"),
        ('<RobotNode name="B"/>', "RootNode 'A' is not defined"),
        (
            RA + '<Joint type="revolute"><Limits unit="kg" lo="0" hi="1"/></Joint></RobotNode>',
            "units 'kg'; expected degree or radian",
        ),
        (
            RA + '<Joint type="revolute"><Limits lo="0" hi="1"/></Joint></RobotNode>',
            "<Limits> has no unit",
        ),
        (
            RA + '<Joint type="prismatic"><TranslationDirection x="0" y="0" z="1"/>'
            '<Limits unit="degree" lo="0" hi="1"/></Joint></RobotNode>',
            "expected mm or m",
        ),
        (
            RA + '<Transform><Translation x="1" y="0" z="0" units="degree"/></Transform>'
            "</RobotNode>",
            "length unit",
        ),
        (
            RA + '<Transform><DH a="1" units="furlong"/></Transform></RobotNode>',
            "unknown unit 'furlong'",
        ),
        (
            RA + '<Transform><RollPitchYaw roll="1" pitch="0" yaw="0"/></Transform></RobotNode>',
            "no unit attribute",
        ),
        (
            RA + '<Transform><Shear x="1"/></Transform></RobotNode>',
            "unknown element <Shear>",
        ),
        (
            RA + '<Transform><Translation x="1" y="0"/></Transform></RobotNode>',
            "missing the attribute 'z'",
        ),
        (
            RA + '<Transform><Translation x="one" y="0" z="0"/></Transform></RobotNode>',
            "x='one' is not a number",
        ),
        (
            RA + '<Joint type="prismatic"><TranslationDirection x="0" y="0" z="2"/></Joint>'
            "</RobotNode>",
            "not a unit vector",
        ),
        (
            '<RobotNode name="A"><Joint type="prismatic"/></RobotNode>',
            "without <TranslationDirection>",
        ),
        (
            RA + '<Joint type="revolute"><PropagateJointValue name="B"/></Joint></RobotNode>',
            "PropagateJointValue",
        ),
        (
            '<RobotNode name="A"><Joint type="spherical"/></RobotNode>',
            "unsupported joint type 'spherical'",
        ),
        (
            RA + '<Joint type="revolute"><Axis x="0" y="0" z="0"/></Joint></RobotNode>',
            "zero vector",
        ),
        (
            RA + '<Joint type="revolute"><Limits unit="degree" lo="10" hi="-10"/></Joint>'
            "</RobotNode>",
            "lo=.* > hi=",
        ),
        (
            RA + '<Transform><Matrix4x4><row1 c1="2" c2="0" c3="0" c4="0"/></Matrix4x4>'
            "</Transform></RobotNode>",
            "not a rotation",
        ),
        ('<RobotNode name="A"><Wheels/></RobotNode>', "unknown element <Wheels> in <RobotNode>"),
        (
            '<RobotNode name="A"><Child name="B"/><Child name="C"/></RobotNode><RobotNode name="B">'
            '<Child name="C"/></RobotNode><RobotNode name="C"/>',
            "child of both",
        ),
    ],
)
def test_clear_errors(tmp_path, body, match):
    p = _write(tmp_path, _robot(body))
    with pytest.raises(ValueError, match=match) as e:
        tree_from_simox(p)
    assert "r.xml" in str(e.value)  # the message names the file


def test_file_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.xml"):
        tree_from_simox(tmp_path / "nope.xml")
    p = _write(
        tmp_path,
        _robot(
            '<RobotNode name="A"><ChildFromRobot><File>sub/missing.xml</File>'
            "</ChildFromRobot></RobotNode>"
        ),
    )
    with pytest.raises(FileNotFoundError, match="missing.xml"):
        tree_from_simox(p)
    _write(tmp_path, "<Robot RootNode='A'><RobotNode name='A'>", "broken.xml")
    with pytest.raises(ValueError, match="broken.xml: not well-formed XML"):
        tree_from_simox(tmp_path / "broken.xml")
    _write(tmp_path, "<Scene/>", "scene.xml")
    with pytest.raises(ValueError, match="expected <Robot>"):
        tree_from_simox(tmp_path / "scene.xml")
    a = _write(
        tmp_path,
        _robot(
            '<RobotNode name="A"><ChildFromRobot><File>b.xml</File></ChildFromRobot></RobotNode>'
        ),
        "a.xml",
    )
    _write(
        tmp_path,
        _robot(
            '<RobotNode name="B"><ChildFromRobot><File>a.xml</File></ChildFromRobot></RobotNode>',
            root="B",
        ),
        "b.xml",
    )
    with pytest.raises(ValueError, match="cycle"):
        tree_from_simox(a)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FileNotFoundError, match="no Simox robot file"):
        tree_from_simox(empty)
    two = tmp_path / "two"
    two.mkdir()
    _write(two, _robot('<RobotNode name="A"/>'), "left.xml")
    _write(two, _robot('<RobotNode name="A"/>'), "right.xml")
    with pytest.raises(
        ValueError, match=r"several top-level Simox robot files \['left.xml', 'right.xml'\]"
    ):
        find_simox_robot_file(two)
    _write(two, _robot('<RobotNode name="A"/>'), "left_variant.xml")
    _write(two, _robot('<RobotNode name="A"/>'), "right.xml")


# ----------------------------------------------------------------------------- the ArmarIII data


def _restore_right_angles(urdf_text):
    """The reference URDF writes rpy with 9 decimals; every ArmarIII angle is a multiple of 15 deg.

    Replace each rpy value within 1e-9 of k * 15 deg by that exact multiple (a change of at most
    5e-10 rad), so that the reference can be compared at float64 precision.
    """

    def fix(m):
        out = []
        for v in m.group(1).split():
            x, step = float(v), math.pi / 12
            n = round(x / step)
            out.append(repr(n * step) if abs(x - n * step) < 1e-9 else v)
        return 'rpy="' + " ".join(out) + '"'

    return re.sub(r'rpy="([^"]*)"', fix, urdf_text)


CAMERAS = ("EyeLeftCamera", "EyeRightCamera")


def test_armar3_folder_resolves_to_the_base_model(shared_data):
    assert find_simox_robot_file(shared_data / "armar3").name == "ArmarIII.xml"


def test_armar3_parse_matches_reference_urdf(shared_data, monkeypatch):
    """Full ArmarIII (53 joints incl. hands) vs pytorch-kinematics on the reference URDF.

    The reference converter treated VirtualCentralGaze (a prismatic node) as fixed, so it is held at
    0, and it ignored the lower-case <translation>/<RollPitchYaw> of the eye camera nodes (checked
    separately below). Raw reference: its 9-decimal rpy give errors up to ~1.5e-9.
    """
    t = tree_from_simox(shared_data / "armar3", sanitize_names=True)
    assert t.num_joints == 53 and t.num_frames == 95
    ref_text = (shared_data / "armar3" / "reference_ArmarIII_kinematics.urdf").read_text()
    q = random_q(t, 1000, seed=4)
    q[:, t.joint_index("VirtualCentralGaze")] = 0.0
    ours = np.asarray(FK(t, q))
    names = [f for f in t.frame_names if f not in CAMERAS]
    idx = [t.frame_index(f) for f in names]
    for text, tol in ((_restore_right_angles(ref_text), 1e-9), (ref_text, 3e-9)):
        chain = pk_chain_float64(text, monkeypatch)
        pk_names = chain.get_joint_parameter_names()
        assert sorted(pk_names) == sorted(n for n in t.joint_names if n != "VirtualCentralGaze")
        qr = q[:, [t.joint_index(n) for n in pk_names]]
        ref = pk_fk_all(chain, names, qr)
        err = np.abs(ours[:, idx] - ref).max()
        assert err <= tol, err
    # eye cameras: Simox reads <translation x=20 mm> and <RollPitchYaw pitch=90 deg> (tag names are
    # case-insensitive); the reference dropped them, so its camera frame is the eye frame itself
    cams = pk_fk_all(chain, [*CAMERAS, "Eye_Left", "Eye_Right"], qr)
    np.testing.assert_allclose(cams[:, :2], cams[:, 2:], atol=1e-15)
    for c, eye in zip(CAMERAS, ("Eye_Left", "Eye_Right")):
        exp = ours[:, t.frame_index(eye)] @ tr(0.02, 0, 0) @ ry(math.pi / 2)
        np.testing.assert_allclose(ours[:, t.frame_index(c)], exp, atol=1e-15)


def test_armar3_limits_and_velocities_from_the_xml(shared_data):
    """Every <Limits unit="degree"> and <MaxVelocity> of the XML files, converted independently."""
    t = tree_from_simox(shared_data / "armar3" / "ArmarIII.xml")
    seen = 0
    for f in sorted((shared_data / "armar3").glob("ArmarIII*.xml")):
        if "withPlatform" in f.name:
            continue
        for node in ET.parse(f).getroot().iter("RobotNode"):
            joint = node.find("Joint")
            if joint is None:
                continue
            j = t.joint_index(node.get("name"))
            lim = joint.find("Limits")
            if lim is None:  # eye lids: Simox default +-pi
                assert (float(t.lower[j]), float(t.upper[j])) == (-math.pi, math.pi)
            else:
                if lim.get("unit") == "degree":
                    exp = (float(lim.get("lo")) * DEG, float(lim.get("hi")) * DEG)
                else:
                    exp = (float(lim.get("lo")) / 1000, float(lim.get("hi")) / 1000)
                np.testing.assert_allclose([t.lower[j], t.upper[j]], exp, rtol=1e-15, atol=0)
            mv = joint.find("MaxVelocity")
            assert float(t.velocity_limits[j]) == (1.0 if mv is not None else math.inf)
            seen += 1
    assert seen == t.num_joints


def test_armar3_platform_joint_variant(shared_data):
    t = tree_from_simox(shared_data / "armar3" / "ArmarIII_withPlatformJoints.xml")
    assert t.joint_names[:3] == ("X_Platform", "Y_Platform", "Yaw_Platform")
    np.testing.assert_allclose([t.lower[0], t.upper[0], t.lower[1], t.upper[1]], [0, 5.0, 0, 10.0])
    q = np.zeros(t.num_joints)
    p0 = np.asarray(POSES(t, q, ("X_Platform", "Platform", "Y_Platform")))
    q[0], q[1] = 1.5, 0.25
    p1 = np.asarray(POSES(t, q, ("X_Platform", "Platform", "Y_Platform")))
    # X moves along X_Platform's -z (TranslationDirection 0 0 -1), Y along Y_Platform's +x
    y_axis_x = p1[2, :3, 0]
    p1 = p1[1]
    exp = p0[1, :3, 3] - 1.5 * p0[0, :3, 2] + 0.25 * y_axis_x
    np.testing.assert_allclose(p1[:3, 3], exp, atol=1e-15)
