"""The table of bad inputs (BAD_INPUTS.md): every reader on missing, empty, truncated, wrong-typed
and non-finite input raises exactly ValueError or FileNotFoundError, naming the file and what is
wrong, from our own code (never from deep inside NumPy, OpenCV, ezc3d, the XML parser or JAX).

Each case builds its input from a small valid sample (tests/reliability/samples.py), damaged in one
place; the reference is the sample itself, which every reader accepts (test_samples_are_valid).
"""

from __future__ import annotations

import json
import pathlib
import re
import struct
from collections.abc import Callable
from typing import NamedTuple

import cv2
import numpy as np
import pytest

from jaxmocap import io as jio
from jaxmocap._recording import GT_JOINT_NAMES, GroundTruth, RecordingWriter, open_recording
from jaxmocap.cameras import read_stereo_calibration
from kinematics import tree_from_simox, tree_from_urdf
from retarget import joint_map_from_dict, load_joint_map, read_mmm, robot_model

from . import samples as S


OUR_PACKAGES = ("jaxmocap", "kinematics", "retarget")


def _replace(text: str, old: str, new: str, count: int = 1) -> str:
    assert old in text, old
    return text.replace(old, new, count)


def _recording(tmp: pathlib.Path, frames=(3, 3), video=False, gt_frames=None) -> pathlib.Path:
    """A small PNG (or mp4) recording; frames = (left count, right count)."""
    out = tmp / "rec"
    rig = S.small_rig()
    rng = np.random.default_rng(0)
    with RecordingWriter(out, rig, fps=25.0, video=video) as w:
        for _ in range(max(frames)):
            img = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
            w.add(img, img)
    if not video:
        for side, n in zip(("left", "right"), frames):
            for k in range(n, max(frames)):
                (out / side / f"{k:06d}.png").unlink()
    if gt_frames is not None:
        n = gt_frames
        z = np.zeros
        gt = GroundTruth(25.0, GT_JOINT_NAMES, z((n, 7, 3)), z((n, 2, 4)), z((n, 2, 3)), z((n, 2), bool))
        from jaxmocap._recording import write_ground_truth

        write_ground_truth(out / "gt.npz", gt)
    return out


def _edit_calib(tmp: pathlib.Path, edit: Callable[[str], str]) -> bytes:
    return edit(S.calibration_bytes(tmp).decode()).encode()


def _c3d_patch(tmp, group, name, rel, value: bytes, **kw) -> bytes:
    data = bytearray(S.c3d_bytes(tmp, **kw))
    at = S.c3d_parameter(bytes(data), group, name) + rel
    data[at : at + len(value)] = value
    return bytes(data)


class Case(NamedTuple):
    id: str
    reader: str
    make: Callable[[pathlib.Path], object]  # tmp -> bytes (file content), or a path it wrote
    exc: type
    pattern: str  # regex the message must contain (besides the path)


def _mmm(old, new):
    return lambda tmp: _replace(S.MMM_LEGACY, old, new).encode()


def _urdf(old, new):
    return lambda tmp: _replace(S.URDF, old, new).encode()


def _simox(old, new):
    return lambda tmp: _replace(S.SIMOX, old, new).encode()


def _bvh(old, new):
    return lambda tmp: _replace(S.BVH, old, new).encode()


def _csv(old, new):
    return lambda tmp: _replace(S.VICON_CSV, old, new).encode()


def _calib(old, new, count=1):
    return lambda tmp: _edit_calib(tmp, lambda t: _replace(t, old, new, count))


def _calib_T(first):
    """Replace the first value of T."""
    pattern = r"(T: !!opencv-matrix\n(?:   [^\n]*\n)*?   data: \[ )[^,]+"
    return lambda tmp: _edit_calib(tmp, lambda t: re.sub(pattern, r"\g<1>" + first, t))


def _jm(edit):
    def make(tmp):
        d = S.joint_map_dict()
        edit(d)
        return json.dumps(d).encode()

    return make


def _set(path, value):
    def edit(d):
        node = d
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value

    return edit


