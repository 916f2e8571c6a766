"""``jaxmocap render`` and the recording folders it writes (round trip through open_recording)."""

import json

import cv2
import numpy as np

from jaxmocap._cli import main
from jaxmocap._recording import GT_JOINT_NAMES, GT_KEYS, open_recording
from jaxmocap.scene import SceneConfig, make_scene, render_recording


BANDAI = "motion/bandai/dataset-2_wave-right-hand_normal_001.bvh"


def _check_folder(out, frames):
    fs = cv2.FileStorage(str(out / "calib.yaml"), cv2.FILE_STORAGE_READ)
    assert fs.isOpened()
    assert (
        int(fs.getNode("image_width").real()) == 640
        and int(fs.getNode("image_height").real()) == 480
    )
    k1, t = fs.getNode("K1").mat(), fs.getNode("T").mat()
    fs.release()
    assert k1.shape == (3, 3) and abs(k1[0, 0] - 320 / np.tan(np.radians(30))) < 1e-6
    np.testing.assert_allclose(t.ravel(), [-0.09, 0, 0], atol=1e-9)  # 90 mm baseline
    for side in ("left", "right"):
        files = sorted((out / side).glob("*.png"))
        assert len(files) == frames
        img = cv2.imread(str(files[-1]))
        assert img.shape == (480, 640, 3)
    gt = np.load(out / "gt.npz")
    assert set(GT_KEYS) <= set(gt.files)
    assert tuple(gt["joint_names"]) == GT_JOINT_NAMES
    assert gt["joints_left_cam"].shape == (frames, 7, 3) and gt["arm_angles"].shape == (
        frames,
        2,
        4,
    )
    assert gt["shoulder_offsets"].shape == (frames, 2, 3) and gt["hand_visible"].shape == (
        frames,
        2,
    )
    # the person stands 1.5-2.5 m in front of the rig
    assert np.all((gt["joints_left_cam"][:, 0, 2] > 1.5) & (gt["joints_left_cam"][:, 0, 2] < 2.6))
    return gt


def test_render_builtin_wave_30_frames(tmp_path, capsys):
    out = tmp_path / "wave"
    assert main(["render", "--motion", "builtin:wave", "--frames", "30", "--out", str(out)]) == 0
    assert "wrote 30 stereo frames" in capsys.readouterr().out
    gt = _check_folder(out, 30)
    assert float(gt["fps"]) == 30.0
    meta = json.loads((out / "scene.json").read_text())
    assert (
        meta["motion"] == "builtin:wave" and meta["mismatch"] == "none" and meta["num_frames"] == 30
    )


def test_render_bandai_bvh_60_frames(tmp_path, shared_data):
    out = tmp_path / "bandai"
    rc = main(
        [
            "render",
            "--motion",
            str(shared_data / BANDAI),
            "--frames",
            "60",
            "--out",
            str(out),
            "--mismatch",
            "mild",
            "--seed",
            "3",
        ]
    )
    assert rc == 0
    gt = _check_folder(out, 60)
    meta = json.loads((out / "scene.json").read_text())
    assert meta["marker_set"] == "bandai_bvh" and meta["mismatch"] == "mild"
    # the right hand waves above the right elbow in the file: so it does in the ground truth
    # (camera y is down)
    j = gt["joints_left_cam"]
    assert np.any(j[:, 6, 1] < j[:, 5, 1] - 0.1)
    # the generator's own segment lengths: constant over time
    upper = np.linalg.norm(j[:, 5] - j[:, 4], axis=-1)
    np.testing.assert_allclose(upper, upper[0], rtol=1e-9)


