"""Scene generator: ground truth against the rendered body, mismatch amounts, determinism."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kinematics as kin
from jaxmocap.cameras import armar_head_rig, project
from jaxmocap.scene import (
    LENGTH_KEYS,
    MISMATCH_LEVELS,
    PART,
    PART_MATERIAL,
    RADIUS_KEYS,
    SceneConfig,
    body_shape,
    make_scene,
)
from jaxmocap.scene._raster import AMBIENT, DIFFUSE, first_hits


def _pixels(scene, cam, world):
    """Pixels of world points by jaxmocap.cameras.project (the project's camera model, not the
    generator's own projection), vmapped over the points."""
    c = scene.rig.left if cam == 0 else scene.rig.right
    pts = jnp.asarray(np.reshape(world, (-1, 3)))
    uv = jax.vmap(lambda p: project(c, p).pixels)(pts)
    return np.asarray(uv).reshape(*np.shape(world)[:-1], 2)


@pytest.fixture(scope="module")
def wave():
    return make_scene("builtin:wave", SceneConfig(mismatch="none", seed=2, distance=2.0), fps=15.0)


@pytest.fixture(scope="module")
def raise_strong():
    return make_scene("builtin:raise_both_arms", SceneConfig(mismatch="strong", seed=3), fps=10.0)


# ----------------------------------------------------------------------------- ground truth


def test_ground_truth_joints_project_onto_the_rendered_body(wave):
    sc = wave
    gt = sc.ground_truth()
    assert gt.joints_left_cam.shape == (sc.num_frames, 7, 3)
    # the ground truth lives in the left camera frame: the world joints through the left pose
    np.testing.assert_allclose(
        gt.joints_left_cam, sc.poses.joints @ sc.views[0].R.T + sc.views[0].t, atol=1e-12
    )
    skin, shirt = (
        sc.base_colour("r_hand").astype(float),
        sc.base_colour("r_upper_arm").astype(float),
    )
    checked_hands = checked_elbows = 0
    for k in range(0, sc.num_frames, 3):
        lay = sc.layers(k)
        final = sc.frame(k)
        for cam in (0, 1):
            uv = np.rint(_pixels(sc, cam, sc.poses.joints[k])).astype(int)
            prims = sc.camera_primitives(cam, k)
            pc = sc.poses.joints[k] @ sc.views[cam].R.T + sc.views[cam].t
            first, _ = first_hits(prims, pc)
            for j, part, elbow in ((3, "l_hand", 2), (6, "r_hand", 5)):
                if gt.hand_visible[k, j // 4]:
                    u, v = uv[j]
                    assert lay.label[cam, v, u] == PART[part]
                    # skin as rendered: the base colour times one shade factor
                    ratio = lay.clean[cam, v, u] / skin
                    assert AMBIENT - 0.01 <= ratio.mean() <= AMBIENT + DIFFUSE + 0.01
                    assert np.ptp(ratio) < 0.03
                    # after lighting, vignetting, blur and noise: still that colour within tolerance
                    out = final[cam][v, u].astype(float)
                    assert np.all(
                        np.abs(out - lay.clean[cam, v, u] * sc.gain[k] * sc.colour_cast[k]) < 20
                    )
                    checked_hands += 1
                arm = PART[f"{part[0]}_upper_arm"], PART[f"{part[0]}_forearm"]
                if first[elbow] in arm:  # elbow seen through its own sleeve
                    u, v = uv[elbow]
                    if 0 <= u < 640 and 0 <= v < 480:
                        assert PART_MATERIAL[_name(lay.label[cam, v, u])] == "shirt"
                        ratio = lay.clean[cam, v, u] / shirt
                        assert np.ptp(ratio) < 0.05
                        checked_elbows += 1
    assert checked_hands > 40 and checked_elbows > 40


def _name(label):
    from jaxmocap.scene import PARTS

    return PARTS[int(label)]


def test_hand_visible_is_false_when_occluded_or_outside():
    sc = make_scene("builtin:cross_arms", SceneConfig(seed=4, distance=1.9), fps=10.0)
    vis = sc.hand_visible()
    # crossing forearms hide the left hand behind the right forearm; at rest both are visible
    assert vis[0].all() and (~vis[:, 0]).sum() >= 3
    # the right hand passes in front of the face (visible), the left hand goes behind the right
    # forearm when crossing: compare with the label images at the projected hand centres
    for k in range(sc.num_frames):
        lay = sc.layers(k)
        for hand, j in ((0, 3), (1, 6)):
            seen = []
            for cam in (0, 1):
                u, v = np.rint(_pixels(sc, cam, sc.poses.joints[k, j])).astype(int)
                inside = 0 <= u < 640 and 0 <= v < 480
                seen.append(inside and lay.label[cam, v, u] == PART[("l_hand", "r_hand")[hand]])
            assert vis[k, hand] == all(seen)
    # outside the image: a rig turned away sees no hands
    rig = armar_head_rig()
    far = make_scene("builtin:wave", SceneConfig(seed=4, lateral=2.5, rig=rig), num_frames=3)
    assert not far.hand_visible().any()


def test_arm_angles_reproduce_the_joints_with_the_tracker_model(wave, raise_strong):
    for sc in (wave, raise_strong):
        gt = sc.ground_truth()
        dims = kin.HumanBodyDimensions.from_height(sc.shape.height)
        euler = sc.base_euler()
        poses = kin.UpperBodyPose(
            jnp.asarray(gt.joints_left_cam[:, 0]),
            jnp.asarray(euler),
            jnp.asarray(gt.arm_angles[:, 0]),
            jnp.asarray(gt.arm_angles[:, 1]),
            jnp.asarray(gt.shoulder_offsets[:, 0]),
            jnp.asarray(gt.shoulder_offsets[:, 1]),
        )
        fk = np.asarray(jax.vmap(kin.upper_body_points, in_axes=(None, 0))(dims, poses))
        j = gt.joints_left_cam
        # shoulders exactly (offsets), elbows and hands on the measured directions
        np.testing.assert_allclose(fk[:, [1, 4]], j[:, [1, 4]], atol=1e-9)
        for s, e, h in ((1, 2, 3), (4, 5, 6)):
            for a, b in ((s, e), (e, h)):
                u_fk = fk[:, b] - fk[:, a]
                u_gt = j[:, b] - j[:, a]
                cos = (
                    np.sum(u_fk * u_gt, -1)
                    / np.linalg.norm(u_fk, axis=-1)
                    / np.linalg.norm(u_gt, axis=-1)
                )
                assert np.all(cos > 1 - 1e-10)
        if sc.shape.mismatch == "none":
            # the generator's body is the tracker's model: FK reproduces every joint, offsets 0
            np.testing.assert_allclose(fk, j, atol=1e-9)
            np.testing.assert_allclose(gt.shoulder_offsets, 0.0, atol=1e-9)
            np.testing.assert_allclose(euler, 0.0, atol=1e-12)


def test_a_file_drives_the_generator_arms(shared_data):
    """Bandai BVH resampled to 15 fps: the generator's arm directions are the file's (in the
    subject's mean facing frame), its segment lengths its own."""
    from jaxmocap.io import read_motion
    from jaxmocap.scene import motion_points

    path = shared_data / "motion/bandai/dataset-2_wave-right-hand_normal_001.bvh"
    sc = make_scene(path, SceneConfig(mismatch="none", seed=1), fps=15.0, num_frames=40)
    assert sc.fps == 15.0 and sc.num_frames == 40 and sc.marker_set == "bandai_bvh"
    pts, _, _ = motion_points(read_motion(path))
    src = pts[::2][:40]  # 30 fps file -> every other frame
    right = src[:, 4] - src[:, 1]
    yaw = np.arctan2(
        *np.mean(right[:, :2] / np.linalg.norm(right[:, :2], axis=-1, keepdims=True), 0)[::-1]
    )
    c, s = np.cos(-yaw), np.sin(-yaw)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    j = sc.poses.joints  # world frame = the subject's project frame (no torso yaw at "none")
    for a, b in ((1, 2), (2, 3), (4, 5), (5, 6)):
        d_file = (src[:, b] - src[:, a]) @ rz.T
        d_file /= np.linalg.norm(d_file, axis=-1, keepdims=True)
        d_gen = (j[:, b] - j[:, a]) / np.linalg.norm(j[:, b] - j[:, a], axis=-1, keepdims=True)
        np.testing.assert_allclose(d_gen, d_file, atol=1e-9)
    # the generator's own (constant) segment lengths, not the file's
    dims = kin.HumanBodyDimensions.from_height(sc.shape.height)
    np.testing.assert_allclose(
        np.linalg.norm(j[:, 2] - j[:, 1], axis=-1), float(dims.a), rtol=1e-12
    )
    np.testing.assert_allclose(
        np.linalg.norm(j[:, 6] - j[:, 5], axis=-1), float(dims.b), rtol=1e-12
    )


# ----------------------------------------------------------------------------- mismatch


@pytest.mark.parametrize("level", list(MISMATCH_LEVELS))
def test_mismatch_levels_change_the_body_by_the_stated_amounts(level):
    spec = MISMATCH_LEVELS[level]
    h = 1.8
    shape = body_shape(h, level, rng=np.random.default_rng(7))
    dims = kin.HumanBodyDimensions.from_height(h)
    for key in LENGTH_KEYS:
        assert abs(abs(shape.factors[key] - 1.0) - spec.length) < 1e-12
    for key in RADIUS_KEYS:
        assert abs(abs(shape.factors[key] - 1.0) - spec.radius) < 1e-12
    ref = {
        "upper_arm": dims.upper_arm_length,
        "forearm": dims.forearm_length,
        "hand_offset": dims.hand_centre_offset,
        "shoulder_half_width": dims.left_shoulder[0],
        "head_above_shoulders": dims.left_shoulder[1],
        "shoulder_radius": dims.shoulder_radius,
        "elbow_radius": dims.elbow_radius,
        "wrist_radius": dims.wrist_radius,
    }
    for key, val in ref.items():
        assert np.isclose(getattr(shape, key), float(val) * shape.factors[key], rtol=1e-12)
    np.testing.assert_allclose(
        shape.head_axes[0], float(dims.head_radius) * shape.factors["head_radius"]
    )
    np.testing.assert_allclose(shape.head_axes[1:] / shape.head_axes[0], spec.head_elongation)
    np.testing.assert_allclose(
        shape.hand_axes / (float(dims.hand_radius) * shape.factors["hand_radius"]),
        [spec.hand_elongation, spec.hand_width, spec.hand_width],
    )
    assert np.isclose(
        shape.cuff_radius, (shape.wrist_radius + spec.sleeve_slack) * (1 + spec.cuff_widening)
    )
    assert np.isclose(abs(np.degrees(shape.yaw_offset)), spec.yaw_deg)
    assert np.isclose(np.degrees(shape.yaw_sway), spec.yaw_sway_deg)
    if level == "none":  # exactly the tracker's dimensions
        assert all(f == 1.0 for f in shape.factors.values())
        assert shape.cuff_radius == shape.wrist_radius and shape.girdle_elevation == 0.0
        np.testing.assert_allclose(shape.hand_axes, float(dims.hand_radius))


def test_mismatch_in_the_images():
    """Sleeve widths in pixels and the shoulder girdle, measured in rendered frames."""
    cfg = dict(seed=5, distance=2.0, lateral=0.0)
    widths = {}
    for level in ("none", "strong"):
        sc = make_scene("builtin:raise_both_arms", SceneConfig(mismatch=level, **cfg), fps=10.0)
        lay = sc.layers(0)  # at rest: arms hang, forearms seen from the front
        j = sc.joints_camera(0)[0]
        s = sc.shape
        for arm, (e, hd) in (("l", (2, 3)), ("r", (5, 6))):
            mid = 0.5 * (j[e] + j[e] + s.forearm * (j[hd] - j[e]) / np.linalg.norm(j[hd] - j[e]))
            v = int(round(mid[1] / mid[2] * sc.views[0].fy + sc.views[0].cy))
            row = lay.label[0, v]
            w = np.count_nonzero(row == PART[f"{arm}_forearm"])
            # the sleeve tapers from the elbow (radius + slack) to the cuff over (1 - gap) forearms
            r0, r1 = s.elbow_radius + s.sleeve_slack, s.cuff_radius
            r_mid = r0 + (r1 - r0) * 0.5 / (1.0 - s.cuff_gap)
            expect = 2 * r_mid * sc.views[0].fx / mid[2]
            assert abs(w - expect) <= 2.5, (level, arm, w, expect)
            widths[level, arm] = w
        if level == "none":
            gt = sc.ground_truth()
            np.testing.assert_allclose(gt.shoulder_offsets, 0.0, atol=1e-9)
        else:
            gt = sc.ground_truth()
            # tracker y is down: the girdle lifts the raised arm's shoulder by several cm
            lift = -(gt.shoulder_offsets[:, :, 1] - gt.shoulder_offsets[0, :, 1])
            assert lift.max() > 0.04
            yaw = sc.base_euler()[:, 0]
            assert np.all(np.abs(np.abs(yaw) - np.radians(6.0)) <= np.radians(3.0) + 1e-9)
    assert widths["strong", "l"] > widths["none", "l"] + 4


# ----------------------------------------------------------------------------- determinism


def test_same_seed_same_images_different_seed_different_images():
    cfg = SceneConfig(mismatch="mild", seed=11, distractors=True)
    a = make_scene("builtin:circle", cfg, num_frames=12)
    b = make_scene("builtin:circle", cfg, num_frames=12)
    late_first = b.frame(9)
    for k in (3, 9):
        fa = a.frame(k)
        fb = b.frame(k)
        for x, y in zip(fa, fb):
            assert x.dtype == np.uint8 and x.shape == (480, 640, 3)
            assert np.array_equal(x, y)
    # the order in which frames are rendered does not matter
    assert all(np.array_equal(x, y) for x, y in zip(late_first, a.frame(9)))
    c = make_scene("builtin:circle", cfg._replace(seed=12), num_frames=12)
    fc = c.frame(3)
    assert not np.array_equal(fc[0], a.frame(3)[0])
    # the noise differs between frames even where nothing moves
    f0, f1 = a.frame(0)[0].astype(int), a.frame(1)[0].astype(int)
    assert np.mean(f0 != f1) > 0.3


def test_options_short_sleeves_blur_distortion():
    base = SceneConfig(seed=6, distance=1.8)
    short = make_scene("builtin:wave", base._replace(short_sleeves=True), num_frames=5)
    lay = short.layers(0)
    assert (lay.label[0] == PART["l_forearm_skin"]).sum() > 200 and (
        lay.label[0] == PART["l_forearm"]
    ).sum() == 0
    blur = make_scene("builtin:wave", base._replace(motion_blur=True), fps=10.0)
    sharp = make_scene("builtin:wave", base, fps=10.0)
    k = 8  # the arm is rising fast
    assert not np.array_equal(blur.frame(k)[0], sharp.frame(k)[0])
    assert np.array_equal(blur.frame(k)[0], blur.frame(k)[0])
    # a rig with lens distortion: the hand centre, projected with the distorted model, is on
    # the (distorted) hand in the label image
    rig = armar_head_rig(distortion=np.array([-0.25, 0.08, 0.0, 0.0, 0.0]))
    dist = make_scene("builtin:raise_both_arms", base._replace(rig=rig), fps=10.0)
    k = 12
    lay = dist.layers(k)
    vis = dist.hand_visible()[k]
    for cam in (0, 1):
        for j, part, seen in ((3, "l_hand", vis[0]), (6, "r_hand", vis[1])):
            if seen:
                u, v = np.rint(_pixels(dist, cam, dist.poses.joints[k, j])).astype(int)
                assert lay.label[cam, v, u] == PART[part]
    assert vis.any()


def test_bad_scene_input():
    with pytest.raises(ValueError, match="unknown mismatch level"):
        make_scene("builtin:wave", SceneConfig(mismatch="huge"))
    with pytest.raises(ValueError, match="unknown built-in motion"):
        make_scene("builtin:dance")
    with pytest.raises(ValueError, match="number of frames"):
        make_scene("builtin:wave", num_frames=0)
    with pytest.raises(ValueError, match="distance"):
        make_scene("builtin:wave", SceneConfig(distance=9.0))
    with pytest.raises(IndexError):
        make_scene("builtin:wave", num_frames=2).frame(2)
