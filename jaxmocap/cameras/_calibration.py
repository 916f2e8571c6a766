"""Stereo calibration files in OpenCV FileStorage (YAML) form, read and written by cv2.FileStorage.

Fields (the ones ``cv2.stereoCalibrate`` produces, other fields are ignored on reading):

- ``image_width``, ``image_height``: positive integers (pixels), shared by both cameras;
- ``K1``, ``K2``: 3x3 camera matrices ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``;
- ``D1``, ``D2``: distortion coefficients, 1xN or Nx1 (or a plain sequence), N in {0, 4, 5, 8};
- ``R``: 3x3 rotation left -> right; ``T``: 3x1 translation left -> right in **metres**, i.e.
  ``x_right = R x_left + T`` (``stereoCalibrate``'s convention).
"""

import os
import pathlib

import cv2
import numpy as np

from ._pinhole import SUPPORTED_NUM_DISTORTION
from ._stereo import StereoRig, stereo_extrinsics


CALIBRATION_FIELDS = ("image_width", "image_height", "K1", "D1", "K2", "D2", "R", "T")
"""Fields a stereo calibration file must hold."""

_SUFFIXES = (".yaml", ".yml", ".xml", ".json")
_MAX_PLAUSIBLE_BASELINE_M = 10.0


def _open_for_reading(path: pathlib.Path) -> cv2.FileStorage:
    if not path.exists():
        raise FileNotFoundError(f"calibration file not found: {path}")
    if not path.is_file():
        raise ValueError(f"calibration path is not a file: {path}")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as err:
        cause = err.__cause__ if err.__cause__ is not None else err
        raise ValueError(
            f"{path}: not a readable OpenCV FileStorage file ({str(cause).strip()[:300]})"
        ) from err
    if not fs.isOpened():
        raise ValueError(f"{path}: cv2.FileStorage could not open the file")
    return fs


def _node(fs: cv2.FileStorage, path: pathlib.Path, name: str):
    if not fs.root().isMap():  # e.g. a YAML file holding a bare scalar or list (getNode asserts then)
        raise ValueError(
            f"{path}: not a stereo calibration: the top level must be a mapping of "
            f"{', '.join(CALIBRATION_FIELDS)}"
        )
    node = fs.getNode(name)
    if node.empty() or node.isNone():
        raise ValueError(
            f"{path}: missing field '{name}' "
            f"(a stereo calibration needs {', '.join(CALIBRATION_FIELDS)})"
        )
    return node


def _read_int(fs: cv2.FileStorage, path: pathlib.Path, name: str) -> int:
    node = _node(fs, path, name)
    if not (node.isInt() or node.isReal()):
        raise ValueError(f"{path}: field '{name}' must be a positive integer (pixels)")
    value = node.real()
    if not np.isfinite(value) or value != int(value) or value <= 0:
        raise ValueError(f"{path}: field '{name}' must be a positive integer (pixels); got {value}")
    return int(value)


def _read_matrix(fs: cv2.FileStorage, path: pathlib.Path, name: str) -> np.ndarray:
    node = _node(fs, path, name)
    if node.isMap():
        try:
            m = node.mat()
        except cv2.error as err:  # a damaged !!opencv-matrix (missing dt, rows or data)
            raise ValueError(
                f"{path}: field '{name}' is not a valid OpenCV matrix (!!opencv-matrix with rows, "
                f"cols, dt and data): {str(err).strip().splitlines()[-1][:200]}"
            ) from None
        if m is None:
            raise ValueError(f"{path}: field '{name}' is not an OpenCV matrix (!!opencv-matrix)")
        m = np.asarray(m, dtype=np.float64)
        if m.ndim == 1:
            m = m[:, None]
    elif node.isSeq():
        items = [node.at(i) for i in range(node.size())]
        if not all(it.isInt() or it.isReal() for it in items):
            raise ValueError(f"{path}: field '{name}' must be a matrix or a sequence of numbers")
        m = np.array([it.real() for it in items], dtype=np.float64)[None, :]
    else:
        raise ValueError(f"{path}: field '{name}' must be a matrix; got a scalar or string")
    if m.ndim != 2:
        raise ValueError(f"{path}: field '{name}' must be a 2-D matrix; got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{path}: field '{name}' holds non-finite values: {m.tolist()}")
    return m


