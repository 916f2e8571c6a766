"""Calibrated anatomical systems: rigid cluster fits and landmarks carried from a static trial.

In marker protocols such as UE-ADL's, only rigid 4-marker clusters are tracked in the dynamic
trials; the anatomical landmarks (epicondyles, styloids, ...) are recorded once in a static trial.
Each landmark is fixed in its cluster's frame from the static trial and carried through the dynamic
trial by the cluster's rigid motion, found per frame by a weighted least-squares fit (Kabsch 1976;
Umeyama 1991 without scale):

    min_{R, t} sum_i w_i |R a_i + t - b_i|^2,
    a_bar, b_bar = weighted centroids,  H = sum_i w_i (a_i - a_bar)(b_i - b_bar)^T = U S V^T,
    R = V diag(1, 1, det(V U^T)) U^T,  t = b_bar - R a_bar.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._motion import MotionRecording, resolve_name


@functools.partial(jax.jit, static_argnames=("min_points", "rel_tol"))
def rigid_fit(
    source: Float[ArrayLike, "N 3"],
    target: Float[ArrayLike, "N 3"],
    weights: Float[ArrayLike, " N"] | None = None,
    *,
    min_points: int = 3,
    rel_tol: float = 1e-6,
) -> tuple[Float[Array, "3 3"], Float[Array, " 3"]]:
    """Least-squares rigid transform (R, t) with target ~ R @ source + t (Kabsch, weighted).

    Points with a non-finite coordinate in either set, or zero weight, are left out. When fewer
    than ``min_points`` points remain, or they are (nearly) collinear (second singular value of H
    below ``rel_tol`` times the first), the fit is undetermined and R, t are NaN.

    Written for one point set (jitted; vmap over frames at the call site). Differentiable away
    from degenerate (repeated singular value) configurations.

    Args:
        source: N points in the reference frame (e.g. the cluster in the static trial).
        target: the same N points observed in the current frame.
        weights: optional non-negative weight per point (default 1).
        min_points: least number of usable points.
        rel_tol: collinearity threshold on the singular values.

    Returns:
        (R [3, 3] proper rotation, t [3]).
    """
    a = jnp.asarray(source)
    b = jnp.asarray(target)
    if a.ndim != 2 or a.shape[-1] != 3 or a.shape != b.shape:
        raise ValueError(f"source and target must both be [N, 3], got {a.shape} and {b.shape}")
    w = jnp.ones(a.shape[0], a.dtype) if weights is None else jnp.asarray(weights, a.dtype)
    if w.shape != a.shape[:1]:
        raise ValueError(f"weights must have shape [{a.shape[0]}], got {w.shape}")
    valid = jnp.all(jnp.isfinite(a), -1) & jnp.all(jnp.isfinite(b), -1) & (w > 0)
    w = jnp.where(valid, w, 0.0)
    a = jnp.where(valid[:, None], a, 0.0)
    b = jnp.where(valid[:, None], b, 0.0)
    total = jnp.sum(w)
    safe_total = jnp.where(total > 0, total, 1.0)
    a_bar = jnp.sum(w[:, None] * a, 0) / safe_total
    b_bar = jnp.sum(w[:, None] * b, 0) / safe_total
    h = (w[:, None] * (a - a_bar)).T @ (b - b_bar)
    u, s, vt = jnp.linalg.svd(h)
    v = vt.T
    d = jnp.sign(jnp.linalg.det(v @ u.T))
    d = jnp.where(d == 0, 1.0, d)
    r = v @ jnp.diag(jnp.stack([jnp.ones_like(d), jnp.ones_like(d), d])) @ u.T
    t = b_bar - r @ a_bar
    ok = (jnp.sum(valid) >= min_points) & (s[1] > rel_tol * s[0]) & (s[0] > 0)
    nan = jnp.array(jnp.nan, a.dtype)
    return jnp.where(ok, r, nan), jnp.where(ok, t, nan)


_rigid_fit_frames = jax.jit(jax.vmap(rigid_fit, in_axes=(None, 0)))


def carry_landmarks(
    static: MotionRecording,
    dynamic: MotionRecording,
    landmarks: Mapping[str, Sequence[str]],
) -> MotionRecording:
    """Carry anatomical landmarks from a static trial into a dynamic trial by cluster fits.

    For each landmark, its position and its cluster's marker positions are averaged over the static
    trial (the subject stands still), the cluster is fitted rigidly (:func:`rigid_fit`) to the same
    markers in every dynamic frame, and the landmark moves with it: l(t) = R(t) l_static + t(t).
    Frames where fewer than 3 cluster markers are seen give NaN.

    Args:
        static: the static (calibration) trial, where landmarks and clusters are both seen.
        dynamic: the trial to add the landmarks to.
        landmarks: landmark name -> names of the (at least 3) cluster markers that carry it. Names
            match with or without a Vicon subject prefix.

    Returns:
        ``dynamic`` with the landmark trajectories replacing (or appended to) its columns, named as
        in ``static``; ``metadata["carried_landmarks"]`` lists them.
    """
    names = list(dynamic.names)
    positions = dynamic.positions
    new_columns: dict[str, np.ndarray] = {}
    by_cluster: dict[tuple[str, ...], list[str]] = {}
    for landmark, cluster in landmarks.items():
        cluster = tuple(cluster)
        if len(cluster) < 3:
            raise ValueError(
                f"landmark {landmark!r}: a cluster needs at least 3 markers, got {list(cluster)}"
            )
        by_cluster.setdefault(cluster, []).append(landmark)

    with jax.enable_x64(True):
        for cluster, members in by_cluster.items():
            ref_idx = [_index(static, m, "static trial") for m in cluster]
            dyn_idx = [_index(dynamic, m, "dynamic trial") for m in cluster]
            ref_cluster = _static_mean(static, ref_idx, cluster)
            r, t = _rigid_fit_frames(ref_cluster, positions[:, dyn_idx])
            r, t = np.asarray(r), np.asarray(t)
            for landmark in members:
                li = _index(static, landmark, "static trial")
                (ref_landmark,) = _static_mean(static, [li], (landmark,))
                carried = np.einsum("tij,j->ti", r, ref_landmark) + t
                new_columns[static.names[li]] = carried

    extra = []
    positions = positions.copy()
    for name, column in new_columns.items():
        k = resolve_name(dynamic.names, name)
        if k is None:
            base = name.rsplit(":", 1)[-1]
            k = resolve_name(dynamic.names, base)
        if k is None:
            extra.append(column)
            names.append(name)
        else:
            positions[:, k] = column
    if extra:
        positions = np.concatenate([positions, np.stack(extra, axis=1)], axis=1)
    metadata = dict(dynamic.metadata)
    metadata["carried_landmarks"] = {k: tuple(v) for k, v in landmarks.items()}
    metadata["static_trial"] = static.source
    return dynamic._replace(names=tuple(names), positions=positions, metadata=metadata)


def _index(recording: MotionRecording, name: str, role: str) -> int:
    k = resolve_name(recording.names, name)
    if k is None:
        raise ValueError(
            f"marker {name!r} is not in the {role} {recording.source or ''}; names are: "
            f"{', '.join(recording.names)}"
        )
    return k


def _static_mean(static: MotionRecording, idx: list[int], names: Sequence[str]) -> np.ndarray:
    block = static.positions[:, idx]  # [T, M, 3]
    seen = np.all(np.isfinite(block), axis=-1)
    missing = [n for n, s in zip(names, seen.any(axis=0)) if not s]
    if missing:
        raise ValueError(
            f"static trial {static.source or ''}: marker(s) {', '.join(missing)} are never seen, "
            "so they cannot be fixed in their cluster's frame"
        )
    return np.nanmean(block, axis=0)
