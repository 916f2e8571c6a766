"""BVH reader: frame counts and times as in the file text, world positions against bvhio, local
rotations against SciPy, bone lengths constant over time, frames and units."""

import re
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxmocap import io as jio

with warnings.catch_warnings():
    warnings.simplefilter("ignore", PendingDeprecationWarning)  # bvhio's "import glm"
    import bvhio

BANDAI = [
    "dataset-2_wave-right-hand_normal_001.bvh",
    "dataset-2_wave-both-hands_normal_001.bvh",
    "dataset-2_raise-up-right-hand_normal_001.bvh",
]
# (relative path, expected frames, joints without end sites, expected unit, metres per unit)
FILES = [(f"bandai/{n}", f, 22, "cm", 0.01) for n, f in zip(BANDAI, (187, 201, 59))] + [
    ("cmu/131_01.bvh", 994, 31, "cmu", 0.0254 / 0.45)
]


def _text_header(path):
    """Frame count, frame time and the first motion line, read from the text with a regex."""
    text = path.read_text()
    frames = int(re.search(r"Frames:\s*(\d+)", text).group(1))
    frame_time = float(re.search(r"Frame Time:\s*([0-9.eE+-]+)", text).group(1))
    after = text.split("Frame Time:", 1)[1].splitlines()[1]
    return frames, frame_time, np.array(after.split(), dtype=float)


@pytest.fixture(scope="module")
def recordings():
    cache = {}

    def get(path):
        key = str(path)
        if key not in cache:
            cache[key] = jio.read_bvh(path)
        return cache[key]

    return get


@pytest.mark.parametrize("rel, frames, joints, unit, scale", FILES)
def test_counts_rate_units(shared_data, recordings, rel, frames, joints, unit, scale):
    path = shared_data / "motion" / rel
    rec = recordings(path)
    text_frames, frame_time, _ = _text_header(path)
    assert rec.num_frames == text_frames == frames
    assert rec.metadata["frame_time"] == frame_time
    assert abs(1.0 / rec.fps - frame_time) < 1e-6
    assert rec.fps == round(1.0 / frame_time)  # 30 and 120
    assert rec.units_in_file == f"{unit} (guessed)"
    assert rec.positions.dtype == np.float64 and rec.positions.shape == (frames, len(rec.names), 3)
    assert int(np.sum(~rec.skeleton.is_end_site)) == joints
    assert rec.up_axis == "+y" and rec.format == "bvh"
    assert np.all(np.isfinite(rec.positions))


