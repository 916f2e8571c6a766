"""Forward kinematics of ARMAR-IIIb (all frames): jaxmocap against pytorch-kinematics.

Measures, in one run on the same machine:
  * accuracy: max |FK_jaxmocap - FK_pytorch_kinematics| over random configurations (float64; the
    reference chain is built with exact float64 origins, see tests/helpers.py), and the geometric
    Jacobian against central finite differences;
  * speed: microseconds per call at batch 1, 1000, 100000 (float32, the precision a tracker or a
    sampler uses), compile time reported apart, every timing after block_until_ready.

Usage: python benchmarks/kinematics.py [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time


# Measured on these CPUs (see DESIGN.md): the Eigen thread pool slows small fused kernels badly.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

import jax
import jax.numpy as jnp
import numpy as np


jax.config.update("jax_enable_x64", True)
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import kinematics as k  # noqa: E402


def _model():
    return k.armar3b().tree


def _time(fn, *args, repeats):
    fn(*args).block_until_ready()
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(*args).block_until_ready()
        best = min(best, time.perf_counter() - t0)
    return best


def _time_torch(fn, arg, repeats):
    fn(arg)
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(arg)
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats and accuracy samples")
    ap.add_argument("--json", metavar="PATH", help="write the results as JSON to PATH")
    args = ap.parse_args(argv)

    import torch
    import pytorch_kinematics as pk

    torch.set_num_threads(os.cpu_count() or 1)
    tree = _model()
    urdf = k.tree_to_urdf(tree)
    rng = np.random.default_rng(0)
    lo = np.where(np.isfinite(tree.lower), tree.lower, -np.pi)
    hi = np.where(np.isfinite(tree.upper), tree.upper, np.pi)

    # --------------------------------------------------------------- accuracy (float64)
    import pytest

    from tests.helpers import finite_difference_jacobian, pk_chain_float64, pk_fk_all

    mp = pytest.MonkeyPatch()
    try:
        chain64 = pk_chain_float64(urdf, mp)
    finally:
        mp.undo()
    n_acc = 200 if args.quick else 2000
    q = rng.uniform(lo, hi, size=(n_acc, tree.num_joints))
    ours = np.asarray(jax.jit(k.forward_kinematics)(tree, q))
    ref = pk_fk_all(chain64, tree.frame_names, q)
    fk_err = float(np.abs(ours - ref).max())

    tcp = k.armar3b().tcp_frames[1] if hasattr(k.armar3b(), "tcp_frames") else tree.frame_names[-1]
    fi = tree.frame_index(tcp)
    jac_fn = jax.jit(k.jacobian, static_argnums=2)
    rel = []
    for qi in q[:5 if args.quick else 20]:
        jac = np.asarray(jac_fn(tree, qi, fi))[:3]
        fd = finite_difference_jacobian(lambda x: np.asarray(k.forward_kinematics(tree, x))[fi, :3, 3], qi)
        rel.append(np.abs(jac - fd).max() / max(np.abs(fd).max(), 1e-12))
    jac_err = float(max(rel))

    # --------------------------------------------------------------- speed (float32)
    tree32 = jax.tree_util.tree_map(lambda x: x.astype(jnp.float32) if hasattr(x, "astype") else x, tree)
    chain32 = pk.build_chain_from_urdf(urdf)
    batches = [1, 1000, 100000]
    repeats = 3 if args.quick else 10
    fk = jax.jit(k.forward_kinematics)
    timings = {"jaxmocap": {}, "pytorch_kinematics": {}}
    compile_s = {}
    for b in batches:
        qb = rng.uniform(lo, hi, size=(b, tree.num_joints)).astype(np.float32)
        qj = jnp.asarray(qb)
        t0 = time.perf_counter()
        compiled = fk.lower(tree32, qj).compile()
        compile_s[str(b)] = time.perf_counter() - t0
        timings["jaxmocap"][str(b)] = _time(compiled, tree32, qj, repeats=repeats) * 1e6
        qt = torch.from_numpy(qb)
        with torch.no_grad():
            timings["pytorch_kinematics"][str(b)] = (
                _time_torch(chain32.forward_kinematics_tensor, qt, repeats=repeats) * 1e6
            )
    result = {
        "model": f"{tree.name}: {tree.num_frames} frames, {tree.num_joints} joints",
        "fk_max_abs_err_m_vs_pytorch_kinematics": fk_err,
        "jacobian_max_rel_err_vs_fd": jac_err,
        "fk_us": timings,
        "fk_speedup_vs_pytorch_kinematics_100000": timings["pytorch_kinematics"]["100000"]
        / timings["jaxmocap"]["100000"],
        "fk_configs_per_s_100000": {
            name: 100000 / (t["100000"] * 1e-6) for name, t in timings.items()
        },
        "compile_s": compile_s["100000"],
        "compile_s_per_batch": compile_s,
        "dtype_timing": "float32",
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "versions": {"jax": jax.__version__, "torch": torch.__version__,
                     "pytorch_kinematics": getattr(pk, "__version__", "?")},  # fmt: skip
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
    }
    print(json.dumps(result, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
    return result


if __name__ == "__main__":
    main()
