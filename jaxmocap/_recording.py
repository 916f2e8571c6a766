"""Stereo recordings on disk: a folder with the two image streams, calibration and ground truth.

Layout (DESIGN.md)::

    RECORDING/
      calib.yaml        OpenCV FileStorage: image_width, image_height, K1, D1, K2, D2, R, T (m),
                        and an optional ``fps``
      left/000000.png   numbered PNGs (or left.mp4 / right.mp4)
      right/000000.png
      gt.npz            optional ground truth (keys in GT_KEYS)
      scene.json        optional description of how it was made (e.g. the synthetic scene)

Images are RGB ``uint8`` arrays ``(H, W, 3)`` in memory (OpenCV's BGR only on disk). The reader
streams frames in chunks, so a long video is never loaded whole. The writer builds the folder
under a temporary name and publishes it only when it is complete (:class:`RecordingWriter`).
"""

from __future__ import annotations

import json
import os
import pathlib
import re
import shutil
import tempfile
from collections.abc import Iterator
from typing import NamedTuple

import cv2
import numpy as np

from .cameras import StereoRig, read_stereo_calibration, write_stereo_calibration


GT_JOINT_NAMES = ("head", "l_shoulder", "l_elbow", "l_hand", "r_shoulder", "r_elbow", "r_hand")
GT_KEYS = ("fps", "joint_names", "joints_left_cam", "arm_angles", "shoulder_offsets", "hand_visible")
_PNG = re.compile(r"^(\d+)\.png$", re.IGNORECASE)


class GroundTruth(NamedTuple):
    """Ground truth of a stereo recording, all in the left camera frame, SI units.

    Attributes:
        fps: frame rate (Hz).
        joint_names: names of the 7 points, ``GT_JOINT_NAMES``.
        joints_left_cam: (T, 7, 3) positions in metres in the left camera frame.
        arm_angles: (T, 2, 4) theta1..theta4 per arm (left arm first) in the tracker's model.
        shoulder_offsets: (T, 2, 3) shoulder offsets of the tracker's model (m).
        hand_visible: (T, 2) bool, whether each hand is visible in both images.
    """

    fps: float
    joint_names: tuple[str, ...]
    joints_left_cam: np.ndarray
    arm_angles: np.ndarray
    shoulder_offsets: np.ndarray
    hand_visible: np.ndarray

    @property
    def num_frames(self) -> int:
        return int(self.joints_left_cam.shape[0])


def _check_gt(gt: GroundTruth, where: str) -> GroundTruth:
    t = gt.joints_left_cam.shape[0] if np.ndim(gt.joints_left_cam) == 3 else -1
    shapes = {"joints_left_cam": (t, 7, 3), "arm_angles": (t, 2, 4), "shoulder_offsets": (t, 2, 3),
              "hand_visible": (t, 2)}  # fmt: skip
    for key, shape in shapes.items():
        arr = np.asarray(getattr(gt, key))
        if t < 0 or arr.shape != shape:
            raise ValueError(f"{where}: ground truth '{key}' must have shape {shape}, got {arr.shape}")
        if key != "hand_visible" and not np.all(np.isfinite(arr)):
            raise ValueError(f"{where}: ground truth '{key}' contains NaN or inf")
    if tuple(gt.joint_names) != GT_JOINT_NAMES:
        raise ValueError(f"{where}: ground truth joint_names must be {GT_JOINT_NAMES}, got {gt.joint_names}")
    if not (np.isfinite(gt.fps) and gt.fps > 0):
        raise ValueError(f"{where}: ground truth fps must be positive, got {gt.fps}")
    return gt


def write_ground_truth(path: str | os.PathLike, gt: GroundTruth) -> None:
    _check_gt(gt, str(path))
    np.savez(
        path,
        fps=np.float64(gt.fps),
        joint_names=np.array(gt.joint_names),
        joints_left_cam=np.asarray(gt.joints_left_cam, np.float64),
        arm_angles=np.asarray(gt.arm_angles, np.float64),
        shoulder_offsets=np.asarray(gt.shoulder_offsets, np.float64),
        hand_visible=np.asarray(gt.hand_visible, bool),
    )


