r"""Discrete dynamic movement primitives (Ijspeert et al. 2013) for any number of DoF.

Equations (per DoF; ``y`` position, ``z = tau * dy/dt`` scaled velocity, ``x`` phase):

    canonical system      tau * dx/dt = -alpha_x * x,            x(t) = exp(-alpha_x * t / tau)
    basis functions       psi_i(x) = exp(-h_i (x - c_i)^2),       phi_i = psi_i / sum_j psi_j
    forcing term          f(x) = x * sum_i phi_i(x) w_i
    transformation        tau * dz/dt = alpha_z (beta_z (g - y) - z) - s_h K (g - y0) x
                                        + M(y0, g) f(x) + C(y, z)
                          tau * dy/dt = z                  (Ijspeert et al. 2013, Sec. 2.1)

with ``K = alpha_z * beta_z``. The weights ``w`` are stored in the units of ``y`` for the
demonstration itself, so that ``M = I`` (and ``s_h = 0``) reproduces the demonstration; the goal
scaling variant decides how ``M`` (a D x D matrix) and ``s_h`` change with a new start ``y0'`` and
goal ``g'``. With ``u = g - y0`` the demonstrated and ``u' = g' - y0'`` the new displacement:

* ``"original"`` (Ijspeert et al. 2013, forcing term scaled by ``g - y0``): ``M = diag(u' / u)``,
  ``s_h = 0``. The forcing term of every DoF is multiplied by that DoF's own amplitude ratio.
  Exact for movements that are scaled copies per axis, but an axis with a small demonstrated
  displacement multiplies everything that axis did by ``u'_d / u_d``: 20 mm demonstrated and
  0.32 m asked gives 16, so a 150 mm bump becomes 2.4 m; a sign change of ``u'_d`` mirrors the
  shape. ``u_d`` is floored at ``eps`` (keeping its sign) only so that nothing divides by zero;
  implemented as ``M = diag(1 + (u' - u) / u)``, the identity for the demonstration itself.
* ``"hoffmann"`` (Hoffmann et al. 2009; Pastor et al. 2009):
  ``tau dz/dt = K (g - y) - alpha_z z - K (g - y0) x + K f(x)``, i.e. ``M = I`` and ``s_h = 1``
  (we absorb ``K`` into ``f``). The forcing term does not depend on the goal at all: no
  excursions for any goal, invariant under rotations and sign changes, but the part of the
  forcing term that shaped the demonstrated approach (e.g. a minimum-jerk timing law) is not
  scaled with the new displacement, so far goals are approached along the spring's own profile
  behind a goal that moves as ``g - (g - y0) x``, and arrive late (in the benchmark protocol,
  7 to 13 mm short at ``t = tau`` for goals 0.3 m away).
* ``"scaled"`` (default; our formula for the deliverable's "appropriate scaling of the nonlinear
  part", which the report does not spell out):

      M = I + (u' - u) u^T / max(u^T u, eps^2),      s_h = 0.

  ``M`` is the smallest change of the identity (in the Frobenius norm) that maps the demonstrated
  displacement onto the new one, ``M u = u'`` (for ``|u| >= eps``). The forcing term splits into
  the part along ``u`` -- the transport of the demonstration, which is scaled with the new
  displacement exactly as the original variant scales it, so the new movement keeps the
  demonstrated timing law and reaches a far goal in the given time ``tau`` -- and the part
  orthogonal to ``u`` (detours, via points, bumps), which is kept as demonstrated, in metres,
  as the Hoffmann form keeps it. Near the demonstrated goal ``M -> I`` and the reproduction stays
  close to the demonstration (the deviation grows linearly with ``|g' - g|``); far away the
  transport dominates and the goal is still reached at ``t = tau``. Only ``|u|`` (the whole
  movement, not one axis) appears in a denominator, so small or sign-changing per-axis
  displacements are harmless.

References:
    A. J. Ijspeert, J. Nakanishi, H. Hoffmann, P. Pastor, S. Schaal, "Dynamical movement
    primitives: learning attractor models for motor behaviors", Neural Computation 25(2), 2013.
    H. Hoffmann, P. Pastor, D.-H. Park, S. Schaal, "Biologically-inspired dynamical systems for
    movement generation: automatic real-time goal adaptation and obstacle avoidance", ICRA 2009.
    P. Pastor, H. Hoffmann, T. Asfour, S. Schaal, "Learning and generalization of motor skills by
    learning from demonstration", ICRA 2009.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._checks import as_float_array, check_demonstration, check_vector, float_leaf
from ._derivatives import local_polynomial_derivatives


VARIANTS = ("original", "hoffmann", "scaled")
INTEGRATORS = ("rk4", "euler")
METHODS = ("lstsq", "lwr")
#: phase at t = tau equals 0.01
DEFAULT_ALPHA_X = math.log(100.0)


class DMP(eqx.Module):
    """A discrete DMP: learned weights, the demonstration's start, goal and duration, and config.

    The arrays are the pytree leaves (differentiable, vmappable); everything else is static.
    """

    weights: Float[Array, "N D"] = eqx.field(converter=float_leaf)
    """Forcing-term weights ``w_i`` (units of ``y``), one row per basis function."""
    start: Float[Array, " D"] = eqx.field(converter=float_leaf)
    """Start ``y0`` of the demonstration (reference for goal scaling; default rollout start)."""
    goal: Float[Array, " D"] = eqx.field(converter=float_leaf)
    """Goal ``g`` of the demonstration (reference for goal scaling; default rollout goal)."""
    tau: Float[Array, ""] = eqx.field(converter=float_leaf)
    """Duration of the demonstration (s); the default temporal scaling factor."""
    variant: str = eqx.field(static=True, default="scaled")
    """Goal scaling: ``"original"``, ``"hoffmann"`` or ``"scaled"`` (module docstring)."""
    alpha_z: float = eqx.field(static=True, default=25.0)
    """Damping gain of the transformation system (Ijspeert 2013: 25)."""
    beta_z: float = eqx.field(static=True, default=6.25)
    """Spring gain; ``alpha_z / 4`` makes the system critically damped."""
    alpha_x: float = eqx.field(static=True, default=DEFAULT_ALPHA_X)
    """Canonical-system gain; the default makes ``x(tau) = 0.01``."""
    overlap: float = eqx.field(static=True, default=0.05)
    """Value of a basis function at its neighbour's centre (in time); sets the widths ``h_i``."""
    eps: float = eqx.field(static=True, default=1e-3)
    """Smallest displacement (units of ``y``) divided by in the goal scaling."""

    def __check_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        if jnp.ndim(self.weights) != 2:
            raise ValueError(
                f"weights must be (num_basis, num_dofs), got {jnp.shape(self.weights)}"
            )
        d = jnp.shape(self.weights)[1]
        for name in ("start", "goal"):
            if jnp.shape(getattr(self, name)) != (d,):
                raise ValueError(
                    f"{name} must have shape ({d},), got {jnp.shape(getattr(self, name))}"
                )
        if not 0.0 < self.overlap < 1.0:
            raise ValueError(f"overlap must be in (0, 1), got {self.overlap}")

    @property
    def num_basis(self) -> int:
        """Number of Gaussian basis functions ``N``."""
        return self.weights.shape[0]

    @property
    def num_dofs(self) -> int:
        """Number of degrees of freedom ``D``."""
        return self.weights.shape[1]


