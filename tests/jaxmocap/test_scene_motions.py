"""Built-in motions: minimum-jerk timing, arm-angle geometry, recordings like the file readers'."""

import math

import numpy as np
import pytest

from jaxmocap.io import MotionRecording, extract_upper_body
from jaxmocap.scene import (
    ANGLE_RANGES_DEG,
    BUILTIN_MOTIONS,
    BUILTIN_POINT_NAMES,
    arm_angles_from_directions,
    arm_directions,
    builtin_arm_angles,
    builtin_marker_set,
    builtin_motion,
    builtin_period,
    minimum_jerk,
)
from jaxmocap.scene._motions import FOREARM, HAND, UPPER_ARM


def test_minimum_jerk_is_the_boundary_quintic():
    tau = np.linspace(0.0, 1.0, 201)
    s = minimum_jerk(tau)
    # the quintic with s(0)=0, s(1)=1 and zero first and second derivatives at both ends, solved
    # here as a linear system (independent of the closed form in the code)
    rows = []
    for x in (0.0, 1.0):
        rows += [
            [x**k for k in range(6)],
            [k * x ** (k - 1) if k else 0 for k in range(6)],
            [k * (k - 1) * x ** (k - 2) if k > 1 else 0 for k in range(6)],
        ]
    coef = np.linalg.solve(np.array(rows, float), np.array([0, 0, 0, 1, 0, 0], float))
    np.testing.assert_allclose(s, np.polyval(coef[::-1], tau), atol=1e-12)
    assert minimum_jerk(-1.0) == 0.0 and minimum_jerk(2.0) == 1.0
    # velocity and acceleration vanish at the ends (finite differences)
    h = 1e-4
    assert abs((minimum_jerk(h) - minimum_jerk(0.0)) / h) < 1e-6
    assert abs((minimum_jerk(1.0) - minimum_jerk(1.0 - h)) / h) < 1e-6


