"""MMM motion XML: reading both forms, lossless writing, conventions, editing and bad input.

References are independent of the reader: a regular-expression / ElementTree parse of the file
text written here, Simox's closed-form ``rpy2eigen4f`` matrix, and closed-form interpolation.
"""

import math
import re
import xml.etree.ElementTree as ET
from decimal import Decimal

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import retarget
from retarget import (
    MMMModel,
    MMMMotion,
    list_mmm_motions,
    read_mmm,
    resample,
    root_rotation_matrix,
    root_rotation_rpy,
    root_transforms,
    select_joints,
    validate_mmm_motion,
    write_mmm,
)


WAVE = "wave_left01.xml"
WALK = "walking_medium01_motion395.xml"


@pytest.fixture
def mmm_dir(shared_data):
    path = shared_data / "mmm"
    if not (path / WAVE).is_file() or not (path / WALK).is_file():
        pytest.skip(f"MMM motions not found in {path}")
    return path


@pytest.fixture(scope="module")
def cache():
    return {}


def _read(mmm_dir, name, cache):
    if name not in cache:
        cache[name] = read_mmm(mmm_dir / name)
    return cache[name]


# ----------------------------------------------------------------------------- independent parse


def _v2_reference(text):
    """Regex parse of a v2.0 file: sensor blocks by type, then their measurements."""
    sensors = dict(re.findall(r'<Sensor type="(\w+)"[^>]*>(.*?)</Sensor>', text, re.S))
    pose = re.findall(
        r'<Measurement timestep="([^"]+)">\s*<RootPosition>([^<]+)</RootPosition>\s*'
        r"<RootRotation>([^<]+)</RootRotation>",
        sensors["ModelPose"],
    )
    kin = re.findall(
        r'<Measurement timestep="([^"]+)">\s*<JointPosition>([^<]+)</JointPosition>',
        sensors["Kinematic"],
    )
    joints = re.findall(r'<Joint name="([^"]+)"/>', sensors["Kinematic"])
    return pose, kin, joints


def _legacy_reference(text):
    frames = re.findall(r"<MotionFrame>(.*?)</MotionFrame>", text, re.S)

    def field(frame, tag):
        return re.search(rf"<{tag}>([^<]*)</{tag}>", frame).group(1)

    joints = re.findall(r"<Joint name='([^']+)'/>", text)
    return frames, field, joints


def _nums(s):
    return np.array([float(v) for v in s.split()])


def _mm(s):
    """Millimetre text -> metres: the double nearest the exact decimal value in metres."""
    return np.array([float(Decimal(v) / 1000) for v in s.split()])


def test_read_v2_matches_file_text(mmm_dir, cache):
    text = (mmm_dir / WAVE).read_text()
    pose, kin, joints = _v2_reference(text)
    m = _read(mmm_dir, WAVE, cache)
    assert m.format == "2.0" and m.name == "subject_id_3"
    assert len(pose) == len(kin) == len(m.timestamps) == 427
    assert m.joint_names == tuple(joints) and len(joints) == 44
    assert m.joint_angles.shape == (427, 44)
    assert m.model == MMMModel(
        path="../../Models/Winter/mmm.xml", processor="Winter", height=1.8, mass=100.0
    )
    assert m.extra["mmm_attrib"] == {"name": "wave_left01"}
    assert m.extra["motion_attrib"] == {"synchronized": "true"}
    assert not m.tcp_targets
    for i in (0, 1, 213, 426):
        t, p, r = pose[i]
        assert m.timestamps[i] == float(t) == float(kin[i][0])
        np.testing.assert_array_equal(m.root_position[i], _mm(p))  # mm -> m
        np.testing.assert_array_equal(m.root_rotation[i], _nums(r))
        np.testing.assert_array_equal(m.joint_angles[i], _nums(kin[i][1]))
    assert m.timestamps[-1] == 4.26
    np.testing.assert_array_equal(m.root_position[0], [0.0346343, 0.0521049, 0.919062])


