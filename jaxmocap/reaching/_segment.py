"""Colour segmentation of the target object in both eye images and its 3-D position in the base.

Per image (JAX, one image; vmap over the eyes and over trials): the pixels inside the object's
colour model (an HSV box, :class:`jaxmocap.images.ColourModel`) form the mask ``m``. The centroid
of the mask ``c0 = sum(m x) / sum(m)`` gives a first estimate; a second pass keeps only the mask
pixels within ``2 sqrt(A / pi) + 3`` pixels of ``c0`` (``A`` the area, the blob's radius if it is a
disc), which removes isolated pixels of the same colour elsewhere. The object counts as seen when
that blob has at least ``min_pixels`` pixels; a blob touching the image border is flagged (its
centroid is biased). The object's 3-D position is the triangulation of the two centroids with the
eye cameras at the joint state of the images (:func:`triangulate_in_base`).

Partial occlusion (clutter in front of the ball in one eye) shrinks that eye's blob and biases its
centroid, and the triangulated depth with it. When the two blob areas differ by more than
``ObjectModel.max_area_mismatch`` (relative) while the object is fixated, the estimate comes from
the eye with the larger blob alone, by the known size: a sphere of radius ``R`` at distance ``D``
from the optical centre appears (near the image centre) as a disc of radius ``r = f R / sqrt(D^2 - R^2)``, so
``D = R sqrt(1 + (f / r)^2)`` with ``r = sqrt(A / pi) + rim_px``, along the ray of the centroid.
"""

from __future__ import annotations

import json
import os
import pathlib
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float, UInt8

from kinematics import Armar3b

from ..cameras import camera_center, pixels_to_normalized
from ..images import ColourModel, colour_mask, rgb_to_hsv
from ._eyes import EyeCalibration, eye_rig, triangulate_in_base


class ObjectModel(eqx.Module):
    """What the robot knows of the object: its colour model and size (data, JSON on disk)."""

    colour: ColourModel
    radius: Float[Array, ""]
    """Radius of the ball (m); the grasp centre goes to the ball's centre."""
    min_pixels: int = eqx.field(static=True, default=30)
    """Smallest blob (pixels, in each image) that counts as the object."""
    rim_px: float = eqx.field(static=True, default=-0.64)
    """Blob radius correction ``r = sqrt(A / pi) + rim_px`` (pixels), a property of camera and
    segmentation: for the shipped renderer (anti-aliased outlines) the blobs of unoccluded balls
    measured 0.64 +- 0.04 px larger than ``f R / sqrt(D^2 - R^2)`` (12 blobs, 27-37 px radius)."""
    max_area_mismatch: float = eqx.field(static=True, default=0.1)
    """Relative difference of the two blob areas above which one eye counts as partly occluded."""
    fixation_radius_px: float = eqx.field(static=True, default=40.0)
    """The occlusion test and the size-based estimate apply only while both blobs lie within this
    distance of their principal points (fixated: off-axis blobs are ellipses whose areas differ
    between the eyes without any occlusion)."""
    name: str = eqx.field(static=True, default="red_ball")


def default_object_model() -> ObjectModel:
    """The red ball of the default scene: hue 170..8 (wraps through 0), saturation >= 120,
    value >= 50 (OpenCV 8-bit HSV), radius 35 mm."""
    return ObjectModel(ColourModel([170, 120, 50], [8, 255, 255]), jnp.asarray(0.035), name="red_ball")


def object_model_to_dict(model: ObjectModel) -> dict:
    """JSON-able form of an :class:`ObjectModel`."""
    return {
        "name": model.name,
        "hsv_lower": [int(v) for v in model.colour.lower],
        "hsv_upper": [int(v) for v in model.colour.upper],
        "radius_m": float(model.radius),
        "min_pixels": int(model.min_pixels),
    }


def read_object_model(path: str | os.PathLike) -> ObjectModel:
    """Read an object model JSON (``name``, ``hsv_lower``, ``hsv_upper``, ``radius_m``,
    ``min_pixels``); errors name the file and field."""
    p = pathlib.Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"object model file not found: {p}")
    try:
        d = json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{p}: not valid JSON ({e})") from None
    for key in ("hsv_lower", "hsv_upper", "radius_m"):
        if key not in d:
            raise ValueError(f"{p}: missing field {key!r}")
    r = float(d["radius_m"])
    if not r > 0:
        raise ValueError(f"{p}: radius_m must be > 0, got {r}")
    try:
        colour = ColourModel(d["hsv_lower"], d["hsv_upper"])
    except ValueError as e:
        raise ValueError(f"{p}: {e}") from None
    return ObjectModel(colour, jnp.asarray(r), min_pixels=int(d.get("min_pixels", 30)),
                       name=str(d.get("name", p.stem)))  # fmt: skip


def write_object_model(model: ObjectModel, path: str | os.PathLike, *, overwrite: bool = False) -> pathlib.Path:
    """Write an object model as JSON (refuses to replace an existing file unless ``overwrite``)."""
    p = pathlib.Path(path)
    if p.exists() and not overwrite:
        raise FileExistsError(f"{p} exists; pass overwrite=True to replace it")
    p.write_text(json.dumps(object_model_to_dict(model), indent=2) + "\n")
    return p


class Detection(NamedTuple):
    """The object in one image."""

    centroid: Float[Array, "2"]
    """Blob centroid ``(u, v)``, pixels (the image centre when not seen)."""
    area: Float[Array, ""]
    """Blob pixels."""
    seen: Bool[Array, ""]
    """At least ``min_pixels`` pixels."""
    touches_border: Bool[Array, ""]
    """The blob reaches the image border (partly outside the view: centroid biased)."""


