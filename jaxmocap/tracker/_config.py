"""Configuration of the arm tracker: every paper parameter a named field with the paper's value."""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

import kinematics as kin


FUSIONS = ("prioritized", "product")
NOISES = ("adaptive", "constant")
SHOULDERS = ("adaptive", "static")
IK_GATES = ("exact", "soft")
RESAMPLINGS = ("systematic", "soft")
AMBIGUOUS_HANDS = ("ray", "ignore")


class TrackerConfig(eqx.Module):
    """Static configuration of the annealed arm particle filters (Azad et al. 2008).

    All fields are static (hashable): a different value compiles a different program, so an
    ablation is a config change, not a code change.
    """

    num_particles: int = eqx.field(static=True, default=150)
    """Particles per arm (paper: 150)."""
    num_runs: int = eqx.field(static=True, default=4)
    """Annealing runs per frame (paper: 4: one mixed IK run then three normal runs)."""
    ik_fraction: float = eqx.field(static=True, default=0.6)
    """Share of the first run's particles drawn from Algorithm 2 (paper: 60 %)."""
    ik_sampling: bool = eqx.field(static=True, default=True)
    """Section VII on/off."""
    fusion: str = eqx.field(static=True, default="prioritized")
    """'prioritized' (Algorithm 1) or 'product' (conventional: exp(-(s_d e_d + s_g e_g)))."""
    noise: str = eqx.field(static=True, default="adaptive")
    """'adaptive' (Section V: noise proportional to the arm's edge error) or 'constant'."""
    shoulder: str = eqx.field(static=True, default="adaptive")
    """'adaptive' (Section VI: 3 offset DoF within a cuboid) or 'static' (offset fixed at 0)."""
    t_d: float = eqx.field(static=True, default=0.030)
    """Minimum radius of the distance constraint (m; paper: 30 mm)."""
    s_g: float = eqx.field(static=True, default=10.0)
    """Edge-cue weight 1 / (2 sigma_g^2) (paper: 10)."""
    s_d: float = eqx.field(static=True, default=10.0)
    """Distance-cue weight 1 / (2 sigma_d^2) (paper: 10)."""
    cutoff: float = eqx.field(static=True, default=50.0)
    """Cut-off of the normalised distance error (paper: 50)."""
    min_prev_distance: float = eqx.field(static=True, default=0.005)
    """Floor (m) on the previous frame's distance error used as divisor in Algorithm 1 step 4:
    the paper divides by e_d^(t-1), which is 0 for a perfect estimate."""
    reach_fraction: float = eqx.field(static=True, default=0.99)
    """Algorithm 2 step 2 clamp of the IK samples' hand distance, as a fraction of a + b
    (paper: 0.95, :data:`kinematics.REACH_FRACTION`; :meth:`paper` restores it). With 0.95 the
    IK samples of a stretched arm end up to 5 % of the arm (34 mm at 1.75 m) short of the
    measured hand: beyond t_d = 30 mm, so Algorithm 1 gives none of them an edge weight, and a
    person with arms a few percent longer than the model's is never reached. Measured on 6
    rendered mild-mismatch recordings (wave, fast circle, crossing arms, 40 frames, 2 seeds):
    elbow 38.8 vs 48.1 mm mean, fail 5.6 vs 8.3 % (with ``alpha_prior``)."""
    alpha_left: tuple[float, float] = eqx.field(static=True, default=kin.ALPHA_BOUNDS_LEFT)
    """Elbow-circle angle range for the left arm. The paper's [-0.2, pi] in its frame; our body
    frame (x = subject's left) is the paper's turned by pi about y, so the range shifts by pi."""
    alpha_right: tuple[float, float] = eqx.field(static=True, default=kin.ALPHA_BOUNDS_RIGHT)
    """Elbow-circle angle range for the right arm (paper: [-pi, 0.2], shifted likewise)."""
    alpha_prior: bool = eqx.field(static=True, default=True)
    """Hold every particle, not only the IK samples, to the alpha range: in the first run of
    each frame a particle whose elbow lies outside it by more than ``alpha_margin`` loses
    ``alpha_penalty`` in log weight (the elbow mirrored across the shoulder-hand line fits a
    nearly straight arm as well). False: the paper (the range bounds the IK samples only).
    Measured on the rendered static pose (elbows bent 0.2 rad): the left elbow 60-90 mm off on
    the mirror arc for the second half of the sequence without it, 6-30 mm with it; on 6 moving
    recordings elbow 38.8 vs 38.9 mm."""
    alpha_margin: float = eqx.field(static=True, default=0.3)
    """Radians beyond the alpha range before the prior applies."""
    alpha_penalty: float = eqx.field(static=True, default=10.0)
    """Log-weight penalty of a particle outside the range (s_g = 10: an edge error worse by 1)."""
    contour_points: int = eqx.field(static=True, default=10)
    """Points per silhouette line; 4 lines (upper arm, forearm) x 2 cameras per particle."""
    angle_noise: float = eqx.field(static=True, default=0.10)
    """Angle noise (rad) at edge error 1 (adaptive) or always (constant: times const_scale).
    With 0.25, a stretched arm's particles moved the hand 20-50 mm in each run: out of t_d,
    where Algorithm 1 weighs by distance alone. 0.10 (with ``noise_floor`` 0.05) against 0.25
    (0.15) on 9 rendered recordings (wave, fast circle, crossing arms, 3 seeds): fail 0.8 vs
    4.9 %, elbow 36.9 vs 37.5 mm; 0.07 gave 40.8 mm."""
    offset_noise: float = eqx.field(static=True, default=0.005)
    """Shoulder-offset noise (m) at edge error 1. The edges say little about the shoulder (the
    upper arm meets a torso of the same shirt colour): with 0.02 the offsets random-walked to the
    cuboid's faces (shoulders 4-7 cm off, the hanging arm then bent to reach the hand); 0.005 gave
    elbow 58 vs 74 mm mean and 0.5 vs 15 init frames on 6 rendered mild-mismatch recordings."""
    still_noise: float = eqx.field(static=True, default=0.03)
    """> 0: while the measured hand is near where the previous estimate put it (stillness
    ``1 - d / still_noise``, 0 beyond), the adaptive noise counts the edge error from that
    stillness times the arm's lowest recent edge error (``still_noise_rise``), not from 0.
    In front of low-contrast clutter an arm's best edge error stays high (0.25-0.30 on the
    rendered static pose) and, proportional to it, the noise random-walks a still arm in a flat
    likelihood; more particles did not help (500: elbow angle std 0.033 vs 0.037 rad). 0: the
    paper's noise, proportional to the edge error. Measured (m): on the rendered static pose, 2
    keys, std of the angles after 10 frames, 0 / 0.03 / 0.05: [0.022, 0.027, 0.005, 0.037] /
    [0.014, 0.021, 0.003, 0.021] / [0.010, 0.023, 0.003, 0.016] rad; on the quick set (wave,
    fast circle, crossing arms, seeds 0-4, 2 keys) elbow 26.7 / 25.2 / 27.2 mm at 30 Hz, 31.7 /
    30.9 / 31.7 mm at 15 Hz, frames > 100 mm 1.7 / 1.2 / 1.7 % at 30 Hz; the edge error's
    floor always counted (no stillness): static [0.012, 0.016, 0.002, 0.015], but 28.7 mm at
    30 Hz and 36.4 mm at 15 Hz."""
    still_noise_rise: float = eqx.field(static=True, default=0.02)
    """Largest rise of the edge-error floor per frame (it follows the error down at once)."""
    still_prior: float = eqx.field(static=True, default=0.03)
    """> 0: while the arm is still (:func:`jaxmocap.tracker._filter.still_arm_weight`, a weight
    w in [0, 1]), every particle's log weight, in every run, loses
    ``0.5 w |theta - theta_prev|^2 / still_prior^2`` (theta: the 4 angles, theta_prev the
    previous estimate's): a transition prior that holds a still arm where it was. Where the
    likelihood is flat (the rotation about a nearly straight upper arm, a hand fixed by the
    distance cue) the resampled cloud otherwise random-walks from frame to frame: with the true
    head and hands in place of the blob tracker's the angles' std was as high (0.030 rad), so
    it is the filter's own drift, not measurement noise. Measured on the rendered static pose
    (5 keys, std after 10 frames, worst of the 4 angles): 0.033 rad without, 0.011 with; on the
    quick set (wave, fast circle, crossing arms, seeds 0-4, 2 keys, 40 frames) elbow 26.3 vs
    26.5 mm at 30 Hz, 31.3 vs 31.2 mm at 15 Hz, hand 23.4 vs 22.7 mm, frames > 100 mm 1.5 vs
    0.8 %; crossing arms with 3 other keys elbow 28.3 vs 30.4 mm, 3.4 vs 3.9 % > 100 mm.
    Counting stillness from the hand's distance to the previous estimate's hand (as
    ``still_noise`` does) held moving arms back: 34.1 mm at 30 Hz (0.05 rad). 0: off (the
    paper)."""
    still_prior_after: int = eqx.field(static=True, default=10)
    """Frames after a fresh start (the first frame, or the person back in view) before the
    still-arm prior applies: held from the start, an arm still while the automatic start
    converges kept that estimate's errors (crossing arms, the right arm still for 7 frames, 15
    runs: elbow 37.4 mm, 8.2 % > 100 mm with it from the start, 28.3 mm, 3.4 % with 10, 30.4
    mm, 3.9 % without the prior)."""
    still_prior_radius: float = eqx.field(static=True, default=0.008)
    """Offset (m) of the measured hand from its running average, across the viewing ray, from
    which on the arm no longer counts as still (stereo places a hand to 1-2 mm across the ray,
    to 5-7 mm along it)."""
    still_prior_smoothing: float = eqx.field(static=True, default=0.3)
    """Weight a of the new measurement in the hand's running average (a hand moving v a frame
    lies v (1 - a) / a, here 2.3 v, from it)."""
    still_prior_edge: float = eqx.field(static=True, default=0.01)
    """Rise of the previous estimate's edge error from the previous images to the new ones from
    which on the arm no longer counts as still (its contour no longer fits: the arm moved,
    though the hand may not have)."""
    coast_velocity: float = eqx.field(static=True, default=0.3)
    """> 0: while an arm's hand has no 3-D measurement (lost, or known only by its viewing ray,
    ``ambiguous_hand``), and so no IK samples (Section VII), its particles are carried on by
    this fraction of the estimate's change over the previous frame before the first run: a
    damped constant-velocity prediction. Without it, a hand that turned ray-only as it reached
    the face at 80 mm a frame was lost: the diffused cloud did not follow, and Algorithm 1 took
    the particles that fitted the ray, an elbow raised beside the head (400 mm off; crossing
    arms, seed 0). 0: the paper (diffusion only). Measured on the quick set (wave, fast circle,
    crossing arms, seeds 0-4, 2 keys, 40 frames, mild mismatch) with 0 / 0.3 / 0.4 / 0.5 /
    0.6: at 30 Hz elbow 31.3 / 26.5 / 27.0 / 26.9 / 26.4 mm, hand 28.2 / 22.7 / 22.4 / 22.7 /
    22.5 mm, frames with the elbow > 100 mm off 3.2 / 0.8 / 0.9 / 1.1 / 0.7 %; at 15 Hz elbow
    32.6 / 31.2 / 31.9 / 31.9 / 32.2 mm. 0.8 and 1.0 overshot (crossing arms at 30 Hz: 6.1 and
    6.0 % of frames > 100 mm against 1.8 % with 0.6). The factor is per frame: a lower one
    suits a lower frame rate (at 15 Hz, crossing arms and fast circle: 33.8 / 35.3 / 38.1 mm
    with 0.3 / 0.6 / 0.9)."""
    coast_max_step: float = eqx.field(static=True, default=0.3)
    """Largest change (rad) of an angle per frame that ``coast_velocity`` carries on (an axis-angle
    estimate switching to its 2 pi complement would otherwise read as a huge velocity)."""
    elbow_prior: float = eqx.field(static=True, default=0.15)
    """> 0: in the first run of each frame every particle's log weight gains the log of a
    transition prior on its elbow, a normal of this standard deviation (m) about the previous
    estimate's elbow mixed with the uniform share ``elbow_prior_floor``
    (:func:`jaxmocap.tracker._filter.elbow_jump_log_prior`). Algorithm 2's samples spread over
    the whole elbow circle, and where the likelihood is flat (a hand in front of the face, its
    edges lost in the face's) those of another mode, the elbow raised beside the head 400 mm
    away, survive in equal weight; they took over 87 % of the cloud (crossing arms, seed 0), and
    when the hand then turned ray-only, with no IK samples to bring the true mode back, the
    estimate jumped to them and stayed 190-400 mm off for the rest of the sequence. Measured
    on the quick set (wave, fast circle, crossing arms, 40 frames, mild mismatch, 2 keys), with
    the blob tracker's turning prediction: seeds 0-9 elbow 27.1 mm at 30 Hz and 29.9 mm at
    15 Hz with it, 30.0 and 32.7 mm without; seeds 0-4 with 0.10 / 0.15 / 0.25 m: 27.1 / 27.0 /
    26.5 mm at 30 Hz, 30.0 / 29.8 / 29.8 mm at 15 Hz. 0: off (the paper)."""
    elbow_prior_floor: float = eqx.field(static=True, default=0.05)
    """The uniform share of the elbow prior: the largest penalty is log(1 / floor) (3.0 for 0.05,
    an edge error worse by 0.3 at s_g = 10), so a jump the edges clearly prefer still happens."""
    elbow_prior_after: int = eqx.field(static=True, default=3)
    """Frames after a fresh start before the elbow prior applies (the automatic start moves the
    elbow far in its first frames)."""
    noise_floor: float = eqx.field(static=True, default=0.05)
    """Adaptive noise never goes below this fraction of the full noise."""
    constant_noise_scale: float = eqx.field(static=True, default=0.5)
    """The constant-noise alternative uses this fraction of the full noise."""
    anneal: tuple[float, ...] = eqx.field(static=True, default=(1.0, 0.6, 0.4, 0.25))
    """Noise scale per annealing run (Deutscher et al. 2000: shrinking search each layer)."""
    ik_noise: float = eqx.field(static=True, default=0.02)
    """Small angle noise (rad) added to IK-sampled particles."""
    shoulder_search: int = eqx.field(static=True, default=9)
    """Candidate heights of the shoulders (vertical offsets within ``shoulder_search_range``) of
    the shoulder-height search; 0: off (the paper: the IK samples take the previous estimate's
    offset). Each frame, for each candidate, both arms are solved through their measured hands
    at ``shoulder_search_alphas`` elbow angles and the best edge error kept; the running mean
    of these profiles, weighted by how far the upper arms are raised, places the shoulders of
    the IK samples and (``shoulder_search_sigma``) holds all particles near that height
    (``jaxmocap.tracker._filter.shoulder_frame_profile``). The edges alone do not hold the
    height: the elbow swings in depth to make up for it. Measured on 60 rendered mild-mismatch
    recordings (wave, fast circle, crossing arms, seeds 0-9, 2 keys each, 40 frames): elbow
    30.5 vs 34.9 mm mean, worst automatic start 2 vs 40 frames, fail 4.3 vs 4.4 %; 17
    candidates x 16 angles gave 29.6 mm at 2.5 times the search's cost (+1.0 vs +2.5 ms a frame
    for both arms, one core), 9 x 8 31.9 mm."""
    shoulder_search_range: float = eqx.field(static=True, default=0.04)
    """The candidate heights span this far (m) above and below the body model's shoulder
    (within the offset cuboid)."""
    shoulder_search_alphas: int = eqx.field(static=True, default=12)
    """Elbow angles (alpha over the arm's range) tried per candidate height."""
    shoulder_search_memory: float = eqx.field(static=True, default=0.9)
    """Weight of the previous frames in the running profile (0.9: about 10 frames with a raised
    upper arm)."""
    shoulder_search_sigma: float = eqx.field(static=True, default=0.01)
    """> 0: in the first run of a frame every particle's log weight loses
    ``0.5 ((o_y - y*) / sigma)^2``, y* the search's height (the edge cue alone prefers no height
    strongly enough to keep particles there: 0.02 in edge error is a weight ratio of 0.8);
    0: only the IK samples take y*. Measured as above: 0 / 0.005 / 0.01 / 0.02 m gave elbow
    31.4 / 30.8 / 30.3 / 30.3 mm."""
    estimate: str = eqx.field(static=True, default="mode")
    """'mode': weighted mean of the particles near the best one (elbow within mode_radius);
    'mean': weighted mean of all particles."""
    mode_radius: float = eqx.field(static=True, default=0.05)
    """Elbow distance (m) that counts as the same mode for the 'mode' estimate."""
    elbow_min: float = eqx.field(static=True, default=-2.8)
    """Elbow angle limits (theta4 <= 0, fully folded is not human)."""
    elbow_max: float = eqx.field(static=True, default=0.0)
    ambiguous_hand: str = eqx.field(static=True, default="ray")
    """A hand the blob tracker locates in the image but not in depth (overlapping the face or the
    other hand; ``FrameObservation.hands_ray_only``): 'ray' keeps the distance cue with the
    distance from its viewing ray (the depth comes from the arm's edges and kinematics), 'ignore'
    drops the cue as for an unmeasured hand. Measured on the rendered cross_arms (right hand in
    front of the face, 40 frames, seeds 0-2, mild mismatch): hand error 25 mm with 'ray', 90 mm
    with 'ignore' (elbow 52 vs 58 mm)."""

    # Relaxations for gradient-based studies (jaxmocap.tracker.tracking_loss); the defaults are
    # the paper's exact algorithm.
    fusion_softness: float = eqx.field(static=True, default=0.0)
    """0: Algorithm 1 step 3's hard test |p_h - f_d(s)| < t_d. > 0: a logistic step of this width
    (m) in the distance, so the result depends smoothly on t_d."""
    ik_gate: str = eqx.field(static=True, default="exact")
    """'exact': round(ik_fraction P) particles of run 1 are IK samples. 'soft': slot k is an IK
    sample with gate sigmoid(ik_fraction P - k - 1/2) (a relaxation: differentiable in
    ik_fraction, equal to 'exact' up to the one slot at the boundary)."""
    resampling: str = eqx.field(static=True, default="systematic")
    """'systematic' (indices carry no gradient), or 'soft' (Karkus et al. 2018: draw from
    a w + (1 - a) / P and carry w / q as importance weights, so gradients reach the weights)."""
    soft_resampling_mix: float = eqx.field(static=True, default=0.5)
    """The mixing a of 'soft' resampling."""

    def __check_init__(self):
        if self.fusion not in FUSIONS:
            raise ValueError(f"TrackerConfig.fusion must be one of {FUSIONS}, got {self.fusion!r}")
        if self.noise not in NOISES:
            raise ValueError(f"TrackerConfig.noise must be one of {NOISES}, got {self.noise!r}")
        if self.shoulder not in SHOULDERS:
            raise ValueError(f"TrackerConfig.shoulder must be one of {SHOULDERS}, got {self.shoulder!r}")
        if self.estimate not in ("mode", "mean"):
            raise ValueError(f"TrackerConfig.estimate must be 'mode' or 'mean', got {self.estimate!r}")
        if self.num_particles < 2 or self.num_runs < 1:
            raise ValueError("TrackerConfig needs num_particles >= 2 and num_runs >= 1")
        if not 0.0 <= self.ik_fraction <= 1.0:
            raise ValueError(f"TrackerConfig.ik_fraction must be in [0, 1], got {self.ik_fraction}")
        if len(self.anneal) < self.num_runs:
            raise ValueError(f"TrackerConfig.anneal needs {self.num_runs} entries, got {len(self.anneal)}")
        if self.contour_points < 1:
            raise ValueError("TrackerConfig.contour_points must be >= 1")
        if self.ik_gate not in IK_GATES:
            raise ValueError(f"TrackerConfig.ik_gate must be one of {IK_GATES}, got {self.ik_gate!r}")
        if self.resampling not in RESAMPLINGS:
            raise ValueError(f"TrackerConfig.resampling must be one of {RESAMPLINGS}, got {self.resampling!r}")
        if not 0.0 < self.soft_resampling_mix <= 1.0:
            raise ValueError(f"TrackerConfig.soft_resampling_mix must be in (0, 1], got {self.soft_resampling_mix}")
        if self.ambiguous_hand not in AMBIGUOUS_HANDS:
            raise ValueError(
                f"TrackerConfig.ambiguous_hand must be one of {AMBIGUOUS_HANDS}, got {self.ambiguous_hand!r}"
            )
        if self.shoulder_search == 1 or self.shoulder_search < 0:
            raise ValueError(f"TrackerConfig.shoulder_search must be 0 (off) or >= 2, got {self.shoulder_search}")
        if self.shoulder_search and (self.shoulder_search_alphas < 1 or not self.shoulder_search_range > 0
                                     or not 0.0 <= self.shoulder_search_memory < 1.0
                                     or self.shoulder_search_sigma < 0):  # fmt: skip
            raise ValueError(
                "TrackerConfig: the shoulder search needs shoulder_search_alphas >= 1, shoulder_search_range > 0, "
                f"0 <= shoulder_search_memory < 1 and shoulder_search_sigma >= 0; got {self.shoulder_search_alphas}, "
                f"{self.shoulder_search_range}, {self.shoulder_search_memory}, {self.shoulder_search_sigma}"
            )
        if self.still_prior < 0 or (self.still_prior > 0 and not (
                self.still_prior_radius > 0 and self.still_prior_edge > 0 and 0 < self.still_prior_smoothing <= 1
                and self.still_prior_after >= 0)):
            raise ValueError("TrackerConfig: still_prior must be >= 0, and with it still_prior_radius > 0, "
                             "still_prior_edge > 0, 0 < still_prior_smoothing <= 1 and still_prior_after >= 0; got "
                             f"{self.still_prior}, {self.still_prior_radius}, {self.still_prior_edge}, "
                             f"{self.still_prior_smoothing}, {self.still_prior_after}")
        if self.still_noise < 0 or self.still_noise_rise < 0:
            raise ValueError(f"TrackerConfig.still_noise and still_noise_rise must be >= 0, got {self.still_noise}, "
                             f"{self.still_noise_rise}")
        if not (self.coast_velocity >= 0 and self.coast_max_step > 0):
            raise ValueError(f"TrackerConfig needs coast_velocity >= 0 and coast_max_step > 0, got "
                             f"{self.coast_velocity}, {self.coast_max_step}")
        if self.elbow_prior < 0 or (self.elbow_prior > 0 and not (0 < self.elbow_prior_floor < 1
                                                                   and self.elbow_prior_after >= 0)):
            raise ValueError("TrackerConfig: elbow_prior must be >= 0, and with it 0 < elbow_prior_floor < 1 and "
                             f"elbow_prior_after >= 0; got {self.elbow_prior}, {self.elbow_prior_floor}, "
                             f"{self.elbow_prior_after}")
        if self.fusion_softness < 0:
            raise ValueError(f"TrackerConfig.fusion_softness must be >= 0, got {self.fusion_softness}")

    @classmethod
    def paper(cls, **changes) -> "TrackerConfig":
        """The algorithm as printed in Azad et al. (2008), where this configuration's defaults
        depart from it: the 0.95 reach clamp, the alpha range bounding the IK samples only, the
        weighted mean of all particles as the estimate, no use of a hand known only by its
        viewing ray, no shoulder-height search, noise proportional to the edge error alone, no
        motion prediction while a hand is not measured, no still-arm prior and no elbow prior. ``changes``
        override fields as in the constructor."""
        paper = {"reach_fraction": kin.REACH_FRACTION, "alpha_prior": False, "estimate": "mean",
                 "ambiguous_hand": "ignore", "shoulder_search": 0, "still_noise": 0.0,
                 "coast_velocity": 0.0, "still_prior": 0.0, "elbow_prior": 0.0}  # fmt: skip
        return cls(**{**paper, **changes})

    @property
    def num_ik_particles(self) -> int:
        return int(round(self.ik_fraction * self.num_particles)) if self.ik_sampling else 0


class FilterParams(NamedTuple):
    """The continuous parameters of the arm filter as arrays, so they can be traced: pass them to
    :func:`jaxmocap.tracker.tracker_step` / ``track_arms`` (``params=``) to differentiate with
    respect to them. By default they are taken from the :class:`TrackerConfig`."""

    t_d: Float[Array, ""]
    s_g: Float[Array, ""]
    s_d: Float[Array, ""]
    angle_noise: Float[Array, ""]
    """The adaptive-noise gain: angle noise (rad) at edge error 1."""
    offset_noise: Float[Array, ""]
    ik_fraction: Float[Array, ""]
    """Only differentiable with ``ik_gate='soft'``; with 'exact' the count comes from the config."""


def filter_params(config: TrackerConfig, dtype=jnp.float32) -> FilterParams:
    """The :class:`FilterParams` of a configuration."""
    return FilterParams(*(jnp.asarray(getattr(config, f), dtype) for f in FilterParams._fields))
