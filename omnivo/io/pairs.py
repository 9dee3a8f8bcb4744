"""Training-pair folders: top-bottom ERP pairs with ground truth (written by ``omnivo synth pairs``).

```
<pairs>/
  pairs.json              # format, version, count, width, height, fov_deg, generator settings
  top/000000.png          # 8-bit RGB ERP of the top camera
  bottom/000000.png       # 8-bit RGB ERP of the bottom (reference) camera
  depth/000000.npy        # float32 (H, W) radial depth of the bottom camera, m, 0 = invalid (sky)
  disparity/000000.npy    # float32 (H, W) bottom-referenced disparity, px, 0 = invalid
  mask/000000.png         # uint8 (H, W): bit 0 = valid depth, bit 1 = also visible from the top camera
  normals/000000.npy      # float16 (H, W, 3) unit normals, bottom camera frame, towards it; 0 = invalid
  normals_ha/000000.npy   # float16 (H, W, 3) heading-aligned normals (CONVENTIONS.md); 0 = invalid
  meta/000000.json        # baseline, T_world_cam, seed, layout, scene kind, … of this pair
```

Each pair has its own baseline (in meta/), so a pairs folder is not a sequence.  Geometry
follows ``shared/CONVENTIONS.md``.  Files and folders the reader does not know are ignored.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np

from omnivo.errors import InputError, SequenceError
from omnivo.io.images import read_rgb

PAIRS_FILE = "pairs.json"
FORMAT_NAME = "omnivo-pairs"
FORMAT_VERSION = 1
MASK_VALID = 1
"""mask bit: the bottom pixel has ground-truth depth."""
MASK_VISIBLE = 2
"""mask bit: its 3D point is also visible from the top camera (not occluded)."""
NAME_DIGITS = 6
IMAGE_FIELDS = ("top", "bottom")
ARRAY_FIELDS = ("depth", "disparity", "normals", "normals_ha")
FIELDS = IMAGE_FIELDS + ARRAY_FIELDS + ("mask", "meta")
"""Per-pair folders, each with one file per pair."""
NORMALS_DTYPE = np.float16
JSON_INDENT = 1
PNG_COMPRESSION = 1
"""zlib level of pair PNGs: noisy renders compress no better at higher levels, only slower."""


@dataclass
class PairSample:
    """One training pair (all maps on the bottom camera's grid, (H, W) or (H, W, 3)).

    top, bottom: uint8 RGB; depth: float32 m (0 = invalid); disparity: float32 px (0 = invalid);
    valid, visible: bool; normals, normals_ha: float32 unit vectors (0 = invalid); meta: dict.
    Fields not read are None.
    """

    top: np.ndarray | None = None
    bottom: np.ndarray | None = None
    depth: np.ndarray | None = None
    disparity: np.ndarray | None = None
    valid: np.ndarray | None = None
    visible: np.ndarray | None = None
    normals: np.ndarray | None = None
    normals_ha: np.ndarray | None = None
    meta: dict = field(default_factory=dict)


def pair_name(index: int) -> str:
    return f"{index:0{NAME_DIGITS}d}"


def _dump_json(path: Path, data: dict) -> None:
    path.write_text(json.dumps(data, indent=JSON_INDENT, sort_keys=True) + "\n", encoding="utf-8")


def _write_png(path: Path, img: np.ndarray) -> None:
    """PNG with PNG_COMPRESSION (RGB (H, W, 3) or grey (H, W) uint8); bytes depend only on the pixels."""
    import cv2

    data = cv2.cvtColor(img, cv2.COLOR_RGB2BGR) if img.ndim == 3 else img
    ok, buf = cv2.imencode(".png", data, [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION])
    if not ok:
        raise InputError(f"{path}: PNG encoding failed")
    path.write_bytes(buf.tobytes())


def prepare_pairs_folder(root: str | Path, overwrite: bool = False) -> Path:
    """Create an empty pairs folder (with its sub-folders).

    An existing non-empty folder is refused (InputError) unless ``overwrite`` and it is a pairs
    folder (holds pairs.json); then it is replaced.
    """
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise InputError(f"{root}: output exists and is not a folder")
    if root.is_dir() and any(root.iterdir()):
        if not overwrite:
            raise InputError(f"{root}: output folder is not empty (use --overwrite to replace it)")
        if not (root / PAIRS_FILE).is_file():
            raise InputError(f"{root}: refusing to overwrite a folder that is not a pairs folder (no {PAIRS_FILE})")
        shutil.rmtree(root)
    for sub in FIELDS:
        (root / sub).mkdir(parents=True, exist_ok=True)
    return root


def write_pair(root: str | Path, index: int, sample: PairSample) -> str:
    """Write one pair's files under ``root`` (made by ``prepare_pairs_folder``) → its name."""
    root, name = Path(root), pair_name(index)
    for f in IMAGE_FIELDS:
        _write_png(root / f / f"{name}.png", getattr(sample, f))
    np.save(root / "depth" / f"{name}.npy", np.asarray(sample.depth, dtype=np.float32), allow_pickle=False)
    np.save(root / "disparity" / f"{name}.npy", np.asarray(sample.disparity, dtype=np.float32), allow_pickle=False)
    for f in ("normals", "normals_ha"):
        np.save(root / f / f"{name}.npy", np.asarray(getattr(sample, f)).astype(NORMALS_DTYPE), allow_pickle=False)
    mask = sample.valid.astype(np.uint8) * MASK_VALID | (sample.visible & sample.valid).astype(np.uint8) * MASK_VISIBLE
    _write_png(root / "mask" / f"{name}.png", mask)
    _dump_json(root / "meta" / f"{name}.json", sample.meta)
    return name


def write_pairs_index(root: str | Path, count: int, width: int, height: int, fov_deg, generator: dict) -> None:
    """Write pairs.json (call after the pairs are written)."""
    _dump_json(Path(root) / PAIRS_FILE, {
        "format": FORMAT_NAME, "version": FORMAT_VERSION, "count": int(count), "width": int(width),
        "height": int(height), "fov_deg": None if fov_deg is None else [float(x) for x in fov_deg],
        "generator": generator,
    })


def _read_mask(path: Path) -> np.ndarray:
    import cv2

    mask = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if mask is None or mask.ndim != 2:
        raise SequenceError(f"{path}: cannot read the mask (one-channel 8-bit PNG expected)")
    return mask


def _load_npy(path: Path) -> np.ndarray:
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise SequenceError(f"{path}: cannot read array ({e})") from e


class PairsFolder:
    """A pairs folder opened for reading: ``info`` (pairs.json), ``names``, ``len``, ``read(i)``."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        index = self.root / PAIRS_FILE
        if not index.is_file():
            raise SequenceError(f"{self.root}: not a pairs folder ({PAIRS_FILE} is missing)")
        try:
            self.info = json.loads(index.read_text(encoding="utf-8"))
        except (OSError, ValueError) as e:
            raise SequenceError(f"{index}: cannot read ({e})") from e
        if self.info.get("format") != FORMAT_NAME or self.info.get("version") != FORMAT_VERSION:
            raise SequenceError(f"{index}: not an {FORMAT_NAME} v{FORMAT_VERSION} index")
        folder = self.root / "bottom"
        self.names = sorted(p.stem for p in folder.glob("*.png")) if folder.is_dir() else []
        if len(self.names) != self.info.get("count"):
            raise SequenceError(f"{self.root}: {PAIRS_FILE} says {self.info.get('count')} pairs, "
                                f"bottom/ holds {len(self.names)}")
        self.fov_deg = self.info.get("fov_deg")

    def __len__(self) -> int:
        return len(self.names)

    def read(self, i: int, fields: Iterable[str] | None = None) -> PairSample:
        """Load pair ``i``; ``fields`` limits what is read (names of ``FIELDS``; default all)."""
        wanted = set(FIELDS if fields is None else fields)
        unknown = wanted - set(FIELDS)
        if unknown:
            raise InputError(f"unknown pair field(s) {sorted(unknown)}; expected some of {list(FIELDS)}")
        name = self.names[i]
        out = PairSample()
        for f in IMAGE_FIELDS:
            if f in wanted:
                setattr(out, f, read_rgb(self.root / f / f"{name}.png"))
        for f in ARRAY_FIELDS:
            if f in wanted:
                setattr(out, f, _load_npy(self.root / f / f"{name}.npy").astype(np.float32))
        if "mask" in wanted:
            mask = _read_mask(self.root / "mask" / f"{name}.png")
            out.valid, out.visible = (mask & MASK_VALID) > 0, (mask & MASK_VISIBLE) > 0
        if "meta" in wanted:
            path = self.root / "meta" / f"{name}.json"
            try:
                out.meta = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as e:
                raise SequenceError(f"{path}: cannot read ({e})") from e
        return out

    def __getitem__(self, i: int) -> PairSample:
        return self.read(i)


def open_pairs(root: str | Path) -> PairsFolder:
    """Open a pairs folder (SequenceError when pairs.json is missing or disagrees with the files)."""
    return PairsFolder(root)
