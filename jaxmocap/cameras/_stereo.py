"""Stereo rig: two cameras, left camera as the reference, and triangulation.

Extrinsics follow OpenCV's ``stereoCalibrate``: ``x_right = R @ x_left + T`` for a point given in
the left and the right camera frame, with ``T`` in metres. A rig read from a calibration file (or
built by :meth:`StereoRig.from_extrinsics`) has the left camera at the identity pose, so its world
frame *is* the left camera frame and triangulated points come out in left-camera coordinates. A
head-mounted rig can be placed in the robot base frame with :func:`stereo_rig_with_pose` (both
cameras move together), or built from two independently posed cameras (eyes with independent pan),
in which case points come out in the common world frame of the two cameras.
"""

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from kinematics import elementary_rotation

from ._pinhole import (
    Camera,
    backproject,
    camera_center,
    pixels_to_normalized,
    project,
)


class StereoRig(eqx.Module):
    """Two calibrated cameras; the left one is the rig's reference.

    Both cameras carry their own world-to-camera pose. For a rig built from calibration data the
    left camera is at the identity, i.e. world = left camera frame (OpenCV convention, x right, y
    down, z forward). :func:`stereo_extrinsics` returns the OpenCV ``(R, T)`` of the pair.
    """

    left: Camera
    """Left (reference) camera."""
    right: Camera
    """Right camera."""

    @classmethod
    def from_extrinsics(
        cls,
        K1: Float[ArrayLike, "3 3"],
        D1: Float[ArrayLike, " D"] | None,
        K2: Float[ArrayLike, "3 3"],
        D2: Float[ArrayLike, " D"] | None,
        R: Float[ArrayLike, "3 3"],
        T: Float[ArrayLike, "3"],
        *,
        width: int,
        height: int,
    ) -> "StereoRig":
        """Rig from OpenCV ``stereoCalibrate`` outputs; the left camera is placed at the identity.

        Args:
            K1: left camera matrix.
            D1: left distortion (0, 4, 5 or 8 coefficients).
            K2: right camera matrix.
            D2: right distortion.
            R: rotation left -> right, ``x_right = R x_left + T``.
            T: translation left -> right in metres (shape (3,) or (3, 1)).
            width: image width in pixels (both cameras).
            height: image height in pixels (both cameras).

        Returns:
            The rig.
        """
        left = Camera(K1, D1, width=width, height=height)
        right = Camera(K2, D2, width=width, height=height, R_cam_from_world=R, t_cam_from_world=T)
        return cls(left=left, right=right)


def stereo_extrinsics(rig: StereoRig) -> tuple[Float[Array, "3 3"], Float[Array, "3"]]:
    """OpenCV stereo extrinsics ``(R, T)`` with ``x_right = R x_left + T`` (T in metres)."""
    Rl, tl = rig.left.R_cam_from_world, rig.left.t_cam_from_world
    Rr, tr = rig.right.R_cam_from_world, rig.right.t_cam_from_world
    R = Rr @ Rl.T
    return R, tr - R @ tl


def baseline(rig: StereoRig) -> Float[Array, ""]:
    """Distance between the two optical centres (metres)."""
    d = camera_center(rig.right) - camera_center(rig.left)
    return jnp.sqrt(jnp.sum(d * d))


def stereo_rig_with_pose(
    rig: StereoRig,
    R_left_from_world: Float[ArrayLike, "3 3"],
    t_left_from_world: Float[ArrayLike, "3"],
) -> StereoRig:
    """Move the rig rigidly so that the left camera has the given world-to-camera pose.

    The relative pose ``(R, T)`` of the pair is kept. Use it to put a head-mounted rig into the
    robot base frame: ``R_left_from_world, t_left_from_world`` is the inverse of the left camera's
    forward-kinematics frame.
    """
    Rl = jnp.asarray(R_left_from_world, dtype=rig.left.R_cam_from_world.dtype)
    tl = jnp.asarray(t_left_from_world, dtype=rig.left.t_cam_from_world.dtype)
    if Rl.shape != (3, 3) or tl.shape != (3,):
        raise ValueError(
            f"need R_left_from_world (3, 3) and t_left_from_world (3,); got {Rl.shape}, {tl.shape}"
        )
    R, T = stereo_extrinsics(rig)
    left = eqx.tree_at(lambda c: (c.R_cam_from_world, c.t_cam_from_world), rig.left, (Rl, tl))
    right = eqx.tree_at(
        lambda c: (c.R_cam_from_world, c.t_cam_from_world), rig.right, (R @ Rl, R @ tl + T)
    )
    return StereoRig(left=left, right=right)


