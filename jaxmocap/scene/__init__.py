"""Synthetic stereo scenes with ground truth: built-in motions, the generator's body, rendering.

The generator renders a person performing a motion (a mocap file or a built-in) as seen by a
head-mounted stereo rig, with a body that is deliberately not the tracker's model (round cones,
ellipsoids, an elliptic-cylinder torso; mismatch levels ``none``, ``mild``, ``strong``), a cluttered
room, changing illumination, optical blur and sensor noise, and writes the ground truth of its own
body; faults (:class:`Fault`: a hidden hand, the person out of view, black or saturated
frames, a lighting step) can be injected into frame ranges. ``jaxmocap render`` is the command
(:func:`add_render_parser`, :func:`run_render`).
"""

from ._background import Room as Room, make_room as make_room, render_room as render_room
from ._body import (
    LENGTH_KEYS as LENGTH_KEYS,
    MATERIALS as MATERIALS,
    MISMATCH_LEVELS as MISMATCH_LEVELS,
    PART as PART,
    PART_MATERIAL as PART_MATERIAL,
    PARTS as PARTS,
    RADIUS_KEYS as RADIUS_KEYS,
    BodyPoses as BodyPoses,
    BodyShape as BodyShape,
    MismatchSpec as MismatchSpec,
    body_shape as body_shape,
    pose_body as pose_body,
    shoulder_centres as shoulder_centres,
    torso_yaw as torso_yaw,
)
from ._command import add_render_parser as add_render_parser, run_render as run_render
from ._faults import (
    FAULT_KINDS as FAULT_KINDS,
    Fault as Fault,
    check_faults as check_faults,
    parse_fault as parse_fault,
)
from ._generate import (
    FrameLayers as FrameLayers,
    RenderSummary as RenderSummary,
    Scene as Scene,
    SceneConfig as SceneConfig,
    arm_directions_from_points as arm_directions_from_points,
    make_scene as make_scene,
    motion_points as motion_points,
    render_recording as render_recording,
)
from ._motions import (
    ANGLE_RANGES_DEG as ANGLE_RANGES_DEG,
    BUILTIN_DESCRIPTIONS as BUILTIN_DESCRIPTIONS,
    BUILTIN_MOTIONS as BUILTIN_MOTIONS,
    BUILTIN_POINT_NAMES as BUILTIN_POINT_NAMES,
    arm_angles_from_directions as arm_angles_from_directions,
    arm_directions as arm_directions,
    builtin_arm_angles as builtin_arm_angles,
    builtin_marker_set as builtin_marker_set,
    builtin_motion as builtin_motion,
    builtin_period as builtin_period,
    minimum_jerk as minimum_jerk,
)
from ._raster import (
    pixel_rays as pixel_rays,
    quadric_hit as quadric_hit,
    round_cone_hit as round_cone_hit,
    sphere_hit as sphere_hit,
)
