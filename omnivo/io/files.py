"""Crash-safe file writing: a whole file replaced atomically, an append-only log cut back.

``write_text_atomic(path, text)`` writes ``path.tmp`` and renames it over ``path`` (``os.replace``):
a reader, or a run killed half-way, sees the old file or the new one, never a part of the new one.
``truncate(path, size)`` cuts an append-only file back to ``size`` bytes (what a resumed run does
to the lines written after its last saved state); :func:`read_cut_log` does that to a JSON-lines log
and reads back what is left.
A whole folder is written the same way: :func:`fresh_staging` makes ``.<name>.partial`` beside the
target, :func:`move_into_place` renames it to the target at the end (replacing an old one only
then), :func:`discard_staging` removes it after an error: an interrupted writer never leaves a
folder that looks complete.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any, Callable

from omnivo.errors import InputError

TMP_SUFFIX = ".tmp"
"""Suffix of the temporary file beside the target (same folder: the rename stays on one disk)."""


def temporary_path(path: str | Path) -> Path:
    """The temporary file that :func:`write_text_atomic` writes before the rename."""
    path = Path(path)
    return path.with_name(path.name + TMP_SUFFIX)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path``, replacing any old file in one rename."""
    tmp = temporary_path(path)
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path``, replacing any old file in one rename."""
    tmp = temporary_path(path)
    tmp.write_bytes(data)
    os.replace(tmp, path)


STAGING_SUFFIX = ".partial"
"""A folder is written as ``.<name>.partial`` beside its target and renamed when complete."""


def staging_path(target: str | Path) -> Path:
    """The hidden staging folder beside ``target``: ``.<name>.partial``."""
    target = Path(target)
    return target.parent / f".{target.name}{STAGING_SUFFIX}"


def fresh_staging(target: str | Path) -> Path:
    """Create an empty staging folder for ``target`` (an old one, left by a killed writer, is
    removed first) → its path."""
    staging = staging_path(target)
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    return staging


def move_into_place(staging: str | Path, target: str | Path) -> None:
    """Rename the complete ``staging`` folder to ``target``, removing an existing ``target`` first."""
    target = Path(target)
    if target.exists():
        shutil.rmtree(target)
    os.replace(staging, target)


def discard_staging(staging: str | Path) -> None:
    """Remove a staging folder (after an error: nothing reaches the target)."""
    shutil.rmtree(staging, ignore_errors=True)


def truncate(path: str | Path, size: int) -> None:
    """Cut ``path`` back to its first ``size`` bytes (a missing file is created empty)."""
    with open(path, "ab") as f:
        f.truncate(int(size))


LOG_RECORD_ERRORS = (ValueError, KeyError, TypeError, AttributeError)
"""What a record parser raises on a line that is not one of its records."""


def read_cut_log(path: str | Path, size: int, parse: Callable[[Any], Any], log: str, record: str) -> list:
    """The records of the first ``size`` bytes of the JSON-lines log ``path``, the file cut there
    (:func:`truncate`): ``parse(json.loads(line))`` of each line.  InputError naming the file when it
    is missing or shorter than ``size`` ("the {log} log is missing …"), or naming the line when it is
    not a {record}."""
    path = Path(path)
    if not path.is_file() or path.stat().st_size < size:
        raise InputError(f"{path}: the {log} log is missing or shorter than the saved state ({size} bytes)")
    truncate(path, size)
    records = []
    with open(path, encoding="utf-8") as f:
        for number, line in enumerate(f, start=1):
            try:
                records.append(parse(json.loads(line)))
            except LOG_RECORD_ERRORS as exc:
                raise InputError(f"{path}: line {number}: not a {record} ({exc})") from None
    return records
