"""3-D hand/head tracking on synthetic stereo scenes with known geometry.

Scenes are drawn here with OpenCV: three skin-coloured spheres (head, left hand, right hand)
projected into both cameras of an ARMAR-like rig (discs of radius ``f R / Z`` at the projected
centres, anti-aliased, drawn far to near so that nearer spheres occlude), over textured clutter
in non-skin colours, with blur and sensor noise. The references are the true 3-D centres, brute
force box sums and the closed-form properties of systematic resampling.
"""

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import kinematics as kin
from jaxmocap import blobs as jb, cameras as jc, images as ji


SKIN = (205, 150, 115)
SHIRT = (36, 68, 160)
RADII = np.array([0.077, 0.044, 0.044])
RIG = jc.armar_head_rig()
PIPE = ji.ImagePipeline.from_shirt_colour(SHIRT, skin=ji.skin_model_from_rgb(SKIN))
PARAMS = jb.BlobParams(RIG)
# head, person's left hand (camera +x), right hand; metres in the left camera frame
POSE = np.array([[0.045, -0.25, 2.0], [0.38, 0.30, 1.9], [-0.30, 0.30, 1.9]])
PALETTE = [(40, 60, 200), (30, 140, 60), (120, 120, 130), (200, 200, 210), (90, 40, 120),
           (20, 120, 140), (60, 60, 60), (150, 190, 230), (230, 230, 90)]  # fmt: skip


def _background(seed: int, h: int = 480, w: int = 640) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = np.full((h, w, 3), (170, 175, 190), np.uint8)
    for _ in range(30):
        c = PALETTE[int(rng.integers(len(PALETTE)))]
        x0, x1 = sorted(rng.integers(0, w, 2))
        y0, y1 = sorted(rng.integers(0, h, 2))
        cv2.rectangle(img, (int(x0), int(y0)), (int(x1), int(y1)), c, -1)
    return img


def render(centres, visible=(True, True, True), *, seed=0, frame=0, shirt=True):
    """Left and right RGB images of the spheres (module docstring)."""
    imgs = []
    for c, cam in enumerate((RIG.left, RIG.right)):
        img = _background(seed)
        if shirt:  # a torso below the head, for the figure mask; not skin
            top = np.asarray(jc.project(cam, centres[0] + np.array([0.0, 0.12, 0.05])).pixels)
            w = 0.2 * float(cam.intrinsics[0]) / centres[0][2]
            pts = np.array([[top[0] - w, top[1]], [top[0] + w, top[1]], [top[0] + 1.1 * w, 480],
                            [top[0] - 1.1 * w, 480]])  # fmt: skip
            cv2.fillPoly(img, [pts.astype(np.int32)], SHIRT, cv2.LINE_AA)
        order = np.argsort([-np.asarray(x)[2] for x in centres])
        for b in order:
            if not visible[b]:
                continue
            p = np.asarray(jc.project(cam, np.asarray(centres[b])).pixels)
            r = float(cam.intrinsics[0]) * RADII[b] / float(centres[b][2])
            cv2.circle(img, tuple(int(round(v * 16)) for v in p), int(round(r * 16)), SKIN, -1,
                       cv2.LINE_AA, shift=4)  # fmt: skip
        img = cv2.GaussianBlur(img, (0, 0), 0.6)
        rng = np.random.default_rng([seed, frame, c])
        imgs.append(np.clip(img + rng.normal(0, 2.0, img.shape), 0, 255).astype(np.uint8))
    return imgs


def features(seq):
    """Stack ImageFeatures (T, 2, ...) of a list of (centres, visible) frames."""
    lefts, rights = zip(*[render(c, v, frame=k) for k, (c, v) in enumerate(seq)])
    return _features(PIPE, np.stack(lefts), np.stack(rights))


T_SEQ = 24
"""Every tracked test sequence has this length, so that one compilation serves them all."""
_features = jax.jit(jax.vmap(ji.process_stereo, in_axes=(None, 0, 0)))
_init = jax.jit(lambda p, o, k: jb.init(p, o, key=k))
_track_from = jax.jit(lambda p, f, s, k: jb.track_blobs(p, f, key=k, state=s))


