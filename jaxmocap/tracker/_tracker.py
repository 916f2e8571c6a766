"""Both arms together: the per-frame step (vmapped over the two arms) and a lax.scan over frames."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, PRNGKeyArray

import kinematics as kin

from .. import _random as rng
from ..cameras import StereoRig
from ._config import FilterParams, TrackerConfig
from ._filter import (ArmInfo, ArmObservation, ArmParams, ArmState, arm_params, arm_step, init_arm_state,
                      initial_shoulder_profile, shoulder_frame_profile, shoulder_height, update_shoulder_profile)


class FrameObservation(NamedTuple):
    """Inputs of one frame to the arm tracker (outputs of the image pipeline and blob tracker)."""

    gradients: Float[Array, "2 H W"]
    """Left and right gradient maps in [0, 1] (figure edges only)."""
    head: Float[Array, "3"]
    """Measured head centre in the left camera frame (m)."""
    hands: Float[Array, "2 3"]
    """Measured left and right hand (m)."""
    hands_measured: Bool[Array, "2"]
    """Whether each hand was measured this frame (the distance cue is off otherwise)."""
    base_rotation: Float[Array, "3 3"]
    """Body orientation R_b (identity: frontal view)."""
    head_measured: Bool[Array, ""]
    """Whether the head was measured this frame. A frame with neither the head nor a hand
    measured holds both arm filters (the person is out of view)."""
    hands_ray_only: Bool[Array, "2"] | None = None
    """Per hand, whether only its viewing ray from the left camera is known (through ``hands``;
    :attr:`jaxmocap.blobs.BlobInfo.ray_only`): the distance cue then measures the model hand's
    distance from that ray (``TrackerConfig.ambiguous_hand``). None: no such hands."""


class TrackerState(NamedTuple):
    arms: ArmState
    """Both arms' filter states, stacked (left, right)."""
    shoulder_profile: Float[Array, " K"] | None = None
    """The shoulder-height search's running profile (``TrackerConfig.shoulder_search``; shape
    (0,) without it; None in a state built by hand: started afresh)."""


def init_tracker(config: TrackerConfig, dims: kin.HumanBodyDimensions, *, key: PRNGKeyArray,
                 dtype=jnp.float32) -> TrackerState:  # fmt: skip
    p = arm_params(dims, config)
    keys = rng.split(key, 2)
    arms = jax.vmap(lambda pp, k: init_arm_state(config, pp, key=k, dtype=dtype))(p, keys)
    return TrackerState(arms, initial_shoulder_profile(config, jax.tree.map(lambda x: x[0], p), dtype))


def tracker_step(config: TrackerConfig, dims: kin.HumanBodyDimensions, rig: StereoRig,
                 state: TrackerState, obs: FrameObservation, *, key: PRNGKeyArray,
                 params: FilterParams | None = None) -> tuple[TrackerState, ArmInfo]:  # fmt: skip
    """One frame for both arms; the returned info has a leading arm axis (left, right).

    ``params``: the continuous filter parameters as arrays (to differentiate; default: config).
    """
    p = arm_params(dims, config)
    keys = rng.split(key, 2)

    seen = obs.head_measured | jnp.any(obs.hands_measured)

    ray_only = jnp.zeros((2,), bool) if obs.hands_ray_only is None else obs.hands_ray_only

    def observation(hand, measured, ray):
        return ArmObservation(obs.gradients, obs.head, hand, measured, obs.base_rotation, seen, ray)

    profile, height = state.shoulder_profile, None
    if config.shoulder_search > 0 and config.shoulder == "adaptive":
        p0 = jax.tree.map(lambda x: x[0], p)  # the candidate heights are the same for both arms
        if profile is None:
            profile = initial_shoulder_profile(config, p0, state.arms.particles.dtype)
        frame, weight = jax.vmap(
            lambda pp, est, hand, measured, ray: shoulder_frame_profile(
                config, dims, rig, pp, observation(hand, measured, ray), est)
        )(p, state.arms.estimate, obs.hands, obs.hands_measured, ray_only)  # fmt: skip
        profile = update_shoulder_profile(config, profile, frame, weight)
        height = shoulder_height(config, p0, profile)

    def one(pp: ArmParams, st: ArmState, hand, measured, ray, k):
        return arm_step(config, dims, rig, pp, st, observation(hand, measured, ray), key=k, params=params,
                        shoulder_y=height)  # fmt: skip

    arms, info = jax.vmap(one)(p, state.arms, obs.hands, obs.hands_measured, ray_only, keys)
    return TrackerState(arms, profile), info


def track_arms(config: TrackerConfig, dims: kin.HumanBodyDimensions, rig: StereoRig,
               observations: FrameObservation, *, key: PRNGKeyArray,
               state: TrackerState | None = None,
               params: FilterParams | None = None) -> tuple[TrackerState, ArmInfo]:  # fmt: skip
    """Run the arm filters over a sequence (observations with a leading T axis) as one scan.

    Returns the final state (to continue a stream chunk by chunk) and per-frame info with
    leading axes (T, 2).
    """
    k0, k1 = rng.split(key)
    if state is None:
        dtype = jnp.result_type(observations.gradients.dtype, observations.head.dtype, dims.a.dtype)
        state = init_tracker(config, dims, key=k0, dtype=dtype)
    if state.shoulder_profile is None:  # a state built by hand: the scan's carry needs the profile
        p0 = jax.tree.map(lambda x: x[0], arm_params(dims, config))
        state = state._replace(shoulder_profile=initial_shoulder_profile(config, p0, state.arms.particles.dtype))
    if state.arms.e_g_floor is None:  # likewise the edge-error floor
        state = state._replace(arms=state.arms._replace(e_g_floor=jnp.zeros_like(state.arms.e_g_prev)))
    if state.arms.velocity is None:  # and the estimate's last change
        state = state._replace(arms=state.arms._replace(velocity=jnp.zeros_like(state.arms.estimate)))
    if state.arms.hand_slow is None:  # and the still-arm prior's history: from the first frame's hands
        hands = observations.hands[0].astype(state.arms.estimate.dtype)
        state = state._replace(arms=state.arms._replace(hand_slow=hands))
    if state.arms.frames_tracked is None:
        state = state._replace(arms=state.arms._replace(
            frames_tracked=jnp.full(state.arms.e_g_prev.shape, config.still_prior_after, jnp.int32)))
    t = observations.head.shape[0]
    keys = rng.split(k1, t)

    def body(st, xs):
        obs, k = xs
        return tracker_step(config, dims, rig, st, obs, key=k, params=params)

    return jax.lax.scan(body, state, (observations, keys))
