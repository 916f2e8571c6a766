"""Pinhole camera with OpenCV's lens distortion model.

Model (OpenCV ``projectPoints``, rational variant with 8 coefficients). A world point ``X_w`` goes
to the camera frame by ``X_c = R_cam_from_world @ X_w + t_cam_from_world`` (the same convention as
OpenCV's ``rvec``/``tvec``), then

    x' = X_c / Z_c,  y' = Y_c / Z_c,  r^2 = x'^2 + y'^2,
    x'' = x' (1 + k1 r^2 + k2 r^4 + k3 r^6) / (1 + k4 r^2 + k5 r^4 + k6 r^6)
          + 2 p1 x' y' + p2 (r^2 + 2 x'^2),
    y'' = y' (1 + k1 r^2 + k2 r^4 + k3 r^6) / (1 + k4 r^2 + k5 r^4 + k6 r^6)
          + p1 (r^2 + 2 y'^2) + 2 p2 x' y',
    u = fx x'' + cx,  v = fy y'' + cy.

Coefficients are ordered as OpenCV orders them: ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``. Pixel
coordinates follow OpenCV: ``(0, 0)`` is the centre of the top-left pixel, ``u`` grows to the right
and ``v`` downwards, so the image covers ``[-0.5, width - 0.5) x [-0.5, height - 0.5)``.
"""

import functools
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from kinematics import safe_norm


SUPPORTED_NUM_DISTORTION = (0, 4, 5, 8)
"""Distortion vector lengths accepted (none, OpenCV's 4, 5 and 8 coefficient models)."""

_TINY_DEPTH = 1e-12


def _is_traced(x) -> bool:
    return isinstance(x, jax.core.Tracer)


def _float_dtype():
    return jnp.result_type(float)


