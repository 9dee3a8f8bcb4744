"""Where the odometry's scale bias comes from: the 3D–3D alignment's point weights (issue "Loop closure").

    .venv/bin/python tools/scale_bias_oracle.py SEQ [SEQ ...] [--weights own gt window] [--window-deg 20]
                                               [--no-photometric] [--frames N] [--out results/scale_bias_oracle.json]

A lifted point's covariance (``omnivo.vo.lifting``) is computed from its own measured depth r: σ_r ∝ r²
along the ray, σ_⊥ ∝ r across it.  A point whose disparity noise made it nearer than it is thus gets
more weight, and with it the translations it implies, which are shorter too: the alignment leans on
points measured too near, a scale bias (a trajectory too short).  This tool tracks each sequence (the
default config, stereo ``sgbm``, no map, loops off, frames in turn) with the covariances computed from

- ``own``: each point's own depth (what omnivo does);
- ``gt``: the rendered depth at the point (an oracle: the points themselves keep the sgbm depth);
- ``window``: the depth of the mean inverse depth of the valid sgbm pixels in a ``--window-deg`` window
  around the point (a weight that a point's own noise barely moves);

and prints ATE (SE(3)), ATE and scale after a Sim(3) alignment (scale > 1: the trajectory is too short)
and RTE, to stdout and ``--out``.  A diagnostic, not a test (``gt`` needs the sequence's depth/ folder).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from omnivo.geometry.bilinear import bilinear_taps  # noqa: E402
from omnivo.geometry.erp import is_full_sphere, lat_range, ray_to_pixel  # noqa: E402
from omnivo.io.sequence import open_sequence  # noqa: E402
from omnivo.vo import lifting  # noqa: E402
from omnivo.vo.config import OdometryConfig  # noqa: E402
from omnivo.vo.odometry import Odometry  # noqa: E402

MIN_WINDOW_SHARE = 0.25
"""A window with fewer valid pixels than this share gives no weighting depth (the point's own is used)."""


def window_inverse_depth(depth: np.ndarray, valid: np.ndarray, window_deg: float, fov_deg=None) -> np.ndarray:
    """Mean inverse depth of the valid pixels in a ``window_deg`` square window, (H, W) (0: none);
    columns wrap around a full sphere."""
    h, w = depth.shape
    k = max(3, 2 * int(round(window_deg / math.degrees(lat_range(fov_deg)) * h / 2)) + 1)
    ok = (valid & (depth > 0)).astype(np.float32)
    inv = np.where(ok > 0, 1.0 / np.where(ok > 0, depth, 1.0), 0.0).astype(np.float32)
    pad = k // 2 if is_full_sphere(fov_deg) else 0
    if pad:
        inv, ok = (cv2.copyMakeBorder(m, 0, 0, pad, pad, cv2.BORDER_WRAP) for m in (inv, ok))
    total, share = (cv2.boxFilter(m, -1, (k, k), borderType=cv2.BORDER_REFLECT)[:, pad:pad + w] for m in (inv, ok))
    return np.where(share >= MIN_WINDOW_SHARE, total / np.maximum(share, 1e-9), 0.0).astype(np.float32)


def depth_at(rays: np.ndarray, inverse_depth: np.ndarray, fov_deg=None) -> np.ndarray:
    """Depth (N,) of an inverse-depth map read bilinearly at rays (N, 3); 0 where a neighbour has none."""
    h, w = inverse_depth.shape
    u, v = ray_to_pixel(rays, w, h, fov_deg)
    taps = bilinear_taps(u, v, h, w, wrap=is_full_sphere(fov_deg))
    c = taps.corners(inverse_depth)
    ok = taps.inside & (c > 0).all(0)
    return np.where(ok, 1.0 / np.where(ok, taps.combine(np.where(ok, c, 1.0)), 1.0), 0.0)


class WeightedOdometry(Odometry):
    """The tracker with the lifted points' covariances computed at a chosen depth (module docstring)."""

    def __init__(self, cfg, stereo, rig, weights: str, window_deg: float, gt_depth_of):
        super().__init__(cfg, stereo, rig)
        self.weights, self.window_deg, self.gt_depth_of = weights, window_deg, gt_depth_of
        self._frame = None
        self._map: tuple[int, np.ndarray] | None = None  # (frame index, its inverse-depth map)

    def track(self, frame, stereo=None):
        self._frame = frame
        return super().track(frame, stereo)

    def _inverse_depth_of(self, stereo) -> np.ndarray:
        """The current frame's map: with loops and relocalisation off, every lift of a frame (its
        keypoints, then the matches of the edges that end at it) happens while it is tracked."""
        index = self._frame.index
        if self._map is None or self._map[0] != index:
            if self.weights == "gt":
                gt = self.gt_depth_of(self._frame)
                inv = np.where(gt > 0, 1.0 / np.where(gt > 0, gt, 1.0), 0.0).astype(np.float32)
            else:
                inv = window_inverse_depth(stereo.depth, stereo.valid, self.window_deg, self.rig.fov_deg)
            self._map = (index, inv)
        return self._map[1]

    def _lift(self, rays, stereo):
        res = super()._lift(rays, stereo)
        if self.weights == "own":
            return res
        cfg, rig, h = self.cfg.lifting, self.rig, stereo.depth.shape[0]
        r_w = depth_at(rays, self._inverse_depth_of(stereo), rig.fov_deg)
        r_w = np.where(r_w > 0, r_w, res.depth)
        ok = res.valid & (r_w > 0)
        s_d = np.maximum(lifting.sample_depth(rays, stereo.depth, stereo.uncertainty, rig.fov_deg)[1],
                         cfg.min_disparity_sigma_px)
        s_r = lifting.depth_sigma(rays, np.where(ok, r_w, 1.0), s_d, rig.baseline, h, rig.fov_deg)
        across = r_w * lifting.direction_sigma(cfg, h, rig.fov_deg)
        res.covariances = lifting.ray_covariances(rays, np.where(np.isfinite(s_r) & ok, s_r, 1.0),
                                                  np.where(ok, across, 1.0))
        return res


def figures(seq_dir: Path, weights: str, window_deg: float, photometric: bool, frames: int | None) -> dict | None:
    """Track one sequence with one weighting; ATE / Sim(3) ATE and scale / RTE against its ground truth
    (None: ``gt`` weights on a sequence without ground-truth depth)."""
    import omnivo.stereo
    from evo.core.trajectory import PosePath3D
    from omnivo.eval.trajectory import evaluate

    seq = open_sequence(seq_dir)
    if weights == "gt" and not seq.has_depth:
        return None
    cfg = OdometryConfig()
    cfg.photometric.enabled = photometric
    cfg.map.enabled = False
    vo = WeightedOdometry(cfg, omnivo.stereo.load("sgbm"), seq.rig, weights, window_deg,
                          lambda frame: np.nan_to_num(np.asarray(frame.depth_gt, np.float32)))
    n = len(seq) if frames is None else min(frames, len(seq))
    for i in range(n):
        vo.track(seq[i])
    run = vo.finish()
    ref, est = PosePath3D(poses_se3=list(seq.gt_poses[run.indices])), PosePath3D(poses_se3=list(run.poses))
    se3, sim3 = evaluate(ref, est, align="se3"), evaluate(ref, est, align="sim3")
    return {"sequence": seq_dir.name, "weights": weights, "photometric": photometric, "frames": n,
            "ate_cm": round(100 * se3.ate.stats.rmse, 3), "ate_sim3_cm": round(100 * sim3.ate.stats.rmse, 3),
            "sim3_scale": round(sim3.scale, 4), "rte_mm": round(1000 * se3.rte.stats.rmse, 3)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("sequences", nargs="+", type=Path)
    p.add_argument("--weights", nargs="+", choices=("own", "gt", "window"), default=["own", "gt", "window"])
    p.add_argument("--window-deg", type=float, default=20.0)
    p.add_argument("--no-photometric", action="store_true", help="the 3D–3D alignment alone")
    p.add_argument("--frames", type=int)
    p.add_argument("--out", type=Path, default=Path("results/scale_bias_oracle.json"))
    args = p.parse_args(argv)
    rows = []
    for seq_dir in args.sequences:
        for weights in args.weights:
            row = figures(seq_dir, weights, args.window_deg, not args.no_photometric, args.frames)
            if row is None:
                print(f"{seq_dir}: no ground-truth depth, no 'gt' weights", flush=True)
                continue
            rows.append(row)
            print(json.dumps(row), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"command": " ".join(["tools/scale_bias_oracle.py", *(argv or sys.argv[1:])]),
                                    "window_deg": args.window_deg, "rows": rows}, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
