"""Image pipeline (paper A, Sec. II-B): jaxmocap.images against OpenCV, per stage, in one run.

For 640x480 stereo pairs rendered by the scene generator (a person in a cluttered room), each
stage of the pipeline is timed in jitted JAX and with the equivalent OpenCV calls on the same
images, and compared with Table I of paper A (3 GHz single core, 2008):

  skin      RGB->HSV, skin inRange                          (Table I: 4 ms)
  shirt     RGB->HSV, shirt inRange, 9x9 dilation            (Table I: 20 ms)
  edges     RGB->grey, 3x3 Sobel, magnitude, mask, remap     (Table I: 6 ms)
  pipeline  all of it (HSV shared), plus the Gaussian smoothing  (sum: 30 ms)
            of the edge map the edge cue reads (edge_blur, edge_gain)

JAX is timed (a) per stereo pair (one jitted call, both cameras vmapped) and (b) batched, vmapped
over frames, 2 frames per call and all frames (8 or 32) in one call; OpenCV runs its calls frame
by frame. On 2-core CPUs with a few MB of cache the 2-frame batches are fastest: a whole chunk
per call streams every stage through main memory. Compile time is reported apart from run
time; every JAX timing ends with block_until_ready and is the best of ``repeats``. Agreement
with OpenCV (fraction of equal mask pixels, largest gradient difference) is measured on the
same images.

XLA flags: the script sets ``XLA_FLAGS=--xla_cpu_multi_thread_eigen=false`` unless the variable
is set; ``--compare-flags`` reruns it in subprocesses under several XLA settings and once with
glibc told to keep freed memory (``GLIBC_TUNABLES``; batched calls allocate large temporaries,
and first-touching fresh pages is slow on the VMs used here) and reports each.

Usage: python benchmarks/images.py [--quick] [--json PATH] [--compare-flags]
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import time


os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

import cv2  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402


sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from jaxmocap import images as ji  # noqa: E402


PAPER_MS = {"skin": 4.0, "shirt": 20.0, "edges": 6.0, "pipeline": 30.0}
FLAG_SETTINGS = (
    "",
    "--xla_cpu_multi_thread_eigen=false",
    "--xla_cpu_multi_thread_eigen=false --xla_cpu_use_fusion_emitters=false",
)
# glibc returns large freed blocks to the system; on this VM touching fresh pages costs ~0.4
# GB/s, which dominates batched calls with big temporaries. These keep freed memory for reuse.
MALLOC_KEEP = "glibc.malloc.mmap_threshold=4294967296:glibc.malloc.trim_threshold=17179869184"


def frames(n):
    from jaxmocap import scene

    cfg = scene.SceneConfig(mismatch="mild", seed=1, distractors=True)
    sc = scene.make_scene("builtin:wave", cfg, num_frames=n)
    pairs = [sc.frame(k) for k in range(n)]
    return np.stack([p[0] for p in pairs]), np.stack([p[1] for p in pairs]), sc.colours


# ----------------------------------------------------------------------------- stages


def jax_stages(pipe):
    """Per-image stage functions (vmapped over the two cameras by the caller)."""

    def skin(img):
        h, s, v = ji.hsv_planes(img)
        return ji.mask_from_planes(h, s, v, pipe.skin)

    def shirt(img):
        h, s, v = ji.hsv_planes(img)
        m = ji.mask_from_planes(h, s, v, pipe.shirt)
        return m, ji.dilate(m, pipe.dilation)

    def edges(img):
        mag = ji.gradient_magnitude(ji.rgb_to_gray(img))
        return jnp.minimum(mag / pipe.gradient_saturation, 1.0)

    def pipeline(img):
        return ji.process_image(pipe, img)

    return {"skin": skin, "shirt": shirt, "edges": edges, "pipeline": pipeline}


def cv_in(hsv, model):
    lo, hi = np.asarray(model.lower), np.asarray(model.upper)
    if lo[0] <= hi[0]:
        return cv2.inRange(hsv, tuple(int(v) for v in lo), tuple(int(v) for v in hi))
    a = cv2.inRange(hsv, (int(lo[0]), int(lo[1]), int(lo[2])), (179, int(hi[1]), int(hi[2])))
    b = cv2.inRange(hsv, (0, int(lo[1]), int(lo[2])), (int(hi[0]), int(hi[1]), int(hi[2])))
    return a | b


def cv_stages(pipe):
    kernel = np.ones((pipe.dilation, pipe.dilation), np.uint8)
    sat = float(pipe.gradient_saturation)

    def skin(img):
        return cv_in(cv2.cvtColor(img, cv2.COLOR_RGB2HSV), pipe.skin)

    def shirt(img):
        m = cv_in(cv2.cvtColor(img, cv2.COLOR_RGB2HSV), pipe.shirt)
        return m, cv2.dilate(m, kernel)

    def edge_map(img):
        g = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
        mag = cv2.magnitude(cv2.Sobel(g, cv2.CV_32F, 1, 0), cv2.Sobel(g, cv2.CV_32F, 0, 1))
        return np.minimum(mag * (1.0 / sat), 1.0)

    def pipeline(img):
        hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
        sk = cv_in(hsv, pipe.skin)
        sh = cv_in(hsv, pipe.shirt)
        fig = cv2.dilate(sh, kernel)
        grad = edge_map(img)
        grad[fig == 0] = 0.0
        gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
        if float(gray.max()) - float(gray.min()) < float(pipe.min_contrast):
            grad[...] = 0.0  # an image without contrast: no gradients (ImageFeatures.valid)
        if pipe.edge_blur > 0:  # the smoothed edge map the edge cue reads (ImagePipeline.edge_blur)
            grad = np.minimum(cv2.GaussianBlur(grad, (0, 0), pipe.edge_blur) * float(pipe.edge_gain), 1.0)
        return sk, sh, grad

    return {"skin": skin, "shirt": shirt, "edges": edge_map, "pipeline": pipeline}


def best_of(fn, repeats):
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def measure(quick):
    n = 8 if quick else 32
    repeats = 5 if quick else 20
    lefts, rights, colours = frames(n)
    pipe = ji.ImagePipeline.from_shirt_colour(
        colours["shirt"], skin=ji.skin_model_from_rgb(colours["skin"])
    )
    out = {"stages": {}, "frames": n}
    pair = jnp.stack([jnp.asarray(lefts[0]), jnp.asarray(rights[0])])
    chunk = jnp.stack([jnp.asarray(lefts), jnp.asarray(rights)], axis=1)  # (T, 2, H, W, 3)
    cvs = cv_stages(pipe)
    for name, fn in jax_stages(pipe).items():
        per_pair = jax.jit(jax.vmap(fn))
        batched = jax.jit(jax.vmap(jax.vmap(fn)))
        if name == "pipeline":  # the public API: process_stereo vmapped over the frames
            per_pair = jax.jit(lambda lr: ji.process_stereo(pipe, lr[0], lr[1]))
            batched = jax.jit(jax.vmap(lambda lr: ji.process_stereo(pipe, lr[0], lr[1])))
        t0 = time.perf_counter()
        c1 = per_pair.lower(pair).compile()
        compile_pair = time.perf_counter() - t0
        t0 = time.perf_counter()
        c2 = batched.lower(chunk).compile()
        compile_batch = time.perf_counter() - t0
        c3 = batched.lower(chunk[:2]).compile()
        jax.block_until_ready(c1(pair))
        jax.block_until_ready(c2(chunk))
        jax.block_until_ready(c3(chunk[:2]))
        t_pair = best_of(lambda: jax.block_until_ready(c1(pair)), repeats)
        t_batch = best_of(lambda: jax.block_until_ready(c2(chunk)), max(2, repeats // 4)) / n
        pairs2 = [chunk[i : i + 2] for i in range(0, n, 2)]
        t_b2 = best_of(lambda: jax.block_until_ready([c3(c) for c in pairs2]), max(2, repeats // 4))
        t_b2 /= n
        cv_fn = cvs[name]
        t_cv = best_of(lambda: [cv_fn(im) for t in range(n) for im in (lefts[t], rights[t])],
                       max(2, repeats // 4)) / n  # fmt: skip
        out["stages"][name] = {
            "jax_ms_per_stereo_pair": 1e3 * t_pair,
            "jax_batched2_ms_per_stereo_frame": 1e3 * t_b2,
            f"jax_batched{n}_ms_per_stereo_frame": 1e3 * t_batch,
            "opencv_ms_per_stereo_frame": 1e3 * t_cv,
            "jax_over_opencv_per_pair": t_pair / t_cv,
            "jax_batched2_over_opencv": t_b2 / t_cv,
            f"jax_batched{n}_over_opencv": t_batch / t_cv,
            "paper_table1_ms": PAPER_MS[name],
            "compile_s_per_pair_fn": compile_pair,
            "compile_s_batched_fn": compile_batch,
        }
    # agreement with OpenCV on all frames and both cameras
    feats = jax.jit(jax.vmap(ji.process_stereo, in_axes=(None, 0, 0)))(pipe, lefts, rights)
    skin_eq, shirt_eq, grad_diff = [], [], 0.0
    for t in range(n):
        for c, img in enumerate((lefts[t], rights[t])):
            sk, sh, gr = cvs["pipeline"](img)
            skin_eq.append(np.mean(np.asarray(feats.skin[t, c]) == (sk > 0)))
            shirt_eq.append(np.mean(np.asarray(feats.shirt[t, c]) == (sh > 0)))
            grad_diff = max(grad_diff, float(np.max(np.abs(np.asarray(feats.gradient[t, c]) - gr))))
    out["agreement"] = {
        "skin_equal_frac_min": float(np.min(skin_eq)),
        "shirt_equal_frac_min": float(np.min(shirt_eq)),
        "gradient_max_abs_diff": grad_diff,
    }
    # the separable dilation against one 9x9 reduce_window (DESIGN.md's note)
    masks = (jnp.asarray(np.asarray(feats.shirt[0]))).astype(jnp.uint8)

    def window_9x9(m):
        return jax.lax.reduce_window(m, jnp.uint8(0), jax.lax.max, (9, 9), (1, 1), ((4, 4), (4, 4)))

    def separable_reduce_window(m):
        m = jax.lax.reduce_window(m, jnp.uint8(0), jax.lax.max, (9, 1), (1, 1), ((4, 4), (0, 0)))
        return jax.lax.reduce_window(m, jnp.uint8(0), jax.lax.max, (1, 9), (1, 1), ((0, 0), (4, 4)))

    dil = {}
    for name, fn in (("shifted_slices (used)", lambda m: ji.dilate(m, 9)),
                     ("separable_reduce_window", separable_reduce_window),
                     ("reduce_window_9x9", window_9x9)):  # fmt: skip
        f = jax.jit(jax.vmap(fn))
        ref = np.stack([cv2.dilate(np.asarray(m), np.ones((9, 9), np.uint8)) for m in masks])
        assert np.array_equal(np.asarray(f(masks)), ref), name
        dil[name] = 1e3 * best_of(lambda f=f: jax.block_until_ready(f(masks)), repeats)
    dil["opencv"] = 1e3 * best_of(lambda: [cv2.dilate(np.asarray(m), np.ones((9, 9), np.uint8))
                                           for m in masks], repeats)  # fmt: skip
    out["dilation_9x9_ms_per_stereo_pair"] = dil
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames and repeats")
    ap.add_argument("--json", metavar="PATH", help="write the results as JSON to PATH")
    ap.add_argument("--compare-flags", action="store_true",
                    help="rerun under several XLA_FLAGS settings and report each")  # fmt: skip
    args = ap.parse_args(argv)
    result = {
        "benchmark": "images",
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "jax": jax.__version__,
            "opencv": cv2.__version__,
            "device": str(jax.devices()[0]),
        },  # fmt: skip
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "glibc_tunables": os.environ.get("GLIBC_TUNABLES", ""),
        "opencv_threads": cv2.getNumThreads(),
    }
    result.update(measure(args.quick))
    if args.compare_flags:
        runs = {}
        settings = [(f, None) for f in FLAG_SETTINGS] + [(FLAG_SETTINGS[1], MALLOC_KEEP)]
        for flags, malloc in settings:
            env = dict(os.environ, XLA_FLAGS=flags)
            env.pop("GLIBC_TUNABLES", None)
            if malloc:
                env["GLIBC_TUNABLES"] = malloc
            cmd = [sys.executable, os.path.abspath(__file__)] + (["--quick"] if args.quick else [])
            res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
            label = (flags or "(no XLA_FLAGS)") + (f" + GLIBC_TUNABLES={malloc}" if malloc else "")
            runs[label] = json.loads(res.stdout)["stages"]
        result["by_environment"] = runs
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
