"""Each alignment edge's error, 3D–3D against the disparity refinement, in one run of the tracker.

    .venv/bin/python tools/alignment_edge_errors.py SEQ [SEQ ...] [--stereo sgbm|gt] [--noise SIGMA_PX BLUR_PX]
                                                    [--out results/alignment_edge_errors.json]

The tracker runs with ``alignment.residuals: disparity`` and the photometric step off, but every edge
keeps the 3D–3D pose (so both estimators see the same matches, keyframes and graph); the refinement's
pose is recorded beside it.  Against the ground truth's relative pose it prints, per estimator, the
translation error (RMS and median, mm), the rotation error (RMS, °) and the median of |t̂| / |t| (below 1:
the motion came out short), and the stereo's disparity error at the aligned inliers (both frames'
points against the rendered depth along the same rays), median per bin of the rendered disparity:
whether the errors shrink the disparities toward their mean (near points measured too far, far ones
too near), which lengthens the motion in the disparity residuals.  ``--noise`` replaces the ``gt`` backend's disparity by the rendered one
plus zero-mean noise of σ px, Gaussian-blurred by BLUR px and rescaled to σ (as sgbm's errors are
smooth across the image).  A diagnostic tool, not a test (README, loop closure: the scale bias).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

DISPARITY_BINS_PX = ((0, 1), (1, 2), (2, 4), (4, 8), (8, 16), (16, 64))
"""Bins of the rendered disparity for the inliers' disparity errors."""
MAX_ERROR_PX = 3.0
"""Larger disparity errors are mismatches, left out of the medians."""
MIN_BIN_POINTS = 30
"""Bins with fewer inlier points are left out."""


def _noisy_ground_truth(sigma_px: float, blur_px: float) -> None:
    """Make the ``gt`` backend return the rendered disparity plus smooth zero-mean noise."""
    import cv2

    import omnivo.stereo.gt_depth as gt_depth
    from omnivo.stereo.base import StereoResult

    exact = gt_depth.GroundTruthDepth.from_frame

    def from_frame(self, frame, rig):
        r = exact(self, frame, rig)
        noise = np.random.default_rng(frame.index).standard_normal(r.disparity.shape).astype(np.float32)
        if blur_px > 0:
            noise = cv2.GaussianBlur(noise, (0, 0), blur_px)
            noise /= noise.std()
        d = r.disparity + sigma_px * noise
        return StereoResult.from_disparity(np.where(r.valid, d, 0), np.full(d.shape, max(sigma_px, 0.05), np.float32),
                                           r.valid & (d > 0), rig.baseline, rig.fov_deg)

    gt_depth.GroundTruthDepth.from_frame = from_frame


