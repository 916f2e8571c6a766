"""A serial arm chain in the compact form the per-frame solve iterates on.

The solve evaluates one arm's TCP and its position Jacobian dozens of times per frame inside
``while`` loops (LM, Jacobian transpose) and 3^n times per frame for the candidates. The general
tree forward kinematics of :mod:`kinematics` is built for large batches of whole trees; inside a
loop over one 7-joint chain its level-by-level bookkeeping and autodiff Jacobians cost more than
the arithmetic (measured: about 0.3 ms per LM iteration against about 0.02 ms here, see
``benchmarks/retarget.py``). So the chain from the arm base to the TCP is folded once into, per
joint, the fixed transform ``F_k`` from the previous joint's frame and the unit axis ``a_k``::

    TCP(q) = F_1 M_1(q_1) F_2 M_2(q_2) ... F_n M_n(q_n) tip

(``M_k`` a rotation about or a translation along ``a_k``), and evaluated with closed-form
Rodrigues rotations and the geometric Jacobian ``J_k = z_k x (p - o_k)`` (revolute) or ``z_k``
(prismatic). The tests check it against :func:`kinematics.frame_positions` and
:func:`kinematics.jacobian` of the same tree.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from kinematics import KinematicTree


class SerialChain(eqx.Module):
    """A serial chain folded into per-joint fixed transforms and unit axes."""

    fixed: Float[Array, "n 4 4"]
    """F_k: from joint k-1's moved frame (the base for k = 1) to joint k's frame."""
    axes: Float[Array, "n 3"]
    """Unit joint axes in their own frames."""
    tip: Float[Array, " 3"]
    """The end point in the last joint's moved frame."""
    prismatic: tuple[bool, ...] = eqx.field(static=True)

    @property
    def num_joints(self) -> int:
        return len(self.prismatic)

    @classmethod
    def from_tree(cls, tree: KinematicTree, tip_frame: str | int) -> SerialChain:
        """Fold the path from a tree's root to ``tip_frame`` (whose joints are all the tree's).

        Raises:
            ValueError: the tree has joints off that path, or joints out of path order.
        """
        f = tree.frame_index(tip_frame) if isinstance(tip_frame, str) else int(tip_frame)
        path = tree.ancestors(f)
        joints = [tree.frame_joints[i] for i in path if tree.frame_joints[i] >= 0]
        if joints != list(range(tree.num_joints)):
            raise ValueError(
                f"{tree.name}: a serial chain needs every joint on the path to "
                f"{tree.frame_names[f]!r}, in order; the path has joints {joints}"
            )
        origins = np.asarray(tree.origins, dtype=np.float64)
        axes = np.asarray(tree.axes, dtype=np.float64)
        fixed, ax, prism = [], [], []
        acc = np.eye(4)
        for i in path:
            acc = acc @ origins[i]
            if tree.joint_types[i] != "fixed":
                fixed.append(acc)
                ax.append(axes[i] / np.linalg.norm(axes[i]))
                prism.append(tree.joint_types[i] == "prismatic")
                acc = np.eye(4)
        dtype = tree.origins.dtype
        return cls(fixed=jnp.asarray(np.stack(fixed), dtype=dtype), axes=jnp.asarray(np.stack(ax), dtype=dtype),
                   tip=jnp.asarray(acc[:3, 3], dtype=dtype), prismatic=tuple(prism))  # fmt: skip


def _mm(a: Array, b: Array) -> Array:
    """3x3 @ 3x3 as a broadcast multiply-add (fuses with its neighbours; a dot would not)."""
    return jnp.sum(a[..., :, :, None] * b[..., None, :, :], axis=-2)


def _mv(a: Array, v: Array) -> Array:
    """3x3 @ 3 as a broadcast multiply-add."""
    return jnp.sum(a * v[..., None, :], axis=-1)


def _rodrigues(axis: Array, angle: Array) -> Array:
    """Rotation by ``angle`` about the unit ``axis`` (broadcasts over leading axes of angle)."""
    c, s = jnp.cos(angle)[..., None, None], jnp.sin(angle)[..., None, None]
    x, y, z = axis[0], axis[1], axis[2]
    zero = jnp.zeros_like(x)
    k = jnp.stack([jnp.stack([zero, -z, y]), jnp.stack([z, zero, -x]), jnp.stack([-y, x, zero])])
    return c * jnp.eye(3, dtype=axis.dtype) + s * k + (1.0 - c) * jnp.outer(axis, axis)


def chain_tcp_jacobian(chain: SerialChain, q: Float[Array, " n"]) -> tuple[Float[Array, " 3"], Float[Array, "3 n"]]:
    """TCP position and its position Jacobian d TCP / d q (geometric, exact)."""
    rot = jnp.eye(3, dtype=q.dtype)
    pos = jnp.zeros(3, dtype=q.dtype)
    zs, os_ = [], []
    for k in range(chain.num_joints):
        f = chain.fixed[k]
        pos = pos + _mv(rot, f[:3, 3])
        rot = _mm(rot, f[:3, :3])
        z = _mv(rot, chain.axes[k])
        zs.append(z)
        os_.append(pos)
        if chain.prismatic[k]:
            pos = pos + z * q[k]
        else:
            rot = _mm(rot, _rodrigues(chain.axes[k], q[k]))
    tcp = pos + _mv(rot, chain.tip)
    cols = [z if chain.prismatic[k] else jnp.cross(z, tcp - o) for k, (z, o) in enumerate(zip(zs, os_))]
    return tcp, jnp.stack(cols, axis=-1)


@jax.custom_jvp
def chain_tcp(chain: SerialChain, q: Float[Array, " n"]) -> Float[Array, " 3"]:
    """TCP position; its JVP uses the geometric Jacobian (one pass for value and derivative)."""
    return chain_tcp_jacobian(chain, q)[0]


@chain_tcp.defjvp
def _chain_tcp_jvp(primals, tangents):
    chain, q = primals
    _, dq = tangents
    tcp, jac = chain_tcp_jacobian(chain, q)
    return tcp, jnp.sum(jac * dq, axis=-1)


def grid_tcps(chain: SerialChain, values: Float[Array, "n 3"]) -> Float[Array, "3 M"]:
    """TCP of every configuration of the grid ``values[k, c_k]`` (3^n of them, joint 0 the most
    significant index), exactly, from the tip backwards: 3 + 9 + ... + 3^n point transforms.

    Returns coordinates first, [3, 3^n] (the long axis last is what vectorises on a CPU).
    """
    pts = chain.tip[:, None]  # (3, m)
    for k in range(chain.num_joints - 1, -1, -1):
        f, axis, v = chain.fixed[k], chain.axes[k], values[k]
        m = pts.shape[1]
        if chain.prismatic[k]:
            local = pts[None, :, :] + v[:, None, None] * axis[None, :, None]  # (c, 3, m)
        else:
            rot = _rodrigues(axis, v)  # (c, 3, 3)
            local = (rot[:, :, 0, None] * pts[None, 0:1, :] + rot[:, :, 1, None] * pts[None, 1:2, :]
                     + rot[:, :, 2, None] * pts[None, 2:3, :])  # (c, 3, m)  # fmt: skip
        world = (f[None, :3, 0, None] * local[:, 0:1, :] + f[None, :3, 1, None] * local[:, 1:2, :]
                 + f[None, :3, 2, None] * local[:, 2:3, :] + f[None, :3, 3, None])  # fmt: skip
        pts = jnp.moveaxis(world, 0, 1).reshape(3, 3 * m)  # index c * m + m'
    return pts
