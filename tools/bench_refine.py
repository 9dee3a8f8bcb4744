"""Figures of the ``refine`` backend against ``sgbm`` on the same held-out pairs (issue 19).

    python tools/bench_refine.py PAIRS_DIR [--pairs-1024 PAIRS_DIR] [--run RUN_DIR] [--checkpoint FILE]
                                 [--max-pairs 32] [--threads 2] [--out results/refine_bench.json]

For every pair of PAIRS_DIR both backends run in turn (the order alternates, so a changing machine load
hits both alike): MAE, BP-1, BP-2, D1 over all GT pixels, the low-texture ones
(:func:`omnivo.eval.stereo_metrics.low_texture_mask`) and those near depth edges (:func:`depth_edge_mask`),
AUSE of the uncertainty, and the calibration of σ: the mean and the median of |error| / σ (a Laplace
scale σ, as ``refine`` predicts, gives 1 and ln 2 = 0.693; sgbm's σ is a Gaussian-like scale).
Wall-clock ms per pair of each backend (``refine`` includes its sgbm pass), at the folder's size and on
``--pairs-1024``, with the ratio refine / sgbm of the medians of one run, and the same of the process's
CPU time (all its threads; steadier than the wall clock on a shared machine); ``--run`` adds the error along
training (the held-out evaluations in its metrics.jsonl). Prints a summary, writes the JSON.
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
from omnivo.eval import stereo_metrics as sm  # noqa: E402
from omnivo.io.pairs import open_pairs  # noqa: E402
from omnivo.stereo import load  # noqa: E402

DEFAULT_OUT = Path("results/refine_bench.json")
BACKENDS = ("sgbm", "refine")
FIGURES = ("mae", "bp1", "bp2", "d1", "ause", "coverage")
EDGE_JUMP_PX = 1.0
"""A GT disparity step above this between 4-neighbours (or a GT / no-GT border) is a depth edge."""
EDGE_RADIUS_PX = 3
"""Pixels within this many px (Chebyshev) of a depth edge are 'near depth edges'."""


def depth_edge_mask(gt_disparity: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels within EDGE_RADIUS_PX of a GT disparity jump > EDGE_JUMP_PX or of the GT's border."""
    import cv2

    d = np.asarray(gt_disparity, np.float32)
    edge = np.zeros(d.shape, bool)
    dv = np.abs(np.diff(d, axis=0)) > EDGE_JUMP_PX
    du = np.abs(np.diff(d, axis=1)) > EDGE_JUMP_PX
    edge[1:] |= dv
    edge[:-1] |= dv
    edge[:, 1:] |= du
    edge[:, :-1] |= du
    k = 2 * EDGE_RADIUS_PX + 1
    return cv2.dilate(edge.astype(np.uint8), np.ones((k, k), np.uint8)) > 0


def calibration(result, gt: np.ndarray) -> dict[str, float]:
    """Mean and median of |error| / σ over the GT pixels with an estimate."""
    ok = (gt > 0) & result.valid & np.isfinite(result.uncertainty)
    r = np.abs(result.disparity[ok] - gt[ok]) / np.maximum(result.uncertainty[ok], 1e-6)
    return {"err_over_sigma_mean": float(r.mean()), "err_over_sigma_median": float(np.median(r))} if r.size else {}


def pair_figures(result, pair) -> dict[str, dict[str, float]]:
    masks = {"all": None, "low_texture": sm.low_texture_mask(pair.bottom), "near_edges": depth_edge_mask(pair.gt_disparity)}
    out = {name: sm.pair_metrics(result.disparity, result.valid, pair.gt_disparity, uncertainty=result.uncertainty,
                                 subset=m) for name, m in masks.items()}
    out["all"].update(calibration(result, pair.gt_disparity))
    return out


