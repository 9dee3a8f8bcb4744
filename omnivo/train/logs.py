"""Run logs: ``train_log.csv`` (one row per logged step) and ``metrics.jsonl`` (train and eval records).

Both are appended to, so a resumed run continues its logs.  Only the main process writes.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any, Mapping

TRAIN_CSV = "train_log.csv"
METRICS_JSONL = "metrics.jsonl"


class RunLogger:
    """Appends to the run folder's CSV and JSON-lines logs."""

    def __init__(self, out_dir: Path):
        self.csv_path = out_dir / TRAIN_CSV
        self.jsonl_path = out_dir / METRICS_JSONL
        self._columns: list[str] | None = None
        if self.csv_path.is_file():
            with open(self.csv_path, newline="") as f:
                self._columns = next(csv.reader(f), None)

    def log_train(self, row: Mapping[str, Any]) -> None:
        """One training row; the first row fixes the CSV columns (later keys outside them go to JSON only)."""
        new = self._columns is None
        if new:
            self._columns = list(row)
        with open(self.csv_path, "a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=self._columns, extrasaction="ignore")
            if new:
                writer.writeheader()
            writer.writerow(row)
        self._json({"kind": "train", **row})

    def log_eval(self, step: int, metrics: Mapping[str, Any]) -> None:
        self._json({"kind": "eval", "step": step, **metrics})

    def _json(self, record: Mapping[str, Any]) -> None:
        with open(self.jsonl_path, "a") as f:
            f.write(json.dumps(dict(record), sort_keys=False) + "\n")
