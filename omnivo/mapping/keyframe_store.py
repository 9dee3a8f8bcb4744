"""Keyframe arrays by key, kept in memory or spilled to a folder (what bounds a long run's memory).

``store[key] = (depth, rgb)`` keeps the arrays; ``store[key]`` gives them back; ``keys()`` in the
order they came.  With a folder, each keyframe is one uncompressed ``.npz`` there (written to a
temporary file and renamed, so a killed run leaves whole files only) and nothing but its key stays
in memory: an hour of keyframes costs disk, not RAM.  Opening a store on an existing folder takes
its files back (a resumed run), the keys after ``keep_up_to`` dropped (written after the state the
run resumes from).
"""

from __future__ import annotations

import io
import shutil
from pathlib import Path

import numpy as np

from omnivo.io.files import write_bytes_atomic

SUFFIX = ".npz"
KEY_DIGITS = 8
"""Zero-padded key in the file name (the names sort like the keys)."""


class KeyframeStore:
    """Arrays of keyframes by integer key; see the module docstring.

    folder: where to spill (None = in memory); keep_up_to: with an existing folder, the last key
    taken back (None = all).
    """

    def __init__(self, folder: str | Path | None = None, keep_up_to: int | None = None):
        self.folder = None if folder is None else Path(folder)
        self._memory: dict[int, tuple[np.ndarray, ...]] = {}
        self._keys: list[int] = []
        if self.folder is not None:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._keys = self._existing(keep_up_to)

    def _existing(self, keep_up_to: int | None) -> list[int]:
        """Keys of the whole files in the folder; half-written and later ones are deleted."""
        keys = []
        for path in sorted(self.folder.iterdir()):
            if path.suffix == SUFFIX and path.stem.isdigit() and (keep_up_to is None or int(path.stem) <= keep_up_to):
                keys.append(int(path.stem))
            elif path.is_file():
                path.unlink()
        return keys

    def _path(self, key: int) -> Path:
        return self.folder / f"{int(key):0{KEY_DIGITS}d}{SUFFIX}"

    def __len__(self) -> int:
        return len(self._keys)

    def __contains__(self, key: int) -> bool:
        return self._path(key).is_file() if self.folder is not None else key in self._memory

    def keys(self) -> list[int]:
        return list(self._keys)

    def __setitem__(self, key: int, arrays: tuple[np.ndarray, ...]) -> None:
        if key not in self:
            self._keys.append(int(key))
        if self.folder is None:
            self._memory[int(key)] = tuple(arrays)
            return
        buffer = io.BytesIO()
        np.savez(buffer, *arrays)
        write_bytes_atomic(self._path(key), buffer.getvalue())

    def __getitem__(self, key: int) -> tuple[np.ndarray, ...]:
        if self.folder is None:
            return self._memory[key]
        with np.load(self._path(key), allow_pickle=False) as data:
            return tuple(data[f"arr_{i}"] for i in range(len(data.files)))

    def discard(self, key: int) -> None:
        """Forget one keyframe (and delete its file); a missing key is ignored."""
        if key in self._keys:
            self._keys.remove(key)
        self._memory.pop(key, None)
        if self.folder is not None:
            self._path(key).unlink(missing_ok=True)

    def items(self):
        """(key, arrays) of every keyframe, loaded one at a time."""
        for key in self._keys:
            yield key, self[key]

    def delete(self) -> None:
        """Forget every keyframe (and remove the folder)."""
        self._memory.clear()
        self._keys.clear()
        if self.folder is not None:
            shutil.rmtree(self.folder, ignore_errors=True)
