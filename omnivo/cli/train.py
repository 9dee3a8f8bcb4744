"""``omnivo train --stage normal|disparity|uncertainty --config FILE --out DIR``: train a learned model.

One entry point for the paper's three stages.  Distributed: launch the same command with
``torchrun --nproc_per_node N -m omnivo.cli.main train …`` (gloo on CPU, NCCL on GPU).
The run folder receives last.pt (resumable with --resume), final.pt, train_log.csv,
metrics.jsonl and model_card.md/json.
"""

from __future__ import annotations

from typing import Any

from omnivo.config import dotted_overrides, parse_settings
from omnivo.errors import ConfigError

STAGE_NAMES = ("normal", "disparity", "uncertainty", "refine")


def train_from_file(stage: str, config: str, out: str, *, resume: bool = False,
                    settings: dict[str, Any] | None = None, stop_at: int | None = None, progress: bool = True):
    """Read the run config (with ``--set`` overrides), check its stage, train → TrainResult."""
    from omnivo.train.config import load_run_config
    from omnivo.train.trainer import train

    overrides = dotted_overrides(settings or {})
    cfg = load_run_config(config, overrides)
    if cfg.stage != stage:
        raise ConfigError(f"{config}: stage is '{cfg.stage}' but --stage {stage} was given")
    return train(cfg, out, resume=resume, progress=progress, stop_at=stop_at, where=config)


def register(subparsers) -> None:
    p = subparsers.add_parser("train", help="train a learned model (normal prior, stereo, uncertainty)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--stage", required=True, choices=STAGE_NAMES, help="training stage")
    p.add_argument("--config", required=True, help="run config YAML (stage, model, data, optim, train)")
    p.add_argument("--out", required=True, help="run folder (checkpoints, logs, model card)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    p.add_argument("--stop-at", type=int, metavar="STEP",
                   help="stop at this global step with a resumable checkpoint (train in slices)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. --set train.steps=50 (repeatable)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    result = train_from_file(args.stage, args.config, args.out, resume=args.resume,
                             settings=parse_settings(args.set), stop_at=args.stop_at, progress=not args.quiet)
    if not result.finished:
        print(f"stopped at step {result.steps} ({result.wall_s / 60:.1f} min so far); continue with --resume")
        return 0
    if result.weights is None:  # a non-main torchrun process
        return 0
    figures = ", ".join(f"{k} {v:.4g}" for k, v in result.metrics.items() if isinstance(v, float))
    print(f"{result.steps} steps in {result.wall_s / 60:.1f} min, train loss {result.train_loss:.4g}"
          f"{'; val ' + figures if figures else ''}")
    print(f"weights: {result.weights}  model card: {result.card}")
    return 0
