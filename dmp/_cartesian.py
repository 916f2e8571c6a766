r"""Cartesian DMP for a tool centre point: position plus unit-quaternion orientation.

The position is a 3-D :class:`DMP`. The orientation follows Ude, Nemec, Petric, Morimoto (2014):

    tau * d(eta)/dt = alpha_z (beta_z * 2 log(g_o * conj(q)) - eta) - s_h K u_o x
                      + M_o f_o(x)
    tau * dq/dt     = 1/2 * eta * q                   (eta = tau * omega, space-frame)

with ``2 log(g_o * conj(q))`` the rotation vector from ``q`` to the goal orientation ``g_o`` and
``u_o = 2 log(g_o * conj(q_0))``. The goal scaling variants act on ``u_o`` exactly as they act on
``g - y0`` for positions (``M_o`` from ``u_o`` of the demonstration and of the new movement).
Integration stays on the unit sphere: ``"rk4"`` is the Runge-Kutta-Munthe-Kaas method of order
4 (stages ``q_i = exp(theta_i) q``, ``d theta/dt = dexp^-1_theta(omega)``), ``"euler"`` is Ude's
``eta += dt * d(eta)/dt; q = exp(dt / (2 tau) * eta) * q``. Both multiply by exact unit
quaternions, so ``|q| = 1`` holds to rounding without renormalisation.

Reference:
    A. Ude, B. Nemec, T. Petric, J. Morimoto, "Orientation in Cartesian space dynamic movement
    primitives", ICRA 2014.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._checks import as_float_array, check_demonstration, check_vector, float_leaf, is_concrete
from ._derivatives import local_polynomial_derivatives
from ._dmp import (
    DEFAULT_ALPHA_X,
    DMP,
    METHODS,
    VARIANTS,
    _check_steps,
    _half_grid_forcing,
    _stage_inputs,
    _trapezoid_weights,
    basis_centers_and_widths,
    fit_weights,
    goal_scaling,
    learn_dmp,
    phase,
    rollout,
)
from ._quaternion import (
    orientation_error,
    quat_conjugate,
    quat_from_rotvec,
    quat_multiply,
    quat_normalize,
)


class CartesianDMP(eqx.Module):
    """Position DMP plus orientation weights and the demonstrated start/goal orientations."""

    position: DMP
    """The 3-D position primitive (it also holds ``tau`` and the static configuration)."""
    rotation_weights: Float[Array, "N 3"] = eqx.field(converter=float_leaf)
    """Forcing-term weights of the orientation system (rad)."""
    start_orientation: Float[Array, " 4"] = eqx.field(converter=float_leaf)
    """Demonstrated start orientation (w, x, y, z)."""
    goal_orientation: Float[Array, " 4"] = eqx.field(converter=float_leaf)
    """Demonstrated goal orientation (w, x, y, z)."""

    def __check_init__(self):
        if self.position.num_dofs != 3:
            raise ValueError(f"position DMP must be 3-D, got {self.position.num_dofs} DoF")
        if jnp.shape(self.rotation_weights) != (self.position.num_basis, 3):
            raise ValueError(
                f"rotation_weights must be ({self.position.num_basis}, 3), "
                f"got {jnp.shape(self.rotation_weights)}"
            )


class CartesianTrajectory(NamedTuple):
    """A Cartesian rollout sampled at ``t``."""

    t: Float[Array, " T"]
    """Sample times (s)."""
    position: Float[Array, "T 3"]
    """TCP positions."""
    velocity: Float[Array, "T 3"]
    """Linear velocities."""
    acceleration: Float[Array, "T 3"]
    """Linear accelerations."""
    orientation: Float[Array, "T 4"]
    """Unit quaternions (w, x, y, z)."""
    angular_velocity: Float[Array, "T 3"]
    """Space-frame angular velocities ``omega`` (rad/s)."""
    angular_acceleration: Float[Array, "T 3"]
    """Angular accelerations (rad/s^2)."""


def _orientation_dmp(cdmp: CartesianDMP) -> DMP:
    """The orientation system written as a DMP in rotation-vector coordinates relative to q0."""
    p = cdmp.position
    u = orientation_error(cdmp.goal_orientation, cdmp.start_orientation)
    return DMP(
        weights=cdmp.rotation_weights, start=jnp.zeros_like(u), goal=u, tau=p.tau,
        variant=p.variant, alpha_z=p.alpha_z, beta_z=p.beta_z, alpha_x=p.alpha_x,
        overlap=p.overlap, eps=p.eps,
    )  # fmt: skip


def _check_quaternions(q, name: str) -> Array:
    q = as_float_array(q, name)
    if q.ndim != 2 or q.shape[1] != 4:
        raise ValueError(f"{name} must be (T, 4) quaternions (w, x, y, z), got {tuple(q.shape)}")
    if is_concrete(q):
        n = np.linalg.norm(np.asarray(q), axis=1)
        if not np.all(np.isfinite(n)) or np.any(n < 1e-6):
            raise ValueError(f"{name} contains NaN/inf or zero quaternions")
    return q


def continuous_quaternions(q: Float[Array, "T 4"]) -> Float[Array, "T 4"]:
    """Normalise and flip signs so that consecutive quaternions have a positive dot product."""
    q = quat_normalize(q)
    dots = jnp.sum(q[1:] * q[:-1], axis=-1)
    signs = jnp.concatenate([jnp.ones((1,), q.dtype), jnp.cumprod(jnp.where(dots < 0, -1.0, 1.0))])
    return q * signs[:, None]


def angular_kinematics(
    times: Float[Array, " T"], q: Float[Array, "T 4"], *, half_window: int = 2, degree: int = 3
) -> tuple[Float[Array, "T 3"], Float[Array, "T 3"]]:
    """Space-frame angular velocity and acceleration of a sampled quaternion path.

    ``omega = 2 vec(dq * conj(q))`` and ``d(omega)/dt = 2 vec(ddq * conj(q) + dq * conj(dq))``,
    with ``dq, ddq`` from local polynomial fits of the (sign-continuous) components.
    """
    q = continuous_quaternions(q)
    qd, qdd = local_polynomial_derivatives(times, q, half_window=half_window, degree=degree)
    omega = 2.0 * quat_multiply(qd, quat_conjugate(q))[:, 1:]
    omega_dot = 2.0 * (
        quat_multiply(qdd, quat_conjugate(q)) + quat_multiply(qd, quat_conjugate(qd))
    )[:, 1:]
    return omega, omega_dot


def learn_cartesian_dmp(
    times: Float[ArrayLike, " T"],
    positions: Float[ArrayLike, "T 3"],
    orientations: Float[ArrayLike, "T 4"],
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
) -> CartesianDMP:
    """Learn a Cartesian DMP from one demonstration of TCP positions and orientations.

    Args:
        times: strictly increasing time stamps (s).
        positions: TCP positions ``(T, 3)`` (m).
        orientations: TCP orientations ``(T, 4)``, unit quaternions (w, x, y, z); signs may flip.
        num_basis: basis functions per DoF.
        method: ``"lstsq"`` or ``"lwr"``.
        variant: goal scaling variant (applies to both position and orientation).
        alpha_z: transformation-system gain.
        beta_z: spring gain (default ``alpha_z / 4``).
        alpha_x: canonical-system gain.
        overlap: basis overlap.
        eps: smallest displacement (m, and rad for the orientation) divided by in the scaling.
        regularization: relative ridge coefficient of ``"lstsq"``.
        half_window: derivative fit half window.
        degree: derivative fit degree.

    Returns:
        The learned :class:`CartesianDMP`.
    """
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    beta_z = alpha_z / 4.0 if beta_z is None else beta_z
    orientations = _check_quaternions(orientations, "orientations")
    times, orientations = check_demonstration(
        times, orientations, min_samples=max(num_basis, 2 * half_window + 1),
        name="orientation demonstration", width=4,
    )  # fmt: skip
    pos = learn_dmp(
        times, positions, num_basis=num_basis, method=method, variant=variant, alpha_z=alpha_z,
        beta_z=beta_z, alpha_x=alpha_x, overlap=overlap, eps=eps, regularization=regularization,
        half_window=half_window, degree=degree,
    )  # fmt: skip
    if pos.num_dofs != 3:
        raise ValueError(f"positions must be (T, 3), got {pos.num_dofs} columns")
    dtype = pos.weights.dtype
    q = continuous_quaternions(orientations.astype(dtype))
    w = _learn_rotation_weights_jit(
        times.astype(dtype), q, jnp.asarray(1.0 if variant == "hoffmann" else 0.0, dtype),
        num_basis=num_basis, method=method, alpha_z=float(alpha_z), beta_z=float(beta_z),
        alpha_x=float(alpha_x), overlap=float(overlap), regularization=float(regularization),
        half_window=half_window, degree=degree,
    )  # fmt: skip
    return CartesianDMP(
        position=pos, rotation_weights=w, start_orientation=q[0], goal_orientation=q[-1]
    )


@jax.jit(
    static_argnames=(
        "num_basis", "method", "alpha_z", "beta_z", "alpha_x", "overlap", "regularization",
        "half_window", "degree",
    )
)  # fmt: skip
def _learn_rotation_weights_jit(
    times, q, hoffmann, *, num_basis, method, alpha_z, beta_z, alpha_x, overlap,
    regularization, half_window, degree,
):  # fmt: skip
    dtype = q.dtype
    omega, omega_dot = angular_kinematics(times, q, half_window=half_window, degree=degree)
    tau = times[-1] - times[0]
    x = phase(times - times[0], tau, alpha_x)
    q0, qg = q[0], q[-1]
    err = orientation_error(qg[None, :], q)  # (T, 3)
    k = alpha_z * beta_z
    f = tau**2 * omega_dot - alpha_z * (beta_z * err - tau * omega)
    f = f + hoffmann * k * orientation_error(qg, q0) * x[:, None]
    c, h = basis_centers_and_widths(num_basis, alpha_x, overlap)
    return fit_weights(
        x, f, centers=jnp.asarray(c, dtype), widths=jnp.asarray(h, dtype), method=method,
        sample_weights=_trapezoid_weights(times), regularization=regularization,
    )  # fmt: skip


def _dexp_inv(theta: Float[Array, " 3"], omega: Float[Array, " 3"]) -> Float[Array, " 3"]:
    """``dexp^-1_theta(omega)`` of SO(3) for left trivialisation, to second order in theta.

    ``omega - 1/2 theta x omega + 1/12 theta x (theta x omega)``; the truncation keeps RKMK of
    order 4 (Iserles et al. 2000), since the stage ``theta`` are O(dt).
    """
    c1 = jnp.cross(theta, omega)
    return omega - 0.5 * c1 + jnp.cross(theta, c1) / 12.0


def rollout_orientation(
    cdmp: CartesianDMP,
    start_orientation: Float[ArrayLike, " 4"] | None = None,
    goal_orientation: Float[ArrayLike, " 4"] | None = None,
    tau: Float[ArrayLike, ""] | None = None,
    *,
    num_steps: int,
    dt: Float[ArrayLike, ""] | None = None,
    start_angular_velocity: Float[ArrayLike, " 3"] | None = None,
    integrator: str = "rk4",
) -> tuple[Float[Array, "T 4"], Float[Array, "T 3"], Float[Array, "T 3"]]:
    """Integrate the orientation system alone (see the module docstring).

    Args:
        cdmp: the Cartesian primitive.
        start_orientation: start ``q0`` (default: demonstrated); normalised.
        goal_orientation: goal ``g_o`` (default: demonstrated); normalised.
        tau: duration (s) (default: demonstrated).
        num_steps: number of samples including ``t = 0``.
        dt: sample interval (default ``tau / (num_steps - 1)``).
        start_angular_velocity: initial space-frame ``omega`` (rad/s, default 0).
        integrator: ``"rk4"`` (RKMK4) or ``"euler"`` (Ude et al. 2014).

    Returns:
        ``(orientations, angular_velocities, angular_accelerations)`` at ``t_k = k dt``.
    """
    _check_steps(num_steps, integrator)
    p = cdmp.position
    dtype = p.weights.dtype
    q0 = cdmp.start_orientation if start_orientation is None else quat_normalize(
        check_vector(start_orientation, 4, "start_orientation").astype(dtype))  # fmt: skip
    qg = cdmp.goal_orientation if goal_orientation is None else quat_normalize(
        check_vector(goal_orientation, 4, "goal_orientation").astype(dtype))  # fmt: skip
    tau = p.tau if tau is None else as_float_array(tau, "tau").astype(dtype)
    if jnp.shape(tau) != ():
        raise ValueError(f"tau must be a scalar, got shape {jnp.shape(tau)}")
    w0 = jnp.zeros(3, dtype) if start_angular_velocity is None else check_vector(
        start_angular_velocity, 3, "start_angular_velocity").astype(dtype)  # fmt: skip
    dt = tau / (num_steps - 1) if dt is None else jnp.asarray(dt, dtype)
    scaling = _orientation_scaling_jit(cdmp, q0, qg)
    config = (p.alpha_z, p.beta_z, p.alpha_x, p.overlap)
    return _rollout_orientation_jit(
        cdmp.rotation_weights, scaling, q0, qg, tau, w0, dt, num_steps, integrator, config
    )


@eqx.filter_jit
def _orientation_scaling_jit(cdmp, q0, qg):
    u_new = orientation_error(qg, q0)
    return goal_scaling(_orientation_dmp(cdmp), jnp.zeros_like(u_new), u_new)


@eqx.filter_jit
def _rollout_orientation_jit(weights, scaling, q0, qg, tau, w0, dt, num_steps, integrator, config):
    alpha_z, beta_z, alpha_x, overlap = config
    u_new = orientation_error(qg, q0)
    x, f, pr = _half_grid_forcing(
        weights, alpha_x, overlap, num_steps, dt, tau, scaling.direction
    )
    az, k = alpha_z, alpha_z * beta_z
    kh = scaling.hoffmann * k * u_new

    def drive(xx, ff, pp):
        return scaling.diagonal * ff + scaling.shift * pp - kh * xx

    def etadot(q, eta, u):
        return (k * orientation_error(qg, q) - az * eta + u) / tau

    def exp_mul(theta, q):
        return quat_multiply(quat_from_rotvec(theta), q)

    def step_rkmk(carry, inp):
        q, eta = carry
        x0, xm, x1, f0, fm, f1, p0, pm, p1 = inp
        u0, um, u1 = drive(x0, f0, p0), drive(xm, fm, pm), drive(x1, f1, p1)
        k1t, k1e = eta / tau, etadot(q, eta, u0)
        th2, e2 = 0.5 * dt * k1t, eta + 0.5 * dt * k1e
        k2t, k2e = _dexp_inv(th2, e2 / tau), etadot(exp_mul(th2, q), e2, um)
        th3, e3 = 0.5 * dt * k2t, eta + 0.5 * dt * k2e
        k3t, k3e = _dexp_inv(th3, e3 / tau), etadot(exp_mul(th3, q), e3, um)
        th4, e4 = dt * k3t, eta + dt * k3e
        k4t, k4e = _dexp_inv(th4, e4 / tau), etadot(exp_mul(th4, q), e4, u1)
        theta = (dt / 6.0) * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
        en = eta + (dt / 6.0) * (k1e + 2.0 * k2e + 2.0 * k3e + k4e)
        return (exp_mul(theta, q), en), (q, eta / tau, k1e / tau)

    def step_euler(carry, inp):
        q, eta = carry
        a = etadot(q, eta, drive(inp[0], inp[3], inp[6]))
        en = eta + dt * a
        return (exp_mul(dt * en / tau, q), en), (q, eta / tau, a / tau)

    inputs = _stage_inputs(x, f, pr)
    step = step_rkmk if integrator == "rk4" else step_euler
    _, (qs, ws, wds) = jax.lax.scan(step, (q0, tau * w0), inputs)
    return qs, ws, wds


def rollout_cartesian(
    cdmp: CartesianDMP,
    start_position: Float[ArrayLike, " 3"] | None = None,
    start_orientation: Float[ArrayLike, " 4"] | None = None,
    goal_position: Float[ArrayLike, " 3"] | None = None,
    goal_orientation: Float[ArrayLike, " 4"] | None = None,
    tau: Float[ArrayLike, ""] | None = None,
    *,
    num_steps: int,
    dt: Float[ArrayLike, ""] | None = None,
    couplings: Sequence = (),
    integrator: str = "rk4",
) -> CartesianTrajectory:
    """Roll out position and orientation on a common time grid.

    Args:
        cdmp: the Cartesian primitive.
        start_position: new start position (default: demonstrated).
        start_orientation: new start orientation (default: demonstrated).
        goal_position: new goal position (default: demonstrated).
        goal_orientation: new goal orientation (default: demonstrated).
        tau: duration (s) (default: demonstrated).
        num_steps: number of samples including ``t = 0``.
        dt: sample interval (default ``tau / (num_steps - 1)``).
        couplings: coupling terms of the position system.
        integrator: ``"rk4"`` (RK4 / RKMK4) or ``"euler"``.

    Returns:
        A :class:`CartesianTrajectory`.
    """
    traj = rollout(
        cdmp.position, start_position, goal_position, tau, num_steps=num_steps, dt=dt,
        couplings=couplings, integrator=integrator,
    )  # fmt: skip
    qs, ws, wds = rollout_orientation(
        cdmp, start_orientation, goal_orientation, tau, num_steps=num_steps, dt=dt,
        integrator=integrator,
    )  # fmt: skip
    return CartesianTrajectory(traj.t, traj.y, traj.yd, traj.ydd, qs, ws, wds)
