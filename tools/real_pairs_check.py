"""Check stereo backends on the real top-bottom pairs of ``../shared/data/360sdnet_realworld``.

    python tools/real_pairs_check.py [--data ../shared/data/360sdnet_realworld] [--backends sgbm cubemap]
                                     [--images results/tmp/real_pairs] [--out results/real_pairs.json]

No ground truth exists for these pairs (hall, room, stairs; 1024×512, baseline 0.2 m), so two
checks that need none:

- **Photometric warp**: the top image warped onto the bottom with the estimated disparity
  (``top_to_bottom_grid``; invalid pixels use disparity 0) against the bottom image: mean absolute RGB
  difference (0–255) over the pixels with polar angle θ ≥ NADIR_EXCLUDE_DEG (the rig's tripod and
  the cameras' own housings fill the view below that and are much nearer than any scene surface),
  divided by the same error with zero disparity. ``ratio`` ≤ 0.3 on average over the three is the
  issue's target; the cameras' exposure differs, which sets a floor under the ratio.
- **Wall planarity**: the 3D points (bottom camera frame, from the depth) of a hand-picked wall
  window per scene (WALL_REGIONS_DEG, a longitude/latitude box inside one plain wall: hall — the green
  end wall, room — the grey wall panel left of the whiteboard, stairs — the white wall right of the
  upper flight). A RANSAC plane (inliers within RANSAC_REL_THRESHOLD × the median depth of the window)
  is refitted to its inliers by SVD; reported: RMS distance of ALL valid window points to that plane
  (m), the same for the inliers, the inlier share and the window's median depth.

The per-frame outputs (npy maps, colour PNGs, points.ply) are written under ``--images`` for looking
at them; the figures go to stdout and ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from omnivo.calib.sequence import CalibrateConfig, calibrate_sequence  # noqa: E402
from omnivo.cli.stereo import write_frame_outputs  # noqa: E402
from omnivo.geometry.rig import Rig  # noqa: E402
from omnivo.geometry.erp import lonlat_grid, polar_angle_rows  # noqa: E402
from omnivo.geometry.spherical_stereo import depth_to_points, top_to_bottom_grid  # noqa: E402
from omnivo.io.sequence import open_sequence  # noqa: E402
from omnivo.stereo import load, match_rig  # noqa: E402

SCENES = ("hall", "room", "stairs")
DEFAULT_DATA = Path("../shared/data/360sdnet_realworld")

NADIR_EXCLUDE_DEG = 60.0
"""Pixels closer than this to the nadir (polar angle θ < 60°, i.e. more than 30° below the horizon)
are left out of the photometric check: tripod and rig parts (they reach up to ~35° below the horizon)."""

WALL_REGIONS_DEG = {
    "hall": (-40.0, 0.0, -18.0, 10.0),
    "room": (-88.0, -55.0, -35.0, 22.0),
    "stairs": (80.0, 130.0, -35.0, 25.0),
}
"""Wall windows (lon_min, lon_max, lat_min, lat_max) in degrees (lat −90 = up), one plain wall each."""

RANSAC_ITERATIONS = 500
RANSAC_REL_THRESHOLD = 0.03
"""RANSAC inlier distance as a share of the window's median depth."""
RANSAC_SEED = 0


