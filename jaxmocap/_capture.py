"""The whole capture chain: image pipeline -> hand/head tracking -> arm tracking, per frame.

``capture_step`` is the online step (one stereo pair in, one estimate out); ``capture_sequence``
runs a chunk of frames as one compiled ``lax.scan``; :func:`track` streams a recording folder
through it chunk by chunk and returns NumPy arrays, post-processed for continuity.
"""

from __future__ import annotations

import os
import time
from collections import OrderedDict
from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np
from jaxtyping import Array, Bool, Float, PRNGKeyArray, UInt8

import kinematics as kin

from . import _random as rng
from . import blobs as blob_tracking
from ._recording import Recording, open_recording
from .cameras import StereoRig
from .images import ImagePipeline, colour_model_from_rgb, learn_colour_model, process_stereo, skin_model_from_rgb
from .tracker import (
    FrameObservation,
    TrackerConfig,
    TrackerState,
    init_tracker,
    smooth_arm_trajectory,
    tracker_step,
    unreliable_frames,
)


def _to_float32(tree):
    return jax.tree_util.tree_map(
        lambda x: x.astype(jnp.float32) if isinstance(x, jax.Array) and jnp.issubdtype(x.dtype, jnp.floating) else x,
        tree,
    )


class CaptureModel(eqx.Module):
    """Everything the capture chain needs: rig, colour models, blob and arm filter settings."""

    rig: StereoRig
    images: ImagePipeline
    blobs: blob_tracking.BlobParams
    dims: kin.HumanBodyDimensions
    config: TrackerConfig = eqx.field(static=True)

    @classmethod
    def create(
        cls,
        rig: StereoRig,
        *,
        shirt_rgb=None,
        skin_rgb=None,
        first_frame: np.ndarray | None = None,
        shirt_region=None,
        height: float = 1.75,
        config: TrackerConfig | None = None,
        **blob_kwargs,
    ) -> CaptureModel:
        """A capture model for a rig and a subject.

        The shirt colour model comes from ``shirt_rgb`` (a colour), or is learned from
        ``shirt_region`` (box ``(x, y, w, h)`` or mask) of ``first_frame``; one of them is needed
        (the figure-ground segmentation of Section II-B depends on it). The skin model is
        ``skin_rgb`` with skin's tolerances (:func:`jaxmocap.images.skin_model_from_rgb`) when given,
        else the broad default skin model.
        """
        if shirt_rgb is not None:
            shirt = colour_model_from_rgb(shirt_rgb)
        elif first_frame is not None and shirt_region is not None:
            shirt = learn_colour_model(first_frame, shirt_region)
        else:
            raise ValueError("give the shirt colour (shirt_rgb) or a first frame and a shirt_region to learn it from")
        dims = kin.HumanBodyDimensions.from_height(height)
        model = cls(
            rig=rig,
            images=ImagePipeline(shirt, None if skin_rgb is None else skin_model_from_rgb(skin_rgb)),
            blobs=blob_tracking.BlobParams.from_body(rig, dims, **blob_kwargs),
            dims=dims,
            config=config or TrackerConfig(),
        )
        return _to_float32(model)


class CaptureState(NamedTuple):
    blobs: blob_tracking.BlobState
    arms: TrackerState


class CaptureFrame(NamedTuple):
    """Per-frame output (leading T axis from :func:`capture_sequence`). Metres, radians, left
    camera frame; arm axes are (left, right)."""

    head: Float[Array, "3"]
    hands_measured_pos: Float[Array, "2 3"]
    """Hand positions from the blob tracker (a prediction where not measured)."""
    hands_measured: Bool[Array, "2"]
    blob_confidence: Float[Array, "3"]
    arm_angles: Float[Array, "2 4"]
    shoulder_offsets: Float[Array, "2 3"]
    shoulders: Float[Array, "2 3"]
    elbows: Float[Array, "2 3"]
    hands: Float[Array, "2 3"]
    """Model hands of the estimated configuration."""
    edge_error: Float[Array, "2"]
    distance_error: Float[Array, "2"]


def _features(model: CaptureModel, left, right):
    return process_stereo(model.images, left, right)


