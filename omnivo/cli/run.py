"""``omnivo run SEQ --out OUT``: visual odometry (and the dense map) of a sequence folder."""

from __future__ import annotations

from omnivo.cli.rerun_option import add_rerun_argument, attach_rerun
from omnivo.errors import InputError
from omnivo.eval.segments import format_lengths
from omnivo.vo.config import load_config
from omnivo.vo.run import resume_run, run_sequence

DEFAULT_STEREO = "sgbm"


def parse_max_frames(text: str) -> int:
    """argparse ``type`` of ``--max-frames``: a whole number ≥ 1 (InputError naming the option, one line)."""
    try:
        value = int(text)
    except ValueError:
        raise InputError(f"--max-frames {text!r}: expected a whole number of frames") from None
    if value < 1:
        raise InputError(f"--max-frames {text!r}: must be at least 1")
    return value


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run", help="run the visual odometry on a sequence folder",
        description=("Tracks every frame (stereo depth, cubemap flow matches, uncertainty-filtered 3D alignment, "
                     "GTSAM pose graph) and fuses keyframe depth into a TSDF map. Writes trajectory.tum, "
                     "trajectory_kitti.txt, frames.jsonl, map_mesh.ply, map_points.ply and run.json into OUT; "
                     "with ground truth it prints RTE, RRE, RPE (1 frame apart), ATE and, on a path longer "
                     "than 100 m, the KITTI segment drift. frames.jsonl and trajectory.tum grow a line per "
                     "frame as it runs; `omnivo run --resume OUT` continues a run that was killed."))
    p.add_argument("sequence", nargs="?", help="sequence folder (calib.yaml, top/, bottom/, …)")
    p.add_argument("--out", help="output folder (created; existing files are replaced)")
    p.add_argument("--resume", metavar="OUT", help="continue the killed (or failed, interrupted) run in OUT after "
                                                   "its last finished frame, with its sequence and settings")
    add_run_options(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    add_rerun_argument(p)
    p.set_defaults(func=run)


def add_run_options(p) -> None:
    """The options of a run (also ``omnivo batch``'s RUN OPTIONS): --stereo, --config, --set, --max-frames,
    --no-map."""
    p.add_argument("--stereo", help=f"stereo backend (default: the config's, {DEFAULT_STEREO}); "
                                    "'gt' uses the sequence's ground-truth depth")
    p.add_argument("--config", help="YAML config file (keys of omnivo.vo.config.OdometryConfig)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a config key over the file, dotted, with a YAML value (repeatable), e.g. "
                        "--set loops.enabled=true --set stereo_options.p1=4")
    p.add_argument("--max-frames", type=parse_max_frames, metavar="N", help="track only the first N frames")
    p.add_argument("--no-map", action="store_true", help="do not build the TSDF map")


def format_summary(summary) -> str:
    """Human-readable lines about a finished run."""
    lines = [f"{summary.frames} frames, {summary.lost} lost, {summary.keyframes} keyframes; "
             f"{summary.tracking_fps:.1f} fps tracking, {summary.end_to_end_fps:.1f} fps end to end"]
    if summary.metrics and "error" in summary.metrics:
        lines.append(f"no trajectory metrics: {summary.metrics['error']}")
    elif summary.metrics:
        m = summary.metrics
        lines.append(f"RTE {m['rte_m']['rmse']:.4f} m/frame   RRE {m['rre_deg']['rmse']:.4f} deg/frame   "
                     f"RPE {m['rpe_full']['rmse']:.4f}   ATE {m['ate_m']['rmse']:.4f} m   "
                     f"(RMSE; RTE, RRE, RPE over pairs 1 frame apart, ATE after SE(3) alignment)")
        if "segments" in m:
            seg = m["segments"]
            lines.append(f"segment drift t_rel {seg['t_rel_pct']:.4f} %   r_rel {seg['r_rel_deg_per_100m']:.4f} "
                         f"deg/100 m   (KITTI: {seg['count']} segments of {format_lengths(seg['lengths_m'])} m)")
    if summary.map_metrics:
        mm = summary.map_metrics
        lines.append(f"map accuracy {mm['accuracy_mean_m']:.4f} m (mean), completeness "
                     f"{100 * mm['completeness_visible']:.1f} % of the visible scene "
                     f"({100 * mm['completeness']:.1f} % of all of it) within {mm['threshold_m']:.2f} m")
    lines.append(f"outputs in {summary.out_dir}")
    return "\n".join(lines)


RESUME_EXCLUSIVE = ("sequence", "out", "stereo", "config", "set", "max_frames", "no_map")
"""What a resumed run takes from the run it continues (given with --resume: an error)."""


def check_arguments(args) -> None:
    """SEQUENCE and --out, or --resume OUT alone (InputError, one line, naming the option)."""
    if args.resume is not None:
        given = [name for name in RESUME_EXCLUSIVE if getattr(args, name) not in (None, False, [])]
        if given:
            option = given[0] if given[0] == "sequence" else "--" + given[0].replace("_", "-")
            raise InputError(f"--resume {args.resume}: takes the settings of the run it continues; drop {option}")
    elif args.sequence is None or args.out is None:
        raise InputError("omnivo run: give SEQUENCE and --out OUT (or --resume OUT)")


def run(args) -> int:
    check_arguments(args)
    viewer = attach_rerun(args.rerun)
    try:
        if args.resume is not None:
            summary = resume_run(args.resume, progress=not args.quiet, observer=viewer)
        else:
            summary = run_sequence(args.sequence, args.out, stereo=args.stereo,
                                   config=load_config(args.config, settings=args.set), max_frames=args.max_frames,
                                   build_map=False if args.no_map else None, progress=not args.quiet,
                                   observer=viewer)
    finally:
        if viewer is not None:
            viewer.close()
    if not args.quiet:
        print(format_summary(summary))
    return 0
