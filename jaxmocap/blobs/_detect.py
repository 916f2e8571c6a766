"""Skin blob detection for automatic (re-)initialisation, in JAX.

1. **Blob peaks per image**: the skin mask is summed over ``cell`` x ``cell`` cells into a
   summed-area table; at every cell corner and for each half-side ``s`` (in cells) of
   ``scales`` the centre-surround score ``q = f_in - f_ring`` is evaluated (skin fraction of the
   square of half-side ``s`` minus that of the frame out to ``s * k_out / k_in``; the same score
   as the tracker's likelihood). ``q`` is high only for a compact skin region of about the
   square's size: it stays low inside large regions (a wooden door) and along thin or elongated
   ones (a skin-coloured stripe touching a hand, the neck below the face). The maximum over
   scales gives a score map and a radius map ``r = s * cell / k_in``; local maxima (3 x 3) above
   ``min_score`` are the peaks, the ``K`` best are kept and their centres moved to the centroid
   of the skin inside a disc of radius ``1.5 r`` (two mean-shift steps on the full mask).
2. **Stereo matching**: every left/right pair of peaks is triangulated
   (:func:`jaxmocap.cameras.triangulate`); a pair is admissible if both reprojection errors are
   small, the point lies in the depth range in front of both cameras and the radii agree; pairs
   are picked greedily by cost (reprojection error plus size mismatch), each peak used once.

The 3-D candidates carry a metric radius ``r * depth / f``, which tells a head from a hand without
knowing where they are.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float

from ..cameras import StereoRig, project, stereo_reprojection_residuals, triangulate
from ._boxes import cell_integral


DEFAULT_SCALES = (1, 2, 3, 4, 5, 6, 8)
"""Half-sides (in cells) of the detector's inner squares."""


class SkinPeaks(NamedTuple):
    """The best blob peaks of one image (sorted by score, best first)."""

    centre: Float[Array, "K 2"]
    """Centre ``(u, v)`` in pixels (after mean shift)."""
    radius: Float[Array, " K"]
    """Radius in pixels of the best-scoring scale."""
    score: Float[Array, " K"]
    """Centre-surround score ``q`` in [-1, 1]."""
    valid: Bool[Array, " K"]
    """False for padding entries (fewer than K peaks above ``min_score``)."""


class BlobCandidates(NamedTuple):
    """Stereo-matched skin peaks: 3-D skin blob candidates."""

    position: Float[Array, "K 3"]
    """Triangulated centre in the rig's world frame (metres)."""
    radius: Float[Array, " K"]
    """Metric radius (metres)."""
    score: Float[Array, " K"]
    """Smaller of the two image scores."""
    centres: Float[Array, "K 2 2"]
    """The matched image centres (left, right)."""
    valid: Bool[Array, " K"]
    """False for unused entries."""


def _window_sums(table: Array, half: int) -> Array:
    """Sum of the square of half-side ``half`` cells around every cell corner."""
    n_y, n_x = table.shape[0] - 1, table.shape[1] - 1
    t = jnp.pad(table, half, mode="edge")
    a = t[2 * half : 2 * half + n_y + 1, 2 * half : 2 * half + n_x + 1]
    b = t[0 : n_y + 1, 2 * half : 2 * half + n_x + 1]
    c = t[2 * half : 2 * half + n_y + 1, 0 : n_x + 1]
    d = t[0 : n_y + 1, 0 : n_x + 1]
    return (a - b - c + d).astype(jnp.float32)


def _local_max(x: Array) -> Array:
    p = jnp.pad(x, 1, constant_values=-jnp.inf)
    n_y, n_x = x.shape
    m = x
    for dy in range(3):
        for dx in range(3):
            if (dy, dx) != (1, 1):
                m = jnp.maximum(m, p[dy : dy + n_y, dx : dx + n_x])
    return x >= m


