"""Colour conversions that reproduce OpenCV bit for bit, and HSV box colour models as data.

``rgb_to_hsv`` is OpenCV's ``cvtColor(..., COLOR_RGB2HSV)`` for 8-bit images (H in [0, 180), S and
V in [0, 255]): with ``v = max(r, g, b)``, ``d = v - min(r, g, b)`` and 12-bit fixed-point tables
``sdiv[v] = round(255 * 2^12 / v)`` and ``hdiv[d] = round(180 * 2^12 / (6 d))``,

    s = (d * sdiv[v] + 2^11) >> 12,
    h' = g - b          if v == r
         b - r + 2 d    else if v == g
         r - g + 4 d    otherwise,
    h = (h' * hdiv[d] + 2^11) >> 12,  plus 180 if negative.

``rgb_to_gray`` is ``COLOR_RGB2GRAY`` of OpenCV 5: ``(9798 r + 19235 g + 3735 b + 2^14) >> 15``.
Both are checked against OpenCV on all 2^24 colours in the tests.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Int, UInt8


_HSV_SHIFT = 12
_V = np.arange(256, dtype=np.float64)
_SDIV = np.zeros(256, np.int32)
_SDIV[1:] = np.rint((255 << _HSV_SHIFT) / _V[1:]).astype(np.int32)
_HDIV = np.zeros(256, np.int32)
_HDIV[1:] = np.rint((180 << _HSV_SHIFT) / (6.0 * _V[1:])).astype(np.int32)
_GRAY = (9798, 19235, 3735)  # OpenCV 5 RGB2Gray for 8U, 15-bit fixed point
_GRAY_SHIFT = 15

HUE_RANGE = 180
"""Number of hue values in OpenCV's 8-bit HSV (H in [0, 180))."""


def check_rgb_image(image, name: str = "image") -> None:
    """Raise ``ValueError`` unless ``image`` is an ``(H, W, 3)`` ``uint8`` RGB array (static check).

    Args:
        image: the array (NumPy, JAX or a tracer).
        name: how to call it in the message.
    """
    shape = tuple(np.shape(image))
    dtype = getattr(image, "dtype", None)
    if len(shape) != 3 or shape[-1] != 3:
        raise ValueError(f"{name} must be an RGB image of shape (H, W, 3); got shape {shape}")
    if dtype != np.uint8:
        raise ValueError(f"{name} must have dtype uint8 (8-bit RGB); got {dtype}")
    if shape[0] < 3 or shape[1] < 3:
        raise ValueError(f"{name} must be at least 3x3 pixels; got {shape[:2]}")


def _channels(image: UInt8[Array, "H W 3"]):
    x = image.astype(jnp.int32)
    return x[..., 0], x[..., 1], x[..., 2]


def hsv_planes(
    image: UInt8[Array, "H W 3"],
) -> tuple[Int[Array, "H W"], Int[Array, "H W"], Int[Array, "H W"]]:
    """``(h, s, v)`` planes (int32) of :func:`rgb_to_hsv`, without the final stacking.

    The division tables are evaluated in float32 rather than gathered (a gather per pixel is
    several times slower on CPU): ``round(1044480 / v)`` and ``round(122880 / d)`` come out exactly
    as OpenCV's tables, because a float32 quotient's rounding error (at most ``0.0625 / v``,
    resp. ``0.0073 / d``) is smaller than the distance ``>= 1 / (2 v)`` of a non-half quotient
    from a rounding tie, and exact ties are representable.
    """
    r, g, b = _channels(image)
    v = jnp.maximum(jnp.maximum(r, g), b)
    d = v - jnp.minimum(jnp.minimum(r, g), b)
    half = 1 << (_HSV_SHIFT - 1)
    f32 = jnp.float32
    sdiv = jnp.rint(f32(255 << _HSV_SHIFT) / jnp.maximum(v, 1).astype(f32)).astype(jnp.int32)
    hdiv = jnp.rint(f32(30 << _HSV_SHIFT) / jnp.maximum(d, 1).astype(f32)).astype(jnp.int32)
    s = (d * jnp.where(v > 0, sdiv, 0) + half) >> _HSV_SHIFT
    h = jnp.where(v == r, g - b, jnp.where(v == g, b - r + 2 * d, r - g + 4 * d))
    h = (h * jnp.where(d > 0, hdiv, 0) + half) >> _HSV_SHIFT
    h = jnp.where(h < 0, h + HUE_RANGE, h)
    return h, s, v