def capture_init(model: CaptureModel, left: UInt8[Array, "H W 3"], right: UInt8[Array, "H W 3"], *,
                 key: PRNGKeyArray) -> CaptureState:  # fmt: skip
    """Initial state from the first stereo pair (blobs found automatically, arms from a prior)."""
    k1, k2 = rng.split(key)
    feats = _features(model, left, right)
    bstate = blob_tracking.init(model.blobs, feats, key=k1)
    return CaptureState(bstate, init_tracker(model.config, model.dims, key=k2, dtype=jnp.float32))


def capture_step(model: CaptureModel, state: CaptureState, left: UInt8[Array, "H W 3"],
                 right: UInt8[Array, "H W 3"], *, key: PRNGKeyArray) -> tuple[CaptureState, CaptureFrame]:  # fmt: skip
    """One frame of the whole chain (Table I of paper A: all stages)."""
    k1, k2 = rng.split(key)
    feats = _features(model, left, right)
    bstate, binfo = blob_tracking.step(model.blobs, state.blobs, feats, key=k1)
    obs = FrameObservation(
        gradients=feats.gradient,
        head=binfo.position[0],
        hands=binfo.position[1:],
        hands_measured=binfo.measured[1:],
        base_rotation=jnp.eye(3, dtype=jnp.float32),
        head_measured=binfo.measured[0],
        hands_ray_only=binfo.ray_only[1:],
    )
    astate, ainfo = tracker_step(model.config, model.dims, model.rig, state.arms, obs, key=k2)
    out = CaptureFrame(
        head=binfo.position[0], hands_measured_pos=binfo.position[1:], hands_measured=binfo.measured[1:],
        blob_confidence=binfo.confidence, arm_angles=ainfo.estimate[:, :4],
        shoulder_offsets=ainfo.estimate[:, 4:], shoulders=ainfo.shoulder, elbows=ainfo.elbow,
        hands=ainfo.hand, edge_error=ainfo.edge_error, distance_error=ainfo.distance_error,
    )  # fmt: skip
    return CaptureState(bstate, astate), out


def capture_sequence(model: CaptureModel, state: CaptureState, lefts: UInt8[Array, "T H W 3"],
                     rights: UInt8[Array, "T H W 3"], *, key: PRNGKeyArray,
                     ) -> tuple[CaptureState, CaptureFrame]:  # fmt: skip
    """A chunk of frames through the whole chain as one ``lax.scan``."""
    keys = jr.split(key, lefts.shape[0])

    def body(st, xs):
        l_img, r_img, k = xs
        return capture_step(model, st, l_img, r_img, key=k)

    return jax.lax.scan(body, state, (lefts, rights, keys))


def capture_observations(model: CaptureModel, state: blob_tracking.BlobState, lefts: UInt8[Array, "T H W 3"],
                         rights: UInt8[Array, "T H W 3"], *, key: PRNGKeyArray) -> FrameObservation:  # fmt: skip
    """What the arm tracker sees of a sequence: gradient maps and blob measurements per frame.

    They do not depend on the arm filter's parameters, so studies of those parameters (e.g.
    :func:`jaxmocap.tracker.tracking_loss`) compute them once. ``state`` is the blob tracker's
    state (``capture_init(...).blobs``).
    """
    keys = jr.split(key, lefts.shape[0])

    def body(bst, xs):
        l_img, r_img, k = xs
        feats = _features(model, l_img, r_img)
        bst, binfo = blob_tracking.step(model.blobs, bst, feats, key=rng.split(k)[0])
        obs = FrameObservation(gradients=feats.gradient, head=binfo.position[0], hands=binfo.position[1:],
                               hands_measured=binfo.measured[1:], base_rotation=jnp.eye(3, dtype=jnp.float32),
                               head_measured=binfo.measured[0], hands_ray_only=binfo.ray_only[1:])  # fmt: skip
        return bst, obs

    return jax.lax.scan(body, state, (lefts, rights, keys))[1]


_capture_sequence_jit = jax.jit(capture_sequence)
_capture_init_jit = jax.jit(capture_init)


_ONLINE_KEPT = 8
"""Compiled online steps that stay cached (least recently used dropped)."""
_online_steps: OrderedDict[tuple, Callable] = OrderedDict()


