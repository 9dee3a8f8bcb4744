"""``omnivo batch SEQ... --out DIR [-- RUN OPTIONS]``: ``omnivo run`` on many sequences, then one table."""

from __future__ import annotations

import argparse
import os
import sys

from tqdm import tqdm

from omnivo.cli.engine_options import add_engine_arguments, engine_from_args
from omnivo.cli.run import add_run_options
from omnivo.errors import InputError
from omnivo.vo.batch import RunOptions, run_batch

CPUS_PER_TASK = 2
"""CPUs a batch task reserves by default: ``omnivo run`` keeps two busy (the stereo thread and the
tracker, with the reader thread between them); ``--cpus-per-task`` changes it."""
EXIT_SOME_FAILED = 1
"""Exit status when at least one sequence failed (the table and the others' outputs are written)."""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "batch", help="run the odometry on many sequences (locally or on a Ray cluster) and tabulate",
        usage="omnivo batch SEQ [SEQ ...] --out DIR [--engine local|ray] [--address ADDR] [--workers N] "
              "[--cpus-per-task C] [--force] [--quiet] [-- RUN OPTIONS]",
        description=("Runs `omnivo run` on every sequence, one task each, writing DIR/<sequence name>/ exactly as "
                     "a single run, then DIR/batch.md and batch.csv (RTE, RRE, ATE of the sequences with ground "
                     "truth; a failed sequence is a row with its error) and batch.json. Sequences whose run.json "
                     "says they finished with the same settings are skipped (--force redoes them). RUN OPTIONS, "
                     "after '--', are those of `omnivo run`: --stereo, --config, --set, --max-frames, --no-map."),
        epilog="Exit status: 0 when every sequence ran (or was skipped), 1 when some failed, 2 on a usage error.")
    p.add_argument("sequences", nargs="+", metavar="SEQ", help="a sequence folder, or a folder of sequence folders")
    p.add_argument("--out", required=True, help="output folder: one sub-folder per sequence, and the table")
    add_engine_arguments(p)
    p.add_argument("--workers", type=int, default=None,
                   help="local engine: processes (default: this machine's CPUs // --cpus-per-task, at least 1); "
                        "ray engine without --address: the CPUs of the local Ray it starts (default: this "
                        "machine's)")
    p.add_argument("--cpus-per-task", type=float, default=CPUS_PER_TASK,
                   help=f"CPUs each task reserves on Ray (default {CPUS_PER_TASK}: the odometry's stereo thread and "
                        "tracker); also sets the local default of --workers")
    p.add_argument("--force", action="store_true", help="rerun sequences that finished before")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no per-sequence lines")
    p.set_defaults(func=run, passthrough=[])


def parse_run_options(tokens: list[str]):
    """RUN OPTIONS (the tokens after ``--``) → ``omnivo.vo.batch.RunOptions``; InputError otherwise."""
    parser = argparse.ArgumentParser(prog="omnivo batch … --", add_help=False, exit_on_error=False)
    add_run_options(parser)
    try:
        opts, extra = parser.parse_known_args(tokens)
    except argparse.ArgumentError as exc:
        raise InputError(f"run options: {exc}") from None
    if extra:
        raise InputError(f"run options: {extra[0]!r} is not one that omnivo batch passes on to omnivo run "
                         "(--stereo, --config, --set, --max-frames, --no-map)")
    config = os.path.abspath(opts.config) if opts.config else None
    return RunOptions(stereo=opts.stereo, config_path=config, max_frames=opts.max_frames,
                      build_map=False if opts.no_map else None, settings=tuple(opts.set))


def _line(st) -> str:
    if st.status == "skipped":
        return f"{st.name}: skipped (finished before; --force reruns it)"
    where = f" on {st.host}" if st.host else ""
    took = f" in {st.task_s:.1f} s{where}" if st.task_s is not None else where
    if st.status == "failed":
        return f"{st.name}: FAILED{took}: {st.error}"
    f = st.figures
    return (f"{st.name}: done{took}: {f['frames']} frames, {f['lost']} lost, {f['tracking_fps']:.1f} fps tracking, "
            f"{f['end_to_end_fps']:.1f} fps end to end")


def run(args) -> int:
    options = parse_run_options(args.passthrough)
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be ≥ 1, got {args.workers}")
    on_status = None if args.quiet else (lambda st: tqdm.write(_line(st), file=sys.stderr))
    with engine_from_args(args, workers=args.workers, cpus_per_task=args.cpus_per_task) as engine:
        result = run_batch(args.sequences, args.out, engine, options, force=args.force, progress=not args.quiet,
                           on_status=on_status)
    counts = {k: sum(s.status == k for s in result.statuses) for k in ("done", "skipped", "failed")}
    if result.rows:
        print(open(result.files["markdown"]).read(), end="")
    else:
        print("no sequence with ground truth: no table rows")
    n = len(result.statuses)
    print(f"{n} sequence{'s' if n != 1 else ''}: {counts['done']} done, {counts['skipped']} skipped, "
          f"{counts['failed']} failed; {result.wall_s:.1f} s with the {result.engine['engine']} engine; "
          f"table in {result.files['markdown']} and {os.path.basename(result.files['csv'])}, "
          f"status in {os.path.basename(result.files['json'])}")
    return EXIT_SOME_FAILED if counts["failed"] else 0
