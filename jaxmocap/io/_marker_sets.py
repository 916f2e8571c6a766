"""Marker-set mappings: how to get the tracker's 7 points from a file's joints or markers.

The tracker's points (Azad et al. 2008: head and hands are measured, shoulders carry an offset from
the head, the elbow lies between) are, in this order (:data:`UPPER_BODY_POINTS`):

- ``head``: centre of the head;
- ``l_shoulder`` / ``r_shoulder``: the shoulder (gleno-humeral) joint, or the nearest landmark a
  marker set has (acromion, greater tubercle: each file says which);
- ``l_elbow`` / ``r_elbow``: elbow joint centre, the midpoint of the lateral and medial epicondyles;
- ``l_hand`` / ``r_hand``: centre of the hand (palm), midway between the wrist centre (midpoint of
  the radial and ulnar styloids) and the knuckles, about 5 cm distal of the wrist.

A mapping is a small JSON file (``jaxmocap/io/marker_sets/*.json``, one per shared data set)::

    {
      "name": "ue_adl_vicon_csv",
      "description": "...",
      "formats": ["vicon_csv"],
      "up_axis": "+z", "forward_axis": "+y",
      "static_trial": "{subject}_static.csv",
      "landmarks": {"RLEP": ["RUAR1", "RUAR2", "RUAR3", "RUAR4"]},
      "points": {
        "head": null,
        "r_elbow": {"mean": ["RLEP", "RMEP"]},
        "r_hand": {"mean": ["RSPR", "RSPU", "RFB"], "weights": [0.25, 0.25, 0.5]},
        "r_shoulder": "RGTH",
        "l_hand": {"joint": "Hand_L", "local_offset": [0.05, 0.0, 0.0]}
      }
    }

A point is a joint/marker name, a (weighted) mean of several, or a BVH joint plus an offset in
metres in that joint's frame (``local_offset``). ``null`` or a missing key: the data set lacks it.
``landmarks`` names anatomical landmarks seen only in a static trial and the cluster that carries
them (:func:`jaxmocap.io.carry_landmarks`); ``up_axis`` / ``forward_axis`` give the data set's frame
for :func:`jaxmocap.io.to_project_frame`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from importlib import resources
from types import MappingProxyType
from typing import NamedTuple

import numpy as np

from ._bvh import bvh_forward_kinematics
from ._motion import MotionRecording, axis_vector, resolve_name


UPPER_BODY_POINTS: tuple[str, ...] = (
    "head",
    "l_shoulder",
    "l_elbow",
    "l_hand",
    "r_shoulder",
    "r_elbow",
    "r_hand",
)
"""The tracker's 7 points, in the order of ``gt.npz``'s ``joint_names``."""

_TOP_KEYS = {
    "name",
    "description",
    "formats",
    "up_axis",
    "forward_axis",
    "static_trial",
    "landmarks",
    "points",
    "notes",
}
_POINT_KEYS = {"joint", "marker", "mean", "weights", "local_offset", "note"}


class PointSpec(NamedTuple):
    """How one tracker point is computed from named joints/markers."""

    names: tuple[str, ...]
    """The joints/markers used."""
    weights: tuple[float, ...]
    """Weights of the mean, summing to 1."""
    local_offset: tuple[float, float, float] | None = None
    """Offset in metres in the frame of the (single) BVH joint ``names[0]``, or None."""


class MarkerSet(NamedTuple):
    """A marker-set mapping, loaded by :func:`load_marker_set`."""

    name: str
    """Short name (the file stem for the built-in sets)."""
    points: Mapping[str, PointSpec | None]
    """One entry per :data:`UPPER_BODY_POINTS` name; None where the data set lacks the point."""
    landmarks: Mapping[str, tuple[str, ...]] = MappingProxyType({})
    """Landmark -> cluster markers carrying it from the static trial."""
    static_trial: str | None = None
    """File name of the static trial beside the recording; ``{subject}`` is replaced by the
    recording's Vicon subject name."""
    formats: tuple[str, ...] = ()
    """Recording formats the set is meant for (``"bvh"``, ``"c3d"``, ``"vicon_csv"``)."""
    up_axis: str | None = None
    """The data set's up direction, e.g. ``"+z"``."""
    forward_axis: str | None = None
    """The direction the subject faces in the data set, e.g. ``"+y"``."""
    description: str = ""
    """Free text: the data set and the anatomical choices."""
    source: str = ""
    """The file the set was loaded from."""


