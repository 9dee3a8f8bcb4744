"""Batch evaluation of many runs (sequences × methods) into one table (Markdown and CSV).

Runs come from a folder layout (:func:`discover_runs`)::

    RUNS_ROOT/<sequence>/<method>/trajectory.tum      estimate of one method on one sequence
    SEQUENCES_ROOT/<sequence>/groundtruth.tum         its ground truth

or from a listing file (:func:`read_listing`): YAML (a list of mappings, or ``{runs: [...]}``) or CSV
with the header ``sequence,method,gt,est``; relative paths are relative to the listing's folder.
A run whose files are missing or bad becomes a row with an ``error``; the others are still evaluated.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

from omnivo.errors import ConfigError, InputError, OmnivoError
from omnivo.eval.files import evaluate_files
from omnivo.eval.segments import DEFAULT_SEGMENT_LENGTHS_M
from omnivo.eval.trajectory import DEFAULT_DELTA, DEFAULT_MAX_DIFF
from omnivo.io.trajectory import AUTO

DEFAULT_EST_NAME = "trajectory.tum"
DEFAULT_GT_NAME = "groundtruth.tum"
LISTING_KEYS = ("sequence", "method", "gt", "est")
METRIC_BLOCKS = (
    ("rte", "rte_m", "m"), ("rre", "rre_deg", "deg"), ("rpe_full", "rpe_full", ""), ("ate", "ate_m", "m")
)
"""(column prefix, key of TrajectoryMetrics.to_dict(), unit; "" = unitless)."""
CSV_STATS = ("rmse", "mean", "median", "max")
SEGMENT_COLUMNS = ("t_rel_pct", "r_rel_deg_per_100m")
"""Keys of ``to_dict()["segments"]`` in the tables (empty when the path is shorter than every length)."""
NO_SEGMENTS = "–"


@dataclass(frozen=True)
class EvalEntry:
    """One run to evaluate."""

    sequence: str
    method: str
    gt: Path
    est: Path


@dataclass(frozen=True)
class BatchRow:
    """Result of one run: ``metrics`` (``TrajectoryMetrics.to_dict()``) or ``error`` (one line)."""

    entry: EvalEntry
    metrics: dict | None = None
    error: str | None = None


def discover_runs(
    runs_root: str | Path,
    sequences_root: str | Path,
    *,
    est_name: str = DEFAULT_EST_NAME,
    gt_name: str = DEFAULT_GT_NAME,
) -> list[EvalEntry]:
    """Every ``RUNS_ROOT/<sequence>/<method>/`` folder as an entry, sorted by (sequence, method).

    The estimate and ground-truth paths are listed whether or not they exist (a failed run shows up
    in the table as missing).
    """
    runs_root, sequences_root = Path(runs_root), Path(sequences_root)
    if not runs_root.is_dir():
        raise InputError(f"runs folder {runs_root} does not exist")
    return [
        EvalEntry(seq.name, method.name, sequences_root / seq.name / gt_name, method / est_name)
        for seq in sorted(p for p in runs_root.iterdir() if p.is_dir())
        for method in sorted(p for p in seq.iterdir() if p.is_dir())
    ]


def read_listing(path: str | Path) -> list[EvalEntry]:
    """Entries of a YAML or CSV listing (keys / columns :data:`LISTING_KEYS`, all required)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"run listing {path} does not exist")
    if path.suffix.lower() == ".csv":
        records = list(csv.DictReader(io.StringIO(path.read_text())))
    elif path.suffix.lower() in (".yaml", ".yml"):
        records = _yaml_records(path)
    else:
        raise InputError(f"run listing {path}: expected a .yaml, .yml or .csv file")
    return [_entry(path, i, record) for i, record in enumerate(records, start=1)]


def evaluate_many(
    entries: list[EvalEntry],
    *,
    fmt: str = AUTO,
    delta: float = DEFAULT_DELTA,
    delta_unit: str = "f",
    align: str = "se3",
    max_diff: float = DEFAULT_MAX_DIFF,
    segment_lengths: tuple[float, ...] = DEFAULT_SEGMENT_LENGTHS_M,
    progress: bool = True,
) -> list[BatchRow]:
    """Evaluate each entry (arguments as :func:`omnivo.eval.files.evaluate_files`); errors per row."""
    from tqdm import tqdm

    rows = []
    for entry in tqdm(entries, desc="evaluating runs", unit="run", disable=not progress):
        try:
            metrics = evaluate_files(
                entry.gt, entry.est, fmt=fmt, delta=delta, delta_unit=delta_unit, align=align, max_diff=max_diff,
                segment_lengths=segment_lengths,
            )
        except OmnivoError as exc:
            rows.append(BatchRow(entry, error=" ".join(str(exc).split())))
        else:
            rows.append(BatchRow(entry, metrics=metrics.to_dict()))
    return rows


