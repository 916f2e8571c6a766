"""read_motion: dispatch by extension and clear errors for bad files (written to tmp_path)."""

import numpy as np
import pytest

from jaxmocap import io as jio

BVH = """HIERARCHY
ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT chest
  {
    OFFSET 0 50 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 40 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.01
0 90 0 0 0 0 0 0 0
0 91 0 0 0 0 10 0 0
0 92 0 0 0 0 20 0 0
"""


def test_dispatch(tmp_path, shared_data):
    path = tmp_path / "ok.BVH"  # extensions in any case
    path.write_text(BVH)
    rec = jio.read_motion(path, length_unit="cm")
    assert rec.format == "bvh" and rec.num_frames == 3 and rec.fps == 100.0
    assert rec.names == ("hips", "chest", "chest_End")
    s, c = np.sin(np.radians(20)), np.cos(np.radians(20))
    np.testing.assert_allclose(
        rec.positions[2], [[0, 0.92, 0], [0, 1.42, 0], [-0.4 * s, 1.42 + 0.4 * c, 0]], atol=1e-12
    )
    assert (
        jio.read_motion(shared_data / "motion" / "c3d" / "ezc3d-testFiles_Vicon.c3d").format
        == "c3d"
    )
    assert (
        jio.read_motion(shared_data / "motion" / "ue_adl" / "ADL001_static.csv").format
        == "vicon_csv"
    )


def test_unknown_extension_and_missing(tmp_path):
    path = tmp_path / "motion.trc"
    path.write_text("PathFileType 4")
    with pytest.raises(
        ValueError, match=r"unknown motion file extension '\.trc'; supported: \.bvh, \.c3d, \.csv"
    ):
        jio.read_motion(path)
    with pytest.raises(ValueError, match="extension '\\(none\\)'"):
        jio.read_motion(tmp_path / "motion")
    for ext in (".bvh", ".c3d", ".csv"):
        with pytest.raises(FileNotFoundError, match="motion file not found: .*absent"):
            jio.read_motion(tmp_path / f"absent{ext}")
    folder = tmp_path / "folder.bvh"
    folder.mkdir()
    with pytest.raises(ValueError, match="is a directory"):
        jio.read_motion(folder)


@pytest.mark.parametrize("ext", [".bvh", ".c3d", ".csv"])
def test_empty(tmp_path, ext):
    path = tmp_path / f"empty{ext}"
    path.write_bytes(b"")
    with pytest.raises(ValueError, match="the file is empty"):
        jio.read_motion(path)
    path.write_text("\n \n")
    with pytest.raises(ValueError, match="empty|truncated or not a C3D"):
        jio.read_motion(path)


def test_bvh_no_frames(tmp_path):
    path = tmp_path / "none.bvh"
    path.write_text(BVH.split("Frames:")[0] + "Frames: 0\nFrame Time: 0.01\n")
    with pytest.raises(ValueError, match=r"has no frames \('Frames: 0'\)"):
        jio.read_motion(path)


def test_bvh_truncated(tmp_path, shared_data):
    text = (
        shared_data / "motion" / "bandai" / "dataset-2_raise-up-right-hand_normal_001.bvh"
    ).read_text()
    path = tmp_path / "cut.bvh"
    path.write_text(text[: len(text) // 2])  # in the middle of the motion
    with pytest.raises(
        ValueError, match=r"truncated BVH: 'Frames: 59' with 132 channels needs 7788 numbers"
    ):
        jio.read_motion(path)
    path.write_text(text[: text.index("Frame Time")])  # after the Frames: line
    with pytest.raises(ValueError, match="truncated BVH: the file ends before 'Frame Time:'"):
        jio.read_motion(path)
    path.write_text(text[:1500])  # inside the hierarchy
    with pytest.raises(ValueError, match=r"truncated BVH: the file ends inside the joint '\w+'"):
        jio.read_motion(path)
    lines = BVH.splitlines()
    path.write_text("\n".join(lines[:-1]) + "\n")  # a whole frame missing
    with pytest.raises(ValueError, match=r"has 18 \(2 complete frames\)"):
        jio.read_motion(path)


def test_bvh_malformed(tmp_path):
    path = tmp_path / "bad.bvh"
    cases = [
        (BVH.replace("HIERARCHY", "HIERARCHIE"), "line 1: a BVH file starts with 'HIERARCHY'"),
        (BVH.replace("CHANNELS 3 Zrotation", "CHANNELS 4 Zrotation"), "says 4 but lists 3"),
        (BVH.replace("Yrotation\n    End", "Wrotation\n    End"), "unknown channel 'Wrotation'"),
        (
            BVH.replace("OFFSET 0 50 0", "OFFSET 0 fifty 0"),
            "line 8: OFFSET of joint 'chest' must be numbers",
        ),
        (BVH.replace("JOINT chest", "JOINT hips"), "joint names must be unique, repeated: hips"),
        (BVH.replace("Frame Time: 0.01", "Frame Time: 0"), "Frame Time must be positive"),
        (BVH.replace("0 92 0 0 0 0 20 0 0", "0 92 0 0 0 0 20 0 0 7"), "more than 'Frames: 3'"),
        (BVH.replace("0 92 0 0", "0 nan 0 0"), "non-finite"),
        (BVH.replace("0 92 0 0", "0 9x2 0 0"), "line 21: motion values must be numbers"),
    ]
    for text, message in cases:
        path.write_text(text)
        with pytest.raises(ValueError, match=message):
            jio.read_motion(path)
    path.write_text(BVH)
    with pytest.raises(ValueError, match="unknown length unit 'yard'"):
        jio.read_motion(path, length_unit="yard")
    path.write_bytes(b"\x00\x01binary" * 20)
    with pytest.raises(ValueError, match="not a text BVH file"):
        jio.read_motion(path)
    # spacing variants of the MOTION header are read
    path.write_text(
        BVH.replace("Frames: 3", "Frames:3").replace("Frame Time: 0.01", "Frame  Time:\t0.01")
    )
    assert jio.read_motion(path, length_unit="cm").num_frames == 3
