"""Post-processing of arm trajectories for continuity and uniqueness (paper A, Section VIII-B).

Two ambiguities make raw filter output jump although the arm does not:
* axis-angle vectors v and v - 2 pi v/|v| are the same rotation; near |v| = pi the filter's mean
  may switch between them;
* with a (nearly) straight elbow, the rotation about the upper arm (twist) is unobservable, so the
  twist drifts or flips; it does not change elbow or hand, so it is held at its last value from a
  frame with a bent elbow.
Both are fixed by a ``lax.scan`` over frames, so they run online as well.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

import kinematics as kin


def _equivalent_closest(v: Array, ref: Array) -> Array:
    """The representation of rotation v (v or its 2 pi complement) closest to ref."""
    n = kin.safe_norm(v)
    unit = v / jnp.where(n > 0, n, 1.0)
    alt = unit * (n - 2.0 * jnp.pi)
    return jnp.where(jnp.sum((alt - ref) ** 2) < jnp.sum((v - ref) ** 2), alt, v)


def _closest_twist(r: Array, r_prev: Array) -> Array:
    """R R_y(delta) with delta chosen to bring it closest to r_prev (Frobenius norm).

    Same upper-arm direction as ``r`` (R_y turns about the body-fixed arm axis y), so the elbow
    stays where it is; unlike a swing-twist split this has no singularity for any arm direction.
    """
    m = r.T @ r_prev
    delta = jnp.arctan2(m[0, 2] - m[2, 0], m[0, 0] + m[2, 2])
    return r @ kin.elementary_rotation(1, delta)


@jax.jit  # called eagerly, the scan would be traced and compiled anew on every call (0.4 s)
def smooth_arm_trajectory(
    angles: Float[Array, "T 4"], *, straight_elbow: float = 0.15
) -> Float[Array, "T 4"]:
    """Continuity and uniqueness of one arm's (theta1..theta4) over time.

    Args:
        angles: shoulder axis-angle (3) and elbow (1) per frame.
        straight_elbow: |theta4| below this (rad) counts as straight: the twist about the upper
            arm is held at the previous frame's.

    Returns:
        Angles giving the same elbow position (and the same hand for theta4 = 0, or whenever no
        twist is held), without 2 pi flips and without twist jumps at a straight elbow.
    """

    def step(carry, th):
        prev_v, prev_r = carry
        r = kin.axis_angle_to_matrix(th[:3])
        straight = jnp.abs(th[3]) < straight_elbow
        r_new = jnp.where(straight, _closest_twist(r, prev_r), r)
        v = jnp.where(straight, kin.matrix_to_axis_angle(r_new), th[:3])
        v = _equivalent_closest(v, prev_v)
        return (v, r_new), jnp.concatenate([v, th[3:]])

    r0 = kin.axis_angle_to_matrix(angles[0, :3])
    _, out = jax.lax.scan(step, (angles[0, :3], r0), angles)
    return out


def unreliable_frames(distance_error: Float[Array, "*batch"], edge_error: Float[Array, "*batch"],
                      hand_measured: Array, *, max_distance: float = 0.06,
                      max_edge: float = 0.85) -> Array:  # fmt: skip
    """Frames whose estimate should not be trusted: the hand was not measured, the model hand is
    far from the measured one, or the model contour found no edges."""
    return (~hand_measured) | (distance_error > max_distance) | (edge_error > max_edge)
