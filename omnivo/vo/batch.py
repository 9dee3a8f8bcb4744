"""Batch odometry (``omnivo batch``): ``omnivo run`` on many sequences, one engine task each, then one table.

``run_batch(sequences, out, engine, options)`` writes:

- ``OUT/<sequence name>/``: exactly what ``omnivo run SEQ --out OUT/<name> [RUN OPTIONS]`` writes
  (every task calls :func:`omnivo.vo.run.run_sequence`, as ``omnivo run`` does);
- ``OUT/batch.md``, ``OUT/batch.csv``: the table of ``omnivo.eval.batch`` (``evaluate_many``,
  ``rows_to_markdown``, ``rows_to_csv``) over the sequences with ``groundtruth.tum``, plus a row
  with its error for every sequence that failed;
- ``OUT/batch.json``: the engine, the run options and each sequence's status (``done``,
  ``skipped``, ``failed``), error, seconds inside its task, host and frame rates.

A SEQ is a sequence folder (``calib.yaml``, ``top/``, ``bottom/``) or a folder of sequence folders
(its sub-folders that are sequences, by name).  A sequence whose ``run.json`` says it finished
(no error, not interrupted, every frame asked for, the same config) is skipped unless ``force``.
A sequence that fails is a row with its error; the others still run.  The engine
(``omnivo.scale.engines``) decides where each task runs; on a cluster every node must see the
sequences and ``OUT`` at the same paths.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

from omnivo.errors import InputError
from omnivo.eval.batch import BatchRow, EvalEntry, evaluate_many, rows_to_csv, rows_to_markdown
from omnivo.io.calib import CALIB_FILE
from omnivo.io.sequence import BOTTOM_DIR, GROUNDTRUTH_FILE, TOP_DIR
from omnivo.scale.engines import Engine, one_line
from .config import load_config
from .run import RUN_JSON, TRAJECTORY_TUM, run_sequence, with_overrides

BATCH_MD = "batch.md"
BATCH_CSV = "batch.csv"
BATCH_JSON = "batch.json"


@dataclass(frozen=True)
class RunOptions:
    """The options of ``omnivo run`` that a batch passes on to every run."""

    stereo: str | None = None
    config_path: str | None = None
    """Absolute path (every worker must see it)."""
    max_frames: int | None = None
    build_map: bool | None = None
    """None: the config's ``map.enabled``; False: ``--no-map``."""
    settings: tuple[str, ...] = ()
    """``--set KEY=VALUE`` items over the config file (dotted keys: ``loops.enabled=true``)."""

    def config(self):
        """The resolved :class:`OdometryConfig` (ConfigError for a bad file or setting, before any task runs)."""
        return with_overrides(load_config(self.config_path, settings=self.settings), stereo=self.stereo,
                              build_map=self.build_map)

    def as_args(self) -> list[str]:
        """The same options as ``omnivo run`` arguments."""
        args = []
        if self.stereo is not None:
            args += ["--stereo", self.stereo]
        if self.config_path is not None:
            args += ["--config", self.config_path]
        if self.max_frames is not None:
            args += ["--max-frames", str(self.max_frames)]
        if self.build_map is False:
            args.append("--no-map")
        for item in self.settings:
            args += ["--set", item]
        return args


@dataclass(frozen=True)
class RunTask:
    """One engine task: run the odometry on ``sequence`` into ``out`` (absolute paths)."""

    name: str
    sequence: str
    out: str
    options: RunOptions


def run_task(task: RunTask) -> dict:
    """Engine task: ``run_sequence`` on one sequence → its figures, or ``{"error": "Type: message"}``
    (the error is also in its ``run.json`` when the run got that far)."""
    o = task.options
    try:
        s = run_sequence(task.sequence, task.out, config=o.config(), max_frames=o.max_frames, progress=False)
    except Exception as exc:  # noqa: BLE001 - one sequence's failure is its row, not the batch's end
        return {"error": one_line(exc)}
    return {"frames": s.frames, "lost": s.lost, "keyframes": s.keyframes,
            "tracking_fps": round(s.tracking_fps, 3), "end_to_end_fps": round(s.end_to_end_fps, 3)}


@dataclass
class SequenceStatus:
    """What became of one sequence in a batch."""

    name: str
    sequence: str
    out: str
    status: str = "pending"
    """``done``, ``skipped`` (finished before), ``failed``."""
    error: str | None = None
    task_s: float | None = None
    host: str | None = None
    figures: dict = field(default_factory=dict)
    """frames, lost, keyframes, tracking_fps, end_to_end_fps (of a run done now)."""

    @property
    def has_ground_truth(self) -> bool:
        return (Path(self.sequence) / GROUNDTRUTH_FILE).is_file()


@dataclass
class BatchResult:
    out: Path
    statuses: list[SequenceStatus]
    rows: list[BatchRow]
    wall_s: float
    engine: dict
    files: dict[str, str]

    @property
    def failed(self) -> list[SequenceStatus]:
        return [s for s in self.statuses if s.status == "failed"]


def is_sequence_folder(path: Path) -> bool:
    """A folder that is meant as a sequence (``calib.yaml``, ``top/`` or ``bottom/`` in it)."""
    return (path / CALIB_FILE).is_file() or (path / TOP_DIR).is_dir() or (path / BOTTOM_DIR).is_dir()


