"""The image pipeline of paper A, Section II-B: skin mask, shirt mask, figure gradient map.

For each RGB image of a stereo pair (Fig. 1 of paper A):

1. ``I_s``: binarised skin-colour image (a :class:`ColourModel` box in 8-bit HSV);
2. the shirt-colour (figure-ground) mask, dilated by a ``dilation`` x ``dilation`` square so that
   the contour between shirt and background lies inside it;
3. ``I_g``: the Sobel gradient magnitude of the grey image, kept only inside the dilated shirt
   mask and remapped to [0, 1] by ``min(|grad| / gradient_saturation, 1)``, the form the edge cue
   (Eq. 1) expects; then smoothed by a Gaussian of ``edge_blur`` px and rescaled,
   ``min(edge_gain * blur(I_g), 1)``, so that it grades the distance to an edge.

Functions take one image; :func:`process_stereo` vmaps over the two cameras. Sequences go through
``lax.scan`` or ``jax.vmap`` at the call site (the pipeline is pure and has static shapes).
"""

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, UInt8

from .._materialize import materialize
from ._colour import (
    ColourModel,
    check_rgb_image,
    colour_model_from_rgb,
    default_skin_model,
    hsv_planes,
    learn_colour_model,
    mask_from_planes,
    rgb_to_gray,
)
from ._filters import dilate, gaussian_blur, gradient_magnitude


class ImageFeatures(NamedTuple):
    """Outputs of the pipeline for one image (or, stacked, for ``C`` cameras / ``T`` frames)."""

    skin: Bool[Array, "*batch H W"]
    """Binarised skin-colour image ``I_s``."""
    shirt: Bool[Array, "*batch H W"]
    """Shirt-colour (figure-ground) mask, not dilated."""
    gradient: Float[Array, "*batch H W"]
    """Gradient map ``I_g`` in [0, 1] (float32), zero outside the dilated shirt mask."""
    valid: Bool[Array, " *batch"]
    """False for an image without contrast (all black, all white, a dropped frame): its gradient
    map is zero and downstream filters treat the frame as unobserved (the masks are left as
    computed)."""
    gray: UInt8[Array, "*batch H W"] | None = None
    """The grey image (``cv2.COLOR_RGB2GRAY``) the gradients were computed from; the blob
    tracker matches it between the two views for sub-pixel disparities. None where features
    were built without it (the tracker then triangulates skin centroids only)."""