def test_read_legacy_matches_file_text(mmm_dir, cache):
    text = (mmm_dir / WALK).read_text()
    frames, field, joints = _legacy_reference(text)
    m = _read(mmm_dir, WALK, cache)
    assert m.format == "legacy" and m.name == "subject_id_3"
    assert len(frames) == len(m.timestamps) == 318
    assert m.joint_names == tuple(joints) and len(joints) == 44
    assert m.model == MMMModel(
        path="../../Models/Winter/mmm.xml", processor="Winter", height=1.8, mass=100.0
    )
    for i in (0, 7, 200, 317):
        f = frames[i]
        assert m.timestamps[i] == float(field(f, "Timestep"))
        np.testing.assert_array_equal(m.root_position[i], _mm(field(f, "RootPosition")))
        np.testing.assert_array_equal(m.root_rotation[i], _nums(field(f, "RootRotation")))
        np.testing.assert_array_equal(m.joint_angles[i], _nums(field(f, "JointPosition")))
        np.testing.assert_array_equal(
            m.extra["joint_velocities"][i], _nums(field(f, "JointVelocity"))
        )
        np.testing.assert_array_equal(
            m.extra["joint_accelerations"][i], _nums(field(f, "JointAcceleration"))
        )
    assert m.timestamps[-1] == 3.17
    np.testing.assert_array_equal(m.root_position[0], [1.14102, 0.38268, 0.914742])


# ----------------------------------------------------------------------------- round trips


def _assert_same(a, b, *, extra=True):
    assert a.name == b.name and a.joint_names == b.joint_names and a.model == b.model
    for f in ("timestamps", "root_position", "root_rotation", "joint_angles"):
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape and x.dtype == y.dtype == np.float64, f
        assert np.array_equal(x, y), f  # bit-identical
    assert list(a.tcp_targets) == list(b.tcp_targets)
    for k in a.tcp_targets:
        assert np.array_equal(a.tcp_targets[k], b.tcp_targets[k]), k
    if extra:
        assert a.extra.keys() == b.extra.keys()
        for k, v in a.extra.items():
            if isinstance(v, np.ndarray):
                assert np.array_equal(v, b.extra[k]), k
            else:
                assert v == b.extra[k], k


def _tokens(text, tag):
    return [s.split() for s in re.findall(rf"<{tag}>([^<]*)</{tag}>", text)]


@pytest.mark.parametrize("name", [WAVE, WALK])
def test_round_trip_same_format_is_exact(mmm_dir, cache, tmp_path, name):
    m = _read(mmm_dir, name, cache)
    out = write_mmm(m, tmp_path / "out.xml")
    back = read_mmm(out)
    assert back.format == m.format
    _assert_same(m, back)
    # the numbers are written as in the source text, token for token
    src, dst = (mmm_dir / name).read_text(), out.read_text()
    for tag in ("RootPosition", "RootRotation", "JointPosition"):
        assert _tokens(src, tag) == _tokens(dst, tag), tag


@pytest.mark.parametrize("name", [WAVE, WALK])
def test_round_trip_other_format(mmm_dir, cache, tmp_path, name):
    m = _read(mmm_dir, name, cache)
    other = "legacy" if m.format == "2.0" else "2.0"
    once = read_mmm(write_mmm(m, tmp_path / "a.xml", format=other))
    assert once.format == other
    _assert_same(m, once, extra=False)
    twice = read_mmm(write_mmm(once, tmp_path / "b.xml", format=m.format))
    assert twice.format == m.format
    _assert_same(m, twice, extra=False)
    if m.format == "2.0":  # v2.0 -> legacy -> v2.0 keeps everything
        _assert_same(m, twice)
    else:  # v2.0 has no place for legacy joint velocities and accelerations
        assert "joint_velocities" in m.extra and "joint_velocities" not in once.extra


