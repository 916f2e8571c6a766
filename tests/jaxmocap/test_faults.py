"""Fault injection of the scene generator: each fault changes exactly its frames and pixels.

The references are the clean scene of the same seed (bit-identical outside a fault), the
generator's label layers (which pixels are the hand or the body), and closed forms of the faults
(all-0 / all-255 frames, the gain of a lighting step on the mean level).
"""

import json

import cv2
import numpy as np
import pytest

from jaxmocap._cli import main
from jaxmocap._recording import open_recording
from jaxmocap.scene import (
    PART,
    Fault,
    SceneConfig,
    _generate as generate,
    check_faults,
    make_scene,
    parse_fault,
    render_recording,
)


N = 8
BASE = dict(mismatch="none", seed=4, distance=2.0)
FAULTS = (
    Fault("hide_hand", 1, 3, hand="right"),
    Fault("leave_view", 3, 4),
    Fault("black", 4, 5),
    Fault("saturated", 5, 6),
    Fault("lighting_step", 6, None, gain=0.6),
)


@pytest.fixture(scope="module")
def scenes():
    clean = make_scene("builtin:wave", SceneConfig(**BASE), num_frames=N)
    faulty = make_scene("builtin:wave", SceneConfig(**BASE, faults=FAULTS), num_frames=N)
    return clean, faulty


def _far_from(mask: np.ndarray, px: int) -> np.ndarray:
    """Pixels farther than ``px`` from ``mask`` (where a change may not reach)."""
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * px + 1, 2 * px + 1))
    return cv2.dilate(mask.astype(np.uint8), k) == 0


def test_frames_outside_faults_are_bit_identical(scenes):
    clean, faulty = scenes
    for k in (0,):
        for a, b in zip(clean.frame(k), faulty.frame(k)):
            np.testing.assert_array_equal(a, b)


def test_hide_hand_covers_only_the_hand(scenes):
    clean, faulty = scenes
    k = 2
    lab = clean.layers(k).label
    for cam, (a, b) in enumerate(zip(clean.frame(k), faulty.frame(k))):
        hand = lab[cam] == PART["r_hand"]
        assert hand.sum() > 50, "the hand must be in view for this test"
        # margin 4 px + blur kernel radius 1 px: nothing changes farther away
        far = _far_from(hand, 4 + 2)
        np.testing.assert_array_equal(a[far], b[far])
        # the other hand is untouched
        other = lab[cam] == PART["l_hand"]
        np.testing.assert_array_equal(a[other & far], b[other & far])
        # skin is reddish (R - B > 30 levels); the occluder is grey (|R - B| small)
        core = hand & _far_from(~hand, 2)
        ca, cb = a[core].astype(float), b[core].astype(float)
        assert np.mean(ca[:, 0] - ca[:, 2]) > 30.0
        assert abs(np.mean(cb[:, 0] - cb[:, 2])) < 10.0


def test_leave_view_removes_the_body(scenes):
    clean, faulty = scenes
    k = 3
    lab = clean.layers(k).label
    for cam, (a, b) in enumerate(zip(clean.frame(k), faulty.frame(k))):
        body = lab[cam] > 0
        far = _far_from(body, 2)
        np.testing.assert_array_equal(a[far], b[far])
        core = body & _far_from(~body, 2)
        diff = np.abs(a[core].astype(int) - b[core]).sum(-1)
        assert np.mean(diff > 30) > 0.9  # the room behind the person differs from the person


def test_blank_frames(scenes):
    _, faulty = scenes
    for img in faulty.frame(4):
        assert img.dtype == np.uint8 and img.max() == 0
    for img in faulty.frame(5):
        assert img.min() == 255


def test_lighting_step_scales_the_image(scenes):
    clean, faulty = scenes
    for k in (6, 7):
        for a, b in zip(clean.frame(k), faulty.frame(k)):
            # v -> 0.6 v before the sensor noise (zero mean): the mean level scales by 0.6
            assert b.mean() / a.mean() == pytest.approx(0.6, rel=0.03)


def test_ground_truth_marks_hidden_hands(scenes):
    clean, faulty = scenes
    vc, vf = clean.hand_visible(), faulty.hand_visible()
    assert vc[1:6].all(), "both hands visible in the clean frames used here"
    expected = vc.copy()
    expected[1:3, 1] = False  # hide_hand right
    expected[3:6, :] = False  # leave_view, black, saturated
    np.testing.assert_array_equal(vf, expected)


