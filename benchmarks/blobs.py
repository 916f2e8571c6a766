"""3-D hand/head tracking on generated stereo recordings: accuracy against ground truth and speed.

Renders recordings with the scene generator (``jaxmocap.scene.render_recording``: built-in
motions, cluttered room, ``--mismatch`` body, 30 Hz, 640x480), reads them back through the
recording reader (``calib.yaml``, PNG frames, ``gt.npz``) like any user recording, runs the
image pipeline (jaxmocap.images, vmapped over chunks of ``CHUNK`` frames) and the blob filters
(jaxmocap.blobs.track_blobs, one lax.scan per chunk, state carried across chunks), and compares
the measured head and hand centres with the generator's own joint centres. The skin and shirt
models are given as colours (the subject's, from the recording's scene.json), as a calibrated
system would have them. The OpenCV version of the pipeline runs on the same frames in the same
process for the speed comparison.

Metrics (JSON): ``head_err_mm_mean`` (measured frames), ``hand_err_mm_mean`` and
``hand_err_mm_p95`` (frames where the hand is measured and visible), ``hand_lost_frac`` (visible
but not measured), ``identity_swaps`` (episodes in which a measured hand is nearer the other
hand's true position than its own), ``hand_measured_while_hidden`` (frames reported as measured
though ground truth says the hand is not visible), ``pipeline_ms_per_stereo_frame`` (JAX,
batched), ``opencv_pipeline_ms_per_stereo_frame``, ``blobs_ms_per_frame`` (the scan, compile
excluded); per motion as well, with compile times apart and Table I of paper A for reference
(hand/head particle filters 6 ms; skin + shirt + edges 30 ms).

Usage: python benchmarks/blobs.py [--quick] [--json PATH] [--mismatch none|mild|strong]
       [--distractors] [--recordings DIR] [--seed S]
"""

import argparse
import json
import os
import pathlib
import platform
import sys
import tempfile
import time


os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

import cv2  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402


sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from jaxmocap import blobs as jb, images as ji  # noqa: E402
from benchmarks.images import cv_stages  # noqa: E402
from jaxmocap._recording import open_recording  # noqa: E402


MOTIONS = ("wave", "circle", "cross_arms", "reach_forward", "raise_both_arms")
PAPER_MS = {"hand_head_filters": 6.0, "skin_shirt_edges": 30.0}
CHUNK = 2
"""Frames per compiled call (pipeline vmapped over them, then one lax.scan of the filters). On
these CPUs 2 frames (4 images) per pipeline call ran fastest (~2-3 ms per stereo frame); with 8
or 16 frames per call every stage streams through main memory and ran 2-3x slower per frame
(see benchmarks/images.py, which times both)."""
# jitted once for all recordings (same shapes: one compilation each)
_features = jax.jit(jax.vmap(ji.process_stereo, in_axes=(None, 0, 0)))
_init = jax.jit(lambda p, o, k: jb.init(p, o, key=k))
_track = jax.jit(lambda p, f, s, k: jb.track_blobs(p, f, key=k, state=s))


def render(out_dir, motions, frames, mismatch, distractors, seed):
    from jaxmocap import scene

    paths = []
    for k, m in enumerate(motions):
        cfg = scene.SceneConfig(mismatch=mismatch, seed=seed + k, distractors=distractors)
        # the settings in the name: a --recordings folder is reused by runs with the same ones
        name = f"{m}_{mismatch}_{seed + k}_{frames}" + ("_distractors" if distractors else "")
        path = pathlib.Path(out_dir) / name
        if not (path / "scene.json").exists():
            scene.render_recording(f"builtin:{m}", path, cfg, num_frames=frames, fps=30.0)
        paths.append(path)
    return paths


def swaps(measured, own, other):
    """Episodes (runs of frames) in which a measured hand is nearer the other true hand."""
    bad = np.any(measured & (other < own), axis=1)
    return int(np.sum(bad[1:] & ~bad[:-1]) + bad[0])


