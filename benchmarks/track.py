"""Tracking accuracy and speed of the whole capture chain on rendered recordings with ground truth.

Recordings: built-in motions rendered with ``--mismatch mild`` and a cluttered room at 30 Hz (one
with fast motion, one with a hand passing the face), the same subsampled to 15 Hz, and a static
pose. Every metric is reported as mean and std over seeds; a recording's value is the mean over
``--streams`` runs of the filters with different keys (``stream_std_elbow_mm``: the spread of a
recording's mean elbow error between those runs, averaged over recordings). Ablations switch one technique of paper
A off at a time (product fusion, constant noise, static shoulder, no IK sampling), and this
project's shoulder-height search (``no_shoulder_search``) and its motion prediction while a hand is not
measured (``no_coasting``: ``TrackerConfig.coast_velocity`` 0) and its still-arm prior (``no_still_prior``,
also for the static pose: ``static_std_rad_no_still_prior``), its elbow transition prior
(``no_elbow_prior``: ``TrackerConfig.elbow_prior`` 0) and the blob tracker's turning prediction of
a hand (``straight_prediction``: ``BlobParams.turn_gain`` 0); ``paper_exact`` runs
``TrackerConfig.paper()``, the algorithm as printed where the defaults depart from it.

Timing: block_until_ready on every call, compile time reported apart from run time.
``fps_batch``: all full-configuration recordings of the run through ``jaxmocap.track_many`` in
one compiled program, sharded over one host device per core (``fps_single_sequence``: one
recording's ``lax.scan`` on one device; ``batch.frames_per_s_1_device``: the batch unsharded).
``recovery_frames``: per fault scene of ``benchmarks/faults.py`` (quick set, seed 0).

Usage: python benchmarks/track.py [--quick] [--json PATH] [--plots DIR] [--seeds N] [--streams K]
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import textwrap
import time


os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import jax.random as jr  # noqa: E402
import numpy as np  # noqa: E402

from jaxmocap._capture import CaptureModel, _capture_init_jit, capture_sequence, online_step  # noqa: E402
from jaxmocap._recording import open_recording  # noqa: E402
from jaxmocap.scene import SceneConfig, render_recording  # noqa: E402
from jaxmocap.tracker import TrackerConfig  # noqa: E402


# wave; a fast circle (rendered at 12 fps and tracked frame by frame: 2.5x the motion per frame);
# crossing arms (a hand passes in front of the face)
MOTIONS = ("wave", "fast_circle", "cross_arms")
ABLATIONS = {
    "full": {},
    "product_fusion": {"fusion": "product"},
    "constant_noise": {"noise": "constant"},
    "static_shoulder": {"shoulder": "static"},
    "no_ik_sampling": {"ik_sampling": False},
    "no_shoulder_search": {"shoulder_search": 0},  # the IK samples take the previous offset
    "no_coasting": {"coast_velocity": 0.0},  # no motion prediction while a hand is not measured
    "no_still_prior": {"still_prior": 0.0},  # no transition prior holding a still arm
    "no_elbow_prior": {"elbow_prior": 0.0},  # no transition prior on the elbow's jumps
    "straight_prediction": {"blobs": {"turn_gain": 0.0}},  # the blob tracker's constant-velocity prediction
    "paper_exact": "paper",  # TrackerConfig.paper(): the algorithm as printed
}


def _motion(name: str, frames: int):
    from jaxmocap.scene import builtin_motion

    if name == "fast_circle":
        return builtin_motion("circle", num_frames=frames, fps=12.0)
    if name == "static":  # a raised-arm pose held still
        m = builtin_motion("raise_both_arms", num_frames=frames)
        k = frames // 3
        return m._replace(positions=np.repeat(m.positions[k : k + 1], frames, axis=0))
    return builtin_motion(name, num_frames=frames)


def _render(tmp: pathlib.Path, motion: str, frames: int, seed: int):
    out = tmp / f"{motion}_{frames}_{seed}"
    if not out.exists():
        render_recording(_motion(motion, frames), out, SceneConfig(mismatch="mild", seed=seed), num_frames=frames)
    rec = open_recording(out)
    lefts, rights = rec.read_all()
    colours = json.loads((out / "scene.json").read_text())["colours_rgb"]
    return rec, lefts, rights, {"shirt_rgb": colours["shirt"], "skin_rgb": colours["skin"]}


_COMPILED: dict = {}


def _run(model, lefts, rights, key):
    """Whole sequence as one scan: returns (frames, compile_s, run_s)."""
    k0, k1 = jr.split(key)
    state = _capture_init_jit(model, jnp.asarray(lefts[0]), jnp.asarray(rights[0]), key=k0)
    # one compilation per (static configuration, shapes): the model's treedef holds the config
    cache_key = (jax.tree_util.tree_structure(model), lefts.shape, rights.shape)
    compile_s = 0.0
    if cache_key not in _COMPILED:
        t0 = time.perf_counter()
        lowered = jax.jit(capture_sequence).lower(model, state, jnp.asarray(lefts), jnp.asarray(rights), key=k1)
        _COMPILED[cache_key] = lowered.compile()
        compile_s = time.perf_counter() - t0
    compiled = _COMPILED[cache_key]
    t0 = time.perf_counter()
    _, out = compiled(model, state, jnp.asarray(lefts), jnp.asarray(rights), key=k1)
    jax.block_until_ready(out)
    run_s = time.perf_counter() - t0
    return jax.tree_util.tree_map(np.asarray, out), compile_s, run_s


BATCH_SCRIPT = textwrap.dedent("""
    import json, sys, time
    sys.path.insert(0, {root!r})
    import jax, jax.random as jr, numpy as np
    from jaxmocap._batch import track_many
    from jaxmocap._capture import CaptureModel
    from jaxmocap._recording import open_recording
    paths = {paths!r}
    recs = [open_recording(p) for p in paths]
    pairs = [r.read_all() for r in recs]
    lefts = np.stack([p[0] for p in pairs]); rights = np.stack([p[1] for p in pairs])
    colours = json.loads(open(paths[0] + "/scene.json").read())["colours_rgb"]
    model = CaptureModel.create(recs[0].rig, shirt_rgb=colours["shirt"], skin_rgb=colours["skin"])
    keys = jr.split(jr.key(0), len(paths))
    t0 = time.perf_counter(); jax.block_until_ready(track_many(model, lefts, rights, key=keys).frames)
    first = time.perf_counter() - t0
    t0 = time.perf_counter(); jax.block_until_ready(track_many(model, lefts, rights, key=keys).frames)
    run = time.perf_counter() - t0
    print(json.dumps({{"devices": jax.device_count(), "sequences": len(paths), "frames": int(lefts.shape[0] * lefts.shape[1]),
                      "first_call_s": first, "run_s": run}}))
