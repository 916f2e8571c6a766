"""The two baselines paper B compares its optimisation with (Sec. VI), in the solver's API.

* **One-to-one**: the mapped reference projected onto the bounds (Eq. 2), nothing else; minimal
  joint-angle error, the TCP lands wherever the robot's proportions put it.
* **Jacobian transpose**: inverse kinematics of the designated TCP target only,
  ``sigma <- clip(sigma + a J^T e)`` with the position Jacobian ``J``, the error
  ``e = p_hat - p(sigma)`` and the step length ``a = <e, J J^T e> / |J J^T e|^2`` that minimises
  the linearised error along ``J^T e`` (Buss 2004), started at the one-to-one posture; it stops at
  ``|e| < tolerance`` or after ``max_steps``. Redundancy is left to the iteration: the joints
  drift away from the human's, which is why the paper finds larger joint errors for it.

Both take ``(config, kin, frame, warm=None)`` and return an :class:`ArmSolution`, like
:func:`retarget._solve.solve_arm`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._chain import chain_tcp_jacobian
from ._solve import ArmFrame, ArmKinematics, ArmSolution, SolverConfig, _arm_residuals, arm_tcp, reachable


JT_MAX_STEPS = 500
"""Iteration cap of the Jacobian-transpose baseline."""
JT_TOLERANCE = 1e-4
"""Stop the Jacobian-transpose iteration when the TCP is this close to the target (m)."""


def _finish(config: SolverConfig, kin: ArmKinematics, frame: ArmFrame, q: Array, init: Array,
            steps: Array) -> ArmSolution:  # fmt: skip
    ref = jnp.clip(frame.reference, kin.lower, kin.upper)
    tcp = arm_tcp(kin, q)
    err = jnp.sqrt(jnp.sum((tcp - frame.target) ** 2))
    r = _arm_residuals(q, (kin, ref, frame.target, frame.weights, config.tcp_weight))
    return ArmSolution(q=q, tcp=tcp, tcp_error=err, objective=jnp.sum(r * r), initial=init,
                       num_steps=steps, reachable=reachable(kin, frame.target, q, err, config))  # fmt: skip


def one_to_one_arm(config: SolverConfig, kin: ArmKinematics, frame: ArmFrame,
                   warm: Float[Array, " n"] | None = None) -> ArmSolution:  # fmt: skip
    """One-to-one mapping: sigma = clip(sigma_hat) (Eq. 2)."""
    del warm
    q = jnp.clip(frame.reference, kin.lower, kin.upper)
    return _finish(config, kin, frame, q, q, jnp.array(0))


def jacobian_transpose_ik(
    kin: ArmKinematics,
    q0: Float[Array, " n"],
    target: Float[Array, " 3"],
    *,
    max_steps: int = JT_MAX_STEPS,
    tolerance: float = JT_TOLERANCE,
) -> tuple[Float[Array, " n"], Array]:
    """Projected Jacobian-transpose IK of a TCP position (see the module docstring).

    Returns:
        (q within the bounds, number of iterations).
    """

    def error(q):
        return target - arm_tcp(kin, q)

    def cond(c):
        q, e, k = c
        return (k < max_steps) & (jnp.sum(e * e) > tolerance**2)

    def body(c):
        q, e, k = c
        tcp, jac = chain_tcp_jacobian(kin.chain, q)
        del tcp
        g = jac.T @ e
        jjte = jac @ g
        denom = jnp.sum(jjte * jjte)
        a = jnp.where(denom > 0, jnp.sum(e * jjte) / jnp.where(denom > 0, denom, 1.0), 0.0)
        q = jnp.clip(q + a * g, kin.lower, kin.upper)
        return q, error(q), k + 1

    q0 = jnp.clip(q0, kin.lower, kin.upper)
    q, _, k = jax.lax.while_loop(cond, body, (q0, error(q0), jnp.array(0)))
    return q, k


def jacobian_transpose_arm(config: SolverConfig, kin: ArmKinematics, frame: ArmFrame,
                           warm: Float[Array, " n"] | None = None) -> ArmSolution:  # fmt: skip
    """Jacobian-transpose IK of the target from the one-to-one posture (or ``warm``)."""
    start = jnp.clip(frame.reference, kin.lower, kin.upper) if warm is None else warm
    q, k = jacobian_transpose_ik(kin, start, frame.target)
    return _finish(config, kin, frame, q, start, k)
