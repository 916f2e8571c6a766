"""Cameras: pinhole projection with OpenCV distortion, stereo rigs, triangulation, calibration.

Conventions: OpenCV camera frames (x right, y down, z forward), pixels with (0, 0) at the centre of
the top-left pixel, metres. A :class:`Camera` stores its pose world-to-camera
(``X_cam = R_cam_from_world X_world + t_cam_from_world``, OpenCV's rvec/tvec). A :class:`StereoRig`
uses the left camera as reference; its OpenCV extrinsics are ``x_right = R x_left + T``. Functions
take one point or any leading batch of points (``*batch 3`` / ``*batch 2``) and work under ``jit``,
``vmap`` and ``grad``; vmap over cameras by stacking Camera pytrees.
"""

from ._calibration import (
    CALIBRATION_FIELDS as CALIBRATION_FIELDS,
    read_stereo_calibration as read_stereo_calibration,
    write_stereo_calibration as write_stereo_calibration,
)
from ._pinhole import (
    SUPPORTED_NUM_DISTORTION as SUPPORTED_NUM_DISTORTION,
    Camera as Camera,
    Projection as Projection,
    Ray as Ray,
    backproject as backproject,
    camera_center as camera_center,
    camera_to_world as camera_to_world,
    distort as distort,
    pixels_to_normalized as pixels_to_normalized,
    project as project,
    project_jacobian as project_jacobian,
    projection_matrix as projection_matrix,
    undistort_normalized as undistort_normalized,
    undistort_points as undistort_points,
    unproject as unproject,
    world_to_camera as world_to_camera,
)
from ._stereo import (
    StereoRig as StereoRig,
    armar_head_rig as armar_head_rig,
    baseline as baseline,
    stereo_extrinsics as stereo_extrinsics,
    stereo_reprojection_residuals as stereo_reprojection_residuals,
    stereo_rig_with_pose as stereo_rig_with_pose,
    triangulate as triangulate,
    triangulate_linear as triangulate_linear,
    triangulate_linear_homogeneous as triangulate_linear_homogeneous,
    triangulate_midpoint as triangulate_midpoint,
    triangulate_refined as triangulate_refined,
)
