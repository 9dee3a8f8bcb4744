"""What the tracker needs, besides its pose graph and its history, to go on after a frame.

:meth:`Odometry.state <omnivo.vo.odometry.Odometry.state>` takes it after every frame,
:mod:`omnivo.vo.resume` saves it as JSON (constant size, whatever the run's length), and
:meth:`Odometry.restore <omnivo.vo.odometry.Odometry.restore>` continues from it.  The views of the
keyframes and of the previous frame (images, depth, keypoints) are not saved: ``restore``
recomputes them from the sequence (the same frames through the same stereo give the same views).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np


def fields_dict(obj) -> dict:
    """A dataclass's fields as a dict, the values as they are: :func:`dataclasses.asdict` without its
    deep copy, for states whose values are JSON-ready already (plain lists, dicts and numbers).  The
    saved state's JSON is the same; the deep copy of its thousand-odd floats cost 9 ms a save."""
    return {f.name: getattr(obj, f.name) for f in fields(obj)}


@dataclass
class TrackerState:
    """The tracker after its last frame (frame indices, the motion model, the random generator)."""

    recent_keyframes: list[int]
    """The keyframes kept for tracking and extra edges, oldest first (the current one last)."""
    prev: int | None
    """The last frame with usable keypoints (the consecutive edge's reference)."""
    prev_index: int | None
    """The last frame tracked (any status)."""
    T_world_prev: list[float]
    """The motion model's previous pose, 16 numbers row-major."""
    velocity: list[float]
    since_tracked: int
    velocity_known: bool
    rng: dict
    """``numpy.random.Generator.bit_generator.state`` of the alignment's RANSAC."""
    totals: dict[str, float] = field(default_factory=dict)
    """Total seconds per stage so far."""
    lost_run: int = 0
    """Lost frames in a row up to the last one (relocalisation starts after a few)."""
    since_keyframe: list = field(default_factory=list)
    """The frames since the current keyframe along the odometry: ``[index, T_kf_frame (16 numbers),
    covariance (36)]`` each (a few, whatever the run's length)."""

    @staticmethod
    def pose_entry(index: int, T: np.ndarray, cov: np.ndarray) -> list:
        """``[index, T (16 numbers), covariance (36)]`` (the form of ``since_keyframe`` and of the
        saved odometry chain)."""
        return [int(index), np.asarray(T, np.float64).reshape(-1).tolist(), np.asarray(cov, np.float64).reshape(-1).tolist()]

    @staticmethod
    def from_entry(entry: list) -> tuple[int, np.ndarray, np.ndarray]:
        """(index, T (4, 4), covariance (6, 6)) of a :meth:`pose_entry`."""
        return int(entry[0]), TrackerState.matrix(entry[1]), np.reshape(np.asarray(entry[2], np.float64), (6, 6))

    @staticmethod
    def matrix(values: list[float]) -> np.ndarray:
        return np.reshape(np.asarray(values, dtype=np.float64), (4, 4))

    def to_json(self) -> dict:
        return fields_dict(self)

    @classmethod
    def from_json(cls, data: dict) -> "TrackerState":
        return cls(**data)


@dataclass
class FrameHistory:
    """The frames tracked so far (what ``frames.jsonl`` holds of them): index, time, status, and
    which became keyframes."""

    indices: list[int] = field(default_factory=list)
    timestamps: list[float] = field(default_factory=list)
    statuses: list[str] = field(default_factory=list)
    keyframes: list[int] = field(default_factory=list)

    def add(self, line: dict) -> None:
        """One parsed ``frames.jsonl`` line."""
        self.indices.append(int(line["index"]))
        self.timestamps.append(float(line["timestamp"]))
        self.statuses.append(str(line["status"]))
        if line["keyframe"]:
            self.keyframes.append(int(line["index"]))
