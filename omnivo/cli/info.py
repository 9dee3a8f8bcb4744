"""``omnivo info SEQ``: check a sequence folder and print what it holds."""

from __future__ import annotations

import json

from omnivo.io.info import SequenceInfo, sequence_info


def register(subparsers) -> None:
    p = subparsers.add_parser("info", help="check a sequence folder and summarise it")
    p.add_argument("sequence", help="sequence folder (calib.yaml, top/, bottom/, ...)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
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


def run(args) -> int:
    info = sequence_info(args.sequence)
    print(json.dumps(info.to_dict(), indent=2) if args.json else format_info(info))
    return 0
