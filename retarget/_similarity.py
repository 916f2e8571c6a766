"""Paper B's similarity measure (Eq. 1), its least-squares form (Eq. 7) and objective (Eq. 8).

For a robot arm configuration ``sigma`` (n joints) with TCP position ``p = FK(sigma)``, the
reference configuration ``sigma_hat`` (the MMM configuration mapped into the robot's joint space)
and the designated TCP target ``p_hat``::

    S(sigma) = 2 - (1/n) sum_i w_i (sigma_hat_i - sigma_i)^2 / pi^2
                 - lambda (1/3) sum_k (p_hat_k - p_k)^2 / (2 l_arm)^2            (Eq. 1)

with ``l_arm`` the robot's arm length. Paper B has ``w_i = 1`` and ``lambda = 1``; the per-joint
weights ``w`` (0 frees a joint, e.g. for pure inverse kinematics) and the TCP weight ``lambda``
(the trade-off between goal and style) are this project's generalisation. Eq. 7 writes
``2 - S`` as a sum of squares of the residual vector

    s(sigma) = ( sqrt(lambda) (p - p_hat) / (sqrt(3) 2 l_arm),  sqrt(w_i) (sigma_i - sigma_hat_i) / (sqrt(n) pi) )

so that ``S'(sigma) = 2 - S(sigma) = |s(sigma)|^2`` (Eq. 8) is what Levenberg-Marquardt minimises.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float


def similarity(
    sigma: Float[ArrayLike, " n"],
    sigma_ref: Float[ArrayLike, " n"],
    p: Float[ArrayLike, " 3"],
    p_ref: Float[ArrayLike, " 3"],
    arm_length: float | Float[ArrayLike, ""],
    weights: Float[ArrayLike, " n"] | None = None,
    tcp_weight: float = 1.0,
) -> Float[Array, ""]:
    """Paper B, Eq. 1: the similarity of a robot posture to the human one (2 = identical).

    Args:
        sigma: robot joint angles (rad).
        sigma_ref: reference joint angles (the mapped MMM configuration, rad).
        p: robot TCP position (m).
        p_ref: designated TCP target (m), in the same frame as ``p``.
        arm_length: the robot's arm length l_arm (m).
        weights: per-joint weights w_i (default 1, the paper's).
        tcp_weight: weight lambda of the TCP term (default 1, the paper's).

    Returns:
        S(sigma).
    """
    sigma, sigma_ref = jnp.asarray(sigma), jnp.asarray(sigma_ref)
    n = sigma.shape[-1]
    w = jnp.ones_like(sigma) if weights is None else jnp.asarray(weights)
    joint = jnp.sum(w * (sigma_ref - sigma) ** 2, axis=-1) / (n * math.pi**2)
    dp = jnp.asarray(p_ref) - jnp.asarray(p)
    tcp = tcp_weight * jnp.sum(dp * dp, axis=-1) / (3.0 * (2.0 * jnp.asarray(arm_length)) ** 2)
    return 2.0 - joint - tcp


def residuals(
    sigma: Float[ArrayLike, " n"],
    sigma_ref: Float[ArrayLike, " n"],
    p: Float[ArrayLike, " 3"],
    p_ref: Float[ArrayLike, " 3"],
    arm_length: float | Float[ArrayLike, ""],
    weights: Float[ArrayLike, " n"] | None = None,
    tcp_weight: float | Float[ArrayLike, ""] = 1.0,
) -> Float[Array, " m"]:
    """Paper B, Eq. 7: the residual vector s (m = 3 + n) with |s|^2 = 2 - S (Eq. 8).

    Arguments as :func:`similarity`.
    """
    sigma, sigma_ref = jnp.asarray(sigma), jnp.asarray(sigma_ref)
    n = sigma.shape[-1]
    w = jnp.ones_like(sigma) if weights is None else jnp.asarray(weights)
    scale_p = jnp.sqrt(jnp.asarray(tcp_weight, sigma.dtype)) / (math.sqrt(3.0) * 2.0 * jnp.asarray(arm_length))
    r_p = (jnp.asarray(p) - jnp.asarray(p_ref)) * scale_p
    r_q = jnp.sqrt(w) * (sigma - sigma_ref) / (math.sqrt(n) * math.pi)
    return jnp.concatenate([r_p, r_q], axis=-1)


def objective(
    sigma: Float[ArrayLike, " n"],
    sigma_ref: Float[ArrayLike, " n"],
    p: Float[ArrayLike, " 3"],
    p_ref: Float[ArrayLike, " 3"],
    arm_length: float | Float[ArrayLike, ""],
    weights: Float[ArrayLike, " n"] | None = None,
    tcp_weight: float = 1.0,
) -> Float[Array, ""]:
    """Paper B, Eq. 8: S'(sigma) = 2 - S(sigma), the sum of squares of :func:`residuals`."""
    r = residuals(sigma, sigma_ref, p, p_ref, arm_length, weights, tcp_weight)
    return jnp.sum(r * r, axis=-1)
