"""Edge cue (Eqs. 1-2), distance cue (Eqs. 3-4) and their fusion (Algorithm 1).

Notation of Azad et al. (2008): e_g = w_g, the mean of (1 - gradient) over the projected contour
points, averaged over the two cameras; e_d = |p_h - f_d(s)|^2, the squared distance between the
measured hand and the model hand.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from ..cameras import Camera, project
from ._config import FilterParams, TrackerConfig


def bilinear_lookup(image: Float[Array, "H W"], uv: Float[Array, "*batch 2"]) -> Float[Array, " *batch"]:
    """Bilinear interpolation of ``image`` at pixel coordinates (u = column, v = row).

    Pixel centres are at integer coordinates (OpenCV). Points outside the image read 0, i.e. no
    gradient there (Eq. 1 then counts them as full edge error).
    """
    h, w = image.shape
    u, v = uv[..., 0], uv[..., 1]
    inside = (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
    u = jnp.clip(u, 0.0, w - 1.0)
    v = jnp.clip(v, 0.0, h - 1.0)
    u0 = jnp.clip(jnp.floor(u), 0, w - 2).astype(jnp.int32)
    v0 = jnp.clip(jnp.floor(v), 0, h - 2).astype(jnp.int32)
    fu, fv = u - u0, v - v0
    flat = image.reshape(-1)
    i00 = v0 * w + u0
    g00, g01 = flat[i00], flat[i00 + 1]
    g10, g11 = flat[i00 + w], flat[i00 + w + 1]
    val = (1 - fv) * ((1 - fu) * g00 + fu * g01) + fv * ((1 - fu) * g10 + fu * g11)
    return jnp.where(inside, val, 0.0)


def edge_error(
    gradient: Float[Array, "H W"], camera: Camera, points: Float[Array, "K 3"],
    valid: Bool[Array, " K"] | None = None,
) -> Float[Array, ""]:  # fmt: skip
    """Eq. (1): w_g = 1 - mean of the gradient image along the projected contour points.

    Points behind the camera or outside the image count as gradient 0; points marked invalid
    (degenerate contour) too.
    """
    proj = project(camera, points)
    g = bilinear_lookup(gradient, proj.pixels)
    ok = proj.in_front
    if valid is not None:
        ok = ok & valid
    g = jnp.where(ok, g, 0.0)
    return 1.0 - jnp.mean(g)


def fuse_prioritized(
    e_g: Float[Array, "*batch"], e_d: Float[Array, "*batch"], e_d_prev: Float[Array, ""],
    config: TrackerConfig, hand_measured: Bool[Array, ""], params: FilterParams | None = None,
) -> tuple[Float[Array, "*batch"], Float[Array, "*batch"], Float[Array, "*batch"]]:  # fmt: skip
    """Algorithm 1 steps 3-6, returning (log pi, e_g used, e_d used).

    Step 3: within t_d of the measured hand the distance error is 0, outside it the edge error is
    1; step 4 divides by the previous frame's distance error (floored, see
    ``TrackerConfig.min_prev_distance``) and scales by s_d; step 5 cuts it at 50; step 6
    pi = exp(-(e_d + s_g e_g)). Without a hand measurement only the edge cue is used.
    With ``config.fusion_softness > 0`` the step 3 test is a logistic step in the distance.
    ``params`` (traced values of t_d, s_g, s_d) override the config's.
    """
    t_d, s_g, s_d = (config.t_d, config.s_g, config.s_d) if params is None else params[:3]
    if config.fusion_softness > 0:
        dist = jnp.sqrt(jnp.maximum(e_d, 1e-12))
        near = jax.nn.sigmoid((t_d - dist) / config.fusion_softness)
    else:
        near = (e_d < t_d**2).astype(e_d.dtype)
    e_d1 = (1.0 - near) * e_d
    e_g1 = near * e_g + (1.0 - near)
    e_d2 = s_d * e_d1 / jnp.maximum(e_d_prev, config.min_prev_distance**2)
    e_d3 = jnp.minimum(e_d2, config.cutoff)
    e_d3 = jnp.where(hand_measured, e_d3, 0.0)
    e_g1 = jnp.where(hand_measured, e_g1, e_g)
    return -(e_d3 + s_g * e_g1), e_g1, e_d3


def fuse_product(
    e_g: Float[Array, "*batch"], e_d: Float[Array, "*batch"], e_d_prev: Float[Array, ""],
    config: TrackerConfig, hand_measured: Bool[Array, ""], params: FilterParams | None = None,
) -> tuple[Float[Array, "*batch"], Float[Array, "*batch"], Float[Array, "*batch"]]:  # fmt: skip
    """Conventional fusion: the product of Eqs. (2) and (4), with the same normalisation of e_d
    by the previous frame's error and the same cut-off, so only the prioritisation differs."""
    s_g, s_d = (config.s_g, config.s_d) if params is None else (params.s_g, params.s_d)
    e_dn = jnp.minimum(s_d * e_d / jnp.maximum(e_d_prev, config.min_prev_distance**2), config.cutoff)
    e_dn = jnp.where(hand_measured, e_dn, 0.0)
    return -(e_dn + s_g * e_g), e_g, e_dn


def fuse(e_g, e_d, e_d_prev, config: TrackerConfig, hand_measured, params: FilterParams | None = None):
    """The configured fusion (``config.fusion``) of edge and distance errors into log weights."""
    if config.fusion == "prioritized":
        return fuse_prioritized(e_g, e_d, e_d_prev, config, hand_measured, params)
    return fuse_product(e_g, e_d, e_d_prev, config, hand_measured, params)
