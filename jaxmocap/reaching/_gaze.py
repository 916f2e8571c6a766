"""Gaze control: head and eye angles that fixate a 3-D point, and closed-loop tracking.

Fixation (one target ``p`` in the base frame, head joints ``h``, 7 of them): for each eye ``e``
with base-from-camera pose ``(R_e(h), c_e(h))`` (Eq. 1 of :mod:`._eyes`) the target in camera
coordinates is ``X_e = R_e^T (p - c_e)`` and its unit direction ``n_e = X_e / |X_e|``. The point
images at the principal point exactly when ``n_e = (0, 0, 1)``, so the fixation residual is

    r_e(h) = f_e (n_e,x, n_e,y, 1 - n_e,z)                                                  (3)

(about pixels for small errors: ``f n_x ~ u - c_x``; unlike ``X/Z`` it is smooth and has no
minimum behind the camera). Both eyes at their principal points means the optical axes meet at
``p``: the vergence follows. The head has 7 joints and fixation fixes 4 (two per eye; the third
component of Eq. 3 vanishes to second order), so 3 are redundant; they are resolved towards a
comfortable posture ``h_c`` by the extra residual ``lambda sqrt(w) (h - h_c)`` (pixels per
radian), minimised with a projected Levenberg-Marquardt within the joint limits
(:func:`_bounded_lm`, a fixed iteration count so that it vmaps without waiting on while loops):
first with ``lambda = GazeConfig.comfort_px_per_rad``, then polished
with ``lambda = GazeConfig.polish_px_per_rad`` from there (stays in the comfortable posture,
removes the small bias of the first stage). A target the limits do not allow is fixated as well
as the limits permit and reported (``fixated`` false, ``at_limit`` per joint).

Closed loop (:func:`gaze_step`, :func:`track_point`): each frame the object's pixels in both eyes
are triangulated at the current joint state, the fixation of that estimate is solved warm-started
from the current head, and the head moves towards it by at most ``velocity_limit * dt`` per
joint; while the object is not seen the head holds still (the last estimate is kept).
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from kinematics import Armar3b

from ..cameras import project
from ._eyes import (
    EyeCalibration,
    check_configuration,
    eye_calibration,
    eye_poses,
    eye_rig,
    triangulate_in_base,
    with_head,
)


class GazeConfig(eqx.Module):
    """Gaze control settings (static)."""

    comfort: tuple[float, ...] = eqx.field(static=True, default=(0.0,) * 7)
    """Comfortable head posture h_c (neck pitch, roll, yaw, head tilt, eye tilt, left, right pan)."""
    comfort_weights: tuple[float, ...] = eqx.field(static=True, default=(1.0, 4.0, 1.0, 1.0, 1.0, 1.0, 1.0))
    """w per joint (the neck roll is kept upright)."""
    comfort_px_per_rad: float = eqx.field(static=True, default=20.0)
    """lambda of the first stage."""
    polish_px_per_rad: float = eqx.field(static=True, default=1e-3)
    """lambda of the second stage."""
    max_steps: int = eqx.field(static=True, default=30)
    """LM iterations of the first stage."""
    polish_steps: int = eqx.field(static=True, default=8)
    """LM iterations of the second stage."""
    tolerance_px: float = eqx.field(static=True, default=0.5)
    """Fixated when the target is within this distance of both principal points."""
    velocity_limit: float = eqx.field(static=True, default=1.5)
    """Largest joint speed of the closed loop (rad/s)."""
    min_distance: float = eqx.field(static=True, default=0.15)
    """Targets closer to the eyes than this cannot be fixated (m)."""

    def __check_init__(self):
        if len(self.comfort) != 7 or len(self.comfort_weights) != 7:
            raise ValueError("GazeConfig.comfort and comfort_weights need 7 values (the head joints)")
        if any(w < 0 for w in self.comfort_weights):
            raise ValueError("GazeConfig.comfort_weights must be >= 0")
        if self.max_steps < 1:
            raise ValueError("GazeConfig.max_steps must be >= 1")


class GazeSolution(NamedTuple):
    """Result of :func:`solve_gaze`."""

    head: Float[Array, " 7"]
    """Head joints (within limits)."""
    pixel_error: Float[Array, " 2"]
    """Distance of the target's image from each principal point (left, right), pixels."""
    fixated: Bool[Array, ""]
    """Both errors below ``tolerance_px`` and the target in front of both cameras."""
    at_limit: Bool[Array, " 7"]
    """Joints at a limit."""
    distance: Float[Array, ""]
    """Distance of the target from the midpoint of the eyes (m)."""
    num_steps: Int[Array, ""]
    """Accepted LM iterations of both stages."""


