#!/usr/bin/env python3
"""What the final batch (``pose_graph.final_batch``) does to a run, with loop closure on and off.

    python tools/final_batch_check.py /tmp/loop-acc/{indoor_laps,outdoor_laps} --out results/final_batch_check.json

For each sequence and each of loops off / on: one ``omnivo run --no-map`` with the batch off, its
pose-graph log kept, then :func:`omnivo.vo.final_batch.optimise_log` on that log, from that run's
trajectory (the same edges, so the difference is the optimisation alone); prints and writes ATE and
RTE of both trajectories.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import omnivo.vo.resume as resume  # noqa: E402
from omnivo.io.sequence import open_sequence  # noqa: E402
from omnivo.vo.config import load_config  # noqa: E402
from omnivo.vo.final_batch import optimise_log  # noqa: E402
from omnivo.vo.pose_graph import PoseGraph  # noqa: E402
from omnivo.vo.run import _trajectory_metrics, run_sequence  # noqa: E402


def _kept_log(saver_remove, keep_to: Path):
    """``StateSaver.remove`` that first copies the graph log to ``keep_to``."""
    def remove(self):
        log = self.folder / resume.GRAPH_LOG
        if log.exists():
            shutil.copy(log, keep_to)
        saver_remove(self)
    return remove


def check(seq: Path, loops: bool, work: Path) -> dict:
    cfg_path = work / f"{seq.name}_{loops}.yaml"
    cfg_path.write_text(f"loops: {{enabled: {str(loops).lower()}}}\npose_graph: {{final_batch: false}}\n")
    log = work / f"{seq.name}_{loops}.graph.jsonl"
    original = resume.StateSaver.remove
    resume.StateSaver.remove = _kept_log(original, log)
    try:
        s = run_sequence(seq, work / f"{seq.name}_{loops}", build_map=False, progress=False, config_path=cfg_path)
    finally:
        resume.StateSaver.remove = original
    keys = s.run.indices.tolist()
    batch = optimise_log(log, PoseGraph(load_config(cfg_path).pose_graph), dict(zip(keys, s.run.poses)), 100)
    poses = np.stack([batch.poses[k] for k in keys])
    _, m = _trajectory_metrics(open_sequence(seq), dataclasses.replace(s.run, poses=poses))
    return {"loops": loops, "loops_accepted": len(s.loops),
            "incremental": {"ate_m": s.metrics["ate_m"]["rmse"], "rte_m": s.metrics["rte_m"]["rmse"]},
            "batch": {"ate_m": m["ate_m"]["rmse"], "rte_m": m["rte_m"]["rmse"]}, "final_batch": batch.to_json()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("sequences", nargs="+", type=Path)
    p.add_argument("--out", type=Path, default=Path("results/final_batch_check.json"))
    args = p.parse_args(argv)
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for seq in args.sequences:
            rows[seq.name] = []
            for loops in (False, True):
                r = check(seq, loops, Path(tmp))
                rows[seq.name].append(r)
                i, b = r["incremental"], r["batch"]
                print(f"{seq.name} loops {'on ' if loops else 'off'} ({r['loops_accepted']} loops): "
                      f"ATE {100 * i['ate_m']:.2f} -> {100 * b['ate_m']:.2f} cm, "
                      f"RTE {1000 * i['rte_m']:.3f} -> {1000 * b['rte_m']:.3f} mm", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"command": " ".join(["tools/final_batch_check.py", *map(str, args.sequences)]),
                                    "sequences": rows}, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