def _check_K(path, name: str, K: np.ndarray) -> np.ndarray:
    if K.shape != (3, 3):
        raise ValueError(f"{path}: field '{name}' must be a 3x3 camera matrix; got shape {K.shape}")
    if K[0, 1] != 0.0 or K[1, 0] != 0.0 or not np.array_equal(K[2], [0.0, 0.0, 1.0]):
        raise ValueError(
            f"{path}: field '{name}' must have the form [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]; "
            f"got {K.tolist()}"
        )
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise ValueError(
            f"{path}: field '{name}' must have positive focal lengths; got {K.tolist()}"
        )
    return K


def _check_D(path, name: str, D: np.ndarray) -> np.ndarray:
    if D.size > 0 and 1 not in D.shape:
        raise ValueError(f"{path}: field '{name}' must be a 1xN or Nx1 vector; got shape {D.shape}")
    d = D.reshape(-1)
    if d.size not in SUPPORTED_NUM_DISTORTION:
        raise ValueError(
            f"{path}: field '{name}' must hold 4, 5 or 8 distortion coefficients "
            f"(k1, k2, p1, p2[, k3[, k4, k5, k6]]) or none; got {d.size} (shape {D.shape})"
        )
    return d


def _check_R(path, name: str, R: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    if R.shape != (3, 3):
        raise ValueError(
            f"{path}: field '{name}' must be a 3x3 rotation matrix; got shape {R.shape}"
        )
    err = np.max(np.abs(R.T @ R - np.eye(3)))
    if err > tol or np.linalg.det(R) <= 0:
        raise ValueError(
            f"{path}: field '{name}' is not a rotation matrix (|R^T R - I| = {err:.3g}, "
            f"det = {np.linalg.det(R):.6g})"
        )
    return R


def _check_T(path, name: str, T: np.ndarray) -> np.ndarray:
    if T.shape not in ((3, 1), (1, 3)):
        raise ValueError(f"{path}: field '{name}' must be a 3x1 translation; got shape {T.shape}")
    return T.reshape(3)


def read_stereo_calibration(path: str | os.PathLike, *, t_scale: float = 1.0) -> StereoRig:
    """Read an OpenCV FileStorage stereo calibration into a :class:`StereoRig`.

    Args:
        path: a ``.yaml``/``.yml`` (or ``.xml``/``.json``) FileStorage file with ``image_width``,
            ``image_height``, ``K1``, ``D1``, ``K2``, ``D2``, ``R``, ``T``.
        t_scale: factor applied to ``T`` to get metres (``0.001`` for a file in millimetres).

    Returns:
        The rig with the left camera at the identity pose (world = left camera frame).

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: unreadable file, missing field, wrong matrix shape or form, non-finite values,
            ``R`` not a rotation, or a baseline over 10 m (a sign of a file in millimetres).
    """
    path = pathlib.Path(path)
    fs = _open_for_reading(path)
    try:
        width = _read_int(fs, path, "image_width")
        height = _read_int(fs, path, "image_height")
        K1 = _check_K(path, "K1", _read_matrix(fs, path, "K1"))
        D1 = _check_D(path, "D1", _read_matrix(fs, path, "D1"))
        K2 = _check_K(path, "K2", _read_matrix(fs, path, "K2"))
        D2 = _check_D(path, "D2", _read_matrix(fs, path, "D2"))
        R = _check_R(path, "R", _read_matrix(fs, path, "R"))
        T = _check_T(path, "T", _read_matrix(fs, path, "T")) * float(t_scale)
    finally:
        fs.release()
    if np.linalg.norm(T) > _MAX_PLAUSIBLE_BASELINE_M:
        raise ValueError(
            f"{path}: field 'T' has norm {np.linalg.norm(T):.6g} m; calibration files are read in "
            "metres and this looks like millimetres (pass t_scale=0.001)"
        )
    return StereoRig.from_extrinsics(K1, D1, K2, D2, R, T, width=width, height=height)


def _distortion_row(d) -> np.ndarray:
    d = np.asarray(d, dtype=np.float64).reshape(1, -1)
    return np.zeros((1, 5)) if d.size == 0 else d


def write_stereo_calibration(
    path: str | os.PathLike, rig: StereoRig, *, overwrite: bool = False,
    extra: dict[str, float | int | str] | None = None,
) -> pathlib.Path:
    """Write a rig as an OpenCV FileStorage stereo calibration (readable by ``cv2.FileStorage``).

    Only the relative pose ``(R, T)`` of the pair is stored (:func:`stereo_extrinsics`); a rig
    placed in some world frame reads back with the left camera at the identity. ``D1``/``D2`` are
    written as 1xN rows, ``T`` as a 3x1 column in metres. The file is written next to its
    destination first and then moved into place.

    Args:
        path: destination, ending in ``.yaml`` or ``.yml`` (``.xml``/``.json`` also work).
        rig: the rig; both cameras must share the image size.
        overwrite: replace an existing file. Without it an existing file is never touched.
        extra: further scalar fields to store (e.g. ``{"fps": 30.0}`` for a recording); names
            must not clash with the calibration fields.

    Returns:
        The path written.

    Raises:
        FileExistsError: the file exists and ``overwrite`` is False.
        FileNotFoundError: the destination folder does not exist.
        ValueError: unsupported suffix, different image sizes, non-finite values.
    """
    path = pathlib.Path(path)
    if path.suffix.lower() not in _SUFFIXES:
        raise ValueError(f"{path}: calibration files must end in one of {list(_SUFFIXES)}")
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True to replace it")
    if path.exists() and not path.is_file():
        raise ValueError(f"{path} exists and is not a file")
    if not path.parent.is_dir():
        raise FileNotFoundError(f"folder for the calibration file does not exist: {path.parent}")
    if rig.left.image_size != rig.right.image_size:
        raise ValueError(
            f"both cameras must share one image size to be written to {path}; got "
            f"{rig.left.image_size} and {rig.right.image_size}"
        )
    extra = dict(extra or {})
    for key, value in extra.items():
        if key in CALIBRATION_FIELDS or not key.isidentifier():
            raise ValueError(f"{path}: extra field name {key!r} is reserved or not a valid name")
        if not isinstance(value, (int, float, str)) or (isinstance(value, float) and not np.isfinite(value)):
            raise ValueError(f"{path}: extra field {key!r} must be a finite number or a string, got {value!r}")
    R, T = stereo_extrinsics(rig)
    fields = {
        "K1": np.asarray(rig.left.K, dtype=np.float64),
        # an empty matrix is not readable back through FileStorage: no distortion is 5 zeros
        "D1": _distortion_row(rig.left.distortion),
        "K2": np.asarray(rig.right.K, dtype=np.float64),
        "D2": _distortion_row(rig.right.distortion),
        "R": np.asarray(R, dtype=np.float64),
        "T": np.asarray(T, dtype=np.float64).reshape(3, 1),
    }
    for name, value in fields.items():
        if not np.all(np.isfinite(value)):
            raise ValueError(f"refusing to write {path}: field '{name}' holds non-finite values")

    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")
    fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
    if not fs.isOpened():
        raise ValueError(f"cv2.FileStorage could not open {tmp} for writing")
    try:
        fs.write("image_width", int(rig.left.width))
        fs.write("image_height", int(rig.left.height))
        for name in ("K1", "D1", "K2", "D2", "R", "T"):
            fs.write(name, fields[name])
        for key, value in extra.items():
            fs.write(key, value)
    finally:
        fs.release()
    try:
        if overwrite:
            os.replace(tmp, path)
        else:
            # a hard link fails if the destination appeared meanwhile: never clobber a user file
            try:
                os.link(tmp, path)
            except FileExistsError:
                raise FileExistsError(f"{path} exists; pass overwrite=True to replace it") from None
            except OSError:  # file system without hard links
                if path.exists():
                    raise FileExistsError(
                        f"{path} exists; pass overwrite=True to replace it"
                    ) from None
                os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path
