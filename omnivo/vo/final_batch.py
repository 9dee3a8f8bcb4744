"""The final batch optimisation of a run: every pose and edge of its pose-graph log in one graph,
optimised at once by Levenberg-Marquardt from the incremental estimate (``pose_graph.final_batch``).

The incremental graph (:mod:`omnivo.vo.pose_graph`) stays bounded: a retired pose leaves ISAM2 with
its linearisation fixed, and a loop found later bends the path between two keyframes only by the
blend of :class:`~omnivo.vo.pose_graph.RetiredPoses`.  The log (:mod:`omnivo.vo.graph_log`, written
for ``--resume``) holds every pose and edge of the run, so at the end all of them can be optimised
together, relinearised as often as the optimiser needs: on the two-lap renders of the loop figures
this lowers the ATE of the loop-closed runs by 1–9 %.  Memory and time grow with the run, once,
after the last frame (36,000 poses and 72,000 edges, a 48 MB log: 12 s, the process at 400 MB).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from omnivo.errors import InputError

from .graph_log import EDGE, POSE, for_each_record
from .pose_graph import PoseGraph


@dataclass
class BatchResult:
    """What :func:`optimise_log` did."""

    poses: dict[int, np.ndarray]
    """Optimised ``T_world_cam`` (4, 4) of every pose of the log."""
    factors: int
    error_before: float
    """The graph's error (½ Σ whitened, robust residual²) at the initial estimate …"""
    error_after: float
    """… and at the optimised one."""
    iterations: int
    seconds: float

    def to_json(self) -> dict:
        """The ``final_batch`` entry of run.json."""
        return {"poses": len(self.poses), "factors": self.factors, "error_before": round(self.error_before, 6),
                "error_after": round(self.error_after, 6), "iterations": self.iterations,
                "seconds": round(self.seconds, 3)}


def _read_log(log_path: Path, factors: PoseGraph):
    """The log's poses and edges → (gtsam graph, logged initial guesses {key: (4, 4)})."""
    import gtsam

    graph, guesses = gtsam.NonlinearFactorGraph(), {}

    def add(r: dict) -> None:
        if r["op"] == POSE:
            guesses[r["key"]] = np.reshape(r["T"], (4, 4))
            if r["prior"]:
                graph.add(factors.prior_factor(r["key"], guesses[r["key"]]))
        elif r["op"] == EDGE:
            factor = factors.between_factor(r["a"], r["b"], np.reshape(r["T"], (4, 4)), np.reshape(r["cov"], (6, 6)),
                                            robust=r["robust"])
            if factor is not None:
                graph.add(factor)

    try:
        for_each_record(log_path, add)
    except OSError as exc:
        raise InputError(f"{log_path}: cannot read the pose-graph log ({exc.strerror or exc})") from None
    return graph, guesses


def optimise_log(log_path: str | Path, factors: PoseGraph, initial: dict[int, np.ndarray],
                 max_iterations: int) -> BatchResult:
    """Every pose and edge of the log at ``log_path`` in one graph, optimised by Levenberg-Marquardt.

    factors: the run's graph (its :meth:`~PoseGraph.prior_factor` and :meth:`~PoseGraph.between_factor`
    build the factors, conditioned and robust as the run's were); initial: ``T_world_cam`` (4, 4) to
    start from per key (the run's trajectory; a key missing there starts at its logged guess).
    Raises InputError naming the file for an unreadable log.
    """
    import gtsam

    t = time.perf_counter()
    graph, guesses = _read_log(Path(log_path), factors)
    values = gtsam.Values()
    for key, T in guesses.items():
        values.insert(key, gtsam.Pose3(np.asarray(initial.get(key, T), dtype=np.float64)))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(max_iterations)
    optimiser = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
    result = optimiser.optimize()
    poses = {key: result.atPose3(key).matrix() for key in guesses}
    return BatchResult(poses, graph.size(), graph.error(values), graph.error(result), optimiser.iterations(),
                       time.perf_counter() - t)