def find_sequences(paths: list[str | Path]) -> list[Path]:
    """Each path as a sequence folder, or its sub-folders that are sequences (sorted by name).

    InputError for a path that is neither, and for two sequences of the same name (they would
    write the same ``OUT/<name>``).
    """
    found: list[Path] = []
    for p in map(Path, paths):
        if not p.is_dir():
            raise InputError(f"{p}: {'is not a folder' if p.exists() else 'does not exist'} (a SEQ is a sequence "
                             "folder or a folder of sequence folders)")
        if is_sequence_folder(p):
            found.append(p.resolve())
            continue
        subs = sorted(q.resolve() for q in p.iterdir() if q.is_dir() and is_sequence_folder(q))
        if not subs:
            raise InputError(f"{p}: neither a sequence folder ({CALIB_FILE}, {TOP_DIR}/, {BOTTOM_DIR}/) nor a folder "
                             "of sequence folders")
        found += subs
    seen: dict[str, Path] = {}
    for p in found:
        if p.name in seen and seen[p.name] != p:
            raise InputError(f"two sequences are named {p.name!r} ({seen[p.name]} and {p}): each writes OUT/<name>; "
                             "rename one or run them in two batches")
        seen[p.name] = p
    return list(dict.fromkeys(found))  # the same folder given twice runs once


def _json_form(value):
    return json.loads(json.dumps(value))


def finished_before(out_dir: Path, config: dict, max_frames: int | None) -> bool:
    """``out_dir/run.json`` is of a run that finished (no error, not interrupted, a trajectory, every
    frame asked for) with the same config."""
    try:
        doc = json.loads((out_dir / RUN_JSON).read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(doc, dict) or doc.get("error") or doc.get("interrupted"):
        return False
    if not (out_dir / TRAJECTORY_TUM).is_file() or doc.get("config") != config:
        return False
    total = doc.get("frames_in_sequence")
    if not isinstance(total, int):
        return False
    wanted = total if max_frames is None else min(total, max(int(max_frames), 0))
    return doc.get("frames") == wanted


def run_batch(sequences: list[str | Path], out: str | Path, engine: Engine, options: RunOptions = RunOptions(),
              *, force: bool = False, progress: bool = True,
              on_status: Callable[[SequenceStatus], None] | None = None) -> BatchResult:
    """Run every sequence with ``engine`` and write the table (see the module docstring).

    ``on_status`` is called with each sequence's :class:`SequenceStatus` once it is known (skipped
    ones first, then each run as it finishes).
    """
    t0 = time.perf_counter()
    seqs = find_sequences(sequences)
    cfg = options.config()
    config = _json_form(cfg.to_dict())
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    statuses = [SequenceStatus(p.name, str(p), str(out / p.name)) for p in seqs]
    tasks, waiting = [], []
    for st in statuses:
        if not force and finished_before(Path(st.out), config, options.max_frames):
            st.status = "skipped"
            if on_status is not None:
                on_status(st)
        else:
            tasks.append(RunTask(st.name, st.sequence, st.out, options))
            waiting.append(st)
    for outcome in engine.imap(run_task, tasks, desc="omnivo batch", unit="seq", progress=progress):
        st = waiting[outcome.index]
        st.task_s = None if outcome.task_s is None else round(outcome.task_s, 3)
        st.host = outcome.host
        value = outcome.value if outcome.ok else {"error": outcome.error}
        st.error = value.get("error")
        st.status = "failed" if st.error else "done"
        st.figures = {} if st.error else value
        if on_status is not None:
            on_status(st)
    rows = _table(statuses, method=cfg.stereo)
    result = BatchResult(out=out, statuses=statuses, rows=rows, wall_s=time.perf_counter() - t0,
                         engine=engine.describe(), files={})
    _write(result, options)
    return result


def _table(statuses: list[SequenceStatus], method: str) -> list[BatchRow]:
    """The batch evaluation's rows in sequence order: evaluated runs with ground truth, failed runs."""
    def entry(st: SequenceStatus) -> EvalEntry:
        return EvalEntry(st.name, method, Path(st.sequence) / GROUNDTRUTH_FILE, Path(st.out) / TRAJECTORY_TUM)

    evaluate = [st for st in statuses if st.status != "failed" and st.has_ground_truth]
    rows = dict(zip((st.name for st in evaluate), evaluate_many([entry(st) for st in evaluate], progress=False)))
    return [rows[st.name] if st.name in rows else BatchRow(entry(st), error=f"run failed: {st.error}")
            for st in statuses if st.name in rows or st.status == "failed"]


def _write(result: BatchResult, options: RunOptions) -> None:
    out = result.out
    (out / BATCH_MD).write_text(rows_to_markdown(result.rows))
    (out / BATCH_CSV).write_text(rows_to_csv(result.rows))
    doc = {"engine": result.engine, "run_options": options.as_args(), "wall_s": round(result.wall_s, 3),
           "sequences": [asdict(st) for st in result.statuses]}
    (out / BATCH_JSON).write_text(json.dumps(doc, indent=1) + "\n")
    result.files.update(markdown=str(out / BATCH_MD), csv=str(out / BATCH_CSV), json=str(out / BATCH_JSON))