def first(feats):
    return jax.tree_util.tree_map(lambda x: x[0], feats)


def track_features(feats, key=0, state=None):
    assert feats.skin.shape[0] == T_SEQ
    if state is None:
        state = _init(PARAMS, first(feats), jax.random.key(1000 + key))
    return _track_from(PARAMS, feats, state, jax.random.key(key))


def track(seq, key=0):
    return track_features(features(seq), key)


def errors_mm(info, truth):
    return np.linalg.norm(np.asarray(info.position) - np.asarray(truth), axis=-1) * 1000


# ----------------------------------------------------------------------------- building blocks


def test_box_counts_equal_brute_force_sums():
    rng = np.random.default_rng(0)
    m = rng.random((48, 64)) > 0.5
    count = jax.jit(jb.box_count, static_argnums=1)
    integral = jax.jit(jb.cell_integral, static_argnums=1)
    for cell in (1, 2, 4):
        table = integral(m, cell)
        xs = np.sort(rng.integers(0, 64 // cell + 1, (40, 2)) * cell, axis=1)
        ys = np.sort(rng.integers(0, 48 // cell + 1, (40, 2)) * cell, axis=1)
        # box edges on cell borders: pixel u covers [u - 0.5, u + 0.5)
        got = count(table, cell, xs[:, 0] - 0.5, xs[:, 1] - 0.5, ys[:, 0] - 0.5, ys[:, 1] - 0.5)
        ref = [m[y0:y1, x0:x1].sum() for (x0, x1), (y0, y1) in zip(xs, ys)]
        np.testing.assert_array_equal(got, ref)
    # cell 1: exact at any pixel border, clipped outside the image
    t1 = integral(m, 1)
    np.testing.assert_array_equal(t1, cv2.integral(m.astype(np.uint8)))
    assert float(count(t1, 1, -20.5, 9.5, -5.5, 4.5)) == m[:5, :10].sum()
    # inside a cell the count is linear in the box edge (uniform density)
    t2 = integral(m, 2)
    a, b, c = np.asarray(count(t2, 2, -0.5, np.array([3.5, 5.5, 4.5]), -0.5, 3.5))
    assert c == pytest.approx(0.5 * (a + b))


def test_match_samples_image_and_central_differences_as_five_lookups():
    # the grey-level match samples the right image and its central differences through one
    # packed lookup; reference: bilinear interpolation (cv2.remap) of the image at x, x +- 1, y +- 1
    from jaxmocap.blobs._filter import _bilinear_channels, _with_central_differences

    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (40, 52), dtype=np.uint8)
    x = rng.uniform(1.0, 50.0, 200).astype(np.float32)  # interior: x +- 1 stays in the image
    y = rng.uniform(1.0, 38.0, 200).astype(np.float32)

    def remap(dx, dy):
        f = img.astype(np.float32)
        return cv2.remap(f, (x + dx)[None], (y + dy)[None], cv2.INTER_LINEAR)[0]

    got = np.asarray(_bilinear_channels(_with_central_differences(jnp.asarray(img)), jnp.asarray(x), jnp.asarray(y)))
    np.testing.assert_allclose(got[:, 0], remap(0, 0), atol=1e-3)  # float32 rounding: 7e-5 here
    np.testing.assert_allclose(got[:, 1], 0.5 * (remap(1, 0) - remap(-1, 0)), atol=1e-3)
    np.testing.assert_allclose(got[:, 2], 0.5 * (remap(0, 1) - remap(0, -1)), atol=1e-3)
    # at and beyond the border: clamped, finite
    edge = _bilinear_channels(_with_central_differences(jnp.asarray(img)), jnp.array([-3.0, 51.0]), jnp.array([0.0, 45.0]))
    assert np.all(np.isfinite(np.asarray(edge)))
    np.testing.assert_allclose(np.asarray(edge)[0, 0], img[0, 0])


def test_systematic_resampling_counts():
    """Systematic resampling gives particle i floor(N w_i) or ceil(N w_i) copies."""
    rng = np.random.default_rng(1)
    for trial in range(5):
        w = rng.random(50) ** 3
        w /= w.sum()
        idx = np.asarray(
            jb.systematic_resample(jax.random.key(trial), jnp.log(jnp.asarray(w)), 200)
        )
        counts = np.bincount(idx, minlength=50)
        assert np.all(counts >= np.floor(200 * w) - 1e-9) and np.all(
            counts <= np.ceil(200 * w) + 1e-9
        )
    lw = jnp.array([-jnp.inf, 0.0, -jnp.inf])
    assert set(np.asarray(jb.systematic_resample(jax.random.key(0), lw, 10)).tolist()) == {1}


def test_skin_peaks_and_stereo_candidates():
    feats = first(features([(POSE, (True,) * 3)] * T_SEQ))
    for c, cam in enumerate((RIG.left, RIG.right)):
        peaks = jax.jit(jb.skin_peaks)(feats.skin[c])
        px = np.asarray(jc.project(cam, POSE).pixels)
        r_true = float(cam.intrinsics[0]) * RADII / POSE[:, 2]
        found = np.asarray(peaks.centre)[np.asarray(peaks.valid)]
        radii = np.asarray(peaks.radius)[np.asarray(peaks.valid)]
        for b in range(3):
            d = np.linalg.norm(found - px[b], axis=1)
            k = int(np.argmin(d))
            assert d[k] < 0.5 and 0.65 < radii[k] / r_true[b] < 1.5
    cand = jax.jit(jb.detect_candidates)(PARAMS, feats)
    pos = np.asarray(cand.position)[np.asarray(cand.valid)]
    rad = np.asarray(cand.radius)[np.asarray(cand.valid)]
    for b in range(3):
        d = np.linalg.norm(pos - POSE[b], axis=1)
        assert d.min() < 0.02 and 0.65 < rad[np.argmin(d)] / RADII[b] < 1.5


# ----------------------------------------------------------------------------- tracking


def test_static_scene_init_and_convergence():
    feats = features([(POSE, (True,) * 3)] * T_SEQ)
    state = _init(PARAMS, first(feats), jax.random.key(0))
    np.testing.assert_allclose(state.position, POSE, atol=0.02)  # automatic initialisation
    # start every filter 4-5 cm off the truth: it must converge to the true centres
    off = np.array([[0.04, -0.02, 0.03], [-0.03, 0.03, -0.04], [0.03, 0.02, 0.04]])
    start = state._replace(
        particles=state.particles - state.position[:, None] + (POSE + off)[:, None],
        position=jnp.asarray(POSE + off, state.position.dtype),
    )
    final, info = track_features(feats, key=1, state=start)
    err = errors_mm(info, POSE)
    # sub-pixel centroids: ~0.15 px of disparity from anti-aliased edges over different
    # backgrounds is ~10 mm of depth for the head at 2 m
    assert np.all(err[-5:, 0] < 18.0) and np.all(err[-5:, 1:] < 8.0), err
    assert np.all(np.asarray(info.measured[-5:])) and np.all(np.asarray(info.confidence[-5:]) > 0.7)
    assert np.all(np.abs(np.asarray(final.velocity)) < 0.2)  # m/s: depth jitter / frame time
    # the reported pixels are the projections of the reported positions
    np.testing.assert_allclose(
        info.pixels[-1, :, 0], jc.project(RIG.left, info.position[-1]).pixels, atol=1e-3
    )


def _moving(T, fn):
    return [(fn(t / (T - 1)), (True, True, True)) for t in range(T)]


def test_moving_hands_are_tracked():
    T = T_SEQ

    def pose(s):
        p = POSE.copy()
        p[1] += [0.0, -0.35 * s, -0.15 * s]  # left hand up and towards the camera
        p[2] += [0.1 * np.sin(2 * np.pi * s), -0.2 * s, 0.0]
        return p

    seq = _moving(T, pose)
    _, info = track(seq)
    err = errors_mm(info, [c for c, _ in seq])
    assert np.all(np.asarray(info.measured)), np.asarray(info.measured)
    assert err[:, 1:].mean() < 8.0 and err[:, 1:].max() < 25.0, err
    assert err[:, 0].max() < 18.0


def test_prediction_noise_along_the_viewing_ray_is_its_configured_share():
    # closed form (module docstring, step 1): across a blob's left viewing ray the standard
    # deviation is sigma g + k |v| dt, along it sigma g + a k |v| dt; a coasting (ambiguous)
    # hand gets sigma g in every direction
    from jaxmocap.blobs._filter import _predict

    n = 40000
    pos = jnp.asarray(POSE)
    vel = jnp.array([[0.0, 0.0, 0.0], [1.5, 0.6, -1.2], [-2.4, 0.9, 0.6]])
    lost = jnp.array([0, 2, 0], jnp.int32)
    dt = 1.0 / 30.0
    for a, ambiguous in ((0.0, False), (0.25, False), (1.0, False), (0.0, True)):
        params = jb.BlobParams(RIG, num_particles=n, speed_diffusion=0.8, speed_diffusion_along_ray=a)
        amb = jnp.array([False, False, ambiguous])
        state = jb.BlobState(particles=jnp.broadcast_to(pos[:, None], (3, n, 3)), position=pos, velocity=vel,
                             lost=lost, measured=~amb, ambiguous=amb, head_reported=pos[0])  # fmt: skip
        parts, predicted = _predict(params, state, jax.random.key(5))
        np.testing.assert_allclose(predicted, pos + vel * dt, atol=1e-12)
        for b in range(3):
            d = np.asarray(parts[b] - predicted[b], np.float64)
            np.testing.assert_allclose(d.mean(0), 0.0, atol=2e-3)
            ray = np.asarray(predicted[b]) / np.linalg.norm(predicted[b])  # left camera at the origin
            side = np.cross(ray, [0.0, 1.0, 0.0])
            side /= np.linalg.norm(side)
            growth = min(1.0 + float(params.lost_growth) * int(lost[b]), float(params.max_growth))
            base = float(params.diffusion[b]) * growth
            speed = 0.0 if (ambiguous and b == 2) else 0.8 * np.linalg.norm(vel[b]) * dt
            for direction, expected in ((ray, base + a * speed), (side, base + speed), (np.cross(ray, side), base + speed)):
                np.testing.assert_allclose(np.std(d @ direction), expected, rtol=0.03)


def test_a_hand_speeding_up_on_a_curve_stays_measured():
    # the right hand runs twice round a 0.2 m circle, speeding up to 0.22 m a frame: a
    # constant-velocity prediction misses a curving hand by a share of its step. The turning
    # prediction (BlobParams.turn_gain) follows the curve, and the step-proportional search
    # (BlobParams.speed_diffusion) covers what it misses; with neither the hand is lost
    def pose(s):
        p = POSE.copy()
        a = 2.0 * np.pi * 2.0 * s * s
        p[2] += [0.2 * (np.cos(a) - 1.0), 0.2 * np.sin(a), 0.0]
        return p

    seq = _moving(T_SEQ, pose)
    truth = [c for c, _ in seq]
    step = np.linalg.norm(np.diff(np.array(truth)[:, 2], axis=0), axis=-1)
    assert step.max() > 0.2
    feats = features(seq)
    cases = (({}, True), ({"speed_diffusion": 0.0}, True), ({"speed_diffusion": 0.0, "turn_gain": 0.0}, False))
    for change, all_measured in cases:
        params = jb.BlobParams(RIG, **change)
        for key in range(3):
            state = _init(params, first(feats), jax.random.key(1000 + key))
            final, info = _track_from(params, feats, state, jax.random.key(key))
            meas = np.asarray(info.measured)[:, 2]
            if not change:  # the circling hand's prediction turns, the head's never does
                assert np.linalg.norm(final.turn[2]) > 0.1 and np.all(np.asarray(final.turn[0]) == 0), final.turn
            if all_measured:
                assert np.all(meas), (change, key, meas)
                err = errors_mm(info, truth)[:, 2]
                assert err.mean() < 8.0 and err.max() < 25.0, (change, key, err)
            else:  # constant velocity, no widening: the hand is lost once it is fast
                assert meas[:12].all() and (~meas[12:]).sum() >= 4, (change, key, meas)


def test_the_prediction_carries_a_steady_turn_on():
    # closed form (BlobParams.turn_gain): a velocity turning by the same rotation every frame,
    # averaged exponentially as step() does, is predicted exactly one step ahead with the full
    # turn; with no turn it is v dt; a reversal, beyond max_turn, is not a turn
    from jaxmocap.blobs._filter import _predicted_step, _turn_between

    dt, a, omega = 1.0 / 15.0, float(PARAMS.velocity_smoothing), 0.8
    axis = np.array([0.3, -0.5, 0.81])
    axis /= np.linalg.norm(axis)
    R = np.asarray(kin.axis_angle_to_matrix(jnp.asarray(omega * axis)), np.float64)
    u = np.array([1.2, 0.4, 0.0])
    u -= axis * (axis @ u)  # a velocity in the plane of the turn
    v = np.zeros(3)
    for _ in range(60):  # long enough for the average's start to fade (a^60)
        v_old, v = v, a * v + (1.0 - a) * u
        u = R @ u
    params = jb.BlobParams(RIG, turn_gain=1.0, fps=15.0)
    turn = _turn_between(params, jnp.asarray(np.stack([v_old] * 3)), jnp.asarray(np.stack([v] * 3)))
    np.testing.assert_allclose(turn[0], omega * axis, atol=1e-9)
    zeros, no = jnp.zeros((3, 3)), jnp.zeros((3,), bool)
    state = jb.BlobState(particles=zeros[:, None], position=zeros, velocity=jnp.asarray(np.stack([v] * 3)),
                         lost=jnp.zeros((3,), jnp.int32), measured=~no, ambiguous=no, head_reported=zeros[0],
                         turn=turn)  # fmt: skip
    np.testing.assert_allclose(_predicted_step(params, state)[0], u * dt, atol=1e-9)
    straight = state._replace(turn=jnp.zeros_like(turn))
    np.testing.assert_allclose(_predicted_step(params, straight), straight.velocity * dt, atol=1e-12)
    reversal = _turn_between(params, jnp.asarray([[1.0, 0.0, 0.0]] * 3), jnp.asarray([[-1.0, 0.01, 0.0]] * 3))
    np.testing.assert_array_equal(reversal, 0.0)
    half = jb.BlobParams(RIG, turn_gain=0.5)
    x = jnp.asarray([[1.0, 0.0, 0.0]] * 3)
    for angle, fade in ((np.pi / 6.0, 1.0), (1.25, 0.5)):  # fading out from 2/3 of max_turn = 1.5
        turn = _turn_between(half, x, jnp.asarray([[np.cos(angle), np.sin(angle), 0.0]] * 3))
        np.testing.assert_allclose(turn[0], [0.0, 0.0, 0.5 * fade * angle], atol=1e-12)
    # finite gradients where the velocity keeps its direction or is 0
    g = jax.grad(lambda w: jnp.sum(_turn_between(params, w, 2.0 * w)))(jnp.asarray([[1.0, 2.0, 0.5]] * 3))
    g0 = jax.grad(lambda w: jnp.sum(_turn_between(params, w, w)))(jnp.zeros((3, 3)))
    assert np.all(np.isfinite(g)) and np.all(np.isfinite(g0))


def test_hidden_hand_is_flagged_within_two_frames():
    seq = []
    for t in range(T_SEQ):
        vis = (True, True, not (6 <= t < 12))  # the right hand disappears for 6 frames
        seq.append((POSE, vis))
    _, info = track(seq)
    meas = np.asarray(info.measured)
    assert np.all(meas[:6]) and not np.any(meas[7:12, 2]), meas[:, 2]
    assert np.all(meas[:, :2]), "the other blobs stay measured"
    # when it comes back it is found again where it is
    assert np.all(meas[-2:, 2])
    assert errors_mm(info, POSE)[-1, 2] < 8.0
    # while hidden nothing confident is reported at a wrong place
    hidden = ~meas[6:12, 2]
    assert np.all(hidden[1:])


def test_unmeasured_head_is_reported_where_it_was_last_measured():
    # the head (the arm models' root) vanishes for 6 frames: its filter coasts, but the head
    # is reported where it was last measured, not where its velocity would carry it
    seq = [(POSE, (not (6 <= t < 12), True, True)) for t in range(T_SEQ)]
    _, info = track(seq)
    meas, pos = np.asarray(info.measured), np.asarray(info.position)
    assert np.all(meas[:6, 0]) and not np.any(meas[6:12, 0]), meas[:, 0]
    for t in range(6, 12):
        np.testing.assert_array_equal(pos[t, 0], pos[5, 0])
    # when it returns it is found again (re-seeded at a detection, then measured)
    assert np.all(meas[-5:, 0]) and errors_mm(info, POSE)[-1, 0] < 15.0


def test_hand_out_of_view_is_flagged():
    T = T_SEQ

    def pose(s):
        p = POSE.copy()
        p[1] += [0.0, -1.2 * s, 0.0]  # the left hand rises out of the top of the image
        return p

    seq = _moving(T, pose)
    _, info = track(seq)
    meas = np.asarray(info.measured)
    px = np.asarray(jc.project(RIG.left, np.stack([c[1] for c, _ in seq])).pixels)
    r = float(RIG.left.intrinsics[0]) * RADII[1] / POSE[1, 2]
    outside = px[:, 1] < r  # not entirely inside the image any more
    first_out = int(np.argmax(outside))
    assert outside.any() and not np.any(meas[first_out + 2 :, 1]), (meas[:, 1], outside)
    err = errors_mm(info, [c for c, _ in seq])
    assert np.all(err[meas[:, 1], 1] < 25.0)


def test_identity_kept_when_hands_cross():
    T = T_SEQ

    def pose(s):
        p = POSE.copy()
        p[1] = [0.35 - 0.7 * s, 0.3, 1.75]  # left hand passes in front
        p[2] = [-0.35 + 0.7 * s, 0.3, 1.95]
        return p

    seq = _moving(T, pose)
    truth = np.stack([c for c, _ in seq])
    _, info = track(seq)
    pos, meas = np.asarray(info.position), np.asarray(info.measured)
    own = np.linalg.norm(pos[:, 1:] - truth[:, 1:], axis=-1)
    other = np.linalg.norm(pos[:, 1:] - truth[:, [2, 1]], axis=-1)
    assert not np.any(meas[:, 1:] & (other < own)), "a measured hand was the other hand"
    assert np.all(meas[-3:, 1:]) and np.all(own[-3:] < 0.015), own[-3:]
    assert np.all(meas[:5, 1:])
    # measured positions are accurate, also around the crossing
    assert np.all(own[meas[:, 1:]] < 0.03)


def test_hand_in_front_of_the_face_is_not_a_wrong_measurement():
    T = T_SEQ

    def pose(s):
        p = POSE.copy()
        q = np.clip(2 * s, 0, 1) if s < 0.5 else np.clip(2 - 2 * s, 0, 1)
        p[1] = (1 - q) * POSE[1] + q * (POSE[0] + [0.02, 0.03, -0.15])
        return p

    seq = _moving(T, pose)
    truth = np.stack([c for c, _ in seq])
    _, info = track(seq)
    err = errors_mm(info, truth)
    meas = np.asarray(info.measured)
    assert np.all(err[:, 1:][meas[:, 1:]] < 25.0), (err, meas)
    over_face = ~meas[:, 1]
    assert over_face.sum() >= 3  # in front of the face it is not claimed as measured
    assert np.all(meas[:3, 1]) and np.all(meas[-8:, 1])  # before and after it is
    # the head is tracked throughout but, while the hand covers it, not reported as measured
    assert np.all(meas[~over_face, 0]) and np.sum(~meas[over_face, 0]) >= 3
    assert err[meas[:, 0], 0].max() < 18.0 and err[:, 0].max() < 35.0
    # a covered head is reported where it was last measured (its filter follows the merged skin)
    pos = np.asarray(info.position)
    for t in np.nonzero(~meas[:, 0])[0]:
        last = np.nonzero(meas[:t, 0])[0][-1]
        np.testing.assert_array_equal(pos[t, 0], pos[last, 0])
    # over the face the hand is located along its left-camera ray (depth from the prediction)
    ray = np.asarray(info.ray_only)
    assert not np.any(ray & meas) and ray[over_face, 1].sum() >= 3
    true_pix = np.asarray(jc.project(RIG.left, truth[:, 1]).pixels)
    pix_err = np.linalg.norm(np.asarray(info.pixels)[:, 1, 0] - true_pix, axis=-1)
    assert pix_err[ray[:, 1]].max() < 8.0 and err[ray[:, 1], 1].max() < 40.0, (pix_err, err[:, 1])


def test_blank_frame_and_bad_input():
    seq = [(POSE, (True,) * 3)] * T_SEQ
    feats = features(seq)
    # frame 3: an all-black left image (a dropped frame)
    left, right = render(POSE)
    black = _features(PIPE, np.stack([np.zeros_like(left)] * T_SEQ), np.stack([right] * T_SEQ))
    feats = jax.tree_util.tree_map(lambda a, b: a.at[3].set(b[3]), feats, black)
    _, info = track_features(feats)
    meas = np.asarray(info.measured)
    assert not np.any(meas[3]) and np.all(meas[:3]) and np.all(meas[5])
    assert np.all(np.isfinite(np.asarray(info.position))) and np.all(
        np.asarray(info.confidence[3]) == 0
    )
    # nothing visible at all: no NaN, nothing measured
    empty = features([(POSE, (False,) * 3)] * T_SEQ)
    _, info = track_features(empty)
    assert not np.any(info.measured) and np.all(np.isfinite(np.asarray(info.position)))

    t_nan = np.array([-0.09, np.nan, 0.0])
    right = jc.Camera(RIG.right.intrinsics, width=640, height=480, t_cam_from_world=t_nan)
    rig_nan = jc.StereoRig(left=RIG.left, right=right)
    with pytest.raises(ValueError, match="NaN"):
        jb.BlobParams(rig_nan)
    with pytest.raises(ValueError, match="StereoRig"):
        jb.BlobParams(RIG.left)
    with pytest.raises(ValueError, match="depth_range"):
        jb.BlobParams(RIG, depth_range=(2.0, 1.0))
    with pytest.raises(ValueError, match="num_particles"):
        jb.BlobParams(RIG, num_particles=1)
    with pytest.raises(ValueError, match="outer_scale"):
        jb.BlobParams(RIG, inner_scale=1.0, outer_scale=0.5)
    small = jb.BlobParams(jc.armar_head_rig(width=320, height=240))
    obs = jax.tree_util.tree_map(lambda x: x[0], feats)
    with pytest.raises(ValueError, match="calibrated for 320x240"):
        jb.init(small, obs, key=jax.random.key(0))
    with pytest.raises(ValueError, match=r"\(2, H, W\)"):
        jb.init(PARAMS, jax.tree_util.tree_map(lambda x: x[:1], obs), key=jax.random.key(0))
    with pytest.raises(ValueError, match=r"\(T, 2, H, W\)"):
        jb.track_blobs(PARAMS, obs, key=jax.random.key(0))
    with pytest.raises(ValueError, match="ImageFeatures"):
        jb.step(PARAMS, _init(PARAMS, obs, jax.random.key(0)), (1, 2), key=jax.random.key(0))
    with pytest.raises(ValueError, match="obs.gray"):
        jb.init(PARAMS, obs._replace(gray=obs.gray[:, :100]), key=jax.random.key(0))
    with pytest.raises(ValueError, match="closing"):
        jb.BlobParams(RIG, closing=4)
    with pytest.raises(ValueError, match="max_match_std"):
        jb.BlobParams(RIG, max_match_std=-1.0)
