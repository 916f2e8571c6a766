"""MMM -> ARMAR-IIIb retargeting (paper B) on real motions, against its baselines and a peer IK.

Motions (../shared/data): Bandai Namco BVH (wave right hand, wave both hands), UE-ADL Vicon CSV
(drinking DR1, reaching forward FR1, landmarks carried from the static trial), the KIT MMM motion
wave_left01 (v2.0 XML) and the ezc3d Vicon C3D test file. Each is converted into the MMM
(retarget converters; marker files by the MMM model fit), with the measured hands as designated
TCP targets where the capture gives them, then mapped onto ARMAR-IIIb by

* ``optimized``: paper B's candidates + bounded LM at the operating weight ``--tcp-weight`` with the
  goal-directed extension ``--tcp-tolerance`` (re-solve with a raised TCP weight where the TCP
  misses by more);
* ``optimized_paper_weight``: the same at paper B's weights (lambda = 1);
* ``one_to_one``, ``jacobian_transpose``: the baselines of paper B;
* ``optimized_no_resolve``: the operating weight without the re-solve (the objective the PyRoki
  peer solves);
* ``peer_pyroki``: PyRoki + jaxls Levenberg-Marquardt on the same Eq. 7 residuals (same arm chain,
  targets, reference, weights, lambda; limits as PyRoki's limit cost, then clipped), one jitted
  call per frame; ``peer_ratio`` gives its time and error against ours;
* ``peer_pytorch_kinematics``: pytorch-kinematics' damped least-squares IK (PseudoInverseIK,
  position only) on the same arm chains, targets, bounds and start (the one-to-one posture).

Per motion and method: ``joint_err_deg_mean`` (per DoF, against the reference sigma-hat projected on
the bounds (Eq. 2), over the measured arm joints), ``tcp_err_mm_mean``, ``tcp_err_mm_max`` and
``reachable_frac``; errors over frames whose targets are reachable (decided once, by the optimised
run's reachability check, for all methods) and over the arms the motion measures. Timings per
motion: ``frames_per_s_batch`` (all frames vmapped), ``online_ms_per_frame`` (one jitted call per
frame through :class:`retarget.OnlineRetargeter`, the streaming entry point; the best of
:data:`ONLINE_PASSES` passes, the peers' too), ``compile_s``.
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
OPERATING_TCP_WEIGHT = 3.0
"""lambda of Eq. 1 for the ``optimized`` rows (paper B: 1; see the weight sweep)."""
OPERATING_TCP_TOLERANCE = 0.02
"""SolverConfig.tcp_tolerance of the ``optimized`` rows (m): frames whose optimum misses the target
by more are re-solved with the TCP weight raised (paper B: none)."""


# ----------------------------------------------------------------------------- motions


def _arm_points(points: np.ndarray) -> dict:
    """(shoulder, elbow, hand) per side from the tracker's 7 points (jaxmocap order)."""
    return {"left": points[:, [1, 2, 3]], "right": points[:, [4, 5, 6]]}


def load_motions(quick: bool) -> dict:
    """name -> (MMMMotion, measured arm points or None), converted from the shared recordings.

    The motions carry no designated TCP targets: the targets are the MMM model's hands (the hand
    as the conversion or the marker fit places it, the same anatomical point as the robot's TCP);
    the measured hand points are returned beside them for the measured-hand variant.
    """
    from jaxmocap import io

    out = {}
    for key, fname in (("bandai_wave_right_hand", "dataset-2_wave-right-hand_normal_001.bvh"),
                       ("bandai_wave_both_hands", "dataset-2_wave-both-hands_normal_001.bvh")):  # fmt: skip
        rec = io.to_project_frame(io.read_motion(os.path.join(DATA, "motion", "bandai", fname)))
        pts, _ = io.extract_upper_body(rec, "bandai_bvh")
        out[key] = (rt.bvh_to_mmm(rec, "bvh_bandai", name=key), _arm_points(pts))
    static = io.read_motion(os.path.join(DATA, "motion", "ue_adl", "ADL001_static.csv"))
    ms = io.load_marker_set("ue_adl_vicon_csv")
    for key, fname in (("ue_adl_drinking", "ADL001DR1.csv"), ("ue_adl_reaching_forward", "ADL001FR1.csv")):
        rec = io.read_motion(os.path.join(DATA, "motion", "ue_adl", fname))
        rec = io.carry_landmarks(static, rec, ms.landmarks)
        if quick:
            rec = rec._replace(positions=rec.positions[::2], fps=rec.fps / 2)
        rec = io.to_project_frame(rec, forward_axis=ms.forward_axis)
        pts, _ = io.extract_upper_body(rec, ms)
        out[key] = (rt.markers_to_mmm(rec, "markers_ue_adl", name=key).motion, _arm_points(pts))
    mmm = rt.read_mmm(os.path.join(DATA, "mmm", "wave_left01.xml"))
    out["mmm_wave_left01"] = (mmm, None)
    ms = io.load_marker_set("ezc3d_vicon_c3d")
    rec = io.read_motion(os.path.join(DATA, "motion", "c3d", "ezc3d-testFiles_Vicon.c3d"))
    if quick:
        rec = rec._replace(positions=rec.positions[::2], fps=rec.fps / 2)
    rec = io.to_project_frame(rec, forward_axis=ms.forward_axis)
    pts, _ = io.extract_upper_body(rec, ms)
    pts = _arm_points(pts)
    out["ezc3d_vicon"] = (rt.markers_to_mmm(rec, "markers_ezc3d_vicon", name="ezc3d_vicon").motion,
                          {"right": pts["right"]})  # fmt: skip
    return out


