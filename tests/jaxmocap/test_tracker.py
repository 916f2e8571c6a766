"""Arm tracker: Algorithm 1 on hand-computed cases, the edge cue's extremes, filter steps."""

import dataclasses

import cv2
import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np
import pytest

import kinematics as kin
from jaxmocap.cameras import armar_head_rig, camera_center
from jaxmocap.tracker import (
    ArmObservation,
    FrameObservation,
    TrackerConfig,
    arm_params,
    arm_step,
    bilinear_lookup,
    edge_error,
    fuse_prioritized,
    fuse_product,
    init_arm_state,
    particle_errors,
    systematic_resample,
    track_arms,
)
from jaxmocap.tracker._filter import (ArmState, initial_shoulder_profile, shoulder_frame_profile, shoulder_height,
                                      update_shoulder_profile)
from tests.helpers import ideal_edge_maps as _model_gradients, tracker_test_pose as _pose


CFG = TrackerConfig()


def test_algorithm1_hand_computed():
    t_d2 = 0.03**2
    e_d_prev = jnp.asarray(0.01**2)
    e_g = jnp.array([0.3, 0.3, 0.3, 0.2])
    # 10 mm (inside t_d), 40 mm, 31 mm, 200 mm from the measured hand
    e_d = jnp.array([0.01, 0.04, 0.031, 0.2]) ** 2
    logpi, eg_used, ed_used = fuse_prioritized(e_g, e_d, e_d_prev, CFG, jnp.asarray(True))
    # inside: e_d := 0, pi = exp(-10 * 0.3)
    np.testing.assert_allclose(logpi[0], -3.0, rtol=1e-6)
    # 40 mm: e_g := 1, e_d := 10 * 0.04^2 / 0.01^2 = 160 -> cut at 50; pi = exp(-(50 + 10))
    np.testing.assert_allclose(logpi[1], -60.0, rtol=1e-6)
    np.testing.assert_allclose(ed_used[1], 50.0)
    # 31 mm: e_d = 10 * 9.61 = 96.1 -> 50
    np.testing.assert_allclose(logpi[2], -60.0, rtol=1e-6)
    # with a larger previous error the cut-off is not reached: 10 * 0.031^2 / 0.02^2 = 24.025
    logpi2, _, ed2 = fuse_prioritized(e_g, e_d, jnp.asarray(0.02**2), CFG, jnp.asarray(True))
    np.testing.assert_allclose(ed2[2], 10 * 0.031**2 / 0.02**2, rtol=1e-6)
    np.testing.assert_allclose(logpi2[2], -(10 * 0.031**2 / 0.02**2 + 10.0), rtol=1e-6)
    assert float(t_d2) == pytest.approx(CFG.t_d**2)
    # no hand measured: only the edge cue
    logpi3, _, ed3 = fuse_prioritized(e_g, e_d, e_d_prev, CFG, jnp.asarray(False))
    np.testing.assert_allclose(logpi3, -10 * e_g, rtol=1e-6)
    np.testing.assert_allclose(ed3, 0.0)
    # conventional product fusion keeps both terms everywhere
    logp, _, _ = fuse_product(e_g, e_d, jnp.asarray(0.02**2), CFG, jnp.asarray(True))
    np.testing.assert_allclose(logp[0], -(10 * 0.01**2 / 0.02**2 + 3.0), rtol=1e-6)


def test_previous_distance_floor():
    # a perfect previous estimate (0 error) must not divide by zero
    logpi, _, ed = fuse_prioritized(jnp.array([0.5]), jnp.array([0.05**2]), jnp.asarray(0.0), CFG, jnp.asarray(True))
    assert np.isfinite(logpi).all() and float(ed[0]) == 50.0


def test_bilinear_lookup_matches_opencv_remap():
    rng = np.random.default_rng(0)
    img = rng.random((48, 64)).astype(np.float64)
    uv = rng.uniform(0, [63, 47], size=(200, 2))
    ours = np.asarray(bilinear_lookup(jnp.asarray(img), jnp.asarray(uv)))
    ref = cv2.remap(img.astype(np.float32), uv[:, 0].astype(np.float32).reshape(1, -1),
                    uv[:, 1].astype(np.float32).reshape(1, -1), cv2.INTER_LINEAR)[0]  # fmt: skip
    np.testing.assert_allclose(ours, ref, atol=1e-3)  # OpenCV interpolates with 5-bit weights
    # exact at pixel centres and 0 outside
    np.testing.assert_allclose(bilinear_lookup(jnp.asarray(img), jnp.array([[3.0, 5.0]])), img[5, 3])
    np.testing.assert_allclose(bilinear_lookup(jnp.asarray(img), jnp.array([[-2.0, 5.0], [10.0, 60.0]])), 0.0)


def _arm_obs(grads, pts, arm, measured=True):
    return ArmObservation(grads, pts[0], pts[3 + 3 * arm], jnp.asarray(measured), jnp.eye(3))


def test_edge_cue_extremes():
    rig = armar_head_rig()
    dims = kin.HumanBodyDimensions.from_height(1.75)
    pose = _pose()
    pts = kin.upper_body_points(dims, pose)
    s, e, h = pts[1], pts[2], pts[3]
    c, valid = kin.arm_contour_points(dims, s, e, h, camera_center(rig.left), 10)
    flat = c.reshape(-1, 3)
    # a perfect gradient image (1 everywhere the contour is): error 0; an empty one: error 1
    ones = jnp.ones((480, 640))
    np.testing.assert_allclose(edge_error(ones, rig.left, flat), 0.0, atol=1e-12)
    np.testing.assert_allclose(edge_error(jnp.zeros((480, 640)), rig.left, flat), 1.0)
    # and on the model's own rendered edges it is small, far from the truth large
    grads, _ = _model_gradients(rig, dims, pose)
    p = jax.tree_util.tree_map(lambda x: x[0], arm_params(dims, CFG))
    truth = jnp.concatenate([pose.left_arm, pose.left_shoulder_offset])
    e_g, e_d = particle_errors(CFG, dims, rig, p, _arm_obs(grads, pts, 0), truth)
    assert float(e_g) < 0.35 and float(e_d) < 1e-20
    off = truth.at[0].add(0.4)
    e_g_off, e_d_off = particle_errors(CFG, dims, rig, p, _arm_obs(grads, pts, 0), off)
    assert float(e_g_off) > float(e_g) + 0.3 and float(e_d_off) > 0.01**2


