"""Derivatives of the MMM -> robot solution by implicit differentiation (paper B, Sec. V).

The per-frame solve (:func:`retarget.solve_arm`) returns a local minimiser ``q*`` of Eq. 8,
``S'(q; theta) = 2 - S(q; theta)`` (Eq. 1), over the box ``lower <= q <= upper``, found by the
candidate initial estimate (Eqs. 2-6, a discrete argmax) and bounded Levenberg-Marquardt (Eqs.
7-12, an iterative while loop). Differentiating through the iterations would be slow and would
measure the iterations, not the solution. Instead the solution is differentiated through its
optimality (KKT) conditions. With ``theta`` the continuous inputs (reference ``sigma_hat``, TCP
target ``p_hat``, joint weights ``w``, TCP weight ``lambda`` and the arm's kinematics and
bounds), split the joints at ``q*`` into

* active ones ``a``, sitting at a bound: under strict complementarity they stay at it when
  ``theta`` moves a little, so ``dq_a = d(bound_a)`` (zero unless the bound itself moves);
* free ones ``f``: ``grad_q S'(q*; theta)_f = 0``. Differentiating this identity,

      H_ff dq_f + H_fa dq_a + (d/dtheta grad_q S')_f dtheta = 0
      =>  dq_f = -H_ff^{-1} [ (d^2 S' / dq_f dtheta) dtheta + H_fa dq_a ]

  with ``H = d^2 S' / dq^2`` at ``q*`` (the implicit function theorem; the candidate argmax and
  the damping schedule drop out because they only select which local minimum is reached).

``H`` is the exact Hessian of Eq. 8 by automatic differentiation (``hessian="exact"``, the
default, which makes the derivative exact at a KKT point) or the Gauss-Newton matrix
``2 J_s^T J_s`` of the Eq. 7 residuals, the one LM itself uses (``hessian="gauss_newton"``: it
drops the residual-curvature terms, so it is exact only when the residuals vanish at ``q*``).
The mixed term ``d^2 S'/dq dtheta`` is always exact (a forward-mode derivative of the gradient).
The objective at the solution, ``S'(q*(theta); theta)``, then has the derivative the envelope
theorem gives (``dS'/dtheta = dS'/dtheta|_q``) without extra work.

It is implemented as a ``jax.custom_jvp`` whose tangent rule is linear in the input tangents
(JVP), so ``jax.jvp``, ``jax.jacfwd``, ``jax.grad``, ``jax.jacrev`` and ``jax.vmap`` all work. The
forward kinematics inside the derivative terms is :func:`retarget.chain_tcp_jacobian` (plain JAX,
differentiable in ``q`` and in the chain's arrays).

Assumptions, and what happens when they fail:

* ``q*`` is a KKT point: ``kkt_residual`` (max ``|grad_q S'|`` over the free joints) reports how
  far the returned solution is from one. Paper B's ``bounds="project"`` can stall on a bound
  with a non-zero free gradient (see ``retarget._solve``); ``"active_set"`` (the default) does
  not. Solve tolerances set how accurate the derivative is: with ``eps2`` the step tolerance,
  the derivative error is about ``eps2 |H^{-1}| |d^3 S'|``.
* Strict complementarity: a joint at a bound whose gradient is zero (weakly active) is treated
  as fixed, which gives the one-sided derivative for ``theta`` pushing it into the bound.
* ``H_ff`` is non-singular: with zero weights on joints that do not move the TCP (a redundant
  arm and pure inverse kinematics), ``H_ff`` is singular and the derivative is undefined (the
  solution set is a manifold); the linear solve then returns non-finite values.
* The same local minimum is reached for nearby ``theta``; where the candidate argmax switches
  basin the solution jumps and no derivative describes it.

The goal-directed escalation of :class:`SolverConfig` (``tcp_tolerance``) changes the objective
mid-solve and is refused here.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero
from jaxtyping import Array, Bool, Float, Int

from ._chain import chain_tcp_jacobian
from ._joint_map import RobotModel
from ._retarget import RetargetProblem, arm_kinematics
from ._similarity import residuals, similarity
from ._solve import ArmFrame, ArmKinematics, SolverConfig, bounded_least_squares, initial_estimate


HESSIANS = ("exact", "gauss_newton")
"""Choices of the Hessian ``H`` in the implicit derivative (see the module docstring)."""


class ArmParameters(NamedTuple):
    """The continuous inputs ``theta`` of one arm's solve that the solution is differentiated by."""

    reference: Float[Array, " n"]
    """sigma_hat: the mapped reference before Eq. 2 (rad); Eq. 2 clips it to the bounds."""
    target: Float[Array, " 3"]
    """p_hat: the designated TCP target in the arm base frame (m)."""
    weights: Float[Array, " n"]
    """w_i of Eq. 1."""
    tcp_weight: Float[Array, ""]
    """lambda of Eq. 1 (> 0)."""


