"""Scene assembly: motion -> generator body -> stereo images (lighting, noise) -> ground truth.

Pipeline (:func:`make_scene`, then :meth:`Scene.frame` per frame, :meth:`Scene.ground_truth`):

1. The motion (a file read by :func:`jaxmocap.io.read_motion` or a built-in,
   :func:`jaxmocap.scene.builtin_motion`) gives the tracker's 7 points per frame through its
   marker set (:func:`jaxmocap.io.extract_upper_body`; picked automatically). From them the
   generator takes the *directions* of the upper arms and forearms, expressed in the subject's
   mean facing frame; the body that moves along them is the generator's own (:mod:`._body`),
   standing in front of the robot with its own torso yaw, so a file and a built-in are rendered
   by the same code and every recording's ground truth has constant segment lengths.
2. The rig (default :func:`jaxmocap.cameras.armar_head_rig`) looks at the person from
   ``distance`` metres (1.5-2.5 m by default), level at about chest height.
3. Per frame and camera: ray casting into a depth buffer inside each primitive's pixel box
   (:mod:`._raster`) over a room drawn once per camera (:mod:`._background`), lens distortion by
   remapping (if the rig has any), a time-varying illumination (global gain, colour cast, moving
   light direction), vignetting, a Gaussian optical blur, sensor noise; optional motion blur
   (three sub-frame renders averaged).
   Faults (``SceneConfig.faults``, :mod:`._faults`) act on their frames: an occluder over a
   hand's silhouette before post-processing, the empty room instead of the person, a lighting
   step in the gain, all-black or all-white frames after it.
4. Ground truth: the generator's joint centres in the left camera frame; the tracker's arm
   angles and shoulder offsets fitted to them by :func:`jaxmocap._fit.fit_upper_body` with the
   tracker's default dimensions for the subject's height and the torso rotation as base
   rotation; ``hand_visible``: the hand centre projects into both images and the first surface
   on its ray is that hand in both cameras.

Randomness: everything drawn from ``numpy.random.default_rng(seed)`` (body error signs, colours,
room, distance) and, per frame, ``default_rng([seed, frame])`` (noise), so the same seed gives the
same images bit for bit on one machine, whatever the order in which frames are rendered.
"""

from __future__ import annotations

import math
import os
import pathlib
import time
from typing import NamedTuple

import cv2
import jax
import numpy as np
from jaxtyping import Float

import kinematics as kin

from .._fit import fit_upper_body
from .._recording import GT_JOINT_NAMES, GroundTruth, RecordingWriter, check_output_folder
from ..cameras import StereoRig, armar_head_rig, baseline, stereo_rig_with_pose
from ..io import (
    MarkerSet,
    MotionRecording,
    extract_upper_body,
    find_marker_set,
    load_marker_set,
    read_motion,
    to_project_frame,
)
from ._background import make_room, render_room
from ._body import (
    MISMATCH_LEVELS,
    PART,
    PART_MATERIAL,
    PARTS,
    body_shape,
    pose_body,
    torso_yaw,
)
from ._faults import Fault, check_faults, fault_metadata
from ._motions import builtin_marker_set, builtin_motion, is_builtin
from ._raster import (
    Buffers,
    View,
    colour_table,
    compose,
    first_hits,
    make_buffers,
    make_view,
    project_points,
    rasterize,
    to_camera,
)


SKIN_TONES = (
    (236, 188, 160),
    (224, 172, 140),
    (205, 150, 115),
    (176, 120, 88),
    (141, 95, 66),
    (104, 70, 50),
)
SHIRT_COLOURS = (
    (36, 68, 160),
    (32, 120, 72),
    (28, 112, 132),
    (96, 52, 128),
    (84, 88, 96),
    (30, 34, 60),
    (150, 30, 40),
)
TROUSER_COLOURS = ((38, 40, 52), (34, 48, 84), (70, 62, 54), (20, 20, 22))
HAIR_COLOURS = ((36, 26, 20), (70, 48, 28), (18, 18, 18), (120, 90, 55))
SHOE_COLOURS = ((25, 25, 25), (230, 230, 230), (80, 50, 30))

# body frame of the tracker (x subject's left, y down, z back) in the generator's body frame
# (x right, y forward, z up): columns are the tracker's axes
_TRACKER_AXES = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])


