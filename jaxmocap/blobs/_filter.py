"""3-D hand/head tracking: one particle filter per skin blob, stereo skin-colour likelihood.

The distance cue of paper A (Sec. II-C2, Eq. 3) needs measured 3-D positions of the head and both
hands, "tracked by a separate hand/head tracking system" working on the skin-colour images
``I_s,l, I_s,r``. This module is that system. Blobs ``B = 3``: head, left hand, right hand (the
person's left and right, :data:`BLOB_NAMES`). Each blob ``b`` has a metric radius ``R_b`` and a
particle filter over its 3-D centre ``X`` in the rig's world frame (the left camera frame for a
calibrated rig). Per frame, for every blob (vmapped) and particle (vmapped):

1. **Prediction**: ``X <- X + u_b dt + N(0, (sigma_b g + k |u_b| dt)^2)``, with ``u_b`` the
   blob's smoothed velocity carried on along its turn (``turn_gain``; ``u_b = v_b`` when the
   velocity keeps its direction), ``g = min(1 + growth * lost_b, g_max)`` widening the search while
   it is lost and ``k`` (``speed_diffusion``) while it moves fast; along the blob's viewing
   ray the standard deviation is ``sigma_b g + a k |u_b| dt`` (``a``:
   ``speed_diffusion_along_ray``).
2. **Likelihood**: in each camera ``c`` the particle projects to ``(u, v)`` with radius
   ``r = f_x R_b / Z``. With summed-area tables (:mod:`._boxes`, O(1) per box) the skin fraction
   ``f_in`` of the square of half-side ``k_in r`` and the fraction ``f_ring`` of the frame
   between it and the square of half-side ``k_out r`` give the centre-surround score
   ``q_c = f_in - f_ring``: near 1 for an isolated blob of the right size and place, near 0 off
   the blob, and low inside a larger skin region.
   ``log w = -s sum_c (1 - clip(q_c, 0, 1))^2 + sum_j log(1 - exp(-|X - X_j|^2 / (2 sigma_bj^2)))
   + [hands] sum_c log(1 - exp(-|x_c - x_head,c|^2 / (2 (e r_head,c)^2)))``: the second term
   (3-D exclusion, ``sigma_bj = e (R_b + R_j)``) keeps two blobs from sitting in the same place,
   which holds left/right identity when hands cross or touch and stops a hidden hand's filter
   from jumping onto the other hand; the third pushes a hand's filter off the face in the images
   (the face also fits a hand-sized box nearer the camera).
3. **Estimate and resampling**: weighted mean, then systematic resampling.
4. **Ambiguity**: a hand whose projected disc overlaps another blob's in either image
   (centre distance below ``overlap (r_b + r_j)``; for the head, distance to the segment from
   its centre down ``neck r_head``, the neck being skin too) cannot be located with skin colour:
   it is *ambiguous*, not measured, and keeps the filter's estimate (which stays on the merged
   skin region and picks the hand up when it leaves it) for up to ``max_coast`` frames, moved
   along its left-camera ray to the prediction's range (depth is unobservable there); it is
   reported ``ray_only``: the arm tracker can use the ray. The head under a hand is still
   tracked but not reported as measured; an unmeasured head is reported where it was last
   measured (it is the arm models' root, and it hardly moves).
5. **Refinement**: (the skin masks may first be closed, ``closing``.) In each image the
   estimate's projection is moved by ``mean_shift_iterations`` mean-shift steps to the
   centroid of the skin pixels inside a disc of radius ``k_w r`` (for the head cut
   ``head_cut r`` below its centre, above the neck) that are closer, in units of each blob's
   projected radius, to this blob than to any other unambiguous blob; the two centroids are
   triangulated. For a hand, a grey-level
   (Lucas-Kanade) match of its eroded skin window from the left into the right image then sets
   the disparity sub-pixel from the skin's shading (silhouettes are biased: an outline's mixed
   pixels take the colour of a background that differs between the views), and the centre is
   placed the sphere model's depth behind the matched surface point (:func:`_match`). The
   result replaces the estimate (the cloud moves with it) unless farther than ``gate``. 1 px
   of disparity is ~80 mm of depth at 2 m with a 90 mm baseline.
6. **Measured flag**: at the refined point ``confidence = min_c clip(q_c, 0, 1)``; the blob is
   measured if the frame is valid, the blob active and unambiguous, the confidence at least
   ``measured_threshold`` (``entry_threshold`` for a blob that was not measured in the previous
   frame: a lost hand's search must not settle on a patch of skin-coloured background), the
   surround's skin fraction at most ``max_surround`` in both images (a hand against
   skin-coloured background cannot be placed in depth), its inner squares inside both images,
   its claimed skin clear of the image borders (a cut blob's centroids are biased), and, for
   the head, its jump from the prediction below ``head_gate``; for a hand, its distance from
   its own shoulder (placed from the head with the body model, the person facing the cameras)
   at most ``arm_reach``. A hidden or out-of-view hand
   has no skin there (``q`` near 0): it is reported as not measured, its filter coasts on the
   prediction with a spreading, unweighted cloud.
7. **Re-initialisation**: a blob lost for ``reacquire_after`` frames is re-seeded at a stereo skin
   blob candidate (:mod:`._detect`) of the right metric size, away from the other tracked blobs
   and (hands) within ``reach`` of the head and ``arm_reach`` of the hand's shoulder: the nearest to where it was last, a candidate on the
   other hand's side of the head counting ``side_penalty`` farther (arms may be crossed).

Initialisation (:func:`init`) uses the same candidates: every head-sized candidate is scored with
the two best hand-sized candidates within reach of it (a head comes with hands, a skin-coloured
patch on the wall seldom does); the person's left hand is the one on the camera's right (+x):
the person is assumed to face the camera in the first frame.

Positions reported while a blob is not measured (a hand's prediction, the head's last
measurement) must not be used as measurements (the arm tracker drops its distance cue for them).
"""

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jaxtyping import Array, Bool, Float, Int, PRNGKeyArray

import kinematics as kin

from .. import _random as rng
from .._materialize import materialize
from .._resampling import systematic_resample
from ..cameras import Camera, StereoRig, camera_center, project, triangulate
from ..images import ImageFeatures, dilate
from ._boxes import box_count, cell_integral
from ._detect import BlobCandidates, match_stereo, skin_peaks


BLOB_NAMES = ("head", "left_hand", "right_hand")
"""Blob order everywhere in this module (the person's left and right)."""
HEAD, LEFT_HAND, RIGHT_HAND = 0, 1, 2
NUM_BLOBS = 3


def _scalar(x, dtype=None):
    return jnp.asarray(x, dtype=dtype if dtype is not None else jnp.result_type(float))


