"""A pose graph that logs what it is given, and the replay of that log (a resumed run's graph).

:class:`LoggedPoseGraph` is a :class:`~omnivo.vo.pose_graph.PoseGraph` that appends one JSON line
per ``add_pose``, ``add_edge``, ``retire`` and ``update`` call to a file (floats as Python's shortest
round-trip text, so they come back bit for bit).  :func:`replay` feeds such a log, cut at a byte
offset, to a fresh graph: the same calls in the same order give the estimates of the graph that
wrote it (to rounding: GTSAM's parallel elimination can differ in the last bit, ~1e-16).  A pose takes ~0.1 kB of log and an edge ~1 kB: the log
grows on disk, memory does not.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from omnivo.errors import InputError
from omnivo.io.files import truncate

from .config import PoseGraphConfig
from .pose_graph import PoseGraph

POSE, EDGE, RETIRE, UPDATE = "pose", "edge", "retire", "update"


def _floats(a: np.ndarray) -> list[float]:
    return [float(x) for x in np.asarray(a, dtype=np.float64).reshape(-1)]


def pose_record(key: int, T_world_cam_init: np.ndarray, prior: bool) -> dict:
    """The log line of an ``add_pose`` call."""
    return {"op": POSE, "key": int(key), "T": _floats(T_world_cam_init), "prior": bool(prior)}


def edge_record(key_a: int, key_b: int, T_a_b: np.ndarray, covariance: np.ndarray, robust: bool) -> dict:
    """The log line of an ``add_edge`` call."""
    return {"op": EDGE, "a": int(key_a), "b": int(key_b), "T": _floats(T_a_b), "cov": _floats(covariance),
            "robust": bool(robust)}


class LoggedPoseGraph(PoseGraph):
    """A PoseGraph that writes every call to ``log_path`` (appended; ``flush`` makes it durable)."""

    def __init__(self, cfg: PoseGraphConfig, log_path: str | Path):
        super().__init__(cfg)
        self.log_path = Path(log_path)
        self._log = None

    def start_log(self) -> None:
        """Open the log for appending (after a :func:`replay`, or empty for a new run)."""
        self._log = open(self.log_path, "a", encoding="utf-8")

    def _write(self, record: dict) -> None:
        if self._log is not None:
            self._log.write(json.dumps(record) + "\n")

    def add_pose(self, key: int, T_world_cam_init: np.ndarray, prior: bool = False) -> None:
        super().add_pose(key, T_world_cam_init, prior)
        self._write(pose_record(key, T_world_cam_init, prior))

    def add_edge(self, key_a: int, key_b: int, T_a_b: np.ndarray, covariance: np.ndarray,
                 robust: bool = True) -> None:
        super().add_edge(key_a, key_b, T_a_b, covariance, robust)
        self._write(edge_record(key_a, key_b, T_a_b, covariance, robust))

    def retire(self, keys, anchor: int | None, end: int | None = None) -> None:
        super().retire(keys, anchor, end)
        record = {"op": RETIRE, "keys": [int(k) for k in keys], "anchor": None if anchor is None else int(anchor)}
        if end is not None:
            record["end"] = int(end)
        self._write(record)

    def update(self) -> None:
        self._write({"op": UPDATE})
        super().update()

    def flush(self) -> int:
        """Write the buffered lines to the file → its size in bytes (the offset a saved state keeps)."""
        self._log.flush()
        return self._log.tell()

    def close(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None


def replay(graph: PoseGraph, log_path: str | Path, size: int) -> None:
    """Feed the first ``size`` bytes of the log at ``log_path`` to ``graph`` (a new graph; the file
    is cut there, so that the lines written after the saved state are gone).

    Raises InputError naming the file when it is shorter than ``size`` or not such a log.
    """
    path = Path(log_path)
    if not path.is_file() or path.stat().st_size < size:
        raise InputError(f"{path}: the pose-graph log is missing or shorter than the saved state ({size} bytes)")
    truncate(path, size)
    for_each_record(path, lambda r: _apply(graph, r))


def for_each_record(log_path: str | Path, fn) -> None:
    """``fn(record)`` for each line of the log at ``log_path``, in order (``record``: the line's dict).

    Raises InputError naming the file and the line for a line that is not JSON or that ``fn`` rejects
    (ValueError, KeyError, TypeError: a missing or malformed field).
    """
    with open(log_path, encoding="utf-8") as f:
        for number, line in enumerate(f, start=1):
            try:
                fn(json.loads(line))
            except (ValueError, KeyError, TypeError) as exc:
                raise InputError(f"{log_path}: line {number}: not a pose-graph log line ({exc})") from None


def _apply(graph: PoseGraph, r: dict) -> None:
    op = r["op"]
    if op == POSE:
        graph.add_pose(r["key"], np.reshape(r["T"], (4, 4)), prior=r["prior"])
    elif op == EDGE:
        graph.add_edge(r["a"], r["b"], np.reshape(r["T"], (4, 4)), np.reshape(r["cov"], (6, 6)), robust=r["robust"])
    elif op == RETIRE:
        graph.retire(r["keys"], r["anchor"], r.get("end"))  # logs written before "end" have none
    elif op == UPDATE:
        graph.update()
    else:
        raise ValueError(f"unknown op {op!r}")