class ImplicitSolution(NamedTuple):
    """One arm's solution, differentiable in ``q``, ``tcp``, ``tcp_error`` and ``objective``."""

    q: Float[Array, " n"]
    """sigma* within the bounds (rad)."""
    tcp: Float[Array, " 3"]
    """FK(sigma*) in the arm base frame (m)."""
    tcp_error: Float[Array, ""]
    """|FK(sigma*) - p_hat| (m)."""
    objective: Float[Array, ""]
    """S'(sigma*) of Eq. 8."""
    active: Bool[Array, " n"]
    """Joints at a bound (held fixed by the derivative)."""
    kkt_residual: Float[Array, ""]
    """max |grad_q S'| over the free joints: 0 at an exact KKT point."""
    num_steps: Int[Array, ""]
    """LM iterations of the solve."""


def _params(config: SolverConfig, kin: ArmKinematics, params) -> ArmParameters:
    dtype = kin.lower.dtype
    if isinstance(params, ArmFrame):
        params = ArmParameters(params.reference, params.target, params.weights, config.tcp_weight)
    if not isinstance(params, ArmParameters):
        raise ValueError(f"params must be an ArmParameters or an ArmFrame, got {type(params).__name__}")
    n = kin.lower.shape[-1]
    p = ArmParameters(*(jnp.asarray(x, dtype) for x in params))
    for name, shape in (("reference", (n,)), ("target", (3,)), ("weights", (n,)), ("tcp_weight", ())):
        got = getattr(p, name).shape
        if got != shape:
            raise ValueError(f"ArmParameters.{name} must have shape {shape} for this {n}-joint arm, got {got}")
    return p


def _objective(q: Array, kin: ArmKinematics, p: ArmParameters) -> Array:
    """S'(q) = 2 - S(q) (Eqs. 1, 8) with the reference clipped (Eq. 2); smooth in every input
    (written from Eq. 1, so a zero weight has a finite derivative, unlike sqrt(w) of Eq. 7)."""
    ref = jnp.clip(p.reference, kin.lower, kin.upper)
    tcp = chain_tcp_jacobian(kin.chain, q)[0]
    return 2.0 - similarity(q, ref, tcp, p.target, kin.length, p.weights, p.tcp_weight)


def _lm_residuals(q, args):
    kin, ref, target, weights, tcp_weight = args
    return residuals(q, ref, chain_tcp_jacobian(kin.chain, q)[0], target, kin.length, weights, tcp_weight)


def _solve(config: SolverConfig, kin: ArmKinematics, p: ArmParameters, previous, warm):
    """The primal: Eq. 2-6 initial estimate and bounded LM, as :func:`retarget.solve_arm` does."""
    frame = ArmFrame(p.reference, p.reference if previous is None else previous, p.target, p.weights)
    extra = warm if (warm is not None and config.warm_start) else None
    init = initial_estimate(kin, frame, p.tcp_weight, config.candidates, extra)
    ref = jnp.clip(p.reference, kin.lower, kin.upper)
    args = (kin, ref, p.target, p.weights, p.tcp_weight)
    return bounded_least_squares(_lm_residuals, init, args, kin.lower, kin.upper, bounds=config.bounds,
                                 eps1=config.eps1, eps2=config.eps2, max_steps=config.max_steps,
                                 tau=config.damping_tau)  # fmt: skip


def _active(q, kin, tol):
    at_lo = q <= kin.lower + tol * (1.0 + jnp.abs(kin.lower))
    at_hi = q >= kin.upper - tol * (1.0 + jnp.abs(kin.upper))
    return at_lo, at_hi


def _hessian(q, kin, p, kind):
    if kind == "exact":
        return jax.hessian(_objective)(q, kin, p)
    ref = jnp.clip(p.reference, kin.lower, kin.upper)
    jr = jax.jacfwd(_lm_residuals)(q, (kin, ref, p.target, p.weights, p.tcp_weight))
    return 2.0 * jr.T @ jr


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _solve_q(settings, kin, p, previous, warm):
    config, _, _ = settings
    q, steps = _solve(config, kin, p, previous, warm)
    return q, steps


def _instantiate(tree, like):
    """Tangent pytree with symbolic zeros made concrete (zeros of the primal's shape)."""
    return jax.tree.map(lambda t, x: jnp.zeros(jnp.shape(x), jnp.result_type(x)) if isinstance(t, SymbolicZero) else t,
                        tree, like, is_leaf=lambda t: isinstance(t, SymbolicZero))  # fmt: skip