class Camera(eqx.Module):
    """A calibrated pinhole camera with OpenCV distortion and a pose in the world frame.

    The pose is stored **world to camera**: ``X_cam = R_cam_from_world @ X_world +
    t_cam_from_world``, exactly OpenCV's ``rvec``/``tvec`` (``R_cam_from_world = Rodrigues(rvec)``).
    The camera centre in world coordinates is ``-R_cam_from_world.T @ t_cam_from_world``
    (:func:`camera_center`).

    Build it with ``Camera(K, distortion, width=..., height=...)``; ``K`` is a 3x3 OpenCV camera
    matrix (zero skew) or the vector ``(fx, fy, cx, cy)``. The pose defaults to the identity. A
    stack of cameras with the same image size and distortion length is a valid pytree for
    ``jax.vmap``.
    """

    intrinsics: Float[Array, "4"]
    """``(fx, fy, cx, cy)`` in pixels."""
    distortion: Float[Array, " D"]
    """OpenCV coefficients ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``, D in {0, 4, 5, 8}."""
    R_cam_from_world: Float[Array, "3 3"]
    """Rotation of the world-to-camera transform."""
    t_cam_from_world: Float[Array, "3"]
    """Translation of the world-to-camera transform (metres)."""
    width: int = eqx.field(static=True)
    """Image width in pixels."""
    height: int = eqx.field(static=True)
    """Image height in pixels."""

    def __init__(
        self,
        K: Float[ArrayLike, "3 3"] | Float[ArrayLike, "4"],
        distortion: Float[ArrayLike, " D"] | None = None,
        *,
        width: int,
        height: int,
        R_cam_from_world: Float[ArrayLike, "3 3"] | None = None,
        t_cam_from_world: Float[ArrayLike, "3"] | None = None,
    ):
        dtype = _float_dtype()
        K_arr = jnp.asarray(K, dtype=dtype)
        if K_arr.shape == (3, 3):
            if not _is_traced(K):
                k = np.asarray(K, dtype=np.float64)
                if k[0, 1] != 0.0 or k[1, 0] != 0.0 or np.any(k[2] != np.array([0.0, 0.0, 1.0])):
                    raise ValueError(
                        "K must have the OpenCV form [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] "
                        f"(zero skew); got {k.tolist()}"
                    )
            intr = jnp.stack([K_arr[0, 0], K_arr[1, 1], K_arr[0, 2], K_arr[1, 2]])
        elif K_arr.shape == (4,):
            intr = K_arr
        else:
            raise ValueError(
                f"K must have shape (3, 3) or (4,) = (fx, fy, cx, cy); got {K_arr.shape}"
            )
        if not _is_traced(K) and not np.all(np.asarray(intr)[:2] > 0):
            raise ValueError(f"focal lengths fx, fy must be positive; got {np.asarray(intr)[:2]}")

        if distortion is None:
            dist = jnp.zeros((0,), dtype=dtype)
        else:
            dist = jnp.asarray(distortion, dtype=dtype)
            if dist.ndim == 2 and 1 in dist.shape:
                dist = dist.reshape(-1)
            if dist.ndim != 1 or dist.shape[0] not in SUPPORTED_NUM_DISTORTION:
                raise ValueError(
                    "distortion must hold 0, 4, 5 or 8 OpenCV coefficients "
                    f"(k1, k2, p1, p2[, k3[, k4, k5, k6]]); got shape {jnp.shape(distortion)}"
                )

        R = (
            jnp.eye(3, dtype=dtype)
            if R_cam_from_world is None
            else jnp.asarray(R_cam_from_world, dtype)
        )
        if R.shape != (3, 3):
            raise ValueError(f"R_cam_from_world must have shape (3, 3); got {R.shape}")
        if not _is_traced(R_cam_from_world) and R_cam_from_world is not None:
            r = np.asarray(R_cam_from_world, dtype=np.float64)
            err = np.max(np.abs(r.T @ r - np.eye(3)))
            if not (err < 1e-6 and np.linalg.det(r) > 0):
                raise ValueError(
                    f"R_cam_from_world must be a rotation matrix (|R^T R - I| = {err:.3g}, "
                    f"det = {np.linalg.det(r):.6g})"
                )
        t = (
            jnp.zeros(3, dtype=dtype)
            if t_cam_from_world is None
            else jnp.asarray(t_cam_from_world, dtype)
        )
        if t.shape == (3, 1):
            t = t.reshape(3)
        if t.shape != (3,):
            raise ValueError(f"t_cam_from_world must have shape (3,) or (3, 1); got {t.shape}")

        for name, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or int(value) != value or int(value) <= 0:
                raise ValueError(
                    f"{name} must be a positive integer number of pixels; got {value!r}"
                )

        self.intrinsics = intr
        self.distortion = dist
        self.R_cam_from_world = R
        self.t_cam_from_world = t
        self.width = int(width)
        self.height = int(height)

    @property
    def K(self) -> Float[Array, "3 3"]:
        """The 3x3 OpenCV camera matrix."""
        fx, fy, cx, cy = (
            self.intrinsics[0],
            self.intrinsics[1],
            self.intrinsics[2],
            self.intrinsics[3],
        )
        zero = jnp.zeros_like(fx)
        one = jnp.ones_like(fx)
        return jnp.stack(
            [jnp.stack([fx, zero, cx]), jnp.stack([zero, fy, cy]), jnp.stack([zero, zero, one])]
        )

    @property
    def image_size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels, as OpenCV's ``imageSize``."""
        return (self.width, self.height)

    @property
    def num_distortion(self) -> int:
        """Number of distortion coefficients (0, 4, 5 or 8)."""
        return int(self.distortion.shape[-1])


class Projection(NamedTuple):
    """Result of :func:`project`."""

    pixels: Float[Array, "*batch 2"]
    """Distorted pixel coordinates ``(u, v)``. Finite for every input; for points behind the camera
    they are what OpenCV returns (the point mirrored through the centre), for points in the camera's
    plane ``Z = 0`` they are large but finite."""
    depth: Float[Array, " *batch"]
    """``Z`` in the camera frame (metres)."""
    in_front: Bool[Array, " *batch"]
    """``depth > 0``: the point is in front of the camera."""
    in_image: Bool[Array, " *batch"]
    """In front and inside ``[-0.5, width - 0.5) x [-0.5, height - 0.5)``. (Strong barrel
    distortion can fold points from far outside the field of view back into the image; this flag
    does not detect that.)"""


class Ray(NamedTuple):
    """A ray ``origin + s * direction`` (``s >= 0``) in the world frame."""

    origin: Float[Array, "*batch 3"]
    """The camera centre in world coordinates."""
    direction: Float[Array, "*batch 3"]
    """Unit direction in world coordinates."""


def _check_last(x: Array, n: int, name: str) -> None:
    if x.ndim < 1 or x.shape[-1] != n:
        raise ValueError(f"{name} must have shape (..., {n}); got {x.shape}")


