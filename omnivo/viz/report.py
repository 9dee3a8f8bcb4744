"""Evaluation report folder: ``metrics.json``, PNG figures and a ``report.md`` that embeds them.

Folder layout written by :func:`write_report`::

    metrics.json          TrajectoryMetrics.to_dict() + {"files": {"gt": ..., "estimate": ...}}
    trajectory_top.png    aligned estimate vs ground truth, ground plane (x–z for a y-down world)
    trajectory_side.png   same, side view (up at the top)
    relative_errors.png   RTE (m) and RRE (deg) per pose pair over time
    ate.png               ATE (m) per matched pose over time
    segment_errors.png    segment drift t_rel (%) and r_rel (deg / 100 m) against segment length; only
                          when the ground-truth path is longer than the shortest segment length
    report.md             inputs, settings, metrics table, segment drift (or why there is none), what
                          the metrics mean, the figures
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from omnivo.eval.segments import SegmentDrift, format_lengths
from omnivo.eval.trajectory import TrajectoryMetrics
from omnivo.viz import plots

METRICS_FILE = "metrics.json"
REPORT_FILE = "report.md"
FIGURES = {
    "trajectory_top": ("trajectory_top.png", "Trajectory, top view"),
    "trajectory_side": ("trajectory_side.png", "Trajectory, side view"),
    "relative_errors": ("relative_errors.png", "RTE and RRE per pose pair over time"),
    "ate": ("ate.png", "ATE per pose over time"),
    "segment_errors": ("segment_errors.png", "Segment drift against segment length"),
}
"""key → (file name, caption) of each figure (``segment_errors`` only when there are segments)."""
TABLE_ROWS = (("RTE (m)", "rte"), ("RRE (deg)", "rre"), ("RPE (full)", "rpe_full"), ("ATE (m)", "ate"))
SEGMENT_HEADER = ("length (m)", "segments", "t_rel (%)", "r_rel (deg/100 m)")
STAT_COLUMNS = ("rmse", "mean", "median", "max", "count")
METRIC_DEFINITIONS = (
    "- **RTE** (relative translation error, m): for each pose pair (i, j) `delta` apart, "
    "E = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j) with Q = ground truth, P = estimate; RTE = ‖translation(E)‖ "
    "(= `evo_rpe -r trans_part`). It measures drift per step and does not depend on the world frame.",
    "- **RRE** (relative rotation error, deg): the rotation angle of the same E (= `evo_rpe -r angle_deg`).",
    "- **RPE (full)** (relative pose error, unitless): ‖E − I‖, the Frobenius norm of the 4×4 difference, "
    "over the same pairs (= `evo_rpe -r full`); ‖E − I‖² = ‖t(E)‖² + 4 (1 − cos θ) ≈ RTE² + 2 RRE² "
    "(RRE in radians).",
    "- **ATE** (absolute trajectory error, m): ‖p_est − p_gt‖ per matched pose after aligning the "
    "estimate to the ground truth by Umeyama on positions (= `evo_ape -a`, `-as` for sim3).",
    "- **Segment drift** (the KITTI odometry benchmark's metric): from every 10th pose, the segment ends "
    "at the first pose more than L metres further along the ground-truth path; with "
    "E = (P_first⁻¹ P_last)⁻¹ (Q_first⁻¹ Q_last), t_rel = mean ‖t(E)‖ / L in %, r_rel = mean angle(E) / L "
    "in deg / 100 m, over all segments of all lengths (per length: over that length's segments).",
)


@dataclass(frozen=True)
class EvalReport:
    """Paths written by :func:`write_report`."""

    folder: Path
    metrics_json: Path
    report_md: Path
    figures: dict[str, Path]


def format_metrics_table(metrics: TrajectoryMetrics, markdown: bool = False) -> str:
    """RTE / RRE / RPE / ATE × rmse, mean, median, max, count, as aligned text or a Markdown table."""
    rows = []
    for label, attr in TABLE_ROWS:
        stats = getattr(metrics, attr).stats
        rows.append([label, *(f"{getattr(stats, c):.6f}" for c in STAT_COLUMNS[:-1]), str(stats.count)])
    return _table(["metric", *STAT_COLUMNS], rows, markdown)


def describe_segments(segments: SegmentDrift) -> str:
    """One line: the pooled t_rel and r_rel and how they were taken, or why there are none."""
    lengths = format_lengths(segments.lengths_m)
    if not segments.available:
        return (f"segment drift: none, the ground-truth path ({segments.path_length_m:.3f} m) is not longer than "
                f"the shortest segment length ({segments.lengths_m[0]:g} m); set shorter ones with --segment-lengths")
    return (f"segment drift (KITTI): t_rel {segments.t_rel_pct:.4f} %, r_rel {segments.r_rel_deg_per_100m:.4f} "
            f"deg/100 m over {segments.first.size} segments (starts every {segments.step} poses, lengths {lengths} m "
            f"of the {segments.path_length_m:.3f} m ground-truth path)")


def format_segment_table(segments: SegmentDrift, markdown: bool = False) -> str:
    """:func:`describe_segments` and, when there are segments, a table of t_rel / r_rel per length."""
    if not segments.available:
        return describe_segments(segments)
    rows = [[f"{p.length_m:g}", str(p.count), f"{p.t_rel_pct:.4f}", f"{p.r_rel_deg_per_100m:.4f}"]
            for p in segments.per_length()]
    rows.append(["all", str(segments.first.size), f"{segments.t_rel_pct:.4f}", f"{segments.r_rel_deg_per_100m:.4f}"])
    return describe_segments(segments) + "\n" + ("\n" if markdown else "") + _table(SEGMENT_HEADER, rows, markdown)


def _table(header: list[str] | tuple[str, ...], rows: list[list[str]], markdown: bool) -> str:
    """Rows under a header: aligned text (first column left, the others right) or a Markdown table."""
    rows = [list(header), *rows]
    if markdown:
        lines = ["| " + " | ".join(r) + " |" for r in rows]
        lines.insert(1, "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|")
        return "\n".join(lines)
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    return "\n".join(
        "  ".join(cell.ljust(w) if i == 0 else cell.rjust(w) for i, (cell, w) in enumerate(zip(r, widths)))
        for r in rows
    )


def describe_settings(metrics: TrajectoryMetrics, max_diff: float | None = None) -> str:
    """One line: matched poses, association, alignment (with its scale), RPE delta."""
    if metrics.timed:
        association = "by timestamp" + (f" (max Δt {max_diff} s)" if max_diff is not None else "")
    else:
        association = "by index (no timestamps)"
    unit = "frame(s)" if metrics.delta_unit == "f" else "m of path"
    scale = f", scale {metrics.scale:.6f}" if metrics.align == "sim3" else ""
    return (
        f"{metrics.matched_poses} poses matched {association}; alignment {metrics.align}{scale}; "
        f"relative errors over delta = {metrics.delta} {unit}"
    )


def write_report(
    metrics: TrajectoryMetrics,
    folder: str | Path,
    *,
    gt_name: str = "ground truth",
    est_name: str = "estimate",
    vertical: str = plots.DEFAULT_VERTICAL,
    max_diff: float | None = None,
) -> EvalReport:
    """Write metrics.json, the figures and report.md into ``folder`` (created); see the module doc."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    figures = _write_figures(metrics, folder, vertical)
    metrics_json = folder / METRICS_FILE
    summary = {**metrics.to_dict(), "files": {"gt": gt_name, "estimate": est_name}}
    metrics_json.write_text(json.dumps(summary, indent=2) + "\n")
    report_md = folder / REPORT_FILE
    report_md.write_text(_markdown(metrics, figures, gt_name, est_name, max_diff))
    return EvalReport(folder=folder, metrics_json=metrics_json, report_md=report_md, figures=figures)