def _all_zero(tree):
    leaves = jax.tree.leaves(tree, is_leaf=lambda t: isinstance(t, SymbolicZero))
    return all(isinstance(t, SymbolicZero) for t in leaves)


def _solve_q_jvp(settings, primals, tangents):
    _, kind, tol = settings
    kin, p, previous, warm = primals
    dkin, dp, _, _ = tangents  # previous, warm: they only select the basin (zero derivative)
    q, steps = _solve_q(settings, kin, p, previous, warm)
    at_lo, at_hi = _active(q, kin, tol)
    active = at_lo | at_hi
    free = ~active
    hess = _hessian(q, kin, p, kind)
    grad_q = jax.grad(_objective)
    dp = _instantiate(dp, p)
    if _all_zero(dkin):  # the usual case: only theta moves, the arm does not
        dq_a = jnp.zeros_like(q)
        _, mixed = jax.jvp(lambda pp: grad_q(q, kin, pp), (p,), (dp,))
    else:
        dkin = _instantiate(dkin, kin)
        dq_a = jnp.where(at_lo, dkin.lower, jnp.where(at_hi, dkin.upper, 0.0))
        _, mixed = jax.jvp(lambda k, pp: grad_q(q, k, pp), (kin, p), (dkin, dp))
    rhs = jnp.where(free, mixed + hess @ dq_a, 0.0)
    eye = jnp.eye(q.shape[-1], dtype=q.dtype)
    h_ff = jnp.where(free[:, None] & free[None, :], hess, 0.0) + jnp.where(active[:, None], eye, 0.0)
    dq_f = -jnp.linalg.solve(h_ff, rhs)
    dq = jnp.where(active, dq_a, dq_f)
    return (q, steps), (dq, np.zeros(steps.shape, dtype=jax.dtypes.float0))


_solve_q.defjvp(_solve_q_jvp, symbolic_zeros=True)


def _check_settings(config: SolverConfig, hessian: str, active_tolerance: float):
    if not isinstance(config, SolverConfig):
        raise ValueError(f"config must be a retarget.SolverConfig, got {type(config).__name__}")
    if math.isfinite(config.tcp_tolerance) and config.max_escalations > 0:
        raise ValueError(
            "SolverConfig.tcp_tolerance (goal-directed escalation) changes the objective during the "
            "solve and cannot be differentiated implicitly; use tcp_tolerance=inf and raise tcp_weight"
        )
    if hessian not in HESSIANS:
        raise ValueError(f"hessian must be one of {HESSIANS}, got {hessian!r}")
    if not (isinstance(active_tolerance, (int, float)) and 0 <= active_tolerance < 1):
        raise ValueError(f"active_tolerance must be a number in [0, 1), got {active_tolerance!r}")
    return (config, hessian, float(active_tolerance))


def solve_arm_implicit(
    config: SolverConfig,
    kin: ArmKinematics,
    params: ArmParameters | ArmFrame,
    previous: Float[Array, " n"] | None = None,
    warm: Float[Array, " n"] | None = None,
    *,
    hessian: str = "exact",
    active_tolerance: float = 1e-9,
) -> ImplicitSolution:
    """One arm's solve (as :func:`retarget.solve_arm`) with implicit derivatives of the solution.

    The solution ``q`` (and ``tcp``, ``tcp_error``, ``objective`` computed from it) is
    differentiable with respect to ``params`` and ``kin`` (chain arrays, bounds, arm length) by
    the implicit function theorem at the KKT point (module docstring); ``previous`` and ``warm``
    only pick the initial estimate and get zero derivative.

    Args:
        config: solver settings (``config.tcp_weight`` is ignored when ``params`` is an
            :class:`ArmParameters`, which carries lambda as an array; escalation must be off).
        kin: the arm.
        params: :class:`ArmParameters`, or an :class:`retarget.ArmFrame` (lambda taken from
            ``config``).
        previous: sigma_hat^{t-1} for Eq. 3 (default: the reference itself, i.e. a first frame;
            ignored when ``params`` is an ArmFrame, whose ``previous`` is used).
        warm: previous solution, an extra candidate when ``config.warm_start``.
        hessian: ``"exact"`` (default) or ``"gauss_newton"``.
        active_tolerance: a joint within ``active_tolerance (1 + |bound|)`` of a bound counts as
            active (the solve clips onto bounds exactly, so any small number works).

    Returns:
        The :class:`ImplicitSolution`.

    Raises:
        ValueError: unknown ``hessian``, escalation on, or parameter shapes that do not fit the arm.
    """
    settings = _check_settings(config, hessian, active_tolerance)
    if isinstance(params, ArmFrame) and previous is None:
        previous = params.previous
    p = _params(config, kin, params)
    previous = None if previous is None else jax.lax.stop_gradient(jnp.asarray(previous, p.reference.dtype))
    warm = None if warm is None else jax.lax.stop_gradient(jnp.asarray(warm, p.reference.dtype))
    q, steps = _solve_q(settings, kin, p, previous, warm)
    tcp = chain_tcp_jacobian(kin.chain, q)[0]
    err = jnp.sqrt(jnp.sum((tcp - p.target) ** 2))
    obj = _objective(q, kin, p)
    qs = jax.lax.stop_gradient(q)
    at_lo, at_hi = _active(qs, kin, settings[2])
    active = at_lo | at_hi
    g = jax.grad(_objective)(qs, jax.lax.stop_gradient(kin), jax.lax.stop_gradient(p))
    kkt = jnp.max(jnp.where(active, 0.0, jnp.abs(g)), initial=0.0)
    return ImplicitSolution(q=q, tcp=tcp, tcp_error=err, objective=obj, active=active, kkt_residual=kkt,
                            num_steps=steps)  # fmt: skip