# ----------------------------------------------------------------------------- metrics


def _active_arms(robot, problem) -> list[int]:
    return [a for a, arm in enumerate(robot.arms) if problem.measured[list(arm.joint_index)].any()]


def metrics(res, reach: np.ndarray, active: list[int]) -> dict:
    """The issue's four numbers over reachable frames of the measured arms."""
    m = reach[:, active]
    te = res.tcp_error[:, active][m]
    je = res.joint_error[:, active][m]
    return {
        "joint_err_deg_mean": float(np.degrees(je.mean())) if je.size else float("nan"),
        "tcp_err_mm_mean": float(1e3 * te.mean()) if te.size else float("nan"),
        "tcp_err_mm_max": float(1e3 * te.max()) if te.size else float("nan"),
        "reachable_frac": float(m.mean()),
    }


def _timed(fn, repeats: int):
    t0 = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t0
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, first, best


ONLINE_PASSES = 3
"""Online latencies (ours and the peers') are the best of this many passes over the frames."""


def online_ms(robot, motion, config, frames: int, passes: int = ONLINE_PASSES) -> float:
    """Latency (ms) of one OnlineRetargeter.step per frame (after its compile): the mean over the
    frames of the best of ``passes`` passes (each from a reset), so that a busy moment of this
    shared machine does not decide the figure (measured: single passes vary by up to 2x here)."""
    on = rt.OnlineRetargeter(robot, motion.joint_names, height=motion.model.height or 1.75, config=config)
    tcp = None
    names = [a.target for a in robot.arms]
    if motion.tcp_targets:
        tcp = np.stack([motion.tcp_targets.get(n, np.full((len(motion.timestamps), 3), np.nan)) for n in names], 1)
    root = rt.root_transforms(motion)
    out = on.step(motion.joint_angles[0], root[0], None if tcp is None else tcp[0])
    jax.block_until_ready(out.q)
    n = min(frames, len(motion.timestamps))
    best = np.inf
    for _ in range(passes):
        on.reset()
        t0 = time.perf_counter()
        for k in range(n):
            out = on.step(motion.joint_angles[k], root[k], None if tcp is None else tcp[k])
            jax.block_until_ready(out.q)
        best = min(best, time.perf_counter() - t0)
    return 1e3 * best / n


# ----------------------------------------------------------------------------- peer