def armar_head_rig(
    *,
    width: int = 640,
    height: int = 480,
    baseline: float = 0.09,
    horizontal_fov: float = math.radians(60.0),
    vergence: float = 0.0,
    distortion: Float[ArrayLike, " D"] | None = None,
) -> StereoRig:
    """A default stereo head like ARMAR-III's wide-angle eye cameras.

    Both cameras have ``fx = fy = (width / 2) / tan(horizontal_fov / 2)`` and the principal point at
    the image centre ``((width - 1) / 2, (height - 1) / 2)`` (OpenCV's pixel-centre convention). In
    a head frame (OpenCV axes) midway between the eyes, the optical centres sit at
    ``-/+ baseline / 2`` on x and each camera turns inwards about its y axis by ``vergence / 2``,
    so the optical axes meet at ``(baseline / 2) / tan(vergence / 2)`` in front of the head. The
    rig is expressed with the left camera as reference (left pose = identity). (The Simox ARMAR-III
    model in ``shared/data`` puts the eyes 2 x 46.5 mm apart; the default here is the 90 mm of the
    project brief.)

    Args:
        width: image width in pixels.
        height: image height in pixels.
        baseline: distance between the optical centres (metres).
        horizontal_fov: horizontal field of view (radians) of the distortion-free model.
        vergence: total vergence angle (radians), 0 for parallel cameras.
        distortion: optional OpenCV coefficients shared by both cameras.

    Returns:
        The rig, ``x_right = R x_left + T``; for ``vergence = 0``, ``R = I`` and
        ``T = (-baseline, 0, 0)``.
    """
    if not (0.0 < horizontal_fov < math.pi):
        raise ValueError(f"horizontal_fov must be in (0, pi) radians; got {horizontal_fov}")
    if baseline <= 0.0:
        raise ValueError(f"baseline must be positive (metres); got {baseline}")
    f = (width / 2.0) / math.tan(horizontal_fov / 2.0)
    intr = jnp.array([f, f, (width - 1) / 2.0, (height - 1) / 2.0])
    # camera-to-head rotations: left camera yaws towards +x, right towards -x
    R_head_from_left = elementary_rotation(1, jnp.asarray(vergence / 2.0))
    R_head_from_right = elementary_rotation(1, jnp.asarray(-vergence / 2.0))
    c_left = jnp.array([-baseline / 2.0, 0.0, 0.0])
    c_right = jnp.array([baseline / 2.0, 0.0, 0.0])
    # right pose relative to the left camera frame
    R = R_head_from_right.T @ R_head_from_left
    T = R_head_from_right.T @ (c_left - c_right)
    left = Camera(intr, distortion, width=width, height=height)
    right = Camera(
        intr, distortion, width=width, height=height, R_cam_from_world=R, t_cam_from_world=T
    )
    return StereoRig(left=left, right=right)


def _check_pixels(x: Array, name: str) -> None:
    if x.ndim < 1 or x.shape[-1] != 2:
        raise ValueError(f"{name} must have shape (..., 2) pixel coordinates; got {x.shape}")


def _dlt_one(P1: Array, P2: Array, x1: Array, x2: Array) -> Array:
    A = jnp.stack(
        [
            x1[0] * P1[2] - P1[0],
            x1[1] * P1[2] - P1[1],
            x2[0] * P2[2] - P2[0],
            x2[1] * P2[2] - P2[1],
        ]
    )
    _, _, vt = jnp.linalg.svd(A, full_matrices=False)
    return vt[-1]


_MIN_W = 1e-15  # |w| of a unit homogeneous vector: points beyond ~1e15 units count as at infinity