class BlobParams(eqx.Module):
    """Configuration of the hand/head tracker (paper A gives no values for it: these are ours).

    Array fields are data (they can be changed or vmapped without recompiling); integer fields
    marked static set array shapes or loop lengths.
    """

    rig: StereoRig
    """The calibrated stereo rig; positions are in its world frame (left camera frame)."""
    radius: Float[Array, "3"]
    """Metric blob radii ``R_b`` (m): head, left hand, right hand."""
    diffusion: Float[Array, "3"]
    """Per-frame standard deviation of the prediction noise per blob (m)."""
    lost_growth: Float[Array, ""]
    """Growth of the noise per lost frame (``g = 1 + growth * lost``)."""
    speed_diffusion: Float[Array, ""]
    """Prediction noise per unit of the predicted step: each blob's standard deviation is
    ``g diffusion + speed_diffusion |v| dt`` (an ambiguous hand, which coasts: ``g diffusion``).
    A constant-velocity prediction errs in proportion to the step (a hand on a curve, slowing
    down), so a fast hand needs a wider search. Measured on the arm tracker's quick set (wave,
    fast circle, crossing arms, seeds 0-4, 2 filter keys, 40 frames) at 30 Hz and subsampled to
    15 Hz, 0 / 0.45 / 0.6 / 0.8: hands measured at 15 Hz 85.8 / 89.0 / 89.3 / 91.0 %, elbow
    at 15 Hz 36.5 / 31.8 / 31.7 / 30.8 mm, at 30 Hz 27.2 / 26.3 / 26.7 / 30.7 mm (frames with
    elbow > 100 mm 2.2 / 1.7 / 1.7 / 3.1 %); in the fast circle at 15 Hz (hands moving up to
    0.28 m a frame) the right hand was lost for 3-6 frames per turn without it. Those were
    isotropic; for the share along the viewing ray see ``speed_diffusion_along_ray``."""
    speed_diffusion_along_ray: Float[Array, ""]
    """The share of the ``speed_diffusion`` noise that a blob's cloud gets along its viewing
    ray from the left camera (1: isotropic; the share across the ray is always whole).
    Searched as far in depth as in the image, a fast hand's depth, which the skin likelihood
    holds only loosely, ran off: in the rendered wave (seed 0) the raised right hand was
    reported as measured while its depth ran 70-100 mm a frame toward the camera, then lost,
    the arm's hand 600 mm off. Measured on the arm tracker's quick set as above (2 filter keys,
    30 runs), (share, speed_diffusion) = (1, 0.6) / (0, 0.6) / (0, 0.8) / (0, 1.0) / (0.3, 0.6):
    hand error 29.5 / 26.8 / 27.4 / 29.0 / 28.2 mm, elbow 30.4 / 30.7 / 30.7 / 29.9 / 31.3 mm,
    frames with elbow > 100 mm 2.9 / 2.3 / 3.1 / 2.6 / 3.2 %; of the wave and fast circle
    frames alone (the crossing arms vary most between keys) 0.94 / 0.37 / 0.12 / 0.25 / 0.06 %;
    wave seed 0's hand 54 mm with (1, 0.6), 19 mm with all others. The curving test's hand
    (speeding up to 0.22 m a frame on a 0.2 m circle) stayed measured throughout for 1 / 0 / 2 /
    3 of 3 filter keys with the first four, and with (0.3, 0.6) for the test's key; with (0, 0.8)
    the head of the rendered test sequence was measured in 82 % of its frames (90 % wanted) and
    a batched run of the test scenes left a single one (6 mm at frame 9, in float64). Default
    (0.3, 0.6): the depth noise of a fast blob cut to 0.3 of its image noise."""
    max_growth: Float[Array, ""]
    """Upper bound ``g_max`` of the noise factor."""
    sharpness: Float[Array, ""]
    """``s`` of the likelihood ``exp(-s sum_c (1 - q_c)^2)``."""
    inner_scale: Float[Array, ""]
    """``k_in``: half-side of the inner square over the projected radius."""
    outer_scale: Float[Array, ""]
    """``k_out``: half-side of the outer square over the projected radius."""
    exclusion: Float[Array, ""]
    """``e``: exclusion scale, ``sigma_bj = e (R_b + R_j)``."""
    window_scale: Float[Array, ""]
    """``k_w``: mean-shift window radius over the projected radius."""
    head_gate: Float[Array, ""]
    """Largest jump (m) of the head's refined centre from its prediction that is accepted as
    a measurement (times ``1 + 0.1 lost``)."""
    head_cut: Float[Array, ""]
    """The head's mean-shift window ends this many projected radii below its centre."""
    gate: Float[Array, ""]
    """Largest accepted distance between refined point and filter estimate (m)."""
    measured_threshold: Float[Array, ""]
    """Smallest confidence of a blob that stays measured."""
    entry_threshold: Float[Array, ""]
    """Smallest confidence of a blob that becomes measured again (hysteresis: a lost hand's
    search must not settle on a patch of skin-coloured background)."""
    max_surround: Float[Array, ""]
    """Largest skin fraction of the surround (``f_ring``, worse camera) of a measured blob: a
    blob against skin-coloured background cannot be located in depth."""
    velocity_smoothing: Float[Array, ""]
    """Weight of the old velocity in the velocity update (0: last displacement only)."""
    velocity_decay: Float[Array, ""]
    """Velocity factor per frame while a blob is not measured."""
    turn_gain: Float[Array, ""]
    """Share of a hand's smoothed velocity's turn over the last measured frame that its
    prediction carries on (0: constant velocity). A hand moves on arcs about the elbow and
    shoulder; on an arc, a constant-velocity prediction from the smoothed velocity misses by the
    step times the turn plus the smoothing's lag. With the turn ``R`` (its angle times
    ``turn_gain``) the predicted step is ``(R v - a v) / (1 - a)`` (``a``:
    ``velocity_smoothing``), the next step of a velocity turning steadily by ``R`` whose
    exponential average is ``v``. A blob that was not measured in the last frame goes straight
    on, and so does the head, whose velocity is mostly noise (turned, it failed ``head_gate``
    more often: measured in 82 instead of over 90 % of a rendered test sequence's frames).
    Measured offline on the rendered quick set's true hand paths (wave, fast circle, crossing
    arms, seeds 0-4) with 5 mm noise, mean prediction error for gains 0 / 0.5 / 0.7 / 1.0: at
    30 Hz wave 15.1 / 14.2 / 14.1 / 14.3 mm, fast circle 32.5 / 24.2 / 21.5 / 20.0 mm; at 15 Hz
    fast circle 77.2 / 55.1 / 47.2 / 42.9 mm, crossing arms 37.5 / 30.2 / 28.0 / 26.9 mm (with
    10 mm noise 0.7 was no worse than 0 on any of them). In the whole chain at 15 Hz (the same
    motions, seeds 0-9, 2 filter keys) the fast circle's elbow error was 33.5 instead of
    36.4 mm: its right hand, moving 170-280 mm a frame, had been lost in its last turn and
    then re-seeded every frame without being confirmed."""
    max_turn: Float[Array, ""]
    """Largest turn (rad) of the smoothed velocity over one frame that counts as a turn; beyond
    it (a reversal, where the direction is noise) the prediction goes straight (the gain fades
    out from 2/3 of it)."""
    coast_decay: Float[Array, ""]
    """Velocity factor per frame while a hand is ambiguous (crossing hands, a hand over the
    face)."""
    neck: Float[Array, ""]
    """Length of the neck below the head's centre in head radii (for the overlap test)."""
    overlap: Float[Array, ""]
    """A hand is ambiguous when its projected disc and another blob's are closer than
    ``overlap * (r_b + r_j)`` in either image."""
    dt: Float[Array, ""]
    """Frame interval (s)."""
    depth_range: Float[Array, "2"]
    """Admissible depth (m) of a blob in front of the cameras."""
    reach: Float[Array, ""]
    """Largest distance of a hand from the head when (re)initialising (m)."""
    shoulders: Float[Array, "2 3"]
    """Left and right shoulder relative to the head centre (m, the rig's frame, the person facing
    the cameras upright), as the arm tracker's body model has them."""
    arm_reach: Float[Array, ""]
    """Largest distance of a hand from its own shoulder (m): a skin blob farther away is not
    that hand (a patch of skin-coloured floor between the feet fits a hand-sized box)."""
    side_penalty: Float[Array, ""]
    """Extra cost (m) of re-seeding a hand on the other hand's side of the head."""
    size_tolerance: Float[Array, ""]
    """A candidate fits blob ``b`` if its metric radius is within ``[R_b / t, R_b * t]``."""
    init_spread: Float[Array, ""]
    """Standard deviation of the particle cloud around a (re)initialised blob (m)."""
    reacquire_after: Int[Array, ""]
    """Frames a blob must be lost before it is re-seeded from the skin blob candidates."""
    max_disparity_change: Float[Array, ""]
    """Largest change (pixels) the grey-level match may make to the disparity expected of the
    triangulated centroids (of the sphere's surface in front of them with ``surface_depth``);
    beyond it the match is rejected and the centroids are triangulated."""
    max_match_std: Float[Array, ""]
    """Largest standard deviation (pixels) of the matched translation, from the residuals, of
    a match that is used (a window without shading cannot be matched; its centroids are
    triangulated instead)."""
    min_match_texture: Float[Array, ""]
    """Smallest texture-to-noise ratio of a match that is used: the mean squared grey-level
    gradient of the window over the variance of the match residuals. Sensor noise alone gives
    about 0.5; the shading of rendered skin gave 1.7-9."""
    surface_depth: Float[Array, ""]
    """1: the matched disparity is that of the visible surface, and the centre is placed the
    sphere model's depth behind it (``k R_b`` along the viewing ray, see :func:`_match`);
    0: the matched point is used as it is."""
    max_coast: Int[Array, ""]
    """Frames an ambiguous hand stays active (coasting through a crossing) before it may be
    re-seeded like a lost one."""
    num_particles: int = eqx.field(static=True)
    """Particles per blob."""
    cell: int = eqx.field(static=True)
    """Cell size (pixels) of the likelihood's summed-area tables."""
    window_samples: int = eqx.field(static=True)
    """Side of the sample grid of the head's mean-shift window (pixels at stride 1 up to that
    width, every other pixel or sparser beyond)."""
    hand_window_samples: int = eqx.field(static=True)
    """Side of the sample grid of a hand's mean-shift and grey-level match window. A hand's
    window (``k_w r``, 37 px wide at 2 m) needs fewer samples than the head's (55 px): at 48
    instead of 64 the blob step took 3.6 instead of 4.4 ms, hand error 7.3 vs 7.4 mm on the
    rendered quick set (benchmarks/blobs.py); the head at 48 moved by up to 13 mm."""
    mean_shift_iterations: int = eqx.field(static=True)
    """Mean-shift steps per image and frame."""
    detect_cell: int = eqx.field(static=True)
    """Cell size (pixels) of the connected-component grid of the detector."""
    max_candidates: int = eqx.field(static=True)
    """Skin components per image kept by the detector."""
    match_iterations: int = eqx.field(static=True)
    """Gauss-Newton steps of the grey-level stereo match that sets each blob's disparity
    (0: triangulate the skin centroids only)."""
    match_erosion: int = eqx.field(static=True)
    """Pixels the matched window keeps away from the skin mask's border (mixed pixels there
    take the colour of a background that differs between the views)."""
    closing: int = eqx.field(static=True)
    """Side of the square of the morphological closing applied to the skin masks before
    anything reads them (odd; 1: none). It fills the pinholes that sensor noise punches into
    dark, shaded skin, which differ between the two views and thin out the matched window.
    Off by default: 5 merged a hand with the face beside it (a 4-pixel gap) and sent the hand's
    depth astray in a test, and 3 let the head's centroid drift while a hand covered the face
    (the grey-level match, which does not need it, removed the depth errors it was meant for)."""

    def __init__(
        self,
        rig: StereoRig,
        *,
        head_radius: float = 0.077,
        hand_radius: float = 0.044,
        diffusion: tuple[float, float, float] = (0.012, 0.02, 0.02),
        lost_growth: float = 0.5,
        speed_diffusion: float = 0.6,
        speed_diffusion_along_ray: float = 0.3,
        max_growth: float = 3.0,
        sharpness: float = 20.0,
        inner_scale: float = 0.75,
        outer_scale: float = 1.8,
        exclusion: float = 0.6,
        window_scale: float = 1.5,
        head_cut: float = 1.0,
        head_gate: float = 0.04,
        gate: float = 0.25,
        measured_threshold: float = 0.5,
        entry_threshold: float = 0.7,
        max_surround: float = 0.3,
        velocity_smoothing: float = 0.5,
        velocity_decay: float = 0.7,
        turn_gain: float = 0.7,
        max_turn: float = 1.5,
        coast_decay: float = 0.8,
        overlap: float = 0.8,
        neck: float = 1.5,
        fps: float = 30.0,
        depth_range: tuple[float, float] = (0.4, 6.0),
        reach: float = 1.1,
        shoulders=((0.227, 0.205, 0.0), (-0.227, 0.205, 0.0)),
        arm_reach: float = 0.8,
        size_tolerance: float = 1.8,
        side_penalty: float = 0.3,
        init_spread: float = 0.01,
        reacquire_after: int = 3,
        max_coast: int = 10,
        num_particles: int = 128,
        cell: int = 2,
        window_samples: int = 64,
        hand_window_samples: int = 48,
        mean_shift_iterations: int = 3,
        detect_cell: int = 4,
        max_candidates: int = 16,
        closing: int = 1,
        match_iterations: int = 4,
        match_erosion: int = 2,
        max_disparity_change: float = 1.0,
        max_match_std: float = 0.1,
        min_match_texture: float = 1.0,
        surface_depth: bool = True,
    ):
        if not isinstance(rig, StereoRig):
            raise ValueError(f"rig must be a jaxmocap.cameras.StereoRig; got {type(rig).__name__}")
        leaves = jax.tree_util.tree_leaves(rig)
        if not any(isinstance(x, jax.core.Tracer) for x in leaves):
            bad = [
                name
                for name, cam in (("left", rig.left), ("right", rig.right))
                for field in ("intrinsics", "distortion", "R_cam_from_world", "t_cam_from_world")
                if not np.all(np.isfinite(np.asarray(getattr(cam, field))))
            ]
            if bad:
                raise ValueError(
                    f"stereo rig calibration contains NaN or inf (in the {bad[0]} camera)"
                )
        dtype = rig.left.intrinsics.dtype
        positive = {
            "head_radius": head_radius, "hand_radius": hand_radius, "max_growth": max_growth,
            "sharpness": sharpness, "inner_scale": inner_scale, "outer_scale": outer_scale,
            "exclusion": exclusion, "window_scale": window_scale, "gate": gate, "fps": fps,
            "head_cut": head_cut,
            "reach": reach, "arm_reach": arm_reach, "size_tolerance": size_tolerance, "init_spread": init_spread,
            "side_penalty": side_penalty, "neck": neck, "head_gate": head_gate,
            "max_disparity_change": max_disparity_change, "max_match_std": max_match_std,
            "min_match_texture": min_match_texture, "max_turn": max_turn,
        }  # fmt: skip
        for name, value in positive.items():
            if not isinstance(value, jax.core.Tracer):
                v = float(value)
                if not (np.isfinite(v) and v > 0):
                    raise ValueError(f"{name} must be a finite positive number; got {value!r}")
        if not isinstance(outer_scale, jax.core.Tracer) and not outer_scale > inner_scale:
            raise ValueError(f"outer_scale ({outer_scale}) must exceed inner_scale ({inner_scale})")
        if not isinstance(size_tolerance, jax.core.Tracer) and not size_tolerance > 1:
            raise ValueError(f"size_tolerance must be > 1; got {size_tolerance}")
        d = np.asarray(diffusion, np.float64)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.any(d <= 0):
            raise ValueError(f"diffusion must be 3 positive numbers (m); got {diffusion!r}")
        z = np.asarray(depth_range, np.float64)
        if z.shape != (2,) or not (0 < z[0] < z[1] < np.inf):
            raise ValueError(
                f"depth_range must be (near, far) with 0 < near < far; got {depth_range!r}"
            )
        integers = (
            ("num_particles", num_particles, 2), ("cell", cell, 1),
            ("window_samples", window_samples, 4), ("hand_window_samples", hand_window_samples, 4),
            ("mean_shift_iterations", mean_shift_iterations, 0), ("detect_cell", detect_cell, 1),
            ("max_candidates", max_candidates, 3), ("reacquire_after", reacquire_after, 1),
            ("max_coast", max_coast, 1), ("closing", closing, 1),
            ("match_iterations", match_iterations, 0), ("match_erosion", match_erosion, 0),
        )  # fmt: skip
        for name, value, lo in integers:
            if isinstance(value, bool) or int(value) != value or value < lo:
                raise ValueError(f"{name} must be an integer >= {lo}; got {value!r}")
        fractions = (
            ("lost_growth", lost_growth), ("speed_diffusion", speed_diffusion),
            ("speed_diffusion_along_ray", speed_diffusion_along_ray),
            ("velocity_smoothing", velocity_smoothing),
            ("velocity_decay", velocity_decay), ("measured_threshold", measured_threshold),
            ("coast_decay", coast_decay), ("overlap", overlap), ("max_surround", max_surround),
            ("entry_threshold", entry_threshold), ("turn_gain", turn_gain),
        )  # fmt: skip
        for name, value in fractions:
            if not isinstance(value, jax.core.Tracer):
                v = float(value)
                if not (np.isfinite(v) and v >= 0 and (name in ("lost_growth", "speed_diffusion") or v <= 1)):
                    raise ValueError(
                        f"{name} must be a finite number in the allowed range; got {value!r}"
                    )
        self.rig = rig
        self.radius = jnp.asarray([head_radius, hand_radius, hand_radius], dtype=dtype)
        self.diffusion = jnp.asarray(d, dtype=dtype)
        self.lost_growth = _scalar(lost_growth, dtype)
        self.speed_diffusion = _scalar(speed_diffusion, dtype)
        self.speed_diffusion_along_ray = _scalar(speed_diffusion_along_ray, dtype)
        self.max_growth = _scalar(max_growth, dtype)
        self.sharpness = _scalar(sharpness, dtype)
        self.inner_scale = _scalar(inner_scale, dtype)
        self.outer_scale = _scalar(outer_scale, dtype)
        self.exclusion = _scalar(exclusion, dtype)
        self.window_scale = _scalar(window_scale, dtype)
        self.head_cut = _scalar(head_cut, dtype)
        self.head_gate = _scalar(head_gate, dtype)
        self.gate = _scalar(gate, dtype)
        self.measured_threshold = _scalar(measured_threshold, dtype)
        self.entry_threshold = _scalar(entry_threshold, dtype)
        self.max_surround = _scalar(max_surround, dtype)
        self.velocity_smoothing = _scalar(velocity_smoothing, dtype)
        self.velocity_decay = _scalar(velocity_decay, dtype)
        self.turn_gain = _scalar(turn_gain, dtype)
        self.max_turn = _scalar(max_turn, dtype)
        self.coast_decay = _scalar(coast_decay, dtype)
        self.overlap = _scalar(overlap, dtype)
        self.neck = _scalar(neck, dtype)
        self.dt = _scalar(1.0 / fps, dtype) if not isinstance(fps, jax.core.Tracer) else 1.0 / fps
        self.depth_range = jnp.asarray(z, dtype=dtype)
        self.reach = _scalar(reach, dtype)
        sh = np.asarray(shoulders, dtype=np.float64) if not isinstance(shoulders, jax.core.Tracer) else None
        if sh is not None and (sh.shape != (2, 3) or not np.all(np.isfinite(sh))):
            raise ValueError(f"shoulders must be 2 finite 3-vectors (left, right) in metres; got {shoulders!r}")
        self.shoulders = jnp.asarray(shoulders, dtype=dtype)
        self.arm_reach = _scalar(arm_reach, dtype)
        self.size_tolerance = _scalar(size_tolerance, dtype)
        self.side_penalty = _scalar(side_penalty, dtype)
        self.init_spread = _scalar(init_spread, dtype)
        self.reacquire_after = jnp.asarray(reacquire_after, dtype=jnp.int32)
        self.max_coast = jnp.asarray(max_coast, dtype=jnp.int32)
        self.num_particles = int(num_particles)
        self.cell = int(cell)
        self.window_samples = int(window_samples)
        self.hand_window_samples = int(hand_window_samples)
        self.mean_shift_iterations = int(mean_shift_iterations)
        self.detect_cell = int(detect_cell)
        self.max_candidates = int(max_candidates)
        if not int(closing) % 2:
            raise ValueError(f"closing must be an odd integer >= 1; got {closing!r}")
        self.closing = int(closing)
        self.match_iterations = int(match_iterations)
        self.match_erosion = int(match_erosion)
        self.max_disparity_change = _scalar(max_disparity_change, dtype)
        self.max_match_std = _scalar(max_match_std, dtype)
        self.min_match_texture = _scalar(min_match_texture, dtype)
        self.surface_depth = _scalar(1.0 if surface_depth else 0.0, dtype)

    @classmethod
    def from_body(cls, rig: StereoRig, dims, **kwargs) -> "BlobParams":
        """Parameters whose blob radii are the body model's (``kinematics.HumanBodyDimensions``:
        ``head_radius``, ``hand_radius``); other keyword arguments go to the constructor."""
        # the arm's length with the tracker's margins: 10 % body mismatch and the adaptive
        # shoulder's cuboid (Section VI of paper A)
        span = np.max(np.abs(np.concatenate([np.asarray(dims.left_offset_min), np.asarray(dims.left_offset_max)])))
        kwargs.setdefault("arm_reach", 1.1 * float(dims.a + dims.b) + float(span))
        kwargs.setdefault("shoulders", np.stack([np.asarray(dims.left_shoulder), np.asarray(dims.right_shoulder)]))
        return cls(rig, head_radius=float(dims.head_radius), hand_radius=float(dims.hand_radius),
                   **kwargs)  # fmt: skip