# ----------------------------------------------------------------------------- loading


def _marker_set_dir():
    return resources.files("jaxmocap.io").joinpath("marker_sets")


def list_marker_sets() -> tuple[str, ...]:
    """Names of the built-in marker sets (the shared data sets)."""
    return tuple(
        sorted(
            p.name[: -len(".json")] for p in _marker_set_dir().iterdir() if p.name.endswith(".json")
        )
    )


def _parse_point(where: str, key: str, spec) -> PointSpec | None:
    if spec is None:
        return None
    if isinstance(spec, str):
        return PointSpec(names=(spec,), weights=(1.0,))
    if not isinstance(spec, dict):
        raise ValueError(f"{where}: point {key!r} must be a name, an object or null, got {spec!r}")
    unknown = set(spec) - _POINT_KEYS
    if unknown:
        raise ValueError(
            f"{where}: point {key!r} has unknown keys {sorted(unknown)}; "
            f"allowed: {sorted(_POINT_KEYS)}"
        )
    single = [spec[k] for k in ("joint", "marker") if k in spec]
    if ("mean" in spec) + len(single) != 1:
        raise ValueError(f"{where}: point {key!r} needs exactly one of 'joint', 'marker' or 'mean'")
    if single:
        names = (single[0],)
        if "weights" in spec:
            raise ValueError(f"{where}: point {key!r}: 'weights' only goes with 'mean'")
        weights = (1.0,)
    else:
        names = spec["mean"]
        if not isinstance(names, list) or not names:
            raise ValueError(f"{where}: point {key!r}: 'mean' must be a non-empty list of names")
        names = tuple(names)
        raw = spec.get("weights", [1.0] * len(names))
        if (
            not isinstance(raw, list)
            or len(raw) != len(names)
            or not all(isinstance(w, (int, float)) and w > 0 for w in raw)
        ):
            raise ValueError(
                f"{where}: point {key!r}: 'weights' must be {len(names)} positive numbers"
            )
        weights = tuple(float(w) / float(sum(raw)) for w in raw)
    if not all(isinstance(n, str) and n for n in names):
        raise ValueError(f"{where}: point {key!r}: names must be non-empty strings")
    offset = spec.get("local_offset")
    if offset is not None:
        if len(names) != 1:
            raise ValueError(f"{where}: point {key!r}: 'local_offset' needs a single 'joint'")
        if not (
            isinstance(offset, list)
            and len(offset) == 3
            and all(isinstance(v, (int, float)) for v in offset)
        ):
            raise ValueError(f"{where}: point {key!r}: 'local_offset' must be 3 numbers (metres)")
        offset = tuple(float(v) for v in offset)
    return PointSpec(names=names, weights=weights, local_offset=offset)


def marker_set_from_dict(data: Mapping, *, source: str = "") -> MarkerSet:
    """Build and validate a :class:`MarkerSet` from its JSON object.

    Args:
        data: the parsed JSON (see the module docstring for the layout).
        source: where it came from, for error messages.

    Returns:
        The marker set.
    """
    where = source or "marker set"
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: a marker set is a JSON object, got {type(data).__name__}")
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise ValueError(f"{where}: unknown keys {sorted(unknown)}; allowed: {sorted(_TOP_KEYS)}")
    points_raw = data.get("points")
    if not isinstance(points_raw, Mapping) or not points_raw:
        raise ValueError(f"{where}: 'points' must be an object naming at least one point")
    bad = set(points_raw) - set(UPPER_BODY_POINTS)
    if bad:
        raise ValueError(
            f"{where}: unknown point names {sorted(bad)}; the points are "
            f"{', '.join(UPPER_BODY_POINTS)}"
        )
    points = {k: _parse_point(where, k, points_raw.get(k)) for k in UPPER_BODY_POINTS}
    if all(p is None for p in points.values()):
        raise ValueError(f"{where}: every point is null")
    landmarks_raw = data.get("landmarks", {}) or {}
    if not isinstance(landmarks_raw, Mapping):
        raise ValueError(f"{where}: 'landmarks' must be an object landmark -> cluster markers")
    landmarks = {}
    for lm, cluster in landmarks_raw.items():
        if not (
            isinstance(cluster, list)
            and len(cluster) >= 3
            and all(isinstance(c, str) for c in cluster)
        ):
            raise ValueError(f"{where}: landmark {lm!r} needs a list of at least 3 cluster markers")
        landmarks[lm] = tuple(cluster)
    for axis_key in ("up_axis", "forward_axis"):
        if data.get(axis_key) is not None:
            try:
                axis_vector(data[axis_key])
            except ValueError as e:
                raise ValueError(f"{where}: {axis_key}: {e}") from None
    formats = data.get("formats", [])
    if not isinstance(formats, list) or not all(isinstance(f, str) for f in formats):
        raise ValueError(f"{where}: 'formats' must be a list of strings")
    static_trial = data.get("static_trial")
    if static_trial is not None and not isinstance(static_trial, str):
        raise ValueError(f"{where}: 'static_trial' must be a file name")
    name = data.get("name") or os.path.splitext(os.path.basename(source))[0] or "marker_set"
    return MarkerSet(
        name=str(name),
        points=MappingProxyType(points),
        landmarks=MappingProxyType(landmarks),
        static_trial=static_trial,
        formats=tuple(formats),
        up_axis=data.get("up_axis"),
        forward_axis=data.get("forward_axis"),
        description=str(data.get("description", "")),
        source=source,
    )