def _dehomogenize(Xh: Array) -> Array:
    w = Xh[..., 3:]
    w = jnp.where(jnp.abs(w) < _MIN_W, jnp.where(w < 0, -_MIN_W, _MIN_W), w)
    return Xh[..., :3] / w


def triangulate_linear_homogeneous(
    P1: Float[ArrayLike, "3 4"],
    P2: Float[ArrayLike, "3 4"],
    x1: Float[ArrayLike, "*batch 2"],
    x2: Float[ArrayLike, "*batch 2"],
) -> Float[Array, "*batch 4"]:
    """Linear (DLT) triangulation in homogeneous form, as ``cv2.triangulatePoints``.

    For each pair, ``A = [x1 P1_3 - P1_1; y1 P1_3 - P1_2; x2 P2_3 - P2_1; y2 P2_3 - P2_2]`` and the
    result is the right singular vector of ``A`` for the smallest singular value (unit norm, sign as
    the SVD returns it; Hartley and Zisserman, Sec. 12.2).

    Args:
        P1: first 3x4 projection matrix.
        P2: second 3x4 projection matrix.
        x1: points in the first image (coordinates matching ``P1``).
        x2: points in the second image.

    Returns:
        Homogeneous 4-vectors (points at infinity have a last coordinate near 0).
    """
    P1 = jnp.asarray(P1)
    P2 = jnp.asarray(P2, dtype=P1.dtype)
    x1 = jnp.asarray(x1, dtype=P1.dtype)
    x2 = jnp.asarray(x2, dtype=P1.dtype)
    if P1.shape != (3, 4) or P2.shape != (3, 4):
        raise ValueError(f"P1 and P2 must have shape (3, 4); got {P1.shape} and {P2.shape}")
    _check_pixels(x1, "x1")
    _check_pixels(x2, "x2")
    fn = jnp.vectorize(lambda a, b: _dlt_one(P1, P2, a, b), signature="(2),(2)->(4)")
    return fn(x1, x2)


def triangulate_linear(
    P1: Float[ArrayLike, "3 4"],
    P2: Float[ArrayLike, "3 4"],
    x1: Float[ArrayLike, "*batch 2"],
    x2: Float[ArrayLike, "*batch 2"],
) -> Float[Array, "*batch 3"]:
    """Euclidean form of :func:`triangulate_linear_homogeneous`: ``cv2.triangulatePoints``, then
    division by the 4th coordinate of the unit 4-vector, guarded at ``|w| < 1e-15`` so that points
    at infinity (parallel rays) give large but finite values and gradients."""
    return _dehomogenize(triangulate_linear_homogeneous(P1, P2, x1, x2))


def _normalized_projection(camera: Camera) -> Array:
    return jnp.concatenate([camera.R_cam_from_world, camera.t_cam_from_world[:, None]], axis=1)


def triangulate(
    rig: StereoRig,
    pixels_left: Float[ArrayLike, "*batch 2"],
    pixels_right: Float[ArrayLike, "*batch 2"],
) -> Float[Array, "*batch 3"]:
    """Triangulate observed (distorted) pixel pairs with the linear DLT.

    The pixels are undistorted to ideal normalized coordinates (:func:`pixels_to_normalized`), then
    triangulated with the normalized projection matrices ``[R | t]`` of the two cameras (better
    conditioned than pixel units; identical without noise). Equals
    ``cv2.triangulatePoints([R_l|t_l], [R_r|t_r], undistortPoints(x_l), undistortPoints(x_r))``.

    Args:
        rig: the stereo rig.
        pixels_left: observed pixels in the left image.
        pixels_right: matching observed pixels in the right image.

    Returns:
        Points in the rig's world frame (the left camera frame for a calibrated rig).
    """
    xl = jnp.asarray(pixels_left, dtype=rig.left.intrinsics.dtype)
    xr = jnp.asarray(pixels_right, dtype=rig.right.intrinsics.dtype)
    _check_pixels(xl, "pixels_left")
    _check_pixels(xr, "pixels_right")
    nl = pixels_to_normalized(rig.left, xl)
    nr = pixels_to_normalized(rig.right, xr)
    P_left, P_right = _normalized_projection(rig.left), _normalized_projection(rig.right)
    return triangulate_linear(P_left, P_right, nl, nr)