class Trajectory(NamedTuple):
    """A rollout sampled at ``t``."""

    t: Float[Array, " T"]
    """Sample times (s), starting at 0."""
    y: Float[Array, "T D"]
    """Positions."""
    yd: Float[Array, "T D"]
    """Velocities ``dy/dt``."""
    ydd: Float[Array, "T D"]
    """Accelerations ``d^2y/dt^2``."""


# --------------------------------------------------------------------------------------------
# canonical system and basis functions


def basis_centers_and_widths(
    num_basis: int, alpha_x: float = DEFAULT_ALPHA_X, overlap: float = 0.05
) -> tuple[np.ndarray, np.ndarray]:
    """Centres ``c_i`` and widths ``h_i`` of the Gaussian basis in phase space.

    The centres are equally spaced in time, ``c_i = exp(-alpha_x * i / (N - 1))``. Each basis
    function, seen as a function of normalised time ``s = t / tau``, is a Gaussian of standard
    deviation ``sigma = k / (N - 1)`` with ``exp(-1 / (2 k^2)) = overlap``; since
    ``x - c_i ~ -alpha_x c_i (s - s_i)`` this gives ``h_i = 1 / (2 sigma^2 alpha_x^2 c_i^2)``.

    Args:
        num_basis: ``N`` (at least 2).
        alpha_x: canonical-system gain.
        overlap: value of a basis function at its neighbour's centre, in (0, 1).

    Returns:
        ``(centers, widths)``, NumPy float64 arrays of length ``N``.
    """
    if num_basis < 2:
        raise ValueError(f"num_basis must be >= 2, got {num_basis}")
    s = np.linspace(0.0, 1.0, num_basis)
    centers = np.exp(-alpha_x * s)
    k2 = 1.0 / (2.0 * math.log(1.0 / overlap))
    sigma2 = k2 / (num_basis - 1) ** 2
    widths = 1.0 / (2.0 * sigma2 * alpha_x**2 * centers**2)
    return centers, widths


