"""The ``--rerun MODE`` option shared by ``omnivo run`` and ``omnivo demo``.

The tracker (``omnivo.vo``) never imports the viewer; it tells a
:class:`~omnivo.vo.run.RunObserver` about the run, and the command line plugs the viewer in::

    add_rerun_argument(parser)                    # in register()
    viewer = attach_rerun(args.rerun)             # in run(): None without --rerun
    try:
        summary = run_sequence(..., observer=viewer)   # logs every frame, then the optimised
    finally:                                           # trajectory and the map
        if viewer is not None:
            viewer.close()                             # serve: waits for Ctrl-C
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from omnivo.io.sequence import Sequence
    from omnivo.viz.rerun_view import RerunLogger, RerunMode
    from omnivo.vo.odometry import FrameResult
    from omnivo.vo.run import RunSummary

RERUN_HELP = (
    "live view in rerun: 'spawn' (native viewer), 'serve' (web viewer on http://localhost:9090, "
    "gRPC stream on port 9876, both on 127.0.0.1 only; keeps serving after the run until Ctrl-C), "
    "'serve:WEB_PORT' or 'serve:WEB_PORT,GRPC_PORT' (other ports), 'serve:HOST:WEB_PORT[,GRPC_PORT]' "
    "(listen on HOST, e.g. 0.0.0.0 = every network interface: other machines can then watch) "
    "or 'save:PATH.rrd' (open later with `rerun PATH.rrd`)"
)


def add_rerun_argument(parser) -> None:
    """Add ``--rerun MODE`` (default None: no viewer) to an argparse parser."""
    parser.add_argument("--rerun", metavar="MODE", default=None, help=RERUN_HELP)


class RerunObserver:
    """The rerun viewer as a :class:`~omnivo.vo.run.RunObserver` of ``run_sequence``.

    The viewer opens at ``on_start`` with the sequence's ground truth (drawn with the estimate);
    ``on_finish`` logs the optimised trajectory and the map mesh; ``close`` flushes it (``serve``:
    keeps serving until Ctrl-C).  An invalid mode, or (serve) a port that is not free, raises
    InputError naming ``--rerun`` at once, before anything runs or is written.
    """

    def __init__(self, mode: str):
        from omnivo.viz.rerun_server import check_ports_free
        from omnivo.viz.rerun_view import parse_mode

        self.mode_text = mode
        self.mode: RerunMode = parse_mode(mode)
        if self.mode.serve is not None:
            check_ports_free(self.mode.serve)
        self.logger: RerunLogger | None = None

    def on_start(self, sequence: Sequence) -> None:
        from omnivo.viz.rerun_view import RerunLogger

        self.logger = RerunLogger(self.mode_text, ground_truth=sequence.gt_poses, hold_serve=True)

    def on_frame(self, result: FrameResult) -> None:
        self.logger.log_frame(result)

    def on_finish(self, summary: RunSummary) -> None:
        self.logger.log_final(summary.run, mesh=summary.files.get("map_mesh"))

    def close(self) -> None:
        if self.logger is not None:
            self.logger.close()


def attach_rerun(mode: str | None) -> RerunObserver | None:
    """The viewer for ``--rerun MODE`` (pass it as ``run_sequence(..., observer=…)``), or None."""
    return None if mode is None else RerunObserver(mode)