def test_written_file_is_valid_mmm_xml(mmm_dir, cache, tmp_path):
    m = _read(mmm_dir, WAVE, cache)
    for fmt in ("2.0", "legacy"):
        path = write_mmm(m, tmp_path / f"{fmt}.xml", format=fmt)
        root = ET.parse(path).getroot()
        assert root.tag == "MMM"
        (motion,) = root.findall("Motion")
        assert motion.get("name") == "subject_id_3"
        if fmt == "2.0":
            assert root.get("version") == "2.0"
            assert motion.find("Model").get("path") == m.model.path
            assert motion.findtext("Model/ModelProcessorConfig/Height") == "1.8"
            types = [s.get("type") for s in motion.findall("Sensors/Sensor")]
            assert types == ["ModelPose", "Kinematic"]
            assert len(motion.findall("Sensors/Sensor/Data/Measurement")) == 2 * 427
        else:
            assert motion.findtext("Model/File") == m.model.path
            assert motion.findtext("ModelProcessorConfig/Mass") == "100"
            assert len(motion.findall("JointOrder/Joint")) == 44
            assert len(motion.findall("MotionFrames/MotionFrame")) == 427


def _small_motion(n=5, j=3, *, tcp=True):
    rng = np.random.default_rng(3)
    t = np.arange(n) * 0.01
    return MMMMotion(
        name="demo & <test>",
        joint_names=tuple(f"J{k}_joint" for k in range(j)),
        timestamps=t,
        root_position=rng.normal(size=(n, 3)),
        root_rotation=rng.uniform(-3, 3, size=(n, 3)),
        joint_angles=rng.normal(size=(n, j)),
        model=MMMModel(path="mmm.xml", processor="Winter", height=1.73, mass=71.5),
        tcp_targets=(
            {"Hand_L_TCP": rng.normal(size=(n, 3)), "Hand_R_TCP": rng.normal(size=(n, 3))}
            if tcp
            else {}
        ),
    )


@pytest.mark.parametrize("fmt", ["2.0", "legacy"])
def test_tcp_targets_round_trip_and_stay_out_of_the_standard_data(tmp_path, fmt):
    m = _small_motion()._replace(format=fmt)
    path = write_mmm(m, tmp_path / "tcp.xml")
    back = read_mmm(path)
    _assert_same(validate_mmm_motion(m), back, extra=False)
    root = ET.parse(path).getroot()
    motion = root.find("Motion")
    if fmt == "2.0":
        # a reader that knows only the standard sensors finds the same root pose and joints
        sensors = {s.get("type"): s for s in motion.findall("Sensors/Sensor")}
        assert set(sensors) == {"ModelPose", "Kinematic", retarget.TCP_TARGET_SENSOR_TYPE}
        q = [_nums(e.text) for e in sensors["Kinematic"].iter("JointPosition")]
        np.testing.assert_array_equal(q, m.joint_angles)
        pos = [_mm(e.text) for e in sensors["ModelPose"].iter("RootPosition")]
        np.testing.assert_array_equal(pos, m.root_position)
        tp = [
            _mm(e.text)
            for e in sensors["TCPTarget"].iter("TargetPosition")
            if e.get("name") == "Hand_R_TCP"
        ]
    else:
        tp = [_mm(e.text) for e in motion.iter("TCPTarget") if e.get("name") == "Hand_R_TCP"]
    np.testing.assert_array_equal(tp, m.tcp_targets["Hand_R_TCP"])  # mm in the file


@pytest.mark.parametrize("fmt", ["2.0", "legacy"])
def test_values_computed_in_metres_round_trip(tmp_path, fmt):
    # arbitrary float64 metres (not read from mm text), tiny, huge, signed zero: back exactly
    m = _small_motion(n=200)._replace(format=fmt)
    pos = m.root_position.copy()
    pos[:4, 0] = [1e-300, -3.5e-9, 1.2345678901234567e15, -0.0]
    pos[4:8, 1] = [5e-324, 1e300, 123456.78901234567, 0.1 + 0.2]
    m = m._replace(root_position=pos)
    back = read_mmm(write_mmm(m, tmp_path / "m.xml"))
    for f in ("timestamps", "root_position", "root_rotation", "joint_angles"):
        np.testing.assert_array_equal(getattr(back, f), getattr(m, f))
    assert math.copysign(1.0, back.root_position[3, 0]) == -1.0
    for k, v in m.tcp_targets.items():
        np.testing.assert_array_equal(back.tcp_targets[k], v)
    assert back.name == m.name  # escaped in the attribute