def read_ground_truth(path: str | os.PathLike) -> GroundTruth:
    path = pathlib.Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"ground truth file not found: {path}")
    try:
        data = np.load(path, allow_pickle=False)
    except Exception as e:
        raise ValueError(f"{path}: not a readable .npz file ({type(e).__name__}: {e})") from None
    missing = [k for k in GT_KEYS if k not in data.files]
    if missing:
        raise ValueError(f"{path}: ground truth is missing keys {missing}")
    try:
        gt = GroundTruth(
            fps=float(data["fps"]),
            joint_names=tuple(str(s) for s in np.atleast_1d(data["joint_names"])),
            joints_left_cam=np.asarray(data["joints_left_cam"], dtype=np.float64),
            arm_angles=np.asarray(data["arm_angles"], dtype=np.float64),
            shoulder_offsets=np.asarray(data["shoulder_offsets"], dtype=np.float64),
            hand_visible=np.asarray(data["hand_visible"]).astype(bool),
        )
    except Exception as e:  # object arrays, text where numbers belong, a damaged zip member, ...
        raise ValueError(
            f"{path}: ground truth has an unreadable field or one of the wrong type or shape "
            f"({type(e).__name__}: {e})"
        ) from None
    return _check_gt(gt, str(path))


def _read_fps(calib: pathlib.Path) -> float | None:
    """The optional ``fps`` field of a recording's calib.yaml (None when absent)."""
    fs = cv2.FileStorage(str(calib), cv2.FILE_STORAGE_READ)
    try:
        node = fs.getNode("fps")
        if node.empty() or node.isNone():
            return None
        fps = node.real() if (node.isReal() or node.isInt()) else None
    finally:
        fs.release()
    if fps is None or not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"{calib}: field 'fps' must be a positive number (frames per second)")
    return float(fps)


def _check_image(img: np.ndarray, size: tuple[int, int], what: str) -> np.ndarray:
    img = np.asarray(img)
    w, h = size
    if img.dtype != np.uint8:
        raise ValueError(f"{what}: images must be uint8, got {img.dtype}")
    if img.shape != (h, w, 3):
        raise ValueError(f"{what}: image must have shape ({h}, {w}, 3) (RGB), got {img.shape}")
    return img


# ----------------------------------------------------------------------------- writing

CALIB_NAME = "calib.yaml"
FRAME_FOLDERS = ("left", "right")
RECORDING_FILES = (CALIB_NAME, "left.mp4", "right.mp4", "gt.npz", "scene.json")
"""The files of a recording besides the frame folders: what ``force`` may replace, nothing else."""


def check_output_folder(out: str | os.PathLike, force: bool) -> None:
    """Refuse an output folder :class:`RecordingWriter` must not write: a path that is not a
    folder, a non-empty folder without ``force``, and with ``force`` a folder whose recording
    items hold something the writer would have to delete but did not write (see
    :func:`_check_replaceable`). Nothing is written; callers check before costly work."""
    out = pathlib.Path(out)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"output path exists and is not a folder: {out}")
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise FileExistsError(f"output folder exists and is not empty: {out} (use --force to write into it)")
        _check_replaceable(out)


def _check_replaceable(out: pathlib.Path) -> None:
    """``force`` replaces only a recording's own items; anything else inside them is the user's,
    so it stops the writer instead of being deleted."""
    for side in FRAME_FOLDERS:
        folder = out / side
        if folder.is_symlink() or (folder.exists() and not folder.is_dir()):
            raise FileExistsError(f"{folder} is not a recording's frame folder; --force will not replace it")
        for p in sorted(folder.iterdir()) if folder.is_dir() else ():
            if p.is_symlink() or not p.is_file() or not _PNG.match(p.name):
                raise FileExistsError(f"{p} is not a frame PNG of a recording; --force replaces only a "
                                      "recording's own files: move it out of the folder first")  # fmt: skip
    for name in RECORDING_FILES:
        p = out / name
        if p.exists() and not p.is_file():
            raise FileExistsError(f"{p} is not a recording's file; --force will not replace it")


def _remove_recording(out: pathlib.Path) -> None:
    """Delete the recording items of ``out`` (and nothing else); calib.yaml goes first, so an
    interruption midway leaves a folder that :func:`open_recording` refuses."""
    _check_replaceable(out)  # again: the user may have put a file there while we rendered
    for name in RECORDING_FILES:
        (out / name).unlink(missing_ok=True)
    for side in FRAME_FOLDERS:
        folder = out / side
        if folder.is_dir():
            for p in folder.iterdir():
                p.unlink()
            folder.rmdir()


def _publish(work: pathlib.Path, out: pathlib.Path) -> None:
    """Move a finished recording from its temporary folder to ``out``.

    A new ``out`` is one atomic rename of the folder. Into an existing folder (empty, or with
    ``force``) the old recording's items are replaced one by one and calib.yaml comes last, so
    the folder reads as a recording only once it is complete; the user's other files stay.
    """
    if not out.exists():
        os.rename(work, out)
        return
    _remove_recording(out)
    names = sorted(p.name for p in work.iterdir() if p.name != CALIB_NAME) + [CALIB_NAME]
    for name in names:
        os.rename(work / name, out / name)
    work.rmdir()


