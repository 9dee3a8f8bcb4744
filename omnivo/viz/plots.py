"""Trajectory-evaluation figures as PNG files (matplotlib, Agg: no display needed).

Every figure is ``FIGURE_SIZE_IN`` at ``DPI``, i.e. ``FIGURE_SIZE_PX`` pixels.  Inputs are plain
arrays, so any caller can plot; ``omnivo.viz.report`` draws them for ``omnivo eval --out``.

World vertical: the camera frame is x right, y DOWN, z forward, and the estimated world is the first
camera frame, so by default the ground plane is x–z and up is −y (``vertical="y-down"``).  Name the
vertical axis of another world (``"z-up"`` for TUM RGB-D / ROS ground truth).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from omnivo.errors import InputError

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

FIGURE_SIZE_IN = (8.0, 6.0)
DPI = 100
FIGURE_SIZE_PX = (int(FIGURE_SIZE_IN[0] * DPI), int(FIGURE_SIZE_IN[1] * DPI))
"""(width, height) of every PNG written here."""
DEFAULT_VERTICAL = "y-down"
VERTICALS = ("y-down", "y-up", "z-up", "z-down", "x-up", "x-down")
"""The world's vertical axis and where it points (no leading '-': safe as a command-line value)."""
AXIS_NAMES = "xyz"
REFERENCE_STYLE = {"color": "0.35", "linestyle": "--", "linewidth": 1.5, "label": "ground truth"}
ESTIMATE_STYLE = {"color": "tab:blue", "linewidth": 1.5}
ERROR_STYLE = {"color": "tab:red", "linewidth": 1.0}
RMSE_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.0}
MEDIAN_STYLE = {"color": "tab:green", "linestyle": ":", "linewidth": 1.2}


def view_axes(vertical: str = DEFAULT_VERTICAL) -> tuple[tuple[int, int, bool], tuple[int, int, bool]]:
    """Axes of the top and side views for a world whose vertical is one of :data:`VERTICALS`.

    Returns ``(top, side)``, each ``(horizontal axis, vertical axis, flip vertical)``: the top view
    looks down along −up with a right-handed (not mirrored) picture; the side view has up at the top.
    """
    if vertical not in VERTICALS:
        raise InputError(f"vertical must be one of {', '.join(VERTICALS)}, got {vertical!r}")
    a, sign = AXIS_NAMES.index(vertical[0]), (1 if vertical.endswith("-up") else -1)
    h, v = (i for i in range(3) if i != a)
    # Seen from above, screen-right × screen-up points at the viewer (= up): e_h × ±e_v = sign · e_a.
    handedness = np.cross(np.eye(3)[h], np.eye(3)[v])[a]
    return (h, v, handedness * sign < 0), (h, a, sign < 0)


def plot_trajectory_view(
    ref_xyz: np.ndarray,
    est_xyz: np.ndarray,
    path: str | Path,
    *,
    view: str = "top",
    vertical: str = DEFAULT_VERTICAL,
    title: str | None = None,
    est_label: str = "estimate (aligned)",
) -> Path:
    """Estimate vs ground truth projected on the top (ground plane) or side view; writes a PNG.

    ref_xyz: (N, 3) and est_xyz: (M, 3) positions in the same (ground-truth) world frame, metres.
    view: ``"top"`` or ``"side"``.  Returns the path written.
    """
    top, side = view_axes(vertical)
    views = {"top": top, "side": side}
    if view not in views:
        raise InputError(f"view must be 'top' or 'side', got {view!r}")
    h, v, flip = views[view]
    fig, ax = _figure()
    ax.plot(ref_xyz[:, h], ref_xyz[:, v], **REFERENCE_STYLE)
    ax.plot(est_xyz[:, h], est_xyz[:, v], label=est_label, **ESTIMATE_STYLE)
    ax.plot(*est_xyz[0, [h, v]], "o", color=ESTIMATE_STYLE["color"], label="start")
    ax.set_aspect("equal", adjustable="datalim")
    if flip:
        ax.invert_yaxis()
    ax.set_xlabel(f"{AXIS_NAMES[h]} (m)")
    ax.set_ylabel(f"{AXIS_NAMES[v]} (m){', axis reversed' if flip else ''}")
    plane = f"{AXIS_NAMES[h]}–{AXIS_NAMES[v]} plane, {vertical}"
    ax.set_title(title or f"{'Top' if view == 'top' else 'Side'} view ({plane})")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return _save(fig, path)


