"""MMM -> robot: candidate initial estimates and bounded Levenberg-Marquardt (paper B, Sec. V).

Per frame ``t`` and arm, with the reference ``sigma_hat^t`` (the MMM configuration mapped into the
robot joint space, :func:`retarget.map_configuration`) and the designated TCP target ``p_hat^t``:

1. **Eq. 2**: ``sigma_hat^t`` is projected onto the joint bounds; joints that were outside stay
   fixed at the bound (``alpha_i = 0``, Eq. 4).
2. **Eqs. 3-5**: candidates ``sigma^j = sigma_hat^t + alpha_i beta_i`` with
   ``beta_i in {-delta_i, 0, +delta_i}``, ``delta^t = sigma_hat^t - sigma_hat^{t-1}`` (the change
   of the projected reference since the previous frame): ``3^n`` of them (2187 for a 7-DoF arm),
   each clipped into the bounds.
3. **Eq. 6**: ``sigma_init = argmax_j S(sigma^j) - |sigma_hat^t - sigma^j|``. All candidates are
   scored at once: ``candidates="vmap"`` runs forward kinematics on every candidate (vmap), the
   default ``"factored"`` gets the same 3^n TCP positions exactly from the product structure of
   the candidate grid (the chain is evaluated from the TCP backwards, 3 + 9 + ... + 3^n
   point transforms instead of 3^n full chains).
4. **Eqs. 7-12**: Levenberg-Marquardt (optimistix) on the residuals of Eq. 7, damping
   ``(mu I + J^T J) rho = -J^T s`` (Eq. 12), ``mu`` raised on a failed and lowered on a successful
   step (Nielsen's rule, as in Lourakis' levmar that paper B cites as [20]), and bounds enforced
   as the paper does: ``bounds="project"``, sigma projected onto the bounds (Eq. 2) after each
   iteration. Measured alternatives: ``"active_set"`` (joints at a bound whose gradient pushes
   out are frozen for the step, then projected) and ``"sin"`` (smooth reparameterisation
   ``sigma = mid + half sin(u)``, unbounded LM in ``u``). Termination as the paper's:
   ``S'(sigma) < eps1`` or ``|rho| < eps2`` (or ``max_steps``).

Reachability is reported per frame and arm, never raised: a target counts as reachable when the
optimised TCP is within ``reach_tolerance`` of it, or else when a bounded pure-position solve
(the same LM with zero joint weights, started from the optimum and from the middle of the joint
ranges) gets there (the second start only runs when the first misses, the solves stop once
within the tolerance, and targets beyond the chain's reach bound (:func:`reach_bound`) skip them:
the same verdicts, measured several times faster). Being a local search, it can call a reachable
target unreachable when both starts end in local minima.

Everything here is written for one frame and one arm; :func:`solve_arms` vmaps over the arms
(when their chains have the same structure), batch retargeting vmaps over frames and online
retargeting scans over them (``retarget._retarget``).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Bool, Float, Int

from ._chain import SerialChain, _mm, _mv, _rodrigues, chain_tcp, grid_tcps
from ._similarity import residuals, similarity


BOUND_METHODS = ("project", "active_set", "sin")
CANDIDATE_METHODS = ("factored", "vmap", "none")


class SolverConfig(eqx.Module):
    """Static settings of the MMM -> robot solve; the defaults are paper B's choices.

    Toggling an ablation is a config change: ``SolverConfig(bounds="sin")``,
    ``SolverConfig(candidates="none")``.
    """

    bounds: str = eqx.field(static=True, default="active_set")
    """How LM keeps the bounds: ``"project"`` (paper B: projection after each iteration),
    ``"active_set"`` (default: measured better, see the module docstring) or ``"sin"``."""
    candidates: str = eqx.field(static=True, default="factored")
    """Initial estimate: ``"factored"`` or ``"vmap"`` (Eqs. 2-6, same result) or ``"none"``
    (start LM at the projected reference)."""
    tcp_weight: float = eqx.field(static=True, default=1.0)
    """lambda of Eq. 1 (1 = paper B); larger favours the TCP over the joint angles."""
    unmeasured_weight: float = eqx.field(static=True, default=0.1)
    """Weight w_i of arm joints the motion does not measure (their reference is the neutral
    pose); measured joints have w_i = 1."""
    eps1: float = eqx.field(static=True, default=1e-14)
    """Terminate when S'(sigma) < eps1."""
    eps2: float = eqx.field(static=True, default=1e-9)
    """Terminate when the step |rho| < eps2 (rad)."""
    max_steps: int = eqx.field(static=True, default=100)
    damping_tau: float = eqx.field(static=True, default=1e-3)
    """Initial damping mu_0 = tau max diag(J^T J) (levmar's default)."""
    reach_tolerance: float = eqx.field(static=True, default=1e-3)
    """A target is reachable when a bounded solve gets the TCP within this distance (m)."""
    check_reachability: bool = eqx.field(static=True, default=True)
    """Run the pure-position solve for frames whose optimum misses the target by more than
    ``reach_tolerance`` (otherwise such frames are reported unreachable)."""
    warm_start: bool = eqx.field(static=True, default=True)
    """Online: the previous frame's solution joins the candidates (scored by Eq. 6 too)."""
    tcp_tolerance: float = eqx.field(static=True, default=math.inf)
    """Goal-directed extension (off by default, paper B has none): when the optimum of Eq. 8
    leaves the TCP farther than this from its target (m), the solve is repeated from it with the
    TCP weight multiplied by ``tcp_escalation``, up to ``max_escalations`` times."""
    tcp_escalation: float = eqx.field(static=True, default=4.0)
    max_escalations: int = eqx.field(static=True, default=3)
    escalation_min_gain: float = eqx.field(static=True, default=0.002)
    """The re-solve also stops once a round brings the TCP less than this much (m) closer: the
    target then lies outside the arm's bounded workspace, and further rounds would only bend the
    posture for a few tenths of a millimetre (measured on Bandai's right-hand wave: rounds gain 7,
    1.1 and 0.2 mm, the last costing a third of the frame's solve time)."""

    def __check_init__(self):
        if self.bounds not in BOUND_METHODS:
            raise ValueError(f"SolverConfig.bounds must be one of {BOUND_METHODS}, got {self.bounds!r}")
        if self.candidates not in CANDIDATE_METHODS:
            raise ValueError(
                f"SolverConfig.candidates must be one of {CANDIDATE_METHODS}, got {self.candidates!r}"
            )
        for name in ("tcp_weight", "unmeasured_weight", "eps1", "eps2", "damping_tau", "reach_tolerance",
                     "tcp_escalation", "escalation_min_gain"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"SolverConfig.{name} must be a finite number >= 0, got {v!r}")
        if not (isinstance(self.tcp_tolerance, (int, float)) and self.tcp_tolerance > 0):
            raise ValueError(f"SolverConfig.tcp_tolerance must be > 0 (inf: off), got {self.tcp_tolerance!r}")
        if not (isinstance(self.max_escalations, int) and self.max_escalations >= 0):
            raise ValueError(f"SolverConfig.max_escalations must be an int >= 0, got {self.max_escalations!r}")
        if not (isinstance(self.max_steps, int) and self.max_steps >= 1):
            raise ValueError(f"SolverConfig.max_steps must be a positive int, got {self.max_steps!r}")


