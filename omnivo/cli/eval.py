"""``omnivo eval GT EST``: RTE / RRE / ATE of an estimated trajectory, optionally a report folder."""

from __future__ import annotations

from omnivo.eval.trajectory import ALIGN_METHODS, DEFAULT_DELTA, DEFAULT_MAX_DIFF, DELTA_UNITS
from omnivo.io.trajectory import AUTO, FORMATS
from omnivo.viz.plots import DEFAULT_VERTICAL, VERTICALS


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "eval",
        help="evaluate an estimated trajectory against ground truth (RTE, RRE, ATE)",
        description=(
            "RTE/RRE = evo_rpe translation part / rotation angle (deg) over pose pairs DELTA apart; "
            "ATE = evo_ape translation part after alignment. Poses are associated by timestamp "
            "(KITTI files have none: by index, equal lengths required)."
        ),
    )
    p.add_argument("gt", help="ground-truth trajectory file (TUM, KITTI or EuRoC csv)")
    p.add_argument("est", help="estimated trajectory file (TUM, KITTI or EuRoC csv)")
    p.add_argument("--out", help="write metrics.json, PNG figures and report.md into this folder")
    p.add_argument("--delta", type=float, default=DEFAULT_DELTA, help="pair distance for RTE/RRE (default 1)")
    p.add_argument("--delta-unit", choices=DELTA_UNITS, default="f", help="f = frames (default), m = metres of path")
    p.add_argument("--align", choices=ALIGN_METHODS, default="se3", help="alignment before ATE (default se3)")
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
    from omnivo.viz.report import describe_settings, format_metrics_table, write_report

    metrics = evaluate_files(
        args.gt, args.est, fmt=args.format, delta=args.delta, delta_unit=args.delta_unit,
        align=args.align, max_diff=args.max_diff,
    )
    print(describe_settings(metrics, args.max_diff))
    print(format_metrics_table(metrics))
    if args.out:
        report = write_report(
            metrics, args.out, gt_name=args.gt, est_name=args.est, vertical=args.vertical, max_diff=args.max_diff
        )
        print(f"wrote {report.metrics_json}, {report.report_md} and {len(report.figures)} figures")
    return 0
