"""Image pipeline (paper A, Section II-B): skin mask, shirt mask and figure gradient map, in JAX.

Conventions: images are RGB ``uint8`` ``(H, W, 3)`` (OpenCV's BGR only on disk); pixel ``(u, v)``
is column ``u``, row ``v``, with ``(0, 0)`` the centre of the top-left pixel (as in
:mod:`jaxmocap.cameras`). Colour models are boxes in OpenCV's 8-bit HSV (H in [0, 180)). The
conversions and filters reproduce OpenCV (``cvtColor``, ``inRange``, ``dilate``, ``Sobel``) and are
tested against it. Every function takes one image; vmap over cameras, frames and sequences.
"""

from ._colour import (
    HUE_RANGE as HUE_RANGE,
    ColourModel as ColourModel,
    check_rgb_image as check_rgb_image,
    colour_mask as colour_mask,
    colour_model_from_rgb as colour_model_from_rgb,
    default_skin_model as default_skin_model,
    hsv_planes as hsv_planes,
    learn_colour_model as learn_colour_model,
    mask_from_planes as mask_from_planes,
    rgb_to_gray as rgb_to_gray,
    rgb_to_hsv as rgb_to_hsv,
    rgb_to_hsv_numpy as rgb_to_hsv_numpy,
    skin_model_from_rgb as skin_model_from_rgb,
)
from ._filters import (
    dilate as dilate,
    gaussian_blur as gaussian_blur,
    gradient_magnitude as gradient_magnitude,
    integral_image as integral_image,
    sobel as sobel,
)
from ._pipeline import (
    ImageFeatures as ImageFeatures,
    ImagePipeline as ImagePipeline,
    process_image as process_image,
    process_stereo as process_stereo,
)
