"""``omnivo calibrate SEQ [--frames N] [--write]``: the rig's extrinsics from its own images."""

from __future__ import annotations

import numpy as np

from omnivo.calib.masks import MaskConfig, propose_masks
from omnivo.calib.sequence import CalibrateConfig, RigCalibrationResult, calibrate_sequence, write_rig_block
from omnivo.errors import InputError
from omnivo.geometry.rig_calibration import axis_angle_deg, direction_error_deg
from omnivo.io.calib import CALIB_FILE
from omnivo.io.images import write_mask
from omnivo.io.sequence import MASK_FILES, open_sequence

VERTICAL = np.array([0.0, -1.0, 0.0])
"""The ideal baseline direction (top camera straight above; y points down)."""


def register(subparsers) -> None:
    p = subparsers.add_parser("calibrate", help="estimate the rig's extrinsics (rotation, baseline direction) "
                                                "from the sequence's own images")
    p.add_argument("sequence", help="sequence folder")
    p.add_argument("--frames", type=int, default=CalibrateConfig.frames,
                   help=f"frames to use, spread over the sequence (default {CalibrateConfig.frames})")
    p.add_argument("--masks", action="store_true",
                   help="also propose rig-body masks (the pixels that stay the same while the rig moves); with "
                        "--write they are written as mask_top.png / mask_bottom.png")
    p.add_argument("--write", action="store_true",
                   help=f"put the estimate into {CALIB_FILE} as its rig: block (the other keys are kept; the "
                        f"previous file stays beside it as {CALIB_FILE}.bak)")
    p.set_defaults(func=run)


def _vector(v: np.ndarray, digits: int = 4) -> str:
    return "(" + ", ".join(f"{x:.{digits}f}" for x in v) + ")"


def format_result(result: RigCalibrationResult) -> str:
    """The estimate, its uncertainty and the column misalignment, one item a line."""
    est = result.estimate
    axis, angle = axis_angle_deg(est.R_bottom_top)
    tilt = direction_error_deg(est.t_direction, VERTICAL)
    return "\n".join([
        f"frames: {len(result.frames)}, matches: {result.matches} ({result.inliers} inliers), {result.seconds:.1f} s",
        f"rotation R_bottom_top: {angle:.3f}° about {_vector(axis, 3)} (± {est.rotation_std_deg:.4f}°, 1σ)",
        f"baseline direction: {_vector(est.t_direction)}, {tilt:.2f}° from vertical "
        f"(± {est.direction_std_deg:.3f}°, 1σ); length {result.baseline:g} m kept from {CALIB_FILE}",
        f"column misalignment (median over the matches): {result.misalignment_before_px:.3f} px with the "
        f"current {CALIB_FILE}, {result.misalignment_after_px:.3f} px with the estimate",
    ])


def _masks(seq, frames: int, write: bool) -> None:
    masks = propose_masks(seq, MaskConfig(frames=frames))
    for camera, valid in masks.items():
        print(f"mask {camera}: {100 * (~valid).mean():.1f} % of the image is the rig's body")
    if write:
        for camera, valid in masks.items():
            write_mask(seq.root / MASK_FILES[camera], valid)
        print(f"written: {', '.join(MASK_FILES.values())} in {seq.root}")


def run(args) -> int:
    if args.frames < 1:
        raise InputError(f"--frames must be ≥ 1, got {args.frames}")
    seq = open_sequence(args.sequence)
    if args.masks:
        _masks(seq, args.frames, args.write)
        seq = open_sequence(args.sequence)  # calibrate with the new masks
    result = calibrate_sequence(seq, CalibrateConfig(frames=args.frames))
    print(format_result(result))
    if args.write:
        backup = write_rig_block(seq.root, seq.calib, result.extrinsics)
        print(f"written: the rig: block of {seq.root / CALIB_FILE} (previous file kept as {backup.name})")
    else:
        print(f"not written (use --write to put it into {seq.root / CALIB_FILE})")
    return 0
