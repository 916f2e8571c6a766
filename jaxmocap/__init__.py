"""jaxmocap: stereo markerless upper-body motion capture, MMM retargeting and DMP reaching in JAX.

Subpackages: :mod:`jaxmocap.cameras`, :mod:`jaxmocap.io` (mocap files), :mod:`jaxmocap.scene`
(synthetic stereo with ground truth), :mod:`jaxmocap.images` (skin, shirt, gradient maps),
:mod:`jaxmocap.blobs` (3-D hand/head tracking), :mod:`jaxmocap.tracker` (the arm filters).
"""

from importlib.metadata import PackageNotFoundError, version as _version

from . import blobs as blobs, cameras as cameras, images as images, io as io, scene as scene, tracker as tracker
from ._capture import (
    CaptureFrame as CaptureFrame,
    CaptureModel as CaptureModel,
    CaptureState as CaptureState,
    TrackResult as TrackResult,
    capture_init as capture_init,
    capture_observations as capture_observations,
    capture_sequence as capture_sequence,
    capture_step as capture_step,
    online_step as online_step,
    track as track,
)
from ._batch import (
    BATCH_AXIS as BATCH_AXIS,
    BatchRetargetResult as BatchRetargetResult,
    BatchTrackResult as BatchTrackResult,
    default_mesh as default_mesh,
    retarget_many as retarget_many,
    track_many as track_many,
    track_sequence as track_sequence,
)
from ._fit import (
    body_dimensions_from_points as body_dimensions_from_points,
    fit_upper_body as fit_upper_body,
    project_to_tracker_frame as project_to_tracker_frame,
)
from ._recording import (
    GT_JOINT_NAMES as GT_JOINT_NAMES,
    GroundTruth as GroundTruth,
    Recording as Recording,
    RecordingWriter as RecordingWriter,
    open_recording as open_recording,
    read_ground_truth as read_ground_truth,
    write_ground_truth as write_ground_truth,
)


try:
    __version__ = _version("jaxmocap")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0"