class ArmKinematics(eqx.Module):
    """What the per-arm solve needs: the chain (base -> TCP), bounds, arm length."""

    chain: SerialChain
    lower: Float[Array, " n"]
    upper: Float[Array, " n"]
    length: Float[Array, ""]


class ArmFrame(NamedTuple):
    """One arm's problem at one frame (all in the arm base frame)."""

    reference: Float[Array, " n"]
    """sigma_hat^t: the mapped reference (before Eq. 2), rad."""
    previous: Float[Array, " n"]
    """sigma_hat^{t-1} (equal to ``reference`` at the first frame)."""
    target: Float[Array, " 3"]
    """p_hat^t, the designated TCP target, m."""
    weights: Float[Array, " n"]
    """w_i of Eq. 1."""


class ArmSolution(NamedTuple):
    """The solve's result for one arm and frame."""

    q: Float[Array, " n"]
    """sigma^t, within the bounds."""
    tcp: Float[Array, " 3"]
    """FK(sigma^t), arm base frame."""
    tcp_error: Float[Array, ""]
    """|FK(sigma^t) - p_hat^t|, m."""
    objective: Float[Array, ""]
    """S'(sigma^t) (Eq. 8)."""
    initial: Float[Array, " n"]
    """sigma_init (Eq. 6)."""
    num_steps: Int[Array, ""]
    """LM iterations."""
    reachable: Bool[Array, ""]
    """Whether a bounded configuration puts the TCP within ``reach_tolerance`` of the target."""


def arm_tcp(kin: ArmKinematics, q: Float[Array, " n"]) -> Float[Array, " 3"]:
    """TCP position of an arm chain in its base frame."""
    return chain_tcp(kin.chain, q)


def _arm_residuals(q, args):
    kin, ref, target, weights, tcp_weight = args
    return residuals(q, ref, arm_tcp(kin, q), target, kin.length, weights, tcp_weight)


# ----------------------------------------------------------------------------- LM (optimistix)


def _zeros_like_struct(tree):
    return jax.tree.map(
        lambda s: jnp.zeros(s.shape, s.dtype) if isinstance(s, jax.ShapeDtypeStruct) else s, tree
    )


class _BoundedDescentState(eqx.Module):
    f_info: Any
    y: Array


