"""Typed configuration of the odometry pipeline (dataclasses, YAML loading, unknown keys rejected).

A YAML file mirrors the nesting of :class:`OdometryConfig`; every key is optional and keys that do
not exist are a :class:`~omnivo.errors.ConfigError` naming the key::

    matching:
      face_size: 160
    lifting:
      filter: false          # the uncertainty ablation
    map:
      voxel_size: 0.03
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Mapping, Sequence

from omnivo.config import from_dict, load_yaml, merge, settings_overrides
from omnivo.errors import ConfigError
from omnivo.mapping.tsdf import MapConfig

from .place_recognition import DescriptorConfig

__all__ = ["OdometryConfig", "from_dict", "load_config"]


@dataclass
class FlowConfig:
    """Dense optical flow run on each cubemap face."""

    method: str = "dis"
    """Flow backend name (``omnivo.vo.flow.flow_backends()``)."""
    preset: str = "ultrafast"
    """OpenCV DIS preset: ``ultrafast``, ``fast`` or ``medium``."""


@dataclass
class MatchingConfig:
    """Cubemap projection, keypoint selection and the forward-backward check."""

    face_size: int = 0
    """Cubemap face side in pixels; 0 = the ERP's angular resolution at the face centre."""
    face_fov_deg: float = 110.0
    """Field of view of each face (> 90° makes neighbouring faces overlap; keypoints are picked
    only inside the face's own 90° core, so a match may leave the core and stay on the face)."""
    blur_sigma_px: float = 1.0
    """Gaussian smoothing (ERP pixels) of the grey image before keypoints and flow: sensor noise
    makes spurious corners and biases the flow in weakly textured regions (0 = off)."""
    grid_cells: int = 12
    """Keypoint grid per face side: one keypoint (best corner score) per cell."""
    min_corner_score: float = 1e-4
    """Minimum Shi-Tomasi score (min eigenvalue of the structure tensor, image in [0, 1])."""
    corner_block_size: int = 5
    """Window (px) of the structure tensor."""
    flow_scale: float = 0.5
    """Resolution of the dense flow relative to the faces (the refinement runs at full resolution)."""
    flow_max_size: int = 128
    """Flow faces (``flow_scale`` × the face) larger than this many pixels are halved until they fit,
    at most as many times as the flow backend can keep its resolution (DIS: its finest scale is
    lowered as much, so it estimates on the same pyramid level but builds none finer); 0 = never.
    1024×512: six 233-pixel faces 4.3 ms, halved 2.8 ms; 512×256 (116-pixel flow faces) is not halved."""
    refine_window: int = 15
    """Lucas-Kanade window (px) refining each match at its keypoint; 0 = use the dense flow as is."""
    refine_levels: int = 0
    """Pyramid levels of the refinement (0 = the face resolution only)."""
    refine_backward: bool = True
    """Refine the backward flow of the check too (off: faster, fewer matches pass, more keyframes)."""
    fb_threshold_px: float = 0.75
    """Maximum forward-backward round-trip error (face pixels)."""
    min_keypoints: int = 30
    """A frame with fewer keypoints over all faces is texture-less (tracking is not attempted)."""


@dataclass
class LiftingConfig:
    """Lifting matches to 3D and the uncertainty filter of the paper."""

    filter: bool = True
    """Drop points whose depth uncertainty is too high (False = the ablation)."""
    max_depth_sigma_m: float = 1.0
    """Maximum depth standard deviation (m), σ_r = |∂r/∂d| · σ_d."""
    max_relative_depth_sigma: float = 0.2
    """Maximum relative depth σ, σ_r / r."""
    min_kept: int = 100
    """When fewer points pass the filter, the ``min_kept`` valid points of lowest σ_r / r are kept
    (far-only views are then tracked with their best depth instead of being lost)."""
    min_depth_m: float = 0.1
    """Points closer than this are dropped (always, also without the filter)."""
    max_depth_m: float = 100.0
    """Points farther than this are dropped (always)."""
    match_sigma_px: float = 0.2
    """Standard deviation of a match's direction, in ERP pixels (sets the across-ray covariance): the
    core of the match errors, whose heavy tail the robust kernel and the inlier threshold handle."""
    min_disparity_sigma_px: float = 0.1
    """Floor of the disparity uncertainty (px) used in the covariance."""
    edge_noise_sigmas: float = 3.0
    """A ray's four depth neighbours count as straddling a depth edge when their spread exceeds a
    surface at 80° incidence plus this many relative depth σ (σ_r / r): without the noise term, far
    points whose disparity is a pixel or two were all taken for edges (0 = geometry only)."""