def test_faulty_scene_is_deterministic(scenes):
    _, faulty = scenes
    again = make_scene("builtin:wave", SceneConfig(**BASE, faults=FAULTS), num_frames=N)
    for k in (2, 3, 6):
        for a, b in zip(faulty.frame(k), again.frame(k)):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "fault, match",
    [
        (Fault("smoke", 0, 2), "unknown kind 'smoke'"),
        (Fault("black", 8, 9), "start must be a frame in \\[0, 8\\)"),
        (Fault("black", 3, 3), "stop must be None or an int in \\(3, 8\\]"),
        (Fault("black", 3, 9), "stop must be None or an int"),
        (Fault("hide_hand", 0, 2, hand="middle"), "hand must be 'left', 'right' or 'both'"),
        (Fault("lighting_step", 0, None, gain=-1.0), "gain must be a number in \\[0, 10\\]"),
        (Fault("hide_hand", 0, 2, colour=(0, 0, 300)), "colour must be three ints"),
    ],
)
def test_bad_faults_are_refused(fault, match):
    with pytest.raises(ValueError, match=match) as e:
        check_faults((fault,), N)
    assert str(e.value).startswith("fault 0")


def test_bad_fault_sequence_is_refused():
    with pytest.raises(ValueError, match="a single Fault"):
        check_faults(Fault("black", 0, 1), N)
    with pytest.raises(ValueError, match="fault 1: must be a jaxmocap.scene.Fault"):
        check_faults((Fault("black", 0, 1), ("black", 0, 1)), N)


def test_render_writes_faults_and_is_atomic(tmp_path, monkeypatch):
    fs = (Fault("black", 1, 2),)
    out = tmp_path / "rec"
    render_recording("builtin:wave", out, SceneConfig(**BASE, faults=fs), num_frames=3)
    meta = json.loads((out / "scene.json").read_text())
    assert meta["faults"] == [{"kind": "black", "start": 1, "stop": 2}]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec"]  # no temporary folder left
    assert len(list((out / "left").iterdir())) == 3

    # an interrupted render leaves no folder that looks like a recording, and no temporary one
    calls = {"n": 0}
    frame = generate.Scene.frame

    def interrupted(self, k, **kw):
        calls["n"] += 1
        if calls["n"] > 2:
            raise KeyboardInterrupt
        return frame(self, k, **kw)

    monkeypatch.setattr(generate.Scene, "frame", interrupted)
    with pytest.raises(KeyboardInterrupt):
        render_recording("builtin:wave", tmp_path / "cut", SceneConfig(**BASE), num_frames=3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec"]
    # an existing empty folder is filled (renamed into place) only when complete
    (tmp_path / "empty").mkdir()
    calls["n"] = -100
    render_recording("builtin:wave", tmp_path / "empty", SceneConfig(**BASE), num_frames=2)
    assert (tmp_path / "empty" / "gt.npz").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "rec"]


def test_parse_fault():
    assert parse_fault("hide_hand:15:25,hand=left") == Fault("hide_hand", 15, 25, hand="left")
    assert parse_fault("lighting_step:30:,gain=0.5,offset=-8") == Fault(
        "lighting_step", 30, None, gain=0.5, offset=-8.0
    )
    assert parse_fault("black:3") == Fault("black", 3)
    assert parse_fault("hide_hand:1:2,colour=0/0/255,margin=2").colour == (0, 0, 255)
    for bad, match in (("x", "expected KIND:START"), ("black:a", "must be integers"),
                       ("black:1:2,foo=3", "unknown key 'foo'"), ("black:1:2,gain=x", "bad value")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            parse_fault(bad)


def test_render_command_faults(tmp_path, capsys):
    out = tmp_path / "rec"
    argv = ["render", "--motion", "builtin:wave", "--frames", "3", "--out", str(out)]
    # a fault outside the recording is refused before anything is written
    assert main([*argv, "--fault", "black:5:6"]) != 0
    assert "fault 0 (black): start must be a frame in [0, 3)" in capsys.readouterr().err
    assert not out.exists()
    assert main([*argv, "--fault", "saturated:2", "--fault", "black:0:1"]) == 0
    meta = json.loads((out / "scene.json").read_text())
    assert [f["kind"] for f in meta["faults"]] == ["saturated", "black"]
    rec = open_recording(out)
    left, right = rec.read_all()
    assert left[0].max() == 0 and right[2].min() == 255 and 0 < left[1].mean() < 255
