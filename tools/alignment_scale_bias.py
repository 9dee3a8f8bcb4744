"""Does the 3D–3D alignment shorten the motion when the depths are noisy?  Synthetic points, no images.

    .venv/bin/python tools/alignment_scale_bias.py [--sigmas 0 0.15 0.3 0.6] [--trials 40] [--points 300]
                                                   [--out results/alignment_scale_bias.json]

Each trial scatters points round a camera as outdoors (ground 1.5 m below, the rest 3–30 m away),
moves the camera 0.3 m forward, measures every point's disparity in both frames with Gaussian noise
of σ px (a 256-row ERP, 0.2 m baseline), lifts it to depth and a covariance as ``omnivo.vo.lifting``
does (σ_r = |∂r/∂d| · σ_d, the uncertainty filter's limits) and aligns the two point sets with
``omnivo.vo.alignment.align`` (the default config).  It prints the mean of |t̂| / |t| per σ, once with
the covariances of each point's own noisy depth (what the tracker does) and once with those of its
true depth: the difference is the bias that weighting a point by its own noisy depth brings (a point
whose depth came out short gets a smaller σ, so more weight).  A third column refines the same
alignment in disparities and directions with the depths estimated alongside
(``alignment.residuals: disparity``, :mod:`omnivo.vo.disparity_alignment`), which needs no true depth.
A tool, not a test (README, loop closure: where the stereo's scale bias comes from).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from omnivo.geometry.erp import lat_range, ray_to_lonlat
from omnivo.geometry.spherical_stereo import depth_to_disparity, disparity_to_depth
from omnivo.vo.alignment import align
from omnivo.vo.config import AlignmentConfig, LiftingConfig
from omnivo.vo.disparity_alignment import refine_alignment
from omnivo.vo.lifting import depth_sigma, direction_sigma, ray_covariances

ERP_HEIGHT = 256
BASELINE_M = 0.2
CAMERA_HEIGHT_M = 1.5
DEPTH_RANGE_M = (3.0, 30.0)
MAX_RANGE_M = 40.0
STEP_M = np.array([0.0, 0.0, 0.3])
"""The camera's motion between the two frames (forward)."""
MIN_DISPARITY_PX = 0.05


def scene(rng: np.random.Generator, n: int) -> np.ndarray:
    """(M, 3) points in the first camera's frame (y down): the ground below, the rest at 3–30 m."""
    dirs = rng.standard_normal((n, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    points = dirs * rng.uniform(*DEPTH_RANGE_M, n)[:, None]
    ground = points[:, 1] > 0
    points[ground] *= (CAMERA_HEIGHT_M / np.maximum(points[ground, 1], 1e-3))[:, None]
    return points[np.linalg.norm(points, axis=1) < MAX_RANGE_M]


def lift_noisy(points: np.ndarray, sigma_px: float, rng: np.random.Generator, true_covariance: bool,
               cfg: LiftingConfig = LiftingConfig()):
    """Points re-measured through a noisy disparity → (points (M, 3), covariances (M, 3, 3), usable (M,))."""
    px = lat_range(None) / ERP_HEIGHT
    r = np.linalg.norm(points, axis=1)
    rays = points / r[:, None]
    theta = np.pi / 2 - ray_to_lonlat(rays)[1]
    d = depth_to_disparity(r, theta, BASELINE_M) / px + sigma_px * rng.standard_normal(len(r))
    ok = d > MIN_DISPARITY_PX
    r_meas = np.where(ok, disparity_to_depth(np.maximum(d, MIN_DISPARITY_PX) * px, theta, BASELINE_M), 1.0)
    sigma_d = np.full(len(r), max(sigma_px, cfg.min_disparity_sigma_px))
    r_cov = r if true_covariance else r_meas
    s_r = depth_sigma(rays, r_cov, sigma_d, BASELINE_M, ERP_HEIGHT)
    cov = ray_covariances(rays, s_r, r_cov * direction_sigma(cfg, ERP_HEIGHT))
    usable = ok & (r_meas >= cfg.min_depth_m) & (r_meas <= cfg.max_depth_m)
    usable &= (s_r <= cfg.max_depth_sigma_m) & (s_r <= cfg.max_relative_depth_sigma * r_cov)
    return rays * r_meas[:, None], cov, usable, depth_sigma(rays, r_meas, sigma_d, BASELINE_M, ERP_HEIGHT)


def translation_ratio(sigma_px: float, trials: int, n: int, true_covariance: bool, seed: int = 0,
                      disparity_residuals: bool = False) -> dict:
    """Mean and median |t̂| / |t| over ``trials`` scenes (the same scenes and noise for every variant);
    ``disparity_residuals``: the alignment (own-depth covariances) then refined by
    :func:`omnivo.vo.disparity_alignment.refine_alignment`."""
    rng = np.random.default_rng(seed)
    ratios = []
    for trial in range(trials):
        points = scene(rng, n)
        p, cov_p, ok_p, s_p = lift_noisy(points, sigma_px, rng, true_covariance)
        q, cov_q, ok_q, s_q = lift_noisy(points - STEP_M, sigma_px, rng, true_covariance)
        ok = ok_p & ok_q
        res = align(p[ok], q[ok], cov_p[ok], cov_q[ok], AlignmentConfig(), rng=np.random.default_rng(trial))
        if disparity_residuals:
            res = refine_alignment(res, q[ok], s_q[ok], p[ok], s_p[ok], direction_sigma(LiftingConfig(), ERP_HEIGHT),
                                   BASELINE_M, AlignmentConfig())
        if res.success:
            ratios.append(float(np.linalg.norm(res.T_dst_src[:3, 3]) / np.linalg.norm(STEP_M)))
    return {"mean": round(float(np.mean(ratios)), 4), "median": round(float(np.median(ratios)), 4),
            "aligned": len(ratios), "trials": trials}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sigmas", type=float, nargs="+", default=[0.0, 0.15, 0.3, 0.6])
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--points", type=int, default=300)
    ap.add_argument("--out", type=Path, default=Path("results/alignment_scale_bias.json"))
    args = ap.parse_args(argv)
    rows = []
    for sigma in args.sigmas:
        row = {"sigma_px": sigma, "own_depth_covariance": translation_ratio(sigma, args.trials, args.points, False),
               "true_depth_covariance": translation_ratio(sigma, args.trials, args.points, True),
               "disparity_residuals": translation_ratio(sigma, args.trials, args.points, False, disparity_residuals=True)}
        rows.append(row)
        print(f"σ {sigma} px: |t̂|/|t| {row['own_depth_covariance']['mean']} with each point's own noisy depth in its "
              f"covariance, {row['true_depth_covariance']['mean']} with its true depth, "
              f"{row['disparity_residuals']['mean']} refined in disparities", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"command": "tools/alignment_scale_bias.py", "step_m": STEP_M.tolist(),
                                    "erp_height": ERP_HEIGHT, "baseline_m": BASELINE_M, "rows": rows}, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