def _padded_distortion(distortion: Float[Array, " D"]) -> Float[Array, "8"]:
    d = distortion.shape[-1]
    if d not in SUPPORTED_NUM_DISTORTION:
        raise ValueError(f"distortion must hold 0, 4, 5 or 8 coefficients; got {d}")
    return jnp.concatenate([distortion, jnp.zeros(8 - d, dtype=distortion.dtype)])


def distort(
    distortion: Float[ArrayLike, " D"], xy: Float[ArrayLike, "*batch 2"]
) -> Float[Array, "*batch 2"]:
    """Apply OpenCV's distortion to ideal normalized coordinates ``(x', y') -> (x'', y'')``.

    Args:
        distortion: ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])`` (0, 4, 5 or 8 values).
        xy: ideal normalized image coordinates ``(X/Z, Y/Z)``.

    Returns:
        Distorted normalized coordinates (module docstring, OpenCV's ``projectPoints`` equations).
    """
    distortion = jnp.asarray(distortion)
    xy = jnp.asarray(xy)
    _check_last(xy, 2, "xy")
    return _distort_with_jacobian(distortion, xy)[0]


def _radial_terms(k: Array, r2: Array) -> tuple[Array, Array]:
    """Numerator and denominator of the rational radial factor (denominator guarded at 0)."""
    num = 1.0 + r2 * (k[0] + r2 * (k[1] + r2 * k[4]))
    den = 1.0 + r2 * (k[5] + r2 * (k[6] + r2 * k[7]))
    return num, jnp.where(den == 0.0, jnp.finfo(den.dtype).tiny, den)


def _distort_k(k: Array, x: Array, y: Array) -> tuple[Array, Array]:
    """OpenCV distortion of ``(x, y)`` with padded coefficients ``k`` (8,)."""
    r2 = x * x + y * y
    num, den = _radial_terms(k, r2)
    radial = num / den
    xd = x * radial + 2.0 * k[2] * x * y + k[3] * (r2 + 2.0 * x * x)
    yd = y * radial + k[2] * (r2 + 2.0 * y * y) + 2.0 * k[3] * x * y
    return xd, yd


def _distort_jac_k(k: Array, x: Array, y: Array):
    """Distorted ``(xd, yd)`` and the symmetric Jacobian entries ``(dxx, dxy, dyy)``."""
    p1, p2 = k[2], k[3]
    r2 = x * x + y * y
    num, den = _radial_terms(k, r2)
    radial = num / den
    dnum = k[0] + r2 * (2.0 * k[1] + 3.0 * k[4] * r2)
    dden = k[5] + r2 * (2.0 * k[6] + 3.0 * k[7] * r2)
    dradial = (dnum * den - num * dden) / (den * den)  # d radial / d r^2
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    dxx = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
    dxy = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
    dyy = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
    return xd, yd, dxx, dxy, dyy


def _distort_with_jacobian(distortion: Array, xy: Array) -> tuple[Array, Array]:
    """Distorted coordinates and their 2x2 Jacobian w.r.t. the ideal coordinates (closed form)."""
    x, y = xy[..., 0], xy[..., 1]
    if distortion.shape[-1] == 0:
        one, zero = jnp.ones_like(x), jnp.zeros_like(x)
        jac = jnp.stack([jnp.stack([one, zero], -1), jnp.stack([zero, one], -1)], -2)
        return xy, jac
    xd, yd, dxx, dxy, dyy = _distort_jac_k(_padded_distortion(distortion), x, y)
    jac = jnp.stack([jnp.stack([dxx, dxy], -1), jnp.stack([dxy, dyy], -1)], -2)
    return jnp.stack([xd, yd], -1), jac


def _fixed_point_step(_, carry):
    """One step of cv::undistortPoints' iteration (module level: traced once, cached)."""
    k, x0, y0, x, y, ok = carry
    r2 = x * x + y * y
    num, den = _radial_terms(k, r2)
    num = jnp.where(num == 0.0, jnp.finfo(num.dtype).tiny, num)
    icdist = den / num
    delta_x = 2.0 * k[2] * x * y + k[3] * (r2 + 2.0 * x * x)
    delta_y = k[2] * (r2 + 2.0 * y * y) + 2.0 * k[3] * x * y
    ok = ok & (icdist >= 0.0)
    x = jnp.where(ok, (x0 - delta_x) * icdist, x0)
    y = jnp.where(ok, (y0 - delta_y) * icdist, y0)
    return k, x0, y0, x, y, ok


