"""The annealed particle filter of one arm (Azad et al. 2008, Sections III-VII), vmapped over arms.

State of one arm: 7 DoF per particle, ``s = (theta1, theta2, theta3, theta4, o_x, o_y, o_z)``:
shoulder axis-angle, elbow angle and the adaptive shoulder offset (body frame). The shoulder is
``head + R_b (default_shoulder + o)``; the head comes from the head tracker (hierarchical search,
Section III).

One frame = ``num_runs`` runs (annealing layers, Deutscher et al. 2000) of: resample by the last
weights, diffuse with noise (Section V: proportional to the arm's edge error), in the first run
replace ``ik_fraction`` of the particles by Algorithm-2 samples (Section VII), clamp to the joint
space, weight by Algorithm 1. Before the first run, an arm whose hand has no 3-D measurement has
its particles carried on by the estimate's last change (``TrackerConfig.coast_velocity``).
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int, PRNGKeyArray

import kinematics as kin

from .. import _random as rng
from .._resampling import systematic_resample
from ..cameras import StereoRig, camera_center
from ._config import FilterParams, TrackerConfig
from ._likelihood import edge_error, fuse


DOF = 7


class ArmParams(eqx.Module):
    """Per-arm constants (stacked with a leading axis of 2: left, right)."""

    default_shoulder: Float[Array, "3"]
    offset_min: Float[Array, "3"]
    offset_max: Float[Array, "3"]
    alpha_range: Float[Array, "2"]


class ArmState(NamedTuple):
    """Filter state of one arm (leading axis 2 when both arms are stacked)."""

    particles: Float[Array, "P 7"]
    log_weights: Float[Array, " P"]
    estimate: Float[Array, " 7"]
    e_d_prev: Float[Array, ""]
    """Squared distance error (m^2) of the previous estimate (Algorithm 1 step 4)."""
    e_g_prev: Float[Array, ""]
    """Edge error of the previous estimate (drives the adaptive noise)."""
    e_g_floor: Float[Array, ""] | None = None
    """Lower envelope of the estimate's edge error over the frames (``TrackerConfig.still_noise``);
    None in a state built by hand: 0."""
    velocity: Float[Array, " 7"] | None = None
    """The estimate's change over the last frame (``TrackerConfig.coast_velocity``); None in a
    state built by hand: 0."""
    hand_slow: Float[Array, "3"] | None = None
    """Running average of the measured hand (``TrackerConfig.still_prior``); None in a state
    built by hand: no history, the arm does not count as still (``track_arms`` starts the
    history at the first frame's hands)."""
    frames_tracked: Int[Array, ""] | None = None
    """Frames since the last fresh start (``TrackerConfig.still_prior_after``); None in a state
    built by hand: as many as that."""


class ArmObservation(NamedTuple):
    """What one arm filter sees in one frame."""

    gradients: Float[Array, "2 H W"]
    """Gradient maps of the left and right image, in [0, 1]."""
    head: Float[Array, "3"]
    hand: Float[Array, "3"]
    hand_measured: Bool[Array, ""]
    base_rotation: Float[Array, "3 3"]
    person_seen: Bool[Array, ""] | bool = True
    """Whether the head or a hand was measured this frame; when not (the person left the view, a
    black frame) the filter holds its state and estimate (see :func:`arm_step`)."""
    hand_ray_only: Bool[Array, ""] | bool = False
    """Whether only the hand's viewing ray from the left camera (through ``hand``) is known, not
    its depth (a hand overlapping the face or the other hand in the images)."""


class ArmInfo(NamedTuple):
    """Per-frame output of one arm."""

    estimate: Float[Array, " 7"]
    shoulder: Float[Array, "3"]
    elbow: Float[Array, "3"]
    hand: Float[Array, "3"]
    edge_error: Float[Array, ""]
    distance_error: Float[Array, ""]
    """|p_h - f_d(s)| of the estimate in metres (NaN-free; for a ray-only hand the distance from
    its viewing ray; 0 when the distance cue is off)."""
    ess: Float[Array, ""]
    """Effective sample size of the last run's weights."""


def arm_params(dims: kin.HumanBodyDimensions, config: TrackerConfig) -> ArmParams:
    """Stacked (left, right) per-arm constants."""
    return ArmParams(
        default_shoulder=jnp.stack([dims.left_shoulder, dims.right_shoulder]),
        offset_min=jnp.stack([dims.left_offset_min, dims.right_offset_min]),
        offset_max=jnp.stack([dims.left_offset_max, dims.right_offset_max]),
        alpha_range=jnp.array([config.alpha_left, config.alpha_right], dtype=dims.a.dtype),
    )


def _shoulder(p: ArmParams, obs: ArmObservation, offset: Array) -> Array:
    return obs.head + obs.base_rotation @ (p.default_shoulder + offset)


def arm_points(dims, p: ArmParams, obs: ArmObservation, s: Float[Array, " 7"]):
    """Shoulder, elbow and hand of one configuration."""
    shoulder = _shoulder(p, obs, s[4:])
    elbow, hand = kin.arm_forward_kinematics(shoulder, obs.base_rotation, s[:4], dims.a, dims.b)
    return shoulder, elbow, hand


def particle_errors(config: TrackerConfig, dims, rig: StereoRig, p: ArmParams, obs: ArmObservation,
                    s: Float[Array, " 7"]) -> tuple[Array, Array]:  # fmt: skip
    """Algorithm 1 steps 1-2 for one particle: (e_g averaged over both cameras, e_d in m^2)."""
    shoulder, elbow, hand = arm_points(dims, p, obs, s)
    errs = []
    for k, cam in enumerate((rig.left, rig.right)):
        pts, valid = kin.arm_contour_points(dims, shoulder, elbow, hand, camera_center(cam),
                                            config.contour_points)  # fmt: skip
        ok = jnp.repeat(valid, config.contour_points)
        errs.append(edge_error(obs.gradients[k], cam, pts.reshape(-1, 3), ok))
    e_g = 0.5 * (errs[0] + errs[1])
    d = obs.hand - hand
    e_d = jnp.sum(d**2)
    if config.ambiguous_hand == "ray":
        # squared distance from the viewing ray: the part of d along the ray is not measured
        ray = obs.hand - camera_center(rig.left)
        along = jnp.dot(d, ray) ** 2 / jnp.maximum(jnp.sum(ray**2), 1e-12)
        e_d = jnp.where(obs.hand_ray_only, jnp.maximum(e_d - along, 0.0), e_d)
    return e_g, e_d


def _distance_cue_on(config: TrackerConfig, obs: ArmObservation) -> Array:
    """Whether the distance cue is used: a measured hand, or (``ambiguous_hand='ray'``) a hand
    whose viewing ray is known."""
    on = jnp.asarray(obs.hand_measured)
    return on | jnp.asarray(obs.hand_ray_only) if config.ambiguous_hand == "ray" else on


def _noise_scale(config: TrackerConfig, e_g_prev: Array, run: int, e_g_floor: Array | None = None,
                 still: Array | None = None) -> Array:  # fmt: skip
    """Noise multiplier of annealing run ``run``: anneal[run] times the arm's edge error
    (adaptive, Section V; floored) or a constant. With ``e_g_floor`` and ``still`` (in [0, 1]),
    the edge error counts from ``still`` times that floor (``TrackerConfig.still_noise``)."""
    if config.noise == "adaptive":
        e = e_g_prev if e_g_floor is None or still is None else e_g_prev - still * e_g_floor
        level = jnp.clip(e, config.noise_floor, 1.0)
    else:
        level = jnp.asarray(config.constant_noise_scale, e_g_prev.dtype)
    return config.anneal[run] * level


def edge_error_floor(config: TrackerConfig, floor_prev: Array, e_g: Array) -> Array:
    """The running lower envelope of an arm's edge error: it follows the error down at once and
    up by at most ``still_noise_rise`` a frame."""
    return jnp.minimum(e_g, floor_prev + config.still_noise_rise)


def stillness(config: TrackerConfig, moved: Array, hand_measured: Array) -> Array:
    """How still the arm is, in [0, 1]: 1 when the measured hand is where the previous estimate
    put it, 0 from ``still_noise`` metres away on (and without a measured hand)."""
    return jnp.where(hand_measured, jnp.clip(1.0 - moved / config.still_noise, 0.0, 1.0), 0.0)


def estimate_change(config: TrackerConfig, state: ArmState, estimate: Float[Array, " 7"]) -> Float[Array, " 7"]:
    """The angles' change from the previous estimate to ``estimate`` (``ArmState.velocity``),
    each clipped to ``coast_max_step``; 0 for the shoulder offsets, and 0 after a fresh start
    (``e_g_prev`` = 1: :func:`init_arm_state`, or the filter held while nobody was seen), whose
    estimate is not a tracked pose (zeros at init)."""
    lim = config.coast_max_step
    change = jnp.clip(estimate[:4] - state.estimate[:4], -lim, lim)
    change = jnp.where(state.e_g_prev < 1.0, change, 0.0)
    return jnp.concatenate([change, jnp.zeros((DOF - 4,), change.dtype)])


def running_hand(config: TrackerConfig, state: ArmState, obs: ArmObservation) -> Float[Array, " 3"]:
    """The measured hand's running average after this frame (``ArmState.hand_slow``): moved
    toward a measured hand by ``still_prior_smoothing``, restarted at it after a fresh start
    (``e_g_prev`` = 1, as in :func:`estimate_change`), held while the hand is not measured."""
    measured = jnp.asarray(obs.hand_measured)
    if state.hand_slow is None:
        return jnp.where(measured, obs.hand, jnp.zeros_like(obs.hand))
    a = config.still_prior_smoothing
    moved = a * obs.hand + (1.0 - a) * state.hand_slow
    return jnp.where(measured, jnp.where(state.e_g_prev < 1.0, moved, obs.hand), state.hand_slow)


def still_arm_weight(config: TrackerConfig, dims, rig: StereoRig, p: ArmParams, state: ArmState,
                     obs: ArmObservation) -> Float[Array, ""]:  # fmt: skip
    """How still the arm is for the still-arm prior (``TrackerConfig.still_prior``), in [0, 1].

    The product of two signs that nothing moved: the measured hand's offset from its running
    average across the left camera's viewing ray, where stereo places it to 1-2 mm (along the
    ray its depth jitters by 5-7 mm a frame), 1 at 0 and 0 from ``still_prior_radius`` on; and
    the previous estimate's contour still fitting the new images, 1 when its edge error is no
    worse than in the previous frame and 0 from ``still_prior_edge`` worse on. 0 without a
    measured hand, in the first ``still_prior_after`` frames after a fresh start (the estimate
    is still converging), or without a history (``hand_slow`` None).
    """
    if state.hand_slow is None:
        return jnp.zeros((), state.particles.dtype)
    ray = kin.normalize(obs.hand - camera_center(rig.left))
    dev = obs.hand - state.hand_slow
    across = kin.safe_norm(dev - jnp.dot(dev, ray) * ray)
    by_hand = jnp.clip(1.0 - across / config.still_prior_radius, 0.0, 1.0)
    rise = particle_errors(config, dims, rig, p, obs, state.estimate)[0] - state.e_g_prev
    by_edges = jnp.clip(1.0 - rise / config.still_prior_edge, 0.0, 1.0)
    on = jnp.asarray(obs.hand_measured) & (state.e_g_prev < 1.0)
    if state.frames_tracked is not None:
        on = on & (state.frames_tracked >= config.still_prior_after)
    return jnp.where(on, by_hand * by_edges, 0.0)


def _clamp(config: TrackerConfig, p: ArmParams, s: Array) -> Array:
    elbow = jnp.clip(s[..., 3:4], config.elbow_min, config.elbow_max)
    if config.shoulder == "static":
        off = jnp.zeros_like(s[..., 4:])
    else:
        off = jnp.clip(s[..., 4:], p.offset_min, p.offset_max)
    return jnp.concatenate([s[..., :3], elbow, off], axis=-1)


def _ik_particles(config: TrackerConfig, dims, p: ArmParams, obs: ArmObservation, offset: Array,
                  key: PRNGKeyArray, n: int) -> Array:  # fmt: skip
    """Section VII: ``n`` particles from Algorithm 2 with the measured hand, the shoulder from
    ``offset`` (the previous estimate's, its height from the shoulder search where that is on),
    and alpha uniform in the arm's range."""
    ka, kn = rng.split(key)
    alpha = rng.uniform(ka, (n,), dtype=offset.dtype, minval=p.alpha_range[0], maxval=p.alpha_range[1])
    s = _shoulder(p, obs, offset)
    theta = jax.vmap(
        lambda a: kin.arm_inverse_kinematics(obs.base_rotation, s, obs.hand, dims.a, dims.b, a,
                                             reach_fraction=config.reach_fraction, check=False)  # fmt: skip
    )(alpha)
    theta = theta + config.ik_noise * rng.normal(kn, theta.shape, theta.dtype)
    return jnp.concatenate([theta, jnp.broadcast_to(offset, (n, 3))], axis=-1)


def _particle_points(dims, p: ArmParams, obs: ArmObservation, particles: Float[Array, "P 7"]):
    """Shoulder, elbow and hand of every particle, for the first run's priors.

    The barrier keeps XLA from merging this forward kinematics with the likelihood's: merged,
    it was fused differently in sharded and one-device programs (1 ulp apart from frame 1)."""
    return jax.vmap(lambda q: arm_points(dims, p, obs, q))(jax.lax.optimization_barrier(particles))


def _outside_alpha_range(config: TrackerConfig, p: ArmParams, obs: ArmObservation, shoulder: Float[Array, "P 3"],
                         elbow: Float[Array, "P 3"], hand: Float[Array, "P 3"]) -> Bool[Array, " P"]:  # fmt: skip
    """Whether each particle's elbow lies outside the arm's alpha range (the human-like arc of
    Section VII) by more than ``alpha_margin``.

    Near a straight elbow the elbow in front of and behind the shoulder-hand line project
    alike and fit the hand alike; only the IK samples are held to the human-like arc, and the
    diffused particles drift onto the mirror arc (measured on the rendered static pose: the
    left elbow settled at alpha = +1.3 against -2.2, 60-90 mm off, for the rest of the sequence).
    """
    lo, hi = p.alpha_range[0], p.alpha_range[1]
    al = jax.vmap(lambda s, e, h: kin.arm_alpha_from_elbow(obs.base_rotation, s, e, h, check=False))(
        shoulder, elbow, hand)
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    off_centre = jnp.abs(jnp.mod(al - centre + jnp.pi, 2.0 * jnp.pi) - jnp.pi)
    return off_centre > half + config.alpha_margin


def elbow_jump_log_prior(config: TrackerConfig, elbow: Float[Array, "P 3"],
                         elbow_prev: Float[Array, "3"]) -> Float[Array, " P"]:  # fmt: skip
    """The log of the elbow's transition prior (``TrackerConfig.elbow_prior``): a normal of
    standard deviation ``elbow_prior`` about the previous estimate's elbow, mixed with the
    uniform share ``elbow_prior_floor`` (a jump the likelihood clearly prefers still wins), 0
    at the previous elbow."""
    d2 = jnp.sum((elbow - elbow_prev) ** 2, axis=-1) / config.elbow_prior**2
    eps = config.elbow_prior_floor
    return jnp.log((1.0 - eps) * jnp.exp(-0.5 * d2) + eps)


def _shoulder_heights(config: TrackerConfig, p: ArmParams) -> Float[Array, " K"]:
    """The candidate vertical shoulder offsets of the search: within ``shoulder_search_range``
    of the body model's shoulder, inside the cuboid."""
    r = config.shoulder_search_range
    lo, hi = jnp.maximum(p.offset_min[1], -r), jnp.minimum(p.offset_max[1], r)
    return jnp.linspace(lo, hi, config.shoulder_search)


def initial_shoulder_profile(config: TrackerConfig, p: ArmParams, dtype=jnp.float32) -> Float[Array, " K"]:
    """The shoulder-height profile before any frame: a shallow bowl around offset 0 (the body
    model's shoulder), so that the search starts there until frames with evidence outweigh it
    (0.001 at the range's ends; one informative frame's profile differs by a few hundredths
    between candidates). ``p``: one arm's constants."""
    if config.shoulder_search == 0:
        return jnp.zeros((0,), dtype)
    y = _shoulder_heights(config, p)
    return (1e-3 * (y / config.shoulder_search_range) ** 2).astype(dtype)


def shoulder_frame_profile(config: TrackerConfig, dims, rig: StereoRig, p: ArmParams, obs: ArmObservation,
                           estimate: Float[Array, " 7"]) -> tuple[Float[Array, " K"], Float[Array, ""]]:  # fmt: skip
    """One frame's evidence on the height of this arm's shoulder: per candidate vertical offset,
    the edge error of the best arm through the measured hand; and the frame's weight.

    With the hand pinned by the distance cue, a shoulder placed too low or too high is made up
    for by swinging the elbow in depth, which the stereo edges hardly see: the particles' offsets
    random-walk, and a head measured 10 mm low put the elbows 50-70 mm off in depth for whole
    sequences. A raised upper arm, though, stands out against the background along its whole
    length, and its lines fit only at the right height. For each candidate height the arm is
    solved through the measured hand (Algorithm 2) at ``shoulder_search_alphas`` elbow angles
    and the best edge error kept. The weight is ``sin^2`` of the previous estimate's upper-arm
    elevation (0 without a measured hand): a hanging upper arm lies along the torso, of the same
    shirt colour, where there is no edge, so a lower shoulder, which shortens that stretch,
    always scores better.
    """
    heights = _shoulder_heights(config, p)
    alphas = jnp.linspace(p.alpha_range[0], p.alpha_range[1], config.shoulder_search_alphas)
    base = estimate[4:]

    def best_edge_error(y):
        offset = base.at[1].set(y.astype(base.dtype))
        shoulder = _shoulder(p, obs, offset)

        def at(al):
            theta = kin.arm_inverse_kinematics(obs.base_rotation, shoulder, obs.hand, dims.a, dims.b, al,
                                               reach_fraction=config.reach_fraction, check=False)  # fmt: skip
            return particle_errors(config, dims, rig, p, obs, jnp.concatenate([theta, offset]))[0]

        return jnp.min(jax.vmap(at)(alphas))

    profile = jax.vmap(best_edge_error)(heights)
    shoulder, elbow, _ = arm_points(dims, p, obs, estimate)
    upper = elbow - shoulder
    down = obs.base_rotation[:, 1]  # body +y: downwards
    cos_el = jnp.dot(upper, down) / jnp.maximum(kin.safe_norm(upper), 1e-9)
    weight = jnp.clip(1.0 - cos_el**2, 0.0, 1.0)
    use = jnp.asarray(obs.hand_measured) & jnp.asarray(obs.person_seen) & ~jnp.asarray(obs.hand_ray_only)
    return profile, jnp.where(use, weight, 0.0)


def update_shoulder_profile(config: TrackerConfig, profile: Float[Array, " K"], frame_profiles: Float[Array, "A K"],
                            weights: Float[Array, " A"]) -> Float[Array, " K"]:  # fmt: skip
    """The running profile after one frame: both arms' evidence (the head-to-shoulder height is
    one person's, so a raised arm informs the hanging one), moved toward by
    ``(1 - shoulder_search_memory)`` times the largest weight."""
    total = jnp.sum(weights)
    mean = jnp.sum(weights[:, None] * frame_profiles, axis=0) / jnp.maximum(total, 1e-9)
    rate = (1.0 - config.shoulder_search_memory) * jnp.max(weights)
    return jnp.where(total > 0, profile + rate * (mean - profile), profile)


def shoulder_height(config: TrackerConfig, p: ArmParams, profile: Float[Array, " K"]) -> Float[Array, ""]:
    """The profile's minimum, refined by a parabola through it and its neighbours."""
    heights = _shoulder_heights(config, p)
    k = jnp.argmin(profile)
    lo, mid, hi = profile[jnp.maximum(k - 1, 0)], profile[k], profile[jnp.minimum(k + 1, heights.shape[0] - 1)]
    curv = lo - 2.0 * mid + hi
    step = jnp.where(curv > 0, 0.5 * (lo - hi) / jnp.where(curv > 0, curv, 1.0), 0.0)
    return heights[k] + jnp.clip(step, -0.5, 0.5) * (heights[1] - heights[0])


def _sigma(config: TrackerConfig, dtype, params: FilterParams | None = None) -> Array:
    angle, off = (config.angle_noise, config.offset_noise) if params is None else params[3:5]
    off = 0.0 * off if config.shoulder == "static" else off
    return jnp.concatenate([jnp.full((4,), angle, dtype), jnp.full((3,), off, dtype)])


def _mode_mean(config: TrackerConfig, dims, p: ArmParams, obs: ArmObservation, particles: Array,
               log_w: Array) -> Array:  # fmt: skip
    """Weighted mean of the particles near the best one.

    The arm's posterior is often multimodal (the elbow in front of or behind the shoulder-hand
    line projects alike); a plain weighted mean then lands between the modes. Averaging only the
    particles whose elbow lies within ``mode_radius`` of the best particle's keeps one mode.
    """
    if config.estimate == "mean":
        return jnp.sum(jax.nn.softmax(log_w)[:, None] * particles, axis=0)
    elbows = jax.vmap(lambda s: arm_points(dims, p, obs, s)[1])(particles)
    best = jnp.argmax(log_w)
    near = jnp.sum((elbows - elbows[best]) ** 2, axis=-1) < config.mode_radius**2
    w = jax.nn.softmax(jnp.where(near, log_w, -jnp.inf))
    return jnp.sum(w[:, None] * particles, axis=0)


def _resample(config: TrackerConfig, key: PRNGKeyArray, particles: Array, log_w: Array):
    """Resampled particles and the log importance weights they carry (0 for systematic)."""
    n = config.num_particles
    if config.resampling == "systematic":
        idx = systematic_resample(key, log_w, n)
        return particles[idx], jnp.zeros((n,), log_w.dtype)
    # soft resampling (Karkus et al. 2018): draw from q = a w + (1 - a) / n, keep w / q
    a = config.soft_resampling_mix
    log_wn = jax.nn.log_softmax(log_w)
    log_q = jnp.logaddexp(jnp.log(a) + log_wn, jnp.log1p(-a) - jnp.log(n)) if a < 1 else log_wn
    idx = systematic_resample(key, jax.lax.stop_gradient(log_q), n)
    return particles[idx], log_wn[idx] - log_q[idx]


def arm_step(config: TrackerConfig, dims, rig: StereoRig, p: ArmParams, state: ArmState,
             obs: ArmObservation, *, key: PRNGKeyArray, params: FilterParams | None = None,
             shoulder_y: Float[Array, ""] | None = None) -> tuple[ArmState, ArmInfo]:  # fmt: skip
    """One frame of one arm's annealed particle filter.

    ``params`` gives the continuous parameters as arrays (traceable); by default the config's.
    ``shoulder_y``: the vertical shoulder offset of the IK samples (and of the first run's prior,
    ``TrackerConfig.shoulder_search_sigma``) from the shoulder-height search; None: the
    previous estimate's.
    """
    n = config.num_particles
    dtype = state.particles.dtype
    sigma = _sigma(config, dtype, params)
    evaluate = jax.vmap(lambda s: particle_errors(config, dims, rig, p, obs, s))
    keys = rng.split(key, config.num_runs)
    # IK sampling needs the 3-D hand; the distance cue also works with its viewing ray alone
    cue_on = _distance_cue_on(config, obs)
    searched = shoulder_y is not None and config.shoulder == "adaptive"
    ik_offset = state.estimate[4:]
    if searched:
        ik_offset = ik_offset.at[1].set(jnp.asarray(shoulder_y, ik_offset.dtype))

    def run(particles, log_w, k, scale, with_ik: bool):
        k_res, k_noise, k_ik = rng.split(k, 3)
        parts, carried = _resample(config, k_res, particles, log_w)
        parts = parts + scale * sigma * rng.normal(k_noise, parts.shape, dtype)
        if with_ik and config.ik_sampling and config.ik_gate == "soft":
            frac = config.ik_fraction if params is None else params.ik_fraction
            ik = _ik_particles(config, dims, p, obs, ik_offset, k_ik, n)
            gate = jax.nn.sigmoid(4.0 * (frac * n - jnp.arange(n, dtype=dtype) - 0.5))
            gate = jnp.where(obs.hand_measured, gate, 0.0)[:, None]
            parts = gate * ik + (1.0 - gate) * parts
        elif with_ik and config.num_ik_particles > 0:
            n_ik = config.num_ik_particles
            ik = _ik_particles(config, dims, p, obs, ik_offset, k_ik, n_ik)
            parts = jnp.where(obs.hand_measured, parts.at[:n_ik].set(ik), parts)
        parts = _clamp(config, p, parts)
        e_g, e_d = evaluate(parts)
        log_w, _, _ = fuse(e_g, e_d, state.e_d_prev, config, cue_on, params)
        if with_ik and searched and config.shoulder_search_sigma > 0:
            # every particle, not only the IK samples, is held near the profile's height
            dy = (parts[:, 5] - ik_offset[1]) / config.shoulder_search_sigma
            log_w = log_w - 0.5 * jnp.where(obs.hand_measured, dy * dy, 0.0)
        if with_ik and (config.alpha_prior or config.elbow_prior > 0):
            # in the first run only: the three annealing runs after it diffuse too little to
            # reach the mirror arc or another mode, and the priors' own kinematics must not
            # fuse with the likelihood's (see _particle_points), which costs ~1 us a particle
            points = _particle_points(dims, p, obs, parts)
            if config.alpha_prior:
                log_w = log_w - config.alpha_penalty * _outside_alpha_range(config, p, obs, *points)
            if config.elbow_prior > 0:
                log_w = log_w + jnp.where(elbow_prior_on, elbow_jump_log_prior(config, points[1], elbow_prev), 0.0)
        if config.still_prior > 0:
            # in every run: the IK samples of the first are spread over the whole elbow circle,
            # and the later runs' weights would otherwise let the cloud drift again
            d = (parts[:, :4] - state.estimate[:4]) / config.still_prior
            log_w = log_w - 0.5 * still_w * jnp.sum(d * d, axis=-1)
        return parts, log_w + carried

    floor_prev = jnp.zeros((), dtype) if state.e_g_floor is None else state.e_g_floor
    if config.still_noise > 0 and config.noise == "adaptive":
        moved = kin.safe_norm(obs.hand - arm_points(dims, p, obs, state.estimate)[2])
        still = stillness(config, moved, jnp.asarray(obs.hand_measured))
        level = _noise_scale(config, state.e_g_prev, 0, floor_prev, still) / config.anneal[0]
    else:
        level = _noise_scale(config, state.e_g_prev, 0) / config.anneal[0]
    still_w = still_arm_weight(config, dims, rig, p, state, obs) if config.still_prior > 0 else 0.0
    if config.elbow_prior > 0:
        elbow_prev = arm_points(dims, p, obs, state.estimate)[1]
        # a tracked arm only: after a fresh start the estimate is not yet the arm (zeros at init)
        elbow_prior_on = state.e_g_prev < 1.0
        if state.frames_tracked is not None:
            elbow_prior_on = elbow_prior_on & (state.frames_tracked >= config.elbow_prior_after)
    anneal = jnp.asarray(config.anneal[: config.num_runs], dtype)
    # run 1 mixes in the IK samples; runs 2.. are identical in structure, so they go through a
    # scan (one copy of the likelihood in the compiled program instead of num_runs)
    velocity_prev = jnp.zeros((DOF,), dtype) if state.velocity is None else state.velocity
    start = state.particles
    if config.coast_velocity > 0:
        # without a 3-D hand there are no IK samples to follow the arm (Section VII), and the
        # diffusion alone does not reach an arm that moved 80 mm: the cloud is carried on by the
        # estimate's last change, damped (TrackerConfig.coast_velocity)
        coast = ~jnp.asarray(obs.hand_measured)
        start = start + jnp.where(coast, config.coast_velocity, 0.0) * velocity_prev
    particles, log_w = run(start, state.log_weights, keys[0], anneal[0] * level, True)
    if config.num_runs > 1:
        def body(carry, xs):
            k, a = xs
            return run(*carry, k, a * level, False), None

        (particles, log_w), _ = jax.lax.scan(body, (particles, log_w), (keys[1:], anneal[1:]))
    w = jax.nn.softmax(log_w)
    estimate = _clamp(config, p, _mode_mean(config, dims, p, obs, particles, log_w))
    e_g_est, e_d_est = particle_errors(config, dims, rig, p, obs, estimate)  # for the next frame
    e_d_est = jnp.where(cue_on, e_d_est, state.e_d_prev)
    velocity = estimate_change(config, state, estimate)
    hand_slow = running_hand(config, state, obs).astype(dtype)
    tracked = jnp.asarray(config.still_prior_after if state.frames_tracked is None else state.frames_tracked)
    tracked = jnp.where(state.e_g_prev < 1.0, jnp.minimum(tracked + 1, 2**30), 0).astype(jnp.int32)
    new_state = ArmState(particles, log_w, estimate, e_d_est, e_g_est, edge_error_floor(config, floor_prev, e_g_est),
                         velocity, hand_slow, tracked)
    # nobody in view: with neither the head (the model's root) nor a hand measured the edge cue
    # alone fits the arm to the background's edges (measured: output jumps of up to 1.2 m a frame
    # while the person was out of view), so the filter holds its particles and estimate until it
    # sees them again, with the errors of a fresh start (init_arm_state): the widest noise when
    # the person returns, in whatever posture (held at the old errors the right arm of the
    # leave_view scene stayed 80-190 mm off for 15 frames after the return)
    held = state._replace(e_d_prev=jnp.asarray(config.t_d**2, dtype), e_g_prev=jnp.asarray(1.0, dtype),
                          e_g_floor=jnp.zeros((), dtype), velocity=jnp.zeros((DOF,), dtype),
                          hand_slow=jnp.zeros((3,), dtype) if state.hand_slow is None else state.hand_slow,
                          frames_tracked=jnp.zeros((), jnp.int32))
    seen = jnp.asarray(obs.person_seen)
    new_state = jax.tree.map(lambda new, old: jnp.where(seen, new, old), new_state, held)
    estimate, e_g_est = new_state.estimate, new_state.e_g_prev
    shoulder, elbow, hand = arm_points(dims, p, obs, estimate)
    info = ArmInfo(estimate, shoulder, elbow, hand, e_g_est,
                   jnp.where(cue_on, kin.safe_sqrt(e_d_est), 0.0),
                   1.0 / jnp.sum(w * w))  # fmt: skip
    return new_state, info


def init_arm_state(config: TrackerConfig, p: ArmParams, *, key: PRNGKeyArray, dtype=jnp.float32) -> ArmState:
    """A broad prior around the hanging arm: the first frames' IK sampling finds the arm
    (automatic initialisation, Section VII)."""
    n = config.num_particles
    k1, k2 = rng.split(key)
    ang = rng.normal(k1, (n, 4), dtype) * jnp.array([0.6, 0.6, 0.6, 0.6], dtype)
    off = rng.uniform(k2, (n, 3), dtype, p.offset_min, p.offset_max) * 0.5
    parts = _clamp(config, p, jnp.concatenate([ang, off], -1))
    return ArmState(
        particles=parts,
        log_weights=jnp.zeros((n,), dtype),
        estimate=jnp.zeros((DOF,), dtype),
        e_d_prev=jnp.asarray(config.t_d**2, dtype),
        e_g_prev=jnp.asarray(1.0, dtype),
        e_g_floor=jnp.zeros((), dtype),
        velocity=jnp.zeros((DOF,), dtype),
        hand_slow=jnp.zeros((3,), dtype),
        frames_tracked=jnp.zeros((), jnp.int32),
    )
