"""How precise the frame-to-frame matches are, against ray-cast truth, and what that costs the pose.

    python tools/match_precision.py SEQ [SEQ ...] [--pairs 14] [--noise 0.1 0.2] \
        [--set matching.grid_cells=20 ...] [--out results/match_precision]

For rendered sequences with ``scene.ply``, ``groundtruth.tum`` and ``depth/`` (``omnivo synth
sequence``).  On ``--pairs`` frame pairs (i, i + 1) spread over each sequence:

- **match error**: the odometry's own matches (:class:`~omnivo.vo.matching.CubemapMatcher` with the
  config: dense flow, Lucas-Kanade refinement, forward-backward check) against the true end ray (the
  keypoint's ray cast into the scene from frame i, its hit point seen from frame i + 1), as an angle in
  ERP pixels (360° / W).  Split into keypoints near a depth edge (within ``EDGE_WINDOW`` × ``EDGE_WINDOW``
  ERP pixels of a pixel whose 3 × 3 true depth neighbourhood spans a max / min ratio above
  ``EDGE_RATIO``, or holds the sky) and the others.
- **pair pose error**: the odometry's alignment (:func:`omnivo.vo.alignment.align`, the ``gt``
  oracle's depth and covariances, as ``omnivo run --stereo gt``) of the matches against the true
  relative pose, RMSE over the pairs of the translation error (mm) and rotation error (°).  Rows: the
  actual matches; the exact end rays; the exact end rays with Gaussian direction noise of σ ERP pixels
  per axis (``--noise``).  This separates what the matches cost from what the rest of the pipeline does.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

EDGE_WINDOW = 15
"""ERP window (px) around a keypoint searched for a depth edge (≈ the refinement window)."""
EDGE_RATIO = 1.1
"""Max / min true depth of a 3 × 3 neighbourhood above which it holds a depth edge (a plane seen at
80° incidence changes by 7 % from pixel to pixel at 512 × 256)."""
MAX_TRUE_DEPTH_M = 50.0
"""Keypoints whose ray hits farther than this (or misses: the sky) are not scored."""
NOISE_SEED = 0
"""Seed of the direction noise of the ``--noise`` rows."""


def parse_overrides(items: list[str]) -> dict:
    """``["matching.grid_cells=20", ...]`` → ``{"matching": {"grid_cells": 20}}`` (values parsed as YAML)."""
    out: dict = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"--set expects SECTION.KEY=VALUE, got '{item}'")
        node = out
        *parents, leaf = key.strip().split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = yaml.safe_load(value)
    return out


class SceneRays:
    """Ray casting into a sequence's scene mesh (world frame = the ground-truth poses' frame)."""

    def __init__(self, mesh_path: Path):
        import open3d as o3d

        from omnivo.mapping.map_eval import read_scene

        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(read_scene(mesh_path)))

    def distance(self, T_world_cam: np.ndarray, rays_cam: np.ndarray) -> np.ndarray:
        """Hit distances (N,) m along unit rays (N, 3) of a camera at T_world_cam (inf = miss)."""
        import open3d as o3d

        d = rays_cam @ T_world_cam[:3, :3].T
        o = np.broadcast_to(T_world_cam[:3, 3], d.shape)
        rays = np.concatenate([o, d], axis=1).astype(np.float32)
        return self._scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)


def angle_px(a: np.ndarray, b: np.ndarray, erp_width: int) -> np.ndarray:
    """Angle between unit rays a, b (N, 3) in ERP pixels (2π / W)."""
    cos = np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)
    return np.arccos(cos) / (2.0 * np.pi / erp_width)


def near_depth_edge(rays: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """(N,) bool: a depth edge of the true depth (H, W) lies within EDGE_WINDOW of each ray's ERP pixel."""
    import cv2

    from omnivo.geometry.erp import ray_to_pixel

    h, w = depth.shape
    d = np.where(depth > 0, depth, 1e6).astype(np.float32)
    k3 = np.ones((3, 3), np.uint8)
    edge = (cv2.dilate(d, k3) > EDGE_RATIO * cv2.erode(d, k3)).astype(np.uint8)
    near = cv2.dilate(edge, np.ones((EDGE_WINDOW, EDGE_WINDOW), np.uint8)) > 0
    u, v = ray_to_pixel(rays, w, h)
    return near[np.clip(np.rint(v).astype(int), 0, h - 1), np.rint(u).astype(int) % w]