def test_recording_round_trip(tmp_path):
    cfg = SceneConfig(mismatch="strong", seed=8, short_sleeves=True)
    out = tmp_path / "rec"
    summary = render_recording("builtin:circle", out, cfg, num_frames=6, fps=25.0)
    assert summary.num_frames == 6 and summary.render_seconds > 0
    rec = open_recording(out)
    assert rec.num_frames == 6 and rec.fps == 25.0 and rec.source == "png"
    scene = make_scene("builtin:circle", cfg, num_frames=6, fps=25.0)
    left, right = rec.read_all()
    for k in range(6):  # PNG is lossless: the images read back are the ones rendered
        a, b = scene.frame(k)
        assert np.array_equal(left[k], a) and np.array_equal(right[k], b)
    np.testing.assert_allclose(
        np.asarray(rec.rig.left.intrinsics), np.asarray(scene.rig.left.intrinsics)
    )
    gt, ref = rec.ground_truth, scene.ground_truth()
    assert gt.joint_names == GT_JOINT_NAMES and gt.fps == 25.0
    for key in ("joints_left_cam", "arm_angles", "shoulder_offsets", "hand_visible"):
        np.testing.assert_array_equal(getattr(gt, key), getattr(ref, key))
    # video output
    vid = tmp_path / "vid"
    render_recording("builtin:circle", vid, cfg, num_frames=4, video=True)
    rv = open_recording(vid)
    assert rv.source == "mp4" and rv.num_frames == 4
    lv, _ = rv.read_all()
    assert lv.shape == (4, 480, 640, 3)


def _run(argv, capsys):
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    return rc, err


def test_bad_input_gives_one_clear_line(tmp_path, capsys):
    out = str(tmp_path / "x")
    rc, err = _run(["render", "--motion", "builtin:jump", "--out", out], capsys)
    assert rc == 2 and "unknown built-in motion 'builtin:jump'" in err and "builtin:wave" in err
    assert len(err.splitlines()) == 1
    rc, err = _run(["render", "--motion", str(tmp_path / "none.bvh"), "--out", out], capsys)
    assert rc == 2 and "motion file not found" in err
    rc, err = _run(["render", "--motion", "builtin:wave", "--frames", "0", "--out", out], capsys)
    assert rc == 2 and "--frames" in err
    # a file with no frames
    empty = tmp_path / "empty.bvh"
    empty.write_text(
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition "
        "Zrotation Xrotation Yrotation\n End Site\n {\n  OFFSET 0 10 0\n }\n}\nMOTION\n"
        "Frames: 0\nFrame Time: 0.033333\n"
    )
    rc, err = _run(["render", "--motion", str(empty), "--out", out], capsys)
    assert rc == 2 and "no frames" in err and "empty.bvh" in err
    # joints no marker set knows
    odd = tmp_path / "odd.bvh"
    odd.write_text(
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition "
        "Zrotation Xrotation Yrotation\n JOINT Foo\n {\n  OFFSET 0 10 0\n  CHANNELS 3 Zrotation "
        "Xrotation Yrotation\n  End Site\n  {\n   OFFSET 0 10 0\n  }\n }\n}\nMOTION\nFrames: 2\n"
        "Frame Time: 0.033333\n0 90 0 0 0 0 0 0 0\n0 90 0 0 0 0 0 0 0\n"
    )
    rc, err = _run(["render", "--motion", str(odd), "--out", out], capsys)
    assert rc == 2 and "no built-in marker set fits" in err and "--marker-set" in err
    # a truncated file (fewer numbers than 'Frames:' promises)
    trunc = tmp_path / "trunc.bvh"
    trunc.write_text(odd.read_text().replace("Frames: 2", "Frames: 5"))
    rc, err = _run(["render", "--motion", str(trunc), "--out", out], capsys)
    assert rc == 2 and "truncated" in err and "trunc.bvh" in err
    assert not (tmp_path / "x").exists()  # nothing written on bad input


def test_existing_output_is_never_overwritten(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    keep = out / "notes.txt"
    keep.write_text("user data")
    rc, err = _run(
        ["render", "--motion", "builtin:wave", "--frames", "2", "--out", str(out)], capsys
    )
    assert rc == 2 and "exists" in err and "--force" in err
    assert (
        sorted(p.name for p in out.iterdir()) == ["notes.txt"] and keep.read_text() == "user data"
    )
    # with --force the recording is written beside the user's file, which stays untouched
    rc, _ = _run(
        ["render", "--motion", "builtin:wave", "--frames", "2", "--out", str(out), "--force"],
        capsys,
    )
    assert rc == 0 and keep.read_text() == "user data"
    assert open_recording(out).num_frames == 2


def test_too_many_frames_for_a_file(tmp_path, shared_data, capsys):
    rc, err = _run(
        [
            "render",
            "--motion",
            str(shared_data / BANDAI),
            "--frames",
            "500",
            "--out",
            str(tmp_path / "y"),
        ],
        capsys,
    )
    assert rc == 2 and "187 frames" in err