def edge_errors(seq_path: Path, stereo: str, work: Path) -> dict:
    """Run the tracker once on ``seq_path``; the per-edge figures of both estimators."""
    import omnivo.vo.odometry as odometry
    from omnivo.geometry.erp import lat_range
    from omnivo.geometry.poses import invert, log_so3
    from omnivo.geometry.spherical_stereo import point_disparity
    from omnivo.io.sequence import open_sequence
    from omnivo.vo.config import load_config
    from omnivo.vo.lifting import sample_depth
    from omnivo.vo.run import run_sequence

    seq = open_sequence(seq_path)
    px = lat_range(seq.rig.fov_deg) / seq.rig.height
    edges, errors, current = [], [], {}
    refine = odometry.refine_alignment
    track_align = odometry.Odometry._align

    def disparity_errors(index, points, inliers, baseline):
        """(measured − rendered disparity px, rendered disparity px) at the inlier points of frame ``index``."""
        rays = points / np.linalg.norm(points, axis=1)[:, None]
        depth_gt = seq[index].depth_gt
        r, _, ok = sample_depth(rays, depth_gt, np.ones_like(depth_gt), seq.rig.fov_deg)
        ok &= inliers
        d_gt = point_disparity(rays[ok] * r[ok, None], baseline)[0] / px
        return np.stack([point_disparity(points[ok], baseline)[0] / px - d_gt, d_gt], axis=1)

    def keep_points_pose(res, points_dst, sigma_dst, points_src, sigma_src, sigma_dir, baseline, cfg):
        refined = refine(res, points_dst, sigma_dst, points_src, sigma_src, sigma_dir, baseline, cfg)
        edges.append((current["pair"], res.T_dst_src.copy(), refined.T_dst_src))
        if res.success and seq.has_depth:
            errors.extend([disparity_errors(current["pair"][0], points_dst, res.inliers, baseline),
                           disparity_errors(current["pair"][1], points_src, res.inliers, baseline)])
        return res

    def align(self, ref, cur, T_init, timer):
        current["pair"] = (ref.index, cur.index)
        return track_align(self, ref, cur, T_init, timer)

    odometry.refine_alignment, odometry.Odometry._align = keep_points_pose, align
    try:
        cfg = load_config(None, {"stereo": stereo, "alignment": {"residuals": "disparity"},
                                 "photometric": {"enabled": False}})
        run_sequence(seq_path, work / seq_path.name, config=cfg, build_map=False, progress=False, evaluate=False)
    finally:
        odometry.refine_alignment, odometry.Odometry._align = refine, track_align
    gt = seq.gt_poses
    out = {"edges": len(edges)}
    if errors:
        e = np.concatenate(errors)
        e = e[np.abs(e[:, 0]) < MAX_ERROR_PX]
        out["inlier_disparity_error_px_by_disparity"] = {
            f"{lo}-{hi}": {"median": round(float(np.median(e[sel, 0])), 3), "points": int(sel.sum())}
            for lo, hi in DISPARITY_BINS_PX if (sel := (e[:, 1] >= lo) & (e[:, 1] < hi)).sum() >= MIN_BIN_POINTS}
    for k, name in ((1, "points"), (2, "disparity")):
        t_err, r_err, ratio = [], [], []
        for (i, j), *poses in edges:
            T_gt = invert(gt[i]) @ gt[j]
            E = invert(T_gt) @ poses[k - 1]
            t_err.append(np.linalg.norm(E[:3, 3]))
            r_err.append(np.degrees(np.linalg.norm(log_so3(E[:3, :3]))))
            ratio.append(np.linalg.norm(poses[k - 1][:3, 3]) / max(np.linalg.norm(T_gt[:3, 3]), 1e-9))
        out[name] = {"t_rms_mm": round(1000 * float(np.sqrt(np.mean(np.square(t_err)))), 3),
                     "t_median_mm": round(1000 * float(np.median(t_err)), 3),
                     "r_rms_deg": round(float(np.sqrt(np.mean(np.square(r_err)))), 4),
                     "length_ratio_median": round(float(np.median(ratio)), 4)}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequences", nargs="+", type=Path)
    ap.add_argument("--stereo", default="sgbm")
    ap.add_argument("--noise", type=float, nargs=2, metavar=("SIGMA_PX", "BLUR_PX"))
    ap.add_argument("--out", type=Path, default=Path("results/alignment_edge_errors.json"))
    args = ap.parse_args(argv)
    from omnivo.cli.main import set_process_defaults

    set_process_defaults()
    if args.noise:
        if args.stereo != "gt":
            ap.error("--noise needs --stereo gt")
        _noisy_ground_truth(*args.noise)
    rows = {}
    with tempfile.TemporaryDirectory() as work:
        for seq in args.sequences:
            rows[seq.name] = r = edge_errors(seq, args.stereo, Path(work))
            print(f"{seq.name} ({r['edges']} edges): " + "; ".join(
                f"{k} t {r[k]['t_rms_mm']} mm rms / {r[k]['t_median_mm']} median, rot {r[k]['r_rms_deg']}°, "
                f"|t̂|/|t| {r[k]['length_ratio_median']}" for k in ("points", "disparity")), flush=True)
            if "inlier_disparity_error_px_by_disparity" in r:
                print("  inliers' disparity error by rendered disparity (px): " + ", ".join(
                    f"{b}: {v['median']:+.3f} ({v['points']})" for b, v in r["inlier_disparity_error_px_by_disparity"].items()))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"command": "tools/alignment_edge_errors.py", "stereo": args.stereo,
                                    "noise": args.noise, "sequences": rows}, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