def phase(t: ArrayLike, tau: ArrayLike, alpha_x: float = DEFAULT_ALPHA_X) -> Array:
    """Closed-form canonical system ``x(t) = exp(-alpha_x t / tau)`` (Ijspeert et al. 2013)."""
    return jnp.exp(-alpha_x * jnp.asarray(t) / tau)


def normalized_basis(
    x: Float[ArrayLike, ""], centers: Float[ArrayLike, " N"], widths: Float[ArrayLike, " N"]
) -> Float[Array, " N"]:
    """``phi_i(x) = psi_i(x) / sum_j psi_j(x)``, computed as a softmax (no 0/0 for small x)."""
    x = jnp.asarray(x)
    return jax.nn.softmax(-jnp.asarray(widths) * (x - jnp.asarray(centers)) ** 2)


def forcing_term(dmp: DMP, x: Float[ArrayLike, ""]) -> Float[Array, " D"]:
    """The learned forcing term ``f(x) = x * phi(x)^T W`` in the demonstration frame."""
    return _forcing(dmp.weights, x, dmp.alpha_x, dmp.overlap)


def _forcing(weights, x, alpha_x, overlap):
    c, h = basis_centers_and_widths(weights.shape[0], alpha_x, overlap)
    x = jnp.asarray(x, weights.dtype)
    return x * (normalized_basis(x, jnp.asarray(c, weights.dtype), jnp.asarray(h, weights.dtype))
                @ weights)  # fmt: skip


# --------------------------------------------------------------------------------------------
# goal scaling


class GoalScaling(NamedTuple):
    """``M = diag(diagonal) + outer(shift, direction)`` and the Hoffmann coefficient ``s_h``."""

    diagonal: Float[Array, " D"]
    shift: Float[Array, " D"]
    direction: Float[Array, " D"]
    hoffmann: Float[Array, ""]