def load_marker_set(name_or_path: str | os.PathLike) -> MarkerSet:
    """Load a marker-set mapping: a built-in name (:func:`list_marker_sets`) or a JSON file path.

    Args:
        name_or_path: e.g. ``"bandai_bvh"`` or ``"my_lab.json"``.

    Returns:
        The validated :class:`MarkerSet`.
    """
    text_name = os.fspath(name_or_path)
    if os.path.exists(text_name):
        source, opener = text_name, lambda: open(text_name, encoding="utf-8")
    elif text_name in list_marker_sets():
        res = _marker_set_dir().joinpath(f"{text_name}.json")
        source, opener = (
            f"jaxmocap/io/marker_sets/{text_name}.json",
            lambda: res.open(encoding="utf-8"),
        )
    elif text_name.endswith(".json") or os.sep in text_name:
        raise FileNotFoundError(f"marker set file not found: {text_name}")
    else:
        raise ValueError(
            f"unknown marker set {text_name!r}; built-in sets: {', '.join(list_marker_sets())} "
            "(or give the path of a JSON file)"
        )
    if os.path.isdir(text_name):
        raise ValueError(f"{text_name} is a directory, not a marker set JSON file")
    with opener() as f:
        try:
            data = json.load(f)
        except json.JSONDecodeError as e:
            raise ValueError(f"{source}: not valid JSON: {e}") from None
        except UnicodeDecodeError as e:
            raise ValueError(f"{source}: not a UTF-8 text file ({e})") from None
    return marker_set_from_dict(data, source=source)


# ----------------------------------------------------------------------------- use


def _required_names(marker_set: MarkerSet) -> set[str]:
    names = {n for p in marker_set.points.values() if p is not None for n in p.names}
    return names - set(marker_set.landmarks) | {
        m for cluster in marker_set.landmarks.values() for m in cluster
    }


def find_marker_set(recording: MotionRecording) -> MarkerSet:
    """The built-in marker set that fits a recording (its format, and all names it uses).

    Args:
        recording: a recording read by :func:`jaxmocap.io.read_motion`.

    Returns:
        The first built-in :class:`MarkerSet` whose names all resolve in the recording.
    """
    tried = []
    for name in list_marker_sets():
        ms = load_marker_set(name)
        if ms.formats and recording.format not in ms.formats:
            continue
        try:
            missing = [n for n in _required_names(ms) if resolve_name(recording.names, n) is None]
        except ValueError:
            missing = ["(ambiguous names)"]
        if not missing:
            return ms
        tried.append(f"{name} (lacks {', '.join(sorted(missing)[:4])})")
    raise ValueError(
        f"no built-in marker set fits {recording.source or 'the recording'} "
        f"(format {recording.format!r}); tried: {'; '.join(tried) or 'none'}. Write a mapping "
        "file and pass it to extract_upper_body"
    )


