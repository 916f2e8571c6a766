"""Hand/head tracking on rendered stereo sequences (jaxmocap.scene) against their ground truth.

The generator's body is not the tracker's model (``mismatch="mild"``: ellipsoid head with hair and
a neck, elongated hands with a palm root, loose sleeves) in a cluttered room; the ground truth is
its own joint centres in the left camera frame and ``hand_visible``. Checked: accuracy of the
measured head and hand centres, left/right identity through a motion in which the arms cross,
and that a hand that is hidden or leaves the view is reported as not measured within 2 frames
(and never as measured while hidden).
"""

import jax
import numpy as np
import pytest

from jaxmocap import blobs as jb, cameras as jc, images as ji


scene = pytest.importorskip("jaxmocap.scene")

_features = jax.jit(jax.vmap(ji.process_stereo, in_axes=(None, 0, 0)))
_track = jax.jit(lambda p, f, k: jb.track_blobs(p, f, key=k))


def calibrated_rig(rig):
    """The rig as a calibration file gives it: left camera at the identity (GT frame)."""
    R, T = jc.stereo_extrinsics(rig)
    l, r = rig.left, rig.right
    return jc.StereoRig.from_extrinsics(
        l.K, l.distortion, r.K, r.distortion, R, T, width=l.width, height=l.height
    )


def run(motion, seed, frames):
    sc = scene.make_scene(motion, scene.SceneConfig(mismatch="mild", seed=seed), num_frames=frames)
    pairs = [sc.frame(k) for k in range(sc.num_frames)]
    pipe = ji.ImagePipeline.from_shirt_colour(
        sc.colours["shirt"], skin=ji.skin_model_from_rgb(sc.colours["skin"])
    )
    feats = _features(pipe, np.stack([p[0] for p in pairs]), np.stack([p[1] for p in pairs]))
    params = jb.BlobParams(calibrated_rig(sc.rig))
    _, info = _track(params, feats, jax.random.key(seed))
    gt = sc.ground_truth()
    truth = gt.joints_left_cam[:, [0, 3, 6]]
    return info, truth, gt.hand_visible


def _hidden_onsets(visible):
    return [t for t in range(1, len(visible)) if visible[t - 1] and not visible[t]]


def test_accuracy_on_a_rendered_sequence():
    info, truth, visible = run("builtin:circle", 2, 90)
    pos, meas = np.asarray(info.position), np.asarray(info.measured)
    err = np.linalg.norm(pos - truth, axis=-1) * 1000
    head = err[meas[:, 0], 0]
    hands = err[:, 1:][meas[:, 1:] & visible]
    assert meas[:, 0].mean() > 0.9 and head.mean() < 15.0, head
    assert (meas[:, 1:] & visible).sum() > 0.9 * visible.sum()
    assert hands.mean() < 20.0 and np.percentile(hands, 95) < 40.0, hands
    assert not np.any(meas[:, 1:] & ~visible)


def test_identity_survives_crossing_arms_and_hidden_hand_is_flagged():
    info, truth, visible = run("builtin:cross_arms", 5, 90)
    pos, meas = np.asarray(info.position), np.asarray(info.measured)
    crossed = truth[:, 1, 0] < truth[:, 2, 0]  # the left hand is right of the right hand
    assert crossed.sum() >= 10
    own = np.linalg.norm(pos[:, 1:] - truth[:, 1:], axis=-1)
    other = np.linalg.norm(pos[:, 1:] - truth[:, [2, 1]], axis=-1)
    measured_visible = meas[:, 1:] & visible
    assert not np.any(measured_visible & (other < own)), "a hand was reported as the other one"
    assert np.any(meas[crossed, 1:]), "some crossed frames are measured"
    assert np.all(own[measured_visible] < 0.05)
    # the left hand goes behind the right forearm: not measured within 2 frames, and never
    # measured while hidden
    onsets = [(h, t) for h in range(2) for t in _hidden_onsets(visible[:, h])]
    assert onsets
    for h, t0 in onsets:
        assert not np.any(meas[t0 + 2 : t0 + 8, h + 1] & ~visible[t0 + 2 : t0 + 8, h]), (h, t0)
    assert not np.any(meas[:, 1:] & ~visible)


def test_hands_leaving_the_view_are_flagged():
    info, truth, visible = run("builtin:raise_both_arms", 2, 90)
    meas = np.asarray(info.measured)
    onsets = [(h, t) for h in range(2) for t in _hidden_onsets(visible[:, h])]
    assert len(onsets) >= 2
    for h, t0 in onsets:
        assert not np.any(meas[t0 + 2 :, h + 1] & ~visible[t0 + 2 :, h]), (h, t0)
    err = np.linalg.norm(np.asarray(info.position) - truth, axis=-1)[:, 1:]
    assert np.all(err[meas[:, 1:]] < 0.1) and np.mean(err[meas[:, 1:]]) < 0.02


def test_product_chain_never_reports_the_brown_floor_as_a_hand(tmp_path):
    # seed 0 without mismatch (the render command's defaults): dark skin, the left hand in front
    # of a brown shelf, and brown floor between the feet that fits a hand-sized box. With the
    # shirt's loose colour tolerances for skin the floor passed as skin and was reported as the
    # measured left hand (345 mm off) for 48 frames; the capture model now uses the skin model
    # (skin_model_from_rgb) and the hands' reach from their shoulders
    import jax.random as jr

    from jaxmocap import track

    out = tmp_path / "rec"
    scene.render_recording("builtin:wave", out, scene.SceneConfig(mismatch="none", seed=0), num_frames=24)
    res = track(out, key=jr.key(0))
    truth = np.load(out / "gt.npz")["joints_left_cam"][:, [3, 6]]
    meas = np.asarray(res.hands_measured)
    err = np.linalg.norm(np.asarray(res.hands_measured_pos) - truth, axis=-1) * 1000
    assert meas.mean() > 0.9
    assert np.all(err[meas] < 60.0), err[meas]


def test_arm_reach_parameters_are_checked():
    rig = calibrated_rig(scene.make_scene("builtin:wave", scene.SceneConfig(seed=0), num_frames=1).rig)
    with pytest.raises(ValueError, match="shoulders must be 2 finite 3-vectors"):
        jb.BlobParams(rig, shoulders=((0.2, 0.2, 0.0),))
    with pytest.raises(ValueError, match="arm_reach must be a finite positive number"):
        jb.BlobParams(rig, arm_reach=-1.0)


def test_still_hands_are_measured_without_depth_jumps():
    # a held pose: the grey-level match sets each frame's disparity to the hand's surface; it
    # was gated against the disparity of the blob's centre, 0.5-0.7 px away at 2 m, and about
    # one good match in eight fell back to the silhouettes (60-70 mm deeper for that frame)
    m = scene.builtin_motion("raise_both_arms", num_frames=40)
    still = m._replace(positions=np.repeat(m.positions[13:14], 24, axis=0))
    info, truth, visible = run(still, 0, 24)
    pos, meas = np.asarray(info.position)[4:, 1:], np.asarray(info.measured)[4:, 1:]
    assert meas.all() and visible[4:].all()
    spread = np.linalg.norm(pos - np.median(pos, axis=0), axis=-1) * 1000
    assert spread.max() < 25.0, spread.round(1)
