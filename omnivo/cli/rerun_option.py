"""The ``--rerun MODE`` option shared by ``omnivo run`` and ``omnivo demo``.

The tracker (``omnivo.vo``) never imports the viewer; the command line connects them::

    add_rerun_argument(parser)                       # in register()
    viewer = attach_rerun(args.rerun, ground_truth=seq.gt_poses)   # in run(): None without --rerun
    result = <run the tracker>(..., on_frame=viewer)  # viewer(frame_result) logs one frame
    if viewer is not None:
        viewer.log_final(result, mesh=out / "map_mesh.ply")   # optimised trajectory + map
        viewer.close()                                         # serve: waits for Ctrl-C
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from omnivo.viz.rerun_view import RerunLogger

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


def attach_rerun(mode: str | None, ground_truth: np.ndarray | None = None) -> RerunLogger | None:
    """The viewer for ``--rerun MODE`` (a callable taking the tracker's FrameResult), or None.

    ground_truth: (N, 4, 4) poses of frame 0 … N−1 (``Sequence.gt_poses``), drawn with the estimate.
    An invalid MODE raises InputError naming ``--rerun``.
    """
    if mode is None:
        return None
    from omnivo.viz.rerun_view import RerunLogger

    return RerunLogger(mode, ground_truth=ground_truth, hold_serve=True)