def peer_pytorch_kinematics(robot, problem, res_one_to_one, reach, active, online_frames: int) -> dict:
    """pytorch-kinematics PseudoInverseIK, position only, same chains/targets/bounds/start."""
    import pytorch_kinematics as pk
    import torch

    from kinematics._armar3 import ARMAR3B_URDF

    torch.set_num_threads(1)
    urdf = ARMAR3B_URDF.read_text()
    q_all = np.array(res_one_to_one.q)
    tcp_err = np.full(res_one_to_one.tcp_error.shape, np.nan)
    q_peer = q_all.copy()
    batch_s, online_s, n_online = 0.0, 0.0, 0
    for a in active:
        arm = robot.arms[a]
        chain = pk.build_serial_chain_from_urdf(urdf, robot.tree.frame_names[robot.tree.frame_index(
            robot.joint_map.arms[a].tcp)], arm.base_frame).to(dtype=torch.float64)  # fmt: skip
        names = chain.get_joint_parameter_names()
        if list(names) != list(arm.joint_names):
            raise RuntimeError(f"peer chain joints {names} != {arm.joint_names}")
        limits = torch.tensor(np.stack([np.asarray(arm.lower), np.asarray(arm.upper)], 1), dtype=torch.float64)
        targets = torch.tensor(np.asarray(problem.targets[:, a]), dtype=torch.float64)
        start = torch.tensor(q_all[:, list(arm.joint_index)], dtype=torch.float64)

        def make(n):
            ik = pk.PseudoInverseIK(chain, max_iterations=100, retry_configs=start[:1], joint_limits=limits,
                                    position_weight=1.0, orientation_weight=0.0, pos_tolerance=1e-4,
                                    rot_tolerance=1e3, early_stopping_any_converged=True,
                                    early_stopping_no_improvement=None, lr=1.0)  # fmt: skip
            return ik

        ik = make(len(targets))
        ik.initial_config = start[:, None, :]
        goal = pk.Transform3d(pos=targets, dtype=torch.float64)
        t0 = time.perf_counter()
        sol = ik.solve(goal)
        batch_s += time.perf_counter() - t0
        q = sol.solutions[:, 0].numpy()
        q = np.clip(q, np.asarray(arm.lower), np.asarray(arm.upper))
        with torch.no_grad():
            p = chain.forward_kinematics(torch.tensor(q)).get_matrix()[:, :3, 3].numpy()
        tcp_err[:, a] = np.linalg.norm(p - targets.numpy(), axis=-1)
        q_peer[:, list(arm.joint_index)] = q
        # online: one frame at a time, warm-started from the previous solution
        # (the best of ONLINE_PASSES passes, as ours)
        ik1 = make(1)
        n = min(online_frames, len(targets))
        best = np.inf
        for _ in range(ONLINE_PASSES):
            prev = start[:1]
            t0 = time.perf_counter()
            for k in range(n):
                ik1.initial_config = prev[:, None, :]
                s1 = ik1.solve(pk.Transform3d(pos=targets[k:k + 1], dtype=torch.float64))
                prev = torch.clamp(s1.solutions[:, 0], limits[:, 0], limits[:, 1])
            best = min(best, time.perf_counter() - t0)
        online_s += best
        n_online = n
    ref = np.clip(np.asarray(problem.reference), np.asarray(robot.tree.lower), np.asarray(robot.tree.upper))
    jerr = np.zeros_like(tcp_err)
    for a in active:
        idx = list(robot.arms[a].joint_index)
        meas = problem.measured[idx]
        jerr[:, a] = np.mean(np.abs(q_peer[:, idx] - ref[:, idx])[:, meas], axis=1)
    fake = res_one_to_one._replace(tcp_error=np.nan_to_num(tcp_err), joint_error=jerr)
    out = metrics(fake, reach, active)
    out["frames_per_s_batch"] = float(len(problem.timestamps) / batch_s)
    out["online_ms_per_frame"] = float(1e3 * online_s / max(n_online, 1))
    out["solver"] = "pytorch_kinematics.PseudoInverseIK (position only, float64, 100 iterations, tol 0.1 mm)"
    return out


_PYROKI = {}


def _pyroki_solver():
    """One jitted PyRoki/jaxls solve for every arm and motion (robot, target, scales are arguments)."""
    if "solve" in _PYROKI:
        return _PYROKI["solve"]
    import jaxls
    import pyroki as pk

    @jaxls.Cost.factory
    def tcp_cost(vals, rob, var, target, scale):
        # the arm URDFs written from retarget's chains end in the link "tcp", the last one
        return (rob.forward_kinematics(vals[var])[-1, 4:7] - target) * scale

    @jaxls.Cost.factory
    def posture_cost(vals, var, ref, scale):
        return (vals[var] - ref) * scale

    @jax.jit
    def solve(pr, target, ref, start, w_scale, tcp_scale):
        var = pr.joint_var_cls(0)
        costs = [tcp_cost(pr, var, target, tcp_scale), posture_cost(var, ref, w_scale),
                 pk.costs.limit_cost(pr, var, 100.0)]  # fmt: skip
        prob = jaxls.LeastSquaresProblem(costs, [var]).analyze()
        sol = prob.solve(jaxls.VarValues.make([var.with_value(start)]), verbose=False,
                         linear_solver="conjugate_gradient",
                         termination=jaxls.TerminationConfig(max_iterations=100, cost_tolerance=1e-12,
                                                             gradient_tolerance=1e-10,
                                                             parameter_tolerance=1e-10))  # fmt: skip
        return sol[var]

    _PYROKI["solve"] = solve
    return solve