def plot_relative_errors(
    rte_stamps: np.ndarray,
    rte: np.ndarray,
    rre_stamps: np.ndarray,
    rre: np.ndarray,
    path: str | Path,
    *,
    x_label: str = "time (s)",
    title: str = "Relative errors per pose pair",
) -> Path:
    """RTE (m) and RRE (deg) over time, stacked; stamps: (M,) x values of each error. Writes a PNG."""
    fig, (ax_t, ax_r) = _figure(rows=2)
    _error_axes(ax_t, rte_stamps, rte, "RTE (m)")
    _error_axes(ax_r, rre_stamps, rre, "RRE (deg)")
    ax_t.set_title(title)
    ax_r.set_xlabel(x_label)
    return _save(fig, path)


def plot_error_over_time(
    stamps: np.ndarray,
    errors: np.ndarray,
    path: str | Path,
    *,
    y_label: str = "ATE (m)",
    x_label: str = "time (s)",
    title: str = "Absolute translation error after alignment",
) -> Path:
    """One error series over time with its rmse and median; stamps, errors: (M,). Writes a PNG."""
    fig, ax = _figure()
    _error_axes(ax, stamps, errors, y_label)
    ax.set_title(title)
    ax.set_xlabel(x_label)
    return _save(fig, path)


def plot_segment_errors(
    lengths_m: np.ndarray,
    t_rel_pct: np.ndarray,
    r_rel_deg_per_100m: np.ndarray,
    path: str | Path,
    *,
    t_overall: float | None = None,
    r_overall: float | None = None,
    title: str = "Segment drift (KITTI odometry metric)",
) -> Path:
    """Translation drift (%) and rotation drift (deg / 100 m) against segment length (m), stacked, with
    the pooled figures as dashed lines; all inputs (L,) per segment length. Writes a PNG."""
    fig, (ax_t, ax_r) = _figure(rows=2)
    for ax, values, overall, label in (
        (ax_t, t_rel_pct, t_overall, "t_rel (%)"), (ax_r, r_rel_deg_per_100m, r_overall, "r_rel (deg / 100 m)")
    ):
        ax.plot(lengths_m, values, marker="s", label=label.split(" ")[0], **ERROR_STYLE)
        if overall is not None:
            ax.axhline(overall, label="all segments", **RMSE_STYLE)
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0.0)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right")
    ax_t.set_title(title)
    ax_r.set_xlabel("segment length (m of ground-truth path)")
    return _save(fig, path)


def _error_axes(ax: Axes, x: np.ndarray, errors: np.ndarray, y_label: str) -> None:
    errors = np.asarray(errors, dtype=np.float64)
    ax.plot(x, errors, label=y_label.split(" ")[0], **ERROR_STYLE)
    ax.axhline(float(np.sqrt(np.mean(errors**2))), label="rmse", **RMSE_STYLE)
    ax.axhline(float(np.median(errors)), label="median", **MEDIAN_STYLE)
    ax.set_ylabel(y_label)
    ax.set_ylim(bottom=0.0)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right")


def _figure(rows: int = 1) -> tuple[Figure, Axes | np.ndarray]:
    # A bare Figure (no pyplot): no global state, no GUI backend, rendered with Agg on save.
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGURE_SIZE_IN, dpi=DPI, layout="constrained")
    axes = fig.subplots(rows, 1, sharex=True) if rows > 1 else fig.subplots()
    return fig, axes


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=DPI)
    return path