class RecordingWriter:
    """Writes a stereo recording frame by frame (context manager).

    Everything is written into a hidden temporary folder beside ``out``
    (``.NAME.partial-XXXX``) that becomes ``out`` only in a successful :meth:`close` (the end
    of the ``with`` block without an exception): an interrupted writer never leaves a folder
    that :func:`open_recording` reads as a (shorter) recording. On an exception the temporary
    folder is removed; a killed process leaves only it. An existing non-empty ``out`` is refused
    unless ``force``; then its recording items (``left/`` ``right/`` frame PNGs,
    :data:`RECORDING_FILES`) are replaced at the close and any other file in it is kept.

    Example::

        with RecordingWriter(out, rig, fps=30) as w:
            for left, right in frames:
                w.add(left, right)
            w.set_ground_truth(gt)
    """

    def __init__(self, out: str | os.PathLike, rig: StereoRig, fps: float, *, video: bool = False,
                 force: bool = False):  # fmt: skip
        self.out = pathlib.Path(out)
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be positive, got {fps}")
        check_output_folder(self.out, force)
        self.rig, self.fps, self.video = rig, float(fps), video
        self.size = rig.left.image_size
        self.count = 0
        self._writers = None
        self.out.parent.mkdir(parents=True, exist_ok=True)
        # a sibling of out: same file system, so publishing is a rename, not a copy
        self._work: pathlib.Path | None = pathlib.Path(
            tempfile.mkdtemp(prefix=f".{self.out.name}.partial-", dir=self.out.parent)
        )
        try:
            self._start()
        except BaseException:
            self.abort()
            raise

    def _start(self) -> None:
        write_stereo_calibration(self._work / CALIB_NAME, self.rig, extra={"fps": self.fps})
        if self.video:
            fourcc = cv2.VideoWriter_fourcc(*"mp4v")
            self._writers = [cv2.VideoWriter(str(self._work / f"{s}.mp4"), fourcc, self.fps, self.size)
                             for s in FRAME_FOLDERS]  # fmt: skip
            if not all(w.isOpened() for w in self._writers):
                raise ValueError(f"{self.out}: OpenCV could not open an mp4 writer")
        else:
            for s in FRAME_FOLDERS:
                (self._work / s).mkdir()

    @property
    def _folder(self) -> pathlib.Path:
        if self._work is None:
            raise ValueError(f"{self.out}: the recording writer is closed")
        return self._work

    def add(self, left: np.ndarray, right: np.ndarray) -> None:
        imgs = [_check_image(left, self.size, "left"), _check_image(right, self.size, "right")]
        folder = self._folder
        for side, img, k in zip(FRAME_FOLDERS, imgs, range(2)):
            bgr = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
            if self._writers is not None:
                self._writers[k].write(bgr)
                continue
            path = folder / side / f"{self.count:06d}.png"
            if not cv2.imwrite(str(path), bgr):  # OpenCV reports a failed write only by its result
                raise OSError(f"{path}: OpenCV could not write the frame")
        self.count += 1

    def set_ground_truth(self, gt: GroundTruth) -> None:
        if gt.num_frames != self.count:
            raise ValueError(f"ground truth has {gt.num_frames} frames, the recording {self.count}")
        write_ground_truth(self._folder / "gt.npz", gt)

    def set_metadata(self, meta: dict) -> None:
        """Store a JSON-able description of how the recording was made as ``scene.json``
        (e.g. :meth:`jaxmocap.scene.Scene.metadata`); it is published with the frames."""
        (self._folder / "scene.json").write_text(json.dumps(meta, indent=2) + "\n")

    def close(self) -> None:
        """Finish the recording and move it to ``out``; a second call does nothing."""
        if self._work is None:
            return
        try:
            self._release()
            _publish(self._work, self.out)
        except BaseException:
            self.abort()
            raise
        self._work = None

    def abort(self) -> None:
        """Discard the recording: remove the writer's own temporary folder (never ``out``)."""
        if self._work is None:
            return
        self._release()
        shutil.rmtree(self._work, ignore_errors=True)
        self._work = None

    def _release(self) -> None:
        if self._writers is not None:
            for w in self._writers:
                w.release()
            self._writers = None

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False


