"""Skin blob detection for automatic (re-)initialisation, in JAX.

1. Connected components of the skin mask on a coarse grid of ``cell`` x ``cell`` cells (a cell is
   on when at least half its pixels are skin): every on-cell starts with its own index as label;
   each iteration takes the minimum label of its 8-neighbourhood among on-cells and then jumps
   pointers (``label <- label[label]``), which merges a blob of diameter ``d`` cells in about
   ``log2(d)`` to ``d`` iterations. A fixed number of iterations keeps shapes static; a blob that
   has not merged yet stays split into parts (still usable as candidates).
2. Per component: area (skin pixels, from the cell fractions) and centroid (cell centres weighted
   by skin fraction); the ``K`` largest are kept.
3. Stereo matching: every left/right pair is triangulated (:func:`jaxmocap.cameras.triangulate`);
   a pair is admissible if both reprojection errors are small, the point lies in the depth range
   in front of both cameras and the areas agree; pairs are picked greedily by cost
   (reprojection error plus a size-mismatch term), each component used once.

The 3-D candidates carry a metric radius ``sqrt(area / pi) * depth / f``, which tells a head from
a hand without knowing where they are.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float

from ..cameras import StereoRig, project, stereo_reprojection_residuals, triangulate


class SkinComponents(NamedTuple):
    """The largest skin components of one image (sorted by area, largest first)."""

    centre: Float[Array, "K 2"]
    """Centroid ``(u, v)`` in pixels."""
    area: Float[Array, " K"]
    """Skin pixels in the component."""
    valid: Bool[Array, " K"]
    """False for padding entries (fewer than K components, or below the minimum area)."""


class BlobCandidates(NamedTuple):
    """Stereo-matched skin components: 3-D skin blob candidates."""

    position: Float[Array, "K 3"]
    """Triangulated centroid in the rig's world frame (metres)."""
    radius: Float[Array, " K"]
    """Metric radius ``sqrt(area / pi) * depth / fx`` (metres)."""
    area: Float[Array, " K"]
    """Mean area of the two image components (pixels)."""
    centres: Float[Array, "K 2 2"]
    """The matched image centroids (left, right)."""
    valid: Bool[Array, " K"]
    """False for unused entries."""


def _neighbourhood_min(lab: Array, big: int) -> Array:
    Hc, Wc = lab.shape
    p = jnp.pad(lab, 1, constant_values=big)
    out = lab
    for dy in range(3):
        for dx in range(3):
            out = jnp.minimum(out, p[dy : dy + Hc, dx : dx + Wc])
    return out


def skin_components(
    mask: Bool[ArrayLike, "H W"],
    *,
    cell: int = 4,
    max_components: int = 8,
    iterations: int = 24,
    min_area: float = 30.0,
) -> SkinComponents:
    """The ``max_components`` largest connected skin regions of a mask (module docstring).

    Args:
        mask: skin mask of one image.
        cell: coarse-grid cell size in pixels (static).
        max_components: K, the number of components returned (static).
        iterations: label-propagation iterations (static).
        min_area: components smaller than this (pixels) are marked invalid.

    Returns:
        :class:`SkinComponents`.
    """
    m = jnp.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"mask must have shape (H, W); got {m.shape}")
    H, W = m.shape
    Hc, Wc = -(-H // cell), -(-W // cell)
    x = jnp.pad(m.astype(jnp.float32), ((0, Hc * cell - H), (0, Wc * cell - W)))
    frac = x.reshape(Hc, cell, Wc, cell).mean(axis=(1, 3))
    on = frac >= 0.5
    n = Hc * Wc
    lab0 = jnp.where(on, jnp.arange(n, dtype=jnp.int32).reshape(Hc, Wc), n)

    def body(_, lab):
        lab = jnp.where(on, _neighbourhood_min(lab, n), n)
        flat = jnp.concatenate([lab.reshape(-1), jnp.array([n], jnp.int32)])
        lab = jnp.where(on, flat[lab], n)
        return jnp.where(on, flat[lab], n)

    lab = lax.fori_loop(0, iterations, body, lab0).reshape(-1)
    weight = jnp.where(on, frac, 0.0).reshape(-1) * float(cell * cell)
    uc = (jnp.arange(Wc, dtype=jnp.float32) * cell + (cell - 1) / 2.0)[None, :]
    vc = (jnp.arange(Hc, dtype=jnp.float32) * cell + (cell - 1) / 2.0)[:, None]
    su = (weight.reshape(Hc, Wc) * uc).reshape(-1)
    sv = (weight.reshape(Hc, Wc) * vc).reshape(-1)
    area = jax.ops.segment_sum(weight, lab, num_segments=n + 1)[:n]
    sum_u = jax.ops.segment_sum(su, lab, num_segments=n + 1)[:n]
    sum_v = jax.ops.segment_sum(sv, lab, num_segments=n + 1)[:n]
    top_area, idx = lax.top_k(area, max_components)
    denom = jnp.maximum(top_area, 1e-6)
    centre = jnp.stack([sum_u[idx] / denom, sum_v[idx] / denom], axis=-1)
    return SkinComponents(centre=centre, area=top_area, valid=top_area >= min_area)


def match_stereo(
    rig: StereoRig,
    left: SkinComponents,
    right: SkinComponents,
    *,
    depth_range: tuple[float, float] = (0.4, 6.0),
    max_reprojection: float = 4.0,
    max_area_ratio: float = 2.5,
) -> BlobCandidates:
    """Match left and right skin components into 3-D candidates (module docstring).

    Args:
        rig: the stereo rig.
        left: components of the left image.
        right: components of the right image.
        depth_range: admissible depth in both cameras (metres).
        max_reprojection: admissible reprojection error in pixels, plus 10 % of the component's
            radius in pixels (centroids of a blob seen from two sides differ a little).
        max_area_ratio: admissible ratio of the two areas.

    Returns:
        :class:`BlobCandidates` with K entries (K = components per image).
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
    al = jnp.broadcast_to(left.area[:, None].astype(dtype), (K, K))
    ar = jnp.broadcast_to(right.area[None, :].astype(dtype), (K, K))
    ratio = jnp.maximum(al, ar) / jnp.maximum(jnp.minimum(al, ar), 1e-6)
    r_px = jnp.sqrt(0.5 * (al + ar) / jnp.pi)
    ok = (
        left.valid[:, None]
        & right.valid[None, :]
        & (zl > depth_range[0])
        & (zl < depth_range[1])
        & (zr > depth_range[0])
        & (zr < depth_range[1])
        & (err < max_reprojection + 0.1 * r_px)
        & (ratio < max_area_ratio)
        & jnp.all(jnp.isfinite(X), axis=-1)
    )
    cost = jnp.where(ok, err / (1.0 + 0.1 * r_px) + jnp.log(ratio), jnp.inf)

    def pick(c, _):
        flat = jnp.argmin(c)
        i, j = flat // K, flat % K
        good = jnp.isfinite(c[i, j])
        c = jnp.where((jnp.arange(K)[:, None] == i) | (jnp.arange(K)[None, :] == j), jnp.inf, c)
        return c, (i, j, good)

    _, (ii, jj, good) = lax.scan(pick, cost, None, length=K)
    pos = X[ii, jj]
    z = zl[ii, jj]
    area = 0.5 * (al[ii, jj] + ar[ii, jj])
    radius = jnp.sqrt(area / jnp.pi) * z / rig.left.intrinsics[0]
    centres = jnp.stack([cl[ii, jj], cr[ii, jj]], axis=1)
    return BlobCandidates(position=pos, radius=radius, area=area, centres=centres, valid=good)
