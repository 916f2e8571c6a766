"""Reaching using active 3-D vision (deliverable Sec. 1.2, the CBiGrasp video).

The robot tracks a coloured object with its head and eyes, estimates the object's position in its
base frame although the eyes keep moving, instantiates a reaching DMP learned from one
demonstration with that goal, executes it in joint space by IK and closes a power grasp when the
arm reaches its final configuration.

* eye poses from the 7 head joints, stereo extrinsics under vergence, triangulation in the base
  frame (:mod:`._eyes`);
* table-top scenes rendered from the eyes (:mod:`._scene`) and colour segmentation of the object
  (:mod:`._segment`);
* gaze control: fixation of a 3-D point with both eyes, redundancy resolved towards a comfortable
  posture, closed-loop tracking (:mod:`._gaze`);
* the reach: DMP with goal scaling, IK by the retarget solver, power grasp (:mod:`._reach`), the
  demonstration (:mod:`._demo`);
* :func:`run_reach`, the whole stage with its files (:mod:`._pipeline`).

Frames: the robot base frame ``Platform`` (x right, y forward, z up); cameras in OpenCV axes.
Units m, rad, s; pixels with (0, 0) at the centre of the top-left pixel.
"""

from ._demo import human_arm_length as human_arm_length, human_reach_demonstration as human_reach_demonstration
from ._eyes import (
    TRIANGULATION_METHODS as TRIANGULATION_METHODS,
    EyeCalibration as EyeCalibration,
    StereoExtrinsics as StereoExtrinsics,
    eye_calibration as eye_calibration,
    eye_extrinsics as eye_extrinsics,
    eye_poses as eye_poses,
    eye_rig as eye_rig,
    triangulate_in_base as triangulate_in_base,
    with_head as with_head,
)
from ._gaze import (
    GazeConfig as GazeConfig,
    GazeSolution as GazeSolution,
    GazeState as GazeState,
    GazeStepInfo as GazeStepInfo,
    fixation_errors as fixation_errors,
    gaze_step as gaze_step,
    observe_point as observe_point,
    solve_gaze as solve_gaze,
    track_point as track_point,
)
from ._pipeline import (
    DEMO_GOAL as DEMO_GOAL,
    OUTPUT_FILES as OUTPUT_FILES,
    REST_POSTURE as REST_POSTURE,
    default_demonstration as default_demonstration,
    rest_configuration as rest_configuration,
    run_reach as run_reach,
    sample_reachable_positions as sample_reachable_positions,
)
from ._reach import (
    HAND_JOINTS as HAND_JOINTS,
    HAND_OPEN as HAND_OPEN,
    HAND_POWER_GRASP as HAND_POWER_GRASP,
    ReachArm as ReachArm,
    ReachConfig as ReachConfig,
    ReachPlan as ReachPlan,
    arm_tcp_in_base as arm_tcp_in_base,
    closest_reachable as closest_reachable,
    learn_reach_dmp as learn_reach_dmp,
    minimum_jerk_demo as minimum_jerk_demo,
    plan_reach as plan_reach,
    reach_arm as reach_arm,
)
from ._render import draw_robot as draw_robot, plot_reach as plot_reach, write_video as write_video
from ._scene import (
    Ball as Ball,
    Box as Box,
    TableScene as TableScene,
    make_table_scene as make_table_scene,
    render_stereo as render_stereo,
    render_view as render_view,
)
from ._segment import (
    Detection as Detection,
    ObjectEstimate as ObjectEstimate,
    ObjectModel as ObjectModel,
    default_object_model as default_object_model,
    detect_object as detect_object,
    locate_object as locate_object,
    read_object_model as read_object_model,
    write_object_model as write_object_model,
)
