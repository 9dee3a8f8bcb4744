"""``omnivo eval-map MAP.ply SCENE.ply``: accuracy and completeness of a map against the true scene."""

from __future__ import annotations

import json
from pathlib import Path

from omnivo.errors import InputError
from omnivo.io.trajectory import read_tum
from omnivo.mapping.map_eval import (COMPLETENESS_THRESHOLD_M, SURFACE_SAMPLES, alignment_from_trajectories,
                                     evaluate_map, read_map_points, read_scene)

METRICS_FILE = "map_metrics.json"
DEFAULT_VIEW_DISTANCE_M = 8.0
"""The default ``map.max_depth_m`` of omnivo run: surfaces farther from the camera are not fused."""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "eval-map", help="evaluate a map (PLY mesh or point cloud) against the ground-truth scene mesh",
        description=("accuracy = distance from the map's points to the true surface (mean, median, p90); "
                     "completeness = fraction of the true surface (uniform samples) within THRESHOLD of the map. "
                     "The map of 'omnivo run' is in the first camera's frame: pass --est and --gt to move it into "
                     "the scene's frame (the mean rigid transform between matched estimated and true poses) "
                     "and to report completeness_visible too."))
    p.add_argument("map", help="map PLY (omnivo run's map_points.ply or map_mesh.ply)")
    p.add_argument("scene", help="ground-truth scene mesh PLY (a sequence's scene.ply)")
    p.add_argument("--est", help="estimated trajectory (trajectory.tum of the run)")
    p.add_argument("--gt", help="ground-truth trajectory (groundtruth.tum of the sequence)")
    p.add_argument("--threshold", type=float, default=COMPLETENESS_THRESHOLD_M,
                   help=f"completeness distance in metres (default {COMPLETENESS_THRESHOLD_M})")
    p.add_argument("--samples", type=int, default=SURFACE_SAMPLES, help="points sampled on the true surface")
    p.add_argument("--max-view-distance", type=float, default=DEFAULT_VIEW_DISTANCE_M,
                   help="with --gt: completeness_visible counts the true surface within this distance (m) "
                        f"of a ground-truth camera position and in its line of sight (default {DEFAULT_VIEW_DISTANCE_M})")
    p.add_argument("--out", help=f"write {METRICS_FILE} into this folder")
    p.set_defaults(func=run)


def run(args) -> int:
    if (args.est is None) != (args.gt is None):
        raise InputError("--est and --gt go together (the trajectories that align the map to the scene)")
    T, views = None, None
    if args.est:
        T = alignment_from_trajectories(args.est, args.gt)
        views = read_tum(args.gt)[1][:, :3, 3]
    metrics = evaluate_map(read_map_points(args.map), read_scene(args.scene), threshold_m=args.threshold,
                           samples=args.samples, T_scene_map=T, viewpoints=views,
                           max_view_distance=args.max_view_distance)
    print(f"accuracy: mean {metrics.accuracy_mean_m:.4f} m, median {metrics.accuracy_median_m:.4f} m, "
          f"p90 {metrics.accuracy_p90_m:.4f} m over {metrics.map_points} map points")
    print(f"completeness: {100 * metrics.completeness:.1f} % of the true surface within {metrics.threshold_m:.3f} m")
    if metrics.completeness_visible is not None:
        print(f"completeness_visible: {100 * metrics.completeness_visible:.1f} % of the surface visible from the "
              f"ground-truth trajectory ({metrics.visible_samples} samples)")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / METRICS_FILE).write_text(json.dumps(metrics.to_dict(), indent=2))
        print(f"wrote {out / METRICS_FILE}")
    return 0