def goal_scaling(
    dmp: DMP, start: Float[ArrayLike, " D"], goal: Float[ArrayLike, " D"]
) -> GoalScaling:
    """The factors of the goal-scaling matrix ``M(y0', g')`` of ``dmp.variant``.

    Args:
        dmp: the primitive (its ``start``/``goal`` are the demonstrated ones).
        start: new start ``y0'``.
        goal: new goal ``g'``.

    Returns:
        A :class:`GoalScaling`; see the module docstring for the formulas.
    """
    u = dmp.goal - dmp.start
    du = (jnp.asarray(goal) - jnp.asarray(start)) - u
    ones, zeros = jnp.ones_like(u), jnp.zeros_like(u)
    no, yes = jnp.zeros((), u.dtype), jnp.ones((), u.dtype)
    if dmp.variant == "original":
        u_safe = jnp.where(jnp.abs(u) >= dmp.eps, u, jnp.where(u < 0, -dmp.eps, dmp.eps))
        return GoalScaling(ones + du / u_safe, zeros, zeros, no)
    if dmp.variant == "hoffmann":
        return GoalScaling(ones, zeros, zeros, yes)
    direction = u / jnp.maximum(jnp.sum(u * u), dmp.eps**2)
    return GoalScaling(ones, du, direction, no)


_goal_scaling_jit = eqx.filter_jit(goal_scaling)


def goal_scaling_matrix(
    dmp: DMP, start: Float[ArrayLike, " D"], goal: Float[ArrayLike, " D"]
) -> Float[Array, "D D"]:
    """The D x D matrix ``M(y0', g')`` that multiplies the forcing term (module docstring)."""
    s = goal_scaling(dmp, start, goal)
    return jnp.diag(s.diagonal) + jnp.outer(s.shift, s.direction)


# --------------------------------------------------------------------------------------------
# learning


def _trapezoid_weights(times: Array) -> Array:
    """Quadrature weights so that sums over samples approximate integrals over time (mean 1)."""
    dt = jnp.diff(times)
    w = jnp.concatenate([dt[:1], dt[:-1] + dt[1:], dt[-1:]]) * 0.5
    return w / jnp.mean(w)


def forcing_targets(
    times: Float[Array, " T"],
    positions: Float[Array, "T D"],
    velocities: Float[Array, "T D"],
    accelerations: Float[Array, "T D"],
    *,
    variant: str,
    alpha_z: float,
    beta_z: float,
    alpha_x: float,
) -> tuple[Float[Array, " T"], Float[Array, "T D"]]:
    """Phase and target forcing term of a demonstration (Ijspeert et al. 2013).

    ``f_target = tau^2 ydd - alpha_z (beta_z (g - y) - tau yd) [+ K (g - y0) x for hoffmann]``.
    ``variant`` may also be the Hoffmann coefficient itself (0 or 1, possibly traced).

    Returns:
        ``(x, f_target)`` at the sample times.
    """
    tau = times[-1] - times[0]
    x = phase(times - times[0], tau, alpha_x)
    y0, g = positions[0], positions[-1]
    k = alpha_z * beta_z
    f = tau**2 * accelerations - alpha_z * (beta_z * (g - positions) - tau * velocities)
    hoffmann = (1.0 if variant == "hoffmann" else 0.0) if isinstance(variant, str) else variant
    return x, f + hoffmann * k * (g - y0) * x[:, None]