def _pyroki_arm(robot, a):
    key = (robot.name, a)
    if key not in _PYROKI:
        import tempfile

        import pyroki as pk
        import yourdfpy

        from kinematics import tree_to_urdf

        arm = robot.arms[a]
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
            f.write(tree_to_urdf(arm.chain, name=f"{robot.name}_{arm.name}_arm"))
        pr = pk.Robot.from_urdf(yourdfpy.URDF.load(f.name, load_meshes=False))
        os.unlink(f.name)
        if list(pr.joints.actuated_names) != list(arm.chain.joint_names) or pr.links.names[-1] != "tcp":
            raise RuntimeError(f"PyRoki chain {pr.joints.actuated_names} / {pr.links.names} != retarget's")
        _PYROKI[key] = pr
    return _PYROKI[key]


def peer_pyroki(robot, problem, res_one_to_one, reach, active, config, frames: int | None = None) -> dict:
    """PyRoki (almond-pyroki) + jaxls Levenberg-Marquardt on the same problem as ``optimized``
    without its re-solve: the same Eq. 7 residuals (TCP position of the same arm chain, posture to
    the same reference with the same weights and lambda), the joint limits as PyRoki's limit cost
    (a penalty; the result is clipped into the bounds), started from the same Eq. 2 posture; one
    jitted solve per frame (vmap of a jaxls solve runs every member to the slowest, DESIGN.md).
    ``frames``: solve only the first this many frames (metrics over those)."""
    solve = _pyroki_solver()
    n_frames = len(problem.timestamps) if frames is None else min(frames, len(problem.timestamps))
    q_all = np.array(res_one_to_one.q)
    tcp_err = np.full(res_one_to_one.tcp_error.shape, np.nan)
    q_peer = q_all.copy()
    t_solve, compile_s = 0.0, 0.0
    ref_all = np.clip(np.asarray(problem.reference), np.asarray(robot.tree.lower), np.asarray(robot.tree.upper))
    for a in active:
        arm = robot.arms[a]
        pr = _pyroki_arm(robot, a)
        n = arm.num_joints
        tcp_scale = jnp.asarray(np.sqrt(config.tcp_weight) / (np.sqrt(3.0) * 2.0 * float(arm.length)))
        w_scale = jnp.sqrt(problem.weights[a]) / (np.sqrt(n) * np.pi)
        idx = list(arm.joint_index)
        refs = jnp.asarray(ref_all[:, idx])
        targets = problem.targets[:, a]
        t0 = time.perf_counter()
        jax.block_until_ready(solve(pr, targets[0], refs[0], refs[0], w_scale, tcp_scale))
        compile_s = max(compile_s, time.perf_counter() - t0)
        best = np.inf
        for _ in range(ONLINE_PASSES):  # the best of ONLINE_PASSES passes, as ours
            qs = []
            t0 = time.perf_counter()
            for k in range(n_frames):
                qs.append(solve(pr, targets[k], refs[k], refs[k], w_scale, tcp_scale))
            qs = np.asarray(jax.block_until_ready(jnp.stack(qs)))
            best = min(best, time.perf_counter() - t0)
        t_solve += best
        qs = np.clip(qs, np.asarray(arm.lower), np.asarray(arm.upper))
        p = np.asarray(jax.vmap(lambda q, s=arm.serial: rt.chain_tcp(s, q))(jnp.asarray(qs)))
        tcp_err[:n_frames, a] = np.linalg.norm(p - np.asarray(targets[:n_frames]), axis=-1)
        q_peer[:n_frames, idx] = qs
    jerr = np.zeros_like(tcp_err)
    for a in active:
        idx = list(robot.arms[a].joint_index)
        meas = problem.measured[idx]
        jerr[:, a] = np.mean(np.abs(q_peer[:, idx] - ref_all[:, idx])[:, meas], axis=1)
    sub = slice(0, n_frames)
    fake = res_one_to_one._replace(tcp_error=np.nan_to_num(tcp_err)[sub], joint_error=jerr[sub])
    out = metrics(fake, reach[sub], active)
    per_frame_s = t_solve / max(n_frames, 1)
    out["frames"] = n_frames
    out["online_ms_per_frame"] = 1e3 * per_frame_s  # one jitted call per frame and arm, summed over arms
    out["frames_per_s_batch"] = 1.0 / per_frame_s
    out["compile_s"] = compile_s
    out["solver"] = ("pyroki.Robot FK + jaxls LM (conjugate gradient), same Eq. 7 residuals, lambda "
                     f"{config.tcp_weight:g}, limits as pyroki limit_cost(100), clipped; per-frame jitted calls")
    return out