""")


def batch_fps(paths, devices: int) -> dict:
    """Frames per second of the whole chain over a batch of recordings with ``track_many``,
    sharded over ``devices`` host devices (one per core), in a fresh process (the device count
    is fixed when JAX starts)."""
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               XLA_FLAGS=f"--xla_force_host_platform_device_count={devices} --xla_cpu_multi_thread_eigen=false")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    code = BATCH_SCRIPT.format(root=root, paths=[str(p) for p in paths])
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=root)
    if proc.returncode != 0:
        raise RuntimeError(f"batch run failed:\n{proc.stderr[-3000:]}")
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    info["frames_per_s"] = info["frames"] / info["run_s"]
    return info


def _metrics(out, gt_joints, idx=None):
    gt = gt_joints if idx is None else gt_joints[idx]
    el = np.linalg.norm(out.elbows - gt[:, [2, 5]], axis=-1) * 1000
    ha = np.linalg.norm(out.hands - gt[:, [3, 6]], axis=-1) * 1000
    worst = el.max(axis=1)
    below = np.nonzero(worst < 50.0)[0]
    return {
        "elbow_err_mm_mean": float(el.mean()),
        "elbow_err_mm_p95": float(np.percentile(el, 95)),
        "hand_err_mm_mean": float(ha.mean()),
        "fail_frac": float(np.mean(el > 100.0)),
        "init_frames": int(below[0]) if len(below) else int(len(worst)),
    }, el


def _stream_key(seed: int, stream: int):
    """The filters' key of a recording's ``stream``-th run (stream 0: ``jax.random.key(seed)``)."""
    return jr.key(seed) if stream == 0 else jr.fold_in(jr.key(seed), stream)


def _mean_std(values):
    a = np.asarray(values, dtype=float)
    return {"mean": float(a.mean()), "std": float(a.std())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short recordings (40 frames)")
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--plots", metavar="DIR")
    ap.add_argument("--seeds", type=int, default=5, help="number of seeds (default 5)")
    ap.add_argument("--streams", type=int, default=2,
                    help="random streams of the filters per recording (default 2; each recording's value is their mean)")
    ap.add_argument("--data", metavar="DIR", help="where to render the recordings (default: a temp dir)")
    args = ap.parse_args(argv)
    seeds = args.seeds
    streams = args.streams
    if seeds < 1 or streams < 1:
        ap.error("--seeds and --streams must be >= 1")
    frames = 40 if args.quick else 120
    tmp = pathlib.Path(args.data or tempfile.mkdtemp(prefix="jaxmocap_track_"))
    tmp.mkdir(parents=True, exist_ok=True)

    results: dict = {"frames_per_recording": frames, "seeds": seeds, "streams": streams, "motions": list(MOTIONS)}
    per_ablation: dict = {name: {"elbow": [], "hand": [], "init": [], "fail": [], "p95": []} for name in ABLATIONS}
    compile_times, run_rates, ratio_15_30, err_15_30 = [], [], [], []
    stream_spread = []  # per recording: std over the filter's random streams of the mean elbow error
    curves = {}
    for motion in MOTIONS:
        for seed in range(seeds):
            rec, lefts, rights, colours = _render(tmp, motion, frames, seed)
            gt = rec.ground_truth.joints_left_cam
            for name, change in ABLATIONS.items():
                change = {} if change == "paper" else dict(change)
                blob_change = change.pop("blobs", {})
                config = TrackerConfig.paper() if ABLATIONS[name] == "paper" else TrackerConfig(**change)
                model = CaptureModel.create(rec.rig, **colours, config=config, **blob_change)
                runs = []
                for stream in range(streams):
                    key = _stream_key(seed, stream)
                    out, cs, rs = _run(model, lefts, rights, key)
                    m, el = _metrics(out, gt)
                    runs.append(m)
                    if name == "full":
                        if cs > 0:
                            compile_times.append(cs)
                        run_rates.append(len(lefts) / rs)
                        out15, _, _ = _run(model, lefts[::2], rights[::2], key)
                        m15, _ = _metrics(out15, gt, slice(None, None, 2))
                        ratio_15_30.append(m15["elbow_err_mm_mean"] / max(m["elbow_err_mm_mean"], 1e-9))
                        err_15_30.append((m15["elbow_err_mm_mean"], m["elbow_err_mm_mean"]))
                        if seed == 0 and stream == 0:
                            curves[motion] = (out, el)
                            curves[motion + "_15hz"] = (out15, None)
                    elif seed == 0 and stream == 0:
                        curves[f"{motion}_{name}"] = (out, el)
                # a recording's value: the mean over the streams (init_frames: the worst stream)
                for k, key in (("elbow", "elbow_err_mm_mean"), ("hand", "hand_err_mm_mean"),
                               ("fail", "fail_frac"), ("p95", "elbow_err_mm_p95")):  # fmt: skip
                    per_ablation[name][k].append(float(np.mean([r[key] for r in runs])))
                per_ablation[name]["init"].append(max(r["init_frames"] for r in runs))
                if name == "full":
                    stream_spread.append(float(np.std([r["elbow_err_mm_mean"] for r in runs])))
    full = per_ablation["full"]
    results.update({
        "elbow_err_mm_mean": float(np.mean(full["elbow"])),
        "elbow_err_mm_p95": float(np.mean(full["p95"])),
        "hand_err_mm_mean": float(np.mean(full["hand"])),
        "fail_frac": float(np.mean(full["fail"])),
        "init_frames": int(np.max(full["init"])),
        "err_15hz_over_30hz": float(np.mean(ratio_15_30)),
        # the same runs aggregated the other way: mean error at 15 Hz over mean error at 30 Hz
        # (the headline above is the mean of each run's own ratio, a paired comparison)
        "err_15hz_over_30hz_of_means": float(np.mean([a for a, _ in err_15_30]) / np.mean([b for _, b in err_15_30])),
        "fps_batch": float(np.mean(run_rates)),
        "compile_s": float(np.mean(compile_times)),
        "over_seeds": {k: _mean_std(v) for k, v in full.items()},
        "stream_std_elbow_mm": float(np.mean(stream_spread)),
        "ablations": {name: {"elbow_err_mm_mean": _mean_std(v["elbow"]), "hand_err_mm_mean": _mean_std(v["hand"]),
                             "init_frames": _mean_std(v["init"]), "fail_frac": _mean_std(v["fail"])}
                      for name, v in per_ablation.items()},  # fmt: skip
    })

    # static pose: std of the estimated angles while the person does not move
    rec, lefts, rights, colours = _render(tmp, "static", frames, 0)
    model = CaptureModel.create(rec.rig, **colours)
    settle = min(10, frames // 4)
    # the product's angles (jaxmocap.track): post-processed for continuity and uniqueness (paper A,
    # Sec. VIII-B: axis-angle flips, the twist held at a straight elbow); raw filter output apart;
    # and the same without the still-arm prior (TrackerConfig.still_prior), same key
    from jaxmocap.tracker import smooth_arm_trajectory

    no_prior = CaptureModel.create(rec.rig, **colours, config=TrackerConfig(still_prior=0.0))
    for suffix, m in (("", model), ("_no_still_prior", no_prior)):
        out, _, _ = _run(m, lefts, rights, jr.key(0))
        raw = np.asarray(out.arm_angles)
        smooth = np.stack([np.asarray(smooth_arm_trajectory(jnp.asarray(raw[:, a]))) for a in range(2)], 1)
        results["static_std_rad" + suffix] = smooth[settle:].std(axis=0).mean(axis=0).tolist()
        if m is model:
            results["static_std_rad_raw"] = raw[settle:].std(axis=0).mean(axis=0).tolist()
            el = np.asarray(out.elbows[settle:])
            results["static_elbow_std_mm"] = float(np.linalg.norm(el - el.mean(axis=0), axis=-1).mean() * 1000)

    # online: one frame at a time through jaxmocap.online_step, called as ``jaxmocap live`` calls
    # it (camera frames as NumPy arrays, the frame's key folded inside); three passes over the
    # frames, the median and 90th percentile of the per-frame times
    step = online_step(model)
    state = _capture_init_jit(model, jnp.asarray(lefts[0]), jnp.asarray(rights[0]), key=jr.key(1))
    state, o = step(state, lefts[0], rights[0], jr.key(2), 0)
    jax.block_until_ready(o)
    times = []
    for _ in range(3):
        for k in range(1, min(len(lefts), 30)):
            t0 = time.perf_counter()
            state, o = step(state, lefts[k], rights[k], jr.key(3), k)
            jax.block_until_ready(o)
            times.append(time.perf_counter() - t0)
    results["online_ms_per_frame"] = float(np.median(times) * 1000)
    results["online_ms_per_frame_p90"] = float(np.percentile(times, 90) * 1000)

    # batch throughput: every full-config recording of this run through track_many, sharded over
    # one host device per core (the single-sequence scan above is fps_single_sequence)
    paths = sorted({tmp / f"{m}_{frames}_{seed}" for m in MOTIONS for seed in range(seeds)})
    devices = os.cpu_count() or 1
    batch = batch_fps(paths, devices)
    results["fps_single_sequence"] = results["fps_batch"]
    results["fps_batch"] = batch["frames_per_s"]
    results["batch"] = {**batch, "note": f"track_many over {len(paths)} recordings, {devices} host devices"}
    if devices > 1:
        one = batch_fps(paths, 1)
        results["batch"]["frames_per_s_1_device"] = one["frames_per_s"]
        results["batch"]["speedup_over_1_device"] = batch["frames_per_s"] / one["frames_per_s"]

    # faults (issue: reliability): frames to recover after each fault of benchmarks/faults.py
    from benchmarks.faults import fault_recovery

    faults = fault_recovery(tmp / "faults", quick=True, seeds=1)
    results["recovery_frames"] = faults["recovery_frames"]
    results["faults"] = {k: faults[k] for k in ("nan_outputs", "max_jump_mm_during_fault", "flagged_frac_during_fault",
                                                "hidden_hand_recovers_within_5", "protocol")}  # fmt: skip

    # particle counts
    counts = (150, 500, 1000)
    rec, lefts, rights, colours = _render(tmp, "wave", frames, 0)
    results["particles_fps"] = {}
    for p in counts:
        model = CaptureModel.create(rec.rig, **colours, config=TrackerConfig(num_particles=p))
        _, _, rs = _run(model, lefts, rights, jr.key(0))
        results["particles_fps"][str(p)] = len(lefts) / rs
    results["paper"] = {"fps": 15, "particles": 150, "runs": 4}
    results["machine"] = f"{os.cpu_count()} cores, jax {jax.__version__}, XLA_FLAGS={os.environ.get('XLA_FLAGS', '')}"

    if args.plots:
        _plots(pathlib.Path(args.plots), curves, tmp, frames)
    print(json.dumps(results, indent=2))
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(results, indent=2))
    return results


def _plots(out: pathlib.Path, curves, tmp, frames):
    from jaxmocap import _plots as plots

    out.mkdir(parents=True, exist_ok=True)
    motion = MOTIONS[0]
    full, _ = curves[motion]
    for name, fig in (("product_fusion", "fig2_prioritized_fusion"), ("constant_noise", "fig3_adaptive_noise"),
                      ("static_shoulder", "fig5_adaptive_shoulder"), ("no_ik_sampling", "fig8_ik_sampling")):  # fmt: skip
        if f"{motion}_{name}" not in curves:
            continue
        other, _ = curves[f"{motion}_{name}"]
        plots.plot_error_curves(out / f"{fig}.png", {
            "with (right arm)": (full.distance_error[:, 1] * 1000, full.edge_error[:, 1]),
            f"{name.replace('_', ' ')} (right arm)": (other.distance_error[:, 1] * 1000, other.edge_error[:, 1]),
        }, title=f"{motion}: solid with the technique, dashed {name.replace('_', ' ')}")  # fmt: skip
    out15, _ = curves[motion + "_15hz"]
    rec = open_recording(tmp / f"{motion}_{frames}_0")
    plots.plot_arm_angles(out / "fig10_11_arm_angles.png", rec.fps, full.arm_angles, truth=rec.ground_truth.arm_angles,
                          other=out15.arm_angles, other_fps=rec.fps / 2, label="30 Hz")  # fmt: skip


if __name__ == "__main__":
    main()