class BlobState(NamedTuple):
    """Filter state (a pytree; the carry of :func:`track_blobs`)."""

    particles: Float[Array, "3 P 3"]
    """Particle positions per blob (after resampling: equal weights)."""
    position: Float[Array, "3 3"]
    """Last output position per blob (m)."""
    velocity: Float[Array, "3 3"]
    """Smoothed velocity per blob (m/s)."""
    lost: Int[Array, " 3"]
    """Frames since the blob was last measured (0 when measured this frame)."""
    measured: Bool[Array, " 3"]
    """Whether the filter took a measurement in the last frame (for the head this includes
    frames in which a hand covers it, which :class:`BlobInfo` reports as not measured)."""
    ambiguous: Bool[Array, " 3"]
    """Whether the hand overlapped another blob in the images in the last frame."""
    head_reported: Float[Array, "3"]
    """The head position last reported as measured: what :class:`BlobInfo` reports while the
    head is not measured (a hand covers the face, or the head is lost)."""
    turn: Float[Array, "3 3"] | None = None
    """Per blob, the rotation vector (rad) by which the prediction turns the velocity each frame
    (``BlobParams.turn_gain``); None in a state built by hand: no turn."""


class BlobInfo(NamedTuple):
    """Per-frame output of the tracker (stacked to ``T ...`` by :func:`track_blobs`)."""

    position: Float[Array, "3 3"]
    """Head, left hand, right hand centre (m, rig world frame). When ``measured`` is False this
    is, for a hand, the filter's prediction, and for the head its last measured position
    (``BlobState.head_reported``); neither must be used as a measurement."""
    confidence: Float[Array, " 3"]
    """``min_c clip(q_c, 0, 1)`` at the position, in [0, 1]."""
    measured: Bool[Array, " 3"]
    """Whether the position is a measurement (the distance cue uses only these)."""
    pixels: Float[Array, "3 2 2"]
    """Projection of ``position`` into the left and right image ``(u, v)``."""
    ray_only: Bool[Array, " 3"]
    """Whether only the viewing ray through ``pixels[:, 0]`` (left image) is known: a hand that
    overlaps another blob in the images (in front of the face, hands crossing) is located in the
    image by its filter but its depth is the prediction's. Never True where ``measured`` is."""


