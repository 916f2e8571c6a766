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

from ._bvh import bvh_forward_kinematics as bvh_forward_kinematics
from ._bvh import guess_length_unit as guess_length_unit
from ._bvh import read_bvh as read_bvh
from ._c3d import read_c3d as read_c3d
from ._marker_sets import UPPER_BODY_POINTS as UPPER_BODY_POINTS
from ._marker_sets import MarkerSet as MarkerSet
from ._marker_sets import PointSpec as PointSpec
from ._marker_sets import extract_upper_body as extract_upper_body
from ._marker_sets import find_marker_set as find_marker_set
from ._marker_sets import list_marker_sets as list_marker_sets
from ._marker_sets import load_marker_set as load_marker_set
from ._marker_sets import marker_set_from_dict as marker_set_from_dict
from ._motion import LENGTH_UNITS as LENGTH_UNITS
from ._motion import BvhSkeleton as BvhSkeleton
from ._motion import MotionRecording as MotionRecording
from ._motion import axis_vector as axis_vector
from ._motion import length_scale as length_scale
from ._motion import project_frame_rotation as project_frame_rotation
from ._motion import resolve_name as resolve_name
from ._motion import to_project_frame as to_project_frame
from ._read import READERS as READERS
from ._read import read_motion as read_motion
from ._rigid import carry_landmarks as carry_landmarks
from ._rigid import rigid_fit as rigid_fit
from ._vicon_csv import read_vicon_csv as read_vicon_csv
