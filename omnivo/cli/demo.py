"""``omnivo demo``: odometry on the bundled sample sequence, its evaluation report, a short summary.

No arguments needed::

    omnivo demo                      # the bundled sample → omnivo_demo_out/
    omnivo demo --rerun spawn        # … and watch it live (or serve, or save:PATH.rrd)

It runs the same library function as ``omnivo run`` (default stereo backend, default config), so
the out folder holds the run's outputs (trajectory.tum, frames.jsonl, map, run.json); with ground
truth it adds ``report/`` (metrics.json, PNG figures, report.md from ``omnivo.viz.report``) of the
run's own metrics (those of run.json) and prints RTE / RRE / RPE / ATE, the frame rate and where the files are.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import omnivo
from omnivo.cli.rerun_option import add_rerun_argument, attach_rerun
from omnivo.cli.run import parse_max_frames
from omnivo.errors import SequenceError
from omnivo.io.sequence import GROUNDTRUTH_FILE
from omnivo.viz.report import write_report
from omnivo.vo.run import TRAJECTORY_TUM, run_sequence

DEFAULT_OUT = Path("omnivo_demo_out")
SAMPLE_SEQUENCE = Path("data") / "sample"
"""The bundled sample, relative to the package folder: package data, so an installed wheel has it too
(``sequences/sample`` in the source tree is a link to it)."""
REPORT_DIR = "report"
"""Sub-folder of the out folder with the evaluation report."""
CALIB_FILE = "calib.yaml"


@dataclass(frozen=True)
class DemoResult:
    """What :func:`run_demo` did.

    summary: the :class:`~omnivo.vo.run.RunSummary` of the odometry run (frames, fps, files);
    metrics: the :class:`~omnivo.eval.trajectory.TrajectoryMetrics` of ``report``, None without
    ground truth or when the evaluation is impossible (``evaluation_error`` says why);
    report: the :class:`~omnivo.viz.report.EvalReport`; rrd: the file of ``--rerun save:…``.
    """

    sequence: Path
    out: Path
    summary: Any
    metrics: Any = None
    report: Any = None
    evaluation_error: str | None = None
    rrd: Path | None = None


def sample_sequence_path() -> Path:
    """``omnivo/data/sample`` of the package this was loaded from (SequenceError if absent)."""
    path = Path(omnivo.__file__).resolve().parent / SAMPLE_SEQUENCE
    if not (path / CALIB_FILE).is_file():
        raise SequenceError(
            f"{path}: the bundled sample sequence is missing (it is package data of omnivo: "
            f"reinstall omnivo); pass a sequence folder with --sequence"
        )
    return path


def _run_odometry(sequence: Path, out: Path, max_frames: int | None, viewer):
    """``omnivo run``'s library function with its defaults (default stereo backend and config)."""
    try:
        return run_sequence(sequence, out, max_frames=max_frames, observer=viewer)
    finally:
        if viewer is not None:
            viewer.close()


def _report(sequence: Path, out: Path, summary) -> tuple[Any, Any, str | None]:
    """The report of the run's own metrics (``omnivo eval GT EST --out OUT/report``) → (metrics, report, error)."""
    gt, est = sequence / GROUNDTRUTH_FILE, out / TRAJECTORY_TUM
    if not gt.is_file():
        return None, None, f"no ground truth ({gt} is missing)"
    metrics = summary.evaluation
    if metrics is None:  # e.g. a trajectory too short or too straight to align
        return None, None, summary.metrics["error"] if summary.metrics else "fewer than 2 frames to evaluate"
    return metrics, write_report(metrics, out / REPORT_DIR, gt_name=str(gt), est_name=str(est)), None


def run_demo(
    out: str | Path = DEFAULT_OUT,
    rerun: str | None = None,
    max_frames: int | None = None,
    sequence: str | Path | None = None,
) -> DemoResult:
    """Run the odometry on ``sequence`` (default: the bundled sample) into ``out`` and evaluate it.

    rerun: a ``--rerun`` mode (``spawn``, ``serve[:[HOST:]WEB_PORT[,GRPC_PORT]]``, ``save:PATH.rrd``) or None.
    max_frames: only the first N frames.
    """
    sequence = Path(sequence) if sequence is not None else sample_sequence_path()
    out = Path(out)
    viewer = attach_rerun(rerun)
    summary = _run_odometry(sequence, out, max_frames, viewer)
    metrics, report, error = _report(sequence, out, summary)
    rrd = viewer.mode.path if viewer is not None and viewer.mode.kind == "save" else None
    return DemoResult(sequence, out, summary, metrics, report, error, rrd)


def format_summary(result: DemoResult) -> str:
    """The lines ``omnivo demo`` prints."""
    s = result.summary
    lines = [f"{result.sequence}: {s.frames} frames ({s.lost} lost, {s.keyframes} keyframes), "
             f"{s.tracking_fps:.1f} fps tracking, {s.end_to_end_fps:.1f} fps end to end (with map and files)"]
    m = result.metrics
    if m is None:
        lines.append(f"no evaluation: {result.evaluation_error}")
    else:
        lines.append(
            f"RTE {m.rte.stats.rmse:.4f} m/frame, RRE {m.rre.stats.rmse:.4f} deg/frame, "
            f"RPE {m.rpe_full.stats.rmse:.4f}, ATE {m.ate.stats.rmse:.4f} m  (RMSE over {m.matched_poses} poses; "
            f"RTE, RRE, RPE delta 1 frame, "
            f"ATE after {m.align} alignment)"
        )
    lines.append(f"run outputs: {result.out}/ ({', '.join(sorted(Path(p).name for p in s.files.values()))})")
    if result.report is not None:
        lines.append(f"evaluation report: {result.report.report_md} (figures and metrics.json beside it)")
    if result.rrd is not None:
        lines.append(f"rerun recording: {result.rrd} (open it with: rerun {result.rrd})")
    return "\n".join(lines)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "demo",
        help="run the odometry on the bundled sample sequence and evaluate it (no arguments needed)",
        description=(
            "Runs `omnivo run` with the default stereo backend on the bundled sample sequence (or --sequence), "
            "writes the run outputs and an evaluation report (report/) into --out, and prints "
            "RTE / RRE / RPE / ATE, the frame rate and where the files are."
        ),
    )
    p.add_argument("--out", default=str(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT}/)")
    add_rerun_argument(p)
    p.add_argument("--max-frames", type=parse_max_frames, default=None, metavar="N", help="only the first N frames")
    p.add_argument("--sequence", default=None, metavar="SEQ", help="another sequence folder instead of the sample")
    p.set_defaults(func=run)


def run(args) -> int:
    result = run_demo(args.out, rerun=args.rerun, max_frames=args.max_frames, sequence=args.sequence)
    print(format_summary(result))
    return 0