def bench_folder(path: str, max_pairs: int, matchers: dict) -> dict:
    """Figures and timings of every backend on the first ``max_pairs`` pairs of ``path``."""
    from tqdm import tqdm

    folder = open_pairs(path)
    pairs = list(iter_eval_pairs(folder, min(max_pairs, len(folder))))
    for m in matchers.values():  # warm-up: lookup tables, the network load
        m(pairs[0].top, pairs[0].bottom, pairs[0].calib)
    per = {b: [] for b in matchers}
    ms = {b: [] for b in matchers}
    cpu_ms = {b: [] for b in matchers}
    for i, p in enumerate(tqdm(pairs, desc=f"bench-refine {Path(path).name}", unit="pair")):
        order = list(matchers) if i % 2 == 0 else list(matchers)[::-1]
        for b in order:
            t0, c0 = time.perf_counter(), time.process_time()
            r = matchers[b](p.top, p.bottom, p.calib)
            ms[b].append(1000.0 * (time.perf_counter() - t0))
            cpu_ms[b].append(1000.0 * (time.process_time() - c0))
            per[b].append(pair_figures(r, p))
    h, w = pairs[0].bottom.shape[:2]
    out = {"folder": path, "size": f"{w}x{h}", "pairs": len(pairs), "backends": {}}
    for b in matchers:
        summary = {s: sm.aggregate([x[s] for x in per[b]]) for s in ("all", "low_texture", "near_edges")}
        out["backends"][b] = {"summary": summary, "median_ms": float(np.median(ms[b])),
                              "mean_ms": float(np.mean(ms[b])), "median_cpu_ms": float(np.median(cpu_ms[b]))}
    s, r = out["backends"]["sgbm"], out["backends"]["refine"]
    out["time_ratio_refine_over_sgbm"] = r["median_ms"] / s["median_ms"]
    out["cpu_time_ratio_refine_over_sgbm"] = r["median_cpu_ms"] / s["median_cpu_ms"]
    out["improvement_percent"] = {
        f"{subset}_{k}": 100.0 * (1.0 - r["summary"][subset][k] / s["summary"][subset][k])
        for subset in ("all", "low_texture", "near_edges") for k in ("mae", "bp1", "bp2", "d1")
        if s["summary"][subset].get(k)}
    return out


def training_curve(run: Path) -> list[dict]:
    """(step, elapsed_s, held-out figures) of every evaluation of a training run."""
    rows, elapsed = [], {}
    for line in (run / "metrics.jsonl").read_text().splitlines():
        r = json.loads(line)
        if r.get("kind") == "train":
            elapsed[r["step"]] = r["elapsed_s"]
        elif r.get("kind") == "eval":
            rows.append({"elapsed_s": elapsed.get(r["step"]), **{k: v for k, v in r.items() if k != "kind"}})
    return rows


def _print(res: dict) -> None:
    for b, v in res["backends"].items():
        a, lt, ed = v["summary"]["all"], v["summary"]["low_texture"], v["summary"]["near_edges"]
        print(f"{res['size']:>9s} {b:7s} MAE {a['mae']:.3f}  BP-1 {100 * a['bp1']:.2f}%  BP-2 {100 * a['bp2']:.2f}%  "
              f"D1 {100 * a['d1']:.2f}%  AUSE {a.get('ause', float('nan')):.3f}  |e|/σ mean "
              f"{a.get('err_over_sigma_mean', float('nan')):.2f}  low-texture MAE {lt.get('mae', float('nan')):.3f}  "
              f"near-edges MAE {ed.get('mae', float('nan')):.3f}  {v['median_ms']:.1f} ms")
    print(f"{res['size']:>9s} time refine / sgbm {res['time_ratio_refine_over_sgbm']:.2f} (CPU time "
          f"{res['cpu_time_ratio_refine_over_sgbm']:.2f}); improvement % "
          + ", ".join(f"{k} {v:.1f}" for k, v in res["improvement_percent"].items()))


def main(argv=None) -> int:
    import cv2
    import torch

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("pairs")
    ap.add_argument("--pairs-1024", default=None, help="a 1024x512 pairs folder (timing and figures)")
    ap.add_argument("--run", default=None, help="training run folder (error along training)")
    ap.add_argument("--checkpoint", default=None, help="refine checkpoint (default: the bundled one)")
    ap.add_argument("--max-pairs", type=int, default=32)
    ap.add_argument("--threads", type=int, default=2, help="OpenCV and torch threads (default 2)")
    ap.add_argument("--out", default=str(DEFAULT_OUT))
    args = ap.parse_args(argv)
    cv2.setNumThreads(args.threads)
    torch.set_num_threads(args.threads)
    matchers = {"sgbm": load("sgbm"), "refine": load("refine", checkpoint=args.checkpoint, device="cpu")}
    load_before = os.getloadavg()
    results = [bench_folder(args.pairs, args.max_pairs, matchers)]
    _print(results[-1])
    if args.pairs_1024:
        results.append(bench_folder(args.pairs_1024, args.max_pairs, matchers))
        _print(results[-1])
    out = {"results": results, "checkpoint": args.checkpoint or "bundled", "threads": args.threads,
           "cpu_count": os.cpu_count(), "loadavg_before": load_before, "loadavg_after": os.getloadavg(),
           "machine": platform.machine(), "python": platform.python_version()}
    if args.run:
        out["training_curve"] = training_curve(Path(args.run))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"load average before {load_before[0]:.2f}, after {out['loadavg_after'][0]:.2f}; wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
