"""omnivo.eval: evaluation against ground truth.

Trajectories: :func:`evaluate` (RTE, RRE, RPE, ATE equal to evo's CLI figures; the KITTI segment drift of
``omnivo.eval.segments``) → :class:`TrajectoryMetrics`;
``omnivo.eval.files.evaluate_files`` for files, ``omnivo.viz.report.write_report`` for a report folder (metrics, PNG figures, Markdown),
``omnivo.eval.batch`` for tables of many runs.
"""

from omnivo.eval.trajectory import ErrorSeries, ErrorStats, TrajectoryMetrics, evaluate

__all__ = ["ErrorSeries", "ErrorStats", "TrajectoryMetrics", "evaluate"]
