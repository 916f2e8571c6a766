"""Long runs: a 10^4-frame recording streamed from disk through jaxmocap.track with flat memory.

The recording is one rendered cycle of the built-in ``wave`` (rest to rest, so it loops without
a jump, 162 frames at 30 Hz) written through :class:`jaxmocap.RecordingWriter` as PNGs, then
repeated by hard links to those files (copies where the file system has no links) until it has
``--frames`` frames (10^4; ``--quick``: 2000), with the ground truth repeated alike. Every frame
is still read and decoded from disk by the tracker. It is written by a child process, so the
tracking process holds nothing of the rendering.

The tracking process opens the folder and calls :func:`jaxmocap.track` on it (chunks of 32
frames read from disk as they are needed). The resident set size (RSS, from /proc/self/statm)
is sampled as each chunk is read; reported at 25/50/75/100 % of the frames, with the process's
peak RSS (``resource.getrusage``, ``ru_maxrss``) at the end, the tracking rate, and the errors
against the ground truth.

Usage: python benchmarks/longrun.py [--quick] [--frames N] [--json PATH] [--data DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import resource
import shutil
import subprocess
import sys
import tempfile
import time


os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from jaxmocap._recording import GroundTruth, Recording, RecordingWriter, write_ground_truth  # noqa: E402


def rss_mb() -> float:
    """Current resident set size of this process (MiB), from /proc/self/statm."""
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (MiB; Linux reports ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def write_loop(out: pathlib.Path, frames: int, seed: int = 0) -> dict:
    """Render one cycle of ``builtin:wave`` and write it repeatedly into a ``frames``-frame recording."""
    from jaxmocap.scene import SceneConfig, builtin_period, make_scene

    fps = 30.0
    cycle = int(round(builtin_period("wave") * fps))
    scene = make_scene("builtin:wave", SceneConfig(mismatch="mild", seed=seed), num_frames=cycle, fps=fps)
    t0 = time.perf_counter()
    pairs = [scene.frame(k) for k in range(cycle)]
    render_s = time.perf_counter() - t0
    gt = scene.ground_truth()
    idx = np.arange(frames) % cycle
    t0 = time.perf_counter()
    with RecordingWriter(out, scene.rig, fps) as w:
        for k in range(min(cycle, frames)):
            w.add(*pairs[k])
    # the repeats: hard links to the cycle's PNGs (a copy where links are not possible)
    for k in range(cycle, frames):
        for side in ("left", "right"):
            src, dst = out / side / f"{k % cycle:06d}.png", out / side / f"{k:06d}.png"
            try:
                os.link(src, dst)
            except OSError:
                shutil.copyfile(src, dst)
    write_ground_truth(out / "gt.npz", GroundTruth(gt.fps, gt.joint_names, gt.joints_left_cam[idx], gt.arm_angles[idx],
                                                   gt.shoulder_offsets[idx], gt.hand_visible[idx]))  # fmt: skip
    meta = scene.metadata()
    meta["num_frames"] = frames
    meta["loop_of_frames"] = cycle
    (out / "scene.json").write_text(json.dumps(meta, indent=2) + "\n")
    return {"cycle_frames": cycle, "render_s": render_s, "write_s": time.perf_counter() - t0}


class _SampledRecording(Recording):
    """A recording that samples the RSS each time :func:`jaxmocap.track` reads a chunk."""

    def __init__(self, path):
        super().__init__(path)
        self.samples: list[tuple[int, float, float, float]] = []  # (frames read, s, RSS MiB, JAX MiB)

    def iter_chunks(self, chunk: int = 32, start: int = 0, stop: int | None = None):
        t0 = time.perf_counter()
        for first, lefts, rights in super().iter_chunks(chunk, start, stop):
            self.samples.append((first, time.perf_counter() - t0, rss_mb(), _jax_live_mb()))
            yield first, lefts, rights
        end = self.num_frames if stop is None else stop
        self.samples.append((end, time.perf_counter() - t0, rss_mb(), _jax_live_mb()))


def _jax_live_mb() -> float:
    """MiB held by live JAX arrays (a leak of device buffers would show here)."""
    import jax

    return sum(x.nbytes for x in jax.live_arrays()) / 2**20


def track_long(path: pathlib.Path, seed: int = 0) -> dict:
    """Track a recording folder with RSS sampling; returns the memory, speed and error report."""
    import jax.random as jr

    from jaxmocap._capture import track

    rss_start = rss_mb()
    rec = _SampledRecording(path)
    n = rec.num_frames
    t0 = time.perf_counter()
    res = track(rec, key=jr.key(seed))
    wall = time.perf_counter() - t0
    samples = rec.samples
    frames_read = np.array([s[0] for s in samples])
    at = {}
    for pct in (25, 50, 75, 100):
        i = int(np.searchsorted(frames_read, pct / 100 * n))
        i = min(i, len(samples) - 1)
        at[f"{pct}%"] = round(samples[i][2], 1)
    # rate without the first chunk (whose time holds the compilation)
    t_first, t_last = samples[1][1], samples[-1][1]
    steady_fps = (n - frames_read[1]) / (t_last - t_first) if len(samples) > 2 and t_last > t_first else None
    gt = rec.ground_truth.joints_left_cam
    el = np.linalg.norm(res.joints[:, [2, 5]] - gt[:, [2, 5]], axis=-1) * 1000
    quarter = n // 4
    peak = peak_rss_mb()
    # slope of the RSS over the second half of the run (MiB per 1000 frames): ~0 when flat
    half = frames_read >= n / 2
    rss = np.array([s[2] for s in samples])
    slope = float(np.polyfit(frames_read[half], rss[half], 1)[0] * 1000) if half.sum() >= 3 else None
    step = max(1, len(samples) // 20)
    return {
        "frames": n,
        "peak_rss_mb": round(peak, 1),
        "peak_rss_mb_10k_frames": round(peak, 1) if n >= 10_000 else None,
        "rss_mb_start": round(rss_start, 1),
        "rss_mb_at": at,
        "rss_growth_mb_25_to_100": round(at["100%"] - at["25%"], 1),
        "rss_slope_mb_per_1k_frames_second_half": slope,
        "rss_trace_mb": [[int(s[0]), round(s[2], 1)] for s in samples[::step]],
        "jax_live_mb_first_last": [round(samples[1][3], 1), round(samples[-1][3], 1)],
        "fps_incl_compile": n / wall,
        "fps_steady": steady_fps,
        "track_s": wall,
        "nan_outputs": int(sum(np.count_nonzero(~np.isfinite(np.asarray(x))) for x in res
                               if np.asarray(x).dtype.kind == "f")),  # fmt: skip
        "elbow_err_mm_mean_per_quarter": [float(el[i * quarter : (i + 1) * quarter].mean()) for i in range(4)],
        "unreliable_frac": res.unreliable.mean(axis=0).tolist(),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2000 frames instead of 10^4")
    ap.add_argument("--frames", type=int, help="number of frames (default 10000, quick 2000)")
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--data", metavar="DIR", help="where to write the recording (default: a temp dir)")
    ap.add_argument("--write-only", metavar="DIR", help=argparse.SUPPRESS)  # the child process
    args = ap.parse_args(argv)
    frames = args.frames or (2000 if args.quick else 10_000)
    if frames < 64:
        raise ValueError(f"--frames must be at least 64, got {frames}")
    if args.write_only:
        info = write_loop(pathlib.Path(args.write_only), frames)
        print(json.dumps(info))
        return info
    with tempfile.TemporaryDirectory(prefix="jaxmocap_longrun_") as td:
        rec = pathlib.Path(args.data or td) / f"loop_{frames}"
        written = None
        if not rec.exists():
            t0 = time.perf_counter()
            proc = subprocess.run([sys.executable, os.path.abspath(__file__), "--frames", str(frames),
                                   "--write-only", str(rec)], capture_output=True, text=True)  # fmt: skip
            if proc.returncode != 0:
                raise RuntimeError(f"writing the recording failed:\n{proc.stderr}")
            written = json.loads(proc.stdout.strip().splitlines()[-1])
            written["total_s"] = time.perf_counter() - t0
        results = track_long(rec)
        results["written"] = written
        files = {p.stat().st_ino: p.stat().st_size for p in rec.rglob("*") if p.is_file()}
        results["disk_mb"] = round(sum(files.values()) / 2**20, 1)  # hard links counted once
    results["machine"] = f"{os.cpu_count()} cores"
    text = json.dumps(results, indent=2)
    print(text)
    if args.json:
        pathlib.Path(args.json).write_text(text + "\n")
    return results


if __name__ == "__main__":
    main()