# ----------------------------------------------------------------------------- likelihood


def _scores(
    params: BlobParams, tables: Array, X: Float[Array, "*n 3"], R: Array
) -> tuple[Array, Array, Array, Array]:
    """Centre-surround scores ``q_c`` (``*n, 2``), inner fractions, inside-image flags, pixels."""
    qs, fins, insides, pix = [], [], [], []
    for c, cam in enumerate((params.rig.left, params.rig.right)):
        proj = project(cam, X)
        u, v = proj.pixels[..., 0], proj.pixels[..., 1]
        z = proj.depth
        ok = (z > params.depth_range[0]) & (z < params.depth_range[1])
        r = cam.intrinsics[0] * R / jnp.where(ok, z, params.depth_range[1])
        r = jnp.clip(r, 1.0, 0.5 * max(cam.width, cam.height))
        a = params.inner_scale * r
        b = params.outer_scale * r
        t = tables[c]
        n_in = box_count(t, params.cell, u - a, u + a, v - a, v + a)
        n_out = box_count(t, params.cell, u - b, u + b, v - b, v + b)
        f_in = n_in / (4.0 * a * a)
        f_ring = (n_out - n_in) / (4.0 * (b * b - a * a))
        q = jnp.where(ok, f_in - f_ring, 0.0)
        inside = (
            ok
            & (u - a >= -0.5)
            & (u + a <= cam.width - 0.5)
            & (v - a >= -0.5)
            & (v + a <= cam.height - 0.5)
        )
        qs.append(q)
        fins.append(jnp.where(ok, f_in, 0.0))
        insides.append(inside)
        pix.append(proj.pixels)
    return (jnp.stack(qs, -1), jnp.stack(fins, -1), jnp.stack(insides, -1), jnp.stack(pix, -2))


def _exclusion(params: BlobParams, b: Array, X: Array, others: Array, active: Array) -> Array:
    """``sum_j log(1 - exp(-|X - X_j|^2 / (2 sigma_bj^2)))`` over active blobs ``j != b``."""
    d2 = jnp.sum((X[..., None, :] - others) ** 2, axis=-1)  # (*n, 3)
    sig = params.exclusion * (params.radius[b] + params.radius)
    term = jnp.log(jnp.maximum(1.0 - jnp.exp(-d2 / (2.0 * sig * sig)), 1e-6))
    use = active & (jnp.arange(NUM_BLOBS) != b)
    return jnp.sum(jnp.where(use, term, 0.0), axis=-1)


def _face_exclusion(params, b, pix: Array, others: Array, active: Array) -> Array:
    """For a hand: ``sum_c log(1 - exp(-d_c^2 / (2 (e r_head,c)^2)))`` with ``d_c`` the image
    distance to the head's projection. A hand filter is pushed off the face in the images, so
    that it does not settle on the face (which a hand-sized box nearer the camera also fits)
    and picks the hand up as soon as it leaves the face."""
    head = others[HEAD]
    r_head = _projected_radius(params, head, params.radius[HEAD])  # (2,)
    hp = jnp.stack([project(cam, head).pixels for cam in (params.rig.left, params.rig.right)])
    d2 = jnp.sum((pix - hp) ** 2, axis=-1)  # (*n, 2)
    sig = params.exclusion * r_head
    term = jnp.sum(jnp.log(jnp.maximum(1.0 - jnp.exp(-d2 / (2.0 * sig * sig)), 1e-6)), axis=-1)
    return jnp.where((b != HEAD) & active[HEAD], term, 0.0)


def _log_likelihood(params, tables, b, X, others, active):
    q, _, _, pix = _scores(params, tables, X, params.radius[b])
    e = 1.0 - jnp.clip(q, 0.0, 1.0)
    return (
        -params.sharpness * jnp.sum(e * e, axis=-1)
        + _exclusion(params, b, X, others, active)
        + _face_exclusion(params, b, pix, others, active)
    )


# ----------------------------------------------------------------------------- refinement