def test_several_motions_in_one_file(mmm_dir, cache, tmp_path):
    wave = _read(mmm_dir, WAVE, cache)
    walk = _read(mmm_dir, WALK, cache)._replace(name="walker")
    path = write_mmm([wave, walk], tmp_path / "two.xml", format="2.0")
    assert list_mmm_motions(path) == ("subject_id_3", "walker")
    _assert_same(read_mmm(path), wave)
    _assert_same(read_mmm(path, motion="walker"), read_mmm(path, motion=1))
    _assert_same(read_mmm(path, motion=-1), walk, extra=False)
    with pytest.raises(ValueError, match=r"no motion named 'runner'.*'subject_id_3', 'walker'"):
        read_mmm(path, motion="runner")
    with pytest.raises(ValueError, match="motion index 2 out of range, the file has 2"):
        read_mmm(path, motion=2)


def test_legacy_extras_and_unsorted_frames(tmp_path):
    text = """<?xml version='1.0'?>
<MMM>
  <Motion name='m'>
    <Comments><text>first line</text></Comments>
    <JointOrder><Joint name='A_joint'/><Joint name='B_joint'/></JointOrder>
    <MotionFrames>
      <MotionFrame><Timestep>0.02</Timestep><RootPosition>1 2 3</RootPosition>
        <RootRotation>0 0 0.5</RootRotation><JointPosition>0.2 0.3</JointPosition>
        <Custom a='1'>x</Custom></MotionFrame>
      <MotionFrame><Timestep>0.01</Timestep><RootPosition>4 5 6</RootPosition>
        <RootRotation>0 0 0.4</RootRotation><JointPosition>0.1 0.15</JointPosition>
        <Custom a='2'>y</Custom></MotionFrame>
    </MotionFrames>
  </Motion>
</MMM>
"""
    src = tmp_path / "src.xml"
    src.write_text(text)
    m = read_mmm(src)
    np.testing.assert_array_equal(m.timestamps, [0.01, 0.02])  # put in time order
    np.testing.assert_array_equal(m.joint_angles, [[0.1, 0.15], [0.2, 0.3]])
    np.testing.assert_array_equal(m.root_position, [[0.004, 0.005, 0.006], [0.001, 0.002, 0.003]])
    assert m.model == MMMModel()
    assert m.extra["elements"] == ("<Comments><text>first line</text></Comments>",)
    assert m.extra["frame_elements"] == (
        ('<Custom a="2">y</Custom>',),
        ('<Custom a="1">x</Custom>',),
    )
    back = read_mmm(write_mmm(m, tmp_path / "out.xml"))
    _assert_same(m, back)


def test_v2_several_kinematic_sensors_and_other_sensors_kept(tmp_path):
    text = """<MMM version="2.0">
  <Motion name="obj">
    <Sensors>
      <Sensor type="Kinematic" version="1.0" name="arm">
        <Configuration><Joint name="A_joint"/><Joint name="B_joint"/></Configuration>
        <Data>
          <Measurement timestep="0.1"><JointPosition>0.3 0.4</JointPosition></Measurement>
          <Measurement timestep="0"><JointPosition>0.1 0.2</JointPosition></Measurement>
        </Data>
      </Sensor>
      <Sensor type="MoCapMarker" version="1.0">
        <Data><Measurement timestep="0"><MarkerPosition name="M1">1 2 3</MarkerPosition>
        </Measurement></Data>
      </Sensor>
      <Sensor type="Kinematic" version="1.0" name="leg">
        <Configuration><Joint name="C_joint"/></Configuration>
        <Data>
          <Measurement timestep="0"><JointPosition>-1</JointPosition></Measurement>
          <Measurement timestep="0.1"><JointPosition>-2</JointPosition></Measurement>
        </Data>
      </Sensor>
    </Sensors>
  </Motion>
</MMM>
"""
    src = tmp_path / "src.xml"
    src.write_text(text)
    m = read_mmm(src)
    assert m.joint_names == ("A_joint", "B_joint", "C_joint")
    np.testing.assert_array_equal(m.timestamps, [0.0, 0.1])
    np.testing.assert_array_equal(m.joint_angles, [[0.1, 0.2, -1], [0.3, 0.4, -2]])
    np.testing.assert_array_equal(m.root_position, np.zeros((2, 3)))
    assert m.extra["has_root_pose"] is False
    (raw,) = m.extra["sensors"]
    assert ET.fromstring(raw).find("Data/Measurement/MarkerPosition").text == "1 2 3"
    out = write_mmm(m, tmp_path / "out.xml")
    sensors = ET.parse(out).getroot().findall("Motion/Sensors/Sensor")
    assert [(e.get("type"), e.get("name")) for e in sensors] == [
        ("Kinematic", "arm"), ("Kinematic", "leg"), ("MoCapMarker", None)
    ]
    _assert_same(m, read_mmm(out))