def test_ray_only_hand_measures_the_distance_from_its_viewing_ray():
    """A hand known only by its left-camera ray: e_d is the squared distance of the model hand
    from that ray (closed form), 0 anywhere along it; with 'ignore' the cue is off."""
    rig, dims, pose, grads, pts, p = _left_arm_setup(CFG)
    truth = jnp.concatenate([pose.left_arm, pose.left_shoulder_offset])
    hand = np.asarray(pts[3])
    c = np.asarray(camera_center(rig.left))
    u = (hand - c) / np.linalg.norm(hand - c)
    perp = np.cross(u, [0.0, 1.0, 0.0])
    perp /= np.linalg.norm(perp)
    for along, across in ((0.25, 0.0), (-0.1, 0.0), (0.3, 0.04), (0.0, 0.02)):
        given = hand + along * u + across * perp  # the blob tracker's point on (or off) the ray
        obs = ArmObservation(grads, pts[0], jnp.asarray(given), jnp.asarray(False), jnp.eye(3), True, True)
        _, e_d = particle_errors(CFG, dims, rig, p, obs, truth)
        d = hand - given
        ray = given - c
        ref = d @ d - (d @ ray) ** 2 / (ray @ ray)
        np.testing.assert_allclose(float(e_d), ref, atol=1e-9)
        assert (float(e_d) < 1e-8) == (across == 0.0)
    # the filter uses the cue (its distance error carries to the next frame) only with 'ray'
    obs = ArmObservation(grads, pts[0], jnp.asarray(hand + 0.2 * u), jnp.asarray(False), jnp.eye(3), True, True)
    st = ArmState(jnp.broadcast_to(truth, (64, 7)), jnp.zeros(64), truth, jnp.asarray(1e-4), jnp.asarray(0.2))
    for mode, on in (("ray", True), ("ignore", False)):
        cfg = TrackerConfig(num_particles=64, ambiguous_hand=mode)
        new, info = arm_step(cfg, dims, rig, p, st, obs, key=jr.key(0))
        assert bool(new.e_d_prev != st.e_d_prev) == on  # Algorithm 1 step 4's divisor
        assert float(jnp.linalg.norm(info.hand - pts[3])) < 0.03
    with pytest.raises(ValueError, match="ambiguous_hand"):
        TrackerConfig(ambiguous_hand="depth")


def test_systematic_resampling_statistics():
    w = jnp.log(jnp.array([0.1, 0.2, 0.3, 0.4]))
    counts = np.zeros(4)
    for i in range(200):
        idx = np.asarray(systematic_resample(jr.key(i), w, 100))
        counts += np.bincount(idx, minlength=4)
        # systematic resampling is exact up to one particle per bin
        assert np.all(np.abs(np.bincount(idx, minlength=4) - np.array([10, 20, 30, 40])) <= 1)
    np.testing.assert_allclose(counts / counts.sum(), [0.1, 0.2, 0.3, 0.4], atol=0.005)


def _left_arm_setup(cfg):
    """(rig, dims, pose, gradient maps, model points, the left arm's params) of the test pose."""
    rig = armar_head_rig()
    dims = kin.HumanBodyDimensions.from_height(1.75)
    pose = _pose()
    grads, pts = _model_gradients(rig, dims, pose)
    return rig, dims, pose, grads, pts, jax.tree_util.tree_map(lambda x: x[0], arm_params(dims, cfg))


def test_step_with_all_particles_at_truth_keeps_it():
    cfg = TrackerConfig(num_particles=64)
    rig, dims, pose, grads, pts, p = _left_arm_setup(cfg)
    truth = jnp.concatenate([pose.left_arm, pose.left_shoulder_offset])
    st = ArmState(jnp.broadcast_to(truth, (64, 7)), jnp.zeros(64), truth, jnp.asarray(1e-4), jnp.asarray(0.2))
    new, info = jax.jit(lambda s, k: arm_step(cfg, dims, rig, p, s, _arm_obs(grads, pts, 0), key=k))(st, jr.key(1))
    assert float(jnp.linalg.norm(info.elbow - pts[2])) < 0.03
    assert float(jnp.linalg.norm(info.hand - pts[3])) < 0.03
    assert float(info.edge_error) < 0.4


