"""3-D hand/head tracking (paper A, Sec. II-C2): one particle filter per skin blob, in JAX.

Notation: ``B = 3`` blobs in the order of :data:`BLOB_NAMES` (head, the person's left hand, right
hand), ``P`` particles per blob, ``C = 2`` cameras (left, right), ``T`` frames, ``K`` skin blob
candidates. Positions are metres in the stereo rig's world frame (the left camera frame for a
calibrated rig, OpenCV axes). The filters read the skin masks of :mod:`jaxmocap.images`. API:
``init(params, obs, *, key) -> state``, ``step(params, state, obs, *, key) -> (state, info)`` and
:func:`track_blobs` (``lax.scan`` over frames); vmap over sequences at the call site.
"""

from ._boxes import box_count as box_count, cell_integral as cell_integral
from ._detect import (
    DEFAULT_SCALES as DEFAULT_SCALES,
    BlobCandidates as BlobCandidates,
    SkinPeaks as SkinPeaks,
    match_stereo as match_stereo,
    mean_shift_centre as mean_shift_centre,
    skin_peaks as skin_peaks,
)
from ._filter import (
    BLOB_NAMES as BLOB_NAMES,
    HEAD as HEAD,
    LEFT_HAND as LEFT_HAND,
    RIGHT_HAND as RIGHT_HAND,
    BlobInfo as BlobInfo,
    BlobParams as BlobParams,
    BlobState as BlobState,
    detect_candidates as detect_candidates,
    init as init,
    step as step,
    systematic_resample as systematic_resample,
    track_blobs as track_blobs,
)