def run_recording(path, key, timings):
    rec = open_recording(path)
    colours = json.loads((pathlib.Path(path) / "scene.json").read_text())["colours_rgb"]
    pipe = ji.ImagePipeline.from_shirt_colour(
        colours["shirt"], skin=ji.skin_model_from_rgb(colours["skin"])
    )
    params = jb.BlobParams(rec.rig)
    cv_pipeline = cv_stages(pipe)["pipeline"]  # the same pipeline in OpenCV calls (images.py checks it)
    features, init, track = _features, _init, _track
    state, infos = None, []
    for first, lefts, rights in rec.iter_chunks(CHUNK):
        n = lefts.shape[0]
        if n < CHUNK:  # pad the last chunk so that one compilation serves all
            lefts = np.concatenate([lefts, np.repeat(lefts[-1:], CHUNK - n, 0)])
            rights = np.concatenate([rights, np.repeat(rights[-1:], CHUNK - n, 0)])
        if "compile_pipeline_s" not in timings:
            t0 = time.perf_counter()
            jax.block_until_ready(features(pipe, jnp.asarray(lefts), jnp.asarray(rights)))
            timings["compile_pipeline_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()  # from the NumPy frames, host-to-device copy included
        feats = jax.block_until_ready(features(pipe, jnp.asarray(lefts), jnp.asarray(rights)))
        timings["pipeline_s"] += time.perf_counter() - t0
        timings["pipeline_frames"] += CHUNK
        t0 = time.perf_counter()
        for t in range(CHUNK):
            for img in (lefts[t], rights[t]):
                cv_pipeline(img)
        timings["opencv_s"] += time.perf_counter() - t0
        if state is None:
            state = init(params, jax.tree_util.tree_map(lambda x: x[0], feats), key)
            if "compile_blobs_s" not in timings:
                t0 = time.perf_counter()
                jax.block_until_ready(track(params, feats, state, key))
                timings["compile_blobs_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        new_state, info = jax.block_until_ready(
            track(params, feats, state, jax.random.fold_in(key, first))
        )
        timings["blobs_s"] += time.perf_counter() - t0
        timings["blobs_frames"] += CHUNK
        if n < CHUNK:
            info = jax.tree_util.tree_map(lambda x: x[:n], info)
        state = new_state
        infos.append(jax.tree_util.tree_map(np.asarray, info))
    info = jax.tree_util.tree_map(lambda *x: np.concatenate(x), *infos)
    gt = rec.ground_truth
    truth = gt.joints_left_cam[:, [0, 3, 6]]
    visible = gt.hand_visible
    err = np.linalg.norm(info.position - truth, axis=-1) * 1000.0
    meas = info.measured
    own = err[:, 1:]
    other = np.linalg.norm(info.position[:, 1:] - truth[:, [2, 1]], axis=-1) * 1000.0
    mv = meas[:, 1:] & visible
    return {
        "frames": int(rec.num_frames),
        "head_err_mm": err[meas[:, 0], 0],
        "head_measured_frac": float(meas[:, 0].mean()),
        "hand_err_mm": own[mv],
        "hand_visible": int(visible.sum()),
        "hand_measured_visible": int(mv.sum()),
        "identity_swaps": swaps(mv, own, other),
        "hand_measured_while_hidden": int(np.sum(meas[:, 1:] & ~visible)),
    }


def summary(results):
    head = np.concatenate([r["head_err_mm"] for r in results])
    hand = np.concatenate([r["hand_err_mm"] for r in results])
    vis = sum(r["hand_visible"] for r in results)
    mv = sum(r["hand_measured_visible"] for r in results)
    return {
        "head_err_mm_mean": float(np.mean(head)) if head.size else None,
        "head_err_mm_p95": float(np.percentile(head, 95)) if head.size else None,
        "head_measured_frac": float(np.mean([r["head_measured_frac"] for r in results])),
        "hand_err_mm_mean": float(np.mean(hand)) if hand.size else None,
        "hand_err_mm_p95": float(np.percentile(hand, 95)) if hand.size else None,
        "hand_err_mm_max": float(np.max(hand)) if hand.size else None,
        "hand_lost_frac": float(1.0 - mv / max(vis, 1)),
        "identity_swaps": int(sum(r["identity_swaps"] for r in results)),
        "hand_measured_while_hidden": int(sum(r["hand_measured_while_hidden"] for r in results)),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 motions x 60 frames (else 5 x 150)")
    ap.add_argument("--json", metavar="PATH", help="write the results as JSON to PATH")
    ap.add_argument("--mismatch", default="mild", choices=("none", "mild", "strong"))
    ap.add_argument("--distractors", action="store_true", help="skin-coloured objects in the room")
    ap.add_argument(
        "--recordings", metavar="DIR",
        help="render into DIR (kept, and reused by later runs with the same settings) instead of a temp dir",
    )
    ap.add_argument("--seed", type=int, default=2, help="scene seed of the first motion")
    args = ap.parse_args(argv)
    motions = MOTIONS[:3] if args.quick else MOTIONS
    frames = 60 if args.quick else 150
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = args.recordings or tmp
        t0 = time.perf_counter()
        paths = render(out_dir, motions, frames, args.mismatch, args.distractors, args.seed)
        render_s = time.perf_counter() - t0
        timings = {k: 0.0 for k in ("pipeline_s", "opencv_s", "blobs_s")}
        timings.update(pipeline_frames=0, blobs_frames=0)
        per_motion, results = {}, []
        for k, (m, path) in enumerate(zip(motions, paths)):
            r = run_recording(path, jax.random.key(k), timings)
            results.append(r)
            per_motion[m] = summary([r])
    pipe_ms = 1e3 * timings["pipeline_s"] / timings["pipeline_frames"]
    cv_ms = 1e3 * timings["opencv_s"] / timings["pipeline_frames"]
    result = {
        **summary(results),
        "pipeline_ms_per_stereo_frame": pipe_ms,
        "opencv_pipeline_ms_per_stereo_frame": cv_ms,
        "pipeline_jax_over_opencv": pipe_ms / cv_ms,
        "blobs_ms_per_frame": 1e3 * timings["blobs_s"] / timings["blobs_frames"],
        "compile_pipeline_s": timings.get("compile_pipeline_s"),
        "compile_blobs_s": timings.get("compile_blobs_s"),
        "paper_table1_ms": PAPER_MS,
        "per_motion": per_motion,
        "setup": {
            "motions": list(motions),
            "frames_per_motion": frames,
            "fps": 30.0,
            "mismatch": args.mismatch,
            "distractors": args.distractors,
            "seeds": [args.seed + k for k in range(len(motions))],
            "chunk": CHUNK,
            "render_s": render_s,
            "skin_model": "skin_model_from_rgb(subject's skin)",
            "shirt_model": "colour_model_from_rgb(subject's shirt)",
        },  # fmt: skip
        "machine": {
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
            "jax": jax.__version__,
            "opencv": cv2.__version__,
            "device": str(jax.devices()[0]),
            "xla_flags": os.environ.get("XLA_FLAGS", ""),
            "glibc_tunables": os.environ.get("GLIBC_TUNABLES", ""),
        },  # fmt: skip
    }
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
