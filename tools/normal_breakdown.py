"""Where a normal estimator's error is: held-out mean angular error by rig tilt and by scene kind.

    python tools/normal_breakdown.py DATA/val_pairs [--checkpoint FILE] [--out results/normal_tiny_breakdown.json]

For each pair of an ``omnivo synth pairs`` folder: the prediction on the bottom image (its own size),
the angular error against the camera-frame ground truth on the pixels that have one, the rig's tilt
(angle between the camera's y axis and the world's vertical, from ``meta/T_world_cam``) and the scene
kind (``meta/scene_kind``).  Errors are pooled over the pixels of each group with ``NormalMetricsAccumulator``,
as in ``omnivo eval-normals``; the groups are tilt bins (TILT_BINS_DEG) and scene kinds.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

TILT_BINS_DEG = (0.0, 15.0, 30.0, 45.0, 90.0)
"""Edges of the tilt groups (the generator draws roll and pitch in ±45°)."""
WITHIN_KEY = "within_11.5_pct"
"""The δ share printed beside the mean (all shares of ``NormalMetrics`` are in the results file)."""


def tilt_deg(T_world_cam) -> float:
    """Angle (°) between the camera's y axis and the world's vertical (y) axis, sign ignored."""
    R = np.asarray(T_world_cam, dtype=np.float64)[:3, :3]
    return float(np.degrees(np.arccos(np.clip(abs(R[1, 1]), 0.0, 1.0))))


def group_rows(rows: list[dict]) -> dict[str, dict]:
    """rows: {"tilt_deg", "kind", "metrics": NormalMetricsAccumulator} per image → per group (tilt bins,
    then scene kinds) the number of images and the metrics of their pooled pixels."""
    from omnivo.eval.normal_metrics import NormalMetricsAccumulator

    def pooled(sel: list[dict]) -> dict:
        acc = NormalMetricsAccumulator()
        for r in sel:
            acc.merge(r["metrics"])
        return {"images": len(sel), **acc.result().to_dict()}

    rows = [r for r in rows if r["metrics"].count]
    selections = {f"tilt {lo:g}-{hi:g} deg": [r for r in rows if lo <= r["tilt_deg"] < hi]
                  for lo, hi in zip(TILT_BINS_DEG[:-1], TILT_BINS_DEG[1:])}
    selections.update({f"kind {k}": [r for r in rows if r["kind"] == k] for k in sorted({r["kind"] for r in rows})})
    return {name: pooled(sel) for name, sel in selections.items() if sel}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data", help="an omnivo synth pairs folder with normals/ and meta/")
    p.add_argument("--checkpoint", help="normal checkpoint (default: the bundled one)")
    p.add_argument("--max-pairs", type=int)
    p.add_argument("--out", default="results/normal_tiny_breakdown.json")
    args = p.parse_args(argv)

    from tqdm import tqdm

    from omnivo.eval.normal_metrics import NormalMetricsAccumulator
    from omnivo.io.pairs import open_pairs
    from omnivo.nets.normal.inference import estimate_normals, load_normal_estimator, resolve_checkpoint

    pairs = open_pairs(args.data)
    model = load_normal_estimator(args.checkpoint)
    rows = []
    for i in tqdm(range(min(len(pairs), args.max_pairs or len(pairs))), desc="pairs"):
        s = pairs.read(i, ("bottom", "normals", "meta"))
        acc = NormalMetricsAccumulator()  # skips the pixels without ground truth, as eval-normals does
        acc.add(estimate_normals(model, s.bottom, pairs.fov_deg).normals_cam, s.normals)
        rows.append({"tilt_deg": tilt_deg(s.meta["T_world_cam"]), "kind": s.meta.get("scene_kind", "unknown"),
                     "metrics": acc})
    result = {"data": args.data, "checkpoint": str(resolve_checkpoint(args.checkpoint)), "pairs": len(rows),
              "groups": group_rows(rows)}
    for name, g in result["groups"].items():
        print(f"{name:22s} {g['images']:4d} images  mean {g['mean_deg']:6.2f}°  {WITHIN_KEY} {g[WITHIN_KEY]:5.1f}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print("wrote", args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
