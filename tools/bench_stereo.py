"""Benchmark stereo backends: milliseconds per pair on pairs folders (e.g. 512×256 and 1024×512).

    python tools/bench_stereo.py PAIRS_DIR [PAIRS_DIR ...] [--backends sgbm cubemap] [--max-pairs 30]
                                 [--threads 2] [--repeat 1] [--out results/stereo_bench.json]

For every folder and backend: the pairs are loaded into memory, one warm-up call is made, then every
pair is matched ``--repeat`` times with its own calibration (``pairs`` mode: a new baseline per pair, as
in eval-stereo) and once more with the first pair's calibration for all (``stream`` mode: one rig, as
in a sequence, so every lookup table is cached). OpenCV runs on ``--threads`` threads. Prints median /
mean / p90 wall-clock ms, the median process CPU ms (all threads; on an idle machine the wall time lies
between CPU / threads and CPU, whatever else runs) and the load average (the machine may be shared:
compare figures of one run only), and writes them to the JSON file.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from omnivo.cli.eval_stereo import iter_eval_pairs  # noqa: E402
from omnivo.io.pairs import open_pairs  # noqa: E402
from omnivo.stereo import load  # noqa: E402

DEFAULT_OUT = Path("results/stereo_bench.json")
DEFAULT_MAX_PAIRS = 30
P90 = 90


def _stats(ms: list[float], cpu_ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {"median_ms": float(np.median(a)), "mean_ms": float(a.mean()), "p90_ms": float(np.percentile(a, P90)),
            "median_cpu_ms": float(np.median(cpu_ms)), "calls": int(a.size)}


def bench_folder(path: str, backend: str, max_pairs: int, repeat: int) -> dict:
    """Timing figures of ``backend`` on the first ``max_pairs`` pairs of the folder ``path``."""
    folder = open_pairs(path)
    pairs = list(iter_eval_pairs(folder, min(max_pairs, len(folder))))
    matcher = load(backend)
    first = pairs[0]
    matcher(first.top, first.bottom, first.calib)
    modes = {}
    for mode in ("pairs", "stream"):
        ms, cpu = [], []
        for _ in range(repeat):
            for p in pairs:
                calib = p.calib if mode == "pairs" else first.calib
                t0, c0 = time.perf_counter(), time.process_time()
                matcher(p.top, p.bottom, calib)
                ms.append(1000.0 * (time.perf_counter() - t0))
                cpu.append(1000.0 * (time.process_time() - c0))
        modes[mode] = _stats(ms, cpu)
    h, w = first.bottom.shape[:2]
    return {"folder": path, "backend": backend, "size": f"{w}x{h}", "pairs": len(pairs), **modes}


def main(argv=None) -> int:
    import cv2

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folders", nargs="+", metavar="PAIRS_DIR")
    ap.add_argument("--backends", nargs="+", default=["sgbm", "cubemap"])
    ap.add_argument("--max-pairs", type=int, default=DEFAULT_MAX_PAIRS)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2, help="OpenCV threads (default 2)")
    ap.add_argument("--out", default=str(DEFAULT_OUT))
    args = ap.parse_args(argv)
    cv2.setNumThreads(args.threads)
    load_before = os.getloadavg()
    rows = []
    for path in args.folders:
        for backend in args.backends:
            r = bench_folder(path, backend, args.max_pairs, args.repeat)
            rows.append(r)
            pr = r["pairs"]
            print(f"{r['backend']:8s} {r['size']:>9s}  pairs: median {pr['median_ms']:6.1f} ms "
                  f"(mean {pr['mean_ms']:.1f}, p90 {pr['p90_ms']:.1f}, CPU {pr['median_cpu_ms']:.1f})"
                  f"   stream: median {r['stream']['median_ms']:6.1f} ms (CPU {r['stream']['median_cpu_ms']:.1f})"
                  f"  [{r['pairs']['calls']} calls]", flush=True)
    load_after = os.getloadavg()
    out = {"results": rows, "threads": args.threads, "cpu_count": os.cpu_count(),
           "loadavg_before": load_before, "loadavg_after": load_after,
           "machine": platform.machine(), "python": platform.python_version(), "opencv": cv2.__version__}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    print(f"load average before {load_before[0]:.2f}, after {load_after[0]:.2f} "
          f"({os.cpu_count()} CPUs); wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