def _head_limits(robot: Armar3b):
    idx = np.asarray(robot.head)
    return robot.tree.lower[idx], robot.tree.upper[idx]


def _fixation_residuals(head, args):
    robot, q, target, cal, comfort, sw, lam = args
    poses = eye_poses(robot, with_head(robot, q, head), cal)
    d = target[None, :] - poses[:, :3, 3]  # (2, 3)
    x = jnp.einsum("eji,ej->ei", poses[:, :3, :3], d)  # R^T d
    n = x / jnp.sqrt(jnp.sum(x * x, -1, keepdims=True) + 1e-300)
    f = cal.intrinsics[:, :1].astype(head.dtype)
    r = f * jnp.concatenate([n[:, :2], 1.0 - n[:, 2:]], -1)
    return jnp.concatenate([r.reshape(-1), lam * sw * (head - comfort)])


def _bounded_lm(args, h0, lo, hi, config: GazeConfig):
    """Projected Levenberg-Marquardt on Eq. 3 plus the comfort term, a fixed number of iterations.

    Iterations ``k < max_steps`` use ``lambda = comfort_px_per_rad``, the next ``polish_steps``
    ``polish_px_per_rad``. Each iteration solves ``(J^T J + mu diag(J^T J) + mu 1e-9 I) d = -J^T r``
    with the columns of joints that sit at a bound and are pushed outwards removed (active set),
    projects ``h + d`` onto the limits, and keeps it if the cost falls (then ``mu /= 3``, else
    ``mu *= 4``). A fixed count (no while loop) keeps it cheap under ``vmap``.
    """
    lam_c = jnp.asarray(config.comfort_px_per_rad, h0.dtype)
    lam_p = jnp.asarray(config.polish_px_per_rad, h0.dtype)
    n1 = config.max_steps

    def body(k, carry):
        h, mu, accepted = carry
        lam = jnp.where(k < n1, lam_c, lam_p)

        def fn(x):
            return _fixation_residuals(x, (*args, lam))

        def fn2(x):
            r = fn(x)
            return r, r

        J, r = jax.jacfwd(fn2, has_aux=True)(h)
        g = J.T @ r
        pinned = ((h <= lo) & (g > 0)) | ((h >= hi) & (g < 0))
        J = jnp.where(pinned[None, :], 0.0, J)
        g = jnp.where(pinned, 0.0, g)
        A = J.T @ J
        A = A + mu * (jnp.diag(jnp.diagonal(A)) + 1e-9 * jnp.eye(h.shape[0], dtype=h.dtype))
        d = -jnp.linalg.solve(A, g)
        hn = jnp.clip(h + d, lo, hi)
        rn = fn(hn)
        better = jnp.all(jnp.isfinite(hn)) & (jnp.sum(rn * rn) < jnp.sum(r * r))
        h = jnp.where(better, hn, h)
        mu = jnp.where(better, jnp.maximum(mu / 3.0, 1e-12), jnp.minimum(mu * 4.0, 1e12))
        mu = jnp.where(k == n1 - 1, jnp.asarray(1e-3, h.dtype), mu)  # fresh damping for the polish
        return h, mu, accepted + better.astype(jnp.int32)

    carry = (jnp.clip(h0, lo, hi), jnp.asarray(1e-3, h0.dtype), jnp.array(0, jnp.int32))
    h, _, accepted = jax.lax.fori_loop(0, n1 + config.polish_steps, body, carry)
    return h, accepted


def fixation_errors(
    robot: Armar3b, q: Float[ArrayLike, " J"], target: Float[ArrayLike, "3"], calibration: EyeCalibration | None = None
) -> tuple[Float[Array, " 2"], Bool[Array, " 2"]]:
    """Pixel distance of ``target``'s image from the principal point of each eye, and whether it
    is in front of each camera."""
    q = check_configuration(robot, q)
    rig = eye_rig(robot, q, calibration)
    out = []
    front = []
    for cam in (rig.left, rig.right):
        pr = project(cam, jnp.asarray(target, q.dtype))
        out.append(jnp.sqrt(jnp.sum((pr.pixels - cam.intrinsics[2:]) ** 2)))
        front.append(pr.in_front)
    return jnp.stack(out), jnp.stack(front)