# ----------------------------------------------------------------------------- root rotation


def _simox_rpy2eigen(r, p, y):
    """Simox MathTools::rpy2eigen4f(r, p, y), element by element."""
    sg, cg, sb, cb = math.sin(r), math.cos(r), math.sin(p), math.cos(p)
    sa, ca = math.sin(y), math.cos(y)
    return np.array([
        [ca * cb, ca * sb * sg - sa * cg, ca * sb * cg + sa * sg],
        [sa * cb, sa * sb * sg + ca * cg, sa * sb * cg - ca * sg],
        [-sb, cb * sg, cb * cg],
    ])  # fmt: skip


def test_root_rotation_matches_simox_rpy():
    rng = np.random.default_rng(0)
    rpy = rng.uniform(-3.0, 3.0, size=(64, 3)) * [1.0, 0.5, 1.0]  # pitch within (-pi/2, pi/2)
    ref = np.stack([_simox_rpy2eigen(*a) for a in rpy])
    np.testing.assert_allclose(jax.jit(root_rotation_matrix)(rpy), ref, atol=1e-14)
    np.testing.assert_allclose(jax.jit(jax.vmap(root_rotation_matrix))(rpy), ref, atol=1e-14)
    back = jax.jit(jax.vmap(root_rotation_rpy))(jnp.asarray(ref))
    np.testing.assert_allclose(back, rpy, atol=1e-12)
    # gradient of a rotated vector, against central differences
    v = jnp.array([0.3, -0.2, 0.9])
    f = jax.jit(jax.vmap(lambda a: jnp.sum(root_rotation_matrix(a) @ v)))
    a0 = np.asarray(rpy[:8])
    g = jax.jit(jax.vmap(jax.grad(lambda a: jnp.sum(root_rotation_matrix(a) @ v))))(a0)
    eps = 1e-6
    fd = np.stack(
        [(f(a0 + eps * e) - f(a0 - eps * e)) / (2 * eps) for e in np.eye(3)], axis=1
    )
    np.testing.assert_allclose(g, fd, atol=1e-8)


def test_root_transforms(mmm_dir, cache):
    m = _read(mmm_dir, WAVE, cache)
    tr = root_transforms(m)
    assert tr.shape == (427, 4, 4)
    for i in (0, 100, 426):
        np.testing.assert_allclose(tr[i, :3, :3], _simox_rpy2eigen(*m.root_rotation[i]), atol=1e-15)
        np.testing.assert_array_equal(tr[i, :3, 3], m.root_position[i])
        np.testing.assert_array_equal(tr[i, 3], [0, 0, 0, 1])


def test_root_rotation_convention_on_real_walking(mmm_dir, cache):
    """Yaw turns the body's forward +y (DESIGN.md) into the direction the subject walks."""
    m = _read(mmm_dir, WALK, cache)
    forward = root_transforms(m)[:, :3, 1]
    step = m.root_position[20:] - m.root_position[:-20]
    assert np.linalg.norm(m.root_position[-1] - m.root_position[0]) > 2.0  # walks ~2.5 m
    d = step[:, :2] / np.linalg.norm(step[:, :2], axis=1, keepdims=True)
    f = forward[:-20, :2] / np.linalg.norm(forward[:-20, :2], axis=1, keepdims=True)
    cos = np.sum(d * f, axis=1)
    assert cos.mean() > 0.9 and cos.min() > 0.5
    assert np.all(forward[:, 2] ** 2 < 0.05)  # forward stays horizontal: yaw is about z (up)


