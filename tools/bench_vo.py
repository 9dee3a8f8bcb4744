"""End-to-end odometry speed at a given resolution, per stage, against one plain SGBM call.

    .venv/bin/python tools/bench_vo.py [--size 512x256 1024x512] [--frames 40] [--seed 12] [--layout indoor]
                                       [--work out/bench_vo] [--out results/bench_vo.json]

For each size it renders a sequence (``omnivo synth sequence``; kept in ``--work`` and reused), runs
``omnivo run --no-map`` on it (the default stereo backend and config) and prints per-stage
milliseconds per frame, frames per second and the ratio of the frame time to ONE plain OpenCV
``StereoSGBM`` call (3-way, 32 disparities at 512×256, scaled with the width) on the same pair
rotated so that the image columns (the epipolar lines) become rows: the reference measured in the
same run, since on a shared machine absolute times move with the load.  The figures go to stdout and
to ``--out``.  A tool, not a test (issue "Performance").
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from omnivo.cli.synth import parse_size  # noqa: E402
from omnivo.io.sequence import open_sequence  # noqa: E402
from omnivo.synth.render import RenderConfig  # noqa: E402
from omnivo.synth.sequence import SequenceConfig, generate_sequence  # noqa: E402
from omnivo.vo.run import run_sequence  # noqa: E402

REFERENCE_WIDTH = 512
REFERENCE_DISPARITIES = 32
"""The plain SGBM call: 32 disparities at 512 columns of ERP width (64 at 1024, …)."""
SGBM_BLOCK = 5
SGBM_REPEATS = 20


def plain_sgbm_ms(top: np.ndarray, bottom: np.ndarray) -> float:
    """Milliseconds of one 3-way ``cv2.StereoSGBM`` call on the pair turned 90° (median of repeats)."""
    a = cv2.rotate(cv2.cvtColor(bottom, cv2.COLOR_RGB2GRAY), cv2.ROTATE_90_CLOCKWISE)
    b = cv2.rotate(cv2.cvtColor(top, cv2.COLOR_RGB2GRAY), cv2.ROTATE_90_CLOCKWISE)
    disparities = REFERENCE_DISPARITIES * max(1, top.shape[1] // REFERENCE_WIDTH)
    sgbm = cv2.StereoSGBM_create(0, disparities, SGBM_BLOCK, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    times = []
    for _ in range(SGBM_REPEATS):
        t = time.perf_counter()
        sgbm.compute(a, b)
        times.append(time.perf_counter() - t)
    return 1000 * float(np.median(times))


def bench_size(width: int, height: int, args, work: Path) -> dict:
    seq_dir = work / f"seq_{width}x{height}_{args.layout}_s{args.seed}"
    if not (seq_dir / "calib.yaml").is_file():
        cfg = SequenceConfig(frames=args.frames, layout=args.layout, seed=args.seed, extras=False,
                             render=RenderConfig(width=width, height=height))
        generate_sequence(seq_dir, cfg)
    frame = open_sequence(seq_dir)[0]
    reference_before = plain_sgbm_ms(frame.top, frame.bottom)
    load = [round(x, 2) for x in os.getloadavg()]
    summary = run_sequence(seq_dir, work / f"run_{width}x{height}", build_map=False, progress=False)
    reference = 0.5 * (reference_before + plain_sgbm_ms(frame.top, frame.bottom))
    frames = summary.frames
    stages = {k: round(1000 * v / frames, 2) for k, v in summary.run.timings.items()}
    frame_ms = 1000 / summary.end_to_end_fps
    metrics = summary.metrics or {}
    return {"size": f"{width}x{height}", "frames": frames, "end_to_end_fps": round(summary.end_to_end_fps, 2),
            "frame_ms": round(frame_ms, 1), "stage_ms_per_frame": stages, "plain_sgbm_ms": round(reference, 2),
            "frame_over_plain_sgbm": round(frame_ms / reference, 2), "load_average_before": load,
            "rte_m": metrics.get("rte_m", {}).get("rmse"), "rre_deg": metrics.get("rre_deg", {}).get("rmse")}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--size", nargs="+", default=["512x256", "1024x512"])
    p.add_argument("--frames", type=int, default=40)
    p.add_argument("--seed", type=int, default=12)
    p.add_argument("--layout", default="indoor")
    p.add_argument("--work", default="out/bench_vo")
    p.add_argument("--out", default="results/bench_vo.json")
    args = p.parse_args(argv)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    for size in args.size:
        row = bench_size(*parse_size(size), args, work)
        rows.append(row)
        stages = ", ".join(f"{k} {v}" for k, v in row["stage_ms_per_frame"].items())
        print(f"{row['size']}: {row['end_to_end_fps']} fps ({row['frame_ms']} ms per frame) = "
              f"{row['frame_over_plain_sgbm']}× one plain SGBM call ({row['plain_sgbm_ms']} ms); per frame: "
              f"{stages}; RTE {row['rte_m']:.4f} m, RRE {row['rre_deg']:.3f}°; load {row['load_average_before']}",
              flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"command": " ".join(["tools/bench_vo.py", *sys.argv[1:]]),
                                          "cpu_count": os.cpu_count(), "results": rows}, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