class SceneConfig(NamedTuple):
    """Settings of a synthetic stereo scene (None: drawn from the seed or derived)."""

    mismatch: str = "none"
    """Body mismatch level against the tracker's model (:data:`MISMATCH_LEVELS`)."""
    seed: int = 0
    short_sleeves: bool = False
    distractors: bool = False
    """Skin-coloured objects in the background."""
    motion_blur: bool = False
    distance: float | None = None
    """Rig to the subject's shoulders (m); default uniform in [1.7, 2.3]."""
    lateral: float | None = None
    """Sideways offset of the rig (m); default uniform in [-0.15, 0.15]."""
    camera_height: float | None = None
    """Height of the rig above the floor (m); default the shoulder height minus 0.05 m."""
    camera_pitch_deg: float = 0.0
    """Downward tilt of the rig (degrees)."""
    height: float | None = None
    """Body height (m); default 1.75 for built-ins, estimated from a file."""
    noise_sigma: float = 2.0
    """Sensor noise standard deviation (8-bit levels)."""
    lighting_change: float = 0.12
    """Amplitude of the global illumination change over time (fraction)."""
    blur_sigma: float = 0.6
    """Optical blur (Gaussian sigma, pixels)."""
    rig: StereoRig | None = None
    """The stereo rig (left camera as reference); default :func:`armar_head_rig`."""
    faults: tuple[Fault, ...] = ()
    """Faults injected into frame ranges (:class:`jaxmocap.scene.Fault`: a hidden hand, the
    person out of view, black or saturated frames, a lighting step); none by default."""


class FrameLayers(NamedTuple):
    """What a frame is made of, per camera (index 0 left, 1 right), before post-processing."""

    label: np.ndarray
    """(2, H, W) uint8 part labels (:data:`jaxmocap.scene.PARTS`, 0 background)."""
    depth: np.ndarray
    """(2, H, W) float32 depth (m) of the body, inf on the background."""
    clean: np.ndarray
    """(2, H, W, 3) uint8 the shaded body over the room, before lighting change, vignetting,
    blur and noise."""


# ----------------------------------------------------------------------------- motion input


def load_motion(
    motion: str | os.PathLike | MotionRecording,
    *,
    num_frames: int | None = None,
    fps: float | None = None,
    height: float = 1.75,
) -> MotionRecording:
    """A recording from ``builtin:NAME``, a motion file path, or a recording (returned as is)."""
    if isinstance(motion, MotionRecording):
        return motion
    if isinstance(motion, str) and is_builtin(motion):
        return builtin_motion(
            motion, num_frames=num_frames, fps=30.0 if fps is None else fps, height=height
        )
    return read_motion(motion)


def _fill_gaps(x: np.ndarray, name: str, source: str) -> np.ndarray:
    """Linear interpolation over time of NaN frames of (T, 3) positions."""
    ok = np.all(np.isfinite(x), axis=-1)
    if not ok.any():
        raise ValueError(f"{source}: point {name!r} is missing in every frame")
    if ok.all():
        return x
    idx = np.arange(x.shape[0])
    return np.stack([np.interp(idx, idx[ok], x[ok, c]) for c in range(3)], axis=-1)


def motion_points(motion: MotionRecording, marker_set: MarkerSet | str | None = None):
    """The tracker's 7 points (T, 7, 3) of a recording in the project frame, gaps filled.

    Returns:
        (points, present, marker_set_name); ``present[0]`` (head) may be False.
    """
    source = motion.source or "the motion"
    if motion.num_frames == 0:
        raise ValueError(f"{source}: the motion has no frames")
    if marker_set is None:
        if motion.format == "builtin":
            ms = builtin_marker_set()
        else:
            try:
                ms = find_marker_set(motion)
            except ValueError as e:
                raise ValueError(
                    str(e).replace(
                        "Write a mapping file and pass it to extract_upper_body",
                        "Give a marker-set JSON file (--marker-set)",
                    )
                ) from None
    elif isinstance(marker_set, MarkerSet):
        ms = marker_set
    else:
        ms = load_marker_set(marker_set)
    if motion.up_axis != "+z" or motion.forward_axis != "+y":
        motion = to_project_frame(
            motion,
            up_axis=ms.up_axis or motion.up_axis,
            forward_axis=ms.forward_axis or motion.forward_axis,
        )
    points, present = extract_upper_body(motion, ms)
    names = GT_JOINT_NAMES
    for j in range(1, 7):
        if not present[j]:
            raise ValueError(
                f"{source}: marker set {ms.name!r} gives no {names[j]!r}; the scene needs "
                "both shoulders, elbows and hands"
            )
        points[:, j] = _fill_gaps(points[:, j], names[j], source)
    if present[0]:
        points[:, 0] = _fill_gaps(points[:, 0], names[0], source)
    return points, present, ms.name