def solve_gaze(
    robot: Armar3b,
    q: Float[ArrayLike, " J"],
    target: Float[ArrayLike, "3"],
    calibration: EyeCalibration | None = None,
    config: GazeConfig = GazeConfig(),
    start: Float[ArrayLike, " 7"] | None = None,
) -> GazeSolution:
    """Head and eye joints that fixate ``target`` with both eyes (module docstring, Eq. 3).

    Args:
        robot: the robot.
        q: full configuration (the torso and arms are kept; its head joints are the default start).
        target: point in the base frame (m).
        calibration: eye calibration.
        config: gaze settings.
        start: initial head joints (default: the comfortable posture).

    Returns:
        The :class:`GazeSolution`; jittable and vmappable (fixed iteration budget).
    """
    q = check_configuration(robot, q)
    target = jnp.asarray(target, q.dtype)
    if target.shape != (3,):
        raise ValueError(f"gaze target must be a (3,) point in the base frame; got shape {target.shape}")
    if not isinstance(target, jax.core.Tracer) and not np.all(np.isfinite(np.asarray(target))):
        raise ValueError(f"gaze target must be finite; got {np.asarray(target)}")
    cal = calibration if calibration is not None else eye_calibration(dtype=q.dtype)
    lo, hi = _head_limits(robot)
    lo, hi = lo.astype(q.dtype), hi.astype(q.dtype)
    comfort = jnp.clip(jnp.asarray(config.comfort, q.dtype), lo, hi)
    sw = jnp.sqrt(jnp.asarray(config.comfort_weights, q.dtype))
    h0 = comfort if start is None else jnp.asarray(start, q.dtype)
    h0 = jnp.where(jnp.isfinite(h0), h0, comfort)
    args = (robot, q, target, cal, comfort, sw)
    h2, steps = _bounded_lm(args, h0, lo, hi, config)
    ok = jnp.all(jnp.isfinite(h2))
    head = jnp.where(ok, h2, h0)
    qh = with_head(robot, q, head)
    err, front = fixation_errors(robot, qh, target, cal)
    poses = eye_poses(robot, qh, cal)
    mid = 0.5 * (poses[0, :3, 3] + poses[1, :3, 3])
    dist = jnp.sqrt(jnp.sum((target - mid) ** 2))
    err = jnp.where(front, err, jnp.inf)
    eps = 1e-9
    at_limit = (head <= lo + eps) | (head >= hi - eps)
    fixated = jnp.all(front) & jnp.all(err <= config.tolerance_px) & (dist >= config.min_distance)
    return GazeSolution(head=head, pixel_error=jnp.where(jnp.isfinite(err), err, 1e9), fixated=fixated,
                        at_limit=at_limit, distance=dist, num_steps=steps)  # fmt: skip


class GazeState(NamedTuple):
    """State of the closed gaze loop."""

    head: Float[Array, " 7"]
    """Current head joints."""
    estimate: Float[Array, "3"]
    """Latest object position estimate in the base frame."""
    has_estimate: Bool[Array, ""]
    """Whether the object has been seen at least once."""


class GazeStepInfo(NamedTuple):
    """What one closed-loop step saw and did."""

    estimate: Float[Array, "3"]
    seen: Bool[Array, ""]
    command: Float[Array, " 7"]
    """Fixation solution the head moves towards."""
    pixel_error: Float[Array, " 2"]
    """Measured distance of the object's image from the principal points before the step (px)."""


