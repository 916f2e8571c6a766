"""Shared test helpers: reference implementations from other libraries, made exact."""

import math

import numpy as np


def pk_chain_float64(urdf_text, monkeypatch):
    """A pytorch-kinematics chain with origins converted in float64.

    pytorch-kinematics 0.10 converts each URDF ``rpy`` through a float32 tensor
    (``pytorch_kinematics.urdf._convert_transform``) and normalises joint axes in float32, an
    error of ~1e-7 m; this replaces those conversions by exact float64 ones so that its FK can serve as a 1e-9 reference.
    """
    import pytorch_kinematics as pk
    import pytorch_kinematics.transforms as tf
    import pytorch_kinematics.urdf as pk_urdf
    import torch

    def convert(origin):
        if origin is None:
            return tf.Transform3d(dtype=torch.float64)
        r, p, y = (float(v) for v in (origin.rpy or (0, 0, 0)))
        cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
        rot = torch.tensor(
            [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
             [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
             [-sp, cp * sr, cp * cr]], dtype=torch.float64)  # fmt: skip
        pos = torch.tensor([float(v) for v in (origin.xyz or (0, 0, 0))], dtype=torch.float64)
        return tf.Transform3d(rot=rot, pos=pos, dtype=torch.float64)

    class Chain64(pk_urdf.chain.Chain):
        def __init__(self, root_frame, dtype=torch.float64, device="cpu"):
            super().__init__(root_frame, dtype=dtype, device=device)

    class Joint64(pk_urdf.frame.Joint):  # joint axes are normalised in float32 otherwise
        def __init__(self, *args, dtype=torch.float64, **kwargs):
            super().__init__(*args, dtype=dtype, **kwargs)

    monkeypatch.setattr(pk_urdf, "_convert_transform", convert)
    monkeypatch.setattr(pk_urdf.frame, "Joint", Joint64)
    monkeypatch.setattr(pk_urdf.chain, "Chain", Chain64)
    return pk.build_chain_from_urdf(urdf_text).to(dtype=torch.float64)


def pk_fk_all(chain, names, q):
    """pytorch-kinematics FK of frames ``names`` for configurations q (N, J): (N, len(names), 4, 4)."""
    import torch

    out = chain.forward_kinematics(torch.as_tensor(np.asarray(q), dtype=torch.float64))
    return np.stack([out[n].get_matrix().numpy() for n in names], axis=1)


def finite_difference_jacobian(f, x, h=1e-6):
    """Central differences of f: R^n -> R^m at x, returned as (m, n)."""
    x = np.asarray(x, dtype=np.float64)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e.flat[i] = h
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))).ravel() / (2 * h))
    return np.stack(cols, axis=-1)


# ----------------------------------------------------------------------------- arm tracker


def tracker_test_pose(head=(0.0, -0.35, 2.0)):
    """A fixed upper-body pose with both arms bent, in front of the ARMAR head rig."""
    import jax.numpy as jnp

    import kinematics as kin

    la = np.array([0.5, 0.1, -0.6, -1.2])
    ra = np.array([0.4, 0.2, 0.5, -0.8])
    return kin.UpperBodyPose(jnp.asarray(head), jnp.zeros(3), jnp.asarray(la), jnp.asarray(ra),
                             jnp.array([0.01, 0.0, 0.0]), jnp.array([-0.01, 0.01, 0.0]))  # fmt: skip


def ideal_edge_maps(rig, dims, pose, n=30, blur=1.2):
    """Gradient maps with the model's own silhouette lines drawn in (an ideal edge image)."""
    import cv2
    import jax.numpy as jnp

    import kinematics as kin
    from jaxmocap.cameras import camera_center, project

    pts = kin.upper_body_points(dims, pose)
    out = []
    for cam in (rig.left, rig.right):
        img = np.zeros((cam.height, cam.width), np.float32)
        for arm in (0, 1):
            s, e, h = pts[1 + 3 * arm], pts[2 + 3 * arm], pts[3 + 3 * arm]
            c, _ = kin.arm_contour_points(dims, s, e, h, camera_center(cam), n)
            uv = np.asarray(project(cam, c.reshape(-1, 3)).pixels).reshape(4, n, 2)
            for line in uv:
                cv2.polylines(img, [np.round(line * 4).astype(np.int32)], False, 1.0, 2, cv2.LINE_AA, shift=2)
        img = cv2.GaussianBlur(img, (0, 0), blur)
        out.append(img / img.max())
    return jnp.asarray(np.stack(out)), pts