@dataclass
class AlignmentConfig:
    """RANSAC over 3-point Kabsch, then robust weighted least squares on SE(3)."""

    ransac_iterations: int = 200
    """Number of 3-point hypotheses (fewer when the inlier ratio allows, see ``ransac_confidence``)."""
    ransac_confidence: float = 0.999
    """Stop early once this probability of an all-inlier sample is reached."""
    inlier_chi2: float = 70.9
    """Inlier threshold on the squared Mahalanobis residual: 8.4 σ, so that matches off by up to
    ≈ 1.7 px (the heavy tail of the match errors) stay inliers and are down-weighted by the robust
    kernel rather than dropped."""
    min_inliers: int = 20
    """Fewer inliers = tracking failure."""
    robust_loss: Literal["huber", "cauchy", "none"] = "cauchy"
    """``huber``, ``cauchy`` or ``none`` (on the Mahalanobis residual)."""
    robust_scale: float = 2.0
    """Kernel width in Mahalanobis units (with the 0.2 px match σ: weight ½ at 0.4 px across the ray)."""
    iterations: int = 10
    """Gauss-Newton iterations of the refinement."""
    weighting: Literal["covariance", "uniform"] = "covariance"
    """``covariance`` (each point's ray-shaped covariance) or ``uniform`` (isotropic
    ``uniform_sigma_m`` for every point: plain distances between matched 3D points, an ablation)."""
    uniform_sigma_m: float = 0.05
    """Point σ of the ``uniform`` weighting (sets the RANSAC inlier distance and the covariance)."""
    covariance: Literal["sandwich", "hessian"] = "sandwich"
    """Pose covariance: ``sandwich`` (the robust M-estimator's A⁻¹ B A⁻¹, consistent for any kernel)
    or ``hessian`` (H⁻¹ of the weighted normal equations; a kernel narrower than the errors inflates it)."""
    scale_covariance: bool = True
    """With ``covariance: hessian``: scale it by the a-posteriori variance factor when that exceeds 1."""
    seed: int = 0
    """Seed of the RANSAC sampler (runs are reproducible)."""
    residuals: Literal["points", "disparity", "auto"] = "points"
    """``points``: the pose of the 3D–3D least squares above.  ``disparity``: that pose refined on
    its inliers in the stereo's own measurements, both frames' disparities and the matched ray's
    direction, with the points' depths estimated alongside (:mod:`omnivo.vo.disparity_alignment`;
    a point's weight then does not depend on its own noisy depth).  ``auto``: either, alignment by
    alignment, by ``auto_relative_sigma`` (the 3D–3D weighting bias grows with the relative depth noise)."""
    disparity_iterations: int = 5
    """Gauss-Newton iterations of the ``disparity`` refinement."""
    auto_relative_sigma: float = 0.17
    """``auto``: ``disparity`` on an alignment whose inliers' median relative depth σ (σ_r / r of the
    current frame's points) exceeds this, ``points`` on the others (0.17: between the indoor and the
    outdoor loop renders, README "Either residuals, by the depth noise")."""


@dataclass
class PhotometricConfig:
    """Direct photometric refinement of each alignment (:mod:`omnivo.vo.photometric`): the
    reference frame's high-gradient pixels, lifted with its depth, are warped into the current
    frame's ERP image and the pose (plus an affine brightness change) is refined by robust
    Gauss-Newton from the 3D–3D result."""

    enabled: bool = True
    """Refine (False = the 3D–3D alignment alone, as in the paper)."""
    blur_sigma_px: float = 1.0
    """Gaussian smoothing (ERP pixels) of the grey images (float, not quantised)."""
    cell_px: int = 6
    """One pixel per cell of this size (ERP pixels): the strongest gradient in the cell."""
    max_points: int = 1500
    """At most this many pixels, the strongest gradients among the cells' best (0 = no limit): fewer
    pixels to warp in cluttered scenes."""
    min_gradient: float = 2.0
    """Minimum gradient magnitude (grey levels per pixel, images in [0, 255])."""
    max_abs_lat_deg: float = 80.0
    """Pixels nearer the poles than this are not used (the ERP is singular there)."""
    max_depth_spread: float = 0.05
    """A pixel whose depth neighbourhood (``edge_window_px``) spreads more than this fraction of its
    depth (plus ``depth_noise_sigmas`` relative depth σ) is near a depth edge and is not used."""
    edge_window_px: int = 3
    """Side of that neighbourhood (near an occluding edge the smoothed grey value mixes two surfaces
    that move differently; a larger window leaves fewer usable pixels in cluttered scenes)."""
    depth_noise_sigmas: float = 3.0
    """Stereo noise allowed in that spread, in relative depth σ (σ_r / r)."""
    iterations: int = 2
    """Gauss-Newton iterations (fewer when the step is small): from the 3D–3D result it converges in two."""
    robust_scale: float = 2.0
    """Cauchy kernel width in units of the residual σ."""
    min_noise_grey: float = 0.5
    """Floor of the image noise σ (grey levels); the σ itself is estimated from the residuals."""
    max_correction_m: float = 0.05
    """A refinement that moves the translation more than this from the 3D–3D result is rejected …"""
    max_correction_deg: float = 1.0
    """… or the rotation more than this."""
    min_points: int = 300
    """Fewer usable pixels: the 3D–3D result is kept."""
    covariance_scale: float = 1.0
    """Factor on the photometric sandwich covariance before it is fused with the 3D–3D one (its
    relative weight)."""