MISSING = object()

CASES = [
    # ---------------------------------------------------------------- BVH
    Case("bvh-missing", "bvh", lambda tmp: MISSING, FileNotFoundError, "BVH file not found"),
    Case("bvh-empty", "bvh", lambda tmp: b"", ValueError, "the file is empty"),
    Case("bvh-truncated-hierarchy", "bvh", lambda tmp: S.BVH[: S.BVH.index("End Site")].encode(),
         ValueError, "truncated BVH: the file ends inside the joint 'chest'"),
    Case("bvh-truncated-motion", "bvh", lambda tmp: S.BVH.rsplit("0 92", 1)[0].encode(), ValueError,
         r"truncated BVH: 'Frames: 3' with 9 channels needs 27 numbers, the file has 18"),
    Case("bvh-text-in-motion", "bvh", _bvh("0 91 0", "0 abc 0"), ValueError,
         r"line 20: motion values must be numbers"),
    Case("bvh-nan-in-motion", "bvh", _bvh("0 91 0", "0 nan 0"), ValueError,
         "line 20: non-finite motion values must not occur"),
    Case("bvh-inf-offset", "bvh", _bvh("OFFSET 0 50 0", "OFFSET 0 inf 0"), ValueError,
         "line 8: OFFSET of joint 'chest' must be finite, got '0 inf 0'"),
    Case("bvh-bad-frame-count", "bvh", _bvh("Frames: 3", "Frames: three"), ValueError,
         "frame count must be an integer, got 'three'"),
    Case("bvh-zero-frame-time", "bvh", _bvh("Frame Time: 0.01", "Frame Time: 0"), ValueError,
         "Frame Time must be positive"),
    Case("bvh-channel-count", "bvh", _bvh("CHANNELS 3", "CHANNELS 4"), ValueError,
         "CHANNELS of joint 'chest' says 4 but lists 3 channels"),
    Case("bvh-binary", "bvh", lambda tmp: b"\x00\x01HIERARCHY\xff", ValueError,
         "not a text BVH file"),
    # ---------------------------------------------------------------- C3D
    Case("c3d-missing", "c3d", lambda tmp: MISSING, FileNotFoundError, "C3D file not found"),
    Case("c3d-empty", "c3d", lambda tmp: b"", ValueError, "the file is empty"),
    Case("c3d-too-short", "c3d", lambda tmp: S.c3d_bytes(tmp)[:700], ValueError,
         "truncated or not a C3D file"),
    Case("c3d-truncated-parameters", "c3d", lambda tmp: S.c3d_bytes(tmp, frames=200)[:1500],
         ValueError, r"not a readable C3D file \(truncated or corrupt\): the parameter section needs"),
    Case("c3d-truncated-data", "c3d", lambda tmp: S.c3d_bytes(tmp, frames=200)[:-2000], ValueError,
         r"truncated C3D: the header announces 200 frames"),
    Case("c3d-too-many-dimensions", "c3d",
         lambda tmp: _c3d_patch(tmp, "POINT", "SCALE", 1, bytes([130])), ValueError,
         r"parameter 'SCALE' at byte \d+ \(data type 4, 130 dimensions"),
    Case("c3d-record-overrun", "c3d",
         lambda tmp: _c3d_patch(tmp, "POINT", "UNITS", 2, bytes([200])), ValueError,
         r"parameter record 'UNITS' at byte \d+ \(its data runs past the next record\)"),
    Case("c3d-points-mismatch", "c3d",
         lambda tmp: _c3d_patch(tmp, "POINT", "USED", 2, struct.pack("<H", 1)), ValueError,
         "the header announces 3 3-D points, POINT:USED says 1"),
    Case("c3d-frames-mismatch", "c3d",
         lambda tmp: _c3d_patch(tmp, "POINT", "FRAMES", 2, struct.pack("<H", 7)), ValueError,
         r"the header announces 6 frames \(1..6\), POINT:FRAMES says 7"),
    Case("c3d-unknown-unit", "c3d", lambda tmp: S.c3d_bytes(tmp, units="ft"), ValueError,
         r"unknown length unit 'ft' in .*\(POINT:UNITS\)"),
    Case("c3d-nan-rate", "c3d", lambda tmp: S.c3d_bytes(tmp, rate=float("nan")), ValueError,
         r"\(POINT:RATE\): frame rate must be a positive number"),
    Case("c3d-text", "c3d", lambda tmp: b"not a c3d file at all " * 100, ValueError,
         "not a readable C3D file"),
    # ---------------------------------------------------------------- Vicon CSV
    Case("csv-missing", "csv", lambda tmp: MISSING, FileNotFoundError, "Vicon CSV file not found"),
    Case("csv-empty", "csv", lambda tmp: b"", ValueError, "the file is empty"),
    Case("csv-no-trajectories", "csv", _csv("Trajectories", "Devices"), ValueError,
         "no 'Trajectories' section"),
    Case("csv-truncated-header", "csv", lambda tmp: b"Trajectories\n100\n", ValueError,
         "truncated Vicon CSV: the file ends before the marker label row"),
    Case("csv-truncated-row", "csv", _csv("3,0,102.5,202.25,1302,112,207,1002", "3,0,102.5,202.25"),
         ValueError, r"line 8: truncated Vicon CSV: the row has 4 cells, the markers need 8"),
    Case("csv-text-value", "csv", _csv("200.25", "abc"), ValueError, "line 6: not a number: 'abc'"),
    Case("csv-inf-value", "csv", _csv("200.25", "inf"), ValueError,
         "line 6: not a finite number: 'inf'"),
    Case("csv-nan-value", "csv", _csv("200.25", "nan"), ValueError,
         "line 6: not a finite number: 'nan'"),
    Case("csv-bad-rate", "csv", _csv("\n100\n", "\nfast\n"), ValueError,
         "line 2: expected the frame rate after 'Trajectories', got 'fast'"),
    Case("csv-nan-rate", "csv", _csv("\n100\n", "\nnan\n"), ValueError,
         "line 2: frame rate must be a positive number"),
    Case("csv-unknown-unit", "csv", lambda tmp: S.VICON_CSV.replace(",mm", ",ft").encode(), ValueError,
         r"unknown length unit 'ft' in .*input.csv, line 5"),
    Case("csv-binary", "csv", lambda tmp: b"Trajectories\n\xff\xfe\x00\x81\n", ValueError,
         "not a text CSV file"),
    # ---------------------------------------------------------------- MMM XML
    Case("mmm-missing", "mmm", lambda tmp: MISSING, FileNotFoundError, "MMM motion file not found"),
    Case("mmm-empty", "mmm", lambda tmp: b"", ValueError, "the file is empty"),
    Case("mmm-truncated", "mmm", lambda tmp: S.MMM_LEGACY[:300].encode(), ValueError,
         r"not valid XML \(line \d+, column \d+\)"),
    Case("mmm-joint-count", "mmm", _mmm("<JointPosition>0.2 0.3", "<JointPosition>0.2"), ValueError,
         "frame 0: JointPosition has 1 values, expected 2"),
    Case("mmm-text-value", "mmm", _mmm("<JointPosition>0.2 0.3", "<JointPosition>0.2 abc"),
         ValueError, "JointPosition value 1 is 'abc', not a number"),
    Case("mmm-nan-value", "mmm", _mmm("<JointPosition>0.2 0.3", "<JointPosition>0.2 nan"),
         ValueError, "JointPosition value 1 is 'nan', not finite"),
    Case("mmm-inf-timestep", "mmm", _mmm("<Timestep>0.02", "<Timestep>inf"), ValueError,
         "not finite"),
    # ---------------------------------------------------------------- calibration YAML
    Case("calib-missing", "calib", lambda tmp: MISSING, FileNotFoundError,
         "calibration file not found"),
    Case("calib-empty", "calib", lambda tmp: b"", ValueError, ""),
    Case("calib-truncated", "calib", lambda tmp: S.calibration_bytes(tmp)[:200], ValueError,
         "field 'D1' must be a matrix; got a scalar or string"),
    Case("calib-missing-field", "calib", lambda tmp: re.sub(
        rb"\nT: !!opencv-matrix[^\n]*\n(   [^\n]*\n)+", b"\n", S.calibration_bytes(tmp)), ValueError,
         "missing field 'T'"),
    Case("calib-nan-K", "calib", _calib("0., 319.5", ".nan, 319.5"), ValueError,
         "field 'K1' holds non-finite values"),
    Case("calib-inf-T", "calib", _calib_T(".inf"), ValueError,
         "field 'T' holds non-finite values"),
    Case("calib-not-rotation", "calib", _calib("R: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1.",
                                               "R: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 2."),
         ValueError, "field 'R' is not a rotation matrix"),
    Case("calib-K-shape", "calib",
         _calib("K1: !!opencv-matrix\n   rows: 3\n   cols: 3", "K1: !!opencv-matrix\n   rows: 1\n   cols: 9"),
         ValueError, r"field 'K1' must be a 3x3 camera matrix; got shape \(1, 9\)"),
    Case("calib-bare-scalar", "calib", lambda tmp: b"-", ValueError,
         "top level must be a mapping"),
    Case("calib-string-width", "calib", _calib("image_width: 640", 'image_width: "wide"'), ValueError,
         "field 'image_width' must be a positive integer"),
    Case("calib-damaged-matrix", "calib", _calib("   dt: d\n", "", 1), ValueError,
         r"field 'K1' is not a valid OpenCV matrix"),
    Case("calib-T-in-mm", "calib", _calib_T("-90."), ValueError,
         "looks like millimetres"),
    Case("calib-D-count", "calib", _calib("   cols: 5\n   dt: d\n   data: [ 0., 0., 0., 0., 0. ]",
                                          "   cols: 3\n   dt: d\n   data: [ 0., 0., 0. ]"),
         ValueError, "field 'D1' must hold 4, 5 or 8 distortion coefficients"),
    # ---------------------------------------------------------------- URDF
    Case("urdf-missing", "urdf", lambda tmp: MISSING, FileNotFoundError, "URDF file not found"),
    Case("urdf-empty", "urdf", lambda tmp: b"", ValueError, "URDF is empty"),
    Case("urdf-truncated", "urdf", lambda tmp: S.URDF[:400].encode(), ValueError,
         "could not parse URDF"),
    Case("urdf-text-number", "urdf", _urdf('upper="2.5"', 'upper="far"'), ValueError,
         "could not parse URDF.*could not convert string to float: 'far'"),
    Case("urdf-nan-origin", "urdf", _urdf('xyz="0 0 0.3"', 'xyz="0 nan 0.3"'), ValueError,
         "joint 'elbow': <origin xyz> must be finite numbers"),
    Case("urdf-inf-rpy", "urdf", _urdf('rpy="0.1 0.2 0.3"', 'rpy="0.1 inf 0.3"'), ValueError,
         "joint 'elbow': <origin rpy> must be finite numbers"),
    Case("urdf-inf-axis", "urdf", _urdf('<axis xyz="0 1 0"/>', '<axis xyz="0 inf 0"/>'), ValueError,
         "joint 'shoulder': <axis xyz> must be finite numbers"),
    Case("urdf-nan-limit", "urdf", _urdf('lower="0"', 'lower="nan"'), ValueError,
         "joint 'elbow': <limit lower> must be finite numbers"),
    Case("urdf-nan-velocity", "urdf", _urdf('velocity="2"', 'velocity="nan"'), ValueError,
         "joint 'shoulder': <limit velocity> must be finite numbers"),
    Case("urdf-unknown-link", "urdf", _urdf('<child link="fore"/>', '<child link="nowhere"/>'),
         ValueError, "joint 'elbow' connects unknown links 'upper' -> 'nowhere'"),
    Case("urdf-floating-joint", "urdf", _urdf('name="elbow" type="revolute"', 'name="elbow" type="floating"'),
         ValueError, "joint 'elbow' has unsupported type 'floating'"),
    Case("urdf-two-roots", "urdf", _urdf('<link name="fore"/>', '<link name="fore"/><link name="stray"/>'),
         ValueError, "URDF must have exactly one root link"),
    # ---------------------------------------------------------------- Simox XML
    Case("simox-missing", "simox", lambda tmp: MISSING, FileNotFoundError, "Simox robot file not found"),
    Case("simox-truncated", "simox", lambda tmp: S.SIMOX[:200].encode(), ValueError,
         "not well-formed XML"),
    Case("simox-inf-translation", "simox", _simox('z="100"', 'z="inf"'), ValueError,
         "node 'Base': <Translation> attribute z='inf' is not a finite number"),
    Case("simox-nan-limit", "simox", _simox('hi="90"', 'hi="nan"'), ValueError,
         "node 'Elbow': <Limits> attribute hi='nan' is not a finite number"),
    Case("simox-text-angle", "simox", _simox('pitch="30"', 'pitch="abc"'), ValueError,
         "node 'Elbow': <rollpitchyaw> attribute pitch='abc' is not a number"),
    # ---------------------------------------------------------------- joint maps
    Case("jointmap-missing", "jointmap", lambda tmp: MISSING, FileNotFoundError,
         "is neither a shipped joint map"),
    Case("jointmap-empty", "jointmap", lambda tmp: b"", ValueError, "not valid JSON"),
    Case("jointmap-truncated", "jointmap", lambda tmp: json.dumps(S.joint_map_dict()).encode()[:500],
         ValueError, "not valid JSON"),
    Case("jointmap-not-object", "jointmap", lambda tmp: b"[1, 2]", ValueError,
         "a joint map must be a JSON object"),
    Case("jointmap-nan-offset", "jointmap", _jm(_set(("joints", 0, "offset"), float("nan"))),
         ValueError, r"joints\[0\].offset must be a finite number"),
    Case("jointmap-text-sign", "jointmap", _jm(_set(("joints", 0, "sign"), "plus")), ValueError,
         r"joints\[0\].sign must be a finite number"),
    Case("jointmap-missing-arms", "jointmap", _jm(lambda d: d.pop("arms")), ValueError,
         "missing field 'arms'"),
    Case("jointmap-unknown-robot-joint", "jointmap-robot",
         _jm(_set(("joints", 0, "robot"), "Elbow_X")), ValueError, "Elbow_X"),
    Case("jointmap-unknown-mmm-joint", "jointmap-robot",
         _jm(_set(("joints", 0, "mmm"), "LEq_joint")), ValueError, "LEq_joint"),
    Case("jointmap-axes-object", "jointmap", _jm(_set(("mmm_to_robot_axes",), {"a": 1})), ValueError,
         "mmm_to_robot_axes must be a 3x3 list"),
    Case("jointmap-joints-number", "jointmap", _jm(_set(("joints",), 1)), ValueError, "joints must be a list"),
    Case("jointmap-binary", "jointmap", lambda tmp: b"\xff\xfe{\x00", ValueError, "not a UTF-8 text file"),
    # ---------------------------------------------------------------- recording folders
    Case("rec-missing", "rec", lambda tmp: MISSING, FileNotFoundError, "recording folder not found"),
    Case("rec-no-calib", "rec", lambda tmp: (_recording(tmp) / "calib.yaml").unlink() or tmp / "rec",
         FileNotFoundError, "no calib.yaml in the recording folder"),
    Case("rec-no-streams", "rec", lambda tmp: _rm_streams(_recording(tmp)), FileNotFoundError,
         "no left/ and right/ image folders and no left.mp4/right.mp4"),
    Case("rec-missing-right", "rec", lambda tmp: _rm_tree(_recording(tmp), "right"),
         FileNotFoundError, "the right/ image folder is missing"),
    Case("rec-missing-right-mp4", "rec", lambda tmp: _rm(_recording(tmp, video=True), "right.mp4"),
         FileNotFoundError, "right.mp4 is missing"),
    Case("rec-frame-count-mismatch", "rec", lambda tmp: _recording(tmp, frames=(3, 2)), ValueError,
         "left has 3 frames but right has 2"),
    Case("rec-calib-nan", "rec", lambda tmp: _patch_calib(_recording(tmp), "0., 31.5", ".nan, 31.5"),
         ValueError, r"calib.yaml: field 'K1' holds non-finite values"),
    Case("rec-fps-nan", "rec", lambda tmp: _patch_calib(_recording(tmp), "fps: 25.", "fps: .nan"),
         ValueError, r"calib.yaml: field 'fps' must be a positive number"),
    Case("rec-fps-text", "rec", lambda tmp: _patch_calib(_recording(tmp), "fps: 25.", 'fps: "fast"'),
         ValueError, r"calib.yaml: field 'fps' must be a positive number"),
    Case("rec-unreadable-video", "rec", lambda tmp: _garbage_videos(_recording(tmp, video=True)),
         ValueError, r"left.mp4: OpenCV cannot open this video"),
    Case("rec-corrupt-png", "rec-frames", lambda tmp: _garbage_png(_recording(tmp)), ValueError,
         r"000001.png: cannot read this image"),
    Case("rec-wrong-size-png", "rec-frames", lambda tmp: _small_png(_recording(tmp)), ValueError,
         r"000002.png: image must have shape \(48, 64, 3\) \(RGB\), got \(10, 12, 3\)"),
    Case("rec-gt-frames", "rec", lambda tmp: _recording(tmp, gt_frames=2), ValueError,
         "gt.npz: ground truth has 2 frames, the images 3"),
    Case("rec-gt-corrupt", "rec", lambda tmp: _garbage_gt(_recording(tmp)), ValueError,
         r"gt.npz: not a readable .npz file"),
]


