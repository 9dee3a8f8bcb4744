"""Batch RTE / RRE / RPE / ATE and segment drift of many runs (sequences × methods) into one Markdown and one CSV table.

    python tools/eval_rte_rre.py --runs RUNS_ROOT --sequences SEQUENCES_ROOT [--out results/eval_rte_rre]
    python tools/eval_rte_rre.py --list runs.yaml            # or runs.csv: sequence,method,gt,est

Layout: RUNS_ROOT/<sequence>/<method>/trajectory.tum against SEQUENCES_ROOT/<sequence>/groundtruth.tum.
Writes OUT/rte_rre.md and OUT/rte_rre.csv and prints the Markdown table.  Missing or bad files
become rows with an error; the exit status is 1 when no run could be evaluated.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

if __package__ in (None, ""):  # run as a script from a checkout: make `omnivo` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from omnivo.errors import OmnivoError  # noqa: E402
from omnivo.eval import batch  # noqa: E402
from omnivo.eval.segments import DEFAULT_SEGMENT_LENGTHS_M, format_lengths, parse_lengths  # noqa: E402
from omnivo.eval.trajectory import ALIGN_METHODS, DEFAULT_DELTA, DEFAULT_MAX_DIFF, DELTA_UNITS  # noqa: E402
from omnivo.io.trajectory import AUTO, FORMATS  # noqa: E402

DEFAULT_OUT = Path("results") / "eval_rte_rre"
MARKDOWN_FILE = "rte_rre.md"
CSV_FILE = "rte_rre.csv"
EXIT_NOTHING_EVALUATED = 1
EXIT_ERROR = 2


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--runs", type=Path, help="RUNS_ROOT with <sequence>/<method>/<est-name>")
    source.add_argument("--list", type=Path, help="YAML or CSV listing of sequence, method, gt, est")
    p.add_argument("--sequences", type=Path, help="SEQUENCES_ROOT with <sequence>/<gt-name> (with --runs)")
    p.add_argument("--est-name", default=batch.DEFAULT_EST_NAME, help="estimate file name in a run folder")
    p.add_argument("--gt-name", default=batch.DEFAULT_GT_NAME, help="ground-truth file name in a sequence folder")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    p.add_argument("--delta", type=float, default=DEFAULT_DELTA)
    p.add_argument("--delta-unit", choices=DELTA_UNITS, default="f")
    p.add_argument("--align", choices=ALIGN_METHODS, default="se3")
    p.add_argument("--format", choices=(AUTO, *FORMATS), default=AUTO)
    p.add_argument("--max-diff", type=float, default=DEFAULT_MAX_DIFF)
    p.add_argument("--segment-lengths", metavar="L1,L2,...", default=format_lengths(DEFAULT_SEGMENT_LENGTHS_M),
                   help="segment drift lengths in metres, comma-separated (default %(default)s)")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.runs is not None and args.sequences is None:
        parser.error("--runs needs --sequences")
    try:
        if args.runs is not None:
            entries = batch.discover_runs(args.runs, args.sequences, est_name=args.est_name, gt_name=args.gt_name)
        else:
            entries = batch.read_listing(args.list)
        rows = batch.evaluate_many(
            entries, fmt=args.format, delta=args.delta, delta_unit=args.delta_unit,
            align=args.align, max_diff=args.max_diff, segment_lengths=parse_lengths(args.segment_lengths),
        )
    except OmnivoError as exc:
        print(f"eval_rte_rre: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_ERROR
    markdown = batch.rows_to_markdown(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / MARKDOWN_FILE).write_text(markdown)
    (args.out / CSV_FILE).write_text(batch.rows_to_csv(rows))
    print(markdown)
    print(f"wrote {args.out / MARKDOWN_FILE} and {args.out / CSV_FILE}")
    return 0 if any(row.metrics is not None for row in rows) else EXIT_NOTHING_EVALUATED


if __name__ == "__main__":
    sys.exit(main())