@dataclass
class KeyframeConfig:
    """When the current frame becomes the new keyframe, and the extra edges."""

    min_inlier_ratio: float = 0.5
    """New keyframe when inliers / keyframe keypoints falls below this."""
    max_translation_m: float = 0.5
    """New keyframe when the motion from the keyframe exceeds this translation …"""
    max_rotation_deg: float = 15.0
    """… or this rotation."""
    extra_edges: int = 2
    """A new keyframe is also aligned to this many previous keyframes (loop-free extra edges)."""
    consecutive_edge: bool = True
    """Also align every frame to the previous frame (constrains frame-to-frame motion)."""


@dataclass
class TrackingConfig:
    """Gate of the alignments against the predicted motion (repetitive texture across a long baseline
    can align a whole texture period off with many inliers)."""

    gate_translation_m: float = 0.1
    """An alignment whose translation differs more than this from the prediction is rejected …"""
    gate_rotation_deg: float = 3.0
    """… or whose rotation does (both grow with the number of frames since the last tracked one)."""


@dataclass
class PoseGraphConfig:
    """GTSAM pose graph optimised incrementally with ISAM2."""

    robust_kernel: Literal["huber", "cauchy", "none"] = "huber"
    """``huber``, ``cauchy`` or ``none`` on the between factors (whitened units)."""
    robust_scale: float = 3.0
    """Kernel width in whitened units."""
    prior_sigma: float = 1e-6
    """Standard deviation of the prior on the first pose (rad and m)."""
    fallback_sigma_rot_deg: float = 5.0
    """Rotation σ of a constant-velocity edge added for a lost frame."""
    fallback_sigma_trans_m: float = 0.2
    """Translation σ of a constant-velocity edge added for a lost frame."""
    min_sigma_rot_deg: float = 0.005
    """Floor of the rotation σ of an alignment edge (keeps ISAM2 well conditioned)."""
    min_sigma_trans_m: float = 0.0002
    """Floor of the translation σ of an alignment edge."""
    relinearize_threshold: float = 0.01
    """ISAM2 relinearisation threshold."""
    marginalise_after_keyframes: int | None = 10
    """Retired poses (``PoseGraph.retire``: the frames between two keyframes, the keyframes no edge
    can reach any more) leave ISAM2 this many keyframes later: marginalised, then kept relative to
    their keyframe (or where they were), so the graph stays bounded (None = keep every pose a graph
    variable).  It changes the trajectory a little (300 frames of an outdoor render: up to 0.64 mm;
    retiring frames only, after 1 keyframe up to 21 mm, 4: 4 mm, 10: 0.09 mm, 20: 0.6 mm)."""
    final_batch: bool | None = None
    """At the end of ``omnivo run``, optimise every pose and edge of the run in one graph
    (Levenberg-Marquardt from the incremental estimate, :mod:`omnivo.vo.final_batch`) and write that
    trajectory and map: True, False, or None = when the run closed a loop (on six revisiting renders with
    loops: ATE −1 to −9 %, RTE −12 to +6 %; where no loop closed, the batch of the chain moved ATE by −12
    to +10 %, so such a run keeps its incremental result; README, Loop closure)."""
    final_batch_max_iterations: int = 100
    """Most Levenberg-Marquardt iterations of the final batch."""

    def __post_init__(self):
        if self.final_batch_max_iterations < 1:
            raise ConfigError("pose_graph.final_batch_max_iterations: must be ≥ 1")