def gaze_step(
    robot: Armar3b,
    q: Float[ArrayLike, " J"],
    state: GazeState,
    pixels: Float[ArrayLike, "2 2"],
    seen: Bool[ArrayLike, ""],
    dt: float,
    calibration: EyeCalibration | None = None,
    config: GazeConfig = GazeConfig(),
    search_point: Float[ArrayLike, "3"] | None = None,
    position: Float[ArrayLike, "3"] | None = None,
) -> tuple[GazeState, GazeStepInfo]:
    """One step of the closed gaze loop from measured object pixels (module docstring).

    Args:
        robot: the robot.
        q: full configuration at the time of the images (its head joints are replaced by
            ``state.head``).
        state: loop state.
        pixels: object centroid in the left and right image.
        seen: whether the object was found in both images.
        dt: time to the next frame (s).
        calibration: eye calibration.
        config: gaze settings.
        search_point: while the object has never been seen, the head turns to fixate this point
            instead of holding still (a scan over the table, driven by the caller).
        position: the object's 3-D measurement when the caller has one (e.g.
            :func:`locate_object`, which handles partial occlusion); default: triangulate
            ``pixels``.

    Returns:
        (new state, step info).
    """
    q = check_configuration(robot, q)
    cal = calibration if calibration is not None else eye_calibration(dtype=q.dtype)
    pixels = jnp.asarray(pixels, q.dtype)
    seen = jnp.asarray(seen)
    qh = with_head(robot, q, state.head)
    if position is None:
        p = triangulate_in_base(robot, qh, pixels[0], pixels[1], cal)
    else:
        p = jnp.asarray(position, q.dtype)
    seen = seen & jnp.all(jnp.isfinite(p))
    est = jnp.where(seen, p, state.estimate)
    has = state.has_estimate | seen
    if search_point is None:
        target, move = est, has
    else:
        target = jnp.where(has, est, jnp.asarray(search_point, q.dtype))
        move = jnp.array(True)
    sol = solve_gaze(robot, qh, target, cal, config, start=state.head)
    step = config.velocity_limit * dt
    head = state.head + jnp.clip(sol.head - state.head, -step, step)
    head = jnp.where(move, head, state.head)
    err = jnp.sqrt(jnp.sum((pixels - cal.intrinsics[:, 2:].astype(q.dtype)) ** 2, -1))
    info = GazeStepInfo(estimate=est, seen=seen, command=sol.head, pixel_error=err)
    return GazeState(head=head, estimate=est, has_estimate=has), info


def observe_point(
    robot: Armar3b, q: Float[ArrayLike, " J"], point: Float[ArrayLike, "3"], calibration: EyeCalibration | None = None
) -> tuple[Float[Array, "2 2"], Bool[Array, ""]]:
    """Ideal measurement of a point: its pixels in both eyes and whether it is inside both images."""
    rig = eye_rig(robot, q, calibration)
    pl, pr = project(rig.left, point), project(rig.right, point)
    return jnp.stack([pl.pixels, pr.pixels]), pl.in_image & pr.in_image


def track_point(
    robot: Armar3b,
    q_body: Float[ArrayLike, "T J"],
    points: Float[ArrayLike, "T 3"],
    head0: Float[ArrayLike, " 7"],
    dt: float,
    calibration: EyeCalibration | None = None,
    config: GazeConfig = GazeConfig(),
    *,
    pixel_noise: float = 0.0,
    key: jax.Array | None = None,
) -> tuple[GazeState, GazeStepInfo]:
    """Closed-loop tracking of a moving point while the body moves (``lax.scan`` over frames).

    The measurement of each frame is the point's projection in both eyes at the current joint
    state, plus Gaussian pixel noise of ``pixel_noise``; points outside an image count as not
    seen.

    Args:
        robot: the robot.
        q_body: body configuration per frame (its head joints are ignored).
        points: target per frame, base frame (m).
        head0: head joints at the first frame.
        dt: frame interval (s).
        calibration: eye calibration.
        config: gaze settings.
        pixel_noise: standard deviation of the pixel noise.
        key: PRNG key (needed when ``pixel_noise > 0``).

    Returns:
        (final state, per-frame :class:`GazeStepInfo` stacked over T).
    """
    q_body = jnp.asarray(q_body)
    points = jnp.asarray(points, q_body.dtype)
    if q_body.ndim != 2 or q_body.shape[1] != robot.num_joints or points.shape != (q_body.shape[0], 3):
        raise ValueError(f"need q_body (T, {robot.num_joints}) and points (T, 3); got {q_body.shape}, {points.shape}")
    if pixel_noise > 0 and key is None:
        raise ValueError("track_point: pixel_noise > 0 needs key=")
    cal = calibration if calibration is not None else eye_calibration(dtype=q_body.dtype)
    keys = jax.random.split(key if key is not None else jax.random.key(0), q_body.shape[0])
    head0 = jnp.asarray(head0, q_body.dtype)
    state0 = GazeState(head=head0, estimate=jnp.zeros(3, q_body.dtype), has_estimate=jnp.array(False))

    def body(state, xs):
        qb, pt, k = xs
        qh = with_head(robot, qb, state.head)
        px, seen = observe_point(robot, qh, pt, cal)
        px = px + pixel_noise * jax.random.normal(k, px.shape, px.dtype)
        return gaze_step(robot, qb, state, px, seen, dt, cal, config)

    return jax.lax.scan(body, state0, (q_body, points, keys))
