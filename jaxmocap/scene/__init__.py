"""Synthetic stereo scenes with ground truth: built-in motions, the generator's body, rendering.

The generator renders a person performing a motion (a mocap file or a built-in) as seen by a
head-mounted stereo rig, with a body that is deliberately not the tracker's model (round cones,
ellipsoids, an elliptic-cylinder torso; mismatch levels ``none``, ``mild``, ``strong``), a cluttered
room, changing illumination, optical blur and sensor noise, and writes the ground truth of its own
body. ``jaxmocap render`` is the command (:func:`add_render_parser`, :func:`run_render`).
"""

from ._background import Room as Room
from ._background import make_room as make_room
from ._background import render_room as render_room
from ._body import LENGTH_KEYS as LENGTH_KEYS
from ._body import MATERIALS as MATERIALS
from ._body import MISMATCH_LEVELS as MISMATCH_LEVELS
from ._body import PART as PART
from ._body import PART_MATERIAL as PART_MATERIAL
from ._body import PARTS as PARTS
from ._body import RADIUS_KEYS as RADIUS_KEYS
from ._body import BodyPoses as BodyPoses
from ._body import BodyShape as BodyShape
from ._body import MismatchSpec as MismatchSpec
from ._body import body_shape as body_shape
from ._body import pose_body as pose_body
from ._body import shoulder_centres as shoulder_centres
from ._body import torso_yaw as torso_yaw
from ._command import add_render_parser as add_render_parser
from ._command import run_render as run_render
from ._generate import FrameLayers as FrameLayers
from ._generate import RenderSummary as RenderSummary
from ._generate import Scene as Scene
from ._generate import SceneConfig as SceneConfig
from ._generate import arm_directions_from_points as arm_directions_from_points
from ._generate import make_scene as make_scene
from ._generate import motion_points as motion_points
from ._generate import render_recording as render_recording
from ._motions import ANGLE_RANGES_DEG as ANGLE_RANGES_DEG
from ._motions import BUILTIN_DESCRIPTIONS as BUILTIN_DESCRIPTIONS
from ._motions import BUILTIN_MOTIONS as BUILTIN_MOTIONS
from ._motions import BUILTIN_POINT_NAMES as BUILTIN_POINT_NAMES
from ._motions import arm_angles_from_directions as arm_angles_from_directions
from ._motions import arm_directions as arm_directions
from ._motions import builtin_arm_angles as builtin_arm_angles
from ._motions import builtin_marker_set as builtin_marker_set
from ._motions import builtin_motion as builtin_motion
from ._motions import builtin_period as builtin_period
from ._motions import minimum_jerk as minimum_jerk
from ._raster import round_cone_hit as round_cone_hit
from ._raster import quadric_hit as quadric_hit
from ._raster import sphere_hit as sphere_hit
from ._raster import pixel_rays as pixel_rays