def detect_object(image: UInt8[ArrayLike, "H W 3"], model: ObjectModel) -> Detection:
    """Segment the object in one RGB image by its colour (module docstring).

    Args:
        image: RGB ``uint8`` image.
        model: the object model.

    Returns:
        The :class:`Detection`.
    """
    image = jnp.asarray(image)
    if image.ndim != 3 or image.shape[-1] != 3:
        raise ValueError(f"image must be RGB (H, W, 3); got shape {image.shape}")
    if image.dtype != jnp.uint8:
        raise ValueError(f"image must be uint8; got {image.dtype}")
    h, w = image.shape[:2]
    dtype = model.radius.dtype
    m = colour_mask(rgb_to_hsv(image), model.colour).astype(dtype)
    u = jnp.arange(w, dtype=dtype)[None, :]
    v = jnp.arange(h, dtype=dtype)[:, None]

    def moments(mask):
        a = jnp.sum(mask)
        safe = jnp.maximum(a, 1.0)
        return a, jnp.stack([jnp.sum(mask * u) / safe, jnp.sum(mask * v) / safe])

    a0, c0 = moments(m)
    rad = 2.0 * jnp.sqrt(a0 / jnp.pi) + 3.0
    near = ((u - c0[0]) ** 2 + (v - c0[1]) ** 2) <= rad * rad
    m1 = m * near
    a1, c1 = moments(m1)
    seen = a1 >= model.min_pixels
    border = (jnp.sum(m1[0]) + jnp.sum(m1[-1]) + jnp.sum(m1[:, 0]) + jnp.sum(m1[:, -1])) > 0
    centre = jnp.array([(w - 1) / 2.0, (h - 1) / 2.0], dtype)
    return Detection(centroid=jnp.where(seen, c1, centre), area=a1, seen=seen, touches_border=seen & border)


class ObjectEstimate(NamedTuple):
    """The object's 3-D position from one stereo pair."""

    position: Float[Array, "3"]
    """Base frame (m); ``fallback`` when not seen in both images."""
    seen: Bool[Array, ""]
    """Seen in both images."""
    occluded: Bool[Array, ""]
    """The blob areas disagree (one eye partly occluded): monocular estimate by the known size."""
    detections: Detection
    """Per eye (leading axis 2: left, right)."""


def locate_object(
    robot: Armar3b,
    q: Float[ArrayLike, " J"],
    images: UInt8[ArrayLike, "2 H W 3"],
    model: ObjectModel,
    calibration: EyeCalibration | None = None,
    fallback: Float[ArrayLike, "3"] | None = None,
    *,
    method: str = "dlt",
) -> ObjectEstimate:
    """Segment the object in both eye images taken at joint state ``q`` and triangulate it.

    Args:
        robot: the robot.
        q: full joint configuration when the images were taken.
        images: left and right RGB images.
        model: the object model.
        calibration: eye calibration.
        fallback: position reported when the object is not seen in both images (default zeros;
            never NaN).
        method: triangulation method (:func:`triangulate_in_base`).

    Returns:
        The :class:`ObjectEstimate`.
    """
    images = jnp.asarray(images)
    if images.ndim != 4 or images.shape[0] != 2:
        raise ValueError(f"images must be a stereo pair (2, H, W, 3); got shape {images.shape}")
    det = jax.vmap(lambda im: detect_object(im, model))(images)
    p = triangulate_in_base(robot, q, det.centroid[0], det.centroid[1], calibration, method=method)
    seen = det.seen[0] & det.seen[1]
    a = det.area
    rig = eye_rig(robot, q, calibration)
    pp = jnp.stack([rig.left.intrinsics[2:], rig.right.intrinsics[2:]])
    centred = jnp.all(jnp.sum((det.centroid - pp) ** 2, -1) <= model.fixation_radius_px**2)
    occluded = seen & centred & (jnp.abs(a[0] - a[1]) > model.max_area_mismatch * jnp.maximum(a[0], a[1]))
    big = jnp.argmax(a)
    mono = jnp.stack([_by_size(rig.left, det.centroid[0], a[0], model.radius, model.rim_px),
                      _by_size(rig.right, det.centroid[1], a[1], model.radius, model.rim_px)])[big]  # fmt: skip
    p = jnp.where(occluded, mono, p)
    fb = jnp.zeros(3, p.dtype) if fallback is None else jnp.asarray(fallback, p.dtype)
    ok = seen & jnp.all(jnp.isfinite(p))
    return ObjectEstimate(position=jnp.where(ok, p, fb), seen=ok, occluded=occluded & ok, detections=det)


def _by_size(camera, centroid: Array, area: Array, radius: Array, rim_px: float) -> Array:
    """Sphere centre from one eye: the centroid's ray and the distance from the apparent size."""
    n = pixels_to_normalized(camera, centroid)
    d_cam = jnp.concatenate([n, jnp.ones(1, n.dtype)])
    R_wc = camera.R_cam_from_world.T
    ray = R_wc @ d_cam
    ray = ray / jnp.sqrt(jnp.sum(ray * ray))
    r_px = jnp.sqrt(jnp.maximum(area, 1.0) / jnp.pi) + rim_px
    f = 0.5 * (camera.intrinsics[0] + camera.intrinsics[1])
    dist = radius * jnp.sqrt(1.0 + (f / r_px) ** 2)
    return camera_center(camera) + dist * ray