# ----------------------------------------------------------------------------- resample, select


def test_resample_closed_form(mmm_dir, cache):
    m = _read(mmm_dir, WAVE, cache)
    up = resample(m, 200.0)
    assert len(up.timestamps) == 2 * 427 - 1
    np.testing.assert_array_equal(up.timestamps[::2], m.timestamps)
    for f in ("root_position", "root_rotation", "joint_angles"):
        a, b = getattr(m, f), getattr(up, f)
        np.testing.assert_array_equal(b[::2], a)  # original frames kept exactly
        # midpoints; the weight is 0.5 up to the rounding of the timestamps (~1e-14 relative)
        np.testing.assert_allclose(b[1::2], 0.5 * (a[:-1] + a[1:]), rtol=0, atol=1e-13)
    down = resample(m, 50)
    assert len(down.timestamps) == 214
    np.testing.assert_array_equal(down.joint_angles, m.joint_angles[::2])
    np.testing.assert_array_equal(down.root_position, m.root_position[::2])
    assert down.joint_names == m.joint_names and down.model == m.model
    odd = resample(m, 30)  # 4.26 s at 30 Hz: frames at k / 30 <= 4.26
    assert len(odd.timestamps) == 128 and odd.timestamps[-1] <= 4.26
    k = 17  # t = 17/30 = 0.5667 lies between frames 56 and 57
    w = (17 / 30 - m.timestamps[56]) / 0.01
    np.testing.assert_allclose(
        odd.joint_angles[k], (1 - w) * m.joint_angles[56] + w * m.joint_angles[57], atol=1e-12
    )


def test_resample_unwraps_angles_and_legacy_rates(tmp_path):
    m = _small_motion(n=3, j=1, tcp=False)
    yaw = np.array([3.0, -3.1, -2.9])  # crosses +-pi between frames 0 and 1
    m = m._replace(
        root_rotation=np.stack([np.zeros(3), np.zeros(3), yaw], 1),
        joint_angles=yaw[:, None],
        extra={"joint_velocities": np.array([[0.0], [1.0], [2.0]])},
    )
    r = resample(m, 300.0)  # frames 0.01 apart: new ones at 1/3 and 2/3 of each step
    step = 2 * np.pi - 3.1 - 3.0  # 0.183: the short way from 3.0 through pi to -3.1
    got = r.root_rotation[:4, 2]
    # the third in frame 0's branch, the two thirds in frame 1's (nearest original frame)
    want = [3.0, 3.0 + step / 3, 3.0 + 2 * step / 3 - 2 * np.pi, -3.1]
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert got[0] == 3.0 and got[3] == -3.1  # original frames kept exactly
    np.testing.assert_allclose(r.joint_angles[:4, 0], want, atol=1e-12)
    np.testing.assert_allclose(r.extra["joint_velocities"][:4, 0], [0, 1 / 3, 2 / 3, 1], atol=1e-12)
    with pytest.raises(ValueError, match="fps must be a positive finite number, got 0"):
        resample(m, 0)
    with pytest.raises(ValueError, match="fps must be a positive finite number"):
        resample(m, float("nan"))


def test_select_joints(mmm_dir, cache):
    m = _read(mmm_dir, WALK, cache)
    text = (mmm_dir / WALK).read_text()
    frames, field, joints = _legacy_reference(text)
    want = ("RSx_joint", "LSx_joint", "REz_joint")
    s = select_joints(m, want)
    assert s.joint_names == want
    cols = [joints.index(n) for n in want]
    for i in (0, 150):
        row = _nums(field(frames[i], "JointPosition"))
        np.testing.assert_array_equal(s.joint_angles[i], row[cols])
    assert s.extra["joint_velocities"].shape == (318, 3)
    np.testing.assert_array_equal(s.root_position, m.root_position)
    msg = r"unknown joint\(s\) for motion 'subject_id_3': 'LSq_joint' \(did you mean 'LSz_joint'"
    with pytest.raises(ValueError, match=msg):
        select_joints(m, ["LSx_joint", "LSq_joint"])
    with pytest.raises(ValueError, match="repeated joint.*LSx_joint"):
        select_joints(m, ["LSx_joint", "LSx_joint"])