def mean_shift_centre(
    mask: Bool[Array, "H W"], centre: Float[Array, "2"], radius: Float[Array, ""], *,
    samples: int = 64, iterations: int = 2,
) -> Float[Array, "2"]:  # fmt: skip
    """Move ``centre`` to the centroid of the skin pixels in the disc of radius ``1.5 radius``.

    The disc is sampled on the pixel lattice with an integer stride (``samples`` per side), so
    every sample is a pixel centre.

    Args:
        mask: skin mask.
        centre: start ``(u, v)``.
        radius: blob radius in pixels.
        samples: lattice samples per side (static).
        iterations: mean-shift steps (static).

    Returns:
        The new centre (the start where the disc holds no skin).
    """
    H, W = mask.shape
    w = 1.5 * radius
    stride = jnp.maximum(jnp.ceil(2.0 * w / samples), 1.0)
    offs = (jnp.arange(samples, dtype=centre.dtype) - samples // 2) * stride

    def body(_, c):
        base = jnp.rint(c)
        uu = (base[0] + offs)[None, :]
        vv = (base[1] + offs)[:, None]
        inside = (uu >= 0) & (uu <= W - 1) & (vv >= 0) & (vv <= H - 1)
        ui = jnp.clip(uu, 0, W - 1).astype(jnp.int32)
        vi = jnp.clip(vv, 0, H - 1).astype(jnp.int32)
        wgt = (mask[vi, ui] & inside & ((uu - c[0]) ** 2 + (vv - c[1]) ** 2 <= w * w)).astype(
            c.dtype
        )
        n = jnp.sum(wgt)
        new = jnp.stack([jnp.sum(wgt * uu), jnp.sum(wgt * vv)]) / jnp.maximum(n, 1.0)
        return jnp.where(n > 0, new, c)

    return lax.fori_loop(0, iterations, body, centre)


def skin_peaks(
    mask: Bool[ArrayLike, "H W"],
    *,
    cell: int = 4,
    scales: tuple[int, ...] = DEFAULT_SCALES,
    inner_scale: float = 0.75,
    outer_scale: float = 1.8,
    max_peaks: int = 8,
    min_score: float = 0.35,
) -> SkinPeaks:
    """The ``max_peaks`` best compact skin blobs of a mask (module docstring, step 1).

    Args:
        mask: skin mask of one image.
        cell: cell size in pixels (static).
        scales: inner half-sides in cells (static).
        inner_scale: ``k_in``, inner half-side over blob radius.
        outer_scale: ``k_out``, outer half-side over blob radius (> ``k_in``).
        max_peaks: K (static).
        min_score: smallest score of a valid peak.

    Returns:
        :class:`SkinPeaks`.
    """
    m = jnp.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"mask must have shape (H, W); got {m.shape}")
    if not scales or any(int(s) != s or s < 1 for s in scales):
        raise ValueError(f"scales must be positive integers (cells); got {scales!r}")
    if not outer_scale > inner_scale > 0:
        raise ValueError(f"need outer_scale > inner_scale > 0; got {outer_scale}, {inner_scale}")
    table = cell_integral(m, cell)
    best_q, best_r = None, None
    for s in scales:
        o = max(int(round(s * outer_scale / inner_scale)), s + 1)
        n_in = _window_sums(table, s)
        n_out = _window_sums(table, o)
        a2 = float((2 * s * cell) ** 2)
        b2 = float((2 * o * cell) ** 2)
        q = n_in / a2 - (n_out - n_in) / (b2 - a2)
        r = jnp.float32(s * cell / inner_scale)
        if best_q is None:
            best_q, best_r = q, jnp.full_like(q, r)
        else:
            better = q > best_q
            best_q = jnp.where(better, q, best_q)
            best_r = jnp.where(better, r, best_r)
    peak = _local_max(best_q) & (best_q >= min_score)
    n_x = best_q.shape[1]
    score, idx = lax.top_k(jnp.where(peak, best_q, -2.0).reshape(-1), max_peaks)
    i, j = idx // n_x, idx % n_x
    dtype = jnp.result_type(float)
    centre = jnp.stack([j * cell - 0.5, i * cell - 0.5], axis=-1).astype(dtype)
    radius = best_r.reshape(-1)[idx].astype(dtype)
    centre = jax.vmap(lambda c, r: mean_shift_centre(m, c, r))(centre, radius)
    return SkinPeaks(centre=centre, radius=radius, score=score, valid=score >= min_score)


def match_stereo(
    rig: StereoRig,
    left: SkinPeaks,
    right: SkinPeaks,
    *,
    depth_range: tuple[float, float] = (0.4, 6.0),
    max_reprojection: float = 3.0,
    max_radius_ratio: float = 1.7,
) -> BlobCandidates:
    """Match left and right peaks into 3-D candidates (module docstring, step 2).

    Args:
        rig: the stereo rig.
        left: peaks of the left image.
        right: peaks of the right image.
        depth_range: admissible depth in both cameras (metres).
        max_reprojection: admissible reprojection error in pixels, plus 15 % of the radius in
            pixels (centres of a blob seen from two sides differ a little).
        max_radius_ratio: admissible ratio of the two image radii.

    Returns:
        :class:`BlobCandidates` with K entries.
    """
    dtype = rig.left.intrinsics.dtype
    K = left.centre.shape[0]
    cl = jnp.broadcast_to(left.centre[:, None, :].astype(dtype), (K, K, 2))
    cr = jnp.broadcast_to(right.centre[None, :, :].astype(dtype), (K, K, 2))
    X = triangulate(rig, cl, cr)  # (K, K, 3)
    res = stereo_reprojection_residuals(rig, X, cl, cr).reshape(K, K, 2, 2)
    err = jnp.max(jnp.sqrt(jnp.sum(res * res, axis=-1)), axis=-1)
    zl = project(rig.left, X).depth
    zr = project(rig.right, X).depth
    rl = jnp.broadcast_to(left.radius[:, None].astype(dtype), (K, K))
    rr = jnp.broadcast_to(right.radius[None, :].astype(dtype), (K, K))
    ratio = jnp.maximum(rl, rr) / jnp.maximum(jnp.minimum(rl, rr), 1e-6)
    r_px = 0.5 * (rl + rr)
    ok = (
        left.valid[:, None]
        & right.valid[None, :]
        & (zl > depth_range[0])
        & (zl < depth_range[1])
        & (zr > depth_range[0])
        & (zr < depth_range[1])
        & (err < max_reprojection + 0.15 * r_px)
        & (ratio < max_radius_ratio)
        & jnp.all(jnp.isfinite(X), axis=-1)
    )
    cost = jnp.where(ok, err / (1.0 + 0.15 * r_px) + jnp.log(ratio), jnp.inf)

    def pick(c, _):
        flat = jnp.argmin(c)
        i, j = flat // K, flat % K
        good = jnp.isfinite(c[i, j])
        c = jnp.where((jnp.arange(K)[:, None] == i) | (jnp.arange(K)[None, :] == j), jnp.inf, c)
        return c, (i, j, good)

    _, (ii, jj, good) = lax.scan(pick, cost, None, length=K)
    pos = X[ii, jj]
    radius = r_px[ii, jj] * zl[ii, jj] / rig.left.intrinsics[0]
    score = jnp.minimum(left.score[ii], right.score[jj]).astype(dtype)
    centres = jnp.stack([cl[ii, jj], cr[ii, jj]], axis=1)
    return BlobCandidates(position=pos, radius=radius, score=score, centres=centres, valid=good)