def test_still_noise_counts_the_edge_error_from_its_floor():
    from jaxmocap.tracker._filter import _noise_scale, edge_error_floor, stillness

    cfg = TrackerConfig()
    # the pieces against their formulas
    for e, floor, still, run in ((0.3, 0.28, 1.0, 0), (0.3, 0.28, 0.5, 1), (0.3, 0.0, 1.0, 2), (0.9, 0.1, 1.0, 3)):
        ref = cfg.anneal[run] * np.clip(e - still * floor, cfg.noise_floor, 1.0)
        np.testing.assert_allclose(_noise_scale(cfg, jnp.asarray(e), run, jnp.asarray(floor), jnp.asarray(still)), ref,
                                   rtol=1e-6)  # fmt: skip
    np.testing.assert_allclose(_noise_scale(cfg, jnp.asarray(0.3), 0), 0.3, rtol=1e-6)  # the paper's
    floor = jnp.asarray(0.0)
    for e, want in ((0.3, 0.02), (0.3, 0.04), (0.01, 0.01), (0.5, 0.03)):  # up by the rise, down at once
        floor = edge_error_floor(cfg, floor, jnp.asarray(e))
        np.testing.assert_allclose(floor, want, rtol=1e-6)
    for moved, measured, want in ((0.0, True, 1.0), (0.015, True, 0.5), (0.05, True, 0.0), (0.0, False, 0.0)):
        np.testing.assert_allclose(stillness(cfg, jnp.asarray(moved), jnp.asarray(measured)), want, atol=1e-6)
    # in the filter: all particles at the truth, one run without IK samples, so the particles'
    # spread is the first run's noise; the estimate's hand is the measured hand (still = 1)
    n = 4000
    one = TrackerConfig(num_particles=n, num_runs=1, ik_sampling=False, alpha_prior=False, shoulder_search=0)
    rig, dims, pose, grads, pts, p = _left_arm_setup(one)
    truth = jnp.concatenate([pose.left_arm, pose.left_shoulder_offset])
    obs = _arm_obs(grads, pts, 0)
    spread = {}
    paper_noise = TrackerConfig(num_particles=n, num_runs=1, ik_sampling=False, alpha_prior=False, shoulder_search=0,
                                still_noise=0.0)  # fmt: skip
    moved_hand = pts[3] + jnp.array([0.05, 0.0, 0.0])
    for name, cfg_, floor, hand in (("floor", one, 0.28, pts[3]), ("no floor", one, 0.0, pts[3]),
                                    ("moving", one, 0.28, moved_hand), ("paper", paper_noise, 0.28, pts[3])):
        st = ArmState(jnp.broadcast_to(truth, (n, 7)), jnp.zeros(n), truth, jnp.asarray(1e-4), jnp.asarray(0.3),
                      jnp.asarray(floor))  # fmt: skip
        new, _ = arm_step(cfg_, dims, rig, p, st, obs._replace(hand=hand), key=jr.key(4))
        spread[name] = float(jnp.std(new.particles[:, 1]))  # theta2: no clamp near the truth
    np.testing.assert_allclose(spread["floor"], one.angle_noise * max(0.3 - 0.28, one.noise_floor), rtol=0.05)
    for name in ("no floor", "moving", "paper"):  # the paper's noise: proportional to the edge error
        np.testing.assert_allclose(spread[name], one.angle_noise * 0.3, rtol=0.05)
    # the floor follows the estimate's edge error; the paper's configuration turns it off
    assert TrackerConfig.paper().still_noise == 0.0
    with pytest.raises(ValueError, match="still_noise"):
        TrackerConfig(still_noise=-0.01)


def test_still_arm_weight_and_prior_against_their_formulas():
    """The stillness of the still-arm prior is (1 - across / radius) (1 - rise / edge), clipped:
    ``across`` the measured hand's offset from its running average across the left camera's
    viewing ray, ``rise`` the previous estimate's edge-error rise; in the filter the prior adds
    exactly -0.5 w |theta - theta_prev|^2 / sigma^2 to every particle's log weight."""
    from jaxmocap.tracker._filter import running_hand, still_arm_weight

    cfg = TrackerConfig(num_particles=256, num_runs=1, ik_sampling=False, alpha_prior=False, shoulder_search=0)
    rig, dims, pose, grads, pts, p = _left_arm_setup(cfg)
    truth = jnp.concatenate([pose.left_arm, pose.left_shoulder_offset])
    obs = _arm_obs(grads, pts, 0)
    e_g_truth = float(particle_errors(cfg, dims, rig, p, obs, truth)[0])
    hand = np.asarray(pts[3])
    ray = hand - np.asarray(camera_center(rig.left))
    ray /= np.linalg.norm(ray)
    across_dir = np.cross(ray, [0.0, 1.0, 0.0])
    across_dir /= np.linalg.norm(across_dir)
    r, de = cfg.still_prior_radius, cfg.still_prior_edge
    base = ArmState(jnp.broadcast_to(truth, (256, 7)), jnp.zeros(256), truth, jnp.asarray(1e-4),
                    jnp.asarray(e_g_truth), jnp.asarray(0.0), jnp.zeros(7), jnp.asarray(hand))  # fmt: skip
    for along, across, rise, want in ((0.0, 0.0, 0.0, 1.0), (0.05, 0.0, 0.0, 1.0), (0.0, 0.5 * r, 0.0, 0.5),
                                      (0.03, 0.25 * r, 0.5 * de, 0.375), (0.0, 2 * r, 0.0, 0.0),
                                      (0.0, 0.0, 2 * de, 0.0), (0.0, 0.0, -0.05, 1.0)):  # fmt: skip
        # the running average lies ``along`` the ray and ``across`` it from the measured hand
        st = base._replace(hand_slow=jnp.asarray(hand - along * ray - across * across_dir),
                           e_g_prev=jnp.asarray(e_g_truth - rise))  # fmt: skip
        np.testing.assert_allclose(float(still_arm_weight(cfg, dims, rig, p, st, obs)), want, atol=2e-3)
    # no measured hand, a fresh start (e_g_prev = 1), or no history: not still
    assert float(still_arm_weight(cfg, dims, rig, p, base, obs._replace(hand_measured=jnp.asarray(False)))) == 0.0
    assert float(still_arm_weight(cfg, dims, rig, p, base._replace(e_g_prev=jnp.asarray(1.0)), obs)) == 0.0
    assert float(still_arm_weight(cfg, dims, rig, p, base._replace(hand_slow=None), obs)) == 0.0
    # within still_prior_after frames of a fresh start: not yet (the start is converging)
    n = cfg.still_prior_after
    for tracked, want in ((0, 0.0), (n - 1, 0.0), (n, 1.0), (None, 1.0)):
        st = base._replace(frames_tracked=None if tracked is None else jnp.asarray(tracked, jnp.int32))
        np.testing.assert_allclose(float(still_arm_weight(cfg, dims, rig, p, st, obs)), want, atol=2e-3)
    # the running average: a + (1 - a) toward a measured hand, restarted after a fresh start,
    # held without a measurement
    a = cfg.still_prior_smoothing
    prev = jnp.asarray(hand + 0.02)
    st = base._replace(hand_slow=prev)
    np.testing.assert_allclose(running_hand(cfg, st, obs), a * hand + (1 - a) * (hand + 0.02), atol=1e-7)
    np.testing.assert_allclose(running_hand(cfg, st._replace(e_g_prev=jnp.asarray(1.0)), obs), hand, atol=1e-7)
    np.testing.assert_allclose(running_hand(cfg, st, obs._replace(hand_measured=jnp.asarray(False))), prev)
    # in the filter: the same key gives the same particles, and the log weights differ by the
    # prior's term (w from the running average a quarter radius across the ray)
    st = base._replace(hand_slow=jnp.asarray(hand - 0.25 * r * across_dir))
    w = float(still_arm_weight(cfg, dims, rig, p, st, obs))
    assert 0.5 < w < 0.8
    step = jax.jit(lambda c, s: arm_step(c, dims, rig, p, s, obs, key=jr.key(6)), static_argnums=0)
    on, off = step(cfg, st)[0], step(dataclasses.replace(cfg, still_prior=0.0), st)[0]
    np.testing.assert_array_equal(np.asarray(on.particles), np.asarray(off.particles))
    d2 = np.sum((np.asarray(on.particles[:, :4]) - np.asarray(truth[:4])) ** 2, axis=-1)
    assert d2.std() > 0  # the particles are spread (the adaptive noise), so the test can fail
    np.testing.assert_allclose(np.asarray(on.log_weights - off.log_weights), -0.5 * w * d2 / cfg.still_prior**2,
                               rtol=1e-3, atol=1e-4)  # fmt: skip
    # the running average and the frame count are carried in the state; a fresh start (the
    # first frame) restarts the count; the paper has no such prior
    np.testing.assert_allclose(np.asarray(on.hand_slow), a * hand + (1 - a) * np.asarray(st.hand_slow), atol=1e-6)
    assert int(on.frames_tracked) == n + 1
    fresh = step(cfg, init_arm_state(cfg, p, key=jr.key(7)))[0]
    assert int(fresh.frames_tracked) == 0
    assert int(step(cfg, fresh)[0].frames_tracked) == 1
    assert TrackerConfig.paper().still_prior == 0.0
    with pytest.raises(ValueError, match="still_prior"):
        TrackerConfig(still_prior=-0.1)
    with pytest.raises(ValueError, match="still_prior_radius"):
        TrackerConfig(still_prior_radius=0.0)


