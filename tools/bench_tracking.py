"""CPU time of the tracking thread alone (``Odometry.track``), per frame and per stage, at a given size.

    .venv/bin/python tools/bench_tracking.py [--size 512x256 1024x512] [--frames 40] [--seed 12]
                                             [--layout indoor] [--config FILE] [--baseline DIR]
                                             [--repeats 3] [--work out/bench_vo] [--out results/bench_tracking.json]

``tools/bench_vo.py`` times the whole pipeline, whose threads overlap; this tool isolates the
tracker.  Per size it renders (or reuses, in ``--work``, the same folders as ``bench_vo.py``) the
sequence, computes every frame's stereo once with the default backend (cached there as
``stereo_cache.pkl``, shared by all variants), reads the images, and then, in a fresh process per
variant and repeat, tracks all frames in one thread with OpenCV single-threaded (as in the pipeline)
and measures the process CPU time: ``setup_cpu_ms`` (constructing the tracker; its cubemap maps and
pixel tables are built at the first frame, so they count in the tracking time) and
``track_cpu_ms_per_frame`` (the ``track`` calls).  The tracker's stage timers read the process CPU
clock during these runs (one thread), so ``stage_cpu_ms`` splits that time by stage.  The rows keep
the repeat with the least CPU time (the least disturbed by other jobs on a shared machine) and give
RTE / RRE / ATE of the optimised poses (identical between repeats: the tracker is deterministic).

``--baseline DIR``: also measure the checkout in DIR (e.g. ``git worktree add DIR main``) alternately
in the same run.  A tool, not a test (issue "Performance").
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
STEREO_CACHE = "stereo_cache.pkl"
"""The frames' stereo results in a sequence folder of ``--work`` (computed once, by this checkout)."""


def _code_root(argv: list[str]) -> Path:
    """The checkout whose ``omnivo`` is measured (``--code DIR``, internal; else this one)."""
    return Path(argv[argv.index("--code") + 1]).resolve() if "--code" in argv else REPO


sys.path.insert(0, str(_code_root(sys.argv)))


def stereo_results(seq_dir: Path) -> list:
    """Every frame's stereo (default config and backend), cached in the sequence folder."""
    cache = seq_dir / STEREO_CACHE
    if cache.is_file():
        return pickle.loads(cache.read_bytes())
    import omnivo.stereo
    from omnivo.io.sequence import open_sequence
    from omnivo.vo.config import load_config
    from omnivo.vo.odometry import Odometry

    seq, cfg = open_sequence(seq_dir), load_config(None)
    vo = Odometry(cfg, omnivo.stereo.load(cfg.stereo, **cfg.stereo_options), seq.rig)
    results = [vo.stereo_of(frame) for frame in seq]
    cache.write_bytes(pickle.dumps(results))
    return results


def track_run(seq_dir: Path, config: str | None) -> dict:
    """Track every frame of ``seq_dir`` in this process with the cached stereo; CPU times and metrics."""
    import types

    import cv2
    from evo.core.trajectory import PoseTrajectory3D

    import omnivo.stereo
    import omnivo.vo.odometry as odometry
    from omnivo.eval.trajectory import evaluate
    from omnivo.io.sequence import open_sequence
    from omnivo.vo.config import load_config

    seq, cfg = open_sequence(seq_dir), load_config(config)
    stereo = stereo_results(seq_dir)
    frames = list(seq)
    for frame in frames:  # read before the clock starts
        frame.top, frame.bottom
    cv2.setNumThreads(1)
    odometry.time = types.SimpleNamespace(perf_counter=time.process_time)  # stage timers: CPU, one thread
    load = [round(x, 2) for x in os.getloadavg()]
    c0 = time.process_time()
    vo = odometry.Odometry(cfg, omnivo.stereo.load(cfg.stereo, **cfg.stereo_options), seq.rig)
    c1 = time.process_time()
    for frame, s in zip(frames, stereo):
        vo.track(frame, s)
    c2 = time.process_time()
    run = vo.finish()
    n = len(frames)
    stamps = run.timestamps
    metrics = evaluate(PoseTrajectory3D(poses_se3=list(seq.gt_poses[run.indices]), timestamps=stamps.copy()),
                       PoseTrajectory3D(poses_se3=list(run.poses), timestamps=stamps.copy())).to_dict()
    return {"size": f"{frames[0].bottom.shape[1]}x{frames[0].bottom.shape[0]}", "frames": n,
            "setup_cpu_ms": round(1000 * (c1 - c0), 1), "track_cpu_ms_per_frame": round(1000 * (c2 - c1) / n, 2),
            "stage_cpu_ms": {k: round(1000 * v / n, 2) for k, v in run.timings.items()},
            "keyframes": list(run.keyframes), "load_average_before": load, "config": config,
            **{k: metrics[k]["rmse"] for k in ("rte_m", "rre_deg", "ate_m")}}