def _newton_step(_, carry):
    """Safeguarded Newton step on distort(x) = x_d with the closed-form 2x2 Jacobian."""
    k, x0, y0, x, y = carry
    xd, yd, a, b, d = _distort_jac_k(k, x, y)
    rx, ry = xd - x0, yd - y0
    det = a * d - b * b
    good = jnp.abs(det) > 1e-12
    det = jnp.where(good, det, 1.0)
    xc = x - (d * rx - b * ry) / det
    yc = y - (a * ry - b * rx) / det
    xn, yn = _distort_k(k, xc, yc)
    better = good & ((xn - x0) ** 2 + (yn - y0) ** 2 <= rx * rx + ry * ry)
    return k, x0, y0, jnp.where(better, xc, x), jnp.where(better, yc, y)


def undistort_normalized(
    distortion: Float[ArrayLike, " D"],
    xy_distorted: Float[ArrayLike, "*batch 2"],
    *,
    iterations: int = 5,
    newton_steps: int = 4,
) -> Float[Array, "*batch 2"]:
    """Invert :func:`distort`: distorted normalized coordinates -> ideal normalized coordinates.

    First ``iterations`` steps of OpenCV's fixed-point iteration (``cv::undistortPoints``:
    ``x <- (x_d - delta_tangential(x)) / radial(x)``, reset to ``x_d`` and stop if the radial factor
    turns negative), then ``newton_steps`` safeguarded Newton steps on ``distort(x) = x_d`` with the
    closed-form 2x2 Jacobian (a step is kept only if it does not increase the residual). With
    ``iterations=5, newton_steps=0`` this is exactly ``cv2.undistortPoints`` with its default
    criteria; the Newton steps make the result exact to rounding wherever the model is invertible.
    The fixed number of steps keeps it jittable and vmappable; derivatives (forward and reverse,
    w.r.t. the points and the coefficients) come from the implicit function theorem on
    ``distort(x) = x_d``, i.e. they are those of the exact inverse.

    Args:
        distortion: ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``.
        xy_distorted: distorted normalized coordinates ``((u - cx) / fx, (v - cy) / fy)``.
        iterations: fixed-point iterations (static).
        newton_steps: Newton refinement steps (static).

    Returns:
        Ideal normalized coordinates ``(X/Z, Y/Z)``.
    """
    distortion = jnp.asarray(distortion)
    xy_d = jnp.asarray(xy_distorted)
    _check_last(xy_d, 2, "xy_distorted")
    if distortion.shape[-1] == 0:
        return xy_d
    k = _padded_distortion(distortion).astype(xy_d.dtype)
    return _undistort_k(k, xy_d, iterations, newton_steps)


@functools.partial(jax.custom_jvp, nondiff_argnums=(2, 3))
def _undistort_k(k: Array, xy_d: Array, iterations: int, newton_steps: int) -> Array:
    x0, y0 = xy_d[..., 0], xy_d[..., 1]
    carry = (k, x0, y0, x0, y0, jnp.ones(x0.shape, dtype=bool))
    _, _, _, x, y, _ = jax.lax.fori_loop(0, iterations, _fixed_point_step, carry)
    _, _, _, x, y = jax.lax.fori_loop(0, newton_steps, _newton_step, (k, x0, y0, x, y))
    return jnp.stack([x, y], -1)


@_undistort_k.defjvp
def _undistort_k_jvp(iterations, newton_steps, primals, tangents):
    # Implicit function theorem on distort(k, x) = x_d: J_x dx = dx_d - (d distort / dk) dk, with
    # the closed-form 2x2 J_x. The derivative is that of the exact inverse (not of the unrolled
    # iterations), so it is exact wherever the solve converged.
    k, xy_d = primals
    dk, dxy_d = tangents
    xy = _undistort_k(k, xy_d, iterations, newton_steps)
    x, y = xy[..., 0], xy[..., 1]
    _, (dxd_k, dyd_k) = jax.jvp(lambda kk: _distort_k(kk, x, y), (k,), (dk,))
    _, _, a, b, d = _distort_jac_k(k, x, y)
    det = a * d - b * b
    det = jnp.where(jnp.abs(det) > 1e-12, det, 1.0)
    rx = dxy_d[..., 0] - dxd_k
    ry = dxy_d[..., 1] - dyd_k
    return xy, jnp.stack([(d * rx - b * ry) / det, (a * ry - b * rx) / det], -1)


