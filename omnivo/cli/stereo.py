"""``omnivo stereo (SEQ | TOP BOTTOM --baseline B) --out DIR``: disparity, depth, uncertainty per frame.

Writes, for each frame, ``DIR/<frame name without extension>/``:

- ``disparity.npy`` (float32 px), ``depth.npy`` (float32 m, 0 = invalid), ``uncertainty.npy``
  (float32 px, +inf where invalid), as in ``shared/CONVENTIONS.md``, for the bottom camera.  A rig
  with a ``rig:`` block in calib.yaml is rectified before stereo: depth and uncertainty are still
  for the ORIGINAL bottom camera, and its disparity, which only exists in the rectified frame, is
  written as ``disparity_rectified.npy`` / ``.png`` (on the rectified bottom image) instead;
- ``disparity.png``, ``depth.png``, ``uncertainty.png``: colour maps (``omnivo.viz.colormaps``,
  invalid pixels black) on fixed scales, the same for every frame of a rig, so colours compare
  across frames: disparity 0 … the disparity of :data:`DISPLAY_NEAR_DEPTH_M` at the horizon,
  depth (linear in 1/depth) :data:`DISPLAY_NEAR_DEPTH_M` … :data:`DISPLAY_FAR_DEPTH_M`, uncertainty
  (log) :data:`DISPLAY_UNCERTAINTY_PX`;
- ``points.ply``: the valid pixels as a point cloud in the bottom camera frame (metres), coloured
  with the bottom image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from omnivo.config import parse_settings
from omnivo.errors import InputError
from omnivo.geometry.erp import lat_range
from omnivo.geometry.rig import Rig
from omnivo.geometry.spherical_stereo import depth_to_disparity, depth_to_points
from omnivo.io.calib import Calib
from omnivo.io.images import read_rgb, write_rgb
from omnivo.io.sequence import open_sequence
from omnivo.stereo import load
from omnivo.stereo.rig_stereo import match_rig
from omnivo.viz.colormaps import colorize_depth, colorize_disparity, colorize_uncertainty

DISPLAY_NEAR_DEPTH_M = 1.0
"""Nearest depth of the colour scales (lightest colour)."""

DISPLAY_FAR_DEPTH_M = 20.0
"""Farthest depth of the depth colour scale (darkest colour)."""

DISPLAY_UNCERTAINTY_PX = (0.05, 5.0)
"""Uncertainty colour range (px, log scale)."""

MAP_NAMES = ("disparity", "depth", "uncertainty")


def parse_frames(spec: str | None, count: int) -> list[int]:
    """Frame selection → sorted unique indices in [0, count).

    spec: None (all), ``"A:B"`` / ``"A:B:S"`` / ``":B"`` (Python slice, end exclusive), ``"3,5,9"``,
    or a mix ``"0:4,10"``. Negative indices count from the end. InputError on nonsense or range errors.
    """
    if spec is None:
        return list(range(count))
    out: set[int] = set()
    for part in spec.split(","):
        part = part.strip()
        try:
            if ":" in part:
                bits = [int(b) if b.strip() else None for b in part.split(":")]
                if len(bits) > 3 or (len(bits) == 3 and bits[2] == 0):
                    raise ValueError
                out.update(range(count)[slice(*bits)])
            else:
                i = int(part)
                if not -count <= i < count:
                    raise InputError(f"--frames: frame {i} out of range (the sequence has {count} frames)")
                out.add(i % count)
        except ValueError:
            raise InputError(f"--frames: cannot read {part!r} (use e.g. 0:10, 3,5 or 0:10:2)") from None
    if not out:
        raise InputError(f"--frames {spec!r} selects no frame of the {count}")
    return sorted(out)


def display_max_disparity(calib, height: int) -> float:
    """Top of the disparity colour scale: disparity (px) of DISPLAY_NEAR_DEPTH_M at the horizon."""
    d = depth_to_disparity(DISPLAY_NEAR_DEPTH_M, math.pi / 2, float(calib.baseline))
    return float(d) * height / lat_range(calib.fov_deg)


def write_frame_outputs(folder: Path, result, bottom: np.ndarray, calib) -> None:
    """Write the npy maps, their colour-mapped PNGs and points.ply of one frame into ``folder``."""
    import open3d as o3d

    folder.mkdir(parents=True, exist_ok=True)
    rectified = result.disparity_rectified is not None
    disparity_name = "disparity_rectified" if rectified else "disparity"
    disparity = result.disparity_rectified if rectified else result.disparity
    np.save(folder / f"{disparity_name}.npy", disparity)
    for name in MAP_NAMES[1:]:
        np.save(folder / f"{name}.npy", getattr(result, name))
    vmax = display_max_disparity(calib, bottom.shape[0])
    write_rgb(folder / f"{disparity_name}.png", colorize_disparity(disparity, disparity > 0, vmax=vmax))
    write_rgb(folder / "depth.png", colorize_depth(result.depth, DISPLAY_NEAR_DEPTH_M, DISPLAY_FAR_DEPTH_M))
    lo, hi = DISPLAY_UNCERTAINTY_PX
    write_rgb(folder / "uncertainty.png", colorize_uncertainty(result.uncertainty, result.valid, lo, hi))
    points = depth_to_points(result.depth, calib.fov_deg)[result.valid]
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
    cloud.colors = o3d.utility.Vector3dVector(bottom[result.valid].astype(np.float64) / 255.0)
    o3d.io.write_point_cloud(str(folder / "points.ply"), cloud)


@dataclass
class StereoRunSummary:
    """What :func:`stereo_to_folder` did: output folder, backend, frame names, valid share per frame."""

    out: Path
    backend: str
    frames: list[str] = field(default_factory=list)
    valid_share: list[float] = field(default_factory=list)


def _image_pair_source(top_path: str, bottom_path: str, baseline: float | None, fov_deg):
    if baseline is None:
        raise InputError("--baseline (m) is required with a TOP BOTTOM image pair")
    calib = Calib(baseline=baseline, fov_deg=None if fov_deg is None else tuple(fov_deg))
    name = Path(bottom_path).stem
    top, bottom = read_rgb(top_path), read_rgb(bottom_path)
    if top.shape != bottom.shape:
        raise InputError(f"{top_path} is {top.shape[1]}x{top.shape[0]} but {bottom_path} is "
                         f"{bottom.shape[1]}x{bottom.shape[0]}")
    rig = Rig(bottom.shape[0], bottom.shape[1], calib.baseline, calib.fov_deg)
    return calib, rig, [(name, lambda: (top, bottom))]


def _sequence_source(path: str, frames: str | None):
    seq = open_sequence(path)

    def loader(i):
        def read():
            frame = seq[i]
            return frame.top, frame.bottom
        return read

    return seq.calib, seq.rig, [(seq.names[i], loader(i)) for i in parse_frames(frames, len(seq))]


def stereo_to_folder(inputs: list[str], out: str | Path, backend: str = "sgbm", *, baseline=None,
                     fov_deg=None, frames: str | None = None, config: dict | None = None,
                     progress: bool = True) -> StereoRunSummary:
    """Run backend ``backend`` on a sequence folder (one input) or a TOP BOTTOM image pair (two).

    Writes ``out/<frame name>/`` as in the module docstring; returns a :class:`StereoRunSummary`.
    """
    from tqdm import tqdm

    if len(inputs) == 1:
        if baseline is not None or fov_deg is not None:
            raise InputError("--baseline/--fov apply to a TOP BOTTOM pair; a sequence has calib.yaml")
        calib, rig, items = _sequence_source(inputs[0], frames)
    elif len(inputs) == 2:
        if frames is not None:
            raise InputError("--frames applies to a sequence, not to a TOP BOTTOM pair")
        calib, rig, items = _image_pair_source(inputs[0], inputs[1], baseline, fov_deg)
    else:
        raise InputError(f"expected SEQ or TOP BOTTOM, got {len(inputs)} paths")
    matcher = load(backend, **(config or {}))
    summary = StereoRunSummary(out=Path(out), backend=backend)
    for name, read in tqdm(items, desc=f"stereo {backend}", unit="frame", disable=not progress):
        top, bottom = read()
        result = match_rig(matcher, top, bottom, rig)
        write_frame_outputs(summary.out / name, result, bottom, calib)
        summary.frames.append(name)
        summary.valid_share.append(float(result.valid.mean()))
    return summary


def register(subparsers) -> None:
    p = subparsers.add_parser("stereo", help="disparity, depth, uncertainty and point clouds per frame",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("inputs", nargs="+", metavar="SEQ | TOP BOTTOM",
                   help="a sequence folder, or a top and a bottom ERP image")
    p.add_argument("--out", required=True, help="output folder (one sub-folder per frame)")
    p.add_argument("--stereo", default="sgbm", help="stereo backend (default: sgbm)")
    p.add_argument("--baseline", type=float, help="baseline in metres (TOP BOTTOM pair only)")
    p.add_argument("--fov", type=float, nargs=4, metavar=("LON0", "LON1", "LAT0", "LAT1"),
                   help="field of view in degrees (TOP BOTTOM pair only; default full sphere)")
    p.add_argument("--frames", help="frames of a sequence: 0:10, 3,5, 0:100:10 (default all)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="backend config value, e.g. --set min_depth=0.3 (repeatable)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    summary = stereo_to_folder(args.inputs, args.out, args.stereo, baseline=args.baseline, fov_deg=args.fov,
                               frames=args.frames, config=parse_settings(args.set), progress=not args.quiet)
    mean_valid = float(np.mean(summary.valid_share)) if summary.valid_share else 0.0
    print(f"{len(summary.frames)} frame(s) -> {summary.out} ({summary.backend}, "
          f"{100 * mean_valid:.1f} % valid pixels)")
    return 0