def rgb_to_hsv(image: UInt8[ArrayLike, "H W 3"]) -> UInt8[Array, "H W 3"]:
    """8-bit HSV exactly as ``cv2.cvtColor(image, cv2.COLOR_RGB2HSV)`` (module docstring).

    Args:
        image: RGB ``uint8`` image.

    Returns:
        ``(H, S, V)`` per pixel, ``uint8``, H in [0, 180).
    """
    check_rgb_image(image)
    return jnp.stack(hsv_planes(jnp.asarray(image)), axis=-1).astype(jnp.uint8)


def rgb_to_gray(image: UInt8[ArrayLike, "H W 3"]) -> UInt8[Array, "H W"]:
    """8-bit luma exactly as ``cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)`` (OpenCV 5 coefficients).

    Args:
        image: RGB ``uint8`` image.

    Returns:
        Grey values, ``uint8``.
    """
    check_rgb_image(image)
    r, g, b = _channels(jnp.asarray(image))
    cr, cg, cb = _GRAY
    y = (cr * r + cg * g + cb * b + (1 << (_GRAY_SHIFT - 1))) >> _GRAY_SHIFT
    return y.astype(jnp.uint8)


def rgb_to_hsv_numpy(rgb: ArrayLike) -> np.ndarray:
    """NumPy twin of :func:`rgb_to_hsv` for any ``(..., 3)`` uint8 array (used by the helpers)."""
    x = np.asarray(rgb)
    if x.dtype != np.uint8 or x.shape[-1:] != (3,):
        raise ValueError(f"colours must be uint8 RGB of shape (..., 3); got {x.dtype} {x.shape}")
    x = x.astype(np.int32)
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    v = np.maximum(np.maximum(r, g), b)
    d = v - np.minimum(np.minimum(r, g), b)
    half = 1 << (_HSV_SHIFT - 1)
    s = (d * _SDIV[v] + half) >> _HSV_SHIFT
    h = np.where(v == r, g - b, np.where(v == g, b - r + 2 * d, r - g + 4 * d))
    h = (h * _HDIV[d] + half) >> _HSV_SHIFT
    h = np.where(h < 0, h + HUE_RANGE, h)
    return np.stack([h, s, v], axis=-1).astype(np.uint8)


_LIMITS = np.array([HUE_RANGE - 1, 255, 255])


class ColourModel(eqx.Module):
    """A box in OpenCV's 8-bit HSV space; the hue interval may wrap around red.

    A pixel ``(h, s, v)`` belongs to the colour if ``lower[1] <= s <= upper[1]``,
    ``lower[2] <= v <= upper[2]`` and ``lower[0] <= h <= upper[0]`` -- or, when
    ``lower[0] > upper[0]`` (a hue interval that wraps through 0, as skin and red shirts need),
    ``h >= lower[0] or h <= upper[0]``. Without wrap this is ``cv2.inRange(hsv, lower, upper)``.
    The bounds are arrays (data, not constants): models can be swapped, learned or vmapped without
    recompiling.
    """

    lower: Int[Array, "3"]
    """Inclusive lower bounds ``(h, s, v)``, h in [0, 179], s, v in [0, 255]."""
    upper: Int[Array, "3"]
    """Inclusive upper bounds ``(h, s, v)``."""

    def __init__(self, lower: Int[ArrayLike, "3"], upper: Int[ArrayLike, "3"]):
        lo = jnp.asarray(lower, dtype=jnp.int32)
        hi = jnp.asarray(upper, dtype=jnp.int32)
        if lo.shape != (3,) or hi.shape != (3,):
            raise ValueError(
                f"colour model bounds must be (h, s, v) triples; got shapes {lo.shape}, {hi.shape}"
            )
        if not isinstance(lower, jax.core.Tracer) and not isinstance(upper, jax.core.Tracer):
            lo_np, hi_np = np.asarray(lower, np.float64), np.asarray(upper, np.float64)
            for name, b in (("lower", lo_np), ("upper", hi_np)):
                if not (np.all(np.isfinite(b)) and np.all(b == np.round(b))):
                    raise ValueError(f"colour model {name} must hold integers; got {b.tolist()}")
                if np.any(b < 0) or np.any(b > _LIMITS):
                    raise ValueError(
                        f"colour model {name} {b.astype(int).tolist()} is out of range "
                        "(h in [0, 179], s and v in [0, 255], OpenCV 8-bit HSV)"
                    )
            if lo_np[1] > hi_np[1] or lo_np[2] > hi_np[2]:
                raise ValueError(
                    "colour model needs lower <= upper for saturation and value; got "
                    f"lower {lo_np.astype(int).tolist()}, upper {hi_np.astype(int).tolist()}"
                )
        self.lower = lo
        self.upper = hi