def _model_fingerprint(model: CaptureModel) -> tuple:
    """The model's structure (static configuration included) and the bytes of its arrays."""
    leaves, treedef = jax.tree.flatten(model)
    if any(isinstance(x, jax.core.Tracer) for x in leaves):
        raise ValueError("the capture model is traced here; online_step builds the model's values into its "
                         "program (use capture_step, which takes the model as an argument)")  # fmt: skip
    arrays = [np.asarray(x) for x in leaves]
    return treedef, tuple((a.dtype.str, a.shape, a.tobytes()) for a in arrays)


def online_step(model: CaptureModel) -> Callable[..., tuple[CaptureState, CaptureFrame]]:
    """The compiled online step of one capture model, for frame-by-frame use.

    ``step(state, left, right, key, frame)`` is :func:`capture_step` of the pair with the key
    ``jax.random.fold_in(key, frame)``. It is jitted with the model's values built into the
    program as constants, which XLA folds, and the key folded inside it (folding it outside cost
    a dispatch of 0.2-0.3 ms a frame): 9.5-9.7 instead of 10.1-10.5 ms a frame on a 2-core
    x86-64, in alternating runs. Results can differ from ``jit(capture_step)``'s in the last
    bits. Steps are cached by the model's value (an equal model built again reuses the
    compiled step); another model value compiles anew (30-45 s), which is why :func:`track` and
    :func:`jaxmocap.track_many`, whose one compilation serves every subject and rig of an image
    size, take the model as an argument (on the batch, building it in gained only 2-4 %).
    ``jaxmocap live`` runs it; the first call compiles.

    Example::

        step = online_step(model)
        state = capture_init(model, left0, right0, key=jax.random.key(1))
        for k, (left, right) in enumerate(frames):
            state, out = step(state, left, right, key, k)
    """
    fingerprint = _model_fingerprint(model)
    step = _online_steps.get(fingerprint)
    if step is not None:
        _online_steps.move_to_end(fingerprint)
        return step

    def one_frame(state, left, right, key, frame):
        return capture_step(model, state, left, right, key=jr.fold_in(key, frame))

    step = _online_steps[fingerprint] = jax.jit(one_frame)
    while len(_online_steps) > _ONLINE_KEPT:
        _online_steps.popitem(last=False)
    return step


class TrackResult(NamedTuple):
    """Tracking output of a whole recording (NumPy; T frames)."""

    fps: float
    arm_angles: np.ndarray
    """(T, 2, 4) theta1..theta4 per arm (left first), post-processed for continuity."""
    arm_angles_raw: np.ndarray
    """(T, 2, 4) the filter's estimates before post-processing."""
    shoulder_offsets: np.ndarray
    joints: np.ndarray
    """(T, 7, 3) head, l_shoulder, l_elbow, l_hand, r_shoulder, r_elbow, r_hand (model)."""
    hands_measured_pos: np.ndarray
    hands_measured: np.ndarray
    edge_error: np.ndarray
    distance_error: np.ndarray
    unreliable: np.ndarray
    """(T, 2) frames whose arm estimate should not be trusted (see tracker.unreliable_frames)."""


def _model_for_recording(rec: Recording, shirt_rgb, config, skin_rgb=None) -> CaptureModel:
    meta = rec.path / "scene.json"
    if (shirt_rgb is None or skin_rgb is None) and meta.is_file():
        import json

        colours = json.loads(meta.read_text())["colours_rgb"]
        shirt_rgb = colours["shirt"] if shirt_rgb is None else shirt_rgb
        skin_rgb = colours.get("skin") if skin_rgb is None else skin_rgb
    if shirt_rgb is None:
        raise ValueError(
            f"{rec.path}: the shirt colour is needed for figure-ground segmentation; pass shirt_rgb "
            "(e.g. --shirt-rgb R,G,B) or a CaptureModel"
        )
    return CaptureModel.create(rec.rig, shirt_rgb=shirt_rgb, skin_rgb=skin_rgb, config=config)


def _pad_chunk(frames: np.ndarray, chunk: int) -> np.ndarray:
    """Frames padded with the last one to ``chunk`` (so that one compiled chunk serves all)."""
    m = frames.shape[0]
    return frames if m >= chunk else np.concatenate([frames, np.repeat(frames[-1:], chunk - m, 0)])