def _rm_streams(rec):
    _rm_tree(rec, "left")
    return _rm_tree(rec, "right")


def _rm_tree(rec, side):
    for p in (rec / side).iterdir():
        p.unlink()
    (rec / side).rmdir()
    return rec


def _rm(rec, name):
    (rec / name).unlink()
    return rec


def _patch_calib(rec, old, new):
    p = rec / "calib.yaml"
    p.write_text(_replace(p.read_text(), old, new))
    return rec


def _garbage_videos(rec):
    for side in ("left", "right"):
        (rec / f"{side}.mp4").write_bytes(b"\x00\x00\x00 ftypisom" + bytes(range(256)) * 4)
    return rec


def _garbage_png(rec):
    (rec / "right" / "000001.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    return rec


def _small_png(rec):
    cv2.imwrite(str(rec / "left" / "000002.png"), np.zeros((10, 12, 3), np.uint8))
    return rec


def _garbage_gt(rec):
    (rec / "gt.npz").write_bytes(b"PK\x03\x04 not really a zip")
    return rec


def _robot_model(path):
    return robot_model(load_joint_map(path))


READERS: dict[str, tuple[str, Callable]] = {
    "bvh": (".bvh", jio.read_bvh),
    "c3d": (".c3d", jio.read_c3d),
    "csv": (".csv", jio.read_vicon_csv),
    "mmm": (".xml", read_mmm),
    "calib": (".yaml", read_stereo_calibration),
    "urdf": (".urdf", tree_from_urdf),
    "simox": (".xml", tree_from_simox),
    "jointmap": (".json", load_joint_map),
    "jointmap-robot": (".json", _robot_model),
    "rec": ("", open_recording),
    "rec-frames": ("", lambda p: open_recording(p).read_all()),
}

# Inputs the retarget package (not ours to edit) does not yet reject cleanly: reported, strict
# xfail so that the marker has to go when they are fixed.
RETARGET_OPEN: dict[str, str] = {}  # all fixed


def raise_from_reader(reader: str, path: pathlib.Path):
    """Call the reader; return the ExceptionInfo of what it raised (or fail if nothing)."""
    fn = READERS[reader][1]
    with pytest.raises(Exception) as info:
        fn(path)
    return info


def check_clean_error(info, path: pathlib.Path, allowed=(ValueError, FileNotFoundError)):
    """Exactly ValueError/FileNotFoundError, message names the file, raised in our code."""
    err = info.value
    assert type(err) in allowed, f"{type(err).__name__}: {err}"
    assert str(path) in str(err) or path.name in str(err), f"message does not name {path}: {err}"
    innermost = str(info.traceback[-1].path)
    assert any(f"/{pkg}/" in innermost for pkg in OUR_PACKAGES), (
        f"raised from {innermost}, not from our code: {err}"
    )


def materialise(case: Case, tmp: pathlib.Path) -> pathlib.Path:
    made = case.make(tmp)
    if isinstance(made, pathlib.Path):
        return made
    path = tmp / f"input{READERS[case.reader][0]}"
    if made is MISSING:
        return tmp / f"absent{READERS[case.reader][0]}"
    path.write_bytes(made)
    return path


@pytest.mark.parametrize(
    "case",
    [pytest.param(c, id=c.id, marks=[pytest.mark.xfail(strict=True, reason=RETARGET_OPEN[c.id])]
                  if c.id in RETARGET_OPEN else []) for c in CASES],
)
def test_bad_input(case: Case, tmp_path):
    path = materialise(case, tmp_path)
    info = raise_from_reader(case.reader, path)
    check_clean_error(info, path, allowed=(case.exc,))
    assert re.search(case.pattern, str(info.value), re.DOTALL), str(info.value)


def test_samples_are_valid(tmp_path):
    """The undamaged samples read, with finite values: every failure above is the damage's."""
    bvh = tmp_path / "s.bvh"
    bvh.write_bytes(S.bvh_bytes())
    assert np.all(np.isfinite(jio.read_bvh(bvh).positions))
    csv = tmp_path / "s.csv"
    csv.write_bytes(S.vicon_csv_bytes())
    rec = jio.read_vicon_csv(csv)
    assert rec.positions.shape == (3, 2, 3) and np.isnan(rec.positions[1, 1]).all()
    c3d = tmp_path / "s.c3d"
    c3d.write_bytes(S.c3d_bytes(tmp_path))
    np.testing.assert_allclose(jio.read_c3d(c3d).positions[1, 0], [0.002, 0.020, 0.038])
    mmm = tmp_path / "s.xml"
    mmm.write_bytes(S.mmm_bytes())
    assert read_mmm(mmm).joint_angles.shape == (2, 2)
    calib = tmp_path / "s.yaml"
    calib.write_bytes(S.calibration_bytes(tmp_path))
    assert read_stereo_calibration(calib).left.image_size == (640, 480)
    urdf = tmp_path / "s.urdf"
    urdf.write_bytes(S.urdf_bytes())
    assert tree_from_urdf(urdf).joint_names == ("shoulder", "elbow")
    simox = tmp_path / "s_simox.xml"
    simox.write_text(S.SIMOX)
    np.testing.assert_allclose(tree_from_simox(simox).upper, [np.pi / 2])
    jm = tmp_path / "s.json"
    jm.write_text(json.dumps(S.joint_map_dict()))
    assert robot_model(load_joint_map(jm)).num_joints > 0
    assert joint_map_from_dict(S.joint_map_dict()).name == "armar3b"
    folder = _recording(tmp_path, gt_frames=3)
    left, right = open_recording(folder).read_all()
    assert left.shape == (3, 48, 64, 3)


def test_table_lists_every_case():
    """BAD_INPUTS.md has one row per case id (and no stale rows)."""
    text = (pathlib.Path(__file__).parent / "BAD_INPUTS.md").read_text()
    listed = set(re.findall(r"^\| `([A-Za-z0-9-]+)` \|", text, re.MULTILINE))
    assert listed == {c.id for c in CASES}, (
        sorted(listed - {c.id for c in CASES}), sorted({c.id for c in CASES} - listed)
    )