def mask_from_planes(
    h: Int[Array, "H W"], s: Int[Array, "H W"], v: Int[Array, "H W"], model: ColourModel
) -> Bool[Array, "H W"]:
    """:func:`colour_mask` on separate (integer) ``h, s, v`` planes (:func:`hsv_planes`)."""
    lo, hi = model.lower, model.upper
    in_plain = (h >= lo[0]) & (h <= hi[0])
    in_wrap = (h >= lo[0]) | (h <= hi[0])
    in_h = jnp.where(lo[0] <= hi[0], in_plain, in_wrap)
    return in_h & (s >= lo[1]) & (s <= hi[1]) & (v >= lo[2]) & (v <= hi[2])


def colour_mask(hsv: UInt8[ArrayLike, "H W 3"], model: ColourModel) -> Bool[Array, "H W"]:
    """Pixels of ``hsv`` inside the colour model's box (``cv2.inRange`` with hue wrap).

    Args:
        hsv: 8-bit HSV image (:func:`rgb_to_hsv`).
        model: the colour model.

    Returns:
        Boolean mask.
    """
    hsv = jnp.asarray(hsv)
    if hsv.ndim != 3 or hsv.shape[-1] != 3:
        raise ValueError(f"hsv must have shape (H, W, 3); got {hsv.shape}")
    x = hsv.astype(jnp.int32)
    return mask_from_planes(x[..., 0], x[..., 1], x[..., 2], model)


def default_skin_model() -> ColourModel:
    """A broad default skin-colour model in 8-bit HSV.

    Hue 170..179 and 0..25 (reds to orange-yellows, i.e. 340 deg to 50 deg), saturation 30..190,
    value 50..255: covers light to dark skin under white light while excluding grey, white and
    fully saturated colours. Replace it (:func:`colour_model_from_rgb`, :func:`learn_colour_model`)
    for unusual lighting.

    Returns:
        The model (hue interval wraps).
    """
    return ColourModel(lower=(170, 30, 50), upper=(25, 190, 255))


def _hue_box(h_lo: float, h_hi: float) -> tuple[int, int]:
    """Hue interval ``[h_lo, h_hi]`` (may extend past 0 or 180) as wrapped bounds."""
    if h_hi - h_lo >= HUE_RANGE - 1:
        return 0, HUE_RANGE - 1
    return int(np.floor(h_lo)) % HUE_RANGE, int(np.ceil(h_hi)) % HUE_RANGE


def _clip_box(lo: float, hi: float) -> tuple[int, int]:
    return int(max(0, np.floor(lo))), int(min(255, np.ceil(hi)))


def colour_model_from_rgb(
    rgb: ArrayLike,
    *,
    hue_tolerance: int = 10,
    saturation_tolerance: int = 70,
    value_tolerance: int = 90,
    min_saturation: int = 40,
) -> ColourModel:
    """A colour model around one RGB colour (e.g. the known shirt colour).

    The colour is converted with the same arithmetic as :func:`rgb_to_hsv`; the box is the colour
    +- the tolerances (hue wrapping, saturation and value clipped to [0, 255]). For a colour with
    saturation below ``min_saturation`` (grey, white, black) hue is meaningless and the full hue
    range is used.

    Args:
        rgb: ``(r, g, b)`` in 0..255 (ints).
        hue_tolerance: +- hue in OpenCV units (2 deg each).
        saturation_tolerance: +- saturation.
        value_tolerance: +- value (brightness; shading and lighting changes live here).
        min_saturation: below this saturation the hue is ignored.

    Returns:
        The model.
    """
    c = np.asarray(rgb, dtype=np.float64)
    if c.shape != (3,) or not np.all(np.isfinite(c)) or np.any(c < 0) or np.any(c > 255):
        raise ValueError(f"rgb must be three values in [0, 255]; got {np.asarray(rgb).tolist()}")
    h, s, v = (int(x) for x in rgb_to_hsv_numpy(np.rint(c).astype(np.uint8)))
    if s < min_saturation:
        h_lo, h_hi = 0, HUE_RANGE - 1
    else:
        h_lo, h_hi = _hue_box(h - hue_tolerance, h + hue_tolerance)
    s_lo, s_hi = _clip_box(s - saturation_tolerance, s + saturation_tolerance)
    v_lo, v_hi = _clip_box(v - value_tolerance, v + value_tolerance)
    return ColourModel(lower=(h_lo, s_lo, v_lo), upper=(h_hi, s_hi, v_hi))