@dataclass
class ResolutionConfig:
    """The image widths the stereo and the tracker work at: a wider sequence is downscaled by the
    smallest power of two that brings it to the width or below (``omnivo.stereo.resolution``)."""

    stereo_max_width: int = 0
    """Widest ERP the stereo backend matches (px; 0 = the images' own): a wider pair is matched
    downscaled and its disparity upsampled edge-aware, guided by the full-resolution bottom image."""
    tracking_max_width: int = 0
    """Widest ERP the tracker (keypoints, flow, lifting, photometric refinement) works on (px; 0 = the
    images' own): a wider bottom image and its stereo are downscaled for it (the map still fuses the
    full-resolution depth)."""

    def __post_init__(self):
        for key in ("stereo_max_width", "tracking_max_width"):
            if getattr(self, key) < 0:
                raise ConfigError(f"resolution.{key}: must be ≥ 0 (0 = the images' own width)")


PARALLEL_STEREO_MIN_WIDTH = 1024
"""Images at least this wide get :data:`PARALLEL_STEREO_WORKERS` stereo workers by default: there a
frame's stereo costs about twice its tracking, so one stereo thread left a core half idle (1024×512,
loaded 2-core machine: 159 → 124 ms per frame, outputs identical); at 512×256 the two cost about the
same and a second stereo thread only added CPU time (+5 %, the frame time 3 % longer)."""

PARALLEL_STEREO_WORKERS = 2
"""Stereo workers of the automatic choice for wide images (one per core of a 2-core machine)."""


@dataclass
class PipelineConfig:
    """How ``omnivo run`` spreads a frame's work over threads (:mod:`omnivo.vo.stream`); the outputs
    do not depend on it."""

    stereo_workers: int = 0
    """Frames whose stereo is computed at once, each in its own thread with its own backend instance,
    while the tracker works on the current frame (for a backend that overlaps tracking; one that
    keeps every core busy itself runs in the tracker's thread).  0 = automatic:
    :data:`PARALLEL_STEREO_WORKERS` for images :data:`PARALLEL_STEREO_MIN_WIDTH` px wide or wider, else 1."""

    def __post_init__(self):
        if self.stereo_workers < 0:
            raise ConfigError("pipeline.stereo_workers: must be ≥ 0 (0 = automatic)")

    def workers(self, width: int) -> int:
        """The stereo workers for images ``width`` px wide."""
        if self.stereo_workers:
            return self.stereo_workers
        return PARALLEL_STEREO_WORKERS if width >= PARALLEL_STEREO_MIN_WIDTH else 1