def _static_for(recording: MotionRecording, marker_set: MarkerSet, static) -> MotionRecording:
    from ._read import read_motion

    if isinstance(static, MotionRecording):
        return static
    if static is not None:
        return read_motion(static)
    if marker_set.static_trial is None:
        raise ValueError(
            f"marker set {marker_set.name!r}: landmarks {', '.join(marker_set.landmarks)} are "
            f"not in {recording.source or 'the recording'}; pass the static trial (static=...)"
        )
    subjects = recording.metadata.get("subjects", ())
    if "{subject}" in marker_set.static_trial and len(subjects) != 1:
        raise ValueError(
            f"{recording.source}: cannot name the static trial {marker_set.static_trial!r} "
            f"without exactly one subject (found {list(subjects)}); pass static=..."
        )
    file_name = marker_set.static_trial.format(subject=subjects[0] if subjects else "")
    path = os.path.join(os.path.dirname(recording.source), file_name)
    if not os.path.exists(path):
        raise FileNotFoundError(
            f"static trial {path} (from marker set {marker_set.name!r}) not found; the landmarks "
            f"{', '.join(marker_set.landmarks)} need it. Pass static=..."
        )
    return read_motion(path)


def extract_upper_body(
    recording: MotionRecording,
    marker_set: MarkerSet | str | os.PathLike | None = None,
    *,
    static: MotionRecording | str | os.PathLike | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The tracker's 7 points per frame from a recording, by a marker-set mapping.

    Landmarks of the set that the recording lacks (or never sees) are carried from the static
    trial first (:func:`jaxmocap.io.carry_landmarks`).

    Args:
        recording: from :func:`jaxmocap.io.read_motion`.
        marker_set: a :class:`MarkerSet`, a built-in name, a JSON path, or None to pick the
            built-in set that fits (:func:`find_marker_set`).
        static: the static trial (a recording or a path) when landmarks must be carried; by
            default the set's ``static_trial`` beside the recording.

    Returns:
        (points [T, 7, 3] float64 in metres in the recording's frame, in :data:`UPPER_BODY_POINTS`
        order, NaN where a point is absent or a marker is missing; present [7] bool, False for the
        points the marker set lacks).
    """
    if marker_set is None:
        marker_set = find_marker_set(recording)
    elif not isinstance(marker_set, MarkerSet):
        marker_set = load_marker_set(marker_set)
    where = f"marker set {marker_set.name!r}"
    source = recording.source or "the recording"

    unknown = sorted(
        n for n in _required_names(marker_set) if resolve_name(recording.names, n) is None
    )
    if unknown:
        raise ValueError(
            f"{where}: unknown joint/marker name(s) {', '.join(unknown)} for {source}; its names "
            f"are: {', '.join(recording.names)}"
        )
    to_carry = {}
    for lm, cluster in marker_set.landmarks.items():
        k = resolve_name(recording.names, lm)
        if k is None or not np.isfinite(recording.positions[:, k]).any():
            to_carry[lm] = cluster
    if to_carry:
        from ._rigid import carry_landmarks

        recording = carry_landmarks(_static_for(recording, marker_set, static), recording, to_carry)

    needs_rotation = any(
        p is not None and p.local_offset is not None for p in marker_set.points.values()
    )
    global_rot = None
    if needs_rotation:
        if recording.rotations is None or recording.skeleton is None:
            raise ValueError(
                f"{where}: 'local_offset' needs joint rotations, which {source} "
                f"({recording.format or 'marker data'}) does not have"
            )
        global_rot, _ = bvh_forward_kinematics(
            recording.skeleton.parents, recording.rotations, recording.translations
        )

    num_frames = recording.num_frames
    points = np.full((num_frames, len(UPPER_BODY_POINTS), 3), np.nan)
    present = np.zeros(len(UPPER_BODY_POINTS), dtype=bool)
    for j, key in enumerate(UPPER_BODY_POINTS):
        spec = marker_set.points.get(key)
        if spec is None:
            continue
        missing = [n for n in spec.names if resolve_name(recording.names, n) is None]
        if missing:
            raise ValueError(
                f"{where}: point {key!r} uses unknown name(s) {', '.join(missing)} for {source}"
            )
        idx = [resolve_name(recording.names, n) for n in spec.names]
        value = np.einsum("tkc,k->tc", recording.positions[:, idx], np.asarray(spec.weights))
        if spec.local_offset is not None:
            value = value + np.einsum("tij,j->ti", global_rot[:, idx[0]], spec.local_offset)
        points[:, j] = value
        present[j] = True
    return points, present