@jax.jit(static_argnames=("method", "regularization"))
def fit_weights(
    x: Float[Array, " T"],
    targets: Float[Array, "T D"],
    *,
    centers: Float[Array, " N"],
    widths: Float[Array, " N"],
    method: str = "lstsq",
    sample_weights: Float[Array, " T"] | None = None,
    regularization: float = 1e-10,
) -> Float[Array, "N D"]:
    """Weights of ``f(x) = x phi(x)^T W`` that fit ``targets`` at phases ``x``.

    Args:
        x: phases of the samples.
        targets: target forcing term at each sample.
        centers: basis centres ``c_i``.
        widths: basis widths ``h_i``.
        method: ``"lstsq"``: batch (ridge) least squares over all samples jointly;
            ``"lwr"``: locally weighted regression, one weighted fit per basis function,
            ``w_i = sum_t psi_i x f / sum_t psi_i x^2`` (Ijspeert et al. 2013).
        sample_weights: quadrature weights per sample (default: all 1).
        regularization: ridge coefficient added to the unit diagonal of the column-scaled
            normal matrix.

    Returns:
        ``W``, one row per basis function.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    omega = jnp.ones_like(x) if sample_weights is None else sample_weights
    if method == "lwr":
        psi = jnp.exp(-widths[None, :] * (x[:, None] - centers[None, :]) ** 2)  # (T, N)
        num = (psi * (omega * x)[:, None]).T @ targets  # (N, D)
        den = jnp.sum(psi * (omega * x * x)[:, None], axis=0)  # (N,)
        tiny = jnp.finfo(den.dtype).tiny
        return num / jnp.maximum(den, tiny)[:, None]
    design = x[:, None] * jax.vmap(normalized_basis, in_axes=(0, None, None))(x, centers, widths)
    # normal equations with Jacobi (column) scaling: the scaled Gram matrix has a unit diagonal
    # and a condition number set by the basis overlap only, not by the decay of x
    gram = design.T @ (omega[:, None] * design)
    rhs = design.T @ (omega[:, None] * targets)
    d = jnp.sqrt(jnp.maximum(jnp.diag(gram), jnp.finfo(gram.dtype).tiny))
    n = gram.shape[0]
    scaled = gram / (d[:, None] * d[None, :]) + regularization * jnp.eye(n, dtype=gram.dtype)
    chol = jnp.linalg.cholesky(scaled)
    return jax.scipy.linalg.cho_solve((chol, True), rhs / d[:, None]) / d[:, None]


def learn_dmp(
    times: Float[ArrayLike, " T"],
    positions: Float[ArrayLike, "T D"],
    *,
    num_basis: int = 50,
    method: str = "lstsq",
    variant: str = "scaled",
    alpha_z: float = 25.0,
    beta_z: float | None = None,
    alpha_x: float = DEFAULT_ALPHA_X,
    overlap: float = 0.05,
    eps: float = 1e-3,
    regularization: float = 1e-10,
    half_window: int = 2,
    degree: int = 3,
) -> DMP:
    """Learn a DMP from one demonstration sampled at any (also non-uniform) rate.

    Velocities and accelerations come from local polynomial fits
    (:func:`local_polynomial_derivatives`); the samples are weighted by their share of the time
    axis, so dense and sparse parts of a non-uniform recording count by duration, not by count.

    Args:
        times: strictly increasing time stamps (s); the duration ``tau = t[-1] - t[0]``.
        positions: samples, ``(T, D)``; start = first row, goal = last row.
        num_basis: number of Gaussian basis functions ``N`` (``T >= N`` is required).
        method: ``"lstsq"`` (batch least squares) or ``"lwr"`` (locally weighted regression).
        variant: goal scaling variant, see :class:`DMP`.
        alpha_z: transformation-system gain.
        beta_z: spring gain (default ``alpha_z / 4``, critically damped).
        alpha_x: canonical-system gain.
        overlap: basis overlap, see :func:`basis_centers_and_widths`.
        eps: smallest displacement divided by in the goal scaling.
        regularization: relative ridge coefficient of ``"lstsq"``.
        half_window: half window of the derivative fits.
        degree: polynomial degree of the derivative fits.

    Returns:
        The learned :class:`DMP`.
    """
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if num_basis < 2:
        raise ValueError(f"num_basis must be >= 2, got {num_basis}")
    beta_z = alpha_z / 4.0 if beta_z is None else beta_z
    times, positions = check_demonstration(
        times, positions, min_samples=max(num_basis, 2 * half_window + 1), name="demonstration"
    )
    dtype = jnp.result_type(times, positions)
    times, positions = times.astype(dtype), positions.astype(dtype)
    weights = _learn_weights_jit(
        times, positions, jnp.asarray(1.0 if variant == "hoffmann" else 0.0, dtype),
        num_basis=num_basis, method=method, alpha_z=float(alpha_z), beta_z=float(beta_z),
        alpha_x=float(alpha_x), overlap=float(overlap), regularization=float(regularization),
        half_window=half_window, degree=degree,
    )  # fmt: skip
    return DMP(
        weights=weights, start=positions[0], goal=positions[-1], tau=times[-1] - times[0],
        variant=variant, alpha_z=float(alpha_z), beta_z=float(beta_z), alpha_x=float(alpha_x),
        overlap=float(overlap), eps=float(eps),
    )  # fmt: skip


@jax.jit(
    static_argnames=(
        "num_basis", "method", "alpha_z", "beta_z", "alpha_x", "overlap", "regularization",
        "half_window", "degree",
    )
)  # fmt: skip
def _learn_weights_jit(
    times, positions, hoffmann, *, num_basis, method, alpha_z, beta_z, alpha_x, overlap,
    regularization, half_window, degree,
):  # fmt: skip
    # one compiled program for all variants: the Hoffmann term enters as a traced coefficient
    dtype = positions.dtype
    vel, acc = local_polynomial_derivatives(
        times, positions, half_window=half_window, degree=degree
    )
    x, f = forcing_targets(
        times, positions, vel, acc, variant=hoffmann, alpha_z=alpha_z, beta_z=beta_z,
        alpha_x=alpha_x,
    )  # fmt: skip
    c, h = basis_centers_and_widths(num_basis, alpha_x, overlap)
    return fit_weights(
        x, f, centers=jnp.asarray(c, dtype), widths=jnp.asarray(h, dtype), method=method,
        sample_weights=_trapezoid_weights(times), regularization=regularization,
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# rollout


def _resolve(dmp: DMP, start, goal, tau, start_velocity):
    d = dmp.num_dofs
    dtype = dmp.weights.dtype
    start = dmp.start if start is None else check_vector(start, d, "start").astype(dtype)
    goal = dmp.goal if goal is None else check_vector(goal, d, "goal").astype(dtype)
    if tau is None:
        tau = dmp.tau
    else:
        tau = as_float_array(tau, "tau").astype(dtype)
        if tau.shape != ():
            raise ValueError(f"tau must be a scalar, got shape {tuple(tau.shape)}")
    if start_velocity is None:
        yd0 = jnp.zeros_like(start)
    else:
        yd0 = check_vector(start_velocity, d, "start_velocity").astype(dtype)
    return start, goal, tau, yd0


def _check_steps(num_steps, integrator):
    if not isinstance(num_steps, int) or num_steps < 2:
        raise ValueError(f"num_steps must be a Python int >= 2, got {num_steps!r}")
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")


def _half_grid_forcing(weights, alpha_x, overlap, num_steps: int, dt, tau, direction):
    """Phase, forcing and its projection on the scaling direction at t = j dt / 2, j = 0..2n."""
    th = jnp.arange(2 * num_steps + 1, dtype=weights.dtype) * (0.5 * dt)
    x = phase(th, tau, alpha_x)
    f = jax.vmap(lambda xx: _forcing(weights, xx, alpha_x, overlap))(x)  # (2n+1, D)
    p = f @ direction  # (2n+1,)
    return x, f, p


def _stage_inputs(x, f, p):
    """Per step: the values at t, t + dt/2, t + dt from the half grid (2n + 1 points)."""
    def stages(a):
        return a[0:-1:2], a[1::2], a[2::2]

    return (*stages(x), *stages(f), *stages(p))


def _rk4_linear_coefficients(k, az, tau, h):
    """One RK4 step of ``s' = A s + b u(t)``, ``s = (y, z)``, multiplied out.

    With ``A = [[0, 1], [-k, -az]] / tau`` and ``b = (0, 1 / tau)`` the classical RK4 step with
    inputs ``u0, um, u1`` at ``t, t + h / 2, t + h`` is exactly
    ``s' = P s + h/6 [(I + hA + (hA)^2/2 + (hA)^3/4) b u0 + (4I + 2hA + (hA)^2/2) b um + b u1]``
    with ``P = I + hA + (hA)^2/2 + (hA)^3/6 + (hA)^4/24``.
    """
    # 2 x 2 algebra on scalars (a, b, c, d) = [[a, b], [c, d]]: no tiny matmul kernels
    def mul(p, q):
        return (p[0] * q[0] + p[1] * q[2], p[0] * q[1] + p[1] * q[3],
                p[2] * q[0] + p[3] * q[2], p[2] * q[1] + p[3] * q[3])  # fmt: skip

    def lin(*terms):  # sum of coefficient * matrix
        return tuple(sum(c * m[i] for c, m in terms) for i in range(4))

    eye = (1.0, 0.0, 0.0, 1.0)
    ha = (0.0 * tau, h / tau, -k * h / tau, -az * h / tau)
    ha2 = mul(ha, ha)
    ha3 = mul(ha2, ha)
    ha4 = mul(ha3, ha)
    phi = lin((1.0, eye), (1.0, ha), (0.5, ha2), (1.0 / 6.0, ha3), (1.0 / 24.0, ha4))
    m0 = lin((1.0, eye), (1.0, ha), (0.5, ha2), (0.25, ha3))
    mm = lin((4.0, eye), (2.0, ha), (0.5, ha2))
    bz = h / (6.0 * tau)  # (h / 6) * b has components (0, h / (6 tau)): take the 2nd column
    g0 = (m0[1] * bz, m0[3] * bz)
    gm = (mm[1] * bz, mm[3] * bz)
    g1 = (0.0 * tau, bz)
    return (phi[:2], phi[2:]), g0, gm, g1


def rollout(
    dmp: DMP,
    start: Float[ArrayLike, " D"] | None = None,
    goal: Float[ArrayLike, " D"] | None = None,
    tau: Float[ArrayLike, ""] | None = None,
    *,
    num_steps: int,
    dt: Float[ArrayLike, ""] | None = None,
    start_velocity: Float[ArrayLike, " D"] | None = None,
    couplings: Sequence = (),
    integrator: str = "rk4",
) -> Trajectory:
    """Integrate the DMP from ``start`` towards ``goal`` with a ``lax.scan``.

    Jittable (``num_steps``, ``integrator`` static), vmappable over ``start``, ``goal``, ``tau``,
    ``dt`` and the couplings' arrays, and differentiable with respect to all of them and the
    weights. The phase is the closed form ``exp(-alpha_x t / tau)``; the forcing term is
    evaluated at the sample times and midpoints (unbatched when ``tau`` and ``dt`` are).

    Args:
        dmp: the primitive.
        start: start position ``y0'`` (default: demonstrated start).
        goal: goal ``g'`` (default: demonstrated goal).
        tau: temporal scaling, the movement duration in s (default: demonstrated).
        num_steps: number of samples ``T`` including ``t = 0``.
        dt: sample interval (default ``tau / (num_steps - 1)``, ending at ``t = tau``).
        start_velocity: initial ``dy/dt`` (default 0).
        couplings: callables ``c(y, z) -> (D,)`` of the position and scaled velocity
            ``z = tau dy/dt``, added to ``tau dz/dt`` (e.g. :class:`ObstacleAvoidance`).
        integrator: ``"rk4"`` (classical Runge-Kutta, default) or ``"euler"``
            (semi-implicit: ``z += dt zdot; y += dt z / tau``).

    Returns:
        The :class:`Trajectory` at ``t_k = k dt``.
    """
    _check_steps(num_steps, integrator)
    start, goal, tau, yd0 = _resolve(dmp, start, goal, tau, start_velocity)
    dtype = dmp.weights.dtype
    dt = tau / (num_steps - 1) if dt is None else jnp.asarray(dt, dtype)
    scaling = _goal_scaling_jit(dmp, start, goal)
    config = (dmp.alpha_z, dmp.beta_z, dmp.alpha_x, dmp.overlap)
    return _rollout_jit(
        dmp.weights, scaling, start, goal, tau, yd0, dt, tuple(couplings), num_steps,
        integrator, config,
    )  # fmt: skip


@eqx.filter_jit
def _rollout_jit(
    weights, scaling, start, goal, tau, yd0, dt, couplings, num_steps, integrator, config
) -> Trajectory:
    # one compiled program for all goal-scaling variants: they differ only in `scaling`
    dtype = weights.dtype
    alpha_z, beta_z, alpha_x, overlap = config
    x, f, p = _half_grid_forcing(weights, alpha_x, overlap, num_steps, dt, tau, scaling.direction)
    az, k = alpha_z, alpha_z * beta_z
    kg = k * goal
    kh = scaling.hoffmann * k * (goal - start)

    def drive(xx, ff, pp):
        # everything of tau dz/dt that does not depend on the state
        return kg + scaling.diagonal * ff + scaling.shift * pp - kh * xx

    def zdot(y, z, u):
        acc = u - k * y - az * z
        for c in couplings:
            acc = acc + c(y, z)
        return acc / tau

    def step_rk4(carry, inp):
        y, z = carry
        x0, xm, x1, f0, fm, f1, p0, pm, p1 = inp
        u0, um, u1 = drive(x0, f0, p0), drive(xm, fm, pm), drive(x1, f1, p1)
        k1y, k1z = z / tau, zdot(y, z, u0)
        y2, z2 = y + 0.5 * dt * k1y, z + 0.5 * dt * k1z
        k2y, k2z = z2 / tau, zdot(y2, z2, um)
        y3, z3 = y + 0.5 * dt * k2y, z + 0.5 * dt * k2z
        k3y, k3z = z3 / tau, zdot(y3, z3, um)
        y4, z4 = y + dt * k3y, z + dt * k3z
        k4y, k4z = z4 / tau, zdot(y4, z4, u1)
        yn = y + (dt / 6.0) * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
        zn = z + (dt / 6.0) * (k1z + 2.0 * k2z + 2.0 * k3z + k4z)
        return (yn, zn), (y, z / tau, k1z / tau)

    def step_euler(carry, inp):
        y, z = carry
        x0, f0, p0 = inp[0], inp[3], inp[6]
        a = zdot(y, z, drive(x0, f0, p0))
        zn = z + dt * a
        yn = y + dt * zn / tau
        return (yn, zn), (y, z / tau, a / tau)

    def step_linear_rk4(carry, inp):
        # the same RK4 step, multiplied out for the linear system without couplings
        y, z = carry
        x0, xm, x1, f0, fm, f1, p0, pm, p1 = inp
        u0, um, u1 = drive(x0, f0, p0), drive(xm, fm, pm), drive(x1, f1, p1)
        yn = phi[0][0] * y + phi[0][1] * z + g0[0] * u0 + gm[0] * um + g1[0] * u1
        zn = phi[1][0] * y + phi[1][1] * z + g0[1] * u0 + gm[1] * um + g1[1] * u1
        return (yn, zn), (y, z / tau, (u0 - k * y - az * z) / (tau * tau))

    inputs = _stage_inputs(x, f, p)
    if integrator == "euler":
        step = step_euler
    elif couplings:
        step = step_rk4
    else:
        phi, g0, gm, g1 = _rk4_linear_coefficients(k, az, tau, dt)
        step = step_linear_rk4
    # n steps, the last update is discarded: the outputs are the states before each step
    _, (ys, yds, ydds) = jax.lax.scan(step, (start, tau * yd0), inputs)
    ts = jnp.arange(num_steps, dtype=dtype) * dt
    return Trajectory(ts, ys, yds, ydds)