@dataclass
class LoopConfig:
    """Loop closure and relocalisation (:mod:`omnivo.vo.loops`): place recognition over keyframes,
    verification by the 3D–3D alignment and the photometric refinement, a χ² gate against the
    relative pose the graph predicts."""

    enabled: bool = False
    """Detect loops (in a worker thread) and relocalise after long losses.  Off by default: it misses
    the cost target (measured: +8 % CPU seconds, fps 0.92× on a loaded 2-core machine; the tracker
    never waited for the worker) though it met the no-false-loop one (``tools/loop_figures.py``)."""
    descriptor: DescriptorConfig = field(default_factory=DescriptorConfig)
    min_similarity: float = 0.9
    """Candidates must be at least this similar (cosine of the heading-invariant descriptors)."""
    candidates: int = 3
    """The most similar keyframes verified per query …"""
    loops_per_query: int = 3
    """… until this many of them are verified (each a loop edge: on the indoor walk 3 gave ATE
    2.90 cm with 62 loops, 1 gave 3.13 cm with 30)."""
    skip_recent_frames: int = 100
    """Keyframes of the last this many frames are no loop candidates (they are tracked against)."""
    min_inliers: int = 80
    """A loop's alignment needs this many inliers …"""
    min_inlier_ratio: float = 0.5
    """… and this share of the lifted matches (the inliers must agree)."""
    covariance_scale: float = 1.0
    """Factor on a loop edge's covariance (the alignment's, fused with the photometric one): 4 gave
    ATE 3.07 cm / RTE 2.58 mm on the indoor walk, 1 gave 2.90 cm / 2.66 mm."""
    max_translation_m: float = 0.75
    """Loops whose measured translation is longer are not used: flow across a longer baseline gives
    imprecise edges (outdoors at 256 × 128, loops 0.9–1.5 m long ended 8–12 cm off)."""
    max_sigma_trans_m: float = 0.015
    """A loop whose own translation σ (the largest of its covariance, before ``covariance_scale``)
    is larger is rejected as imprecise, whatever the graph predicts: the χ² gate cannot stop a loop
    whose error the odometry shares (outdoors under far depth, four loops measured 0.5–0.6 m long
    that were 1.1–1.2 m passed it with χ² < 0.2; their σ was 2.9–4.9 cm)."""
    gate_probability: float = 0.999
    """χ² gate (6 dof): a loop whose difference to the graph's prediction is beyond this quantile of
    the predicted covariance (odometry chain + loop) is rejected."""
    gate_covariance_scale: float = 4.0
    """Factor on the odometry chain's covariance in the gate (the edge covariances are somewhat
    optimistic, and a chain compounds their biases)."""
    capacity: int = 2000
    """Keyframes kept for verification (the oldest go first: bounded memory; 134 MB per 1000 at
    256 × 128, most of it the grey cubemap faces, which grow with the square of the width)."""
    min_frames_between_loops: int = 0
    """A keyframe is not queried when a loop accepted by then (its query ``latency_frames`` or more
    before) has its query fewer than this many frames back (0 = every keyframe is queried).  Where a
    place is revisited without end every keyframe closes loops, and the graph's time and memory grow
    with them (``tools/bench_memory.py --parts loops``, README); spacing the loops bounds their number
    to one per this many frames.  100 on a 4000-frame forwards-and-backwards play: 1201 → 109 loops,
    the graph update flat at 4–5 ms a frame (without: 7.5 → 21 ms), RSS 412 → 286 MB; but on the
    400-frame lap renders ATE +1 to +25 % (fewer loops to correct with), so it is off by default."""
    latency_frames: int = 5
    """A keyframe's verification (in the worker) is gated and added to the graph this many frames
    later, waiting for the worker only if it is not done: runs do not depend on thread timing."""
    relocalise_after_lost: int = 3
    """After this many lost frames in a row, the next textured frame is first relocalised by place
    recognition against every keyframe (constant velocity means little after a long loss); when
    that finds nothing, it is tracked against the keyframe as before."""


@dataclass
class OdometryConfig:
    """Everything the tracker needs.  ``stereo`` is the backend name (``omnivo.stereo.load``)."""

    stereo: str = "sgbm"
    stereo_options: dict = field(default_factory=dict)
    """Keyword options of the stereo backend (``omnivo.stereo.load(stereo, **stereo_options)``)."""
    flow: FlowConfig = field(default_factory=FlowConfig)
    matching: MatchingConfig = field(default_factory=MatchingConfig)
    lifting: LiftingConfig = field(default_factory=LiftingConfig)
    alignment: AlignmentConfig = field(default_factory=AlignmentConfig)
    photometric: PhotometricConfig = field(default_factory=PhotometricConfig)
    keyframes: KeyframeConfig = field(default_factory=KeyframeConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    pose_graph: PoseGraphConfig = field(default_factory=PoseGraphConfig)
    map: MapConfig = field(default_factory=MapConfig)
    """The TSDF map (:class:`omnivo.mapping.tsdf.MapConfig`)."""
    resolution: ResolutionConfig = field(default_factory=ResolutionConfig)
    """The widths the stereo and the tracker work at (:class:`ResolutionConfig`; default: the images')."""
    loops: LoopConfig = field(default_factory=LoopConfig)
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    """The threads of ``omnivo run`` (:class:`PipelineConfig`)."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def load_config(path: str | Path | None = None, overrides: Mapping[str, Any] | None = None,
                settings: Sequence[str] = ()) -> OdometryConfig:
    """Read an :class:`OdometryConfig` from a YAML file (``None`` = defaults).

    ``overrides`` is a nested mapping merged over the file's content (e.g. ``{"stereo": "gt"}``);
    ``settings``, command-line ``--set`` items with dotted keys (``"loops.enabled=true"``), are
    merged over both.  Raises ConfigError for an unreadable file, invalid YAML, an unknown key or a
    wrong type (naming ``--set`` when a setting is the culprit).
    """
    data = load_yaml(path) if path is not None else {}
    where = str(path) if path is not None else "config"
    extra = settings_overrides(settings)
    if extra:
        from_dict(OdometryConfig, extra, "--set")  # its mistakes named as the user wrote them
    return from_dict(OdometryConfig, merge(merge(data, overrides), extra), where)
