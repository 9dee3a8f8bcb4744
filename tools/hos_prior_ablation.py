#!/usr/bin/env python
"""Prior ablation of the stereo network (the paper's "Monocular Prior" ablation): the same
H-OmniStereo network trained (stage 2) with the frozen normal prior and with the side CNN alone
(``model.use_prior: false``), evaluated on held-out pairs: MAE, RMSE, BP-1, BP-2, D1, overall and on
low-texture pixels, and the network time per pair.

A variant without a given checkpoint is trained here with the stage-2 run config (``--set``
overrides apply to both, so they get the same data, steps and time budget).

    python tools/hos_prior_ablation.py --config tools/configs/hos_tiny.yaml \\
        --val /tmp/omnivo_normal_tiny/data/val_pairs --with-prior /tmp/omnivo_hos_tiny/disparity/final.pt \\
        --runs /tmp/omnivo_hos_tiny/ablation --out results/hos_prior_ablation

Writes ``OUT.json`` and ``OUT.md`` (the table) and prints the table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from omnivo.errors import OmnivoError

VARIANTS = {"prior": ("Normal prior + side CNN", True), "side_only": ("Side CNN alone", False)}
"""Variant key → (table label, use_prior)."""
COLUMNS = (("mae", "MAE", 1.0), ("rmse", "RMSE", 1.0), ("bp1", "BP-1 %", 100.0), ("bp2", "BP-2 %", 100.0),
           ("d1", "D1 %", 100.0), ("lowtex_mae", "low-tex MAE", 1.0), ("lowtex_bp1", "low-tex BP-1 %", 100.0),
           ("seconds_per_pair", "s / pair", 1.0))
"""Metric key, column title, display scale."""


def _checkpoint(variant: str, given: str | None, args) -> Path:
    """The variant's stage-2 weights: the given file, or a training run with use_prior set."""
    if given:
        return Path(given)
    from omnivo.config import parse_settings
    from omnivo.cli.train import train_from_file

    settings = {**parse_settings(args.set), "model.use_prior": VARIANTS[variant][1]}
    return train_from_file("disparity", args.config, Path(args.runs) / variant, resume=args.resume,
                           settings=settings).weights


def check_same_network(paths: dict[str, Path]) -> None:
    """The variants must differ in use_prior (and the prior) only, else two networks are compared."""
    from omnivo.nets.checkpoint import load_weights
    from omnivo.nets.stereo.inference import STAGE_DISPARITY

    cfgs = {v: load_weights(p, STAGE_DISPARITY)["model_config"] for v, p in paths.items()}
    for v, cfg in cfgs.items():
        if cfg["use_prior"] != VARIANTS[v][1]:
            raise OmnivoError(f"{paths[v]}: trained with use_prior {cfg['use_prior']}, given as the '{v}' variant")
    rest = {json.dumps({k: x for k, x in c.items() if k not in ("use_prior", "prior")}, sort_keys=True)
            for c in cfgs.values()}
    if len(rest) != 1:
        raise OmnivoError(f"the checkpoints {', '.join(map(str, paths.values()))} are different networks "
                          "(their configs differ beyond use_prior)")


def evaluate_checkpoint(path: Path, val: list[str], device, max_pairs: int | None, batch_size: int) -> dict:
    """Stage-2 validation figures of a stage-2 checkpoint on the held-out folders."""
    import torch
    from torch.utils.data import DataLoader
    from tqdm import tqdm

    from omnivo.nets.checkpoint import load_weights
    from omnivo.nets.stereo.inference import STAGE_DISPARITY, model_from_payload
    from omnivo.train.disparity_stage import evaluate_batches
    from omnivo.train.stereo_data import eval_dataset

    model = model_from_payload(load_weights(path, STAGE_DISPARITY), path).to(device).eval()
    dataset = eval_dataset(val, max_pairs)
    loader = tqdm(DataLoader(dataset, batch_size=batch_size), desc=f"eval {path.parent.name}", unit="batch")
    with torch.no_grad():
        return {**evaluate_batches(model, loader, device), "pairs": len(dataset)}


def markdown_table(rows: list[dict]) -> str:
    lines = ["| Prior | " + " | ".join(title for _, title, _ in COLUMNS) + " |", "|" + "---|" * (len(COLUMNS) + 1)]
    for r in rows:
        m = r["metrics"]
        lines.append(f"| {VARIANTS[r['variant']][0]} | " + " | ".join(f"{m[k] * s:.3f}" for k, _, s in COLUMNS) + " |")
    return "\n".join(lines)


def run_ablation(args) -> list[dict]:
    from omnivo.stereo.hos import resolve_device

    paths = {"prior": _checkpoint("prior", args.with_prior, args),
             "side_only": _checkpoint("side_only", args.side_only, args)}
    check_same_network(paths)
    device = resolve_device(args.device)
    return [{"variant": v, "checkpoint": str(p), "metrics": evaluate_checkpoint(p, args.val, device, args.max_pairs,
                                                                                args.batch_size)}
            for v, p in paths.items()]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", required=True, help="stage-2 run config (used to train missing variants)")
    p.add_argument("--val", nargs="+", required=True, help="held-out pairs folders (omnivo synth pairs)")
    p.add_argument("--with-prior", help="stage-2 weights of the network with the prior (else trained)")
    p.add_argument("--side-only", help="stage-2 weights of the side-CNN-only network (else trained)")
    p.add_argument("--runs", default="runs/hos_prior_ablation", help="run folders of variants trained here")
    p.add_argument("--resume", action="store_true", help="resume the variants' runs")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="run config override")
    p.add_argument("--max-pairs", type=int, help="evaluate only the first N held-out pairs")
    p.add_argument("--batch-size", type=int, default=2)
    p.add_argument("--device", default="auto")
    p.add_argument("--out", default="results/hos_prior_ablation", help="results path without extension")
    args = p.parse_args(argv)
    try:
        rows = run_ablation(args)
    except OmnivoError as e:
        print(f"hos_prior_ablation: error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    table = markdown_table(rows)
    out.with_suffix(".json").write_text(json.dumps({"val": args.val, "rows": rows}, indent=1) + "\n")
    out.with_suffix(".md").write_text(f"# H-OmniStereo prior ablation (stage 2)\n\nHeld-out data: "
                                      f"{', '.join(args.val)} ({rows[0]['metrics']['pairs']} pairs, whole "
                                      f"images).\n\n{table}\n")
    print(table)
    print(f"wrote {out.with_suffix('.json')} and {out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
