"""``omnivo eval GT EST``: RTE / RRE / RPE / ATE and segment drift of an estimated trajectory, optionally a
report folder."""

from __future__ import annotations

from omnivo.eval.segments import DEFAULT_SEGMENT_LENGTHS_M, format_lengths
from omnivo.eval.trajectory import ALIGN_METHODS, DEFAULT_DELTA, DEFAULT_MAX_DIFF, DELTA_UNITS
from omnivo.io.trajectory import AUTO, FORMATS
from omnivo.viz.plots import DEFAULT_VERTICAL, VERTICALS


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "eval",
        help="evaluate an estimated trajectory against ground truth (RTE, RRE, RPE, ATE, segment drift)",
        description=(
            "RTE/RRE/RPE = evo_rpe translation part / rotation angle (deg) / full (||E - I||) over pose pairs "
            "DELTA apart; ATE = evo_ape translation part after alignment; segment drift = the KITTI odometry "
            "benchmark's t_rel (%) and r_rel (deg/100 m) over segments of --segment-lengths metres of "
            "ground-truth path. Poses are associated by timestamp (KITTI files have none: by index, equal "
            "lengths required)."
        ),
    )
    p.add_argument("gt", help="ground-truth trajectory file (TUM, KITTI or EuRoC csv)")
    p.add_argument("est", help="estimated trajectory file (TUM, KITTI or EuRoC csv)")
    p.add_argument("--out", help="write metrics.json, PNG figures and report.md into this folder")
    p.add_argument("--delta", type=float, default=DEFAULT_DELTA, help="pair distance for RTE/RRE/RPE (default 1)")
    p.add_argument("--delta-unit", choices=DELTA_UNITS, default="f", help="f = frames (default), m = metres of path")
    p.add_argument("--align", choices=ALIGN_METHODS, default="se3", help="alignment before ATE (default se3)")
    p.add_argument(
        "--segment-lengths", metavar="L1,L2,...", default=format_lengths(DEFAULT_SEGMENT_LENGTHS_M),
        help="segment drift lengths in metres of ground-truth path, comma-separated (default %(default)s, "
             "KITTI's; e.g. 1,2,3,4,5,6,7,8 for an indoor walk)",
    )
    p.add_argument("--format", choices=(AUTO, *FORMATS), default=AUTO, help="file format of both files")
    p.add_argument(
        "--max-diff", type=float, default=DEFAULT_MAX_DIFF, help="max timestamp difference to associate (s)"
    )
    p.add_argument(
        "--vertical", choices=VERTICALS, default=DEFAULT_VERTICAL,
        help="the world's vertical axis, for the figures (default y-down: our camera-frame world; z-up for TUM RGB-D)",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    from omnivo.eval.files import evaluate_files
    from omnivo.eval.segments import parse_lengths
    from omnivo.viz.report import describe_settings, format_metrics_table, format_segment_table, write_report

    metrics = evaluate_files(
        args.gt, args.est, fmt=args.format, delta=args.delta, delta_unit=args.delta_unit,
        align=args.align, max_diff=args.max_diff, segment_lengths=parse_lengths(args.segment_lengths),
    )
    print(describe_settings(metrics, args.max_diff))
    print(format_metrics_table(metrics))
    print(format_segment_table(metrics.segments))
    if args.out:
        report = write_report(
            metrics, args.out, gt_name=args.gt, est_name=args.est, vertical=args.vertical, max_diff=args.max_diff
        )
        print(f"wrote {report.metrics_json}, {report.report_md} and {len(report.figures)} figures")
    return 0
