"""Separable image filters written as shifted slices (XLA fuses them into a few loops).

On these CPUs a 9x9 dilation as 9 shifted maxima per axis took 0.3 ms for a 640x480 stereo pair,
a separable ``lax.reduce_window`` 0.7-3 ms and a single 9x9 ``reduce_window`` 90-150 ms
(benchmarks/images.py measures them). Border handling follows OpenCV's defaults: ``cv2.dilate``
ignores pixels outside the image (its default border value is the minimum), ``cv2.Sobel`` mirrors
without repeating the edge pixel (``BORDER_REFLECT_101``, NumPy's ``"reflect"``).
"""

import jax.numpy as jnp
import numpy as np
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float, Num, UInt8


def _check_2d(x: Array, name: str) -> None:
    if x.ndim != 2:
        raise ValueError(f"{name} must be a single-channel image (H, W); got shape {x.shape}")


def _check_size(size: int) -> int:
    if isinstance(size, bool) or int(size) != size or size < 1 or size % 2 == 0:
        raise ValueError(f"filter size must be a positive odd integer; got {size!r}")
    return int(size)


def _max_along(x: Array, axis: int, size: int, fill) -> Array:
    """Running maximum over a centred window of ``size`` along ``axis`` (outside = ``fill``)."""
    r = size // 2
    n = x.shape[axis]
    pad = [(0, 0)] * x.ndim
    pad[axis] = (r, r)
    p = jnp.pad(x, pad, constant_values=fill)
    out = lax.slice_in_dim(p, 0, n, axis=axis)
    for i in range(1, size):
        out = jnp.maximum(out, lax.slice_in_dim(p, i, i + n, axis=axis))
    return out


def dilate(image: Num[ArrayLike, "H W"], size: int = 9) -> Num[Array, "H W"]:
    """Grey-level (or binary) dilation with a ``size`` x ``size`` square, separably.

    Equals ``cv2.dilate(image, np.ones((size, size)))`` with OpenCV's default border (pixels
    outside the image never win): a ``size`` x 1 maximum followed by a 1 x ``size`` maximum.

    Args:
        image: single-channel image (bool, integer or float).
        size: odd side length of the square structuring element (static).

    Returns:
        The dilated image, same dtype.
    """
    x = jnp.asarray(image)
    _check_2d(x, "image")
    size = _check_size(size)
    if size == 1:
        return x
    if x.dtype == jnp.bool_:
        fill = False
    elif jnp.issubdtype(x.dtype, jnp.integer):
        fill = jnp.iinfo(x.dtype).min
    else:
        fill = -jnp.inf
    return _max_along(_max_along(x, 0, size, fill), 1, size, fill)


def _reflect101_pad(x: Array, axis: int) -> Array:
    """Pad one pixel on both sides of ``axis`` with ``BORDER_REFLECT_101`` (``b|abc..yz|y``)."""
    n = x.shape[axis]
    first = lax.slice_in_dim(x, 1, 2, axis=axis)
    last = lax.slice_in_dim(x, n - 2, n - 1, axis=axis)
    return jnp.concatenate([first, x, last], axis=axis)


def sobel(gray: UInt8[ArrayLike, "H W"]) -> tuple[Float[Array, "H W"], Float[Array, "H W"]]:
    """3x3 Sobel derivatives ``(d/dx, d/dy)`` as ``cv2.Sobel(gray, cv2.CV_32F, 1, 0)`` and
    ``(..., 0, 1)``: kernels ``[1, 2, 1]^T [-1, 0, 1]`` and its transpose, ``BORDER_REFLECT_101``.

    Computed separably in int16 (exact for 8-bit input: ``|g| <= 1020``), which is 2-3x faster
    than float32 here, then converted.

    Args:
        gray: ``uint8`` single-channel image.

    Returns:
        ``(gx, gy)`` in float32 (x to the right, y down).
    """
    x = jnp.asarray(gray)
    _check_2d(x, "gray")
    if x.dtype != jnp.uint8:
        raise ValueError(f"gray must be a uint8 image; got {x.dtype}")
    H, W = x.shape
    if H < 2 or W < 2:
        raise ValueError(f"gray must be at least 2x2 pixels; got {x.shape}")
    p = _reflect101_pad(x.astype(jnp.int16), 0)  # (H + 2, W)
    smooth_y = p[0:H] + 2 * p[1 : H + 1] + p[2 : H + 2]
    diff_y = p[2 : H + 2] - p[0:H]
    q = _reflect101_pad(smooth_y, 1)
    gx = q[:, 2 : W + 2] - q[:, 0:W]
    q = _reflect101_pad(diff_y, 1)
    gy = q[:, 0:W] + 2 * q[:, 1 : W + 1] + q[:, 2 : W + 2]
    return gx.astype(jnp.float32), gy.astype(jnp.float32)


def gradient_magnitude(gray: UInt8[ArrayLike, "H W"]) -> Float[Array, "H W"]:
    """``sqrt(gx^2 + gy^2)`` of :func:`sobel` (``cv2.magnitude`` of the two Sobel images)."""
    gx, gy = sobel(gray)
    return jnp.sqrt(gx * gx + gy * gy)