def _subprocess(seq_dir: Path, code: Path, config: str | None) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        row_file = Path(tmp) / "row.json"
        cmd = [sys.executable, str(Path(__file__).resolve()), "--single", str(seq_dir), "--code", str(code),
               "--row", str(row_file)] + (["--config", config] if config else [])
        subprocess.run(cmd, check=True, env={**os.environ, "PYTHONPATH": str(code)})
        return json.loads(row_file.read_text())


def _single(argv: list[str]) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--single", type=Path)
    p.add_argument("--code")
    p.add_argument("--row", type=Path)
    p.add_argument("--config")
    args = p.parse_args(argv)
    args.row.write_text(json.dumps(track_run(args.single, args.config)))
    return 0


def _line(label: str, row: dict) -> str:
    stages = ", ".join(f"{k} {v}" for k, v in row["stage_cpu_ms"].items())
    return (f"{label}{row['size']}: tracking {row['track_cpu_ms_per_frame']} CPU ms per frame (least of "
            f"{row['repeats_cpu_ms']}), set-up {row['setup_cpu_ms']} ms; stages (CPU ms per frame): {stages}; "
            f"RTE {1000 * row['rte_m']:.4f} mm, RRE {row['rre_deg']:.5f}°, ATE {1000 * row['ate_m']:.4f} mm; "
            f"load {row['load_average_before']}")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--single" in argv:
        return _single(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_vo import sequence_dir

    from omnivo.cli.synth import parse_size

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--size", nargs="+", default=["512x256", "1024x512"])
    p.add_argument("--frames", type=int, default=40)
    p.add_argument("--seed", type=int, default=12)
    p.add_argument("--layout", default="indoor")
    p.add_argument("--config", help="odometry config YAML of this code's runs (default: the defaults)")
    p.add_argument("--baseline", type=Path, help="a checkout of the code to compare with, measured alternately")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--work", default="out/bench_vo")
    p.add_argument("--out", default="results/bench_tracking.json")
    args = p.parse_args(argv)
    Path(args.work).mkdir(parents=True, exist_ok=True)
    config = str(Path(args.config).resolve()) if args.config else None
    variants = ([("baseline", args.baseline.resolve(), None)] if args.baseline else []) + [("this", REPO, config)]
    results = []
    for size in args.size:
        seq_dir = sequence_dir(*parse_size(size), args)
        stereo_results(seq_dir)
        runs: dict[str, list[dict]] = {name: [] for name, _, _ in variants}
        for _ in range(args.repeats):
            for name, code, cfg in variants:
                runs[name].append(_subprocess(seq_dir, code, cfg))
        for name, _, _ in variants:
            rows = runs[name]
            row = {"code": name, **min(rows, key=lambda r: r["track_cpu_ms_per_frame"]),
                   "repeats_cpu_ms": [r["track_cpu_ms_per_frame"] for r in rows]}
            results.append(row)
            print(_line(f"[{name}] " if args.baseline else "", row), flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"command": " ".join(["tools/bench_tracking.py", *argv]),
                                          "cpu_count": os.cpu_count(), "results": results}, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
