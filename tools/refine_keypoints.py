"""Depth error and σ calibration of ``sgbm`` and ``refine`` at the keypoints the tracker lifts (issue 19).

    python tools/refine_keypoints.py SEQ [SEQ ...] [--step 10] [--sigma-scales 1.41 2] [--keep-px 0.3]
                                     [--out results/refine_keypoints.json]

For every ``--step``-th frame of each sequence (it needs ground-truth depth, ``depth/``), the tracker's
keypoints (``omnivo.vo.matching.CubemapMatcher.view`` of the bottom image, the default odometry config)
are lifted with :func:`omnivo.vo.lifting.lift` — the tracker's own depth sampling, edge check and
uncertainty filter — from each backend's depth and σ, and from the ground-truth depth. Over the
keypoints whose ground truth is valid (not on a depth edge), per variant:

- ``valid`` / ``kept``: fraction with a usable depth, and passing the uncertainty filter;
- ``rel_err_median`` / ``rel_err_mean`` / ``rel_err_p90``: |r − r_gt| / r_gt of the kept points, and
  ``rel_bias_median``: the median of the signed (r − r_gt) / r_gt;
- ``z_median`` / ``z_mean`` / ``z_over_3``: |r − r_gt| / σ_r of the kept points (σ_r from the disparity σ,
  as the tracker computes it; a Gaussian standard deviation gives 0.674, 0.798 and 0.27 %).

Variants: ``sgbm``, ``refine`` (the network's disparity and σ everywhere: ``keep_sgbm_px=0``),
``refine+sgbm_sigma`` (refine's depth with sgbm's σ, where sgbm has one), ``refine×S`` (refine's σ
times each ``--sigma-scales`` S) and ``refine_keep<Npx`` (sgbm's disparity and σ where refine moved it
by less than ``--keep-px``, what the backend's ``keep_sgbm_px`` does; ``keep_share``: the share of
keypoints where that happens). Prints a table, writes the JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from omnivo.geometry.erp import ray_to_pixel  # noqa: E402
from omnivo.io.sequence import open_sequence  # noqa: E402
from omnivo.stereo import StereoResult, load  # noqa: E402
from omnivo.stereo.rig_stereo import frame_stereo  # noqa: E402
from omnivo.vo.config import load_config  # noqa: E402
from omnivo.vo.flow import make_flow  # noqa: E402
from omnivo.vo.lifting import lift  # noqa: E402
from omnivo.vo.matching import CubemapMatcher  # noqa: E402

DEFAULT_OUT = Path("results/refine_keypoints.json")
GT_SIGMA_PX = 0.05
"""Disparity σ given to the ground-truth depth (the ``gt`` backend's) for its own lifting."""
Z_TAIL = 3.0
"""|error| / σ_r above this counts into ``z_over_3``."""


def variants(sgbm, refine, scales: list[float], keep_px: float, rig) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(depth, disparity σ) maps of every variant of one frame."""
    out = {"sgbm": (sgbm.depth, sgbm.uncertainty), "refine": (refine.depth, refine.uncertainty),
           "refine+sgbm_sigma": (refine.depth, np.where(np.isfinite(sgbm.uncertainty), sgbm.uncertainty,
                                                          refine.uncertainty))}
    for s in scales:
        out[f"refine×{s:g}"] = (refine.depth, refine.uncertainty * s)
    keep = sgbm.valid & (np.abs(refine.disparity - sgbm.disparity) < keep_px)
    kept = StereoResult.from_disparity(np.where(keep, sgbm.disparity, refine.disparity),
                                       np.where(keep, sgbm.uncertainty, refine.uncertainty), refine.valid,
                                       rig.baseline, rig.fov_deg)
    out[f"refine_keep<{keep_px:g}px"] = (kept.depth, kept.uncertainty)
    return out


def keep_share(rays, sgbm, refine, keep_px: float, fov_deg) -> float:
    """Share of the keypoints whose nearest pixel keeps sgbm's disparity (refine moved it < keep_px)."""
    h, w = sgbm.disparity.shape
    u, v = ray_to_pixel(rays, w, h, fov_deg)
    keep = sgbm.valid & (np.abs(refine.disparity - sgbm.disparity) < keep_px)
    return float(keep[np.clip(np.round(v).astype(int), 0, h - 1), np.round(u).astype(int) % w].mean())


def frame_rows(rays, depth_sigma: dict, gt_depth: np.ndarray, rig, cfg) -> dict[str, dict[str, np.ndarray]]:
    """Per variant: valid / kept flags, relative error and |error| / σ_r at the GT-valid keypoints."""
    gt = lift(rays, gt_depth, np.full(gt_depth.shape, GT_SIGMA_PX, np.float32), rig, replace(cfg, filter=False))
    ok_gt = gt.valid
    out = {}
    for name, (depth, sigma) in depth_sigma.items():
        p = lift(rays, depth, sigma, rig, cfg)
        usable = np.isfinite(p.depth_sigma) & (p.depth > 0)
        signed = (p.depth - gt.depth) / np.maximum(gt.depth, 1e-9)
        err = np.abs(p.depth - gt.depth)
        out[name] = {"valid": usable[ok_gt], "kept": p.valid[ok_gt], "signed": signed[ok_gt],
                     "rel": (err / np.maximum(gt.depth, 1e-9))[ok_gt],
                     "z": (err / np.where(usable, p.depth_sigma, np.inf))[ok_gt]}
    return out


def summarise(rows: list[dict[str, np.ndarray]]) -> dict[str, float]:
    valid = np.concatenate([r["valid"] for r in rows])
    kept = np.concatenate([r["kept"] for r in rows])
    rel = np.concatenate([r["rel"][r["kept"]] for r in rows])
    z = np.concatenate([r["z"][r["kept"]] for r in rows])
    signed = np.concatenate([r["signed"][r["kept"]] for r in rows])
    return {"keypoints": int(valid.size), "valid": float(valid.mean()), "kept": float(kept.mean()),
            "rel_err_median": float(np.median(rel)), "rel_err_mean": float(rel.mean()),
            "rel_err_p90": float(np.percentile(rel, 90)), "rel_bias_median": float(np.median(signed)),
            "z_median": float(np.median(z)), "z_mean": float(z.mean()),
            "z_over_3": float((z > Z_TAIL).mean())}


def sequence_figures(path: Path, step: int, scales: list[float], keep_px: float, matchers: dict, cfg) -> dict:
    from tqdm import tqdm

    seq = open_sequence(path)
    if not seq.has_depth:
        raise SystemExit(f"{path}: no depth/ (ground truth needed)")
    rig = seq.rig
    matcher = None
    rows: dict[str, list] = {}
    shares = []
    for i in tqdm(range(0, len(seq), step), desc=f"keypoints {path.name}", unit="frame"):
        frame = seq[i]
        if matcher is None:
            h, w = frame.bottom.shape[:2]
            matcher = CubemapMatcher(cfg.matching, h, w, rig.fov_deg, make_flow(cfg.flow), rig.mask_bottom)
        rays = matcher.view(frame.bottom).kp_rays
        results = {k: frame_stereo(m, frame, rig) for k, m in matchers.items()}
        per = frame_rows(rays, variants(results["sgbm"], results["refine"], scales, keep_px, rig), frame.depth_gt,
                         rig, cfg.lifting)
        shares.append(keep_share(rays, results["sgbm"], results["refine"], keep_px, rig.fov_deg))
        for k, v in per.items():
            rows.setdefault(k, []).append(v)
    return {"variants": {k: summarise(v) for k, v in rows.items()}, "keep_share": float(np.mean(shares))}


def _print(name: str, res: dict) -> None:
    figures = res["variants"]
    print(f"{name}: {next(iter(figures.values()))['keypoints']} GT-valid keypoints; sgbm's disparity kept at "
          f"{100 * res['keep_share']:.1f} % of the keypoints")
    for k, f in figures.items():
        print(f"  {k:18s} valid {f['valid']:.3f} kept {f['kept']:.3f}  |e|/r median {f['rel_err_median']:.4f} "
              f"mean {f['rel_err_mean']:.4f} p90 {f['rel_err_p90']:.4f} bias {f['rel_bias_median']:+.4f}  "
              f"|e|/σ median {f['z_median']:.3f} "
              f"mean {f['z_mean']:.3f} >3: {100 * f['z_over_3']:.1f}%")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sequences", nargs="+", type=Path)
    ap.add_argument("--step", type=int, default=10, help="every STEP-th frame")
    ap.add_argument("--sigma-scales", type=float, nargs="*", default=[1.0 / 1.41, 1.41, 2.0])
    ap.add_argument("--keep-px", type=float, default=0.3, help="the refine_keep variant's threshold (px)")
    ap.add_argument("--checkpoint", default=None, help="refine checkpoint (default: the bundled one)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    cfg = load_config()
    matchers = {"sgbm": load("sgbm"),
                "refine": load("refine", checkpoint=args.checkpoint, device="cpu", keep_sgbm_px=0.0)}
    out = {"step": args.step, "sigma_scales": args.sigma_scales, "keep_px": args.keep_px,
           "loadavg": os.getloadavg(), "sequences": {}}
    for path in args.sequences:
        out["sequences"][path.name] = sequence_figures(path, args.step, args.sigma_scales, args.keep_px, matchers, cfg)
        _print(path.name, out["sequences"][path.name])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