def perturb(rays: np.ndarray, sigma_px: float, erp_width: int, rng: np.random.Generator) -> np.ndarray:
    """Unit rays (N, 3) with Gaussian direction noise of ``sigma_px`` ERP pixels per axis."""
    noisy = rays + (sigma_px * 2.0 * np.pi / erp_width) * rng.standard_normal(rays.shape)
    return noisy / np.linalg.norm(noisy, axis=1, keepdims=True)


def pose_error(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """(translation error m, rotation error °) of T_est against T_true (both (4, 4))."""
    from omnivo.geometry.poses import relative, rotation_angle

    E = relative(T_true, T_est)
    return float(np.linalg.norm(E[:3, 3])), float(np.degrees(rotation_angle(E[:3, :3])))


def _align_pair(ref_rays, cur_rays, s_ref, s_cur, rig, cfg, T_init):
    from omnivo.vo.alignment import align
    from omnivo.vo.lifting import lift

    a = lift(ref_rays, s_ref.depth, s_ref.uncertainty, rig, cfg.lifting)
    b = lift(cur_rays, s_cur.depth, s_cur.uncertainty, rig, cfg.lifting)
    ok = a.valid & b.valid
    res = align(b.points[ok], a.points[ok], b.covariances[ok], a.covariances[ok], cfg.alignment, T_init)
    return res.T_dst_src if res.success else None


def measure_sequence(seq_path: Path, cfg, pairs: int, noise: list[float]) -> dict:
    """Match errors and pair pose errors of one sequence (see the module docstring)."""
    from omnivo.geometry.poses import relative, transform_points
    from omnivo.io.sequence import open_sequence
    from omnivo.vo.flow import make_flow
    from omnivo.stereo.gt_depth import GroundTruthDepth
    from omnivo.vo.matching import CubemapMatcher

    seq = open_sequence(seq_path)
    if seq.scene_mesh_path is None or seq.gt_poses is None or not seq.has_depth:
        raise SystemExit(f"{seq_path}: needs scene.ply, groundtruth.tum and depth/ (a rendered sequence)")
    scene = SceneRays(seq.scene_mesh_path)
    oracle = GroundTruthDepth()
    rng = np.random.default_rng(NOISE_SEED)
    starts = np.unique(np.linspace(0, len(seq) - 2, min(pairs, len(seq) - 1)).round().astype(int))
    errors, edge = [], []
    rows = {"actual": [], "exact": [], **{f"exact+{s:g}px": [] for s in noise}}
    matcher = None
    for i in starts:
        f0, f1 = seq[int(i)], seq[int(i) + 1]
        h, w = f0.bottom.shape[:2]
        if matcher is None:
            matcher = CubemapMatcher(cfg.matching, h, w, seq.calib.fov_deg, make_flow(cfg.flow))
        m = matcher.match(matcher.view(f0.bottom), matcher.view(f1.bottom))
        T_true = relative(f0.pose_gt, f1.pose_gt)  # T_ref_cur: frame i+1 into frame i
        t = scene.distance(f0.pose_gt, m.rays_ref)
        hit = np.isfinite(t) & (t < MAX_TRUE_DEPTH_M)
        end = transform_points(relative(f1.pose_gt, f0.pose_gt), m.rays_ref * np.where(hit, t, 1.0)[:, None])
        end /= np.linalg.norm(end, axis=1, keepdims=True)
        errors.append(angle_px(m.rays_tgt[hit], end[hit], w))
        edge.append(near_depth_edge(m.rays_ref[hit], f0.depth_gt))
        s0, s1 = oracle.from_frame(f0, seq.rig), oracle.from_frame(f1, seq.rig)
        targets = {"actual": m.rays_tgt, "exact": end}
        targets.update({f"exact+{s:g}px": perturb(end, s, w, rng) for s in noise})
        for name, tgt in targets.items():
            sel = hit if name != "actual" else np.ones(len(tgt), bool)
            T = _align_pair(m.rays_ref[sel], tgt[sel], s0, s1, seq.rig, cfg, np.eye(4))
            if T is not None:
                rows[name].append(pose_error(T, T_true))
    e, near = np.concatenate(errors), np.concatenate(edge)
    return {"sequence": str(seq_path), "pairs": int(len(starts)), "erp_width": int(w),
            "match_error_px": {"all": _stats(e), "near_depth_edge": _stats(e[near]), "away_from_edges": _stats(e[~near])},
            "pair_pose_error": {name: _rmse(v, len(starts)) for name, v in rows.items()}}


def _stats(e: np.ndarray) -> dict:
    if e.size == 0:
        return {"matches": 0}
    return {"matches": int(e.size), "median": float(np.median(e)), "p75": float(np.percentile(e, 75)),
            "p90": float(np.percentile(e, 90)), "share_over_1px": float(np.mean(e > 1.0))}


def _rmse(errs: list[tuple[float, float]], pairs: int) -> dict:
    if not errs:
        return {"aligned": 0, "pairs": pairs}
    a = np.asarray(errs)
    return {"aligned": len(errs), "pairs": pairs, "translation_rmse_mm": float(1e3 * np.sqrt(np.mean(a[:, 0] ** 2))),
            "rotation_rmse_deg": float(np.sqrt(np.mean(a[:, 1] ** 2)))}


def _table_rows(results: list[dict], section: str, count_key: str, cells) -> list[str]:
    """One Markdown row per sequence and entry of ``results[…][section]`` with a non-zero ``count_key``:
    ``| sequence | cells(label, entry) |``."""
    return [f"| {Path(r['sequence']).name} | {cells(label, s)} |"
            for r in results for label, s in r[section].items() if s[count_key]]


def to_markdown(results: list[dict], argv: list[str]) -> str:
    lines = ["# Match precision against ray-cast truth", "",
             "Command: `python tools/match_precision.py " + " ".join(argv) + "`", "",
             "| sequence | keypoints | matches | median px | p75 px | p90 px | > 1 px |",
             "|---|---|---|---|---|---|---|"]
    lines += _table_rows(results, "match_error_px", "matches", lambda group, s: (
        f"{group.replace('_', ' ')} | {s['matches']} | {s['median']:.3f} | {s['p75']:.3f} | {s['p90']:.3f} | "
        f"{100 * s['share_over_1px']:.1f} %"))
    lines += ["", "Pair pose error (alignment with true depth, RMSE over the pairs):", "",
              "| sequence | end rays | aligned | translation mm | rotation ° |", "|---|---|---|---|---|"]
    lines += _table_rows(results, "pair_pose_error", "aligned", lambda row, s: (
        f"{row} | {s['aligned']}/{s['pairs']} | {s['translation_rmse_mm']:.3f} | {s['rotation_rmse_deg']:.4f}"))
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("sequences", nargs="+", type=Path)
    p.add_argument("--pairs", type=int, default=14, help="frame pairs per sequence (spread evenly)")
    p.add_argument("--noise", type=float, nargs="*", default=[0.1, 0.2], help="σ (ERP px) of the noisy rows")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="odometry config override")
    p.add_argument("--out", type=Path, default=Path("results/match_precision"), help="writes OUT.json and OUT.md")
    args = p.parse_args(argv)
    from omnivo.vo.config import load_config

    cfg = load_config(None, parse_overrides(args.set))
    results = [measure_sequence(s, cfg, args.pairs, args.noise) for s in args.sequences]
    md = to_markdown(results, argv)
    print(md, end="")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".json").write_text(json.dumps({"argv": argv, "results": results}, indent=2))
    args.out.with_suffix(".md").write_text(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