def triangulate_midpoint(
    rig: StereoRig,
    pixels_left: Float[ArrayLike, "*batch 2"],
    pixels_right: Float[ArrayLike, "*batch 2"],
) -> Float[Array, "*batch 3"]:
    """Midpoint of the shortest segment between the two back-projected rays.

    With rays ``o1 + s d1`` and ``o2 + t d2``, ``n = d1 x d2`` and ``w = o2 - o1``:
    ``s = ((w x d2) . n) / |n|^2`` and ``t = ((w x d1) . n) / |n|^2`` (cross products rather than
    ``1 - (d1 . d2)^2``, which cancels for the nearly parallel rays of a short baseline). For
    parallel rays (``|n|^2 < 1e-30``) the denominator is guarded and the result stays finite.

    Args:
        rig: the stereo rig.
        pixels_left: observed pixels in the left image.
        pixels_right: matching observed pixels in the right image.

    Returns:
        Points in the rig's world frame.
    """
    xl = jnp.asarray(pixels_left, dtype=rig.left.intrinsics.dtype)
    xr = jnp.asarray(pixels_right, dtype=rig.right.intrinsics.dtype)
    _check_pixels(xl, "pixels_left")
    _check_pixels(xr, "pixels_right")
    r1 = backproject(rig.left, xl)
    r2 = backproject(rig.right, xr)
    w = r2.origin - r1.origin
    n = jnp.cross(r1.direction, r2.direction)
    den = jnp.sum(n * n, -1)
    den = jnp.where(den < 1e-30, 1e-30, den)
    s = jnp.sum(jnp.cross(w, r2.direction) * n, -1) / den
    t = jnp.sum(jnp.cross(w, r1.direction) * n, -1) / den
    p1 = r1.origin + s[..., None] * r1.direction
    p2 = r2.origin + t[..., None] * r2.direction
    return 0.5 * (p1 + p2)


def stereo_reprojection_residuals(
    rig: StereoRig,
    points: Float[ArrayLike, "*batch 3"],
    pixels_left: Float[ArrayLike, "*batch 2"],
    pixels_right: Float[ArrayLike, "*batch 2"],
) -> Float[Array, "*batch 4"]:
    """``(project_left(X) - x_left, project_right(X) - x_right)`` in pixels, with distortion."""
    pl = project(rig.left, points).pixels
    pr = project(rig.right, points).pixels
    return jnp.concatenate(
        [
            pl - jnp.asarray(pixels_left, dtype=rig.left.intrinsics.dtype),
            pr - jnp.asarray(pixels_right, dtype=rig.right.intrinsics.dtype),
        ],
        -1,
    )


def _residuals_one(rig: StereoRig, p: Array, a: Array, b: Array) -> Array:
    return stereo_reprojection_residuals(rig, p, a, b)


def _jacobian_and_residuals(rig: StereoRig, p: Array, a: Array, b: Array) -> tuple[Array, Array]:
    r_twice = lambda q: (_residuals_one(rig, q, a, b),) * 2
    return jax.jacfwd(r_twice, has_aux=True)(p)


def _gauss_newton_step(_, carry):
    """One damped Gauss-Newton step on the reprojection error; rejected if the error rises."""
    rig, a, b, p = carry
    J, r = _jacobian_and_residuals(rig, p, a, b)
    JtJ = J.T @ J
    JtJ = JtJ + 1e-12 * jnp.trace(JtJ) * jnp.eye(3, dtype=JtJ.dtype)
    cand = p - jnp.linalg.solve(JtJ, J.T @ r)
    r_new = _residuals_one(rig, cand, a, b)
    better = jnp.all(jnp.isfinite(cand)) & (jnp.sum(r_new * r_new) <= jnp.sum(r * r))
    return rig, a, b, jnp.where(better, cand, p)


def _gradient_one(p: Array, rig: StereoRig, a: Array, b: Array) -> Array:
    """Gradient ``J^T r`` of half the squared reprojection error."""
    J, r = _jacobian_and_residuals(rig, p, a, b)
    return J.T @ r


