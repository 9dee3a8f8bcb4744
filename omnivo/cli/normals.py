"""``omnivo normals (SEQ | IMAGE) --out DIR [--checkpoint FILE]``: surface normals per frame.

For each frame (the bottom image of a sequence, or the one image given), writes
``DIR/<frame name without extension>/``:

- ``normals.npy``: (H, W, 3) float32 unit normals in the camera frame, facing the camera
  (``shared/CONVENTIONS.md``);
- ``normals_ha.npy``: the same normals, heading-aligned;
- ``normals.png``: colour image of the camera-frame normals, RGB = (n + 1) / 2.

The default checkpoint is the bundled ``tiny`` model (``omnivo/nets/weights/normal_tiny.pt``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from omnivo.cli.stereo import parse_frames
from omnivo.errors import InputError
from omnivo.io.images import IMAGE_SUFFIXES, read_rgb, write_rgb
from omnivo.io.sequence import open_sequence

NORMALS_NPY = "normals.npy"
NORMALS_HA_NPY = "normals_ha.npy"
NORMALS_PNG = "normals.png"


@dataclass
class NormalsRunSummary:
    """What :func:`normals_to_folder` did."""

    out: Path
    checkpoint: Path
    frames: list[str] = field(default_factory=list)
    seconds_per_frame: float = 0.0
    """Mean network time per frame (excluding reading and writing files)."""


def _sources(path: str, fov_deg, frames: str | None):
    """(fov, [(name, loader)]) of a sequence folder or one image file."""
    p = Path(path)
    if p.is_dir():
        if fov_deg is not None:
            raise InputError("--fov applies to an IMAGE; a sequence has calib.yaml")
        seq = open_sequence(p)
        return seq.calib.fov_deg, [(seq.names[i], lambda i=i: seq[i].bottom) for i in parse_frames(frames, len(seq))]
    if p.suffix.lower() not in IMAGE_SUFFIXES:
        raise InputError(f"{p}: expected a sequence folder or an image ({', '.join(IMAGE_SUFFIXES)})")
    if frames is not None:
        raise InputError("--frames applies to a sequence, not to an IMAGE")
    return (None if fov_deg is None else tuple(fov_deg)), [(p.stem, lambda: read_rgb(p))]


def normals_to_folder(source: str, out: str | Path, checkpoint: str | None = None, *, fov_deg=None,
                      frames: str | None = None, device: str = "auto", progress: bool = True) -> NormalsRunSummary:
    """Estimate normals of every frame of ``source`` into ``out`` (module docstring) → summary."""
    from tqdm import tqdm

    from omnivo.nets.normal.inference import estimate_normals, load_normal_estimator, normals_to_rgb, resolve_checkpoint
    from omnivo.train.distributed import resolve_device

    ckpt = resolve_checkpoint(checkpoint)
    fov, items = _sources(source, fov_deg, frames)
    model = load_normal_estimator(ckpt, resolve_device(device))
    summary = NormalsRunSummary(out=Path(out), checkpoint=ckpt)
    seconds = 0.0
    for name, read in tqdm(items, desc="normals", unit="frame", disable=not progress):
        image = read()
        start = time.perf_counter()
        pred = estimate_normals(model, image, fov)
        seconds += time.perf_counter() - start
        folder = summary.out / name
        folder.mkdir(parents=True, exist_ok=True)
        np.save(folder / NORMALS_NPY, pred.normals_cam)
        np.save(folder / NORMALS_HA_NPY, pred.normals_ha)
        write_rgb(folder / NORMALS_PNG, normals_to_rgb(pred.normals_cam))
        summary.frames.append(name)
    summary.seconds_per_frame = seconds / max(len(summary.frames), 1)
    return summary


def register(subparsers) -> None:
    p = subparsers.add_parser("normals", help="surface normals per frame (learned heading-aligned prior)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("source", metavar="SEQ | IMAGE", help="a sequence folder (bottom images) or one ERP image")
    p.add_argument("--out", required=True, help="output folder (one sub-folder per frame)")
    p.add_argument("--checkpoint", help="normal estimator weights (default: the bundled tiny model)")
    p.add_argument("--fov", type=float, nargs=4, metavar=("LON0", "LON1", "LAT0", "LAT1"),
                   help="field of view of an IMAGE in degrees (default full sphere)")
    p.add_argument("--frames", help="frames of a sequence: 0:10, 3,5, 0:100:10 (default all)")
    p.add_argument("--device", default="auto", help="torch device (default: accelerator if any, else cpu)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    summary = normals_to_folder(args.source, args.out, args.checkpoint, fov_deg=args.fov, frames=args.frames,
                                device=args.device, progress=not args.quiet)
    print(f"{len(summary.frames)} frame(s) -> {summary.out} ({summary.checkpoint.name}, "
          f"{summary.seconds_per_frame:.3f} s/frame)")
    return 0