# ----------------------------------------------------------------------------- ablations


def _kkt(robot, problem, res, config) -> np.ndarray:
    """Projected-gradient norm |q - clip(q - J^T r)| per frame and arm (0 at a bounded optimum)."""
    from retarget._solve import _arm_residuals

    kins = rt.arm_kinematics(robot)
    out = []
    for a, (arm, kin) in enumerate(zip(robot.arms, kins)):
        idx = list(arm.joint_index)

        def g(q, ref, t, w, kin=kin):
            ref = jnp.clip(ref, kin.lower, kin.upper)
            args = (kin, ref, t, w, config.tcp_weight)
            r = _arm_residuals(q, args)
            jac = jax.jacfwd(_arm_residuals)(q, args)
            grad = jac.T @ r
            return jnp.linalg.norm(q - jnp.clip(q - grad, kin.lower, kin.upper))

        out.append(np.asarray(jax.jit(jax.vmap(g, in_axes=(0, 0, 0, None)))(
            jnp.asarray(res.q[:, idx]), problem.reference[:, jnp.asarray(idx)], problem.targets[:, a],
            problem.weights[a])))  # fmt: skip
    return np.stack(out, 1)


def ablations(robot, problem, weight: float, repeats: int, quick: bool = False) -> dict:
    out = {"bounds": {}, "candidates": {}, "frames": {}}
    base = rt.SolverConfig(tcp_weight=weight, check_reachability=False)
    import dataclasses

    for b in ("project", "active_set") if quick else ("project", "active_set", "sin"):
        cfg = dataclasses.replace(base, bounds=b)
        res, first, best = _timed(lambda cfg=cfg: rt.retarget(robot, problem, cfg), repeats)
        kkt = _kkt(robot, problem, res, cfg)
        from retarget._solve import _arm_residuals  # noqa: F401

        obj = []
        for a, kin in enumerate(rt.arm_kinematics(robot)):
            idx = list(robot.arms[a].joint_index)
            fn = jax.vmap(lambda q, ref, t, w, kin=kin: jnp.sum(rt.residuals(
                q, jnp.clip(ref, kin.lower, kin.upper), rt.chain_tcp(kin.chain, q), t, kin.length, w, weight) ** 2),
                in_axes=(0, 0, 0, None))  # fmt: skip
            obj.append(np.asarray(fn(jnp.asarray(res.q[:, idx]), problem.reference[:, jnp.asarray(idx)],
                                     problem.targets[:, a], problem.weights[a])))  # fmt: skip
        obj = np.stack(obj, 1)
        out["bounds"][b] = {"objective_mean": float(obj.mean()), "kkt_norm_max": float(kkt.max()),
                            "kkt_norm_median": float(np.median(kkt)),
                            "steps_mean": float(res.num_steps.mean()), "steps_max": int(res.num_steps.max()),
                            "ms_batch": 1e3 * best}  # fmt: skip
    for c in ("factored", "none") if quick else ("factored", "vmap", "none"):
        cfg = dataclasses.replace(base, candidates=c)
        res, first, best = _timed(lambda cfg=cfg: rt.retarget(robot, problem, cfg), max(1, repeats // 2))
        out["candidates"][c] = {"ms_batch": 1e3 * best, "compile_s": first - best,
                                "steps_mean": float(res.num_steps.mean()),
                                "tcp_err_mm_mean": float(1e3 * res.tcp_error.mean())}  # fmt: skip
    for mode, online in (("vmapped", False),) if quick else (("vmapped", False), ("scanned", True)):
        res, first, best = _timed(lambda o=online: rt.retarget(robot, problem, base, online=o), repeats)
        out["frames"][mode] = {"frames_per_s": len(problem.timestamps) / best,
                               "steps_mean": float(res.num_steps.mean()), "steps_max": int(res.num_steps.max())}
    return out


# ----------------------------------------------------------------------------- plots


def plot_figures(robot, motions, weight: float, tolerance: float, sweep: dict, outdir: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(outdir, exist_ok=True)
    files = []
    cases = [("fig5_marker_data", motions["ue_adl_drinking"], "Vicon (UE-ADL drinking, MMM fit)"),
             ("fig6_markerless_dof", rt.select_joints(motions["ue_adl_reaching_forward"],
              ["LSx_joint", "LSz_joint", "LSy_joint", "LEx_joint", "RSx_joint", "RSz_joint", "RSy_joint", "REx_joint"]),
              "markerless joint set (shoulder 3 + elbow 1 per arm; UE-ADL reaching forward)"),
             ("fig6b_markerless_dof_wave", rt.select_joints(motions["bandai_wave_right_hand"],
              ["LSx_joint", "LSz_joint", "LSy_joint", "LEx_joint", "RSx_joint", "RSz_joint", "RSy_joint", "REx_joint"]),
              "markerless joint set (shoulder 3 + elbow 1 per arm; Bandai wave, mostly out of reach)")]  # fmt: skip
    cfg = rt.SolverConfig(tcp_weight=weight, tcp_tolerance=tolerance)
    for fname, motion, title in cases:
        problem = rt.retarget_problem(robot, motion)
        a = 1  # right arm, as paper B's plots
        idx = list(robot.arms[a].joint_index)
        shoulder = idx[:3]
        fig, ax = plt.subplots(1, 3, figsize=(15, 4))
        for method, color in (("optimized", "C0"), ("jacobian_transpose", "C1"), ("one_to_one", "C2")):
            res = rt.retarget(robot, problem, cfg, method=method)
            t = res.timestamps
            ref = np.clip(res.reference, np.asarray(robot.tree.lower), np.asarray(robot.tree.upper))
            ax[0].plot(t, res.joint_error.mean(1), color, label=method)
            ax[1].plot(t, 1e3 * res.tcp_error[:, a], color, label=method)
            ax[2].plot(t, np.abs(res.q[:, shoulder] - ref[:, shoulder]).mean(1), color, label=method)
            if method == "optimized":  # grey: frames whose right-hand target the robot cannot reach
                out = ~res.reachable[:, a]
                for axis in ax:
                    axis.fill_between(t, 0, 1, where=out, color="0.85", transform=axis.get_xaxis_transform(),
                                      label="unreachable" if axis is ax[1] else None)  # fmt: skip
        ax[1].legend(fontsize=7)
        ax[0].set(title="mean joint angle error, all active joints", xlabel="t (s)", ylabel="rad")
        ax[1].set(title="right TCP deviation from the target", xlabel="t (s)", ylabel="mm")
        ax[2].set(title="mean joint angle error, right shoulder", xlabel="t (s)", ylabel="rad")
        ax[0].legend()
        fig.suptitle(f"paper B Fig. {fname[3]} analogue: {title}; ARMAR-IIIb, lambda = {weight:g}, "
                     f"re-solve above {1e3 * tolerance:g} mm")
        fig.tight_layout()
        path = os.path.join(outdir, f"{fname}.png")
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for name, rows in sweep.items():
        ws = sorted((w for w in rows if w != "operating"), key=float)
        je = [rows[w]["joint_err_deg_mean"] for w in ws]
        ax[0].plot(je, [rows[w]["tcp_err_mm_max"] for w in ws], "o-", label=name)
        ax[1].plot(je, [rows[w]["tcp_err_mm_mean"] for w in ws], "o-", label=name)
        for k, w in enumerate(ws):
            if float(w) in (1.0, weight):
                mark = "paper B (lambda=1)" if float(w) == 1.0 else f"lambda={weight:g}"
                ax[0].annotate(mark, (je[k], rows[w]["tcp_err_mm_max"]), fontsize=7)
        op = rows.get("operating")
        if op:
            ax[0].plot([op["joint_err_deg_mean"]], [op["tcp_err_mm_max"]], "k*")
            ax[1].plot([op["joint_err_deg_mean"]], [op["tcp_err_mm_mean"]], "k*")
    for a_ in ax:
        a_.axvline(2.0, color="k", lw=0.5, ls="--")
        a_.set_xlabel("mean joint error per DoF (deg)")
        a_.legend(fontsize=7)
    ax[0].axhline(25.0, color="k", lw=0.5, ls="--")
    ax[0].set(ylabel="max TCP error (mm)", title="trade-off over the TCP weight lambda (* = operating point)")
    ax[1].set(ylabel="mean TCP error (mm)")
    fig.tight_layout()
    path = os.path.join(outdir, "weight_tradeoff.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    files.append(path)
    return files


# ----------------------------------------------------------------------------- main


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="marker files at half rate, fewer repeats")
    ap.add_argument("--json", metavar="PATH", help="write the results as JSON to PATH")
    ap.add_argument("--plots", metavar="DIR", help="write paper B Fig. 5/6 analogues and the weight curve")
    ap.add_argument("--tcp-weight", type=float, default=OPERATING_TCP_WEIGHT,
                    help=f"lambda of the optimized rows (default {OPERATING_TCP_WEIGHT:g}; paper B: 1)")
    ap.add_argument("--tcp-tolerance", type=float, default=OPERATING_TCP_TOLERANCE,
                    help=f"re-solve tolerance (m) of the optimized rows (default {OPERATING_TCP_TOLERANCE:g}; "
                         "inf: off, as paper B)")
    args = ap.parse_args(argv)
    repeats = 2 if args.quick else 5
    online_frames = 150 if args.quick else 100000
    t_start = time.perf_counter()
    loaded = load_motions(args.quick)
    motions = {k: v[0] for k, v in loaded.items()}
    t_load = time.perf_counter() - t_start
    robot = rt.robot_model("armar3b")
    cfg = rt.SolverConfig(tcp_weight=args.tcp_weight, tcp_tolerance=args.tcp_tolerance)
    cfg_paper = rt.SolverConfig(tcp_weight=1.0)
    cfg_plain = rt.SolverConfig(tcp_weight=args.tcp_weight)  # the operating weight without the re-solve
    result = {"motions": {}}
    fps, online, compile_s = [], [], []
    for name, motion in motions.items():
        problem = rt.retarget_problem(robot, motion)
        active = _active_arms(robot, problem)
        res, first, best = _timed(lambda: rt.retarget(robot, problem, cfg), repeats)
        reach = res.reachable
        row = {"frames": len(problem.timestamps), "arms": [robot.arms[a].name for a in active],
               "height_m": problem.height, "tcp_targets": sorted(motion.tcp_targets) or "MMM model hands"}
        row["optimized"] = metrics(res, reach, active)
        row["frames_per_s_batch"] = len(problem.timestamps) / best
        row["compile_s"] = first - best
        row["online_ms_per_frame"] = online_ms(robot, motion, cfg, online_frames)
        if not args.quick:
            row["online_scan_frames_per_s"] = len(problem.timestamps) / _timed(
                lambda: rt.retarget(robot, problem, cfg, online=True), 1)[2]
        row["optimized"]["steps_mean"] = float(res.num_steps[:, active].mean())
        row["optimized_paper_weight"] = metrics(rt.retarget(robot, problem, cfg_paper), reach, active)
        plain = rt.retarget(robot, problem, cfg_plain)
        row["optimized_no_resolve"] = metrics(plain, reach, active)
        one = rt.retarget(robot, problem, cfg, method="one_to_one")
        row["one_to_one"] = metrics(one, reach, active)
        row["jacobian_transpose"] = metrics(rt.retarget(robot, problem, cfg, method="jacobian_transpose"), reach,
                                            active)  # fmt: skip
        row["peer_pyroki"] = peer_pyroki(robot, problem, one, reach, active, cfg_plain, 200 if args.quick else None)
        row["peer_pytorch_kinematics"] = peer_pytorch_kinematics(robot, problem, one, reach, active,
                                                                 30 if args.quick else online_frames)  # fmt: skip
        k = row["peer_pyroki"]["frames"]  # ours on the frames the peer solved
        same = metrics(plain._replace(tcp_error=plain.tcp_error[:k], joint_error=plain.joint_error[:k]), reach[:k],
                       active)  # fmt: skip
        row["optimized_no_resolve_peer_frames"] = same
        row["peer_ratio"] = {
            "pyroki_online_ms_over_ours": row["peer_pyroki"]["online_ms_per_frame"] / row["online_ms_per_frame"],
            "ours_batch_fps_over_pyroki": row["frames_per_s_batch"] / row["peer_pyroki"]["frames_per_s_batch"],
            "pyroki_tcp_err_mm_mean_over_ours_same_objective":
                row["peer_pyroki"]["tcp_err_mm_mean"] / max(same["tcp_err_mm_mean"], 1e-9),
            "pyroki_joint_err_deg_mean_over_ours_same_objective":
                row["peer_pyroki"]["joint_err_deg_mean"] / max(same["joint_err_deg_mean"], 1e-9),
            "pytorch_kinematics_online_ms_over_ours":
                row["peer_pytorch_kinematics"]["online_ms_per_frame"] / row["online_ms_per_frame"],
        }  # fmt: skip
        points = loaded[name][1]
        if points is not None:  # the same with the measured hands as designated TCP targets
            measured = motion._replace(tcp_targets=rt.tcp_targets_from_points(motion, points))
            pm = rt.retarget_problem(robot, measured)
            rm = rt.retarget(robot, pm, cfg)
            row["optimized_measured_hand_targets"] = metrics(rm, rm.reachable, active)
            row["one_to_one_measured_hand_targets"] = metrics(
                rt.retarget(robot, pm, cfg, method="one_to_one"), rm.reachable, active)
        fps.append(row["frames_per_s_batch"])
        online.append(row["online_ms_per_frame"])
        compile_s.append(row["compile_s"])
        result["motions"][name] = row
        print(name, json.dumps({k: row[k] for k in ("optimized", "frames_per_s_batch", "online_ms_per_frame")}),
              flush=True)  # fmt: skip
    rows = result["motions"].values()
    result["optimized_tcp_err_mm_max_worst"] = max(r["optimized"]["tcp_err_mm_max"] for r in rows)
    result["optimized_joint_err_deg_mean_worst"] = max(r["optimized"]["joint_err_deg_mean"] for r in rows)
    result["frames_per_s_batch"] = float(np.min(fps))
    result["online_ms_per_frame"] = float(np.max(online))
    result["compile_s"] = float(np.max(compile_s))
    result["peer_pyroki_online_ms_per_frame"] = float(max(r["peer_pyroki"]["online_ms_per_frame"]
                                                          for r in result["motions"].values()))  # fmt: skip
    result["peer_ratio_pyroki_online_ms_over_ours"] = result["peer_pyroki_online_ms_per_frame"] / result[
        "online_ms_per_frame"]
    result["peer_ratio_ours_batch_fps_over_pyroki"] = result["frames_per_s_batch"] / float(min(
        r["peer_pyroki"]["frames_per_s_batch"] for r in result["motions"].values()))  # fmt: skip
    result["goals"] = {
        "tcp_err_mm_max<=25": result["optimized_tcp_err_mm_max_worst"] <= 25.0,
        "joint_err_deg_mean<=2": result["optimized_joint_err_deg_mean_worst"] <= 2.0,
        "frames_per_s_batch>=1000": result["frames_per_s_batch"] >= 1000.0,
        "online_ms_per_frame<=2": result["online_ms_per_frame"] <= 2.0,
    }
    sweep = {}
    weights = [0.3, 1.0, 3.0, 10.0, 30.0, 100.0] if not args.quick else [1.0, 3.0, 10.0]
    if args.tcp_weight not in weights:
        weights = sorted(weights + [args.tcp_weight])
    for name in ("mmm_wave_left01", "ue_adl_drinking") if args.quick else ("mmm_wave_left01", "ue_adl_drinking",
                                                                            "ezc3d_vicon"):  # fmt: skip
        problem = rt.retarget_problem(robot, motions[name])
        active = _active_arms(robot, problem)
        base = rt.retarget(robot, problem, cfg)
        sweep[name] = {str(w): metrics(rt.retarget(robot, problem, rt.SolverConfig(tcp_weight=w)), base.reachable,
                                       active) for w in weights}  # fmt: skip
        sweep[name]["operating"] = metrics(base, base.reachable, active)
    result["weight_sweep"] = sweep
    result["ablations_mmm_wave_left01"] = ablations(
        robot, rt.retarget_problem(robot, motions["mmm_wave_left01"]), args.tcp_weight, repeats, args.quick)
    if args.plots:
        result["plots"] = plot_figures(robot, motions, args.tcp_weight, args.tcp_tolerance, sweep, args.plots)
    result["settings"] = {
        "tcp_weight": args.tcp_weight, "tcp_tolerance_m": args.tcp_tolerance, "paper_tcp_weight": 1.0,
        "bounds": cfg.bounds,
        "candidates": cfg.candidates, "eps1": cfg.eps1, "eps2": cfg.eps2, "max_steps": cfg.max_steps,
        "unmeasured_weight": cfg.unmeasured_weight, "reach_tolerance_m": cfg.reach_tolerance,
        "joint_error_reference": "sigma-hat projected on the bounds (Eq. 2), measured arm joints",
        "metrics_over": "frames reachable per the optimized run, arms the motion measures",
        "quick": args.quick, "load_and_convert_s": t_load,
    }
    result["xla_flags"] = os.environ.get("XLA_FLAGS", "")
    result["machine"] = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    result["versions"] = {"jax": jax.__version__}
    result["total_s"] = time.perf_counter() - t_start
    print(json.dumps({k: v for k, v in result.items() if k not in ("motions", "weight_sweep")}, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
    return result


if __name__ == "__main__":
    main()
