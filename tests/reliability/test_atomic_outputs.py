"""Nothing lost: an interrupted run leaves no output that looks complete, and ``--force`` replaces
only a command's own outputs (the user's other files stay; foreign files stop it).

References: the folder listings and file bytes before the run, the frame counts written.
"""

from __future__ import annotations

import json
import os
import pathlib

import numpy as np
import pytest

import jaxmocap._recording as recording
from jaxmocap import _dmp_command
from jaxmocap._atomic import atomic_paths
from jaxmocap._cli import main
from jaxmocap._recording import GT_JOINT_NAMES, GroundTruth, RecordingWriter, open_recording
from jaxmocap.scene import SceneConfig, render_recording

from . import samples as S


W, H = 64, 48


def _write(out: pathlib.Path, frames: int, **kw) -> None:
    """A small recording of ``frames`` random stereo pairs with ground truth."""
    rng = np.random.default_rng(frames)
    with RecordingWriter(out, S.small_rig(W, H), fps=25.0, **kw) as w:
        for _ in range(frames):
            img = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
            w.add(img, img)
        z = np.zeros
        w.set_ground_truth(GroundTruth(25.0, GT_JOINT_NAMES, z((frames, 7, 3)), z((frames, 2, 4)),
                                       z((frames, 2, 3)), z((frames, 2), bool)))  # fmt: skip


def _snapshot(folder: pathlib.Path) -> dict[str, bytes]:
    """Every file below ``folder`` (hidden ones too) with its content."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _hidden(folder: pathlib.Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


# ----------------------------------------------------------------------------- RecordingWriter


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_writer_interrupted_leaves_no_folder(tmp_path, exc):
    out = tmp_path / "rec"
    rng = np.random.default_rng(0)
    with pytest.raises(exc):
        with RecordingWriter(out, S.small_rig(W, H), fps=25.0) as w:
            for _ in range(3):
                img = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
                w.add(img, img)
            assert not out.exists()  # while writing, nothing is under the final name
            raise exc()
    assert list(tmp_path.iterdir()) == []  # neither the recording nor the temporary folder


def test_writer_publishes_a_complete_recording(tmp_path):
    out = tmp_path / "sub" / "rec"  # a missing parent is created
    _write(out, 3)
    rec = open_recording(out)
    assert rec.num_frames == 3 and rec.ground_truth.num_frames == 3 and rec.fps == 25.0
    assert _hidden(out.parent) == []
    # a closed writer refuses further frames instead of writing them somewhere
    w = RecordingWriter(tmp_path / "v", S.small_rig(W, H), fps=25.0, video=True)
    w.close()
    with pytest.raises(ValueError, match="closed"):
        w.add(np.zeros((H, W, 3), np.uint8), np.zeros((H, W, 3), np.uint8))


def test_writer_force_replaces_only_the_recording(tmp_path):
    out = tmp_path / "rec"
    _write(out, 5, video=True)
    (out / "notes.txt").write_text("user data")
    (out / "scene.json").write_text("{}")  # the old recording's description: stale after the new one
    _write(out, 2, force=True)  # PNGs over mp4s: the old videos must not survive
    assert sorted(p.name for p in out.iterdir()) == ["calib.yaml", "gt.npz", "left", "notes.txt", "right"]
    assert (out / "notes.txt").read_text() == "user data"
    rec = open_recording(out)
    assert rec.source == "png" and rec.num_frames == 2
    _write(out, 1, force=True)  # fewer PNGs over PNGs: no stale frames
    assert sorted(p.name for p in (out / "left").iterdir()) == ["000000.png"]
    assert open_recording(out).num_frames == 1 and _hidden(tmp_path) == []


def test_writer_interrupted_while_replacing_leaves_no_recording(tmp_path, monkeypatch):
    """An interruption while the old recording's items are being replaced: the folder must not
    read as a recording (calib.yaml comes last), the user's file stays, no temporary folder."""
    out = tmp_path / "rec"
    _write(out, 4)
    (out / "notes.txt").write_text("user data")
    real_rename, calls = os.rename, []

    def rename(src, dst):  # Ctrl-C after the first item of the new recording has moved in
        if pathlib.Path(dst).parent == out:
            calls.append(dst)
            if len(calls) == 2:
                raise KeyboardInterrupt
        real_rename(src, dst)

    monkeypatch.setattr(recording.os, "rename", rename)
    with pytest.raises(KeyboardInterrupt):
        _write(out, 2, force=True)
    monkeypatch.undo()
    assert not (out / "calib.yaml").exists()
    with pytest.raises(FileNotFoundError, match="no calib.yaml"):
        open_recording(out)
    assert (out / "notes.txt").read_text() == "user data" and _hidden(tmp_path) == []


