"""``omnivo eval-stereo PAIRS_DIR --stereo NAME``: stereo accuracy on pairs with ground truth.

Prints a Markdown table (all, low-texture and textured pixels: MAE, RMSE, BP-1, BP-2, D1, depth
MAE/RMSE/AbsRel, coverage, AUSE, sparsification) and the timing, and with ``--out DIR`` writes
``stereo_eval.md`` and ``stereo_eval.json`` (summary, per-pair figures, config). Definitions:
:mod:`omnivo.eval.stereo_metrics`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from omnivo.config import parse_settings
from omnivo.errors import InputError
from omnivo.eval.stereo_eval import EvalPair, StereoEvaluation, evaluate_stereo, write_evaluation
from omnivo.io.calib import Calib
from omnivo.io.pairs import open_pairs
from omnivo.stereo import load

PAIR_FIELDS = ("top", "bottom", "depth", "disparity", "mask", "meta")
"""Fields of a pairs folder the evaluation reads."""


def iter_eval_pairs(folder, count: int):
    """The first ``count`` pairs of an opened pairs folder as :class:`EvalPair` (GT masked by its valid bit)."""
    for i in range(count):
        s = folder.read(i, PAIR_FIELDS)
        if "baseline" not in s.meta:
            raise InputError(f"{folder.root}: meta of pair {folder.names[i]} has no baseline")
        calib = Calib(baseline=float(s.meta["baseline"]),
                      fov_deg=None if folder.fov_deg is None else tuple(folder.fov_deg))
        yield EvalPair(name=folder.names[i], top=s.top, bottom=s.bottom, calib=calib,
                       gt_disparity=np.where(s.valid, s.disparity, 0.0),
                       gt_depth=np.where(s.valid, s.depth, 0.0))


def eval_stereo_folder(pairs_dir: str | Path, backend: str = "sgbm", *, max_pairs: int | None = None,
                       config: dict | None = None, out: str | Path | None = None,
                       progress: bool = True) -> StereoEvaluation:
    """Evaluate backend ``backend`` on (the first ``max_pairs`` of) a pairs folder; optionally write files."""
    folder = open_pairs(pairs_dir)
    if max_pairs is not None and max_pairs < 1:
        raise InputError(f"--max-pairs must be ≥ 1, got {max_pairs}")
    count = len(folder) if max_pairs is None else min(max_pairs, len(folder))
    if count == 0:
        raise InputError(f"{pairs_dir}: the pairs folder holds no pair")
    matcher = load(backend, **(config or {}))
    evaluation = evaluate_stereo(matcher, iter_eval_pairs(folder, count), backend=backend,
                                 source=str(pairs_dir), progress=progress, total=count)
    if out is not None:
        write_evaluation(evaluation, out)
    return evaluation


def register(subparsers) -> None:
    p = subparsers.add_parser("eval-stereo", help="stereo accuracy on a pairs folder with ground truth",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("pairs", metavar="PAIRS_DIR", help="pairs folder (omnivo synth pairs)")
    p.add_argument("--stereo", default="sgbm", help="stereo backend (default: sgbm)")
    p.add_argument("--max-pairs", type=int, help="evaluate only the first N pairs")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="backend config value, e.g. --set min_depth=0.3 (repeatable)")
    p.add_argument("--out", help="folder for stereo_eval.md and stereo_eval.json")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    evaluation = eval_stereo_folder(args.pairs, args.stereo, max_pairs=args.max_pairs,
                                    config=parse_settings(args.set), out=args.out, progress=not args.quiet)
    print(evaluation.markdown(), end="")
    return 0