class Recording:
    """A stereo recording folder opened for streaming.

    Attributes:
        path: the folder.
        rig: the stereo rig from ``calib.yaml``.
        fps: frame rate (from calib.yaml's ``fps``, the videos, or ground truth; default 30).
        num_frames: frames per camera.
        ground_truth: :class:`GroundTruth` or None.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = pathlib.Path(path)
        if not self.path.is_dir():
            raise FileNotFoundError(f"recording folder not found: {self.path}")
        calib = self.path / "calib.yaml"
        if not calib.is_file():
            raise FileNotFoundError(f"{self.path}: no calib.yaml in the recording folder")
        self.rig = read_stereo_calibration(calib)
        self.size = self.rig.left.image_size
        fps = _read_fps(calib)
        self._pngs = None
        if (self.path / "left").is_dir() or (self.path / "right").is_dir():
            self._pngs = [self._list_pngs(side) for side in ("left", "right")]
            counts = [len(p) for p in self._pngs]
            self.source = "png"
        elif (self.path / "left.mp4").is_file() or (self.path / "right.mp4").is_file():
            counts = []
            for side in ("left", "right"):
                f = self.path / f"{side}.mp4"
                if not f.is_file():
                    raise FileNotFoundError(f"{self.path}: {side}.mp4 is missing")
                cap = cv2.VideoCapture(str(f))
                if not cap.isOpened():
                    raise ValueError(f"{f}: OpenCV cannot open this video")
                counts.append(int(cap.get(cv2.CAP_PROP_FRAME_COUNT)))
                video_fps = float(cap.get(cv2.CAP_PROP_FPS))
                fps = fps or (video_fps if np.isfinite(video_fps) and video_fps > 0 else None)
                cap.release()
            self.source = "mp4"
        else:
            raise FileNotFoundError(f"{self.path}: no left/ and right/ image folders and no left.mp4/right.mp4")
        if counts[0] != counts[1]:
            raise ValueError(f"{self.path}: left has {counts[0]} frames but right has {counts[1]}")
        if counts[0] == 0:
            raise ValueError(f"{self.path}: the recording has no frames")
        self.num_frames = counts[0]
        gt_path = self.path / "gt.npz"
        self.ground_truth = read_ground_truth(gt_path) if gt_path.is_file() else None
        if self.ground_truth is not None and self.ground_truth.num_frames != self.num_frames:
            raise ValueError(
                f"{gt_path}: ground truth has {self.ground_truth.num_frames} frames, "
                f"the images {self.num_frames}"
            )
        self.fps = fps or (self.ground_truth.fps if self.ground_truth else 30.0)

    def _list_pngs(self, side: str) -> list[pathlib.Path]:
        d = self.path / side
        if not d.is_dir():
            raise FileNotFoundError(f"{self.path}: the {side}/ image folder is missing")
        files = [(int(m.group(1)), p) for p in d.iterdir() if (m := _PNG.match(p.name))]
        files.sort()
        return [p for _, p in files]

    def _read_png(self, p: pathlib.Path) -> np.ndarray:
        img = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f"{p}: cannot read this image")
        return _check_image(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), self.size, str(p))

    def iter_frames(self, start: int = 0, stop: int | None = None) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Yield (left, right) RGB uint8 images one frame at a time."""
        stop = self.num_frames if stop is None else min(stop, self.num_frames)
        if self._pngs is not None:
            for i in range(start, stop):
                yield self._read_png(self._pngs[0][i]), self._read_png(self._pngs[1][i])
            return
        caps = [cv2.VideoCapture(str(self.path / f"{s}.mp4")) for s in ("left", "right")]
        try:
            for c in caps:
                c.set(cv2.CAP_PROP_POS_FRAMES, start)
            for i in range(start, stop):
                pair = []
                for side, c in zip(("left", "right"), caps):
                    ok, img = c.read()
                    if not ok:
                        raise ValueError(f"{self.path / (side + '.mp4')}: could not decode frame {i}")
                    pair.append(_check_image(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), self.size, f"{side}.mp4 frame {i}"))
                yield pair[0], pair[1]
        finally:
            for c in caps:
                c.release()

    def iter_chunks(self, chunk: int = 32, start: int = 0, stop: int | None = None):
        """Yield (first_frame_index, left (n, H, W, 3), right (n, H, W, 3)) chunks of at most ``chunk``."""
        if chunk < 1:
            raise ValueError(f"chunk must be >= 1, got {chunk}")
        lefts, rights, first = [], [], start
        for i, (l_img, r_img) in enumerate(self.iter_frames(start, stop), start=start):
            lefts.append(l_img)
            rights.append(r_img)
            if len(lefts) == chunk:
                yield first, np.stack(lefts), np.stack(rights)
                lefts, rights, first = [], [], i + 1
        if lefts:
            yield first, np.stack(lefts), np.stack(rights)

    def read_all(self) -> tuple[np.ndarray, np.ndarray]:
        """All frames as (T, H, W, 3) arrays; for short recordings only."""
        ls, rs = zip(*self.iter_frames())
        return np.stack(ls), np.stack(rs)


def open_recording(path: str | os.PathLike) -> Recording:
    """Open a stereo recording folder (see the module docstring for the layout)."""
    return Recording(path)
