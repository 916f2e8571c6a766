"""Recording folders: write -> read round trip, streaming chunks, clear errors."""

import cv2
import numpy as np
import pytest

from jaxmocap._recording import (
    GT_JOINT_NAMES,
    GroundTruth,
    RecordingWriter,
    open_recording,
    read_ground_truth,
    write_ground_truth,
)
from jaxmocap.cameras import armar_head_rig


def _frames(n, w=640, h=480, seed=0):
    rng = np.random.default_rng(seed)
    return [(rng.integers(0, 256, (h, w, 3), dtype=np.uint8), rng.integers(0, 256, (h, w, 3), dtype=np.uint8))
            for _ in range(n)]  # fmt: skip


def _gt(n, fps=30.0, seed=0):
    rng = np.random.default_rng(seed)
    return GroundTruth(fps, GT_JOINT_NAMES, rng.normal(size=(n, 7, 3)), rng.normal(size=(n, 2, 4)),
                       rng.normal(size=(n, 2, 3)) * 0.01, rng.random((n, 2)) > 0.3)  # fmt: skip


def test_png_round_trip_and_chunks(tmp_path):
    rig = armar_head_rig()
    frames = _frames(5)
    out = tmp_path / "rec"
    with RecordingWriter(out, rig, fps=25.0) as w:
        for a, b in frames:
            w.add(a, b)
        w.set_ground_truth(_gt(5, fps=25.0))
    rec = open_recording(out)
    assert rec.num_frames == 5 and rec.fps == 25.0 and rec.source == "png"
    np.testing.assert_allclose(rec.rig.right.K, rig.right.K)
    chunks = list(rec.iter_chunks(chunk=2))
    assert [c[0] for c in chunks] == [0, 2, 4] and [len(c[1]) for c in chunks] == [2, 2, 1]
    left = np.concatenate([c[1] for c in chunks])
    right = np.concatenate([c[2] for c in chunks])
    np.testing.assert_array_equal(left, np.stack([f[0] for f in frames]))  # PNG is lossless
    np.testing.assert_array_equal(right, np.stack([f[1] for f in frames]))
    gt = rec.ground_truth
    ref = _gt(5, fps=25.0)
    np.testing.assert_array_equal(gt.joints_left_cam, ref.joints_left_cam)
    np.testing.assert_array_equal(gt.hand_visible, ref.hand_visible)
    # calib.yaml is an OpenCV FileStorage file
    fs = cv2.FileStorage(str(out / "calib.yaml"), cv2.FILE_STORAGE_READ)
    assert int(fs.getNode("image_width").real()) == 640
    assert fs.getNode("K1").mat().shape == (3, 3)
    fs.release()


def test_mp4_recording(tmp_path):
    rig = armar_head_rig()
    # smooth images survive mp4 compression closely
    base = np.zeros((480, 640, 3), np.uint8)
    cv2.circle(base, (320, 240), 80, (200, 120, 90), -1)
    with RecordingWriter(tmp_path / "v", rig, fps=30.0, video=True) as w:
        for _ in range(4):
            w.add(base, base)
    rec = open_recording(tmp_path / "v")
    assert rec.source == "mp4" and rec.num_frames == 4
    left, _ = rec.read_all()
    assert left.shape == (4, 480, 640, 3)
    assert np.abs(left.astype(int) - base.astype(int)).mean() < 4


def test_errors(tmp_path):
    rig = armar_head_rig()
    with pytest.raises(FileNotFoundError, match="recording folder not found"):
        open_recording(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no calib.yaml"):
        open_recording(tmp_path / "empty")
    out = tmp_path / "rec"
    with RecordingWriter(out, rig, fps=30.0) as w:
        a, b = _frames(1)[0]
        w.add(a, b)
        with pytest.raises(ValueError, match=r"shape \(480, 640, 3\)"):
            w.add(a[:, :, 0], b)
        with pytest.raises(ValueError, match="uint8"):
            w.add(a.astype(np.float32), b)
        with pytest.raises(ValueError, match="ground truth has 3 frames"):
            w.set_ground_truth(_gt(3))
    # an existing, non-empty output folder is refused; nothing in it is touched
    with pytest.raises(FileExistsError, match="--force"):
        RecordingWriter(out, rig, fps=30.0)
    assert (out / "left" / "000000.png").is_file()
    # different frame counts left/right
    cv2.imwrite(str(out / "left" / "000001.png"), a)
    with pytest.raises(ValueError, match="left has 2 frames but right has 1"):
        open_recording(out)
    with pytest.raises(ValueError, match="shape"):
        write_ground_truth(tmp_path / "g.npz", _gt(3)._replace(arm_angles=np.zeros((3, 2, 3))))
    np.savez(tmp_path / "bad.npz", fps=30.0)
    with pytest.raises(ValueError, match="missing keys"):
        read_ground_truth(tmp_path / "bad.npz")
    with pytest.raises(ValueError, match="NaN"):
        write_ground_truth(tmp_path / "n.npz", _gt(2)._replace(joints_left_cam=np.full((2, 7, 3), np.nan)))