def test_arm_directions_closed_form_cases():
    d = np.radians
    # right arm abducted 90 deg in the frontal plane points to the subject's right (+x)
    up, fo = arm_directions(d([0.0, 90.0, 0.0, 0.0]), 1.0)
    np.testing.assert_allclose(up, [1, 0, 0], atol=1e-12)
    # forward flexion 90 deg, elbow bent 90 deg: upper arm forward, forearm up
    up, fo = arm_directions(d([90.0, 90.0, 0.0, 90.0]), 1.0)
    np.testing.assert_allclose(up, [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(fo, [0, 0, 1], atol=1e-12)
    # hanging arm, elbow bent 90 deg: forearm forward; with 90 deg external rotation: lateral
    _, fo = arm_directions(d([0.0, 0.0, 0.0, 90.0]), 1.0)
    np.testing.assert_allclose(fo, [0, 1, 0], atol=1e-12)
    _, fo = arm_directions(d([0.0, 0.0, 90.0, 90.0]), 1.0)
    np.testing.assert_allclose(fo, [1, 0, 0], atol=1e-12)
    _, fo = arm_directions(d([0.0, 0.0, 90.0, 90.0]), -1.0)
    np.testing.assert_allclose(fo, [-1, 0, 0], atol=1e-12)


def test_arm_directions_round_trip_and_mirror():
    rng = np.random.default_rng(3)
    n = 500
    ang = np.radians(
        np.stack(
            [
                rng.uniform(-40, 140, n),
                rng.uniform(10, 170, n),
                rng.uniform(-90, 90, n),
                rng.uniform(5, 145, n),
            ],
            -1,
        )
    )
    for side in (1.0, -1.0):
        up, fo = arm_directions(ang, side)
        np.testing.assert_allclose(np.linalg.norm(up, axis=-1), 1.0, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(fo, axis=-1), 1.0, atol=1e-12)
        np.testing.assert_allclose(
            np.degrees(np.arccos(np.clip(np.sum(up * fo, -1), -1, 1))),
            np.degrees(ang[:, 3]),
            atol=1e-6,
        )
        back = arm_angles_from_directions(up, fo, side)
        np.testing.assert_allclose(back, ang, atol=1e-7)
    # left arm = mirror image of the right arm in x
    ur, fr = arm_directions(ang, 1.0)
    ul, fl = arm_directions(ang, -1.0)
    mirror = np.array([-1.0, 1.0, 1.0])
    np.testing.assert_allclose(ul, ur * mirror, atol=1e-12)
    np.testing.assert_allclose(fl, fr * mirror, atol=1e-12)


@pytest.mark.parametrize("name", BUILTIN_MOTIONS)
def test_builtin_motion_is_a_recording(name):
    h = 1.8
    rec = builtin_motion(name, fps=30.0, height=h)
    assert isinstance(rec, MotionRecording)
    n = int(round(builtin_period(name) * 30.0))
    assert rec.num_frames == n and rec.positions.shape == (n, len(BUILTIN_POINT_NAMES), 3)
    assert rec.fps == 30.0 and rec.source == f"builtin:{name}" and rec.format == "builtin"
    assert rec.up_axis == "+z" and rec.forward_axis == "+y" and rec.names == BUILTIN_POINT_NAMES
    assert np.all(np.isfinite(rec.positions))
    idx = {k: i for i, k in enumerate(rec.names)}
    for s in "lr":
        sh, el, wr, ha = (
            rec.positions[:, idx[f"{s}_{j}"]] for j in ("shoulder", "elbow", "wrist", "hand")
        )
        # bone lengths constant over time and equal to Winter's fractions of the height
        np.testing.assert_allclose(np.linalg.norm(el - sh, axis=-1), UPPER_ARM * h, rtol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(wr - el, axis=-1), FOREARM * h, rtol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(ha - wr, axis=-1), 0.5 * HAND * h, rtol=1e-12)
        # the subject's right is +x: the right shoulder has x > 0
        assert np.all(sh[:, 0] * (1 if s == "r" else -1) > 0.15)
    # joint angles inside the anatomical ranges, start and end at rest
    ang = np.degrees(rec.metadata["arm_angles"])
    for k, key in enumerate(("plane", "elevation", "rotation", "flexion")):
        lo, hi = ANGLE_RANGES_DEG[key]
        assert ang[..., k].min() >= lo - 1e-9 and ang[..., k].max() <= hi + 1e-9
    np.testing.assert_allclose(ang[0], ang[-1], atol=0.05)
    # human-like smoothness: joint speeds stay below 360 deg/s, accelerations are continuous
    vel = np.diff(ang, axis=0) * 30.0
    assert np.abs(vel).max() < 360.0
    acc = np.diff(vel, axis=0) * 30.0
    assert np.abs(np.diff(acc, axis=0)).max() * 30.0 < 2e5
    # the tracker's points through the built-in marker set are the recording's points
    pts, present = extract_upper_body(rec, builtin_marker_set())
    assert present.all()
    np.testing.assert_array_equal(pts[:, 3], rec.positions[:, idx["l_hand"]])
    np.testing.assert_array_equal(pts[:, 0], rec.positions[:, idx["head"]])


def test_any_frame_count_and_rate_repeats_the_cycle():
    period = builtin_period("wave")
    rec = builtin_motion("builtin:wave", num_frames=7, fps=13.0)
    assert rec.num_frames == 7 and rec.fps == 13.0
    t = np.array([0.3, 1.7, 2.9])
    np.testing.assert_allclose(
        builtin_arm_angles("wave", t), builtin_arm_angles("wave", t + period), atol=1e-12
    )
    long = builtin_motion("wave", num_frames=400, fps=50.0)
    assert long.num_frames == 400 and np.all(np.isfinite(long.positions))


def test_wave_moves_the_right_forearm_above_the_elbow():
    rec = builtin_motion("wave", fps=30.0)
    idx = {k: i for i, k in enumerate(rec.names)}
    el, ha = rec.positions[:, idx["r_elbow"]], rec.positions[:, idx["r_hand"]]
    up = ha[:, 2] > el[:, 2] + 0.15
    assert up.sum() > 60  # two seconds of waving with the hand well above the elbow
    # the hand swings sideways while it is up (three waves: x goes back and forth)
    x = ha[up, 0]
    assert x.max() - x.min() > 0.15
    assert np.sum(np.abs(np.diff(np.sign(np.diff(x))))) >= 8
    # the left arm stays at rest
    np.testing.assert_allclose(
        rec.positions[:, idx["l_hand"]] - rec.positions[0, idx["l_hand"]], 0.0, atol=1e-12
    )


def test_cross_arms_passes_in_front_of_face_and_body():
    h = 1.75
    rec = builtin_motion("cross_arms", fps=30.0, height=h)
    idx = {k: i for i, k in enumerate(rec.names)}
    head, rh, lh = (rec.positions[:, idx[k]] for k in ("head", "r_hand", "l_hand"))
    near_face = (np.abs(rh[:, 0] - head[:, 0]) < 0.05) & (np.abs(rh[:, 2] - head[:, 2]) < 0.06)
    in_front = rh[:, 1] - head[:, 1] > 0.044 * h + 0.05  # beyond the face surface
    assert np.sum(near_face & in_front) >= 10
    crossed = (rh[:, 0] < -0.1) & (lh[:, 0] > 0.1)
    assert np.sum(crossed) >= 10
    # crossed hands are in front of the chest (chest front ~0.062 H ahead of the shoulders)
    assert np.all(rh[crossed, 1] > 0.062 * h + 0.05) and np.all(lh[crossed, 1] > 0.062 * h + 0.05)


def test_shoulders_rise_with_the_arms():
    rec = builtin_motion("raise_both_arms", fps=30.0)
    idx = {k: i for i, k in enumerate(rec.names)}
    for s in "lr":
        z = rec.positions[:, idx[f"{s}_shoulder"], 2]
        assert z.max() - z[0] > 0.04  # the girdle lifts the shoulder by several centimetres
        assert abs(z[-1] - z[0]) < 1e-3
        # the clavicle keeps its length (rotation about the sternoclavicular pivot)
        d = np.linalg.norm(
            rec.positions[:, idx[f"{s}_shoulder"]] - rec.positions[:, idx[f"{s}_clavicle"]], axis=-1
        )
        np.testing.assert_allclose(d, d[0], rtol=1e-12)


def test_builtin_errors():
    with pytest.raises(ValueError, match="unknown built-in motion 'builtin:jump'.*builtin:wave"):
        builtin_motion("builtin:jump")
    with pytest.raises(ValueError, match="fps"):
        builtin_motion("wave", fps=0.0)
    with pytest.raises(ValueError, match="num_frames"):
        builtin_motion("wave", num_frames=0)
    with pytest.raises(ValueError, match="height"):
        builtin_motion("wave", height=3.5)
    assert math.isclose(
        builtin_period("builtin:raise-both-arms"), builtin_period("raise_both_arms")
    )
