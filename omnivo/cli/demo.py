"""``omnivo demo``: odometry on the bundled sample sequence, its evaluation report, a short summary.

No arguments needed::

    omnivo demo                      # sequences/sample → omnivo_demo_out/
    omnivo demo --rerun spawn        # … and watch it live (or serve, or save:PATH.rrd)

It runs the same library function as ``omnivo run`` (default stereo backend, default config), so
the out folder holds the run's outputs (trajectory.tum, frames.jsonl, map, run.json); with ground
truth it adds ``report/`` (metrics.json, PNG figures, report.md from ``omnivo.eval.report``) and
prints RTE / RRE / ATE, the frame rate and where the files are.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import omnivo
from omnivo.cli.rerun_option import add_rerun_argument, attach_rerun
from omnivo.errors import SequenceError

DEFAULT_OUT = Path("omnivo_demo_out")
SAMPLE_SEQUENCE = Path("sequences") / "sample"
"""The bundled sample, relative to the source tree's root (the folder above the package)."""
REPORT_DIR = "report"
"""Sub-folder of the out folder with the evaluation report."""
CALIB_FILE = "calib.yaml"
TRAJECTORY_FILE = "trajectory.tum"
MESH_FILE = "map_mesh.ply"
GROUNDTRUTH_FILE = "groundtruth.tum"


@dataclass(frozen=True)
class DemoResult:
    """What :func:`run_demo` did: the folders, the run, its metrics and speed.

    run: the result of the odometry run (see ``omnivo.vo``); metrics: a
    :class:`~omnivo.eval.trajectory.TrajectoryMetrics` or None without ground truth; report: the
    :class:`~omnivo.eval.report.EvalReport` or None; fps: frames per second, end to end (reading,
    stereo, tracking, map, writing); rrd: the .rrd written with ``--rerun save:…``, else None.
    """

    sequence: Path
    out: Path
    run: Any
    frames: int
    seconds: float
    metrics: Any
    report: Any
    rrd: Path | None

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else float("nan")


def sample_sequence_path() -> Path:
    """``sequences/sample`` of the source tree this package was loaded from (SequenceError if absent)."""
    path = Path(omnivo.__file__).resolve().parent.parent / SAMPLE_SEQUENCE
    if not (path / CALIB_FILE).is_file():
        raise SequenceError(
            f"{path}: the bundled sample sequence is missing (it ships with the omnivo source tree, "
            f"not with an installed wheel); pass a sequence folder with --sequence"
        )
    return path


def _run_odometry(sequence: Path, out: Path, max_frames: int | None, on_frame):
    """The library function behind ``omnivo run``, with its defaults (the one place that calls it)."""
    from omnivo.vo.run import run_sequence

    return run_sequence(sequence, out, max_frames=max_frames, on_frame=on_frame)


def _evaluate(sequence: Path, out: Path):
    """(metrics, report) of the run's trajectory against the sequence's ground truth, or (None, None)."""
    gt = sequence / GROUNDTRUTH_FILE
    if not gt.is_file():
        return None, None
    from omnivo.eval.files import evaluate_files
    from omnivo.eval.report import write_report

    est = out / TRAJECTORY_FILE
    metrics = evaluate_files(gt, est)
    report = write_report(metrics, out / REPORT_DIR, gt_name=str(gt), est_name=str(est))
    return metrics, report


def run_demo(
    out: str | Path = DEFAULT_OUT,
    rerun: str | None = None,
    max_frames: int | None = None,
    sequence: str | Path | None = None,
) -> DemoResult:
    """Run the odometry on ``sequence`` (default: the bundled sample) into ``out``, evaluate it.

    rerun: a ``--rerun`` mode (``spawn``, ``serve[:PORT]``, ``save:PATH.rrd``) or None.
    max_frames: only the first N frames.
    """
    from omnivo.io.sequence import open_sequence

    sequence = Path(sequence) if sequence is not None else sample_sequence_path()
    out = Path(out)
    seq = open_sequence(sequence)
    viewer = attach_rerun(rerun, ground_truth=seq.gt_poses)
    t0 = time.perf_counter()
    try:
        run = _run_odometry(sequence, out, max_frames, viewer)
        seconds = time.perf_counter() - t0
        if viewer is not None:
            mesh = out / MESH_FILE
            viewer.log_final(run, mesh=mesh if mesh.is_file() else None)
    finally:
        if viewer is not None:
            viewer.close()
    frames = len(seq) if max_frames is None else min(len(seq), max_frames)
    metrics, report = _evaluate(sequence, out)
    rrd = viewer.mode.path if viewer is not None and viewer.mode.kind == "save" else None
    return DemoResult(sequence, out, run, frames, seconds, metrics, report, rrd)


def format_summary(result: DemoResult) -> str:
    """The lines ``omnivo demo`` prints."""
    lines = [f"sequence {result.sequence}: {result.frames} frames in {result.seconds:.2f} s "
             f"= {result.fps:.1f} fps end to end"]
    if result.metrics is None:
        lines.append("no ground truth (groundtruth.tum): no evaluation")
    else:
        m = result.metrics
        lines.append(
            f"RTE {m.rte.stats.rmse:.4f} m, RRE {m.rre.stats.rmse:.3f} deg (rmse per frame pair), "
            f"ATE {m.ate.stats.rmse:.4f} m (rmse after {m.align} alignment, {m.matched_poses} poses)"
        )
    lines.append(f"run outputs: {result.out}/")
    if result.report is not None:
        lines.append(f"evaluation report: {result.report.report_md} (figures and metrics.json beside it)")
    if result.rrd is not None:
        lines.append(f"rerun recording: {result.rrd} (open with: rerun {result.rrd})")
    return "\n".join(lines)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "demo",
        help="run the odometry on the bundled sample sequence and evaluate it (no arguments needed)",
        description=(
            "Runs `omnivo run` with the default stereo backend on sequences/sample (or --sequence), "
            "writes the run outputs and an evaluation report (report/) into --out, and prints "
            "RTE / RRE / ATE, the frame rate and where the files are."
        ),
    )
    p.add_argument("--out", default=str(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT}/)")
    add_rerun_argument(p)
    p.add_argument("--max-frames", type=int, default=None, metavar="N", help="only the first N frames")
    p.add_argument("--sequence", default=None, metavar="SEQ", help="another sequence folder instead of the sample")
    p.set_defaults(func=run)


def run(args) -> int:
    result = run_demo(args.out, rerun=args.rerun, max_frames=args.max_frames, sequence=args.sequence)
    print(format_summary(result))
    return 0
