"""Fit the tracker's 14-DoF upper-body model (plus shoulder offsets) to 3-D joint positions.

Given head, shoulders, elbows and hands per frame (e.g. from a mocap file or a rendered scene's
ground truth), Algorithm 2 of Azad et al. (2008) gives the arm angles analytically from shoulder,
elbow and hand; the shoulder offsets are what is left after the default shoulder position.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

import kinematics as kin


def body_dimensions_from_points(
    points: Float[ArrayLike, "T 7 3"], *, height: float | None = None
) -> kin.HumanBodyDimensions:
    """Dimensions whose arm lengths are the mean measured ones (both arms averaged).

    The height (for radii and defaults) is taken from ``height`` or inferred from the upper-arm
    length (Winter: 0.186 H). The default shoulders are the mean measured shoulder positions
    relative to the head, mirrored symmetric, so the offsets of a rigid torso are ~0.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 3 or p.shape[1:] != (7, 3):
        raise ValueError(f"points must have shape (T, 7, 3), got {p.shape}")
    upper = np.nanmean(np.linalg.norm(p[:, [2, 5]] - p[:, [1, 4]], axis=-1))
    lower = np.nanmean(np.linalg.norm(p[:, [3, 6]] - p[:, [2, 5]], axis=-1))
    if not (np.isfinite(upper) and np.isfinite(lower) and upper > 0 and lower > 0):
        raise ValueError("points: cannot measure arm lengths (NaN or zero-length segments)")
    h = float(height) if height is not None else upper / 0.186
    base = kin.HumanBodyDimensions.from_height(h)
    # b = forearm + hand centre offset in the model; keep the hand offset's share from the defaults
    hand_share = float(base.hand_centre_offset / (base.forearm_length + base.hand_centre_offset))
    ls = np.nanmean(p[:, 1] - p[:, 0], axis=0)
    rs = np.nanmean(p[:, 4] - p[:, 0], axis=0)
    sym_x = 0.5 * (ls[0] - rs[0])
    yz = 0.5 * (ls[1:] + rs[1:])
    return kin.HumanBodyDimensions.from_height(
        h,
        upper_arm_length=upper,
        forearm_length=lower * (1 - hand_share),
        hand_centre_offset=lower * hand_share,
        left_shoulder=np.array([sym_x, *yz]),
        right_shoulder=np.array([-sym_x, *yz]),
    )


def _fit_frame(dims: kin.HumanBodyDimensions, pts: Array, base_euler: Array) -> kin.UpperBodyPose:
    rb = kin.base_rotation(base_euler)
    head, ls, le, lh, rs, re, rh = (pts[i] for i in range(7))
    left = kin.arm_inverse_kinematics_from_elbow(rb, ls, le, lh)
    right = kin.arm_inverse_kinematics_from_elbow(rb, rs, re, rh)
    lo = rb.T @ (ls - head) - dims.left_shoulder
    ro = rb.T @ (rs - head) - dims.right_shoulder
    return kin.UpperBodyPose(head, base_euler, left, right, lo, ro)


@jax.jit
def _fit_sequence(dims, pts, base_euler):
    return jax.vmap(_fit_frame, in_axes=(None, 0, 0))(dims, pts, base_euler)


def fit_upper_body(
    points: Float[ArrayLike, "T 7 3"],
    dims: kin.HumanBodyDimensions | None = None,
    base_euler: Float[ArrayLike, "T 3"] | Float[ArrayLike, " 3"] | None = None,
) -> tuple[kin.HumanBodyDimensions, kin.UpperBodyPose]:
    """Model configuration per frame that reproduces measured head, shoulder, elbow and hand.

    Args:
        points: (T, 7, 3) in :data:`kinematics.POINT_NAMES` order, in the measurement frame
            (e.g. the left camera frame, where a frontal person has zero base rotation).
        dims: body dimensions; by default measured from the points
            (:func:`body_dimensions_from_points`).
        base_euler: the body's base rotation per frame or for all frames (default 0, frontal).

    Returns:
        (dims, poses): poses is an :class:`kinematics.UpperBodyPose` with a leading T axis.
        With ``dims`` measured from consistent data (constant segment lengths) FK of the poses
        reproduces every point exactly; with other ``dims`` the arm angles still put the
        elbow and hand on the measured directions.
    """
    p = jnp.asarray(points, dtype=jnp.float64 if jax.config.jax_enable_x64 else jnp.float32)
    if p.ndim != 3 or p.shape[1:] != (7, 3):
        raise ValueError(f"points must have shape (T, 7, 3), got {p.shape}")
    if not bool(jnp.all(jnp.isfinite(p))):
        bad = np.argwhere(~np.isfinite(np.asarray(p)).all(-1))
        raise ValueError(f"points contain NaN/inf (first at frame {bad[0][0]}, point {kin.POINT_NAMES[bad[0][1]]})")
    if dims is None:
        dims = body_dimensions_from_points(p)
    t = p.shape[0]
    be = jnp.zeros((t, 3), p.dtype) if base_euler is None else jnp.broadcast_to(jnp.asarray(base_euler, p.dtype), (t, 3))
    return dims, _fit_sequence(dims, p, be)


def upper_body_points_sequence(dims: kin.HumanBodyDimensions, poses: kin.UpperBodyPose) -> Array:
    """FK of a pose sequence (leading T axis): (T, 7, 3)."""
    return jax.vmap(kin.upper_body_points, in_axes=(None, 0))(dims, poses)


# The project (MMM) frame is x = subject's right, y = forward, z = up; the tracker's body frame
# (for a frontal view, the camera's orientation) is x = subject's left, y = down, z = backward.
PROJECT_TO_TRACKER = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])


def project_to_tracker_frame(points: Float[ArrayLike, "*batch 3"]) -> np.ndarray:
    """Rotate points from the project (MMM) frame into the tracker's body frame (a proper
    rotation: right -> -left, forward -> -back, up -> -down)."""
    return np.asarray(points, dtype=np.float64) @ PROJECT_TO_TRACKER.T