def _claimed_grid(params, mask, cam, centre, r, all_centres, all_r, b, claimers, samples):
    """The pixel lattice of the window around ``centre`` and which of its pixels this blob
    claims: ``(uu (1, G), vv (G, 1), skin in the window (G, G), claimed skin (G, G), stride)``.

    The disc (radius ``k_w r``) is sampled on the pixel lattice with an integer stride (1 unless
    the disc is wider than ``samples`` pixels), so every sample is a pixel centre and the
    centroid has no rounding bias. For the head, pixels more than ``head_cut * r`` below the
    centre are left out (the neck continues the face downwards). A skin pixel is claimed if it
    is nearer (in units of each blob's projected radius) to this blob than to any other
    unambiguous active blob.
    """
    G = samples
    w = params.window_scale * r
    stride = jnp.maximum(jnp.ceil(2.0 * w / G), 1.0)
    offs = (jnp.arange(G, dtype=centre.dtype) - G // 2) * stride
    base = jnp.rint(centre)
    uu = (base[0] + offs)[None, :]
    vv = (base[1] + offs)[:, None]
    inside = (uu >= 0) & (uu <= cam.width - 1) & (vv >= 0) & (vv <= cam.height - 1)
    ui = jnp.clip(uu, 0, cam.width - 1).astype(jnp.int32)
    vi = jnp.clip(vv, 0, cam.height - 1).astype(jnp.int32)
    skin = mask[vi, ui] & inside
    d_self = ((uu - centre[0]) ** 2 + (vv - centre[1]) ** 2) / (r * r)
    in_disc = d_self <= (w / r) ** 2
    cut = jnp.where(b == HEAD, params.head_cut, jnp.inf)
    in_disc = in_disc & (vv <= centre[1] + cut * r)
    du = uu[None] - all_centres[:, 0, None, None]
    dv = vv[None] - all_centres[:, 1, None, None]
    d_all = (du * du + dv * dv) / (all_r[:, None, None] ** 2)
    others = (jnp.arange(NUM_BLOBS) != b) & claimers
    d_all = jnp.where(others[:, None, None], d_all, jnp.inf)
    claimed = d_self <= jnp.min(d_all, axis=0)
    return uu, vv, skin & in_disc, skin & in_disc & claimed, stride


def _claimed_centroid(params, mask, cam, centre, r, all_centres, all_r, b, claimers, samples):
    """One mean-shift step: centroid of this blob's claimed skin pixels (:func:`_claimed_grid`).

    Returns:
        ``(centroid, area, clipped)``: the centroid (``centre`` where the disc holds no skin),
        the claimed skin area in pixels, and whether claimed skin touches the image border
        (the blob is cut by it: its centroid is biased, differently in the two views).
    """
    uu, vv, _, use, stride = _claimed_grid(
        params, mask, cam, centre, r, all_centres, all_r, b, claimers, samples
    )
    wgt = use.astype(centre.dtype)
    n = jnp.sum(wgt)
    cu = jnp.sum(wgt * uu) / jnp.maximum(n, 1.0)
    cv = jnp.sum(wgt * vv) / jnp.maximum(n, 1.0)
    new = jnp.where(n > 0, jnp.stack([cu, cv]), centre)
    edge = (uu <= stride - 1) | (uu >= cam.width - stride) | (vv <= stride - 1) | (
        vv >= cam.height - stride
    )
    clipped = jnp.any(use & edge)
    return new, n * stride * stride, clipped


def _with_central_differences(img: Array) -> Float[Array, "H W 3"]:
    """The image, its central difference along x and along y, per pixel (edges repeated):
    bilinear interpolation is linear, so sampling these at a point gives the image and the
    central differences of its interpolation there (exactly, away from the border), with one
    set of indices and weights instead of five."""
    t = img.astype(jnp.float32)
    px = jnp.pad(t, ((0, 0), (1, 1)), mode="edge")
    py = jnp.pad(t, ((1, 1), (0, 0)), mode="edge")
    return jnp.stack([t, 0.5 * (px[:, 2:] - px[:, :-2]), 0.5 * (py[2:] - py[:-2])], axis=-1)


def _bilinear_channels(img: Float[Array, "H W K"], x: Array, y: Array) -> Float[Array, "... K"]:
    """Bilinear values of every channel of ``img`` at fractional pixel positions (clamped to the
    image), one gather of K values a corner."""
    H, W = img.shape[:2]
    x = jnp.clip(x, 0.0, W - 1.0)
    y = jnp.clip(y, 0.0, H - 1.0)
    x0 = jnp.clip(jnp.floor(x).astype(jnp.int32), 0, W - 2)
    y0 = jnp.clip(jnp.floor(y).astype(jnp.int32), 0, H - 2)
    fx = (x - x0.astype(x.dtype))[..., None]
    fy = (y - y0.astype(y.dtype))[..., None]
    t = img.astype(x.dtype)
    a, b_ = t[y0, x0], t[y0, x0 + 1]
    c, d = t[y0 + 1, x0], t[y0 + 1, x0 + 1]
    return (a * (1 - fx) + b_ * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy


def _bilinear(img: Array, x: Array, y: Array) -> Array:
    """Bilinear grey value at fractional pixel positions (clamped to the image)."""
    return _bilinear_channels(img[..., None], x, y)[..., 0]


def _inverse3(A: Array) -> Array:
    """Inverse of a 3x3 matrix by its adjugate: the match's normal matrices are symmetric
    and damped (never singular), and a LAPACK call per Gauss-Newton step and hand costs more
    than the whole step's arithmetic on these CPUs."""
    c0, c1, c2 = A[:, 0], A[:, 1], A[:, 2]
    adj_t = jnp.stack([jnp.cross(c1, c2), jnp.cross(c2, c0), jnp.cross(c0, c1)])
    return adj_t / jnp.dot(c0, adj_t[0])


def _match(params, gray, skin, X, b, all_pix, all_r, claimers, samples):
    """Grey-level stereo match of a blob: the disparity of its skin, sub-pixel.

    Skin silhouettes give poor disparities: the mixed pixels on a blob's outline take the
    colour of the background behind it, which differs between the views (parallax), so an
    outline gains or loses a pixel on one side in one view (0.5 px of disparity, 40 mm of depth
    at 2 m). Here the window of claimed skin pixels of the left image (:func:`_claimed_grid`
    at the projection of ``X``), eroded by ``match_erosion`` pixels, is matched into the right
    image by Gauss-Newton on ``sum_i w_i (I_r(p_i + t) + beta - I_l(p_i))^2`` over the
    translation ``t`` (from the disparity of the sphere's surface in front of ``X``) and a
    brightness offset ``beta`` (Lucas-Kanade); the shading of the skin is the texture. The left
    centroid and its match are triangulated. That point lies on the visible surface: the sphere
    model places the blob's centre ``k R_b`` behind it along the viewing ray,
    ``k = sum_i g_i^2 sqrt(1 - rho_i^2) / sum_i g_i^2`` (the depth of a sphere's surface at
    normalised image distance ``rho_i`` from its centre, averaged with the weights ``g_i^2`` that
    the match gives the pixels).

    Returns:
        ``(X_new, ok, t_std)``; ``X`` where the match is rejected (skin of another blob in
        the window, fewer than 20 pixels, a
        standard deviation ``t_std`` of the translation above ``max_match_std`` pixels, a
        texture-to-noise ratio below ``min_match_texture``, a change of more than
        ``max_disparity_change`` pixels, not finite).
    """
    cam_l, cam_r = params.rig.left, params.rig.right
    r = _projected_radius(params, X, params.radius[b])
    c_l = project(cam_l, X).pixels
    uu, vv, window, use, _ = _claimed_grid(
        params, skin[0], cam_l, c_l, r[0], all_pix[:, 0], all_r[:, 0], b, claimers, samples
    )
    # skin of another blob in the window: the regions touch (a hand at the face or at the other
    # hand), the window's texture is partly theirs, at their depth: no match
    merged = jnp.any(window & ~use)
    e = params.match_erosion
    H, W = skin.shape[-2:]
    interior = use
    if e > 0:
        for du, dv in ((e, 0), (-e, 0), (0, e), (0, -e)):
            ui = jnp.clip(uu + du, 0, W - 1).astype(jnp.int32)
            vi = jnp.clip(vv + dv, 0, H - 1).astype(jnp.int32)
            interior = interior & skin[0][vi, ui]
    dtype = X.dtype
    w = interior.astype(dtype)
    ul = jnp.broadcast_to(uu, w.shape)
    vl = jnp.broadcast_to(vv, w.shape)
    i_l = _bilinear(gray[0], ul, vl)
    # the right image with its central differences, stored once (not recomputed per sample)
    img_r = materialize(_with_central_differences(gray[1]))

    def gn(_, carry):
        t, beta = carry
        x, y = ul + t[0], vl + t[1]
        sampled = _bilinear_channels(img_r, x, y)
        i_r, gx, gy = sampled[..., 0], sampled[..., 1], sampled[..., 2]
        res = i_r + beta - i_l
        jac = jnp.stack([gx, gy, jnp.ones_like(gx)], -1)  # (G, G, 3)
        A = jnp.einsum("ij,ijk,ijl->kl", w, jac, jac) + 1e-3 * jnp.eye(3, dtype=dtype)
        g = jnp.einsum("ij,ijk,ij->k", w, jac, res)
        delta = -_inverse3(A) @ g
        return t + delta[:2], beta + delta[2]

    # start from (and gate against) the disparity of the sphere's surface in front of X on the
    # left ray, 2/3 R_b nearer (the disc mean of sqrt(1 - rho^2)): the match finds the surface,
    # and at 2 m it lies 0.5-0.7 px of disparity off the centre's; measured against the centre's,
    # 1-in-8 good matches of a still hand failed the gate (60 mm depth jumps in the output)
    centre_l = camera_center(cam_l)
    ray = X - centre_l
    ray = ray / jnp.sqrt(jnp.sum(ray * ray) + 1e-12)
    X_front = X - params.surface_depth * (2.0 / 3.0) * params.radius[b] * ray
    t0 = project(cam_r, X_front).pixels - c_l
    t, beta = lax.fori_loop(0, params.match_iterations, gn, (t0, jnp.zeros((), dtype)))
    sampled = _bilinear_channels(img_r, ul + t[0], vl + t[1])
    i_r, gx, gy = sampled[..., 0], sampled[..., 1], sampled[..., 2]
    info = w * (gx * gx + gy * gy)
    n = jnp.sum(w)
    # standard deviation of the matched translation from the residuals (Gauss-Newton
    # covariance sigma^2 A^-1): a window without shading (flat colour) gives a large one
    res = i_r + beta - i_l
    sigma2 = jnp.sum(w * res * res) / jnp.maximum(n - 3.0, 1.0)
    jac = jnp.stack([gx, gy, jnp.ones_like(gx)], -1)
    A = jnp.einsum("ij,ijk,ijl->kl", w, jac, jac) + 1e-3 * jnp.eye(3, dtype=dtype)
    cov = sigma2 * _inverse3(A)
    t_std = jnp.sqrt(jnp.maximum(jnp.maximum(cov[0, 0], cov[1, 1]), 0.0))
    snr = jnp.sum(info) / jnp.maximum(n * sigma2, 1e-9)
    X_s = triangulate(params.rig, c_l, c_l + t)
    rho2 = ((ul - c_l[0]) ** 2 + (vl - c_l[1]) ** 2) / (r[0] * r[0])
    k = jnp.sum(info * jnp.sqrt(jnp.clip(1.0 - rho2, 0.0, 1.0))) / jnp.maximum(jnp.sum(info), 1e-9)
    ray = X_s - centre_l
    ray = ray / jnp.sqrt(jnp.sum(ray * ray) + 1e-12)
    X_c = X_s + params.surface_depth * k * params.radius[b] * ray
    ok = (
        (n >= 20.0)
        & ~merged
        & (t_std <= params.max_match_std)
        & (snr >= params.min_match_texture)
        & (jnp.sqrt(jnp.sum((t - t0) ** 2)) <= params.max_disparity_change)
        & jnp.all(jnp.isfinite(X_c))
    )
    return jnp.where(ok, X_c, X), ok, t_std


def _refine(params, skin, gray, X_est, b, all_pix, all_r, claimers, samples):
    """Mean-shift the projections of ``X_est`` in both images and triangulate; then, for the
    hands, the grey-level match (:func:`_match`) sets the depth when ``gray`` is given.
    ``samples``: side of the windows' sample grid (:func:`_claimed_grid`).

    Returns:
        ``(X, ok, clipped)``: the refined point (``X_est`` where refinement failed), whether it
        succeeded, and whether the blob's claimed skin touches a border of either image.
    """
    outs, areas, clips = [], [], []
    for c, cam in enumerate((params.rig.left, params.rig.right)):
        centre = all_pix[b, c]
        r = all_r[b, c]

        def body(_, carry, c=c, cam=cam, r=r):
            return _claimed_centroid(
                params, skin[c], cam, carry[0], r, all_pix[:, c], all_r[:, c], b, claimers, samples
            )

        init = (centre, jnp.zeros((), centre.dtype), jnp.zeros((), bool))
        cen, area, clip = lax.fori_loop(0, max(params.mean_shift_iterations, 1), body, init)
        outs.append(cen)
        areas.append(area)
        clips.append(clip)
    X_ref = triangulate(params.rig, outs[0], outs[1])
    expected = jnp.pi * all_r[b] ** 2
    enough = jnp.all(jnp.stack(areas) > 0.25 * expected) & jnp.all(jnp.isfinite(X_ref))
    X_ref = jnp.where(enough, X_ref, X_est)
    if gray is not None and params.match_iterations > 0:
        # :func:`step` passes ``gray`` for the hands only: the head's skin is the face, which
        # the hair cuts off at the top and the back; its outline is a poor sphere and the
        # sphere's surface depth does not apply
        X_m, _, _ = _match(params, gray, skin, X_ref, b, all_pix, all_r, claimers, samples)
        X_ref = jnp.where(enough, X_m, X_ref)
    near = jnp.sum((X_ref - X_est) ** 2) < params.gate**2
    ok = enough & near & jnp.all(jnp.isfinite(X_ref))
    return jnp.where(ok, X_ref, X_est), ok, clips[0] | clips[1]


def _depth_from_prediction(params, X, parts, X_pred):
    """``X`` and its particle cloud moved along the left camera's rays to the range of
    ``X_pred`` (the cloud keeps its spread in depth); their left-image projections are unchanged."""
    c = camera_center(params.rig.left)
    rng = jnp.sqrt(jnp.sum((X - c) ** 2))
    shift = jnp.sqrt(jnp.sum((X_pred - c) ** 2)) - rng
    r_parts = jnp.sqrt(jnp.sum((parts - c) ** 2, axis=-1, keepdims=True))
    moved = c + (parts - c) * (1.0 + shift / jnp.maximum(r_parts, 1e-6))
    return c + (X - c) * (1.0 + shift / jnp.maximum(rng, 1e-6)), moved


def _projected_radius(params, X, R):
    rs = []
    for cam in (params.rig.left, params.rig.right):
        z = project(cam, X).depth
        z = jnp.clip(z, params.depth_range[0], params.depth_range[1])
        rs.append(jnp.clip(cam.intrinsics[0] * R / z, 1.0, 0.5 * max(cam.width, cam.height)))
    return jnp.stack(rs, -1)


# ----------------------------------------------------------------------------- detection


def _tables(params: BlobParams, skin: Bool[Array, "2 H W"]) -> Array:
    return jax.vmap(lambda m: cell_integral(m, params.cell))(skin)


def _clean_skin(params: BlobParams, skin: Bool[Array, "2 H W"]) -> Bool[Array, "2 H W"]:
    """Morphological closing (dilation, then erosion; squares of side ``closing``) of both skin
    masks, separably; outside the image counts as neither (OpenCV's default borders)."""
    k = params.closing
    if k == 1:
        return skin
    close = lambda m: ~dilate(~dilate(m, k), k)
    return jax.vmap(close)(skin)


def _detect(params: BlobParams, skin: Bool[Array, "2 H W"]) -> BlobCandidates:
    peaks = [
        skin_peaks(skin[c], cell=params.detect_cell, max_peaks=params.max_candidates)
        for c in range(2)
    ]
    return match_stereo(
        params.rig, peaks[0], peaks[1], depth_range=(params.depth_range[0], params.depth_range[1])
    )


def detect_candidates(params: BlobParams, obs: ImageFeatures) -> BlobCandidates:
    """Stereo skin blob candidates of a frame (:mod:`jaxmocap.blobs._detect`).

    Args:
        params: tracker parameters (rig, detector sizes, depth range, closing of the masks); the
            detector's squares have the fixed proportions of :func:`skin_peaks` (static, so that
            its box sizes are).
        obs: features of one stereo frame (``skin`` of shape ``(2, H, W)``).

    Returns:
        :class:`BlobCandidates` (``K = max_candidates``).
    """
    _check_obs(obs)
    return _detect(params, _clean_skin(params, obs.skin))


def _fits(params, cand: BlobCandidates, b: int | Array) -> Array:
    """Candidates whose metric radius fits blob ``b``: within ``[R_b / t, R_b t]`` and closer
    (in log scale) to ``R_b`` than to the other kind's radius (head against hands)."""
    R = params.radius[b]
    other = jnp.where(b == HEAD, params.radius[LEFT_HAND], params.radius[HEAD])
    t = params.size_tolerance
    r = jnp.maximum(cand.radius, 1e-6)
    closer = jnp.abs(jnp.log(r / R)) < jnp.abs(jnp.log(r / other))
    return cand.valid & (r > R / t) & (r < R * t) & closer


def _two_hands(params, cand: BlobCandidates, ok: Array):
    """The two best hand candidates among ``ok`` that are not the same blob (duplicates of one
    blob at two detector scales lie within ``1.5 R_hand`` of each other)."""
    score = jnp.where(ok, cand.score, -1.0)
    i1 = jnp.argmax(score)
    far = jnp.sum((cand.position - cand.position[i1]) ** 2, -1) > (1.5 * params.radius[1]) ** 2
    i2 = jnp.argmax(jnp.where(far, score, -1.0))
    return i1, i2, ok[i1], ok[i2] & far[i2]


def _assign(params: BlobParams, cand: BlobCandidates) -> tuple[Array, Array]:
    """Initial assignment: (positions (3, 3), found (3,)) from candidates.

    Every head-sized candidate ``h`` is scored with its own score plus those of the two best
    hand-sized candidates within ``reach`` of it (and clear of it): a head comes with hands, a
    skin-coloured patch on the wall seldom does. Ties go to the nearer candidate.
    """
    K = cand.score.shape[0]
    fits_head = _fits(params, cand, HEAD)
    fits_hand = _fits(params, cand, LEFT_HAND)
    d = jnp.sqrt(jnp.sum((cand.position[:, None] - cand.position[None]) ** 2, -1) + 1e-12)
    near_shoulder = jax.vmap(
        lambda h: _within_arm_reach(params, h, cand.position, 0) | _within_arm_reach(params, h, cand.position, 1)
    )(cand.position)  # (K head candidates, K hand candidates)
    hand_ok = (
        fits_hand[None, :]
        & (d < params.reach)
        & near_shoulder
        & (d > params.radius[HEAD] + params.radius[LEFT_HAND])
        & ~jnp.eye(K, dtype=bool)
    )

    def support(row):
        i1, i2, ok1, ok2 = _two_hands(params, cand, row)
        return jnp.where(ok1, cand.score[i1], 0.0) + jnp.where(ok2, cand.score[i2], 0.0)

    total = cand.score + jax.vmap(support)(hand_ok) - 0.01 * cand.position[:, 2]
    head_i = jnp.argmax(jnp.where(fits_head, total, -jnp.inf))
    head_ok = fits_head[head_i]
    head = cand.position[head_i]
    ok = jnp.where(head_ok, hand_ok[head_i], fits_hand)
    i1, i2, ok1, ok2 = _two_hands(params, cand, ok)
    p1, p2 = cand.position[i1], cand.position[i2]
    # person's left hand: camera +x when the person faces the camera
    ref_x = jnp.where(head_ok, head[0], 0.5 * (p1[0] + p2[0]))
    both = ok1 & ok2
    first_is_left = jnp.where(both, p1[0] > p2[0], p1[0] > ref_x)
    left = jnp.where(first_is_left, p1, p2)
    right = jnp.where(first_is_left, p2, p1)
    left_ok = jnp.where(both, True, ok1 & first_is_left)
    right_ok = jnp.where(both, True, ok1 & ~first_is_left)
    left = jnp.where(both | first_is_left, left, p1)
    right = jnp.where(both | ~first_is_left, right, p1)
    # each hand within reach of its own shoulder (with a head; without one nothing says where)
    left_ok = left_ok & (~head_ok | _within_arm_reach(params, head, left, 0))
    right_ok = right_ok & (~head_ok | _within_arm_reach(params, head, right, 1))
    pos = jnp.stack([head, left, right])
    return pos, jnp.stack([head_ok, left_ok, right_ok])


def _within_arm_reach(params, head: Array, points: Array, side: Array | int) -> Array:
    """Whether ``points`` (``*n, 3``) lie within ``arm_reach`` of shoulder ``side`` (0 left,
    1 right) of a head at ``head``."""
    shoulder = head + params.shoulders[side]
    return jnp.sum((points - shoulder) ** 2, axis=-1) < params.arm_reach**2


def _reacquire_one(params, cand: BlobCandidates, b, positions, active, last):
    """Best candidate for a lost blob ``b``: right size, apart from the active blobs and (hands)
    within reach of the head; the nearest to where ``b`` was last, a candidate on the wrong side
    of the head counting ``side_penalty`` metres farther (arms may be crossed, so this is a
    preference, not a rule)."""
    fits = _fits(params, cand, b)
    d2 = jnp.sum((cand.position[:, None, :] - positions[None]) ** 2, -1)  # (K, 3)
    min_sep = params.radius[b] + params.radius
    apart = jnp.all((d2 > min_sep**2) | ~active[None] | (jnp.arange(NUM_BLOBS) == b)[None], -1)
    head = positions[HEAD]
    head_on = active[HEAD]
    reach = jnp.sum((cand.position - head) ** 2, -1) < params.reach**2
    own_side = jnp.where(b == LEFT_HAND, cand.position[:, 0] > head[0],
                         cand.position[:, 0] < head[0])  # fmt: skip
    is_hand = jnp.asarray(b != HEAD)
    arm = _within_arm_reach(params, head, cand.position, jnp.clip(b - 1, 0, 1))
    ok = fits & apart & ((reach & arm) | ~head_on | ~is_hand)
    cost = jnp.sqrt(jnp.sum((cand.position - last) ** 2, -1))
    cost = cost + jnp.where(is_hand & head_on & ~own_side, params.side_penalty, 0.0)
    i = jnp.argmin(jnp.where(ok, cost, jnp.inf))
    return cand.position[i], ok[i]


# ----------------------------------------------------------------------------- init / step


def _seed(key, centre, spread, num):
    return centre + spread * rng.normal(key, (num, 3), dtype=centre.dtype)


def _check_obs(obs: ImageFeatures) -> None:
    if not isinstance(obs, ImageFeatures):
        raise ValueError(f"obs must be jaxmocap.images.ImageFeatures; got {type(obs).__name__}")
    if obs.skin.ndim != 3 or obs.skin.shape[0] != 2:
        raise ValueError(
            f"obs.skin must have shape (2, H, W) (left, right); got {tuple(obs.skin.shape)}"
        )
    if obs.valid.shape != (2,):
        raise ValueError(f"obs.valid must have shape (2,); got {tuple(obs.valid.shape)}")
    if obs.gray is not None and tuple(obs.gray.shape) != tuple(obs.skin.shape):
        raise ValueError(
            f"obs.gray must have the shape of obs.skin {tuple(obs.skin.shape)}; "
            f"got {tuple(obs.gray.shape)}"
        )


def _check_image_size(params: BlobParams, obs: ImageFeatures) -> None:
    H, W = obs.skin.shape[-2:]
    for name, cam in (("left", params.rig.left), ("right", params.rig.right)):
        if (cam.height, cam.width) != (H, W):
            raise ValueError(
                f"skin images are {W}x{H} but the {name} camera is calibrated for "
                f"{cam.width}x{cam.height}"
            )


def init(params: BlobParams, obs: ImageFeatures, *, key: PRNGKeyArray) -> BlobState:
    """Initialise the three filters from the skin blobs of one stereo frame.

    Blobs not found are marked lost (``lost = reacquire_after``) so that :func:`step` seeds them
    as soon as a fitting candidate appears; until then they are reported as not measured.

    Args:
        params: tracker parameters.
        obs: features of the first stereo frame (only ``skin`` and ``valid`` are read).
        key: PRNG key.

    Returns:
        The initial :class:`BlobState`.
    """
    _check_obs(obs)
    _check_image_size(params, obs)
    cand = _detect(params, _clean_skin(params, obs.skin))
    pos, found = _assign(params, cand)
    frame_ok = jnp.all(obs.valid)
    found = found & frame_ok
    default = jnp.array([0.0, 0.0, 2.0], dtype=pos.dtype)
    pos = jnp.where(found[:, None], pos, default)
    keys = rng.split(key, NUM_BLOBS)
    parts = jax.vmap(lambda k, c: _seed(k, c, params.init_spread, params.num_particles))(keys, pos)
    lost = jnp.where(found, 0, params.reacquire_after).astype(jnp.int32)
    none = jnp.zeros((NUM_BLOBS,), bool)
    return BlobState(particles=parts, position=pos, velocity=jnp.zeros_like(pos), lost=lost,
                     measured=none, ambiguous=none, head_reported=pos[HEAD],
                     turn=jnp.zeros_like(pos))  # fmt: skip


def _quantized_ray(cam: Camera, points: Float[Array, "B 3"]) -> Float[Array, "B 3"]:
    """Unit viewing rays of ``cam`` through ``points``, in steps of 2^-10: the predicted
    positions may differ in their last bit between a batched and a single program, and the
    prediction noise must not carry that into the cloud."""
    d = points - camera_center(cam)
    d = d / jnp.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2] + 1e-12)[:, None]
    return jnp.round(d * 1024.0) / 1024.0