# ----------------------------------------------------------------------------- render --force


def _render(out, frames, force=False):
    return render_recording("builtin:wave", out, SceneConfig(rig=S.small_rig(W, H)), num_frames=frames,
                            force=force)  # fmt: skip


def test_render_force_over_a_longer_recording(tmp_path):
    out = tmp_path / "rec"
    _render(out, 5)
    (out / "notes.txt").write_text("user data")
    summary = _render(out, 2, force=True)
    rec = open_recording(out)
    assert summary.num_frames == 2 and rec.num_frames == 2 and rec.ground_truth.num_frames == 2
    assert len(list((out / "left").iterdir())) == 2 and len(list((out / "right").iterdir())) == 2
    assert json.loads((out / "scene.json").read_text())["num_frames"] == 2
    assert (out / "notes.txt").read_text() == "user data" and _hidden(tmp_path) == []


def test_render_force_refuses_a_foreign_file_in_the_frames(tmp_path, capsys):
    out = tmp_path / "rec"
    _write(out, 3)
    (out / "left" / "README.txt").write_text("my notes about these frames")
    before = _snapshot(tmp_path)
    with pytest.raises(FileExistsError, match=r"left/README\.txt.*not a frame PNG"):
        _render(out, 2, force=True)
    # the command says so in one line, and nothing changed
    rc = main(["render", "--motion", "builtin:wave", "--frames", "2", "--out", str(out), "--force"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "README.txt" in err and len(err.splitlines()) == 1
    assert _snapshot(tmp_path) == before and _hidden(tmp_path) == []


# ----------------------------------------------------------------------------- dmp command


def _demo_csv(tmp_path) -> pathlib.Path:
    t = np.linspace(0.0, 1.0, 31)
    y = np.column_stack([t, t**2, 1.0 - t])
    path = tmp_path / "demo.csv"
    np.savetxt(path, np.column_stack([t, y]), delimiter=",", comments="",
               header="time_s,r_hand_x_m,r_hand_y_m,r_hand_z_m")
    return path


def _half_then_interrupt(path, rollout, names):
    """A write step cut off midway: half a file, then Ctrl-C."""
    pathlib.Path(path).write_text("time_s,r_hand_x_m\n0.0,")
    raise KeyboardInterrupt


def test_dmp_interrupted_leaves_no_output(tmp_path, monkeypatch, capsys):
    demo, out = _demo_csv(tmp_path), tmp_path / "out"
    monkeypatch.setattr(_dmp_command, "_save_rollout", _half_then_interrupt)
    assert main(["dmp", str(demo), "--out", str(out)]) == 130  # the CLI's code for Ctrl-C
    assert list(out.iterdir()) == []  # no dmp.npz without its rollout, no temporary file


def test_dmp_interrupted_force_keeps_the_previous_run(tmp_path, monkeypatch, capsys):
    demo, out = _demo_csv(tmp_path), tmp_path / "out"
    assert main(["dmp", str(demo), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(_dmp_command.OUTPUT_NAMES)
    before = _snapshot(out)
    monkeypatch.setattr(_dmp_command, "_save_rollout", _half_then_interrupt)
    assert main(["dmp", str(demo), "--out", str(out), "--force", "--goal", "2,2,2"]) == 130
    assert _snapshot(out) == before  # the complete old outputs, untouched; no half-new ones


# ----------------------------------------------------------------------------- atomic_paths


def test_atomic_paths_renames_all_or_nothing(tmp_path, monkeypatch):
    names = [tmp_path / n for n in ("a.npz", "b.csv", "summary.json")]
    with pytest.raises(KeyboardInterrupt):
        with atomic_paths(*names) as tmps:
            for t in tmps[:2]:
                t.write_text("x")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
    order, real = [], os.replace

    def replace(src, dst):
        order.append(pathlib.Path(dst).name)
        real(src, dst)

    with atomic_paths(*names) as tmps:
        # beside its destination (an atomic rename) with its extension (writers pick formats by it)
        assert all(t.parent == tmp_path and t.suffix == n.suffix for t, n in zip(tmps, names))
        for t in tmps:
            t.write_text("x")
        assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == []
        monkeypatch.setattr(os, "replace", replace)
    monkeypatch.undo()
    assert order == ["a.npz", "b.csv", "summary.json"]  # the completion marker last
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz", "b.csv", "summary.json"]
