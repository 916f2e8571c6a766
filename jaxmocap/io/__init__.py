"""Motion-capture file I/O: BVH, C3D and Vicon Nexus CSV readers and marker-set mappings.

Every reader returns a :class:`MotionRecording` (positions [T, K, 3] in metres, NaN where a marker
is missing, in the file's own frame; rotations and skeleton for BVH). Frames per reader:

- BVH: +y up, subject facing +z (the convention; true of the Bandai and CMU files);
- C3D, Vicon CSV: the lab frame, +z up; the facing direction depends on the lab and is given by
  the data set's marker set.

:func:`to_project_frame` rotates a recording into the project's body frame (+x the subject's right,
+y forward, +z up; the MMM model frame of DESIGN.md). :func:`extract_upper_body` gives the tracker's
7 points (:data:`UPPER_BODY_POINTS`) through a marker-set mapping (:func:`load_marker_set`).
"""

from ._bvh import (
    bvh_forward_kinematics as bvh_forward_kinematics,
    guess_length_unit as guess_length_unit,
    read_bvh as read_bvh,
)
from ._c3d import read_c3d as read_c3d
from ._marker_sets import (
    UPPER_BODY_POINTS as UPPER_BODY_POINTS,
    MarkerSet as MarkerSet,
    PointSpec as PointSpec,
    extract_upper_body as extract_upper_body,
    find_marker_set as find_marker_set,
    list_marker_sets as list_marker_sets,
    load_marker_set as load_marker_set,
    marker_set_from_dict as marker_set_from_dict,
)
from ._motion import (
    LENGTH_UNITS as LENGTH_UNITS,
    BvhSkeleton as BvhSkeleton,
    MotionRecording as MotionRecording,
    axis_vector as axis_vector,
    length_scale as length_scale,
    project_frame_rotation as project_frame_rotation,
    resolve_name as resolve_name,
    to_project_frame as to_project_frame,
)
from ._read import READERS as READERS, read_motion as read_motion
from ._rigid import carry_landmarks as carry_landmarks, rigid_fit as rigid_fit
from ._vicon_csv import read_vicon_csv as read_vicon_csv