def _rotate(turn: Float[Array, "B 3"], v: Float[Array, "B 3"]) -> Float[Array, "B 3"]:
    """Each ``v`` turned by its rotation vector (Rodrigues; exact and smooth at no turn)."""
    t2 = turn[:, 0] * turn[:, 0] + turn[:, 1] * turn[:, 1] + turn[:, 2] * turn[:, 2]
    small = t2 < 1e-8
    t = jnp.sqrt(jnp.where(small, 1.0, t2))
    a = jnp.where(small, 1.0 - t2 / 6.0, jnp.sin(t) / t)
    b = jnp.where(small, 0.5 - t2 / 24.0, (1.0 - jnp.cos(t)) / jnp.where(small, 1.0, t2))
    # products written out, no reductions: batched and single programs must sum them alike
    kv = jnp.cross(turn, v)
    kkv = jnp.cross(turn, kv)
    return v + a[:, None] * kv + b[:, None] * kkv


def _turn_between(params: BlobParams, v_old: Float[Array, "B 3"], v_new: Float[Array, "B 3"]) -> Float[Array, "B 3"]:
    """The rotation vector taking the direction of ``v_old`` to that of ``v_new``, times
    ``turn_gain`` (fading to 0 from 2/3 of ``max_turn`` to ``max_turn``: beyond, a reversal);
    0 where either velocity is 0."""
    c = jnp.cross(v_old, v_new)
    s2 = c[:, 0] * c[:, 0] + c[:, 1] * c[:, 1] + c[:, 2] * c[:, 2]
    turned = s2 > 0
    s = jnp.sqrt(jnp.where(turned, s2, 1.0))
    d = v_old[:, 0] * v_new[:, 0] + v_old[:, 1] * v_new[:, 1] + v_old[:, 2] * v_new[:, 2]
    # parallel or zero velocities: arctan2(0, 0) has a NaN gradient, so it gets arctan2(1, 1),
    # which the `turned` mask below discards
    angle = jnp.arctan2(s, jnp.where(turned, d, 1.0))
    # the gain fades out over the last third below max_turn: a turn that jumped to 0 there
    # would make the prediction jump with last-bit differences of the velocity
    fade = jnp.clip(3.0 * (params.max_turn - angle) / params.max_turn, 0.0, 1.0)
    axis = c / s[:, None]
    return jnp.where(turned[:, None], (params.turn_gain * fade * angle)[:, None] * axis, 0.0)


