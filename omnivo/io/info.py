"""Summary of a sequence folder (what ``omnivo info`` prints)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from omnivo.geometry.erp import FULL_FOV
from omnivo.io.sequence import Sequence, open_sequence


@dataclass(frozen=True)
class SequenceInfo:
    """What a sequence folder holds.

    fov_deg: [lon_min, lon_max, lat_min, lat_max] (FULL_FOV when calib.yaml has none);
    duration_s: time from the first to the last frame; fps: see ``Sequence.fps``;
    timestamps_source: "timestamps.txt" or "index / fps".
    """

    path: str
    name: str | None
    frames: int
    width: int
    height: int
    baseline: float
    fov_deg: tuple[float, float, float, float]
    full_sphere: bool
    fps: float
    duration_s: float
    timestamps_source: str
    has_gt_poses: bool
    has_depth: bool
    has_scene_mesh: bool

    def to_dict(self) -> dict:
        """JSON-ready mapping of the fields."""
        out = dataclasses.asdict(self)
        out["fov_deg"] = list(self.fov_deg)
        return out


def sequence_info(path: str | Path | Sequence) -> SequenceInfo:
    """Open (and so check) the sequence at ``path`` (or take an opened one) → :class:`SequenceInfo`."""
    seq = path if isinstance(path, Sequence) else open_sequence(path)
    calib = seq.calib
    return SequenceInfo(
        path=str(seq.root),
        name=calib.name,
        frames=len(seq),
        width=calib.width,
        height=calib.height,
        baseline=calib.baseline,
        fov_deg=calib.fov_deg or FULL_FOV,
        full_sphere=calib.fov_deg is None or tuple(calib.fov_deg) == FULL_FOV,
        fps=seq.fps,
        duration_s=float(seq.timestamps[-1] - seq.timestamps[0]),
        timestamps_source="timestamps.txt" if seq.timestamps_from_file else "index / fps",
        has_gt_poses=seq.gt_poses is not None,
        has_depth=seq.has_depth,
        has_scene_mesh=seq.scene_mesh_path is not None,
    )