def _rotate(R: Array, points: Array, *, transpose: bool = False) -> Array:
    """``R @ p`` (``R^T @ p``) for every point, as multiply-adds. XLA:CPU lowers a batched 3x3
    ``einsum`` to a matrix product, which cannot fuse with the code that made the points or
    uses the result (measured: :func:`project` of 640k points 9.8 ms that way, 2.0 ms this)."""
    R = R.T if transpose else R
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    return jnp.stack([R[i, 0] * x + R[i, 1] * y + R[i, 2] * z for i in range(3)], axis=-1)


def world_to_camera(
    camera: Camera, points: Float[ArrayLike, "*batch 3"]
) -> Float[Array, "*batch 3"]:
    """``R_cam_from_world @ X + t_cam_from_world`` for world points ``X``."""
    points = _as_float(camera, points)
    _check_last(points, 3, "points")
    rotated = _rotate(camera.R_cam_from_world, points)
    return rotated + jnp.broadcast_to(camera.t_cam_from_world, rotated.shape)


def camera_to_world(
    camera: Camera, points: Float[ArrayLike, "*batch 3"]
) -> Float[Array, "*batch 3"]:
    """Inverse of :func:`world_to_camera`: ``R^T (X_cam - t)``."""
    points = _as_float(camera, points)
    _check_last(points, 3, "points")
    shifted = points - jnp.broadcast_to(camera.t_cam_from_world, points.shape)
    return _rotate(camera.R_cam_from_world, shifted, transpose=True)


def camera_center(camera: Camera) -> Float[Array, "3"]:
    """Optical centre in world coordinates, ``-R^T t``."""
    return -camera.R_cam_from_world.T @ camera.t_cam_from_world


def projection_matrix(camera: Camera) -> Float[Array, "3 4"]:
    """The 3x4 matrix ``K [R | t]`` of the distortion-free model (for ``triangulatePoints``)."""
    Rt = jnp.concatenate([camera.R_cam_from_world, camera.t_cam_from_world[:, None]], axis=1)
    return camera.K @ Rt


def _as_float(camera: Camera, x: ArrayLike) -> Array:
    """Input coordinates in the camera's float dtype (explicit, for strict dtype promotion)."""
    return jnp.asarray(x, dtype=camera.intrinsics.dtype)


def _normalized_to_pixels(camera: Camera, xy: Array) -> Array:
    f = jnp.broadcast_to(camera.intrinsics[:2], xy.shape)
    c = jnp.broadcast_to(camera.intrinsics[2:], xy.shape)
    return xy * f + c


def _pixels_to_normalized(camera: Camera, uv: Array) -> Array:
    # times the reciprocal, not a division: XLA rewrites a division by a broadcast value into this
    # product in some programs and not in others (measured: the sharded and the one-device batch
    # programs then differed in the last bit here, which the particle filters amplify to mm)
    inv_f = jnp.broadcast_to(1.0 / camera.intrinsics[:2], uv.shape)
    c = jnp.broadcast_to(camera.intrinsics[2:], uv.shape)
    return (uv - c) * inv_f


def project(camera: Camera, points: Float[ArrayLike, "*batch 3"]) -> Projection:
    """Project world points to distorted pixel coordinates (OpenCV's ``projectPoints``).

    Args:
        camera: the camera.
        points: world points, any leading batch shape.

    Returns:
        :class:`Projection` with ``pixels`` (``*batch 2``), ``depth``, ``in_front`` and
        ``in_image``. Pixels and their gradients are finite for every input (the division by ``Z``
        is guarded at ``|Z| < 1e-12``).
    """
    points = _as_float(camera, points)
    _check_last(points, 3, "points")
    pc = world_to_camera(camera, points)
    z = pc[..., 2]
    small = jnp.abs(z) < _TINY_DEPTH
    z_safe = jnp.where(small, _TINY_DEPTH, z)
    xy = pc[..., :2] / z_safe[..., None]
    xy_d = _distort_with_jacobian(camera.distortion, xy)[0]
    uv = _normalized_to_pixels(camera, xy_d)
    in_front = z > 0.0
    u, v = uv[..., 0], uv[..., 1]
    in_image = (
        in_front & (u >= -0.5) & (u < camera.width - 0.5) & (v >= -0.5) & (v < camera.height - 0.5)
    )
    return Projection(pixels=uv, depth=z, in_front=in_front, in_image=in_image)


