"""``omnivo info SEQ``: check a sequence folder and print what it holds."""

from __future__ import annotations

import json

import math

from omnivo.calib.sequence import CHECK_FRAMES, MISALIGNMENT_LIMIT_PX, measure_misalignment
from omnivo.io.info import SequenceInfo, sequence_info
from omnivo.io.sequence import open_sequence


def register(subparsers) -> None:
    p = subparsers.add_parser("info", help="check a sequence folder and summarise it")
    p.add_argument("sequence", help="sequence folder (calib.yaml, top/, bottom/, ...)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--no-rig-check", action="store_true",
                   help=f"skip measuring the column misalignment of {CHECK_FRAMES} frames (top-bottom matches "
                        "after rectifying with calib.yaml)")
    p.set_defaults(func=run)


def _yes_no(flag: bool) -> str:
    return "yes" if flag else "no"


def format_info(info: SequenceInfo) -> str:
    """Human-readable, one item a line."""
    lon0, lon1, lat0, lat1 = info.fov_deg
    fov = "full sphere" if info.full_sphere else "partial"
    rows = [
        ("sequence", info.path),
        ("name", info.name or "-"),
        ("frames", str(info.frames)),
        ("image size", f"{info.width} x {info.height} px"),
        ("baseline", f"{info.baseline:g} m"),
        ("field of view", f"lon [{lon0:g}, {lon1:g}] deg, lat [{lat0:g}, {lat1:g}] deg ({fov})"),
        ("duration", f"{info.duration_s:.3f} s"),
        ("fps", f"{info.fps:g}"),
        ("timestamps", info.timestamps_source),
        ("ground-truth poses", _yes_no(info.has_gt_poses)),
        ("ground-truth depth", _yes_no(info.has_depth)),
        ("scene mesh", _yes_no(info.has_scene_mesh)),
    ]
    width = max(len(key) for key, _ in rows)
    return "\n".join(f"{key + ':':<{width + 1}} {value}" for key, value in rows)


def rig_check_line(pixels: float, matches: int) -> str:
    """The rig line of ``omnivo info``: the measured misalignment and, above the limit, the advice."""
    if math.isnan(pixels):
        return "rig check: no top-bottom matches (images too small or without texture)"
    line = f"rig check: column misalignment {pixels:.2f} px (median of {matches} top-bottom matches)"
    if pixels > MISALIGNMENT_LIMIT_PX:
        line += (f"; above {MISALIGNMENT_LIMIT_PX} px: calib.yaml does not fit this rig, run "
                 "'omnivo calibrate SEQ --write'")
    return line


def run(args) -> int:
    seq = open_sequence(args.sequence)
    info = sequence_info(seq)
    check = None if args.no_rig_check else measure_misalignment(seq)
    if args.json:
        out = info.to_dict()
        if check is not None:
            out["column_misalignment_px"] = None if math.isnan(check[0]) else check[0]
        print(json.dumps(out, indent=2))
    else:
        print(format_info(info) + ("" if check is None else "\n" + rig_check_line(*check)))
    return 0
