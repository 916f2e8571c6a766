"""``jaxmocap dmp DEMO --out DIR``: learn a DMP from one demonstration and reach new goals.

The demonstration is a CSV file with a header row (a ``time_s`` column, or rows at ``--fps``) or an
NPZ file with arrays ``t`` (T,) and ``y`` (T, D). By default the three ``r_hand_*_m`` columns of a
``jaxmocap track`` ``tracked.csv`` are used when present, else every column but the time.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np

from ._atomic import atomic_paths


TIME_COLUMNS = ("time_s", "t", "time")
OUTPUT_NAMES = ("dmp.npz", "rollout.csv", "dmp.png", "summary.json")
"""The files of a run, summary.json last: it is the last to appear under its name."""


def read_demonstration(path: str | pathlib.Path, columns: list[str] | None = None,
                       fps: float | None = None) -> tuple[np.ndarray, np.ndarray, list[str]]:  # fmt: skip
    """Times (T,), values (T, D) and the value names of a demonstration file."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"demonstration file not found: {path}")
    if path.suffix.lower() == ".npz":
        try:
            data = np.load(path)
            t, y = np.asarray(data["t"], float), np.asarray(data["y"], float)
        except KeyError as e:
            raise ValueError(f"{path}: an NPZ demonstration needs arrays 't' and 'y' (missing {e})") from None
        except Exception as e:  # noqa: BLE001 - numpy raises many kinds for a broken archive
            raise ValueError(f"{path}: not a readable NPZ file ({type(e).__name__}: {e})") from None
        if y.ndim == 1:
            y = y[:, None]
        names = [f"y{k}" for k in range(y.shape[1])]
    else:
        text = path.read_text(errors="replace").splitlines()
        if len(text) < 3:
            raise ValueError(f"{path}: a CSV demonstration needs a header row and at least 2 samples")
        header = [h.strip() for h in text[0].split(",")]
        try:
            table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        except ValueError as e:
            raise ValueError(f"{path}: not a numeric CSV below the header ({e})") from None
        if table.shape[1] != len(header):
            raise ValueError(f"{path}: header has {len(header)} columns, the rows {table.shape[1]}")
        tcol = next((c for c in TIME_COLUMNS if c in header), None)
        if tcol is not None:
            t = table[:, header.index(tcol)]
        elif fps is not None:
            t = np.arange(len(table)) / fps
        else:
            raise ValueError(f"{path}: no time column ({', '.join(TIME_COLUMNS)}); give --fps")
        if columns is None:
            hand = [f"r_hand_{c}_m" for c in "xyz"]
            skip = {tcol, "frame", "left_unreliable", "right_unreliable"}
            columns = hand if all(h in header for h in hand) else [h for h in header if h not in skip]
        missing = [c for c in columns if c not in header]
        if missing:
            raise ValueError(f"{path}: no column named {', '.join(missing)} (columns: {', '.join(header)})")
        y = table[:, [header.index(c) for c in columns]]
        names = list(columns)
    if y.shape[0] != t.shape[0] or y.shape[0] < 3:
        raise ValueError(f"{path}: need >= 3 samples with one time each, got t {t.shape} and y {y.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ValueError(f"{path}: the demonstration contains NaN or inf")
    if np.any(np.diff(t) <= 0):
        raise ValueError(f"{path}: times must increase strictly")
    return t, y, names


def _vector(text: str, dim: int, what: str) -> np.ndarray:
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise ValueError(f"{what} must be {dim} comma-separated numbers, got {text!r}") from None
    if v.shape != (dim,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{what} must be {dim} finite comma-separated numbers, got {text!r}")
    return v


def add_dmp_parser(sub) -> None:
    p = sub.add_parser(
        "dmp",
        help="learn a DMP from one demonstration and roll it out to a new goal",
        description="Learn a discrete DMP (goal scaling as in the deliverable) from one "
        "demonstration (CSV with a header and a time_s column, e.g. a tracked.csv of "
        "`jaxmocap track`, or an NPZ with t and y) and roll it out from a new start to a new goal. "
        "Writes dmp.npz (the learned model), rollout.csv, dmp.png and summary.json.",
    )
    p.add_argument("demo", help="demonstration file (.csv or .npz)")
    p.add_argument("--out", required=True, help="output folder (must not exist unless --force)")
    p.add_argument("--columns", help="comma-separated CSV columns to learn (default: r_hand_x/y/z_m or all)")
    p.add_argument("--fps", type=float, help="sample rate when the CSV has no time column")
    p.add_argument("--goal", help="new goal, comma-separated (default: the demonstration's)")
    p.add_argument("--start", help="new start, comma-separated (default: the demonstration's)")
    p.add_argument("--tau", type=float, help="duration of the rollout in s (default: the demonstration's)")
    p.add_argument("--basis", type=int, default=30, help="basis functions (default: %(default)s)")
    p.add_argument("--force", action="store_true", help="write into an existing output folder")
    p.set_defaults(func=run_dmp_command)


def run_dmp_command(args) -> int:
    import dmp

    from ._demo import _prepare

    cols = None if args.columns is None else [c.strip() for c in args.columns.split(",")]
    t, y, names = read_demonstration(args.demo, cols, args.fps)
    d = y.shape[1]
    goal = y[-1] if args.goal is None else _vector(args.goal, d, "--goal")
    start = y[0] if args.start is None else _vector(args.start, d, "--start")
    tau = float(t[-1] - t[0]) if args.tau is None else float(args.tau)
    if not tau > 0:
        raise ValueError(f"--tau must be positive, got {args.tau}")
    if args.basis < 2 or args.basis > len(t):
        raise ValueError(f"--basis must be between 2 and the number of samples ({len(t)}), got {args.basis}")
    out = pathlib.Path(args.out)
    outputs = [out / n for n in OUTPUT_NAMES]
    if any(o.resolve() == pathlib.Path(args.demo).resolve() for o in outputs):
        raise ValueError(f"--out {out} would overwrite the demonstration {args.demo}")
    _prepare(out, args.force)
    model = dmp.learn_dmp(t - t[0], y, num_basis=args.basis)
    dt = float(np.median(np.diff(t)))
    steps = int(round(tau / dt)) + 1
    repro = dmp.rollout(model, num_steps=len(t), dt=dt)
    new = dmp.rollout(model, start, goal, tau, num_steps=steps, dt=dt)
    repro_err = float(np.max(np.linalg.norm(np.asarray(repro.y) - y, axis=-1)))
    goal_err = float(np.linalg.norm(np.asarray(new.y)[-1] - goal))
    summary = {"demo": str(args.demo), "samples": int(len(t)), "dofs": names, "num_basis": args.basis,
               "reproduction_err_max": repro_err, "goal": goal.tolist(), "goal_err": goal_err,
               "tau_s": tau}  # fmt: skip
    # all four appear under their names only once all are written: an interrupted run leaves
    # no dmp.npz without its rollout and summary
    with atomic_paths(*outputs) as (npz_path, csv_path, png_path, json_path):
        _save_model(npz_path, model, names)
        _save_rollout(csv_path, new, names)
        _plot(png_path, t - t[0], y, np.asarray(repro.y), np.asarray(new.t), np.asarray(new.y), names)
        json_path.write_text(json.dumps(summary, indent=2) + "\n")
    print(f"jaxmocap dmp: {len(t)} samples x {d} DoF -> {out} (reproduction max err {repro_err:.2e}, "
          f"goal err {goal_err:.2e}, in the demonstration's units)")  # fmt: skip
    return 0


def _save_model(path, model, names) -> None:
    np.savez(path, weights=np.asarray(model.weights), start=np.asarray(model.start),
             goal=np.asarray(model.goal), tau=np.asarray(model.tau), variant=model.variant,
             alpha_z=model.alpha_z, beta_z=model.beta_z, alpha_x=model.alpha_x, overlap=model.overlap,
             names=np.asarray(names))  # fmt: skip


def _save_rollout(path, rollout, names) -> None:
    rows = np.concatenate([np.asarray(rollout.t)[:, None], np.asarray(rollout.y), np.asarray(rollout.yd)], axis=1)
    header = ["time_s", *names, *[f"{n}_velocity" for n in names]]
    np.savetxt(path, rows, delimiter=",", header=",".join(header), comments="", fmt="%.9g")


def _plot(path, t, y, repro, t_new, y_new, names) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(names), 1, figsize=(7, 1.8 * len(names) + 0.6), sharex=True, squeeze=False)
    for k, ax in enumerate(axes[:, 0]):
        ax.plot(t, y[:, k], "k-", lw=2, label="demonstration")
        ax.plot(t, repro[:, k], "C0--", label="reproduction")
        ax.plot(t_new, y_new[:, k], "C1-", label="new goal")
        ax.set_ylabel(names[k])
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