# ----------------------------------------------------------------------------- bad input


def _nth_sub(text, pattern, n, repl):
    matches = list(re.finditer(pattern, text))
    s = matches[n]
    return text[: s.start()] + repl(s) + text[s.end() :]


def test_bad_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="MMM motion file not found: .*nothere.xml"):
        read_mmm(tmp_path / "nothere.xml")
    empty = tmp_path / "empty.xml"
    empty.write_text("  \n")
    with pytest.raises(ValueError, match=r"empty.xml: the file is empty"):
        read_mmm(empty)
    junk = tmp_path / "junk.xml"
    junk.write_text("RootPosition 1 2 3\n")
    with pytest.raises(ValueError, match=r"junk.xml: not valid XML \(line 1"):
        read_mmm(junk)
    other = tmp_path / "robot.xml"
    other.write_text("<robot name='r'><link name='a'/></robot>")
    msg = r"robot.xml: not an MMM motion file: the root element is <robot>, expected <MMM>"
    with pytest.raises(ValueError, match=msg):
        read_mmm(other)
    nomotion = tmp_path / "nomotion.xml"
    nomotion.write_text("<MMM version='2.0'/>")
    with pytest.raises(ValueError, match="has no <Motion>"):
        list_mmm_motions(nomotion)
    nodata = tmp_path / "nodata.xml"
    nodata.write_text("<MMM><Motion name='x'><Model/></Motion></MMM>")
    msg = r"nodata.xml: motion 'x': not an MMM motion: no <Sensors>"
    with pytest.raises(ValueError, match=msg):
        read_mmm(nodata)
    dup = tmp_path / "dup.xml"
    dup.write_text(
        "<MMM><Motion><JointOrder><Joint name='A'/><Joint name='A'/></JointOrder><MotionFrames>"
        "<MotionFrame><Timestep>0</Timestep><JointPosition>1 2</JointPosition></MotionFrame>"
        "</MotionFrames></Motion></MMM>"
    )
    msg = r"dup.xml: motion 0: joint names must be unique, repeated: A"
    with pytest.raises(ValueError, match=msg):
        read_mmm(dup)


def test_wrong_joint_count_names_file_frame_and_counts(mmm_dir, tmp_path):
    text = (mmm_dir / WALK).read_text()
    drop_last = lambda s: "<JointPosition>" + " ".join(s.group(1).split()[:-1])  # noqa: E731
    bad = _nth_sub(text, r"<JointPosition>([^<]*)", 5, drop_last)
    path = tmp_path / "legacy_bad.xml"
    path.write_text(bad)
    msg = (
        r"legacy_bad.xml: motion 'subject_id_3': frame 5: "
        r"JointPosition has 43 values, expected 44"
    )
    with pytest.raises(ValueError, match=msg):
        read_mmm(path)
    text = (mmm_dir / WAVE).read_text()
    add_one = lambda s: "<JointPosition>" + s.group(1) + " 0.5"  # noqa: E731
    bad = _nth_sub(text, r"<JointPosition>([^<]*)", 9, add_one)
    path = tmp_path / "v2_bad.xml"
    path.write_text(bad)
    msg = r"v2_bad.xml: .*Kinematic measurement 9: JointPosition has 45 values, expected 44"
    with pytest.raises(ValueError, match=msg):
        read_mmm(path)


