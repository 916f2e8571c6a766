"""Box sums of a skin mask in O(1): a summed-area table over cells, sampled bilinearly.

The mask is first summed over ``cell`` x ``cell`` pixel cells (a reshape and a sum, cheap), then
turned into a summed-area table ``S`` of shape ``(Hc + 1, Wc + 1)`` (``S[i, j]`` = skin pixels in
cell rows ``< i`` and cell columns ``< j``). Pixel ``(u, v)`` covers ``[u - 0.5, u + 0.5) x
[v - 0.5, v + 0.5)``, so cell corner ``j`` lies at ``x = j * cell - 0.5``. The number of skin pixels
in a continuous box ``[x0, x1] x [y0, y1]`` is ``S(y1, x1) - S(y0, x1) - S(y1, x0) + S(y0, x0)``
with ``S`` interpolated bilinearly between cell corners, which is exact for boxes on cell borders
and assumes skin spread evenly inside a cell otherwise (with ``cell = 1`` it is exact for every
box on pixel borders). Outside the image counts as no skin. Box sums are smooth in the box
position, which keeps particle weights from jumping by whole pixels.
"""

import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float, Int


def cell_integral(mask: Bool[ArrayLike, "H W"], cell: int) -> Int[Array, "Hc+1 Wc+1"]:
    """Summed-area table of ``mask`` over ``cell`` x ``cell`` cells (module docstring).

    Args:
        mask: boolean image.
        cell: cell side in pixels (static); the image is padded with zeros to a multiple.

    Returns:
        ``int32`` table with a leading zero row and column.
    """
    m = jnp.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"mask must have shape (H, W); got {m.shape}")
    if isinstance(cell, bool) or int(cell) != cell or cell < 1:
        raise ValueError(f"cell must be a positive integer; got {cell!r}")
    H, W = m.shape
    Hc, Wc = -(-H // cell), -(-W // cell)
    x = m.astype(jnp.int32)
    if (Hc * cell, Wc * cell) != (H, W):
        x = jnp.pad(x, ((0, Hc * cell - H), (0, Wc * cell - W)))
    if cell > 1:
        x = x.reshape(Hc, cell, Wc, cell).sum(axis=(1, 3))
    # associative_scan: several times faster than jnp.cumsum (reduce_window) on XLA:CPU
    s = lax.associative_scan(jnp.add, lax.associative_scan(jnp.add, x, axis=0), axis=1)
    return jnp.pad(s, ((1, 0), (1, 0)))


def _sample(table: Array, gy: Array, gx: Array) -> Array:
    """Bilinear value of ``table`` at fractional corner coordinates (clamped to the table)."""
    n_y, n_x = table.shape[0] - 1, table.shape[1] - 1
    gy = jnp.clip(gy, 0.0, n_y)
    gx = jnp.clip(gx, 0.0, n_x)
    i0 = jnp.clip(jnp.floor(gy).astype(jnp.int32), 0, n_y - 1)
    j0 = jnp.clip(jnp.floor(gx).astype(jnp.int32), 0, n_x - 1)
    fy = gy - i0.astype(gy.dtype)
    fx = gx - j0.astype(gx.dtype)
    t = table.astype(gy.dtype)
    a = t[i0, j0]
    b = t[i0, j0 + 1]
    c = t[i0 + 1, j0]
    d = t[i0 + 1, j0 + 1]
    return (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy


def box_count(
    table: Int[ArrayLike, "Hc+1 Wc+1"],
    cell: int,
    x0: Float[ArrayLike, "*batch"],
    x1: Float[ArrayLike, "*batch"],
    y0: Float[ArrayLike, "*batch"],
    y1: Float[ArrayLike, "*batch"],
) -> Float[Array, "*batch"]:
    """Skin pixels inside the continuous boxes ``[x0, x1] x [y0, y1]`` (pixel coordinates).

    Args:
        table: :func:`cell_integral` of the mask.
        cell: the cell size it was built with (static).
        x0: left edges (``u - 0.5`` is the left border of pixel column ``u``).
        x1: right edges.
        y0: top edges.
        y1: bottom edges.

    Returns:
        Interpolated counts (exact on cell borders), 0 for boxes outside the image.
    """
    table = jnp.asarray(table)
    x0, x1, y0, y1 = (jnp.asarray(a) for a in (x0, x1, y0, y1))
    g = lambda x: (x + 0.5) / cell
    gx0, gx1, gy0, gy1 = g(x0), g(x1), g(y0), g(y1)
    return (
        _sample(table, gy1, gx1)
        - _sample(table, gy0, gx1)
        - _sample(table, gy1, gx0)
        + _sample(table, gy0, gx0)
    )