def _predicted_step(params: BlobParams, state: BlobState) -> Float[Array, "B 3"]:
    """The next step (m) of each blob: its smoothed velocity ``v`` carried on along its turn
    ``R`` (``BlobParams.turn_gain``), ``(R v - a v) / (1 - a) dt``: the step after a steady turn
    by ``R`` whose exponential average (``a``: ``velocity_smoothing``) is ``v``; ``v dt``
    without a turn."""
    if state.turn is None:
        return state.velocity * params.dt
    a = params.velocity_smoothing
    turned = _rotate(state.turn, state.velocity)
    lead = jnp.where(a < 1.0, (turned - a * state.velocity) / jnp.where(a < 1.0, 1.0 - a, 1.0), turned)
    return lead * params.dt


def _predict(params: BlobParams, state: BlobState, key: PRNGKeyArray) -> tuple[Array, Array]:
    """Step 1: the predicted particles ``(B, P, 3)`` and positions ``(B, 3)``.

    A constant-velocity prediction errs in proportion to the step (a hand on a curve, slowing
    down): the noise grows by ``speed_diffusion |v| dt``, of which a blob's cloud gets the share
    ``speed_diffusion_along_ray`` along its viewing ray. A fast blob's depth, which the skin
    likelihood holds only loosely, need not be searched as far as its image position: searched
    as far, a raised hand moving fast sideways ran off in depth (70-100 mm a frame toward the
    camera) while still reported as measured, and was then lost. An ambiguous hand's velocity
    is not observed (it coasts), so its cloud does not widen with it.
    """
    growth = jnp.minimum(1.0 + params.lost_growth * state.lost, params.max_growth)
    # the step in 0.1 mm steps: the velocity may differ in its last bit between a batched and a
    # single program, and the noise must not carry that into the cloud
    step = _predicted_step(params, state)  # (B, 3)
    step_len = jnp.round(kin.safe_norm(step) * 1e4) * 1e-4
    step_len = jnp.where(state.ambiguous, 0.0, step_len)
    speed_sigma = params.speed_diffusion * step_len
    sigma = params.diffusion * growth + speed_sigma  # (3,)
    noise = rng.normal(key, state.particles.shape, dtype=state.particles.dtype)
    predicted = state.position + step
    ray = _quantized_ray(params.rig.left, predicted)  # (3, 3)
    # written out, not a dot product: batched and single programs must sum it alike
    along = noise[..., 0] * ray[:, None, 0] + noise[..., 1] * ray[:, None, 1] + noise[..., 2] * ray[:, None, 2]
    less_along = (1.0 - params.speed_diffusion_along_ray) * speed_sigma
    pred_parts = state.particles + step[:, None, :]
    pred_parts = pred_parts + sigma[:, None, None] * noise - (less_along[:, None] * along)[..., None] * ray[:, None, :]
    return pred_parts, predicted