def gaussian_kernel(sigma: float) -> "np.ndarray":
    """The 1-D kernel of ``cv2.GaussianBlur(float32 image, (0, 0), sigma)``: ``2 round(4 sigma) + 1``
    taps (OpenCV's size for float images, ``round(8 sigma + 1) | 1``), normalised to sum 1."""
    size = int(np.floor(sigma * 8 + 1 + 0.5)) | 1
    x = np.arange(size) - (size - 1) / 2
    k = np.exp(-(x**2) / (2 * sigma**2))
    return k / k.sum()


GAUSSIAN_LEVELS = 1 << 14
"""Fixed-point steps per unit of :func:`gaussian_blur` (its input is in [0, 1])."""
_WEIGHT_LEVELS = 1 << 16
"""The kernel weights in fixed point sum to this (values of 2^14 levels times weights of 2^16
stay below 2^31 in int32)."""


def _integer_weights(kernel: "np.ndarray", total: int) -> "np.ndarray":
    """A symmetric ``kernel`` (summing to 1) as symmetric integers summing to exactly ``total``:
    rounded down, then the missing units handed out by largest remainder (a mirror pair of
    taps takes two, the centre tap one)."""
    c = len(kernel) // 2
    scaled = kernel * total
    w = np.floor(scaled).astype(np.int64)
    short = int(total - w.sum())
    for i in np.argsort(-(scaled - w)[: c + 1], kind="stable"):
        need = 1 if i == c else 2
        if need <= short:
            w[i] += 1
            w[len(w) - 1 - i] += i != c
            short -= need
    w[c] += short  # an odd unit the centre did not take above
    return w


def gaussian_blur(image: Float[ArrayLike, "H W"], sigma: float) -> Float[Array, "H W"]:
    """Gaussian smoothing of an image in [0, 1] as ``cv2.GaussianBlur(image, (0, 0), sigma)``
    for a float32 image: separable, ``BORDER_REFLECT_101``, to within ``1 / GAUSSIAN_LEVELS``.

    Computed in fixed point (values in ``1 / 2^14``, weights in ``1 / 2^16``, int32): integer sums
    are exact in any order, so the result is the same bits single, vmapped, scanned or fused
    differently (in float32 one FMA more or less changed the last bit).

    Args:
        image: single-channel image with values in [0, 1] (clipped), larger than the kernel's
            half-width in both axes.
        sigma: standard deviation in pixels (static, > 0).

    Returns:
        The smoothed image (float32, in [0, 1]).
    """
    x = jnp.asarray(image, jnp.float32)
    _check_2d(x, "image")
    if not (isinstance(sigma, (int, float)) and not isinstance(sigma, bool) and sigma > 0):
        raise ValueError(f"sigma must be a positive number (pixels); got {sigma!r}")
    k = gaussian_kernel(float(sigma))
    r = len(k) // 2
    if min(x.shape) <= r:
        raise ValueError(f"image {x.shape} is too small for a Gaussian of sigma {sigma} ({len(k)} taps)")
    w = _integer_weights(k, _WEIGHT_LEVELS)
    q = jnp.round(jnp.clip(x, 0.0, 1.0) * GAUSSIAN_LEVELS).astype(jnp.int32)
    for axis in (0, 1):
        n = q.shape[axis]
        pad = [(0, 0), (0, 0)]
        pad[axis] = (r, r)
        p = jnp.pad(q, pad, mode="reflect")  # NumPy's "reflect" is BORDER_REFLECT_101
        tap = lambda i: lax.slice_in_dim(p, i, i + n, axis=axis)  # noqa: E731
        # the kernel is symmetric: one product per pair of taps (exact in integers; 1.7 -> 1.5 ms
        # for a 640x480 stereo pair at sigma 2.5)
        acc = int(w[r]) * tap(r)
        for i in range(r):
            if w[i]:
                acc = acc + int(w[i]) * (tap(i) + tap(2 * r - i))
        # the weights sum to 2^16 and acc >= 0: a truncating division by a power of two, which
        # XLA:CPU emits as one fused shift. A floor division by another total became three
        # loops (quotient, remainder, sign fix-up), each summing the taps again: the pipeline
        # of a 640x480 stereo pair took 4.3-4.6 ms with it and 3.2 ms with this
        q = lax.div(acc + _WEIGHT_LEVELS // 2, jnp.int32(_WEIGHT_LEVELS))  # acc <= 2^30: no overflow
    return q.astype(jnp.float32) * (1.0 / GAUSSIAN_LEVELS)


def integral_image(
    mask: Bool[ArrayLike, "H W"] | Num[ArrayLike, "H W"], dtype=jnp.int32
) -> Num[Array, "H+1 W+1"]:
    """Summed-area table with a zero first row and column, as ``cv2.integral``.

    ``S[y, x] = sum(mask[:y, :x])``, shape ``(H + 1, W + 1)``; the sum over the box of rows
    ``y0..y1-1`` and columns ``x0..x1-1`` is ``S[y1, x1] - S[y0, x1] - S[y1, x0] + S[y0, x0]``.

    Args:
        mask: single-channel image.
        dtype: accumulation dtype; the default int32 is exact for sums below 2^31 (a 0/1 mask, or
            a mask times pixel coordinates, of any camera image).

    Returns:
        The table.
    """
    x = jnp.asarray(mask)
    _check_2d(x, "mask")
    s = jnp.cumsum(jnp.cumsum(x.astype(dtype), axis=0), axis=1)
    return jnp.pad(s, ((1, 0), (1, 0)))