class ImagePipeline(eqx.Module):
    """Parameters of the image pipeline. Colour models and scales are data (arrays); only the
    dilation size is static (it sets the filter's shape)."""

    skin: ColourModel
    """Skin-colour model (default :func:`default_skin_model`)."""
    shirt: ColourModel
    """Shirt-colour model (:func:`colour_model_from_rgb` or :func:`learn_colour_model`)."""
    gradient_saturation: Float[Array, ""]
    """Sobel magnitude that maps to 1 in ``I_g`` (a step of ``gradient_saturation / 4`` grey
    levels saturates)."""
    min_contrast: Float[Array, ""]
    """An image whose grey levels span less than this is flagged ``valid = False``."""
    edge_gain: Float[Array, ""]
    """The smoothed gradient map is multiplied by this, then clipped to 1 (a Sobel edge line's
    peak drops to ~0.3 of its height under the default blur)."""
    dilation: int = eqx.field(static=True)
    """Side of the square that dilates the shirt mask (odd; 9 as in DESIGN.md)."""
    edge_blur: float = eqx.field(static=True)
    """Standard deviation (px) of the Gaussian that smooths ``I_g`` (0: none). As in Deutscher et
    al.'s annealed particle filter, each pixel then says how near an edge it is, so a contour a few
    pixels off (sleeves wider than the model's cones, a slightly wrong shoulder) still scores.
    Measured on rendered mild-mismatch recordings (wave, seed 1): without it the tracker's wrong
    arm configuration had a lower edge error than the ground truth in 32-70 % of frames, with
    1.5 px in 2-5 %; over 6 recordings (3 motions x 2 seeds, 40 frames) the mean elbow error
    was 62 mm without, 52 mm with 1.5 px (gain 2.5), 49 mm with 2.5 px (gain 3.5)."""

    def __init__(
        self,
        shirt: ColourModel,
        skin: ColourModel | None = None,
        *,
        gradient_saturation: float = 255.0,
        min_contrast: float = 8.0,
        dilation: int = 9,
        edge_blur: float = 2.5,
        edge_gain: float = 3.5,
    ):
        if not isinstance(shirt, ColourModel):
            raise ValueError(
                "shirt must be a ColourModel (colour_model_from_rgb or learn_colour_model); "
                f"got {type(shirt).__name__}"
            )
        if skin is not None and not isinstance(skin, ColourModel):
            raise ValueError(f"skin must be a ColourModel or None; got {type(skin).__name__}")
        if isinstance(dilation, bool) or int(dilation) != dilation or dilation < 1:
            raise ValueError(f"dilation must be a positive odd integer; got {dilation!r}")
        if not dilation % 2:
            raise ValueError(f"dilation must be a positive odd integer; got {dilation!r}")
        if isinstance(edge_blur, bool) or not isinstance(edge_blur, (int, float)) or not (
            np.isfinite(edge_blur) and edge_blur >= 0
        ):
            raise ValueError(f"edge_blur must be a finite number of pixels >= 0; got {edge_blur!r}")
        for name, value in (("gradient_saturation", gradient_saturation),
                            ("min_contrast", min_contrast), ("edge_gain", edge_gain)):  # fmt: skip
            if not isinstance(value, jax.core.Tracer):
                v = float(value)
                if not (np.isfinite(v) and (v > 0 or (name == "min_contrast" and v >= 0))):
                    raise ValueError(f"{name} must be a finite positive number; got {value!r}")
        self.skin = default_skin_model() if skin is None else skin
        self.shirt = shirt
        self.gradient_saturation = jnp.asarray(gradient_saturation, dtype=jnp.float32)
        self.min_contrast = jnp.asarray(min_contrast, dtype=jnp.float32)
        self.edge_gain = jnp.asarray(edge_gain, dtype=jnp.float32)
        self.dilation = int(dilation)
        self.edge_blur = float(edge_blur)

    @classmethod
    def from_shirt_colour(cls, rgb: ArrayLike, **kwargs) -> "ImagePipeline":
        """Pipeline whose shirt model is :func:`colour_model_from_rgb` of ``rgb`` (other keyword
        arguments go to the constructor)."""
        return cls(colour_model_from_rgb(rgb), **kwargs)

    @classmethod
    def from_first_frame(
        cls, image: UInt8[ArrayLike, "H W 3"], shirt_region, **kwargs
    ) -> "ImagePipeline":
        """Pipeline whose shirt model is learned from ``shirt_region`` of ``image`` (a box
        ``(x, y, width, height)`` or a boolean mask; :func:`learn_colour_model`)."""
        return cls(learn_colour_model(image, shirt_region), **kwargs)


def _colour_code(pipeline: ImagePipeline, image: UInt8[Array, "H W 3"]) -> tuple[Array, Array]:
    """One byte per pixel holding both colour tests (bit 0 skin, bit 1 shirt), and the grey
    image: one fused loop computes the HSV planes for both (materialised separately, each mask
    would recompute them).

    The image is first copied into a buffer of its own: inside a ``lax.scan`` over a sequence (or
    any program that slices the frame out of a larger array) XLA:CPU otherwise fuses the slice into
    this loop, and the loop then ran 2.6x slower (12.0 vs 4.65 ms a 640x480 stereo pair; slower
    pinned to one core too), for a copy of 0.9 MB."""
    image = materialize(image)
    h, s, v = hsv_planes(image)
    skin = mask_from_planes(h, s, v, pipeline.skin)
    shirt = mask_from_planes(h, s, v, pipeline.shirt)
    return skin.astype(jnp.uint8) | (shirt.astype(jnp.uint8) << 1), rgb_to_gray(image)