def test_coasting_carries_the_cloud_by_the_estimates_last_change():
    """Without a 3-D hand, every particle moves by coast_velocity times the estimate's last
    change before the first run (with no diffusion the whole step is that shift); with a
    measured hand, after a fresh start, or in the paper's configuration it does not."""
    cfg = TrackerConfig(num_particles=16, angle_noise=0.0, offset_noise=0.0, ik_sampling=False)
    rig, dims, pose, grads, pts, p = _left_arm_setup(cfg)
    truth = jnp.concatenate([pose.left_arm, pose.left_shoulder_offset])
    v = jnp.array([0.05, -0.04, 0.03, -0.1, 0.0, 0.0, 0.0])
    st = ArmState(jnp.broadcast_to(truth, (16, 7)), jnp.zeros(16), truth, jnp.asarray(1e-4), jnp.asarray(0.3),
                  jnp.asarray(0.0), v)  # fmt: skip
    step = jax.jit(lambda c, s, o: arm_step(c, dims, rig, p, s, o, key=jr.key(5)), static_argnums=0)
    lost, measured = _arm_obs(grads, pts, 0, measured=False), _arm_obs(grads, pts, 0)
    new, info = step(cfg, st, lost)
    carried = truth + cfg.coast_velocity * v
    np.testing.assert_allclose(np.asarray(new.particles), np.broadcast_to(carried, (16, 7)), atol=1e-6)
    np.testing.assert_allclose(np.asarray(info.estimate), carried, atol=1e-6)
    np.testing.assert_allclose(np.asarray(new.velocity), cfg.coast_velocity * v, atol=1e-6)
    for c, o in ((cfg, measured), (TrackerConfig.paper(**{f: getattr(cfg, f) for f in
                                                            ("num_particles", "angle_noise", "offset_noise",
                                                             "ik_sampling")}), lost)):  # fmt: skip
        new, _ = step(c, st, o)
        np.testing.assert_allclose(np.asarray(new.particles), np.broadcast_to(truth, (16, 7)), atol=1e-6)
        np.testing.assert_allclose(np.asarray(new.velocity), 0.0, atol=1e-6)
    # the change is clipped to coast_max_step per angle, and 0 after a fresh start
    jumped = st._replace(estimate=truth - jnp.array([0.5, -0.5, 0.1, 0.0, 0.01, 0.0, 0.0]))
    new, _ = step(cfg, jumped, measured)
    np.testing.assert_allclose(np.asarray(new.velocity), [0.3, -0.3, 0.1, 0.0, 0.0, 0.0, 0.0], atol=1e-6)
    new, _ = step(cfg, jumped._replace(e_g_prev=jnp.asarray(1.0)), measured)
    np.testing.assert_allclose(np.asarray(new.velocity), 0.0, atol=1e-6)
    with pytest.raises(ValueError, match="coast_velocity"):
        TrackerConfig(coast_velocity=-0.1)


def test_coasting_follows_an_arm_whose_hand_is_lost():
    """Ideal edges, the left arm swinging on at 0.03 rad a frame after its hand is lost (frame
    5 on): carried on by its last change, the cloud stays nearer the elbow than diffusion alone."""
    rig = armar_head_rig()
    dims = kin.HumanBodyDimensions.from_height(1.75)
    t = 16
    poses = []
    for k in range(t):
        pose = _pose()
        poses.append(kin.UpperBodyPose(pose.head, pose.base_euler, pose.left_arm.at[0].add(0.03 * k),
                                       pose.right_arm.at[3].add(-0.03 * k), pose.left_shoulder_offset,
                                       pose.right_shoulder_offset))  # fmt: skip
    obs, pts = _ideal_sequence(rig, dims, poses)
    obs = obs._replace(hands_measured=jnp.broadcast_to(jnp.arange(t)[:, None] < 5, (t, 2)))
    errors = {}
    for gain in (0.0, 0.6):
        cfg = TrackerConfig(num_particles=100, coast_velocity=gain)
        run = jax.jit(lambda o, k: track_arms(cfg, dims, rig, o, key=k))
        errors[gain] = np.mean([np.linalg.norm(np.asarray(run(obs, jr.key(k))[1].elbow[5:, 0]) - np.asarray(pts[5:, 2]),
                                               axis=-1).mean() for k in range(3)])  # fmt: skip
    # measured (float32 script, keys 0-2): 33.7 mm without, 23.2 mm with 0.6
    assert errors[0.6] < 0.8 * errors[0.0], errors