def solution_jacobian(
    config: SolverConfig,
    kin: ArmKinematics,
    params: ArmParameters | ArmFrame,
    previous: Float[Array, " n"] | None = None,
    *,
    hessian: str = "exact",
) -> ArmParameters:
    """d q* / d theta for each field of ``params`` (forward mode, :func:`solve_arm_implicit`).

    Returns:
        An :class:`ArmParameters` of Jacobians: ``reference`` [n, n], ``target`` [n, 3],
        ``weights`` [n, n], ``tcp_weight`` [n].
    """
    if isinstance(params, ArmFrame):
        previous = params.previous if previous is None else previous
    p = _params(config, kin, params)

    def q_of(pp):
        return solve_arm_implicit(config, kin, pp, previous, hessian=hessian).q

    return jax.jacfwd(q_of)(p)


def retarget_implicit(
    robot: RobotModel,
    problem: RetargetProblem,
    config: SolverConfig = SolverConfig(),
    *,
    tcp_weight: float | Float[Array, ""] | None = None,
    hessian: str = "exact",
) -> ImplicitSolution:
    """Every frame and arm of a prepared problem (:func:`retarget.retarget_problem`), batch mode,
    differentiable with respect to ``problem.reference``, ``problem.targets``,
    ``problem.weights`` and ``tcp_weight``.

    The same solve as :func:`retarget.retarget` with ``online=False`` and the reachability and
    escalation passes off: frame ``t`` uses ``reference[t-1]`` for Eq. 3, vmapped over frames.

    Args:
        robot: the compiled robot.
        problem: the prepared problem (its arrays may be traced).
        config: solver settings.
        tcp_weight: lambda (default ``config.tcp_weight``), may be traced.
        hessian: see :func:`solve_arm_implicit`.

    Returns:
        :class:`ImplicitSolution` with leading axes [T, A] (arm joints in ``robot.arms[a].joint_index``
        order; arms must have the same joint count).

    Raises:
        ValueError: arms with different joint counts, or shapes that do not match the robot.
    """
    _check_settings(config, hessian, 1e-9)
    kins = arm_kinematics(robot)
    counts = {k.lower.shape[-1] for k in kins}
    if len(counts) != 1:
        raise ValueError(f"retarget_implicit stacks arms, which need one joint count; got {sorted(counts)}")
    ref = jnp.asarray(problem.reference)
    targets = jnp.asarray(problem.targets)
    weights = jnp.asarray(problem.weights)
    if ref.ndim != 2 or ref.shape[1] != robot.num_joints:
        raise ValueError(f"problem.reference must be [T, {robot.num_joints}], got {ref.shape}")
    if targets.shape != (ref.shape[0], len(kins), 3):
        raise ValueError(f"problem.targets must be [{ref.shape[0]}, {len(kins)}, 3], got {targets.shape}")
    lam = jnp.asarray(config.tcp_weight if tcp_weight is None else tcp_weight, kins[0].lower.dtype)
    prev = jnp.concatenate([ref[:1], ref[:-1]], axis=0)
    idx = [jnp.asarray(a.joint_index) for a in robot.arms]

    def frame(r, pr, tg):
        sols = [solve_arm_implicit(config, k, ArmParameters(r[i], tg[a], weights[a], lam), pr[i], hessian=hessian)
                for a, (k, i) in enumerate(zip(kins, idx))]  # fmt: skip
        return jax.tree.map(lambda *v: jnp.stack(v), *sols)

    return jax.vmap(frame)(ref, prev, targets)