def resample(
    points: Float[np.ndarray, "T 7 3"],
    fps_in: float,
    fps_out: float,
    num_frames: int | None,
    source: str,
) -> Float[np.ndarray, "N 7 3"]:
    """Points at ``fps_out`` by linear interpolation in time; the first ``num_frames`` frames."""
    t_in = points.shape[0]
    duration = (t_in - 1) / fps_in
    available = int(math.floor(duration * fps_out + 1e-9)) + 1
    n = available if num_frames is None else int(num_frames)
    if n > available:
        raise ValueError(
            f"{source}: the motion has {t_in} frames at {fps_in:g} fps ({duration:.2f} s); "
            f"{n} frames at {fps_out:g} fps need {(n - 1) / fps_out:.2f} s"
        )
    if fps_out == fps_in:
        return points[:n].copy()
    src = np.arange(n) * (fps_in / fps_out)
    i0 = np.clip(np.floor(src).astype(int), 0, t_in - 1)
    i1 = np.clip(i0 + 1, 0, t_in - 1)
    w = (src - i0)[:, None, None]
    return (1.0 - w) * points[i0] + w * points[i1]


def arm_directions_from_points(points: Float[np.ndarray, "T 7 3"]) -> Float[np.ndarray, "T 2 2 3"]:
    """(T, 2, 2, 3) upper-arm and forearm unit vectors in the subject's mean facing frame.

    The facing frame turns the project frame about the vertical so that the mean shoulder line
    (left to right, horizontal part) is +x.
    """
    p = np.asarray(points, np.float64)
    right = p[:, 4] - p[:, 1]
    hz = right[:, :2] / np.maximum(np.linalg.norm(right[:, :2], axis=-1, keepdims=True), 1e-9)
    mean = hz.mean(axis=0)
    yaw = math.atan2(mean[1], mean[0]) if np.linalg.norm(mean) > 1e-6 else 0.0
    c, s = math.cos(-yaw), math.sin(-yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    out = np.empty((p.shape[0], 2, 2, 3))
    for arm, (sh, el, ha) in enumerate(((1, 2, 3), (4, 5, 6))):
        for seg, (a, b) in enumerate(((sh, el), (el, ha))):
            v = p[:, b] - p[:, a]
            n = np.linalg.norm(v, axis=-1, keepdims=True)
            if np.any(n < 1e-6):
                k = int(np.argmax(n[:, 0] < 1e-6))
                raise ValueError(f"frame {k}: {GT_JOINT_NAMES[a]} and {GT_JOINT_NAMES[b]} coincide")
            out[:, arm, seg] = (v / n) @ rz.T
    return out


def estimate_height(points: np.ndarray, present: np.ndarray) -> float:
    """Body height from a recording's head (centre at 0.935 H) or shoulders (0.818 H) above the
    floor, clipped to [1.5, 2.0]; 1.75 m when the floor is evidently not at z = 0."""
    if present[0]:
        h = float(np.median(points[:, 0, 2])) / 0.935
    else:
        h = float(np.median(0.5 * (points[:, 1, 2] + points[:, 4, 2]))) / 0.818
    if not (1.2 <= h <= 2.4):
        return 1.75
    return float(np.clip(h, 1.5, 2.0))


# ----------------------------------------------------------------------------- the scene


def _place_rig(rig: StereoRig, distance, lateral, cam_height, pitch) -> StereoRig:
    """The rig in the world frame, looking at the subject (-y), level but for ``pitch`` (down)."""
    ct, st = math.cos(pitch), math.sin(pitch)
    x_c = np.array([-1.0, 0.0, 0.0])
    z_c = np.array([0.0, -ct, -st])
    y_c = np.cross(z_c, x_c)
    r = np.stack([x_c, y_c, z_c])
    mid = np.array([lateral, distance, cam_height])
    left = mid - 0.5 * float(baseline(rig)) * x_c
    return stereo_rig_with_pose(rig, r, -r @ left)


def _lighting(rng: np.random.Generator, times: np.ndarray, amplitude: float):
    """Per frame: light direction (T, 3) world, global gain (T,), colour cast (T, 3)."""
    ph = rng.uniform(0, 2 * math.pi, 5)
    az = math.radians(35.0) * np.sin(2 * math.pi * times / 9.0 + ph[0]) + float(
        rng.uniform(-0.5, 0.5)
    )
    el = math.radians(40.0) + math.radians(10.0) * np.sin(2 * math.pi * times / 13.0 + ph[1])
    light = np.stack([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)], axis=-1)
    gain = 1.0 + amplitude * (
        0.7 * np.sin(2 * math.pi * times / 7.3 + ph[2])
        + 0.3 * np.sin(2 * math.pi * times / 2.9 + ph[3])
    )
    cast = 0.03 * np.sin(2 * math.pi * times / 11.0 + ph[4])
    colour = np.stack([1.0 + cast, np.ones_like(cast), 1.0 - cast], axis=-1)
    return light, gain, colour


