#!/usr/bin/env python
"""Ablation of the heading-aligned normal representation (the paper's "Heading-aligned Normal
Representation" table): the same network trained on heading-aligned vs camera-frame targets,
evaluated on full images and on centre-cropped 180° × 180° regions (a FoV not seen in training).

The camera-frame variant is the same config with ``model.output_frame: camera`` (the head predicts
camera-frame normals; loss and metrics are unchanged since angles are rotation invariant).  A
variant without a given checkpoint is trained here with the run config (``--set`` overrides apply
to both, so they get the same data, steps and time budget).

    python tools/normal_ablation.py --config tools/configs/normal_tiny.yaml \\
        --val /tmp/omnivo_normal_tiny/data/val_pairs --ha-checkpoint /tmp/omnivo_normal_tiny/run/final.pt \\
        --runs /tmp/omnivo_normal_tiny/ablation --out results/normal_ablation

Writes ``OUT.json`` and ``OUT.md`` (the table) and prints the table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from omnivo.errors import OmnivoError

VARIANTS = {"heading_aligned": "Heading-aligned", "camera": "Camera frame"}
CROP_DEG = (180.0, 180.0)
THRESHOLD_KEYS = ("within_5_pct", "within_7.5_pct", "within_11.5_pct", "within_22.5_pct", "within_30_pct")


def _checkpoint(variant: str, given: str | None, args) -> Path:
    """The variant's weights: the given file, or a training run with output_frame = variant."""
    if given:
        return Path(given)
    from omnivo.config import parse_settings
    from omnivo.cli.train import train_from_file

    settings = {**parse_settings(args.set), "model.output_frame": variant}
    return train_from_file("normal", args.config, Path(args.runs) / variant, resume=args.resume,
                           settings=settings).weights


def _check_same_network(paths: dict[str, Path]) -> None:
    """The variants must differ in output_frame only (else the ablation compares two networks)."""
    from omnivo.nets.checkpoint import load_weights

    cfgs = {v: {**load_weights(p, "normal")["model_config"], "output_frame": None} for v, p in paths.items()}
    if len({json.dumps(c, sort_keys=True) for c in cfgs.values()}) != 1:
        raise OmnivoError(f"the checkpoints {', '.join(map(str, paths.values()))} are different networks "
                          "(their configs differ beyond output_frame)")
    for v, p in paths.items():
        frame = load_weights(p, "normal")["model_config"]["output_frame"]
        if frame != v:
            raise OmnivoError(f"{p}: trained with output_frame '{frame}', given as the '{v}' variant")


def markdown_table(rows: list[dict]) -> str:
    head = "| Setting | Target frame | MAE (°) | RMSE (°) | δ<5° | δ<7.5° | δ<11.5° | δ<22.5° | δ<30° |"
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        m = r["metrics"]
        cells = [r["setting"], VARIANTS[r["variant"]], f"{m['mean_deg']:.2f}", f"{m['rmse_deg']:.2f}",
                 *(f"{m[k]:.2f}" for k in THRESHOLD_KEYS)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def run_ablation(args) -> list[dict]:
    from omnivo.nets.normal.inference import load_normal_estimator
    from omnivo.train.distributed import resolve_device
    from omnivo.train.normal_stage import evaluate_folders

    paths = {"heading_aligned": _checkpoint("heading_aligned", args.ha_checkpoint, args),
             "camera": _checkpoint("camera", args.cam_checkpoint, args)}
    _check_same_network(paths)
    rows = []
    for setting, crop in (("Full", None), ("Centre-cropped 180°×180°", CROP_DEG)):
        for variant, path in paths.items():
            model = load_normal_estimator(path, resolve_device(args.device))
            metrics = evaluate_folders(model, args.val, tuple(args.size), crop, progress=True)
            rows.append({"setting": setting, "variant": variant, "checkpoint": str(path), "metrics": metrics})
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", required=True, help="stage-1 run config (used to train missing variants)")
    p.add_argument("--val", nargs="+", required=True, help="held-out folders with ground-truth normals")
    p.add_argument("--ha-checkpoint", help="weights of the heading-aligned variant (else trained)")
    p.add_argument("--cam-checkpoint", help="weights of the camera-frame variant (else trained)")
    p.add_argument("--runs", default="runs/normal_ablation", help="run folders of variants trained here")
    p.add_argument("--resume", action="store_true", help="resume the variants' runs")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="run config override")
    p.add_argument("--size", type=int, nargs=2, default=[512, 256], metavar=("W", "H"), help="evaluation size")
    p.add_argument("--device", default="auto")
    p.add_argument("--out", default="results/normal_ablation", help="results path without extension")
    args = p.parse_args(argv)
    try:
        rows = run_ablation(args)
    except OmnivoError as e:
        print(f"normal_ablation: error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    table = markdown_table(rows)
    out.with_suffix(".json").write_text(json.dumps({"size": args.size, "val": args.val, "rows": rows}, indent=1) + "\n")
    out.with_suffix(".md").write_text(f"# Heading-aligned vs camera-frame normal targets\n\n"
                                      f"Held-out data: {', '.join(args.val)}; evaluation size {args.size[0]}×{args.size[1]}.\n\n"
                                      f"{table}\n")
    print(table)
    print(f"wrote {out.with_suffix('.json')} and {out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
