#!/usr/bin/env python3
"""Time and memory of the final batch (``omnivo.vo.final_batch.optimise_log``) on a long synthetic run.

    python tools/bench_final_batch.py [--poses 36000] [--out results/bench_final_batch.json]

Writes a pose-graph log as a run writes it (a chain of poses 2 cm apart, an edge from each of the two
previous poses, with 1 mrad / 1 mm noise, σ 1 mrad / 1 mm), optimises it from the logged poses and
prints the seconds, the iterations and the process's peak memory before and after.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from omnivo.geometry.poses import exp_so3, make_pose  # noqa: E402
from omnivo.vo.final_batch import optimise_log  # noqa: E402
from omnivo.vo.graph_log import edge_record, pose_record  # noqa: E402
from omnivo.vo.pose_graph import PoseGraph  # noqa: E402

STEP = make_pose(exp_so3([0.0, 0.001, 0.0]), [0.02, 0.0, 0.0])
NOISE = 1e-3
"""Rotation (rad) and translation (m) noise of the synthetic edges, also their σ."""
EDGES_BACK = (1, 2)


def write_log(path: Path, poses: int, rng: np.random.Generator) -> dict[int, np.ndarray]:
    """The log of a chain of ``poses`` poses (the lines ``LoggedPoseGraph`` writes, without its graph:
    the peak memory is the batch's) → their logged ``T_world_cam``."""
    cov = np.eye(6) * NOISE ** 2
    T, out = np.eye(4), {}
    with open(path, "w", encoding="utf-8") as f:
        for i in range(poses):
            out[i] = T
            f.write(json.dumps(pose_record(i, T, prior=i == 0)) + "\n")
            for d in EDGES_BACK:
                if i >= d:
                    noise = make_pose(exp_so3(rng.normal(size=3) * NOISE), rng.normal(size=3) * NOISE)
                    rel = np.linalg.matrix_power(STEP, d) @ noise
                    f.write(json.dumps(edge_record(i - d, i, rel, cov, robust=True)) + "\n")
            T = T @ STEP
    return out


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--poses", type=int, default=36000)
    p.add_argument("--out", type=Path, default=Path("results/bench_final_batch.json"))
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "graph.jsonl"
        initial = write_log(log, args.poses, np.random.default_rng(0))
        log_mb, before = log.stat().st_size / 1e6, peak_mb()
        t = time.perf_counter()
        batch = optimise_log(log, PoseGraph(), initial, max_iterations=100)
        seconds = time.perf_counter() - t
    row = {"poses": args.poses, "factors": batch.factors, "log_mb": round(log_mb, 1), "seconds": round(seconds, 2),
           "iterations": batch.iterations, "peak_mb_before": round(before), "peak_mb_after": round(peak_mb())}
    print(row)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"command": " ".join(["tools/bench_final_batch.py", *(argv or sys.argv[1:])]),
                                    **row}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