def step(
    params: BlobParams, state: BlobState, obs: ImageFeatures, *, key: PRNGKeyArray
) -> tuple[BlobState, BlobInfo]:
    """One frame of the three blob filters (module docstring, steps 1-6).

    Args:
        params: tracker parameters.
        state: filter state of the previous frame.
        obs: features of the current stereo frame (``skin`` ``(2, H, W)``, ``valid`` ``(2,)``).
        key: PRNG key (the same key gives the same result).

    Returns:
        ``(new_state, info)`` with :class:`BlobInfo` for this frame.
    """
    _check_obs(obs)
    _check_image_size(params, obs)
    obs = obs._replace(skin=_clean_skin(params, obs.skin))
    P = params.num_particles
    frame_ok = jnp.all(obs.valid)
    # stored once (:mod:`jaxmocap._materialize`): every particle's boxes sample the tables
    tables = materialize(_tables(params, obs.skin))
    k_noise, k_res, k_seed = rng.split(key, 3)

    # 1. prediction
    pred_parts, predicted = _predict(params, state, k_noise)
    # a blob is active (tracked, excluding the others) until it has been lost for
    # reacquire_after frames; a hand coasting through an overlap stays active for max_coast
    coasting = state.ambiguous & (state.lost < params.max_coast)
    active = (state.lost < params.reacquire_after) | coasting

    # 2.-3. likelihood, estimate, resampling (vmapped over blobs, particles inside)
    def one_blob(b, parts, k):
        lw = _log_likelihood(params, tables, b, parts, predicted, active)
        w = jax.nn.softmax(lw)
        est = jnp.sum(w[:, None] * parts, axis=0)
        idx = systematic_resample(k, lw, P)
        return est, parts[idx]

    blob_ids = jnp.arange(NUM_BLOBS)
    est, res_parts = jax.vmap(one_blob)(blob_ids, pred_parts, rng.split(k_res, NUM_BLOBS))

    # ambiguity: a hand whose projected disc overlaps another active blob's in either image
    # cannot be told apart with skin colour alone (hand in front of the face, crossing hands)
    est_pix = jnp.stack(
        [project(cam, est).pixels for cam in (params.rig.left, params.rig.right)], axis=1
    )  # (3, 2, 2)
    est_r = jax.vmap(_projected_radius, in_axes=(None, 0, 0))(params, est, params.radius)
    gap = jnp.sqrt(jnp.sum((est_pix[:, None] - est_pix[None, :]) ** 2, axis=-1))  # (3, 3, 2)
    # the head's skin continues downwards into the neck: for a hand, the distance to the head
    # is measured to the segment from the head's centre down ``neck * r_head`` (image v axis)
    down = jnp.clip(est_pix[:, :, 1] - est_pix[HEAD, :, 1], 0.0, params.neck * est_r[HEAD])
    neck_gap = jnp.sqrt(
        (est_pix[:, :, 0] - est_pix[HEAD, :, 0]) ** 2
        + (est_pix[:, :, 1] - est_pix[HEAD, :, 1] - down) ** 2
    )  # (3, 2): each blob against the head's face-and-neck segment
    gap = gap.at[:, HEAD].set(neck_gap).at[HEAD, :].set(neck_gap)
    touching = gap < params.overlap * (est_r[:, None] + est_r[None, :])
    pair = active[:, None] & active[None, :] & ~jnp.eye(NUM_BLOBS, dtype=bool)
    overlapped = jnp.any(jnp.any(touching, axis=-1) & pair, axis=-1)
    ambiguous = overlapped & (blob_ids != HEAD)
    # the head is still tracked under a hand, but its centroid then includes hand pixels:
    # it is not reported as a measurement. That holds for a hand that stayed in front of the
    # face for longer than max_coast (no longer active, not measured) as much as for an active
    # one: its filter's estimate stays on the merged skin region
    hand_near = jnp.any(touching[HEAD], axis=-1) & (active | ~state.measured)
    covered = (overlapped | jnp.any(hand_near & (blob_ids != HEAD))) & (blob_ids == HEAD)

    # 4. refinement; pixels are shared out among the unambiguous active blobs
    claimers = active & ~ambiguous
    # the head without, the hands (vmapped) with the grey-level match
    head_ref, _, head_clip = _refine(
        params, obs.skin, None, est[HEAD], HEAD, est_pix, est_r, claimers, params.window_samples
    )
    hand_ref, _, hand_clip = jax.vmap(
        lambda X, b: _refine(params, obs.skin, obs.gray, X, b, est_pix, est_r, claimers,
                             params.hand_window_samples)
    )(est[1:], blob_ids[1:])
    refined = jnp.concatenate([head_ref[None], hand_ref])
    clipped = jnp.concatenate([head_clip[None], hand_clip])

    # 5. confidence and measured flag at the refined position
    q, f_in, inside, _ = jax.vmap(lambda X, R: _scores(params, tables, X, R))(
        refined, params.radius
    )
    confidence = jnp.min(jnp.clip(q, 0.0, 1.0), axis=-1)
    clutter = jnp.max(f_in - q, axis=-1)  # skin fraction of the surround, worse camera
    measured = (  # the filter takes the measurement
        frame_ok
        & active
        & ~ambiguous
        & (
            confidence
            >= jnp.where(state.measured, params.measured_threshold, params.entry_threshold)
        )
        & (clutter <= params.max_surround)
        & jnp.all(inside, axis=-1)
        & ~clipped
    )
    # the head moves slowly: a sudden jump of its refined centre is a hand (lost, or not yet
    # found) in front of the face pulling the centroid, not head motion
    jump = jnp.sqrt(jnp.sum((refined - predicted) ** 2, axis=-1))
    head_ok = jump < params.head_gate * (1.0 + 0.1 * state.lost.astype(jump.dtype))
    measured = measured & ((blob_ids != HEAD) | head_ok)
    # a hand farther from its shoulder than the arm reaches is something else skin-coloured
    arm_ok = jax.vmap(lambda X, side: _within_arm_reach(params, refined[HEAD], X, side))(refined[1:], jnp.arange(2))
    measured = measured & jnp.concatenate([jnp.ones((1,), bool), arm_ok | ~active[HEAD]])
    reported = measured & ~covered
    # measured: the refined point, the cloud moved with it. Ambiguous: the filter's own estimate,
    # which stays on the merged skin region and picks the hand up when it leaves it. Otherwise
    # (hidden, out of view, lost): coast on the prediction with the unweighted, spreading cloud,
    # so that a hidden hand's filter is not pulled onto other skin.
    # An ambiguous hand's image position is the estimate's, but its depth is not observable (any
    # depth whose projections both fall in the merged skin region fits; measured: drifts of
    # 0.5 m within 10 frames): its depth along the left camera's ray is the prediction's.
    amb_est, amb_parts = jax.vmap(lambda X, parts, Xp: _depth_from_prediction(params, X, parts, Xp))(
        est, res_parts, predicted
    )
    position = jnp.where(measured[:, None], refined, jnp.where(ambiguous[:, None], amb_est, predicted))
    new_parts = jnp.where(
        measured[:, None, None],
        res_parts + (refined - est)[:, None, :],
        jnp.where(ambiguous[:, None, None], amb_parts, pred_parts),
    )
    displacement = (position - state.position) / params.dt
    v_meas = (
        params.velocity_smoothing * state.velocity + (1 - params.velocity_smoothing) * displacement
    )
    decay = jnp.where(ambiguous, params.coast_decay, params.velocity_decay)[:, None]
    updated = (measured & state.measured)[:, None]
    velocity = jnp.where(updated, v_meas, jnp.where(measured[:, None], state.velocity, state.velocity * decay))
    # a blob not measured (lost, hidden, coasting through an overlap) goes straight on (turning
    # on, a hand coasting past the face was placed worse: rendered crossing arms, 10 runs at
    # 30 Hz, elbow 30.9 vs 29.2 mm), and so does the head (BlobParams.turn_gain)
    hand = (blob_ids != HEAD)[:, None]
    turn = jnp.where(updated & hand, _turn_between(params, state.velocity, v_meas), 0.0)
    lost = jnp.where(measured, 0, state.lost + 1).astype(jnp.int32)

    # 6. re-initialisation of blobs lost for long enough
    need = (lost >= params.reacquire_after) & ~(ambiguous & (lost < params.max_coast)) & frame_ok

    def reacquire(_):
        cand = _detect(params, obs.skin)
        act = ~need | measured
        pos, got = position, jnp.zeros((NUM_BLOBS,), bool)
        for b in range(NUM_BLOBS):  # in turn, so that two lost hands cannot take one blob
            p, ok = _reacquire_one(params, cand, b, pos, act, state.position[b])
            ok = ok & need[b]
            pos = pos.at[b].set(jnp.where(ok, p, pos[b]))
            act = act.at[b].set(act[b] | ok)
            got = got.at[b].set(ok)
        return pos, got

    seed_pos, seeded = lax.cond(
        jnp.any(need), reacquire, lambda _: (position, jnp.zeros((NUM_BLOBS,), bool)), None
    )
    seeds = jax.vmap(lambda k, c: _seed(k, c, params.init_spread, P))(
        rng.split(k_seed, NUM_BLOBS), seed_pos
    )
    new_parts = jnp.where(seeded[:, None, None], seeds, new_parts)
    position = jnp.where(seeded[:, None], seed_pos, position)
    velocity = jnp.where(seeded[:, None], 0.0, velocity)
    turn = jnp.where(seeded[:, None], 0.0, turn)
    # a freshly seeded blob is searched from its seed, reported as measured from the next frame
    lost = jnp.where(seeded, params.reacquire_after - 1, lost).astype(jnp.int32)

    # a covered head's filter follows the merged face-and-hand skin (measured: 85-143 mm off
    # while a hand passed the face), and an unmeasured one coasts on its velocity, which for a
    # still head is the frame-to-frame noise of its depth (measured: 50-60 mm off within three
    # frames of losing it). The head itself hardly moves, and it is the root of both arm
    # models: while it is not measured it is reported where it was last seen uncovered. A
    # re-seeded head is not reported before it is measured: while a hand was at the face the
    # seed took the merged skin (measured: 51 mm below the head, then held there for 9 frames)
    head_seen = reported[HEAD] & ~seeded[HEAD]
    head_reported = jnp.where(head_seen, position[HEAD], state.head_reported)
    out_position = position.at[HEAD].set(head_reported)
    pix = jnp.stack(
        [project(cam, out_position).pixels for cam in (params.rig.left, params.rig.right)], axis=1
    )
    new_state = BlobState(particles=new_parts, position=position, velocity=velocity, lost=lost,
                          measured=measured, ambiguous=ambiguous & ~seeded,
                          head_reported=head_reported, turn=turn)  # fmt: skip
    info = BlobInfo(position=out_position, confidence=jnp.where(frame_ok, confidence, 0.0),
                    measured=reported & ~seeded, pixels=pix,
                    ray_only=ambiguous & active & frame_ok & ~seeded)  # fmt: skip
    return new_state, info


def track_blobs(
    params: BlobParams,
    features: ImageFeatures,
    *,
    key: PRNGKeyArray,
    state: BlobState | None = None,
) -> tuple[BlobState, BlobInfo]:
    """Track head and hands over a sequence with ``lax.scan``.

    Args:
        params: tracker parameters.
        features: image features of ``T`` stereo frames (``skin`` ``(T, 2, H, W)``,
            ``valid`` ``(T, 2)``), e.g. ``jax.vmap(process_stereo, in_axes=(None, 0, 0))``.
        key: PRNG key; frame ``t`` uses ``fold_in(key, t)``, the initialisation
            ``fold_in(key, 2**31 - 1)``.
        state: state to continue from (e.g. the last chunk's); None initialises from frame 0.

    Returns:
        ``(final_state, info)`` where every field of :class:`BlobInfo` has a leading ``T`` axis.
    """
    if not isinstance(features, ImageFeatures):
        raise ValueError(f"features must be ImageFeatures; got {type(features).__name__}")
    if features.skin.ndim != 4 or features.skin.shape[1] != 2:
        raise ValueError(
            f"features.skin must have shape (T, 2, H, W); got {tuple(features.skin.shape)}"
        )
    T = features.skin.shape[0]
    if T < 1:
        raise ValueError("features hold no frames")
    if state is None:
        first = jax.tree_util.tree_map(lambda x: x[0], features)
        state = init(params, first, key=rng.fold_in(key, 2**31 - 1))
    frames = jnp.arange(T)

    def body(s, xs):
        t, obs = xs
        return step(params, s, obs, key=rng.fold_in(key, t))

    return lax.scan(body, state, (frames, features))