def test_filter_holds_while_nobody_is_seen():
    """Neither head nor hand measured: state and estimate are kept bit for bit (the edges alone
    would fit the background); seen again, the filter moves on."""
    cfg = TrackerConfig(num_particles=64)
    rig, dims, _, grads, pts, p = _left_arm_setup(cfg)
    st = init_arm_state(cfg, p, key=jr.key(2))
    step = jax.jit(lambda s, o, k: arm_step(cfg, dims, rig, p, s, o, key=k))
    unseen = _arm_obs(jnp.zeros_like(grads), pts, 0, measured=False)._replace(person_seen=jnp.array(False))
    st = st._replace(e_d_prev=jnp.asarray(1e-4), e_g_prev=jnp.asarray(0.3))
    held, info = step(st, unseen, jr.key(3))
    for a, b in zip(held[:3], st[:3]):  # particles, weights, estimate
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(np.asarray(info.estimate), np.asarray(st.estimate))
    # ... with a fresh start's errors, so that the noise is widest when the person returns
    assert float(held.e_g_prev) == 1.0 and float(held.e_d_prev) == pytest.approx(cfg.t_d**2)
    moved, _ = step(st, unseen._replace(person_seen=jnp.array(True)), jr.key(3))
    assert not np.array_equal(np.asarray(moved.particles), np.asarray(st.particles))


def test_both_arms_hold_only_when_neither_head_nor_hand_is_measured():
    """A hand hidden (or passing the face, the head then unmeasured) keeps the filters running on
    the edge cue; only a frame without the head and both hands holds them."""
    from jaxmocap.tracker import init_tracker, tracker_step

    rig = armar_head_rig()
    dims = kin.HumanBodyDimensions.from_height(1.75)
    grads, pts = _model_gradients(rig, dims, _pose())
    cfg = TrackerConfig(num_particles=32)
    st = init_tracker(cfg, dims, key=jr.key(4), dtype=jnp.float64)
    step = jax.jit(lambda o: tracker_step(cfg, dims, rig, st, o, key=jr.key(5))[0])

    def obs(head, hands):
        return FrameObservation(grads, pts[0], pts[jnp.array([3, 6])], jnp.asarray(hands), jnp.eye(3), jnp.asarray(head))

    same = lambda a: np.array_equal(np.asarray(a.arms.particles), np.asarray(st.arms.particles))  # noqa: E731
    assert same(step(obs(False, [False, False])))
    for head, hands in ((True, [False, False]), (False, [True, False]), (False, [False, True])):
        assert not same(step(obs(head, hands))), (head, hands)


def test_tracker_step_has_no_host_callback():
    """A host callback (e.g. eqx.error_if) keeps the compiled capture chain out of JAX's
    persistent compilation cache (the command's second run would compile it again)."""
    from jaxmocap.tracker import init_tracker, tracker_step

    rig = armar_head_rig()
    dims = kin.HumanBodyDimensions.from_height(1.75)
    grads, pts = _model_gradients(rig, dims, _pose())
    cfg = TrackerConfig(num_particles=16)
    st = init_tracker(cfg, dims, key=jr.key(0))
    obs = FrameObservation(grads, pts[0], pts[jnp.array([3, 6])], jnp.array([True, True]), jnp.eye(3),
                           jnp.array(True))  # fmt: skip
    text = str(jax.make_jaxpr(lambda s, o: tracker_step(cfg, dims, rig, s, o, key=jr.key(1)))(st, obs))
    assert "callback" not in text


def _ideal_sequence(rig, dims, poses):
    """Observations of a sequence of poses on ideal edge maps (head and hands measured), and the
    model points per frame."""
    frames = [_model_gradients(rig, dims, pose) for pose in poses]
    grads = jnp.stack([f[0] for f in frames])
    pts = jnp.stack([f[1] for f in frames])
    t = len(poses)
    obs = FrameObservation(grads, pts[:, 0], pts[:, jnp.array([3, 6])], jnp.ones((t, 2), bool),
                           jnp.broadcast_to(jnp.eye(3), (t, 3, 3)), jnp.ones(t, bool))  # fmt: skip
    return obs, pts


def test_tracking_recovers_angles_on_ideal_edges():
    rig = armar_head_rig()
    dims = kin.HumanBodyDimensions.from_height(1.75)
    poses = []
    for t in range(12):
        ph = t / 12 * np.pi
        pose = _pose()
        poses.append(kin.UpperBodyPose(pose.head, pose.base_euler, pose.left_arm.at[0].add(0.3 * np.sin(ph)),
                                       pose.right_arm.at[3].add(-0.3 * np.sin(ph)), pose.left_shoulder_offset,
                                       pose.right_shoulder_offset))  # fmt: skip
    obs, pts = _ideal_sequence(rig, dims, poses)
    cfg = TrackerConfig(num_particles=100)
    _, info = jax.jit(lambda o, k: track_arms(cfg, dims, rig, o, key=k))(obs, jr.key(0))
    elbow_err = np.linalg.norm(np.asarray(info.elbow) - np.asarray(pts[:, jnp.array([2, 5])]), axis=-1)
    hand_err = np.linalg.norm(np.asarray(info.hand) - np.asarray(pts[:, jnp.array([3, 6])]), axis=-1)
    assert np.median(elbow_err[4:]) < 0.05, elbow_err
    assert np.median(hand_err[4:]) < 0.03, hand_err
    assert np.all(np.isfinite(np.asarray(info.estimate)))


