"""``jaxmocap live``: online tracking of two videos, UDP stream and CSV agree, bad sources refused."""

import numpy as np
import pytest

from jaxmocap._cli import main
from jaxmocap._live import LIVE_FIELDS, run_live
from jaxmocap._recording import open_recording
from jaxmocap.cameras import armar_head_rig, write_stereo_calibration
from jaxmocap.scene import SceneConfig, builtin_motion, render_recording


@pytest.fixture(scope="module")
def video_recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("live") / "rec"
    render_recording(builtin_motion("wave", num_frames=4), out, SceneConfig(seed=1), num_frames=4, video=True)
    return out


def test_live_streams_every_frame_in_order(video_recording, tmp_path):
    from retarget import UdpReceiver

    rec = open_recording(video_recording)
    colours = __import__("json").loads((video_recording / "scene.json").read_text())["colours_rgb"]
    csv = tmp_path / "live.csv"
    with UdpReceiver(timeout=2.0) as rx:
        stats = run_live(str(video_recording / "left.mp4"), str(video_recording / "right.mp4"),
                         str(video_recording / "calib.yaml"), shirt_rgb=colours["shirt"],
                         skin_rgb=colours["skin"], particles=16, udp_port=rx.port, csv_path=str(csv),
                         report=lambda *_: None)  # fmt: skip
        packets = rx.receive_many(4, timeout=2.0)
        assert rx.stats().lost == 0
    assert stats["frames"] == 4
    assert [p.seq for p in packets] == [0, 1, 2, 3]
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    header = csv.read_text().splitlines()[0].split(",")
    assert header == ["frame", *LIVE_FIELDS]
    assert table.shape == (4, 1 + len(LIVE_FIELDS))
    sent = np.stack([p.values for p in packets])
    np.testing.assert_allclose(table[:, 1:], sent, rtol=1e-5, atol=1e-6)
    assert np.all(np.isfinite(sent))
    # the head comes from the blob tracker, found automatically on the first frame (its accuracy
    # is tested with the blob tracker; here: it is the head, not a hand or the background)
    head_gt = rec.ground_truth.joints_left_cam[:4, 0]
    head = sent[:, LIVE_FIELDS.index("head_x_m"):LIVE_FIELDS.index("head_z_m") + 1]
    assert np.max(np.linalg.norm(head - head_gt, axis=-1)) < 0.1
    assert not list(tmp_path.glob("*.part"))


def test_live_bad_sources(video_recording, tmp_path, capsys):
    calib = str(video_recording / "calib.yaml")
    left = str(video_recording / "left.mp4")
    base = ["live", "--calib", calib, "--shirt-rgb", "40,60,160"]
    assert main([*base, "--left", str(tmp_path / "nope.mp4"), "--right", left]) == 2
    assert "no such video file" in capsys.readouterr().err
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"not a video at all")
    assert main([*base, "--left", junk.as_posix(), "--right", left]) == 2
    err = capsys.readouterr().err.strip()
    assert "junk.mp4" in err and len(err.splitlines()) == 1
    # calibration for another image size
    other = tmp_path / "calib_small.yaml"
    rig = armar_head_rig(width=320, height=240)
    write_stereo_calibration(other, rig)
    assert main(["live", "--calib", str(other), "--shirt-rgb", "40,60,160", "--left", left, "--right", left]) == 2
    assert "calibration says 320x240" in capsys.readouterr().err
    # an existing CSV is kept
    keep = tmp_path / "keep.csv"
    keep.write_text("user data")
    assert main([*base, "--left", left, "--right", left, "--csv", str(keep)]) == 2
    assert keep.read_text() == "user data"


def test_online_step_is_capture_step_with_the_model_built_in(video_recording):
    import json

    import jax
    import jax.random as jr

    from jaxmocap import CaptureModel, capture_init, capture_step, online_step
    from jaxmocap.tracker import TrackerConfig

    rec = open_recording(video_recording)
    colours = json.loads((video_recording / "scene.json").read_text())["colours_rgb"]

    def model(shirt=colours["shirt"]):
        return CaptureModel.create(rec.rig, shirt_rgb=shirt, skin_rgb=colours["skin"],
                                   config=TrackerConfig(num_particles=16))  # fmt: skip

    m = model()
    step = online_step(m)
    # one compiled program per model value: an equal model rebuilt reuses it, another does not
    assert online_step(model()) is step
    assert online_step(model((200, 30, 30))) is not step
    lefts, rights = rec.read_all()
    key = jr.key(3)
    ours = theirs = capture_init(m, lefts[0], rights[0], key=jr.key(1))
    reference = jax.jit(capture_step)
    for k in range(len(lefts)):
        ours, out = step(ours, lefts[k], rights[k], key, k)
        theirs, ref = reference(m, theirs, lefts[k], rights[k], key=jr.fold_in(key, k))
        # the same frame (keys folded alike); constants folded into the program may move last bits
        np.testing.assert_allclose(out.head, ref.head, atol=1e-5)
        np.testing.assert_allclose(out.hands_measured_pos, ref.hands_measured_pos, atol=1e-5)
        np.testing.assert_allclose(out.elbows, ref.elbows, atol=1e-3)
    with pytest.raises(ValueError, match="traced"):
        jax.jit(online_step)(m)
