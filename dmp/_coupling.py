"""Coupling terms ``C(y, z)`` added to ``tau dz/dt`` of a DMP (Ijspeert 2013, Sec. 3.4).

A coupling is any callable of the position ``y`` and the scaled velocity ``z = tau dy/dt``
returning a vector of the DMP's dimension (units of ``y``, like the forcing term). These are
``eqx.Module`` s, so their parameters (obstacle position, limits) are pytree leaves that can be
traced, vmapped and differentiated like the DMP's own.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._quaternion import safe_norm


class ObstacleAvoidance(eqx.Module):
    r"""Steering-angle obstacle avoidance for a 3-D point (Hoffmann et al. 2009).

    ``C = gamma * R z * phi * exp(-beta * phi)``, where ``phi`` is the angle between the velocity
    ``z`` and the direction ``o - y`` to the obstacle and ``R`` rotates by +90 degrees about
    ``r = (o - y) x z``, i.e. ``R z = r_hat x z``: the velocity is turned away from the obstacle,
    strongly when heading straight at it (small ``phi``). Zero when ``z = 0`` or ``z`` is parallel
    to ``o - y`` (no defined turning direction), with finite gradients there.
    """

    position: Float[Array, " 3"]
    """Obstacle centre (m)."""
    gamma: float | Float[Array, ""] = 1000.0
    """Gain (Hoffmann et al. 2009: 1000)."""
    beta: float | Float[Array, ""] = 20.0 / jnp.pi
    """Angular decay (Hoffmann et al. 2009: 20 / pi)."""

    def __call__(self, y: Float[Array, " 3"], z: Float[Array, " 3"]) -> Float[Array, " 3"]:
        """The coupling term at position ``y`` and scaled velocity ``z``."""
        if jnp.shape(y) != (3,):
            raise ValueError(f"ObstacleAvoidance needs a 3-D position, got shape {jnp.shape(y)}")
        d = self.position - y
        r = jnp.cross(d, z)
        rn = safe_norm(r)
        ok = rn > 0
        r_hat = r / jnp.where(ok, rn, 1.0)
        # angle in [0, pi]; the unused branch gets harmless arguments so gradients stay finite
        angle = jnp.arctan2(jnp.where(ok, rn, 1.0), jnp.where(ok, jnp.sum(d * z), 1.0))
        turned = jnp.cross(r_hat, z)
        return jnp.where(ok, self.gamma * turned * angle * jnp.exp(-self.beta * angle), 0.0)


class JointLimits(eqx.Module):
    """Repulsive barrier that keeps each DoF inside ``[lower, upper]``.

    Inside a band of width ``margin`` next to a limit, the term is
    ``gain * (1 / d - 1 / margin)`` pointing away from the limit, with ``d`` the distance to
    it (floored at ``1e-3 * margin``); it is zero elsewhere and continuous at the band's edge.
    The barrier grows without bound towards the limit, so a goal beyond a limit is approached
    but not crossed.
    """

    lower: Float[Array, " D"]
    """Lower limits."""
    upper: Float[Array, " D"]
    """Upper limits."""
    margin: float | Float[Array, ""] = 0.1
    """Width of the band in which the barrier acts (units of ``y``)."""
    gain: float | Float[Array, ""] = 1.0
    """Strength (units of ``y`` squared)."""

    def __call__(self, y: Float[Array, " D"], z: Float[Array, " D"]) -> Float[Array, " D"]:
        """The coupling term at position ``y`` (``z`` is unused)."""
        if jnp.shape(self.lower) != jnp.shape(y) or jnp.shape(self.upper) != jnp.shape(y):
            raise ValueError(
                f"JointLimits lower/upper must have the DMP's shape {jnp.shape(y)}, "
                f"got {jnp.shape(self.lower)} and {jnp.shape(self.upper)}"
            )
        floor = 1e-3 * self.margin
        d_lo = jnp.maximum(y - self.lower, floor)
        d_hi = jnp.maximum(self.upper - y, floor)
        push_up = jnp.where(d_lo < self.margin, 1.0 / d_lo - 1.0 / self.margin, 0.0)
        push_down = jnp.where(d_hi < self.margin, 1.0 / d_hi - 1.0 / self.margin, 0.0)
        return self.gain * (push_up - push_down)