@pytest.mark.parametrize("rel, frames, joints, unit, scale", FILES)
def test_positions_against_bvhio(shared_data, recordings, rel, frames, joints, unit, scale):
    path = shared_data / "motion" / rel
    rec = recordings(path)
    root = bvhio.readAsHierarchy(str(path))
    layout = root.layout()
    assert {j.Name for j, _, _ in layout} == {
        n for n, e in zip(rec.names, rec.skeleton.is_end_site) if not e
    }
    for frame in (0, frames // 2, frames - 1):
        root.loadPose(frame)
        for joint, _, _ in layout:
            ref = np.array(joint.PositionWorld, dtype=float) * scale  # bvhio works in float32
            np.testing.assert_allclose(rec.positions[frame, rec.index(joint.Name)], ref, atol=2e-5)


@pytest.mark.parametrize("rel, frames, joints, unit, scale", FILES)
def test_root_position_and_rotations_from_text(
    shared_data, recordings, rel, frames, joints, unit, scale
):
    path = shared_data / "motion" / rel
    rec = recordings(path)
    _, _, first = _text_header(path)
    sk = rec.skeleton
    # walk the channels as the file lists them; a root with position channels is where the text
    # says, and every joint's rotation is the product of its channel rotations (SciPy, intrinsic)
    column = 0
    for k, chans in enumerate(sk.channels):
        vals = first[column : column + len(chans)]
        column += len(chans)
        pos = [vals[i] for i, c in enumerate(chans) if c.endswith("position")]
        rot_axes = "".join(c[0].upper() for c in chans if c.endswith("rotation"))
        rot_vals = [vals[i] for i, c in enumerate(chans) if c.endswith("rotation")]
        if sk.parents[k] < 0 and len(pos) == 3:
            np.testing.assert_allclose(rec.positions[0, k], np.array(pos) * scale, atol=1e-12)
        if rot_axes:
            ref = Rotation.from_euler(rot_axes, rot_vals, degrees=True).as_matrix()
            np.testing.assert_allclose(rec.rotations[0, k], ref, atol=1e-12)
    assert column == first.size


@pytest.mark.parametrize("rel, frames, joints, unit, scale", FILES)
def test_bone_lengths_constant(shared_data, recordings, rel, frames, joints, unit, scale):
    rec = recordings(shared_data / "motion" / rel)
    sk = rec.skeleton
    # a joint whose local translation moves is carried by root motion, not a bone: only Bandai's
    # Hips (its position channels hold the pelvis trajectory, under the static joint_Root)
    moving = np.ptp(rec.translations, axis=0).max(axis=-1) > 1e-12
    assert [sk.names[k] for k in np.nonzero(moving)[0] if sk.parents[k] >= 0] == (
        ["Hips"] if rel.startswith("bandai") else []
    )
    child = np.nonzero((sk.parents >= 0) & ~moving)[0]
    bones = np.linalg.norm(rec.positions[:, child] - rec.positions[:, sk.parents[child]], axis=-1)
    assert np.max(np.std(bones, axis=0)) < 1e-9
    # joints without position channels keep their OFFSET length
    no_pos = [
        i for i, k in enumerate(child) if not any(c.endswith("position") for c in sk.channels[k])
    ]
    np.testing.assert_allclose(
        bones[0, no_pos], np.linalg.norm(sk.offsets[child[no_pos]], axis=-1), atol=1e-12
    )


def test_forward_kinematics_homogeneous_reference(shared_data, recordings):
    """FK against an independent chain of 4x4 homogeneous transforms (SciPy rotations)."""
    path = shared_data / "motion" / "cmu" / "131_01.bvh"
    rec = recordings(path)
    sk = rec.skeleton
    frame = 500
    world = {}
    for k, name in enumerate(sk.names):
        local = np.eye(4)
        local[:3, :3] = rec.rotations[frame, k]
        local[:3, 3] = rec.translations[frame, k]
        world[k] = local if sk.parents[k] < 0 else world[sk.parents[k]] @ local
        np.testing.assert_allclose(rec.positions[frame, k], world[k][:3, 3], atol=1e-12)
    glob, pos = jio.bvh_forward_kinematics(sk.parents, rec.rotations, rec.translations)
    np.testing.assert_allclose(pos, rec.positions, atol=1e-12)
    for k in world:
        np.testing.assert_allclose(glob[frame, k], world[k][:3, :3], atol=1e-12)


def test_end_sites_and_explicit_units(shared_data, recordings):
    path = shared_data / "motion" / "bandai" / BANDAI[0]
    rec = recordings(path)
    lean = jio.read_bvh(path, include_end_sites=False, length_unit="m")
    assert len(lean.names) == 22 and not any(n.endswith("_End") for n in lean.names)
    assert lean.units_in_file == "m"
    for k, name in enumerate(lean.names):
        np.testing.assert_allclose(lean.positions[:, k], 100.0 * rec.positions[:, rec.index(name)])
        parent = lean.skeleton.parents[k]
        if parent >= 0:
            assert lean.names[parent] == rec.names[rec.skeleton.parents[rec.index(name)]]


def test_project_frame(shared_data, recordings):
    """+y up / facing +z becomes +z up / facing +y; FK of the converted skeleton agrees."""
    for rel in (f"bandai/{BANDAI[0]}", "cmu/131_01.bvh"):
        rec = recordings(shared_data / "motion" / rel)
        proj = jio.to_project_frame(rec)
        assert (proj.up_axis, proj.forward_axis) == ("+z", "+y")
        a = jio.project_frame_rotation("+y", "+z")
        np.testing.assert_allclose(a @ a.T, np.eye(3), atol=1e-15)
        assert np.linalg.det(a) == pytest.approx(1.0)
        np.testing.assert_allclose(proj.positions, rec.positions @ a.T, atol=1e-12)
        _, pos = jio.bvh_forward_kinematics(
            proj.skeleton.parents, proj.rotations, proj.translations
        )
        np.testing.assert_allclose(pos, proj.positions, atol=1e-12)
        left = "UpperArm_L" if "UpperArm_L" in rec.names else "LeftShoulder"
        right = "UpperArm_R" if "UpperArm_R" in rec.names else "RightShoulder"
        head = proj.positions[:, proj.index("Head"), 2]
        # the subject's right shoulder is at +x (CMU 131_01 spins round mid-way: the median frame),
        # the head above the shoulders
        across = proj.positions[:, proj.index(right)] - proj.positions[:, proj.index(left)]
        assert np.median(across[:, 0]) > 0.15 and abs(np.median(across[:, 1])) < 0.05
        assert np.all(head > proj.positions[:, proj.index(right), 2])


SMALL = """HIERARCHY
ROOT base
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
\tJOINT upper arm
\t{
\t\tOFFSET 0 -10 0
\t\tCHANNELS 1 Zrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -5 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.04
1 2 3 0 0 0 0
0 0 0 90 0 0 90
"""


def test_small_file_closed_form(tmp_path):
    """A two-bone chain in metres, CRLF line ends, a joint name with a space, one channel."""
    path = tmp_path / "small.bvh"
    path.write_bytes(SMALL.replace("\n", "\r\n").encode())
    rec = jio.read_motion(path, length_unit="m")
    assert rec.names == ("base", "upper arm", "upper arm_End")
    assert rec.fps == 25.0 and rec.num_frames == 2
    # frame 0: no rotation
    np.testing.assert_allclose(rec.positions[0], [[1, 2, 3], [1, -8, 3], [1, -13, 3]], atol=1e-12)
    # frame 1: base turned 90 deg about z (the bone (0,-10,0) -> (10,0,0)), then the arm again
    # about z by 90 deg: (0,-5,0) -> (5,0,0) -> (0,5,0)
    np.testing.assert_allclose(rec.positions[1], [[0, 0, 0], [10, 0, 0], [10, 5, 0]], atol=1e-12)
    assert rec.skeleton.rotation_orders == ("zyx", "z", "")