def _gradient_polish_step(_, carry):
    """Gauss-Newton step kept if it lowers |J^T r| (the gradient), not the cost.

    Near the optimum the cost is too flat along the depth direction (its change is below its
    rounding) for the cost test of :func:`_gauss_newton_step` to tell steps of ~1e-10 m apart;
    the gradient still can.
    """
    rig, a, b, p = carry
    J, r = _jacobian_and_residuals(rig, p, a, b)
    g = J.T @ r
    JtJ = J.T @ J
    cand = p - jnp.linalg.solve(JtJ + 1e-12 * jnp.trace(JtJ) * jnp.eye(3, dtype=JtJ.dtype), g)
    g_new = _gradient_one(cand, rig, a, b)
    better = jnp.all(jnp.isfinite(cand)) & (jnp.sum(g_new * g_new) <= jnp.sum(g * g))
    return rig, a, b, jnp.where(better, cand, p)


@functools.partial(jax.custom_jvp, nondiff_argnums=(4,))
def _refine_one(rig: StereoRig, X0: Array, a: Array, b: Array, steps: int) -> Array:
    X = jax.lax.fori_loop(0, steps, _gauss_newton_step, (rig, a, b, X0))[3]
    return jax.lax.fori_loop(0, 2, _gradient_polish_step, (rig, a, b, X))[3]


@_refine_one.defjvp
def _refine_one_jvp(steps, primals, tangents):
    # Implicit function theorem at the optimum, where g(X*, theta) = J^T r = 0:
    # dX* = -H^-1 (dg/dtheta . dtheta), H = dg/dX = J^T J + sum_i r_i d^2 r_i (exact Hessian).
    # The iterations themselves are not differentiated and the start point has no influence.
    rig, X0, a, b = primals
    d_rig, _, d_a, d_b = tangents
    X = _refine_one(rig, X0, a, b, steps)
    H = jax.jacfwd(_gradient_one)(X, rig, a, b)
    H = H + 1e-15 * jnp.abs(jnp.trace(H)) * jnp.eye(3, dtype=H.dtype)
    _, dg = jax.jvp(lambda r_, a_, b_: _gradient_one(X, r_, a_, b_), (rig, a, b), (d_rig, d_a, d_b))
    return X, -jnp.linalg.solve(H, dg)


def triangulate_refined(
    rig: StereoRig,
    pixels_left: Float[ArrayLike, "*batch 2"],
    pixels_right: Float[ArrayLike, "*batch 2"],
    *,
    steps: int = 5,
) -> Float[Array, "*batch 3"]:
    """Maximum-likelihood triangulation: minimise the squared reprojection error in both images.

    Starts at :func:`triangulate` and takes ``steps`` Gauss-Newton steps on
    ``C(X) = |project_l(X) - x_l|^2 + |project_r(X) - x_r|^2`` (distortion included, Jacobians by
    forward AD, 1e-12 relative damping, a step that raises the error is rejected), then two
    polishing steps kept if they lower ``|grad C|``. The iterations carry no
    derivatives: a custom JVP gives the implicit-function derivative
    ``dX*/dtheta = -H^-1 d(grad C)/dtheta`` (exact Hessian ``H``) with respect to the pixels and
    the rig parameters, for forward and reverse mode. Without distortion the minimiser is the
    "optimal" triangulation of Hartley and Sturm (``cv2.correctMatches`` followed by
    ``cv2.triangulatePoints``). Fixed step count: jittable, vmappable and differentiable.

    Args:
        rig: the stereo rig.
        pixels_left: observed pixels in the left image.
        pixels_right: matching observed pixels in the right image.
        steps: Gauss-Newton steps (static).

    Returns:
        Points in the rig's world frame.
    """
    xl = jnp.asarray(pixels_left, dtype=rig.left.intrinsics.dtype)
    xr = jnp.asarray(pixels_right, dtype=rig.right.intrinsics.dtype)
    _check_pixels(xl, "pixels_left")
    _check_pixels(xr, "pixels_right")
    sg = jax.lax.stop_gradient  # the start point does not influence the optimum
    X0 = triangulate(sg(rig), sg(xl), sg(xr))
    one = lambda X, a, b: _refine_one(rig, X, a, b, steps)
    return jnp.vectorize(one, signature="(3),(2),(2)->(3)")(X0, xl, xr)