def test_config_validation():
    with pytest.raises(ValueError, match="fusion must be one of"):
        TrackerConfig(fusion="sum")
    with pytest.raises(ValueError, match="ik_fraction"):
        TrackerConfig(ik_fraction=1.5)
    with pytest.raises(ValueError, match="anneal needs 6"):
        TrackerConfig(num_runs=6)
    assert TrackerConfig().num_ik_particles == 90
    assert TrackerConfig(ik_sampling=False).num_ik_particles == 0
    p = arm_params(kin.HumanBodyDimensions.from_height(1.7), CFG)
    st = init_arm_state(CFG, jax.tree_util.tree_map(lambda x: x[0], p), key=jr.key(0))
    assert st.particles.shape == (150, 7) and np.all(np.asarray(st.particles[:, 3]) <= 0)


def test_postprocessing_keeps_positions_and_removes_flips():
    from jaxmocap.tracker import smooth_arm_trajectory

    dims = kin.HumanBodyDimensions.from_height(1.75)
    rng = np.random.default_rng(0)
    t = 40
    base = np.linspace([0.2, 0.1, 2.9], [0.25, 0.05, 3.1], t)  # axis-angle crossing |v| = pi
    elbow = np.where(np.arange(t) < 20, -0.8, 0.0)  # straight elbow in the second half
    th = np.concatenate([base, elbow[:, None]], 1)
    # the raw filter output flips representation on odd frames and twists at the straight elbow
    raw = th.copy()
    n = np.linalg.norm(raw[:, :3], axis=1, keepdims=True)
    raw[1::2, :3] = raw[1::2, :3] / n[1::2] * (n[1::2] - 2 * np.pi)
    twist = np.asarray(kin.axis_angle_to_matrix(raw[:, :3])) @ np.asarray(kin.elementary_rotation(1, rng.uniform(-1, 1, t)))
    raw[20:, :3] = np.asarray(kin.matrix_to_axis_angle(twist[20:]))
    out = np.asarray(smooth_arm_trajectory(jnp.asarray(raw)))
    s = jnp.zeros(3)
    fk = lambda a: np.asarray(jax.vmap(lambda x: jnp.stack(kin.arm_forward_kinematics(s, jnp.eye(3), x, dims.a, dims.b)))(jnp.asarray(a)))
    np.testing.assert_allclose(fk(out), fk(raw), atol=1e-9)  # elbow and hand unchanged
    # no 2 pi representation flips: consecutive vectors stay close
    assert np.abs(np.diff(out[:, :3], axis=0)).max() < 0.5
    assert np.abs(np.diff(raw[:, :3], axis=0)).max() > 1.0
    # no twist jumps: consecutive shoulder rotations differ by a small geodesic angle
    r = np.asarray(kin.axis_angle_to_matrix(out[:, :3]))
    steps = np.linalg.norm(np.asarray(kin.matrix_to_axis_angle(np.swapaxes(r[:-1], 1, 2) @ r[1:])), axis=1)
    assert steps.max() < 0.05, steps.max()
    r_raw = np.asarray(kin.axis_angle_to_matrix(raw[:, :3]))
    raw_steps = np.linalg.norm(np.asarray(kin.matrix_to_axis_angle(np.swapaxes(r_raw[:-1], 1, 2) @ r_raw[1:])), axis=1)
    assert raw_steps.max() > 0.5


def test_ik_samples_of_a_stretched_arm_reach_the_hand():
    """Algorithm 2's step-2 clamp leaves the IK hand |c| - f (a + b) short of a hand at |c|
    (closed form): with the paper's f = 0.95 a straight arm's samples fall outside t_d, with the
    default 0.99 inside it."""
    from jaxmocap.tracker._filter import _ik_particles, arm_points

    rig, dims, pose, grads, pts, p = _left_arm_setup(CFG)
    offset = pose.left_shoulder_offset
    shoulder = pts[0] + p.default_shoulder + offset
    reach = float(dims.a + dims.b)
    direction = jnp.array([0.3, 0.9, -0.3]) / jnp.linalg.norm(jnp.array([0.3, 0.9, -0.3]))
    hand = shoulder + 0.995 * reach * direction  # an almost straight arm
    obs = ArmObservation(grads, pts[0], hand, jnp.asarray(True), jnp.eye(3))
    for fraction, inside in ((0.95, False), (0.99, True)):
        cfg = TrackerConfig(reach_fraction=fraction, ik_noise=0.0)
        assert (fraction == 0.99) == (TrackerConfig().reach_fraction == fraction)
        ik = _ik_particles(cfg, dims, p, obs, offset, jr.key(0), 32)
        hands = jax.vmap(lambda q: arm_points(dims, p, obs, q)[2])(ik)
        short = np.linalg.norm(np.asarray(hands - hand), axis=-1)
        np.testing.assert_allclose(short, (0.995 - fraction) * reach, atol=1e-5)
        assert bool(np.all(short < cfg.t_d)) == inside
    assert TrackerConfig.paper().reach_fraction == kin.REACH_FRACTION == 0.95