def rows_to_markdown(rows: list[BatchRow]) -> str:
    """One line per run: poses matched, the rmse of RTE, RRE, RPE (full) and ATE, and the segment drift
    t_rel / r_rel (``–`` when the path is shorter than every segment length), or the error."""
    header = ["sequence", "method", "poses", "RTE rmse (m)", "RRE rmse (deg)", "RPE rmse", "ATE rmse (m)",
              "t_rel (%)", "r_rel (deg/100 m)", "note"]
    numeric = len(header) - 3
    lines = ["| " + " | ".join(header) + " |", "|---|---|" + "---:|" * numeric + "---|"]
    for row in rows:
        if row.metrics is None:
            cells = [""] * numeric + [(row.error or "").replace("|", "\\|")]
        else:
            m = row.metrics
            segments = m.get("segments")
            drift = [f"{segments[k]:.4f}" if segments else NO_SEGMENTS for k in SEGMENT_COLUMNS]
            cells = [str(m["matched_poses"]), *(f"{m[key]['rmse']:.6f}" for _, key, _ in METRIC_BLOCKS), *drift, ""]
        lines.append("| " + " | ".join([row.entry.sequence, row.entry.method, *cells]) + " |")
    return "\n".join(lines) + "\n"


def rows_to_csv(rows: list[BatchRow]) -> str:
    """All statistics per run (rte/rre/rpe_full/ate × rmse, mean, median, max), the segment drift and its
    segment count (empty when the path is shorter than every length), settings, files and error."""
    stat_columns = [_stat_column(prefix, stat, unit) for prefix, _, unit in METRIC_BLOCKS for stat in CSV_STATS]
    settings = ["matched_poses", "align", "delta", "delta_unit"]
    columns = ["sequence", "method", "gt", "est", *settings, *stat_columns, *SEGMENT_COLUMNS, "segments", "error"]
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        record = {"sequence": row.entry.sequence, "method": row.entry.method, "gt": row.entry.gt, "est": row.entry.est}
        if row.metrics is None:
            record["error"] = row.error
        else:
            m = row.metrics
            record.update({k: m[k] for k in settings})
            record.update(
                {_stat_column(prefix, stat, unit): m[key][stat]
                 for prefix, key, unit in METRIC_BLOCKS for stat in CSV_STATS}
            )
            if "segments" in m:
                record.update({k: m["segments"][k] for k in SEGMENT_COLUMNS}, segments=m["segments"]["count"])
        writer.writerow(record)
    return out.getvalue()


def _stat_column(prefix: str, stat: str, unit: str) -> str:
    return f"{prefix}_{stat}_{unit}" if unit else f"{prefix}_{stat}"


def _yaml_records(path: Path) -> list:
    import yaml

    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"run listing {path} is not valid YAML: {' '.join(str(exc).split())}") from exc
    if isinstance(data, dict) and set(data) == {"runs"}:
        data = data["runs"]
    if not isinstance(data, list):
        raise ConfigError(f"run listing {path}: expected a list of runs (or a mapping with the key 'runs')")
    return data


def _entry(path: Path, index: int, record: object) -> EvalEntry:
    if not isinstance(record, dict):
        raise ConfigError(f"run listing {path}: run {index} is not a mapping of {', '.join(LISTING_KEYS)}")
    unknown = [k for k in record if k not in LISTING_KEYS]
    missing = [k for k in LISTING_KEYS if record.get(k) in (None, "")]
    if unknown:
        raise ConfigError(f"run listing {path}: run {index} has the unknown key {unknown[0]!r}")
    if missing:
        raise ConfigError(f"run listing {path}: run {index} lacks {missing[0]!r}")
    folder = path.parent
    return EvalEntry(str(record["sequence"]), str(record["method"]), folder / record["gt"], folder / record["est"])