def _features_from_code(pipeline: ImagePipeline, code: UInt8[Array, "H W"], gray: UInt8[Array, "H W"]) -> ImageFeatures:
    skin, shirt = (code & 1) > 0, (code & 2) > 0
    span = jnp.max(gray).astype(jnp.float32) - jnp.min(gray).astype(jnp.float32)
    valid = span >= pipeline.min_contrast
    # the dilated mask and the masked gradient are stored: fused, the dilation's second pass was
    # recomputed in each of three loops of the blur's first pass (features 6.9 -> 5.7 ms a stereo
    # pair on one core)
    figure = materialize(dilate(shirt, pipeline.dilation))
    mag = gradient_magnitude(gray)
    # one reciprocal, then products: a division by a broadcast scalar is rewritten to that in some
    # fusions and not in others, which would make scan, vmap and single calls differ by an ulp
    scale = 1.0 / pipeline.gradient_saturation
    gradient = jnp.where(figure & valid, jnp.minimum(mag * scale, 1.0), 0.0)
    if pipeline.edge_blur > 0:
        gradient = materialize(gradient)
        gradient = jnp.minimum(gaussian_blur(gradient, pipeline.edge_blur) * pipeline.edge_gain, 1.0)
    # consumers sample the gradient map at particle contours inside loops: stored, not
    # recomputed. The masks are left as computed where the image has no contrast (consumers
    # read ``valid``; such an image has no skin unless it is uniformly skin-coloured).
    gradient = materialize(gradient.astype(jnp.float32))
    return ImageFeatures(skin=skin, shirt=shirt, gradient=gradient, valid=valid, gray=gray)


def _features(pipeline: ImagePipeline, image: UInt8[Array, "H W 3"]) -> ImageFeatures:
    # every stage's output is materialised (:mod:`jaxmocap._materialize`): fused into the next
    # stage's filter taps, the colour tests would be recomputed per tap (5x slower)
    code, gray = materialize(_colour_code(pipeline, image))
    return _features_from_code(pipeline, code, gray)


def process_image(pipeline: ImagePipeline, image: UInt8[ArrayLike, "H W 3"]) -> ImageFeatures:
    """Run the pipeline on one RGB image.

    Args:
        pipeline: parameters.
        image: RGB ``uint8`` image ``(H, W, 3)``.

    Returns:
        :class:`ImageFeatures` (skin, shirt, gradient in [0, 1], valid). An image without
        contrast gives a zero gradient and ``valid = False``.
    """
    check_rgb_image(image)
    return _features(pipeline, jnp.asarray(image))


def process_stereo(
    pipeline: ImagePipeline,
    left: UInt8[ArrayLike, "H W 3"],
    right: UInt8[ArrayLike, "H W 3"],
) -> ImageFeatures:
    """Run the pipeline on a stereo pair, vmapped over the two cameras.

    Args:
        pipeline: parameters (the same colour models for both cameras).
        left: left RGB ``uint8`` image.
        right: right RGB ``uint8`` image of the same size.

    Returns:
        :class:`ImageFeatures` with a leading camera axis ``C = 2`` (left, right).
    """
    check_rgb_image(left, "left image")
    check_rgb_image(right, "right image")
    if tuple(np.shape(left)) != tuple(np.shape(right)):
        raise ValueError(
            "left and right images must have the same size; got "
            f"{tuple(np.shape(left))} and {tuple(np.shape(right))}"
        )
    # the colour stage per image, its one-byte outputs stacked: stacking the RGB pair instead
    # copied 1.8 MB a frame before the first fusion
    codes = [_colour_code(pipeline, jnp.asarray(image)) for image in (left, right)]
    code, gray = materialize((jnp.stack([codes[0][0], codes[1][0]]), jnp.stack([codes[0][1], codes[1][1]])))
    return jax.vmap(_features_from_code, in_axes=(None, 0, 0))(pipeline, code, gray)