def test_alpha_prior_marks_elbows_off_the_human_arc():
    """Configurations built by Algorithm 2 at a known alpha: inside the arm's range (or within
    the margin) they pass, beyond it they are marked; the filter's weights drop by the penalty."""
    from jaxmocap.tracker._filter import _outside_alpha_range, _particle_points

    def outside_range(cfg, parts):
        return _outside_alpha_range(cfg, p, obs, *_particle_points(dims, p, obs, parts))

    rig, dims, pose, grads, pts, p = _left_arm_setup(CFG)
    obs = _arm_obs(grads, pts, 0)
    offset = pose.left_shoulder_offset
    shoulder = pts[0] + p.default_shoulder + offset
    lo, hi = CFG.alpha_left
    m = CFG.alpha_margin
    alphas = np.array([lo + 0.1, 0.5 * (lo + hi), hi - 0.1, hi + 0.5 * m, hi + 2 * m, lo - 2 * m, hi + 2.5])
    expect = np.array([False, False, False, False, True, True, True])
    theta = jax.vmap(lambda a: kin.arm_inverse_kinematics(jnp.eye(3), shoulder, pts[3], dims.a, dims.b, a))(
        jnp.asarray(alphas)
    )
    parts = jnp.concatenate([theta, jnp.broadcast_to(offset, (len(alphas), 3))], -1)
    np.testing.assert_array_equal(np.asarray(outside_range(CFG, parts)), expect)
    # off: the paper's filter holds only its IK samples to the range
    st = ArmState(parts, jnp.zeros(len(alphas)), parts[1], jnp.asarray(1e-4), jnp.asarray(0.2))
    for prior in (True, False):
        cfg = TrackerConfig(num_particles=len(alphas), num_runs=1, alpha_prior=prior, ik_sampling=False,
                            angle_noise=0.0, offset_noise=0.0, elbow_prior=0.0)  # fmt: skip
        new, _ = arm_step(cfg, dims, rig, p, st, obs, key=jr.key(0))
        e_g, e_d = jax.vmap(lambda q: particle_errors(cfg, dims, rig, p, obs, q))(new.particles)
        plain = fuse_prioritized(e_g, e_d, st.e_d_prev, cfg, jnp.asarray(True))[0]
        outside = np.asarray(outside_range(cfg, new.particles))
        np.testing.assert_allclose(np.asarray(new.log_weights), np.asarray(plain) - prior * cfg.alpha_penalty * outside,
                                   rtol=1e-6, atol=1e-5)  # fmt: skip