def skin_model_from_rgb(
    rgb: ArrayLike,
    *,
    hue_tolerance: int = 5,
    saturation_tolerance: int = 40,
    value_tolerance: int = 110,
) -> ColourModel:
    """A skin model around a known skin colour (a calibrated subject), tighter in hue than
    :func:`default_skin_model`.

    The tolerances cover what shading and a global lighting change do to one skin colour: on
    rendered scenes (``jaxmocap.scene``, 6 seeds, eroded skin labels) the 1st-99th percentiles
    of the deviation from the base colour were hue -4..+4, saturation -20..+20 and value
    -107..+31 (shading darkens). Wood and other skin-like materials differ by a few hue units
    only, so no tolerance removes them; the blob tracker's geometric checks must.

    Args:
        rgb: the skin colour ``(r, g, b)``.
        hue_tolerance: +- hue (OpenCV units).
        saturation_tolerance: +- saturation.
        value_tolerance: +- value.

    Returns:
        The model.
    """
    return colour_model_from_rgb(
        rgb,
        hue_tolerance=hue_tolerance,
        saturation_tolerance=saturation_tolerance,
        value_tolerance=value_tolerance,
        min_saturation=0,
    )


def _region_pixels(image: np.ndarray, region) -> np.ndarray:
    H, W = image.shape[:2]
    r = np.asarray(region)
    if r.dtype == bool:
        if r.shape != (H, W):
            raise ValueError(f"region mask must have shape {(H, W)}; got {r.shape}")
        pix = image[r]
    else:
        if r.shape != (4,):
            raise ValueError(
                "region must be a boolean mask (H, W) or a box (x, y, width, height) in pixels; "
                f"got shape {r.shape}"
            )
        x, y, w, h = (int(v) for v in r)
        if w <= 0 or h <= 0 or x < 0 or y < 0 or x + w > W or y + h > H:
            raise ValueError(
                f"region box (x={x}, y={y}, width={w}, height={h}) is not inside the {W}x{H} image"
            )
        pix = image[y : y + h, x : x + w].reshape(-1, 3)
    if pix.shape[0] < 10:
        raise ValueError(f"region holds {pix.shape[0]} pixels; need at least 10 to learn a colour")
    return pix


def learn_colour_model(
    image: UInt8[ArrayLike, "H W 3"],
    region,
    *,
    quantile: float = 0.02,
    hue_margin: int = 4,
    saturation_margin: int = 25,
    value_margin: int = 40,
    min_saturation: int = 40,
) -> ColourModel:
    """Learn a colour model from a region of an image (e.g. the shirt in the first frame).

    The region's pixels are converted to HSV (:func:`rgb_to_hsv_numpy`). Hue is treated as an
    angle: the box is centred on the circular mean hue and spans the ``quantile`` and
    ``1 - quantile`` quantiles of the wrapped deviations from it; saturation and value span their
    quantiles. Each side is widened by the margins. If the region's median saturation is below
    ``min_saturation`` the full hue range is used.

    Args:
        image: RGB ``uint8`` image.
        region: a box ``(x, y, width, height)`` in pixels or a boolean mask ``(H, W)``.
        quantile: fraction of outliers ignored on each side (0 keeps the extremes).
        hue_margin: widening of the hue interval on each side (OpenCV units).
        saturation_margin: widening of the saturation interval on each side.
        value_margin: widening of the value interval on each side (lighting changes).
        min_saturation: below this median saturation the hue is ignored.

    Returns:
        The learned model.
    """
    img = np.asarray(image)
    check_rgb_image(img)
    if not 0.0 <= quantile < 0.5:
        raise ValueError(f"quantile must be in [0, 0.5); got {quantile}")
    hsv = rgb_to_hsv_numpy(_region_pixels(img, region)).astype(np.float64)
    h, s, v = hsv[:, 0], hsv[:, 1], hsv[:, 2]
    q = (quantile, 1.0 - quantile)
    if np.median(s) < min_saturation:
        h_lo, h_hi = 0, HUE_RANGE - 1
    else:
        ang = h * (2 * np.pi / HUE_RANGE)
        mean = np.arctan2(np.mean(np.sin(ang)), np.mean(np.cos(ang))) * HUE_RANGE / (2 * np.pi)
        dev = (h - mean + HUE_RANGE / 2) % HUE_RANGE - HUE_RANGE / 2
        d_lo, d_hi = np.quantile(dev, q)
        h_lo, h_hi = _hue_box(mean + d_lo - hue_margin, mean + d_hi + hue_margin)
    s_lo, s_hi = _clip_box(*(np.quantile(s, q) + (-saturation_margin, saturation_margin)))
    v_lo, v_hi = _clip_box(*(np.quantile(v, q) + (-value_margin, value_margin)))
    return ColourModel(lower=(h_lo, s_lo, v_lo), upper=(h_hi, s_hi, v_hi))
