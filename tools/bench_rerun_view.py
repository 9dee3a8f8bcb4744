"""Cost of the live view: milliseconds per logged frame and .rrd kilobytes per frame.

    python tools/bench_rerun_view.py [--pair ../shared/data/360sdnet_realworld/room] [--height 256]
                                     [--width 512] [--frames 20] [--out results/bench_rerun_view.txt]

Logs ``--frames`` frames to an .rrd (``RerunLogger("save:…")``, default config): a real stereo pair
(resized to W × H, the ``sgbm`` backend's disparity/depth/uncertainty, the 110° cubemap faces) with
400 random matches and 300 keyframe points per frame, a new keyframe every third frame.  Without
the pair, a random image is used (JPEG then compresses far worse: the size is an upper bound).
Prints the median and minimum time per ``log_frame`` call and the file size per frame, and writes the
same lines to the results file; the machine load is printed with them (timings on a shared machine
are an upper bound).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a script from a checkout: make `omnivo` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from omnivo import stereo  # noqa: E402
from omnivo.geometry.cubemap import CubemapConfig, CubemapProjector  # noqa: E402
from omnivo.geometry.poses import make_pose  # noqa: E402
from omnivo.io.calib import Calib  # noqa: E402
from omnivo.io.sequence import open_sequence  # noqa: E402
from omnivo.viz.rerun_view import CubemapMatches, FrameView, RerunLogger  # noqa: E402

DEFAULT_PAIR = Path("..") / "shared" / "data" / "360sdnet_realworld" / "room"
DEFAULT_OUT = Path("results") / "bench_rerun_view.txt"
FACE_FOV_DEG = 110.0
MATCHES = 400
INLIER_RATIO = 0.8
KEYFRAME_POINTS = 300
KEYFRAME_EVERY = 3
STEP_M = 0.1
RANDOM_BASELINE_M = 0.2


def _pair(path: Path, height: int, width: int) -> tuple[np.ndarray, np.ndarray, Calib, str]:
    if (path / "calib.yaml").is_file():
        seq = open_sequence(path)
        frame, calib = seq[0], seq.calib
        top, bottom = (cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
                       for img in (frame.top, frame.bottom))
        return top, bottom, dataclasses.replace(calib, width=width, height=height), f"pair {path}"
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    return img, img, Calib(baseline=RANDOM_BASELINE_M, width=width, height=height), "random image"


def _views(top, bottom, calib: Calib, frames: int) -> list[FrameView]:
    height, width = bottom.shape[:2]
    maps = stereo.load("sgbm")(top, bottom, calib)
    face_size = width // 4
    faces = CubemapProjector(CubemapConfig(face_size, FACE_FOV_DEG), height, width).erp_to_faces(
        cv2.cvtColor(bottom, cv2.COLOR_RGB2GRAY))
    rng = np.random.default_rng(0)
    views = []
    for i in range(frames):
        matches = CubemapMatches(rng.integers(0, 6, MATCHES), rng.uniform(0, face_size - 1, (MATCHES, 2)),
                                 rng.uniform(0, face_size - 1, (MATCHES, 2)), rng.random(MATCHES) < INLIER_RATIO)
        views.append(FrameView(
            index=i, timestamp=STEP_M * i, status="tracked", num_matches=MATCHES,
            num_inliers=int(matches.inlier.sum()), top=top, bottom=bottom, disparity=maps.disparity,
            depth=maps.depth, uncertainty=maps.uncertainty, valid=maps.valid, faces=faces, matches=matches,
            T_world_cam=make_pose(np.eye(3), np.array([0.0, 0.0, STEP_M * i])),
            keyframe_index=i - i % KEYFRAME_EVERY, keyframe_points=rng.normal(size=(KEYFRAME_POINTS, 3)),
        ))
    return views


def run(pair: Path, height: int, width: int, frames: int) -> list[str]:
    top, bottom, calib, source = _pair(pair, height, width)
    views = _views(top, bottom, calib, frames)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.rrd"
        times = []
        with RerunLogger(f"save:{path}") as logger:
            for view in views:
                t0 = time.perf_counter()
                logger.log_frame(view)
                times.append((time.perf_counter() - t0) * 1e3)
        size_kb = path.stat().st_size / frames / 1e3
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    return [
        f"# {os.cpu_count()} CPUs, load average {load}; {source}, {width}x{height}, {frames} frames",
        f"RerunLogger.log_frame (save, JPEG): median {statistics.median(times):.2f} ms, min {min(times):.2f} ms",
        f".rrd size: {size_kb:.1f} kB per frame",
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pair", type=Path, default=DEFAULT_PAIR, help="sequence folder; frame 0 is used")
    parser.add_argument("--height", type=int, default=256)
    parser.add_argument("--width", type=int, default=512)
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()
    lines = run(args.pair, args.height, args.width, args.frames)
    print("\n".join(lines))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