def _vignette(w: int, h: int) -> np.ndarray:
    """(H, W, 3) uint8 gain map: 255 at the centre, about 8 % darker in the corners."""
    yy, xx = np.mgrid[0:h, 0:w]
    r2 = ((xx - (w - 1) / 2) ** 2 + (yy - (h - 1) / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
    v = np.clip(np.rint(255.0 * (1.0 - 0.08 * r2)), 0, 255).astype(np.uint8)
    return np.repeat(v[..., None], 3, axis=-1)


_CHUNK = 64


def _chunks(x: np.ndarray, size: int = _CHUNK):
    """Frame chunks of a fixed length (the last padded with its final frame), so that jitted
    functions compile once whatever the number of frames."""
    for start in range(0, x.shape[0], size):
        c = x[start : start + size]
        if c.shape[0] < size:
            c = np.concatenate([c, np.repeat(c[-1:], size - c.shape[0], axis=0)])
        yield c


_euler = jax.jit(lambda r: kin.matrix_to_euler(r, kin.BASE_EULER_ORDER))


class Scene:
    """A synthetic stereo scene ready to render (made by :func:`make_scene`).

    Attributes:
        config: the :class:`SceneConfig`.
        shape: the generator's :class:`BodyShape`.
        poses: the posed body (:class:`BodyPoses`, world frame).
        rig: the stereo rig placed in the world frame.
        fps, num_frames, times: timing.
        colours: base RGB of the materials (skin, shirt, hair, trousers, shoes).
        source: the motion's source (file path or ``builtin:NAME``); marker_set: its marker set.
    """

    def __init__(
        self,
        config,
        shape,
        poses,
        rig,
        views,
        backgrounds,
        table,
        fps,
        lighting,
        colours,
        source,
        marker_set,
        distance,
        lateral,
        camera_height,
    ):
        self.config, self.shape, self.poses, self.rig = config, shape, poses, rig
        self.views: tuple[View, View] = views
        self.backgrounds = backgrounds
        self.table = table
        self.fps = float(fps)
        self.num_frames = int(poses.joints.shape[0])
        self.times = np.arange(self.num_frames) / self.fps
        self.light, self.gain, self.colour_cast = lighting
        self.colours = colours
        self.source, self.marker_set = source, marker_set
        self.distance, self.lateral, self.camera_height = distance, lateral, camera_height
        self._buffers: tuple[Buffers, Buffers] = (make_buffers(views[0]), make_buffers(views[1]))
        self._vignette = _vignette(views[0].width, views[0].height)
        self._noise = self._noise_pools()
        self.faults: tuple[Fault, ...] = tuple(config.faults)

    def _noise_pools(self, pools: int = 3, margin: int = 32):
        rng = np.random.default_rng([int(self.config.seed), 99])
        h, w = self.views[0].height + margin, self.views[0].width + margin
        n = np.rint(rng.normal(0.0, self.config.noise_sigma, (pools, h, w, 3)))
        return np.clip(n, 0, 255).astype(np.uint8), np.clip(-n, 0, 255).astype(np.uint8), margin

    # -- rendering

    def _empty(self, cam: int) -> np.ndarray:
        """The room without the person (camera ``cam``), before post-processing."""
        view = self.views[cam]
        img = self.backgrounds[cam].copy()
        if view.maps is not None:
            img = cv2.remap(
                img, view.maps[0], view.maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
            )
        return img

    def _cover(self, img: np.ndarray, box, covered: np.ndarray, fault: Fault) -> None:
        """Paint the occluder of a ``hide_hand`` fault over ``covered`` (inside ``box``), dilated."""
        v0, v1, u0, u1 = box
        mask = np.zeros(img.shape[:2], np.uint8)
        mask[v0:v1, u0:u1] = covered
        if fault.margin > 0:
            size = 2 * int(fault.margin) + 1
            mask = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size)))
        img[mask > 0] = np.asarray(fault.colour, np.uint8)

    def _composite(
        self,
        cam: int,
        k: int,
        *,
        full_frame: bool = False,
        layers: bool = False,
        cover: tuple[tuple[Fault, tuple[int, ...]], ...] = (),
    ):
        view, buf = self.views[cam], self._buffers[cam]
        subs = [(k, k, 0.0)]
        if self.config.motion_blur and self.num_frames > 1:
            # exposure over half the frame interval: blends towards the neighbouring frames
            subs = []
            for w in (-0.25, 0.0, 0.25):
                j = k + (1 if w > 0 else -1)
                j = min(max(j, 0), self.num_frames - 1)
                subs.append((k, j, abs(w)))
        imgs, lab, dep = [], None, None
        for k0, k1, w in subs:
            if w == 0.0:
                prims = to_camera(view, self.poses.cones, self.poses.quadrics, k0)
            else:
                prims = to_camera(view, self.poses.cones, self.poses.quadrics, blend=(k0, k1, w))
            light = view.R @ ((1.0 - w) * self.light[k0] + w * self.light[k1])
            box = rasterize(view, prims, light, buf, full_frame=full_frame)
            if layers and w == 0.0:
                lab, dep = buf.label.copy(), buf.depth.copy()
            covered = []
            if box is not None:  # the covered silhouettes, before compose clears the buffers
                v0, v1, u0, u1 = box
                for fault, parts in cover:
                    covered.append((fault, np.isin(buf.label[v0:v1, u0:u1], parts)))
            sub_img = compose(self.backgrounds[cam], buf, box, self.table)
            for fault, m in covered:
                if m.any():
                    self._cover(sub_img, box, m, fault)
            imgs.append(sub_img)
        img = imgs[0] if len(imgs) == 1 else np.rint(np.mean(imgs, axis=0)).astype(np.uint8)
        if view.maps is not None:
            img = cv2.remap(
                img, view.maps[0], view.maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
            )
            if layers:
                lab = cv2.remap(lab, view.maps[0], view.maps[1], cv2.INTER_NEAREST)
                dep = cv2.remap(
                    dep, view.maps[0], view.maps[1], cv2.INTER_NEAREST, borderValue=np.inf
                )
        return img, lab, dep

    def _post(
        self,
        img: np.ndarray,
        cam: int,
        k: int,
        rng: np.random.Generator,
        steps: tuple[Fault, ...] = (),
    ) -> np.ndarray:
        gain = np.diag(self.gain[k] * self.colour_cast[k])
        if steps:  # lighting steps: v -> gain * v + offset, one after the other
            m = np.concatenate([gain, np.zeros((3, 1))], axis=1)
            for f in steps:
                m = float(f.gain) * m
                m[:, 3] += float(f.offset)
            gain = m
        img = cv2.transform(img, gain)
        img = cv2.multiply(img, self._vignette, scale=1.0 / 255.0)
        sigma = self.config.blur_sigma
        if sigma > 0:
            ksize = 2 * max(1, int(round(2.0 * sigma))) + 1
            img = cv2.GaussianBlur(img, (ksize, ksize), sigma)
        if self.config.noise_sigma > 0:
            pos, neg, margin = self._noise
            p = int(rng.integers(pos.shape[0]))
            dy, dx = (int(v) for v in rng.integers(0, margin, 2))
            h, w = img.shape[:2]
            img = cv2.subtract(
                cv2.add(img, pos[p, dy : dy + h, dx : dx + w]), neg[p, dy : dy + h, dx : dx + w]
            )
        return img

    def frame(self, k: int, *, full_frame: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The stereo pair of frame ``k``: (left, right) RGB uint8 (H, W, 3), with the scene's
        faults of this frame applied (:mod:`jaxmocap.scene._faults`).

        ``full_frame`` casts every primitive over the whole image instead of its pixel box (the
        naive peer of the benchmark; the images are identical).
        """
        if not (0 <= k < self.num_frames):
            raise IndexError(f"frame {k} out of range [0, {self.num_frames})")
        rng = np.random.default_rng([int(self.config.seed), int(k)])
        active = [f for f in self.faults if f.active(k)]
        kinds = {f.kind for f in active}
        hands = ("l_hand", "r_hand")
        cover = tuple(
            (f, tuple(PART[hands[a]] for a in f.arms())) for f in active if f.kind == "hide_hand"
        )
        steps = tuple(f for f in active if f.kind == "lighting_step")
        out = []
        for cam in (0, 1):
            if "leave_view" in kinds:
                img = self._empty(cam)
            else:
                img, _, _ = self._composite(cam, k, full_frame=full_frame, cover=cover)
            img = self._post(img, cam, k, rng, steps)
            for f in active:  # blank frames replace everything, in the order of the faults
                if f.kind == "black":
                    img = np.zeros_like(img)
                elif f.kind == "saturated":
                    img = np.full_like(img, 255)
            out.append(img)
        return out[0], out[1]

    def layers(self, k: int, *, full_frame: bool = False) -> FrameLayers:
        """Label, depth and clean colour images of frame ``k`` (no lighting change or noise).

        The layers are those of the scene without its faults.

        ``full_frame`` casts every primitive over the whole image (the slow reference for the
        pixel boxes; the result must be identical).
        """
        labs, deps, cleans = [], [], []
        for cam in (0, 1):
            img, lab, dep = self._composite(cam, k, full_frame=full_frame, layers=True)
            labs.append(lab)
            deps.append(dep)
            cleans.append(img)
        return FrameLayers(np.stack(labs), np.stack(deps), np.stack(cleans))

    def camera_primitives(self, cam: int, k: int):
        """Frame ``k``'s primitives in camera ``cam``'s frame (``_raster.CameraPrimitives``)."""
        return to_camera(self.views[cam], self.poses.cones, self.poses.quadrics, k)

    def base_colour(self, part: str) -> np.ndarray:
        """Base RGB (shade 1) of a part."""
        return np.asarray(self.colours[PART_MATERIAL[part]], np.uint8)

    # -- ground truth

    def joints_camera(self, cam: int = 0) -> np.ndarray:
        """(T, 7, 3) the generator's joints in camera ``cam``'s frame."""
        v = self.views[cam]
        return self.poses.joints @ v.R.T + v.t

    def base_euler(self) -> np.ndarray:
        """(T, 3) torso rotation as the tracker's base rotation (intrinsic "yxz"), left camera."""
        r_b = self.views[0].R @ self.poses.torso_rotation @ _TRACKER_AXES
        return np.concatenate([np.asarray(_euler(c), np.float64) for c in _chunks(r_b)])[
            : self.num_frames
        ]

    def hand_visible(self) -> np.ndarray:
        """(T, 2) whether each hand centre is inside both images and unoccluded in both."""
        vis = np.ones((self.num_frames, 2), bool)
        hands = self.poses.joints[:, [3, 6]]
        want = np.array([PART["l_hand"], PART["r_hand"]], np.uint8)
        for cam, view in enumerate(self.views):
            uv = project_points(view, hands)
            pc = hands @ view.R.T + view.t
            inside = (
                (uv[..., 0] >= -0.5)
                & (uv[..., 0] < view.width - 0.5)
                & (uv[..., 1] >= -0.5)
                & (uv[..., 1] < view.height - 0.5)
                & (pc[..., 2] > 0)
            )
            for k in range(self.num_frames):
                lab, _ = first_hits(self.camera_primitives(cam, k), pc[k])
                inside[k] &= lab == want
            vis &= inside
        for f in self.faults:
            vis[f.start : f.end(self.num_frames), list(f.arms())] = False
        return vis

    def ground_truth(self) -> GroundTruth:
        """Ground truth of the whole scene (see the module docstring)."""
        pts = self.joints_camera(0)
        dims = kin.HumanBodyDimensions.from_height(self.shape.height)
        euler = self.base_euler()
        arms, offs = [], []
        for p, e in zip(_chunks(pts), _chunks(euler)):  # fixed chunk shapes: one compilation
            _, fit = fit_upper_body(p, dims, e)
            arms.append(np.stack([np.asarray(fit.left_arm), np.asarray(fit.right_arm)], axis=1))
            offs.append(
                np.stack(
                    [np.asarray(fit.left_shoulder_offset), np.asarray(fit.right_shoulder_offset)],
                    axis=1,
                )
            )
        n = self.num_frames
        return GroundTruth(
            self.fps,
            GT_JOINT_NAMES,
            pts,
            np.concatenate(arms)[:n].astype(np.float64),
            np.concatenate(offs)[:n].astype(np.float64),
            self.hand_visible(),
        )

    def metadata(self) -> dict:
        """A JSON-able description of the scene (``scene.json`` of a recording)."""
        s = self.shape
        return {
            "generator": "jaxmocap.scene",
            "motion": self.source,
            "marker_set": self.marker_set,
            "num_frames": self.num_frames,
            "fps": self.fps,
            "seed": int(self.config.seed),
            "mismatch": s.mismatch,
            "mismatch_spec": MISMATCH_LEVELS[s.mismatch]._asdict(),
            "short_sleeves": s.short_sleeves,
            "distractors": bool(self.config.distractors),
            "motion_blur": bool(self.config.motion_blur),
            "body_height_m": s.height,
            "factors_vs_tracker": dict(s.factors),
            "torso_yaw_offset_deg": math.degrees(s.yaw_offset),
            "torso_yaw_sway_deg": math.degrees(s.yaw_sway),
            "distance_m": self.distance,
            "lateral_m": self.lateral,
            "camera_height_m": self.camera_height,
            "camera_pitch_deg": float(self.config.camera_pitch_deg),
            "colours_rgb": {k: [int(c) for c in v] for k, v in self.colours.items()},
            "parts": list(PARTS),
            "faults": [fault_metadata(f) for f in self.faults],
        }


def make_scene(
    motion: str | os.PathLike | MotionRecording,
    config: SceneConfig = SceneConfig(),
    *,
    num_frames: int | None = None,
    fps: float | None = None,
    marker_set: MarkerSet | str | None = None,
) -> Scene:
    """Build a synthetic stereo scene of a person performing a motion.

    Args:
        motion: ``"builtin:NAME"``, a BVH/C3D/Vicon CSV path, or a :class:`MotionRecording`.
        config: scene settings.
        num_frames: frames to render (default: the whole motion; one cycle of a built-in).
        fps: frame rate (default: the file's; 30 for built-ins). Files are resampled to it.
        marker_set: the file's marker set (default: found automatically).

    Returns:
        The :class:`Scene`.
    """
    if config.mismatch not in MISMATCH_LEVELS:
        raise ValueError(
            f"unknown mismatch level {config.mismatch!r}; levels: {', '.join(MISMATCH_LEVELS)}"
        )
    if num_frames is not None and (
        isinstance(num_frames, bool)
        or not isinstance(num_frames, (int, np.integer))
        or num_frames < 1
    ):
        raise ValueError(f"the number of frames must be a positive integer, got {num_frames!r}")
    if fps is not None and not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    for name, lo, hi in (("distance", 0.8, 5.0), ("height", 1.0, 2.5), ("camera_height", 0.3, 2.5)):
        val = getattr(config, name)
        if val is not None and not (math.isfinite(val) and lo <= val <= hi):
            raise ValueError(f"{name} must be between {lo} and {hi} m, got {val}")
    rng = np.random.default_rng(int(config.seed))
    height_given = config.height
    rec = load_motion(motion, num_frames=num_frames, fps=fps, height=height_given or 1.75)
    source = rec.source or "motion"
    points, present, ms_name = motion_points(rec, marker_set)
    fps_out = float(rec.fps if fps is None else fps)
    points = resample(points, rec.fps, fps_out, num_frames, source)
    height = (
        float(height_given)
        if height_given is not None
        else (1.75 if rec.format == "builtin" else estimate_height(points, present))
    )

    config = config._replace(faults=check_faults(config.faults, int(points.shape[0])))
    shape = body_shape(height, config.mismatch, rng=rng, short_sleeves=config.short_sleeves)
    dirs = arm_directions_from_points(points)
    times = np.arange(points.shape[0]) / fps_out
    origin = np.array([0.0, 0.0, shape.shoulder_height])
    poses = pose_body(shape, dirs, origin, torso_yaw(shape, times))

    distance = (
        float(config.distance) if config.distance is not None else float(rng.uniform(1.7, 2.3))
    )
    lateral = (
        float(config.lateral) if config.lateral is not None else float(rng.uniform(-0.15, 0.15))
    )
    cam_h = (
        float(config.camera_height)
        if config.camera_height is not None
        else shape.shoulder_height - 0.05
    )
    rig = _place_rig(
        config.rig if config.rig is not None else armar_head_rig(),
        distance,
        lateral,
        cam_h,
        math.radians(config.camera_pitch_deg),
    )
    views = (make_view(rig.left), make_view(rig.right))

    def pick(palette):
        return np.asarray(palette[int(rng.integers(len(palette)))], np.float64)

    colours = {
        "background": np.zeros(3),
        "skin": pick(SKIN_TONES),
        "shirt": pick(SHIRT_COLOURS),
        "hair": pick(HAIR_COLOURS),
        "trousers": pick(TROUSER_COLOURS),
        "shoes": pick(SHOE_COLOURS),
    }
    base = np.stack([colours[PART_MATERIAL[p]] for p in PARTS])
    room = make_room(
        rng, distance=distance, distractors=config.distractors, skin_rgb=colours["skin"]
    )
    backgrounds = tuple(render_room(v, room) for v in views)
    lighting = _lighting(rng, times, config.lighting_change)
    return Scene(
        config,
        shape,
        poses,
        rig,
        views,
        backgrounds,
        colour_table(base),
        fps_out,
        lighting,
        {k: v.astype(np.uint8) for k, v in colours.items()},
        source,
        ms_name,
        distance,
        lateral,
        cam_h,
    )


# ----------------------------------------------------------------------------- recordings


class RenderSummary(NamedTuple):
    """What :func:`render_recording` wrote."""

    out: pathlib.Path
    num_frames: int
    fps: float
    render_seconds: float
    """Time spent rendering (not writing) the frames."""
    scene: Scene


def render_recording(
    motion: str | os.PathLike | MotionRecording,
    out: str | os.PathLike,
    config: SceneConfig = SceneConfig(),
    *,
    num_frames: int | None = None,
    fps: float | None = None,
    video: bool = False,
    force: bool = False,
    marker_set: MarkerSet | str | None = None,
) -> RenderSummary:
    """Render a scene into a recording folder (calib.yaml, left/ right/ or mp4, gt.npz, scene.json).

    An existing non-empty folder is refused unless ``force``; then the recording in it is
    replaced and the user's other files in it are kept (a file inside left/ or right/ that is not
    a frame PNG stops the render before anything is written). The folder is written and published
    by :class:`jaxmocap.RecordingWriter`: an interrupted render never leaves a folder that looks
    like a finished (shorter) recording, nor half a replacement.
    """
    out = pathlib.Path(out)
    check_output_folder(out, force)  # before building the scene: refuse early, write nothing
    scene = make_scene(motion, config, num_frames=num_frames, fps=fps, marker_set=marker_set)
    spent = _write_scene(scene, out, video=video, force=force)
    return RenderSummary(out, scene.num_frames, scene.fps, spent, scene)


def _write_scene(scene: Scene, out: pathlib.Path, *, video: bool, force: bool) -> float:
    """Write a scene's frames, ground truth and scene.json; returns the rendering time (s)."""
    spent = 0.0
    with RecordingWriter(out, scene.rig, scene.fps, video=video, force=force) as writer:
        for k in range(scene.num_frames):
            t0 = time.perf_counter()
            left, right = scene.frame(k)
            spent += time.perf_counter() - t0
            writer.add(left, right)
        writer.set_ground_truth(scene.ground_truth())
        writer.set_metadata(scene.metadata())
    return spent