class BoundedDampedNewtonDescent(optx.AbstractDescent):
    """The LM step of Eq. 12, ``(mu I + J^T J) rho = -J^T s``, then projected onto the bounds.

    ``mode="project"`` (paper B) clips ``sigma + rho``; ``"active_set"`` first removes the
    joints that sit at a bound with the gradient pushing outwards from the step (their Jacobian
    columns), then clips; ``"none"`` leaves the step unbounded.
    """

    lower: Array
    upper: Array
    mode: str = eqx.field(static=True, default="project")
    tau: float = eqx.field(static=True, default=1e-3)

    def init(self, y, f_info_struct):
        return _BoundedDescentState(f_info=_zeros_like_struct(f_info_struct), y=y)

    def query(self, y, f_info, state):
        return _BoundedDescentState(f_info=f_info, y=y)

    def step(self, step_size, state):
        y = state.y
        jac = state.f_info.jac.as_matrix()
        r = state.f_info.residual
        grad = jac.T @ r
        if self.mode == "active_set":
            pinned = ((y <= self.lower) & (grad > 0)) | ((y >= self.upper) & (grad < 0))
            jac = jnp.where(pinned[None, :], 0.0, jac)
            grad = jnp.where(pinned, 0.0, grad)
        jtj = jac.T @ jac
        # mu = (1 / step_size) * tau max diag(J^T J): the search adapts the factor (Nielsen)
        tiny = jnp.finfo(y.dtype).tiny
        scale = jnp.maximum(self.tau * jnp.max(jnp.diagonal(jtj)), tiny)
        mu = scale / jnp.maximum(step_size, jnp.finfo(y.dtype).eps)
        rho = -_spd_solve(jtj + mu * jnp.eye(y.shape[-1], dtype=y.dtype), grad)
        if self.mode == "none":
            return rho, optx.RESULTS.successful
        return jnp.clip(y + rho, self.lower, self.upper) - y, optx.RESULTS.successful


def _spd_solve(a: Array, b: Array) -> Array:
    """``a^-1 b`` for a small symmetric positive definite ``a`` (the damped normal matrix, mu > 0) by
    an unrolled Cholesky factorisation: elementwise ops that XLA fuses (and vectorises over a vmap),
    where ``jnp.linalg.solve`` is a pivoted LU library call per matrix (measured slower per LM step)."""
    n = a.shape[-1]
    low = [[None] * n for _ in range(n)]
    for j in range(n):
        d = a[j, j] - sum(low[j][k] ** 2 for k in range(j))
        low[j][j] = jnp.sqrt(jnp.maximum(d, jnp.finfo(a.dtype).tiny))  # > 0 in exact arithmetic
        for i in range(j + 1, n):
            low[i][j] = (a[i, j] - sum(low[i][k] * low[j][k] for k in range(j))) / low[j][j]
    z = [None] * n
    for i in range(n):  # L z = b
        z[i] = (b[i] - sum(low[i][k] * z[k] for k in range(i))) / low[i][i]
    x = [None] * n
    for i in range(n - 1, -1, -1):  # L^T x = z
        x[i] = (z[i] - sum(low[k][i] * x[k] for k in range(i + 1, n))) / low[i][i]
    return jnp.stack(x)


class _DampingState(eqx.Module):
    factor: Array
    nu: Array


