"""``omnivo eval-normals DATA… [--checkpoint FILE | --pred DIR]``: normal accuracy against ground truth.

DATA are folders with ground-truth normals (``omnivo synth`` pairs or sequence folders, searched
recursively).  With a checkpoint (default: the bundled model) every image is resized to ``--size``
(scaled by its FoV), optionally centre-cropped to ``--crop-deg`` (the paper's 180° × 180° test;
the crop is what the network sees, with its true lon/lat) and predicted.  With ``--pred`` the
``normals.npy`` files written by ``omnivo normals`` for one DATA folder are compared at the
ground truth's resolution.  Prints mean / RMSE angular error (deg) and the shares (%) of pixels
under 5°, 7.5°, 11.5°, 22.5° and 30°; ``--out`` also writes them as JSON.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from omnivo.cli.normals import NORMALS_NPY
from omnivo.errors import InputError
from omnivo.eval.normal_metrics import NormalMetricsAccumulator

DEFAULT_SIZE = (512, 256)


def _metrics_of_predictions(data: str, pred: str) -> dict[str, float]:
    from omnivo.train.normal_data import ItemReader, find_items

    acc = NormalMetricsAccumulator()
    reader = ItemReader()
    items = find_items([data])
    for item in items:
        path = Path(pred) / item.name / NORMALS_NPY
        if not path.is_file():
            raise InputError(f"{path}: missing (run `omnivo normals {item.root} --out {pred}` first)")
        gt = reader.read(item).normals_cam
        est = np.load(path, allow_pickle=False)
        if est.shape != gt.shape:
            raise InputError(f"{path}: shape {est.shape} differs from the ground truth's {gt.shape}")
        acc.add(est, gt)
    return {**acc.result().to_dict(), "images": len(items)}


def eval_normals(data: list[str], *, checkpoint: str | None = None, pred: str | None = None,
                 size: tuple[int, int] = DEFAULT_SIZE, crop_deg: tuple[float, float] | None = None,
                 device: str = "auto", progress: bool = True) -> dict[str, float]:
    """Metrics dict (``mean_deg``, ``rmse_deg``, ``within_<t>_pct``, ``count``, ``images`` and, with a
    model, ``seconds_per_image``) of a checkpoint or of a folder of predictions."""
    if pred is not None:
        if checkpoint is not None or crop_deg is not None or len(data) != 1:
            raise InputError("--pred takes one DATA folder and no --checkpoint/--crop-deg "
                             "(a crop is evaluated by running the model on it)")
        return _metrics_of_predictions(data[0], pred)
    from omnivo.nets.normal.inference import load_normal_estimator
    from omnivo.train.distributed import resolve_device
    from omnivo.train.normal_stage import evaluate_folders

    model = load_normal_estimator(checkpoint, resolve_device(device))
    return evaluate_folders(model, data, tuple(size), crop_deg, progress=progress)


def format_metrics(metrics: dict[str, float]) -> str:
    """One line per figure."""
    return "\n".join(f"{k:18s} {v:.4g}" if isinstance(v, float) else f"{k:18s} {v}" for k, v in metrics.items())


def register(subparsers) -> None:
    p = subparsers.add_parser("eval-normals", help="angular accuracy of predicted normals against ground truth",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("data", nargs="+", metavar="DATA", help="folders with ground-truth normals")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--checkpoint", help="normal estimator weights (default: the bundled tiny model)")
    src.add_argument("--pred", help="folder written by `omnivo normals` for the one DATA folder")
    p.add_argument("--size", type=int, nargs=2, default=list(DEFAULT_SIZE), metavar=("W", "H"),
                   help="evaluation size of a full-sphere image (default 512 256)")
    p.add_argument("--crop-deg", type=float, nargs=2, metavar=("LON", "LAT"),
                   help="evaluate the centred crop of this span, e.g. 180 180")
    p.add_argument("--device", default="auto", help="torch device (default: accelerator if any, else cpu)")
    p.add_argument("--out", help="also write the metrics to this JSON file")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    metrics = eval_normals(args.data, checkpoint=args.checkpoint, pred=args.pred, size=tuple(args.size),
                           crop_deg=None if args.crop_deg is None else tuple(args.crop_deg),
                           device=args.device, progress=not args.quiet)
    print(format_metrics(metrics))
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(metrics, indent=1) + "\n")
        print(f"wrote {out}")
    return 0