def _write_figures(metrics: TrajectoryMetrics, folder: Path, vertical: str) -> dict[str, Path]:
    x_label = "time since first matched pose (s)" if metrics.timed else "pose index"
    t0 = metrics.stamps[0]
    est_label = "estimate" if metrics.align == "none" else f"estimate ({metrics.align}-aligned)"
    paths = {key: folder / name for key, (name, _) in FIGURES.items()
             if key != "segment_errors" or metrics.segments.available}
    for view in ("top", "side"):
        plots.plot_trajectory_view(
            metrics.ref_xyz, metrics.est_xyz, paths[f"trajectory_{view}"],
            view=view, vertical=vertical, est_label=est_label,
        )
    plots.plot_relative_errors(
        metrics.rte.stamps - t0, metrics.rte.values, metrics.rre.stamps - t0, metrics.rre.values,
        paths["relative_errors"], x_label=x_label,
    )
    plots.plot_error_over_time(
        metrics.ate.stamps - t0, metrics.ate.values, paths["ate"], x_label=x_label,
        title=f"Absolute translation error ({metrics.align} alignment)",
    )
    if "segment_errors" in paths:
        per_length = metrics.segments.per_length()
        plots.plot_segment_errors(
            np.array([p.length_m for p in per_length]), np.array([p.t_rel_pct for p in per_length]),
            np.array([p.r_rel_deg_per_100m for p in per_length]), paths["segment_errors"],
            t_overall=metrics.segments.t_rel_pct, r_overall=metrics.segments.r_rel_deg_per_100m,
        )
    return paths


def _markdown(
    metrics: TrajectoryMetrics, figures: dict[str, Path], gt_name: str, est_name: str, max_diff: float | None
) -> str:
    lines = [
        "# Trajectory evaluation",
        "",
        f"- Ground truth: `{gt_name}`",
        f"- Estimate: `{est_name}`",
        f"- {describe_settings(metrics, max_diff)}",
        "",
        format_metrics_table(metrics, markdown=True),
        "",
        "`count` is the number of pose pairs (RTE, RRE, RPE) or poses (ATE); the numbers are in `metrics.json`.",
        "",
        "## Segment drift",
        "",
        format_segment_table(metrics.segments, markdown=True),
        "",
        "## What the metrics mean",
        "",
        *METRIC_DEFINITIONS,
        "",
        "## Figures",
        "",
    ]
    shown = [(key, caption) for key, (_, caption) in FIGURES.items() if key in figures]
    lines += [f"- `{figures[key].name}`: {caption}" for key, caption in shown]
    for key, caption in shown:
        lines += ["", f"### {caption}", "", f"![{caption}]({figures[key].name})"]
    return "\n".join(lines) + "\n"