class NielsenDamping(optx.AbstractSearch):
    """Accept/reject and damping update of levmar (Nielsen 1999; Lourakis, paper B's [20]).

    The damping is ``mu = f tau max diag(J^T J)`` with ``f = 1`` at the start (levmar's
    ``mu_0``). With the gain ratio ``g = (actual reduction) / (reduction predicted by the linear
    model)``, a step with ``g > 0`` is accepted and ``f *= max(1/3, 1 - (2 g - 1)^3)``; otherwise
    it is rejected and ``f *= nu, nu *= 2``. The step size handed to the descent is ``1 / f``.
    """

    def init(self, y, f_info_struct):
        return _DampingState(factor=jnp.array(1.0, y.dtype), nu=jnp.array(2.0, y.dtype))

    def step(self, first_step, y, y_eval, f_info, f_eval_info, state):
        diff = y_eval - y
        jd = f_info.jac.mv(diff)
        predicted = -(jnp.dot(f_info.residual, jd) + 0.5 * jnp.dot(jd, jd))
        actual = f_info.as_min() - f_eval_info.as_min()
        ok = predicted > 0
        gain = actual / jnp.where(ok, predicted, 1.0)
        accept = first_step | (ok & (gain > 0))
        f_acc = state.factor * jnp.maximum(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
        factor = jnp.where(first_step, state.factor,
                           jnp.where(accept, f_acc, state.factor * state.nu))  # fmt: skip
        nu = jnp.where(accept, 2.0, 2.0 * state.nu)
        return 1.0 / factor, accept, optx.RESULTS.successful, _DampingState(factor=factor, nu=nu)


def _no_verbose(**kwargs):
    del kwargs


class BoundedLevenbergMarquardt(optx.AbstractGaussNewton):
    """Levenberg-Marquardt with bounds and paper B's termination, as an optimistix solver.

    Stops when ``S'(sigma) = |s|^2 < eps1`` or the next step ``|rho| < eps2``, or (``stop_below``,
    a traced value, 0 = off) as soon as ``S'(sigma) < stop_below``: a caller that only asks whether
    a level is reached needs no more (accepted LM steps only lower ``S'``).
    """

    rtol: float
    atol: float
    norm: Callable
    descent: BoundedDampedNewtonDescent
    search: NielsenDamping
    verbose: Callable
    eps1: float = eqx.field(static=True)
    eps2: float = eqx.field(static=True)
    stop_below: Array

    def __init__(self, lower, upper, *, mode: str = "project", eps1: float = 1e-14,
                 eps2: float = 1e-9, tau: float = 1e-3, stop_below=0.0):  # fmt: skip
        self.rtol = 0.0
        self.atol = 0.0
        self.norm = optx.max_norm
        self.descent = BoundedDampedNewtonDescent(jnp.asarray(lower), jnp.asarray(upper), mode, tau)
        self.search = NielsenDamping()
        self.verbose = _no_verbose
        self.eps1 = float(eps1)
        self.eps2 = float(eps2)
        self.stop_below = jnp.asarray(stop_below)

    def terminate(self, fn, y, args, options, state, tags):
        s_prime = jnp.sum(state.f_info.residual**2)
        step = jnp.sqrt(jnp.sum((state.y_eval - y) ** 2))
        small = (s_prime < self.eps1) | (s_prime < self.stop_below)
        done = jnp.invert(state.first_step) & (small | (step < self.eps2))
        return done, optx.RESULTS.successful


def bounded_least_squares(
    fn: Callable[[Array, Any], Array],
    y0: Float[Array, " n"],
    args: Any,
    lower: Float[Array, " n"],
    upper: Float[Array, " n"],
    *,
    bounds: str = "project",
    eps1: float = 1e-14,
    eps2: float = 1e-9,
    max_steps: int = 100,
    tau: float = 1e-3,
    stop_below: float | Array = 0.0,
) -> tuple[Float[Array, " n"], Int[Array, ""]]:
    """Minimise |fn(y, args)|^2 subject to lower <= y <= upper with bounded LM.

    Args:
        fn: residual function.
        y0: start (clipped into the bounds).
        args: passed to ``fn``.
        lower, upper: bounds (+-inf allowed; ``bounds="sin"`` treats infinite ones as free).
        bounds: ``"project"``, ``"active_set"`` or ``"sin"``.
        eps1, eps2, max_steps, tau: termination and damping (see :class:`SolverConfig`).
        stop_below: also stop once ``|fn|^2 < stop_below`` (may be traced; 0: off).

    Returns:
        (y, number of LM steps).
    """
    y0 = jnp.clip(y0, lower, upper)
    if bounds == "sin":
        finite = jnp.isfinite(lower) & jnp.isfinite(upper)
        mid = jnp.where(finite, 0.5 * (lower + upper), 0.0)
        half = jnp.where(finite, 0.5 * (upper - lower), 1.0)

        def to_y(u):
            return jnp.where(finite, mid + half * jnp.sin(u), u)

        u0 = jnp.where(finite, jnp.arcsin(jnp.clip((y0 - mid) / half, -1.0, 1.0)), y0)
        inf = jnp.full_like(y0, jnp.inf)
        solver = BoundedLevenbergMarquardt(-inf, inf, mode="none", eps1=eps1, eps2=eps2, tau=tau,
                                           stop_below=stop_below)  # fmt: skip
        sol = optx.least_squares(lambda u, a: fn(to_y(u), a), solver, u0, args,
                                 max_steps=max_steps, throw=False)  # fmt: skip
        return jnp.clip(to_y(sol.value), lower, upper), sol.stats["num_steps"]
    solver = BoundedLevenbergMarquardt(lower, upper, mode=bounds, eps1=eps1, eps2=eps2, tau=tau, stop_below=stop_below)
    sol = optx.least_squares(fn, solver, y0, args, max_steps=max_steps, throw=False)
    return jnp.clip(sol.value, lower, upper), sol.stats["num_steps"]


# ----------------------------------------------------------------------------- candidates


def _candidate_values(kin: ArmKinematics, frame: ArmFrame) -> tuple[Array, Array]:
    """(sigma_hat projected (Eq. 2), per-joint candidate values [n, 3] (Eqs. 3-5, clipped))."""
    lo, hi = kin.lower, kin.upper
    ref = jnp.clip(frame.reference, lo, hi)
    prev = jnp.clip(frame.previous, lo, hi)
    alpha = (frame.reference >= lo) & (frame.reference <= hi)  # Eq. 4
    delta = jnp.where(alpha, ref - prev, 0.0)
    values = jnp.clip(ref[:, None] + jnp.stack([-delta, jnp.zeros_like(delta), delta], -1),
                      lo[:, None], hi[:, None])  # fmt: skip
    return ref, values


def candidate_digits(n: int) -> np.ndarray:
    """int [3^n, n]: the candidate index table, joint 0 the most significant base-3 digit."""
    return np.array(list(itertools.product(range(3), repeat=n)), dtype=np.int32).reshape(-1, n)


def _grid_sum(terms: Array) -> Array:
    """sum_i terms[i, c_i] over the 3^n grid (c_0 most significant), as a flat [3^n] array."""
    n = terms.shape[0]
    out = terms[0]
    for i in range(1, n):
        out = (out[:, None] + terms[i][None, :]).reshape(-1)
    return out


def _split_grid(kin: ArmKinematics, values: Float[Array, "n 3"]) -> tuple[Array, Array, Array]:
    """The candidate grid split in the middle: ``(rot [A, 3, 3], pos [A, 3], pts [3, B])`` with
    ``TCP[a * B + b] = rot[a] @ pts[:, b] + pos[a]``.

    The first ``s = n // 2`` joints give ``A = 3^s`` rigid transforms (composed forwards), the
    others ``B = 3^(n-s)`` points in joint s-1's moved frame (:func:`retarget._chain.grid_tcps` of
    the sub-chain, from the tip backwards). Transforming the whole grid layer by layer instead
    spent its time on the large intermediate layers (measured 2-4x slower per frame).
    """
    chain = kin.chain
    s = chain.num_joints // 2
    dtype = values.dtype
    rot = jnp.eye(3, dtype=dtype)[None]  # index over joints 0..k-1, joint 0 most significant
    pos = jnp.zeros((1, 3), dtype)
    for k in range(s):
        f, axis, v = chain.fixed[k], chain.axes[k], values[k]
        pos = pos + _mv(rot, f[:3, 3])
        rot = _mm(rot, f[:3, :3])
        m = rot.shape[0]
        if chain.prismatic[k]:
            pos = (pos[:, None, :] + v[None, :, None] * _mv(rot, axis)[:, None, :]).reshape(3 * m, 3)
            rot = jnp.broadcast_to(rot[:, None], (m, 3, 3, 3)).reshape(3 * m, 3, 3)
        else:
            rot = _mm(rot[:, None], _rodrigues(axis, v)[None]).reshape(3 * m, 3, 3)
            pos = jnp.broadcast_to(pos[:, None, :], (m, 3, 3)).reshape(3 * m, 3)
    tail = SerialChain(fixed=chain.fixed[s:], axes=chain.axes[s:], tip=chain.tip, prismatic=chain.prismatic[s:])
    return rot, pos, grid_tcps(tail, values[s:])


def factored_candidate_tcps(kin: ArmKinematics, values: Float[Array, "n 3"]) -> Float[Array, "3 M"]:
    """TCP of every candidate of the grid ``values`` (3 per joint), exactly, without 3^n FKs
    (:func:`_split_grid`)."""
    rot, pos, pts = _split_grid(kin, values)
    tcp = (rot[:, :, 0, None] * pts[None, None, 0] + rot[:, :, 1, None] * pts[None, None, 1]
           + rot[:, :, 2, None] * pts[None, None, 2] + pos[:, :, None])  # (A, 3, B)  # fmt: skip
    return jnp.moveaxis(tcp, 1, 0).reshape(3, -1)


def _candidate_sq_distances(kin: ArmKinematics, values: Float[Array, "n 3"], target: Array) -> Float[Array, "A B"]:
    """|TCP - target|^2 of every candidate, [A, B] (flat index a * B + b), without forming the TCPs:
    with ``g = pos[a] - target`` and ``rot[a]`` orthonormal,
    ``|rot p + g|^2 = |p|^2 + |g|^2 + 2 (rot^T g) . p`` (3 multiply-adds per candidate)."""
    rot, pos, pts = _split_grid(kin, values)
    g = pos - target
    u = jnp.sum(rot * g[:, :, None], axis=1)  # rot^T g, (A, 3)
    cross = u[:, 0, None] * pts[None, 0] + u[:, 1, None] * pts[None, 1] + u[:, 2, None] * pts[None, 2]
    return jnp.sum(pts * pts, axis=0)[None, :] + jnp.sum(g * g, axis=1)[:, None] + 2.0 * cross


def candidate_scores(
    kin: ArmKinematics, frame: ArmFrame, tcp_weight: float = 1.0, method: str = "factored"
) -> tuple[Float[Array, "M n"] | None, Float[Array, " M"], Float[Array, "n 3"], Float[Array, " n"]]:
    """Eq. 6 score S(sigma^j) - |sigma_hat - sigma^j| of all 3^n candidates.

    Returns:
        (candidates [M, n] for ``method="vmap"`` else None, scores [M], per-joint values [n, 3],
        projected reference).
    """
    ref, values = _candidate_values(kin, frame)
    n = ref.shape[0]
    if method == "vmap":
        digits = jnp.asarray(candidate_digits(n))
        cands = jnp.take_along_axis(values[None, :, :], digits[:, :, None], axis=2)[..., 0]
        tcps = jax.vmap(lambda q: arm_tcp(kin, q))(cands)
        s = jax.vmap(lambda q, p: similarity(q, ref, p, frame.target, kin.length, frame.weights,
                                             tcp_weight))(cands, tcps)  # fmt: skip
        dist = jnp.sqrt(jnp.sum((ref[None, :] - cands) ** 2, axis=-1))
        return cands, s - dist, values, ref
    d = values - ref[:, None]  # [n, 3]
    h = n // 2  # the split of _split_grid: separable sums as [A, 1] + [1, B]

    def split_sum(terms):
        head = _grid_sum(terms[:h]) if h else jnp.zeros(1, terms.dtype)
        return head[:, None] + _grid_sum(terms[h:])[None, :]

    joint = split_sum(frame.weights[:, None] * d * d) / (n * math.pi**2)
    tcp = tcp_weight * _candidate_sq_distances(kin, values, frame.target) / (3.0 * (2.0 * kin.length) ** 2)
    dist = jnp.sqrt(split_sum(d * d))
    return None, (2.0 - joint - tcp - dist).reshape(-1), values, ref


def initial_estimate(
    kin: ArmKinematics, frame: ArmFrame, tcp_weight: float = 1.0, method: str = "factored",
    extra: Float[Array, " n"] | None = None,
) -> Float[Array, " n"]:  # fmt: skip
    """sigma_init of Eq. 6 (``method="none"``: the projected reference).

    ``extra``, when given (the previous frame's solution online), competes with the candidates
    under the same score.
    """
    if method == "none":
        best = jnp.clip(frame.reference, kin.lower, kin.upper)
    else:
        cands, scores, values, ref = candidate_scores(kin, frame, tcp_weight, method)
        j = jnp.argmax(scores)
        if cands is not None:
            best = cands[j]
        else:
            n = values.shape[0]
            digits = (j // (3 ** jnp.arange(n - 1, -1, -1))) % 3
            best = jnp.take_along_axis(values, digits[:, None], axis=1)[:, 0]
    if extra is None:
        return best
    ref = jnp.clip(frame.reference, kin.lower, kin.upper)

    def score(q):
        s = similarity(q, ref, arm_tcp(kin, q), frame.target, kin.length, frame.weights, tcp_weight)
        return s - jnp.sqrt(jnp.sum((ref - q) ** 2))

    extra = jnp.clip(extra, kin.lower, kin.upper)
    return jnp.where(score(extra) > score(best), extra, best)


# ----------------------------------------------------------------------------- the solve


def reach_bound(kin: ArmKinematics) -> tuple[Array, Array]:
    """(centre, radius): no configuration puts the TCP farther than ``radius`` from ``centre`` (the
    first joint's origin). Each revolute joint turns about an axis through its frame origin, so the
    distance between consecutive joint origins (and from the last to the tip) is fixed and the
    triangle inequality bounds the reach; a prismatic joint leaves it unbounded (inf)."""
    f = kin.chain.fixed
    radius = jnp.sum(jnp.linalg.norm(f[1:, :3, 3], axis=-1)) + jnp.linalg.norm(kin.chain.tip)
    if any(kin.chain.prismatic):
        radius = jnp.asarray(jnp.inf, f.dtype)
    return f[0, :3, 3], radius


def reach_gap(kin: ArmKinematics, target: Array) -> Array:
    """How far ``target`` lies outside the ball of :func:`reach_bound` (m; negative inside): a
    lower bound on its distance from every configuration's TCP."""
    centre, radius = reach_bound(kin)
    return jnp.sqrt(jnp.sum((target - centre) ** 2)) - radius


def beyond_reach(kin: ArmKinematics, target: Array, tol: float) -> Array:
    """Whether ``target`` is provably more than ``tol`` away from every configuration (:func:`reach_gap`)."""
    return reach_gap(kin, target) > tol


def _position_error(kin: ArmKinematics, target: Array, q0: Array, config: SolverConfig) -> Array:
    """TCP distance a bounded pure-position LM (zero joint weights) reaches from ``q0``; it stops
    early once within ``reach_tolerance`` (all the reachability check asks)."""
    zero = jnp.zeros_like(q0)
    args = (kin, q0, target, zero, 1.0)
    # S' = |p - target|^2 / (12 l^2) here (tcp weight 1, joint weights 0); the factor keeps the
    # early stop strictly inside the tolerance despite rounding
    level = (config.reach_tolerance * (1.0 - 1e-9)) ** 2 / (12.0 * kin.length**2)
    q, _ = bounded_least_squares(_arm_residuals, q0, args, kin.lower, kin.upper,
                                 bounds="active_set", eps1=config.eps1, eps2=config.eps2,
                                 max_steps=config.max_steps, tau=config.damping_tau, stop_below=level)  # fmt: skip
    return jnp.sqrt(jnp.sum((arm_tcp(kin, q) - target) ** 2))


def _mid_range(kin: ArmKinematics) -> Array:
    return jnp.where(jnp.isfinite(kin.lower) & jnp.isfinite(kin.upper), 0.5 * (kin.lower + kin.upper), 0.0)


def reach_distance(kin: ArmKinematics, target: Array, start: Array, config: SolverConfig) -> Array:
    """How close a bounded configuration gets the TCP to ``target`` (m), as far as the
    reachability check looks: a bounded pure-position LM from ``start`` and, when that stays
    farther than ``reach_tolerance``, from the middle of the joint ranges (two starts: a single
    local solve can stop in a local minimum); the better of the two. A solve stops once within
    ``reach_tolerance``; for targets beyond :func:`reach_bound` (by more than the tolerance) the
    bound's gap is returned, a lower bound, without solving."""
    tol = config.reach_tolerance
    gap = reach_gap(kin, target)

    def solve():
        d1 = _position_error(kin, target, start, config)
        return jax.lax.cond(d1 <= tol, lambda: d1,
                            lambda: jnp.minimum(d1, _position_error(kin, target, _mid_range(kin), config)))  # fmt: skip

    return jax.lax.cond(gap > tol, lambda: gap.astype(start.dtype), solve)


def reachable(kin: ArmKinematics, target: Array, start: Array, error: Array, config: SolverConfig) -> Array:
    """Whether ``target`` is within ``reach_tolerance`` of a bounded configuration (see module)."""
    tol = config.reach_tolerance
    if not config.check_reachability:
        return error <= tol
    return jax.lax.cond(error <= tol, lambda: jnp.array(True),
                        lambda: reach_distance(kin, target, start, config) <= tol)  # fmt: skip


def escalates(config: SolverConfig) -> bool:
    """Whether ``config`` turns the goal-directed re-solve on."""
    return math.isfinite(config.tcp_tolerance) and config.max_escalations > 0


def lm_only(config: SolverConfig) -> SolverConfig:
    """``config`` with the reachability check and the re-solve off (Eqs. 2-12 alone)."""
    return dataclasses.replace(config, check_reachability=False, tcp_tolerance=math.inf)


def solve_arm(
    config: SolverConfig, kin: ArmKinematics, frame: ArmFrame, warm: Float[Array, " n"] | None = None
) -> ArmSolution:
    """Paper B, Sec. V for one arm and frame: Eq. 2-6 initial estimate, then bounded LM (Eq. 7-12).

    Args:
        config: solver settings.
        kin: the arm.
        frame: reference, previous reference, target, weights.
        warm: previous solution (online), scored with the candidates when ``config.warm_start``.

    Returns:
        The :class:`ArmSolution`.
    """
    extra = warm if (warm is not None and config.warm_start) else None
    init = initial_estimate(kin, frame, config.tcp_weight, config.candidates, extra)
    q, steps = _lm(config, kin, frame, init, config.tcp_weight)
    return finish_arm(config, kin, frame, q, init, steps)


def finish_arm(config: SolverConfig, kin: ArmKinematics, frame: ArmFrame, q: Array, init: Array,
               steps: Array) -> ArmSolution:  # fmt: skip
    """From the LM optimum ``q`` of Eq. 8 to the :class:`ArmSolution`: the reachability check (when
    the optimum misses by more than ``reach_tolerance``) and then the goal-directed re-solve
    (:func:`escalate`), which only runs when the check found a bounded configuration within
    ``tcp_tolerance`` of the target: otherwise no re-solve can meet the tolerance, and Eq. 8's
    optimum stands (measured on Bandai's right-hand wave, 41 % of its frames out of ARMAR-IIIb's
    joint ranges: the rounds brought the hand 8 mm nearer for a 130 mm miss, and cost half the
    frame's solve time)."""
    err = jnp.sqrt(jnp.sum((arm_tcp(kin, q) - frame.target) ** 2))
    tol = config.reach_tolerance
    if config.check_reachability:
        dist = jax.lax.cond(err <= tol, lambda: err, lambda: reach_distance(kin, frame.target, q, config))
        gate = dist <= config.tcp_tolerance
    else:
        dist, gate = err, jnp.array(True)
    if escalates(config):
        q, steps = escalate(config, kin, frame, q, steps, gate)
    sol = _solution(config, kin, frame, q, init, steps)
    return sol._replace(reachable=(sol.tcp_error <= tol) | (dist <= tol))


def _lm(config: SolverConfig, kin: ArmKinematics, frame: ArmFrame, start: Array, tcp_weight) -> tuple[Array, Array]:
    ref = jnp.clip(frame.reference, kin.lower, kin.upper)
    args = (kin, ref, frame.target, frame.weights, tcp_weight)
    return bounded_least_squares(_arm_residuals, start, args, kin.lower, kin.upper,
                                 bounds=config.bounds, eps1=config.eps1, eps2=config.eps2,
                                 max_steps=config.max_steps, tau=config.damping_tau)  # fmt: skip


def escalate(config: SolverConfig, kin: ArmKinematics, frame: ArmFrame, q: Array, steps: Array,
             gate: Array | bool = True) -> tuple[Array, Array]:  # fmt: skip
    """Re-solve with a raised TCP weight while the TCP misses by more than ``tcp_tolerance`` and
    the previous round brought it at least ``escalation_min_gain`` closer (the goal-directed
    extension of :class:`SolverConfig`; a ``while_loop``, usually 0 rounds); none when ``gate``
    is false."""

    def err(q):
        return jnp.sqrt(jnp.sum((arm_tcp(kin, q) - frame.target) ** 2))

    def cond(c):
        _, _, k, _, e, gain = c
        return (k < config.max_escalations) & (e > config.tcp_tolerance) & (gain >= config.escalation_min_gain)

    def body(c):
        q, s, k, w, e, _ = c
        w = w * config.tcp_escalation
        q, s2 = _lm(config, kin, frame, q, w)
        e2 = err(q)
        return q, s + s2, k + 1, w, e2, e - e2

    w0 = jnp.asarray(config.tcp_weight, q.dtype)
    inf = jnp.asarray(jnp.inf, q.dtype)
    e0 = jnp.where(gate, err(q), -inf)  # -inf: no round
    q, steps, _, _, _, _ = jax.lax.while_loop(cond, body, (q, steps, jnp.array(0), w0, e0, inf))
    return q, steps


def _solution(config: SolverConfig, kin: ArmKinematics, frame: ArmFrame, q: Array, init: Array,
              steps: Array) -> ArmSolution:  # fmt: skip
    ref = jnp.clip(frame.reference, kin.lower, kin.upper)
    tcp = arm_tcp(kin, q)
    err = jnp.sqrt(jnp.sum((tcp - frame.target) ** 2))
    r = _arm_residuals(q, (kin, ref, frame.target, frame.weights, config.tcp_weight))
    return ArmSolution(q=q, tcp=tcp, tcp_error=err, objective=jnp.sum(r * r), initial=init,
                       num_steps=steps, reachable=err <= config.reach_tolerance)  # fmt: skip


def stackable(kins: tuple[ArmKinematics, ...]) -> bool:
    """Whether arms share one chain structure (so that :func:`solve_arms` can vmap over them)."""
    defs = {jax.tree_util.tree_structure(k) for k in kins}
    shapes = {tuple(x.shape for x in jax.tree_util.tree_leaves(k)) for k in kins}
    return len(defs) == 1 and len(shapes) == 1


def solve_arms(
    config: SolverConfig,
    kins: tuple[ArmKinematics, ...],
    frames: tuple[ArmFrame, ...],
    warm: Array | None = None,
    solver: Callable = None,
    vmap_arms: bool = True,
) -> ArmSolution:
    """``solver`` (default :func:`solve_arm`) for every arm of one frame, stacked over arms.

    Arms with one chain structure are vmapped (unless ``vmap_arms=False``: one frame at a time, the
    arms solved one after the other do not iterate as long as the slower one); the reachability
    check and the re-solve (:func:`finish_arm`) run after the vmap, one ``lax.cond`` per arm, so
    that the pure-position solve only runs for arms that miss their target (under vmap a cond
    would run both branches).
    """
    fn = solve_arm if solver is None else solver
    warm_of = lambda a: None if warm is None else warm[a]  # noqa: E731
    stack = lambda xs: jax.tree.map(lambda *v: jnp.stack(v), *xs)  # noqa: E731
    if not (vmap_arms and len(kins) > 1 and stackable(kins)):
        return stack([fn(config, k, f, warm_of(a)) for a, (k, f) in enumerate(zip(kins, frames))])
    inner = lm_only(config)
    if warm is None:
        sol = jax.vmap(lambda k, f: fn(inner, k, f))(stack(kins), stack(frames))
    else:
        sol = jax.vmap(lambda k, f, w: fn(inner, k, f, w))(stack(kins), stack(frames), warm)
    arm = lambda a: jax.tree.map(lambda x: x[a], sol)  # noqa: E731
    if fn is solve_arm:
        return stack([finish_arm(config, k, f, arm(a).q, arm(a).initial, arm(a).num_steps)
                      for a, (k, f) in enumerate(zip(kins, frames))])  # fmt: skip
    if config.check_reachability:
        reach = [reachable(k, f.target, sol.q[a], sol.tcp_error[a], config)
                 for a, (k, f) in enumerate(zip(kins, frames))]  # fmt: skip
        sol = sol._replace(reachable=jnp.stack(reach))
    return sol