def test_elbow_prior_weighs_a_jump_of_the_elbow_by_its_transition_prior():
    """Closed form of the robust normal (0 at the previous elbow, log(floor) far away), and in
    the filter: two modes with the hand in the same place, an elbow 0.27 m from the previous
    estimate's loses exactly that log prior; not after a fresh start, nor before
    ``elbow_prior_after`` frames."""
    from jaxmocap.tracker._filter import _particle_points, elbow_jump_log_prior

    cfg = TrackerConfig(num_particles=8, num_runs=1, ik_sampling=False, alpha_prior=False, angle_noise=0.0,
                        offset_noise=0.0, still_prior=0.0)  # fmt: skip
    sigma, eps = cfg.elbow_prior, cfg.elbow_prior_floor
    prev = jnp.array([0.1, 0.2, 2.0])
    d = jnp.array([0.0, sigma, 2 * sigma, 10.0])
    got = elbow_jump_log_prior(cfg, prev + d[:, None] * jnp.array([0.0, 0.6, 0.8]), prev)
    np.testing.assert_allclose(got, np.log((1 - eps) * np.exp(-0.5 * np.asarray(d) ** 2 / sigma**2) + eps), rtol=1e-12)
    np.testing.assert_allclose(got[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(got[-1], np.log(eps), rtol=1e-9)

    rig, dims, pose, grads, pts, p = _left_arm_setup(cfg)
    obs = _arm_obs(grads, pts, 0)
    offset = pose.left_shoulder_offset
    shoulder = pts[0] + p.default_shoulder + offset
    alphas = jnp.array([0.8, 0.8, 0.8, 0.8, 2.6, 2.6, 2.6, 2.6])  # two elbows on the same hand
    theta = jax.vmap(lambda a: kin.arm_inverse_kinematics(jnp.eye(3), shoulder, pts[3], dims.a, dims.b, a))(alphas)
    parts = jnp.concatenate([theta, jnp.broadcast_to(offset, (8, 3))], -1)
    elbows = _particle_points(dims, p, obs, parts)[1]
    assert float(jnp.linalg.norm(elbows[4] - elbows[0])) > 0.25
    for e_g_prev, tracked, on in ((0.2, 10, True), (1.0, 10, False), (0.2, cfg.elbow_prior_after - 1, False)):
        st = ArmState(parts, jnp.zeros(8), parts[0], jnp.asarray(1e-4), jnp.asarray(e_g_prev),
                      frames_tracked=jnp.asarray(tracked, jnp.int32))  # fmt: skip
        new, _ = arm_step(cfg, dims, rig, p, st, obs, key=jr.key(0))
        e_g, e_d = jax.vmap(lambda q: particle_errors(cfg, dims, rig, p, obs, q))(new.particles)
        plain = fuse_prioritized(e_g, e_d, st.e_d_prev, cfg, jnp.asarray(True))[0]
        new_elbows = _particle_points(dims, p, obs, new.particles)[1]
        prior = elbow_jump_log_prior(cfg, new_elbows, elbows[0]) if on else 0.0
        np.testing.assert_allclose(np.asarray(new.log_weights), np.asarray(plain + prior), rtol=1e-6, atol=1e-6)
        if on:  # the mode at the previous elbow keeps its weight, the far one (1.8 sigma) loses 1.7
            far = np.asarray(jnp.linalg.norm(new_elbows - elbows[0], axis=-1)) > 0.25
            assert far.sum() == 4 and np.all(np.asarray(prior)[far] < -1.5), prior
            np.testing.assert_allclose(np.asarray(prior)[~far], 0.0, atol=1e-6)


def _raised_left_arm_pose(shoulder_y, left_arm=(0.0, 0.0, -1.4, -0.4)):
    """The test pose with the left upper arm raised sideways (nearly horizontal) and the left
    shoulder ``shoulder_y`` (m) off the body model's height."""
    pose = _pose()
    return kin.UpperBodyPose(pose.head, pose.base_euler, jnp.asarray(left_arm, jnp.float32), pose.right_arm,
                             jnp.array([0.0, shoulder_y, 0.0]), pose.right_shoulder_offset)  # fmt: skip


def test_shoulder_search_finds_the_height_of_a_raised_arm():
    rig = armar_head_rig()
    dims = kin.HumanBodyDimensions.from_height(1.75)
    p = jax.tree_util.tree_map(lambda x: x[0], arm_params(dims, CFG))
    profile_of = jax.jit(lambda g, o, est: shoulder_frame_profile(CFG, dims, rig, p, o, est))
    for truth_y in (-0.025, 0.015):
        pose = _raised_left_arm_pose(truth_y)
        grads, pts = _model_gradients(rig, dims, pose)
        # the estimate's angles are the truth's, its height the body model's
        est = jnp.concatenate([pose.left_arm, jnp.zeros(3)])
        profile, weight = profile_of(grads, _arm_obs(grads, pts, 0), est)
        heights = np.linspace(-CFG.shoulder_search_range, CFG.shoulder_search_range, CFG.shoulder_search)
        assert abs(heights[int(np.argmin(profile))] - truth_y) <= 0.5 * (heights[1] - heights[0]) + 1e-6, profile
        # the profile's minimum is sharp (a V more than a parabola): refined within a step
        assert abs(float(shoulder_height(CFG, p, profile)) - truth_y) < heights[1] - heights[0]
        assert float(weight) > 0.9  # a raised upper arm counts fully
    # a hanging upper arm hardly counts, an unmeasured hand not at all
    pose = _raised_left_arm_pose(0.0, left_arm=(0.0, 0.0, 0.0, -0.3))
    grads, pts = _model_gradients(rig, dims, pose)
    est = jnp.concatenate([pose.left_arm, jnp.zeros(3)])
    assert float(profile_of(grads, _arm_obs(grads, pts, 0), est)[1]) < 0.01
    assert float(profile_of(grads, _arm_obs(grads, pts, 0, measured=False), est)[1]) == 0.0


def test_shoulder_profile_update_and_refinement():
    cfg = TrackerConfig(shoulder_search=9, shoulder_search_memory=0.8)
    p = jax.tree_util.tree_map(lambda x: x[0], arm_params(kin.HumanBodyDimensions.from_height(1.75), cfg))
    heights = np.linspace(-cfg.shoulder_search_range, cfg.shoulder_search_range, 9)
    # the parabola through the minimum and its neighbours is exact for a quadratic profile
    for y0 in (-0.013, 0.0, 0.021):
        q = jnp.asarray((heights - y0) ** 2)
        np.testing.assert_allclose(float(shoulder_height(cfg, p, q)), y0, atol=1e-6)
    # the initial profile's minimum is the body model's shoulder
    assert float(shoulder_height(cfg, p, initial_shoulder_profile(cfg, p))) == pytest.approx(0.0, abs=1e-9)
    # the update moves toward the weighted mean of the arms' profiles at (1 - memory) max(w)
    rng = np.random.default_rng(0)
    prev, frames = rng.random(9), rng.random((2, 9))
    w = np.array([0.3, 0.6])
    expected = prev + 0.2 * 0.6 * ((w[:, None] * frames).sum(0) / w.sum() - prev)
    np.testing.assert_allclose(update_shoulder_profile(cfg, jnp.asarray(prev), jnp.asarray(frames), jnp.asarray(w)),
                               expected, rtol=1e-6)  # fmt: skip
    # no evidence (both weights 0): unchanged
    np.testing.assert_array_equal(update_shoulder_profile(cfg, jnp.asarray(prev), jnp.asarray(frames), jnp.zeros(2)),
                                  prev)  # fmt: skip
    with pytest.raises(ValueError, match="shoulder_search must be 0"):
        TrackerConfig(shoulder_search=1)
    with pytest.raises(ValueError, match="shoulder_search_memory"):
        TrackerConfig(shoulder_search_memory=1.0)


def test_shoulder_search_places_the_shoulder_the_edges_alone_do_not():
    # a shoulder 25 mm above the body model's, the left upper arm raised and moving; ideal edges
    rig = armar_head_rig()
    dims = kin.HumanBodyDimensions.from_height(1.75)
    phases = np.sin(np.arange(14) / 14 * np.pi)
    obs, pts = _ideal_sequence(rig, dims, [
        _raised_left_arm_pose(-0.025, left_arm=(0.0, 0.3 * q, -1.3 + 0.3 * q, -0.6)) for q in phases])  # fmt: skip
    # the search alone: the still-arm prior holds a slowly moving arm's angles, which delays the
    # offset's move to the searched height (measured: -16 mm instead of -25 mm after 14 frames);
    # the elbow prior, which weighs the same particles, moved the last frame's offset (-6.6 mm)
    cfg = TrackerConfig(num_particles=100, still_prior=0.0, elbow_prior=0.0)
    state, info = jax.jit(lambda o, k: track_arms(cfg, dims, rig, o, key=k))(obs, jr.key(0))
    offset_y = np.asarray(info.estimate[:, 0, 5])
    assert np.all(np.abs(offset_y[-5:] + 0.025) < 0.01), offset_y
    elbow_err = np.linalg.norm(np.asarray(info.elbow[:, 0]) - np.asarray(pts[:, 2]), axis=-1)
    assert np.median(elbow_err[-5:]) < 0.03, elbow_err
    assert state.shoulder_profile.shape == (cfg.shoulder_search,)
    # a state without the profile (built by hand) continues with a fresh one
    more, _ = jax.jit(lambda o, s, k: track_arms(cfg, dims, rig, o, key=k, state=s))(
        obs, state._replace(shoulder_profile=None), jr.key(1))  # fmt: skip
    assert more.shoulder_profile.shape == (cfg.shoulder_search,)
    # and one without the still-arm prior's history starts it at the first frame's hands (not at
    # the origin, which would read as a still hand on its viewing ray)
    first = jax.tree_util.tree_map(lambda x: x[:1], obs)
    bare = state._replace(arms=state.arms._replace(hand_slow=None, frames_tracked=None))
    one, _ = jax.jit(lambda o, s, k: track_arms(cfg, dims, rig, o, key=k, state=s))(first, bare, jr.key(2))
    measured = np.asarray(first.hands_measured[0])
    assert measured.any()
    np.testing.assert_allclose(np.asarray(one.arms.hand_slow)[measured], np.asarray(first.hands[0])[measured],
                               atol=1e-6)  # fmt: skip