def project_jacobian(
    camera: Camera, points: Float[ArrayLike, "*batch 3"]
) -> Float[Array, "*batch 2 3"]:
    """Jacobian ``d(u, v) / d(X_world)`` of :func:`project` (forward-mode AD, exact to rounding).

    Args:
        camera: the camera.
        points: world points, any leading batch shape.

    Returns:
        ``(*batch, 2, 3)`` Jacobians.
    """
    points = _as_float(camera, points)
    _check_last(points, 3, "points")
    one = jax.jacfwd(lambda p: project(camera, p).pixels)
    return jnp.vectorize(one, signature="(3)->(2,3)")(points)


def pixels_to_normalized(
    camera: Camera,
    pixels: Float[ArrayLike, "*batch 2"],
    *,
    iterations: int = 5,
    newton_steps: int = 4,
) -> Float[Array, "*batch 2"]:
    """Observed pixels -> ideal normalized coordinates ``(X/Z, Y/Z)``.

    ``cv2.undistortPoints(pixels, K, D)`` (no ``R``, no ``P``); see :func:`undistort_normalized`.
    """
    pixels = _as_float(camera, pixels)
    _check_last(pixels, 2, "pixels")
    xy_d = _pixels_to_normalized(camera, pixels)
    return undistort_normalized(
        camera.distortion, xy_d, iterations=iterations, newton_steps=newton_steps
    )


def undistort_points(
    camera: Camera,
    pixels: Float[ArrayLike, "*batch 2"],
    *,
    iterations: int = 5,
    newton_steps: int = 4,
) -> Float[Array, "*batch 2"]:
    """Observed (distorted) pixels -> ideal pixels of the same camera without distortion.

    ``cv2.undistortPoints(pixels, K, D, P=K)``. With ``newton_steps=0`` it is OpenCV's iteration
    with its default 5 steps; with the default Newton refinement it inverts :func:`project` to
    rounding.

    Args:
        camera: the camera.
        pixels: observed pixel coordinates.
        iterations: fixed-point iterations (static).
        newton_steps: Newton refinement steps (static).

    Returns:
        Undistorted pixel coordinates ``K (x', y', 1)``.
    """
    xy = pixels_to_normalized(camera, pixels, iterations=iterations, newton_steps=newton_steps)
    return _normalized_to_pixels(camera, xy)


def backproject(
    camera: Camera,
    pixels: Float[ArrayLike, "*batch 2"],
    *,
    iterations: int = 5,
    newton_steps: int = 4,
) -> Ray:
    """Rays through observed pixels, in the world frame.

    Args:
        camera: the camera.
        pixels: observed (distorted) pixel coordinates.
        iterations: fixed-point undistortion iterations (static).
        newton_steps: Newton undistortion steps (static).

    Returns:
        :class:`Ray` with the camera centre as origin and unit directions ``R^T (x', y', 1) / |.|``.
    """
    xy = pixels_to_normalized(camera, pixels, iterations=iterations, newton_steps=newton_steps)
    d_cam = jnp.concatenate([xy, jnp.ones_like(xy[..., :1])], -1)
    d_cam = d_cam / safe_norm(d_cam, keepdims=True)
    direction = _rotate(camera.R_cam_from_world, d_cam, transpose=True)
    origin = jnp.broadcast_to(camera_center(camera), direction.shape)
    return Ray(origin=origin, direction=direction)


def unproject(
    camera: Camera,
    pixels: Float[ArrayLike, "*batch 2"],
    depth: Float[ArrayLike, " *batch"],
    *,
    iterations: int = 5,
    newton_steps: int = 4,
) -> Float[Array, "*batch 3"]:
    """World points seen at ``pixels`` with camera-frame depth ``Z = depth`` (inverse of project).

    Args:
        camera: the camera.
        pixels: observed (distorted) pixel coordinates.
        depth: ``Z`` in the camera frame (metres), broadcast against ``pixels[..., 0]``.
        iterations: fixed-point undistortion iterations (static).
        newton_steps: Newton undistortion steps (static).

    Returns:
        World points ``R^T (Z (x', y', 1) - t)``.
    """
    xy = pixels_to_normalized(camera, pixels, iterations=iterations, newton_steps=newton_steps)
    depth = jnp.asarray(depth, dtype=xy.dtype)
    depth = jnp.broadcast_to(depth, xy.shape[:-1])
    pc = jnp.concatenate([xy, jnp.ones_like(xy[..., :1])], -1) * depth[..., None]
    return camera_to_world(camera, pc)
