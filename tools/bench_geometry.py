"""Time the geometry hot paths: cubemap projector build / ERP → faces / faces → ERP, and rig rectification.

    python tools/bench_geometry.py [--height 256] [--width 512] [--face-size 256] [--face-fov 90]
                                   [--repeats 50] [--out results/bench_geometry.txt]

Prints one line per figure (median and minimum over the repeats, milliseconds) and writes the
same lines to the results file.  The machine load is printed with them: timings on a shared
machine are an upper bound.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a script from a checkout: make `omnivo` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from omnivo.geometry.cubemap import CubemapConfig, CubemapProjector  # noqa: E402
from omnivo.geometry.poses import euler_rig_rotation  # noqa: E402
from omnivo.geometry.rectify import Rectifier  # noqa: E402

DEFAULT_OUT = Path("results") / "bench_geometry.txt"
BUILD_REPEATS = 5
RIG_ANGLES_DEG = (20.0, -30.0, 40.0)
RIG_BASELINE_M = 0.3


def _time_ms(fn, repeats: int) -> tuple[float, float]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times), min(times)


def run(height: int, width: int, face_size: int, face_fov: float, repeats: int) -> list[str]:
    cfg = CubemapConfig(face_size=face_size, fov_deg=face_fov)
    img = np.random.default_rng(0).integers(0, 256, (height, width, 3), dtype=np.uint8)
    R = euler_rig_rotation(*RIG_ANGLES_DEG)
    t = R @ np.array([0.0, -RIG_BASELINE_M, 0.0])
    proj = CubemapProjector(cfg, height, width)
    faces = proj.erp_to_faces(img)
    rect = Rectifier(height, width, R, t)
    figures = {
        f"CubemapProjector build ({width}x{height} ERP, face {face_size}, fov {face_fov})":
            _time_ms(lambda: CubemapProjector(cfg, height, width), BUILD_REPEATS),
        "erp_to_faces uint8 RGB": _time_ms(lambda: proj.erp_to_faces(img), repeats),
        "faces_to_erp uint8 RGB": _time_ms(lambda: proj.faces_to_erp(faces), repeats),
        f"Rectifier build ({width}x{height})": _time_ms(lambda: Rectifier(height, width, R, t), BUILD_REPEATS),
        "Rectifier.rectify uint8 RGB pair": _time_ms(lambda: rect.rectify(img, img), repeats),
    }
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    lines = [f"# {os.cpu_count()} CPUs, load average {load}"]
    lines += [f"{name}: median {med:.2f} ms, min {low:.2f} ms" for name, (med, low) in figures.items()]
    return lines


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--height", type=int, default=256)
    p.add_argument("--width", type=int, default=512)
    p.add_argument("--face-size", type=int, default=256)
    p.add_argument("--face-fov", type=float, default=90.0)
    p.add_argument("--repeats", type=int, default=50)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = p.parse_args(argv)
    lines = run(args.height, args.width, args.face_size, args.face_fov, args.repeats)
    print("\n".join(lines))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