def chunk_frames_per_s(recording: str | os.PathLike | Recording, model: CaptureModel | None = None, *,
                       key: PRNGKeyArray | None = None, chunk: int = 32, shirt_rgb=None,
                       config: TrackerConfig | None = None, skin_rgb=None) -> float:  # fmt: skip
    """Frames per second of the whole chain after compilation: :func:`track`'s compiled chunk of
    ``chunk`` frames run on the recording's first frames (padded as in :func:`track`), once to
    compile it (nothing to do right after a :func:`track` with the same settings), then timed."""
    rec = recording if isinstance(recording, Recording) else open_recording(recording)
    model = model or _model_for_recording(rec, shirt_rgb, config, skin_rgb)
    key = jr.key(0) if key is None else key
    _, lefts, rights = next(iter(rec.iter_chunks(chunk, 0, min(chunk, rec.num_frames))))
    lefts, rights = (jnp.asarray(_pad_chunk(x, chunk)) for x in (lefts, rights))
    state = _capture_init_jit(model, lefts[0], rights[0], key=jr.fold_in(key, 2**31 - 1))
    jax.block_until_ready(_capture_sequence_jit(model, state, lefts, rights, key=key))
    t0 = time.perf_counter()
    jax.block_until_ready(_capture_sequence_jit(model, state, lefts, rights, key=jr.fold_in(key, 1)))
    return chunk / (time.perf_counter() - t0)


def track(recording: str | os.PathLike | Recording, model: CaptureModel | None = None, *,
          key: PRNGKeyArray | None = None, chunk: int = 32, shirt_rgb=None,
          config: TrackerConfig | None = None, progress: bool = False, skin_rgb=None,
          stop: int | None = None) -> TrackResult:  # fmt: skip
    """Track both arms through a recording folder, streaming it chunk by chunk.

    Args:
        recording: a recording folder (see :mod:`jaxmocap._recording`) or an opened Recording.
        model: the capture model; by default built from the recording's calibration and shirt
            colour (``shirt_rgb``, or the scene.json of a generated recording).
        key: PRNG key (default ``jax.random.key(0)``).
        chunk: frames per compiled scan call (the last chunk is padded, so one compile serves all).
        progress: show a progress bar.
        stop: track only the first ``stop`` frames.
    """
    rec = recording if isinstance(recording, Recording) else open_recording(recording)
    model = model or _model_for_recording(rec, shirt_rgb, config, skin_rgb)
    if (model.rig.left.width, model.rig.left.height) != rec.size:
        raise ValueError(f"{rec.path}: images are {rec.size} but the capture model's rig is "
                         f"{(model.rig.left.width, model.rig.left.height)}")  # fmt: skip
    key = jr.key(0) if key is None else key
    n = rec.num_frames if stop is None else min(stop, rec.num_frames)
    outs = []
    state = None
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="frame", desc="tracking")
    for first, lefts, rights in rec.iter_chunks(chunk, 0, n):
        m = lefts.shape[0]
        lefts, rights = _pad_chunk(lefts, chunk), _pad_chunk(rights, chunk)
        if state is None:
            state = _capture_init_jit(model, jnp.asarray(lefts[0]), jnp.asarray(rights[0]), key=jr.fold_in(key, 2**31 - 1))
        new_state, out = _capture_sequence_jit(model, state, jnp.asarray(lefts), jnp.asarray(rights),
                                               key=jr.fold_in(key, first))  # fmt: skip
        if m == chunk:
            state = new_state
        outs.append(jax.tree_util.tree_map(lambda x: np.asarray(x)[:m], out))
        if bar is not None:
            bar.update(m)
    if bar is not None:
        bar.close()
    frames = CaptureFrame(*[np.concatenate(parts) for parts in zip(*outs)])
    raw = frames.arm_angles
    smooth = np.stack([np.asarray(smooth_arm_trajectory(jnp.asarray(raw[:, a]))) for a in range(2)], 1)
    joints = np.concatenate(
        [frames.head[:, None], frames.shoulders[:, :1], frames.elbows[:, :1], frames.hands[:, :1],
         frames.shoulders[:, 1:], frames.elbows[:, 1:], frames.hands[:, 1:]], axis=1)  # fmt: skip
    unreliable = np.asarray(unreliable_frames(frames.distance_error, frames.edge_error, frames.hands_measured))
    return TrackResult(rec.fps, smooth, raw, frames.shoulder_offsets, joints, frames.hands_measured_pos,
                       frames.hands_measured, frames.edge_error, frames.distance_error, unreliable)  # fmt: skip