def test_non_finite_and_non_numeric_values(mmm_dir, tmp_path):
    text = (mmm_dir / WAVE).read_text()
    bad = _nth_sub(text, r"<JointPosition>-?[\d.e-]+", 3, lambda s: "<JointPosition>nan")
    (tmp_path / "nan.xml").write_text(bad)
    msg = r"nan.xml: .*measurement 3: JointPosition value 0 is 'nan', not finite"
    with pytest.raises(ValueError, match=msg):
        read_mmm(tmp_path / "nan.xml")
    text = (mmm_dir / WALK).read_text()
    bad = _nth_sub(text, r"<RootPosition>[^ ]+ ", 2, lambda s: "<RootPosition>inf ")
    (tmp_path / "inf.xml").write_text(bad)
    msg = r"inf.xml: .*frame 2: RootPosition value 0 is 'inf', not finite"
    with pytest.raises(ValueError, match=msg):
        read_mmm(tmp_path / "inf.xml")
    bad = _nth_sub(text, r"<RootRotation>[^ ]+ ", 4, lambda s: "<RootRotation>0,5 ")
    (tmp_path / "comma.xml").write_text(bad)
    with pytest.raises(ValueError, match=r"frame 4: RootRotation value 0 is '0,5', not a number"):
        read_mmm(tmp_path / "comma.xml")
    bad = _nth_sub(text, r"<Timestep>[^<]+", 1, lambda s: "<Timestep>")
    (tmp_path / "nots.xml").write_text(bad)
    with pytest.raises(ValueError, match=r"frame 1: Timestep is missing or empty"):
        read_mmm(tmp_path / "nots.xml")


def test_inconsistent_timesteps(mmm_dir, tmp_path):
    text = (mmm_dir / WAVE).read_text()
    # the Kinematic sensor's last measurement at another time than the ModelPose one
    bad = _nth_sub(text, r'timestep="4.26"', 1, lambda s: 'timestep="4.27"')
    (tmp_path / "t.xml").write_text(bad)
    msg = "Kinematic sensor has 427 measurements at other timesteps than the ModelPose"
    with pytest.raises(ValueError, match=msg):
        read_mmm(tmp_path / "t.xml")
    bad = _nth_sub(text, r'timestep="0.01"', 0, lambda s: 'timestep="0"')
    (tmp_path / "dup.xml").write_text(bad)
    with pytest.raises(ValueError, match="ModelPose sensor: timestep 0.0 occurs more than once"):
        read_mmm(tmp_path / "dup.xml")


def test_overwrite_refused_unless_asked(tmp_path):
    m = _small_motion()
    path = tmp_path / "m.xml"
    path.write_text("user data")
    with pytest.raises(FileExistsError, match=re.escape(str(path))):
        write_mmm(m, path)
    assert path.read_text() == "user data"
    write_mmm(m, path, overwrite=True)
    _assert_same(validate_mmm_motion(m), read_mmm(path), extra=False)
    with pytest.raises(FileNotFoundError, match="the folder .*missing does not exist"):
        write_mmm(m, tmp_path / "missing" / "m.xml")
    with pytest.raises(ValueError, match="format must be one of"):
        write_mmm(m, tmp_path / "f.xml", format="3.0")
    assert not (tmp_path / "f.xml").exists()


def test_bad_motions_are_refused_before_writing(tmp_path):
    m = _small_motion()
    cases = [
        (dict(joint_angles=np.zeros((5, 2))), r"joint_angles must have shape \(5, 3\), got \(5, 2"),
        (dict(root_position=np.full((5, 3), np.nan)), "root_position must be finite, got nan"),
        (dict(timestamps=np.array([0, 0.01, 0.01, 0.03, 0.04])), "strictly increasing, frame 2"),
        (dict(joint_names=("a", "b", "a")), "joint_names must be unique, repeated: a"),
        (dict(tcp_targets={"L": np.zeros((4, 3))}), r"tcp_targets\['L'\] must have shape \(5, 3\)"),
        (dict(model=MMMModel(height=-1.0)), "model.height must be a positive number"),
        (dict(format="1.0"), "format must be one of"),
    ]
    for k, (change, msg) in enumerate(cases):
        with pytest.raises(ValueError, match=msg):
            write_mmm(m._replace(**change), tmp_path / f"{k}.xml")
        assert not (tmp_path / f"{k}.xml").exists()
    with pytest.raises(ValueError, match="well-formed"):
        write_mmm(m._replace(extra={"elements": ("<Broken>",)}), tmp_path / "raw.xml")
    assert not (tmp_path / "raw.xml").exists()
