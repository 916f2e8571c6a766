"""MMM -> ARMAR-IIIb retargeting (paper B) on real motions, against its baselines and a peer IK.

Motions (../shared/data): Bandai Namco BVH (wave right hand, wave both hands), UE-ADL Vicon CSV
(drinking DR1, reaching forward FR1, landmarks carried from the static trial), the KIT MMM motion
wave_left01 (v2.0 XML) and the ezc3d Vicon C3D test file. Each is converted into the MMM
(retarget converters; marker files by the MMM model fit), with the measured hands as designated
TCP targets where the capture gives them, then mapped onto ARMAR-IIIb by

* ``optimized``: paper B's candidates + bounded LM at the operating weight ``--tcp-weight``;
* ``optimized_paper_weight``: the same at paper B's weights (lambda = 1);
* ``one_to_one``, ``jacobian_transpose``: the baselines of paper B;
* ``peer_pytorch_kinematics``: pytorch-kinematics' damped least-squares IK (PseudoInverseIK,
  position only) on the same arm chains, targets, bounds and start (the one-to-one posture).

Per motion and method: ``joint_err_deg_mean`` (per DoF, against the reference sigma-hat projected on
the bounds (Eq. 2), over the measured arm joints), ``tcp_err_mm_mean``, ``tcp_err_mm_max`` and
``reachable_frac``; errors over frames whose targets are reachable (decided once, by the optimised
run's reachability check, for all methods) and over the arms the motion measures. Timings per
motion: ``frames_per_s_batch`` (all frames vmapped), ``online_ms_per_frame`` (one jitted call per
frame through :class:`retarget.OnlineRetargeter`, the streaming entry point), ``compile_s``.
Ablations: bounds by projection (paper) / active set / sin reparameterisation; candidates by vmap /
factored / none; vmapped against scanned frames. ``--plots DIR`` draws the analogues of paper B
Figs. 5 (marker data) and 6 (the markerless joint set: shoulders and elbow flexion only) and the
TCP-error / joint-error trade-off over the weight with paper B's operating point marked.

Usage: python benchmarks/retarget.py [--quick] [--json PATH] [--plots DIR] [--tcp-weight W]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

# Measured on these CPUs (DESIGN.md): the Eigen thread pool slows small fused kernels badly.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

import jax
import numpy as np


jax.config.update("jax_enable_x64", True)
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax.numpy as jnp  # noqa: E402

import retarget as rt  # noqa: E402

DATA = os.environ.get(
    "JAXMOCAP_SHARED_DATA",
    os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "..", "shared", "data"),
)
OPERATING_TCP_WEIGHT = 10.0
"""lambda of Eq. 1 for the ``optimized`` rows (paper B: 1; see the weight sweep)."""


# ----------------------------------------------------------------------------- motions


def _arm_points(points: np.ndarray) -> dict:
    """(shoulder, elbow, hand) per side from the tracker's 7 points (jaxmocap order)."""
    return {"left": points[:, [1, 2, 3]], "right": points[:, [4, 5, 6]]}


def load_motions(quick: bool) -> dict:
    """name -> MMMMotion, converted from the shared recordings."""
    from jaxmocap import io

    out = {}
    for key, fname in (("bandai_wave_right_hand", "dataset-2_wave-right-hand_normal_001.bvh"),
                       ("bandai_wave_both_hands", "dataset-2_wave-both-hands_normal_001.bvh")):  # fmt: skip
        rec = io.to_project_frame(io.read_motion(os.path.join(DATA, "motion", "bandai", fname)))
        pts, _ = io.extract_upper_body(rec, "bandai_bvh")
        out[key] = rt.bvh_to_mmm(rec, "bvh_bandai", arm_points=_arm_points(pts), name=key)
    static = io.read_motion(os.path.join(DATA, "motion", "ue_adl", "ADL001_static.csv"))
    ms = io.load_marker_set("ue_adl_vicon_csv")
    for key, fname in (("ue_adl_drinking", "ADL001DR1.csv"), ("ue_adl_reaching_forward", "ADL001FR1.csv")):
        rec = io.read_motion(os.path.join(DATA, "motion", "ue_adl", fname))
        rec = io.carry_landmarks(static, rec, ms.landmarks)
        if quick:
            rec = rec._replace(positions=rec.positions[::2], fps=rec.fps / 2)
        rec = io.to_project_frame(rec, forward_axis=ms.forward_axis)
        pts, _ = io.extract_upper_body(rec, ms)
        out[key] = rt.markers_to_mmm(rec, "markers_ue_adl", arm_points=_arm_points(pts), name=key).motion
    mmm = rt.read_mmm(os.path.join(DATA, "mmm", "wave_left01.xml"))
    out["mmm_wave_left01"] = mmm
    ms = io.load_marker_set("ezc3d_vicon_c3d")
    rec = io.read_motion(os.path.join(DATA, "motion", "c3d", "ezc3d-testFiles_Vicon.c3d"))
    if quick:
        rec = rec._replace(positions=rec.positions[::2], fps=rec.fps / 2)
    rec = io.to_project_frame(rec, forward_axis=ms.forward_axis)
    pts, _ = io.extract_upper_body(rec, ms)
    out["ezc3d_vicon"] = rt.markers_to_mmm(rec, "markers_ezc3d_vicon", arm_points=_arm_points(pts),
                                           name="ezc3d_vicon").motion  # fmt: skip
    return out


def main(argv=None):  # pragma: no cover - filled below
    raise SystemExit("incomplete")


if __name__ == "__main__":
    main()