def photometric_ratio(top: np.ndarray, bottom: np.ndarray, disparity: np.ndarray) -> dict[str, float]:
    """Mean |warped top − bottom| with the disparity vs with zero disparity, outside the nadir cap."""
    import cv2

    map_x, map_y = top_to_bottom_grid(disparity)
    warped = cv2.remap(top, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    rows = polar_angle_rows(bottom.shape[0]) >= math.radians(NADIR_EXCLUDE_DEG)
    b = bottom[rows].astype(np.float32)
    err = float(np.abs(warped[rows].astype(np.float32) - b).mean())
    zero = float(np.abs(top[rows].astype(np.float32) - b).mean())
    return {"error": err, "zero_disparity_error": zero, "ratio": err / zero}


def fit_plane_ransac(points: np.ndarray, threshold: float, rng: np.random.Generator):
    """RANSAC + SVD refit: points (N, 3) → (unit normal (3,), offset, inlier mask (N,))."""
    best = np.zeros(len(points), bool)
    for _ in range(RANSAC_ITERATIONS):
        p = points[rng.choice(len(points), 3, replace=False)]
        n = np.cross(p[1] - p[0], p[2] - p[0])
        norm = np.linalg.norm(n)
        if norm == 0:
            continue
        n /= norm
        inl = np.abs(points @ n - n @ p[0]) < threshold
        if inl.sum() > best.sum():
            best = inl
    centre = points[best].mean(axis=0)
    n = np.linalg.svd(points[best] - centre, full_matrices=False)[2][-1]
    return n, float(n @ centre), best


def wall_planarity(depth: np.ndarray, valid: np.ndarray, region_deg) -> dict[str, float]:
    """Plane fit of the valid 3D points in a lon/lat window (see the module docstring)."""
    lon, lat = lonlat_grid(*depth.shape)
    lon0, lon1, lat0, lat1 = (math.radians(x) for x in region_deg)
    window = (lon >= lon0) & (lon <= lon1) & (lat >= lat0) & (lat <= lat1)
    pts = depth_to_points(depth)[window & valid]
    median_depth = float(np.median(np.linalg.norm(pts, axis=1)))
    n, d, inl = fit_plane_ransac(pts, RANSAC_REL_THRESHOLD * median_depth, np.random.default_rng(RANSAC_SEED))
    dist = pts @ n - d
    return {"rms_m": float(np.sqrt(np.mean(dist ** 2))), "inlier_rms_m": float(np.sqrt(np.mean(dist[inl] ** 2))),
            "inlier_share": float(inl.mean()), "median_depth_m": median_depth,
            "window_valid_share": float(valid[window].mean()), "points": int(len(pts))}


def _calibrated_rig(seq) -> tuple[Rig, dict]:
    """The sequence's rig with the ``omnivo calibrate`` estimate of its one frame, and that estimate."""
    result = calibrate_sequence(seq, CalibrateConfig(frames=1))
    ext = result.extrinsics
    rig = Rig(seq.calib.height, seq.calib.width, seq.calib.baseline, seq.calib.fov_deg,
              np.array(ext.R_bottom_top), np.array(ext.t_bottom_top))
    return rig, {"rotation_deg": result.estimate.rotation_deg, "misalignment_before_px": result.misalignment_before_px,
                 "misalignment_after_px": result.misalignment_after_px}


def check(data: Path, backend: str, images: Path | None, calibrate: bool = False) -> dict:
    """The checks of one backend on the three pairs; with ``calibrate``, on the pairs rectified with
    the ``omnivo calibrate`` estimate (the photometric check then warps the rectified top image onto
    the rectified bottom one with the rectified disparity; depth is the original bottom camera's)."""
    matcher = load(backend)
    out = {}
    for scene in SCENES:
        seq = open_sequence(data / scene)
        frame = seq[0]
        rig, estimate = _calibrated_rig(seq) if calibrate else (seq.rig, None)
        r = match_rig(matcher, frame.top, frame.bottom, rig)
        top, bottom = rig.rectify_pair(frame.top, frame.bottom)
        disparity = r.disparity if r.disparity_rectified is None else r.disparity_rectified
        out[scene] = {"photometric": photometric_ratio(top, bottom, disparity),
                      "wall": wall_planarity(r.depth, r.valid, WALL_REGIONS_DEG[scene]),
                      "valid_share": float(r.valid.mean()), "calibration": estimate}
        if images is not None:
            write_frame_outputs(images / (backend + ("+calibrate" if calibrate else "")) / scene, r, frame.bottom,
                                seq.calib)
    out["mean_ratio"] = float(np.mean([out[s]["photometric"]["ratio"] for s in SCENES]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(DEFAULT_DATA))
    ap.add_argument("--backends", nargs="+", default=["sgbm", "cubemap"])
    ap.add_argument("--images", default="results/tmp/real_pairs", help="folder for the per-frame outputs ('' = none)")
    ap.add_argument("--out", default="results/real_pairs.json")
    ap.add_argument("--calibrate", action="store_true",
                    help="also run each backend on the pairs rectified with their omnivo calibrate estimate")
    args = ap.parse_args(argv)
    data = Path(args.data)
    if not all((data / s).is_dir() for s in SCENES):
        print(f"real pairs not found under {data}", file=sys.stderr)
        return 2
    images = Path(args.images) if args.images else None
    results = {b: check(data, b, images) for b in args.backends}
    if args.calibrate:
        results.update({f"{b}+calibrate": check(data, b, images, calibrate=True) for b in args.backends})
    for b, res in results.items():
        for s in SCENES:
            ph, wall = res[s]["photometric"], res[s]["wall"]
            print(f"{b:8s} {s:7s} photometric {ph['error']:5.2f} vs zero {ph['zero_disparity_error']:5.2f} "
                  f"(ratio {ph['ratio']:.3f}); wall RMS {100 * wall['rms_m']:.1f} cm (inliers "
                  f"{100 * wall['inlier_rms_m']:.1f} cm, {100 * wall['inlier_share']:.0f} %) at "
                  f"{wall['median_depth_m']:.2f} m; valid {100 * res[s]['valid_share']:.1f} %")
        print(f"{b:8s} mean photometric ratio {res['mean_ratio']:.3f}")
    meta = {"nadir_exclude_deg": NADIR_EXCLUDE_DEG, "wall_regions_deg": WALL_REGIONS_DEG,
            "ransac_rel_threshold": RANSAC_REL_THRESHOLD, "data": str(data)}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"settings": meta, "results": results}, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
