"""Evaluation report folder: ``metrics.json``, PNG figures and a ``report.md`` that embeds them.

Folder layout written by :func:`write_report`::

    metrics.json          TrajectoryMetrics.to_dict() + {"files": {"gt": ..., "estimate": ...}}
    trajectory_top.png    aligned estimate vs ground truth, ground plane (x–z for a y-down world)
    trajectory_side.png   same, side view (up at the top)
    relative_errors.png   RTE (m) and RRE (deg) per pose pair over time
    ate.png               ATE (m) per matched pose over time
    report.md             inputs, settings, metrics table, what the metrics mean, the figures
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from omnivo.eval.trajectory import TrajectoryMetrics
from omnivo.viz import plots

METRICS_FILE = "metrics.json"
REPORT_FILE = "report.md"
FIGURES = {
    "trajectory_top": ("trajectory_top.png", "Trajectory, top view"),
    "trajectory_side": ("trajectory_side.png", "Trajectory, side view"),
    "relative_errors": ("relative_errors.png", "RTE and RRE per pose pair over time"),
    "ate": ("ate.png", "ATE per pose over time"),
}
"""key → (file name, caption) of each figure."""
TABLE_ROWS = (("RTE (m)", "rte"), ("RRE (deg)", "rre"), ("ATE (m)", "ate"))
STAT_COLUMNS = ("rmse", "mean", "median", "max", "count")
METRIC_DEFINITIONS = (
    "- **RTE** (relative translation error, m): for each pose pair (i, j) `delta` apart, "
    "E = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j) with Q = ground truth, P = estimate; RTE = ‖translation(E)‖ "
    "(= `evo_rpe -r trans_part`). It measures drift per step and does not depend on the world frame.",
    "- **RRE** (relative rotation error, deg): the rotation angle of the same E (= `evo_rpe -r angle_deg`).",
    "- **ATE** (absolute trajectory error, m): ‖p_est − p_gt‖ per matched pose after aligning the "
    "estimate to the ground truth by Umeyama on positions (= `evo_ape -a`, `-as` for sim3).",
)


@dataclass(frozen=True)
class EvalReport:
    """Paths written by :func:`write_report`."""

    folder: Path
    metrics_json: Path
    report_md: Path
    figures: dict[str, Path]


def format_metrics_table(metrics: TrajectoryMetrics, markdown: bool = False) -> str:
    """RTE / RRE / ATE × rmse, mean, median, max, count, as aligned text or a Markdown table."""
    header = ["metric", *STAT_COLUMNS]
    rows = [header]
    for label, attr in TABLE_ROWS:
        stats = getattr(metrics, attr).stats
        rows.append([label, *(f"{getattr(stats, c):.6f}" for c in STAT_COLUMNS[:-1]), str(stats.count)])
    if markdown:
        lines = ["| " + " | ".join(r) + " |" for r in rows]
        lines.insert(1, "|" + "|".join(["---"] + ["---:"] * len(STAT_COLUMNS)) + "|")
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
    paths = {key: folder / name for key, (name, _) in FIGURES.items()}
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
        "`count` is the number of pose pairs (RTE, RRE) or poses (ATE); the numbers are in `metrics.json`.",
        "",
        "## What the metrics mean",
        "",
        *METRIC_DEFINITIONS,
        "",
        "## Figures",
        "",
    ]
    lines += [f"- `{figures[key].name}`: {caption}" for key, (_, caption) in FIGURES.items()]
    for key, (_, caption) in FIGURES.items():
        lines += ["", f"### {caption}", "", f"![{caption}]({figures[key].name})"]
    return "\n".join(lines) + "\n"
