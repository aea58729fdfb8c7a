"""`FitConfig`: every weight and threshold of the fit, with its meaning and unit.

The objective per frame is a sum of squared residuals (Levenberg-Marquardt minimises their squared norm):

- reprojection: for each keypoint with weight w (its score, 0 when missing or below ``min_score``),
  ``sqrt(w) * rho(e)`` where ``e`` is the 2D error in pixels and ``rho`` the Cauchy (Lorentzian) robust loss of
  scale ``robust_scale_px``: an outlier far away pulls with bounded force;
- pose prior: ``prior_weight * delta`` per joint rotation (axis-angle from the rest pose, radians), with joint-type
  multipliers: the spine, neck and clavicles are stiffer than the limbs, knees, elbows and hips are light along
  their flexion, and the twist of a limb about its own bone (which no keypoint observes) is held near rest;
- joint limits: knees and elbows bend one way: their rotation is a hinge about an axis found from the skeleton,
  off-axis parts weigh ``hinge_weight``, and flexion below 0 or above ``max_flexion_deg`` weighs ``limit_weight``;
- joint limits also bound the hips (flexion -20..125 degrees, abduction -25..60) and the arms (an upper arm may not
  point within 35 degrees of straight backward), all measured from a straight standing pose;
- temporal smoothness: while tracking, ``velocity_weight`` pulls each frame toward the prediction from the previous
  two frames (constant velocity); the whole-sequence solve then penalises every joint's acceleration
  (``accel_scale``, robust beyond ``accel_robust`` times it, weighed by the measured noise, then per unknown by
  how much it moves: ``accel_adapt``) over all frames at once;
- the learned prior: the directions of the limb bones, pelvis, shoulders, torso and head are pulled toward what the
  prior (`solver.prior`) predicts from the keypoints, each weighed by its predicted uncertainty
  (``learned_prior_weight``), and more where the keypoints carry a detector's slow error (``slow_error``);
- noise: the reprojection term is weighed by the noise level measured on the track (``noise_weighting``), so that
  clean tracks lean on the data and noisy ones on the priors.

Weights are relative to a 1-pixel reprojection error. Lengths are in the skeleton's units (bone lengths are those
of the skeleton, optionally scaled by `FitConfig.height`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

# fields read only by host code (the whole-sequence solve's numpy code; the target's scaling): they do not shape the
# compiled programs, so changing them (``monocap fit --smooth``, ``--height``) compiles nothing (`FitConfig.traced`)
HOST_SIDE = (
    "accel_scale",
    "accel_robust",
    "accel_noise_weighting",
    "accel_adapt",
    "smoothing",
    "contact_speed",
    "contact_robust",
    "learned_prior_weight",
    "slow_error",
    "height",  # scales the target skeleton's lengths, which the compiled solves take as an argument
)


@dataclass(frozen=True)
class FitConfig:
    """Options of `solver.fit`.

    Attributes:
        min_score: keypoints with a score below this get no weight.
        min_keypoints: frames with fewer weighted keypoints than this are bridged from their neighbours and flagged.
        robust_scale_px: Cauchy loss scale in pixels (errors much larger count as outliers).
        prior_weight: pull of every joint rotation toward the rest pose, per radian.
        hinge_weight: pull of the off-axis rotation of knees and elbows toward zero, per radian.
        limit_weight: penalty per radian of knee/elbow flexion outside [0, max_flexion_deg].
        max_flexion_deg: largest knee/elbow flexion allowed without penalty, degrees.
        velocity_weight: tracking: pull toward the constant-velocity prediction, per radian (or per skeleton unit /
            ``bone_scale`` for the root translation).
        smooth_cutoff_hz: the whole-sequence solve low-passes its root-rotation anchors with a zero-phase
            Butterworth filter of this cutoff (their residual acceleration is part of the penalty, so the cutoff only
            sets how small the root's increments are).
        accel_scale: the whole-sequence solve (`solver.sequence`): the joint acceleration, rad/s^2 (bone lengths/s^2
            for the root), that weighs as much as a 1-pixel reprojection error on a track with 2 px of noise;
            smaller is smoother.
        accel_robust: the acceleration penalty is Cauchy's robust loss of this scale (in units of ``accel_scale``):
            quadratic for the small accelerations noise makes, growing only logarithmically beyond about
            ``accel_robust * accel_scale``, so that sudden moves are kept sharp while the noise is smoothed; 0 makes
            it quadratic.
        accel_noise_weighting: weigh the acceleration penalty by ``(measured noise / 2 px) ** accel_noise_weighting``
            (clipped to [1/256, 9]): the penalty weighs 8 times as much on a track with 4 px of noise as on one with
            2 px, a tenth at 0.9 px, and on a clean track as little as a 256th (an acceleration scale 16 times as
            large); 0 turns it off. With the data's ``noise_weighting`` the maximum a posteriori weighting would be
            1.5 (the two summing to 2); the default smooths clean tracks less than that and noisy ones more.
        accel_adapt: solve the whole sequence a second time with each unknown's acceleration weight scaled by how
            little it moved in the first solve, measured over a moving window of 2 s (`solver.sequence.
            adapted_weights` with this spread: unknowns at the median level get ``accel_adapt^2`` times the weight,
            still ones up to 16 times, the most moving ones down to a sixteenth); 0 solves once with one weight for
            all.
        smoothing: the user's multiplier of the acceleration penalty's weight (``monocap fit --smooth``): 1 as
            tuned on the round trip, larger for slow, steady motions (less jitter), smaller for quick periodic
            limb swings such as walking (`benchmarks/accuracy/smoothing.py`); 0 skips the temporal solve (the per-frame
            solves as tracked: every keypoint's noise shows; no foot contacts either). It weighs the
            small accelerations (noise) more; a large one (a sudden move, beyond the robust threshold, which moves
            down as the weight grows) pulls as before.
        contact_speed: the whole-sequence solve holds a foot still where its keypoints (the ankle, or the heel and
            toes) stand still in the image (`solver.contacts`): their speed there, in bone lengths
            (`BodyModel.bone_scale`) per second, that weighs as much as a 1-pixel reprojection error; 0 turns the
            contact term off.
        contact_robust: the contact term is Cauchy's robust loss of this scale (in those units) on each held
            frame pair's weighted displacement: a foot that truly moves while its image stands still (swung
            straight toward the camera) is pulled with bounded force; 0 makes it quadratic.
        noise_weighting: weigh the reprojection term by ``(2 px / measured noise) ** noise_weighting`` (clipped to
            [1/9, 16]; 0 turns it off, 2 is the maximum a posteriori weighting): the noise level is measured on the
            track (what the 2D prefilter removes), so that the priors, limits and the whole-sequence smoothing
            (whose weights are set for 2 px of noise) count less on clean tracks and more on noisy ones; the
            tracking pull keeps its weight relative to the data.
        tracking: run the frame-to-frame tracking pass (per frame, the better of it and the independent solve is
            kept); without it the independent per-frame solves go straight to the temporal solve.
        bidirectional: track twice, from the first keyframe and (backward) from the last one: a limb that tracking
            carried into a wrong depth in one direction is usually right in the other; per frame the better is kept.
        tracking_steps: Levenberg-Marquardt steps per frame while tracking (warm-started, so few are needed).
        init_steps: steps for each start of the multi-start initialisation.
        height: target stature in metres (scales the skeleton's bone lengths); None keeps the skeleton's own.
        fix_swaps: detect and undo left/right swaps of the detector before fitting.
        learned_prior_weight: pull of the fitted keypoints' directions (limb bones, pelvis, shoulders, torso, head:
            `solver.prior.bones`) toward the learned prior's (`solver.prior`), per squared unit-vector difference
            (about radians squared) at the prior's own predicted uncertainty of one radian: each direction weighs
            this over its predicted angular variance, so confident predictions pull harder; 0 turns the prior off.
        slow_error: a keypoint detector's slow error (per axis, as a fraction of the body's size in the image):
            the part of its error that lingers over many frames, which no low-pass removes and which the per-frame
            fits absorb as depth, so the noise the prefilter measures misses it. The prior's weights grow by the
            ratio of the two errors' variances to the measured noise's (`solver.prior_term.slow_gain`).
            The default is a learned detector's (chosen on the validation subject's detector-noise captures);
            0 for keypoints without it (markers, synthetic projections with white noise only).
        prefilter_hz: cutoff of a zero-phase Butterworth low-pass applied to the 2D keypoints before the fit
            (detector noise is white; human motion is mostly below 6 Hz); 0 disables it.
        start_damping: Levenberg-Marquardt's damping at the first step of the solves that start from a hypothesis
            to keep: each facing of the multi-start and each tracking prediction (the trust region adapts it from
            there; `solver.descent.DampedTrustRegion`). The other per-frame solves (independent frames, focal
            candidates) start at optimistix's default of 1, free to move.
        chunk: frames per compiled tracking call (sequences are padded to a multiple, and the padding is solved too:
            small chunks waste little on short clips; the scan compiles once whatever the count of calls).
    """

    min_score: float = 0.3
    min_keypoints: int = 6
    robust_scale_px: float = 30.0
    prior_weight: float = 10.0
    hinge_weight: float = 10.0
    limit_weight: float = 2000.0
    max_flexion_deg: float = 150.0
    velocity_weight: float = 8.0
    smooth_cutoff_hz: float = 6.0
    accel_scale: float = 1.75
    accel_robust: float = 4.0
    accel_noise_weighting: float = 3.0
    accel_adapt: float = 2.0
    smoothing: float = 1.0
    contact_speed: float = 0.0625
    contact_robust: float = 3.0
    noise_weighting: float = 0.5
    tracking: bool = True
    bidirectional: bool = True
    tracking_steps: int = 20
    init_steps: int = 40
    height: float | None = None
    fix_swaps: bool = True
    learned_prior_weight: float = 1.0
    slow_error: float = 0.02
    prefilter_hz: float = 8.0
    start_damping: float = 1e4
    chunk: int = 16

    def traced(self) -> FitConfig:
        """This config with the `HOST_SIDE` fields at their defaults: what the compiled solves depend on (their key
        in the process and on disk)."""
        return replace(self, **{name: getattr(FitConfig, name) for name in HOST_SIDE})
