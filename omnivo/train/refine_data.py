"""Training data of the ``refine`` stage: a rolling pool of rendered pairs with their sgbm results.

Rendering a pair (≈ 0.35 CPU s at 512×256) and matching it with sgbm cost far more than a training
step of the small refinement net, so a producer (:func:`produce_pool`, ``tools/refine_pool.py``) keeps
rendering fresh seeded pairs (``omnivo synth pairs``' generator: scene ``k`` from
``SeedSequence([seed, SCENE_STREAM, k, attempt])``) and writes each with its sgbm result into a pool
folder, deleting the oldest beyond ``keep``; the training dataset (:class:`RefinePool`) re-lists the
pool at every epoch, so every epoch sees the pairs rendered since.  A share of the scenes
(``strong_exposure_share``) is rendered with the stronger per-camera gain and white-balance
mismatch of :data:`STRONG_EFFECTS` (non-ideal exposures of real rigs).

One pool file ``<seed>_<index>.npz`` holds: ``top``, ``bottom`` (H, W, 3) uint8; ``gt_disparity``
(H, W) float32 px (0 = no GT); ``disparity`` (H, W) float32 sgbm px; ``valid`` (H, W) bool sgbm;
``sigma`` (H, W) float16 sgbm σ px (+inf invalid); ``evidence`` (E, H, W) float16 sgbm evidence maps;
``theta`` (H,) float32 row polar angles; ``baseline`` () float64; ``full_sphere`` () bool; with
``--normals`` (the normal-prior ablation) also ``normals`` (3, H, W) float16: the heading-aligned
normals the bundled normal network predicts for the bottom image.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np
import torch
from torch.utils.data import Dataset

from omnivo.errors import InputError
from omnivo.geometry.erp import is_full_sphere, polar_angle_rows
from omnivo.nets.runtime import UINT8_MAX
from omnivo.synth.pairs import PairsConfig, render_scene_pairs
from omnivo.synth.render import CameraEffects, RenderConfig
from omnivo.synth.scenes import seeded_rng

POOL_GLOB = "*.npz"
EXPOSURE_STREAM = 19
"""Seed stream choosing which scenes get the strong exposure mismatch."""
STRONG_EFFECTS = CameraEffects(gain_spread=0.4, white_balance_spread=0.1)
"""Camera effects of the non-ideal-exposure scenes (defaults: 0.12 and 0.04)."""
INDEX_DIGITS = 7


@dataclass(frozen=True)
class PoolConfig:
    """Settings of the pool producer."""

    seed: int = 1000
    width: int = 512
    height: int = 256
    layout: str = "mixed"
    pairs_per_scene: int = 4
    strong_exposure_share: float = 0.3
    """Share of scenes rendered with :data:`STRONG_EFFECTS`."""
    keep: int = 800
    """Pairs kept in the pool (the oldest are deleted beyond this; 0 = keep all)."""


def pool_record(matcher, top: np.ndarray, bottom: np.ndarray, gt_disparity: np.ndarray, calib,
                normal_model=None) -> dict:
    """The pool arrays of one pair (module docstring): sgbm run on (top, bottom) with ``calib``;
    ``normal_model`` (a :class:`~omnivo.nets.normal.model.NormalEstimator`): also its normal prior."""
    from omnivo.stereo.base import check_pair

    rig = check_pair(top, bottom, calib)
    result, features = matcher.match_with_features(top, bottom, rig, matcher.tables(rig))
    rec = dict(top=top, bottom=bottom, gt_disparity=gt_disparity.astype(np.float32),
               disparity=result.disparity, valid=result.valid, sigma=result.uncertainty.astype(np.float16),
               evidence=np.stack(features).astype(np.float16),
               theta=polar_angle_rows(rig.height, rig.fov_deg).astype(np.float32),
               baseline=np.float64(rig.baseline), full_sphere=np.bool_(is_full_sphere(rig.fov_deg)))
    if normal_model is not None:
        from omnivo.nets.refine.inference import normal_prior_maps

        rec["normals"] = normal_prior_maps(normal_model, bottom, rig.fov_deg).astype(np.float16)
    return rec


def _normal_model(normals: bool):
    """The bundled normal network for the pool's normal prior (None when not asked for)."""
    if not normals:
        return None
    from omnivo.nets.normal.inference import load_normal_estimator

    return load_normal_estimator(None, "cpu")


def write_record(path: Path, record: dict) -> None:
    """Write a pool file atomically (readers never see a partial file)."""
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez(tmp, **record)
    tmp.replace(path)


def pool_files(pool: str | Path) -> list[Path]:
    """The complete pool files, oldest (lowest index) first."""
    return sorted(p for p in Path(pool).glob(POOL_GLOB) if not p.name.endswith(".tmp.npz"))


def _pairs_config(cfg: PoolConfig, scene: int, count: int) -> PairsConfig:
    strong = seeded_rng(cfg.seed, EXPOSURE_STREAM, scene).random() < cfg.strong_exposure_share
    render = RenderConfig(width=cfg.width, height=cfg.height, nthreads=1,
                          effects=STRONG_EFFECTS if strong else CameraEffects())
    return PairsConfig(count=count, layout=cfg.layout, seed=cfg.seed, pairs_per_scene=cfg.pairs_per_scene,
                       render=render)


def produce_pool(pool: str | Path, cfg: PoolConfig, scenes: int | None = None, start_scene: int | None = None,
                 progress: bool = True, normals: bool = False) -> int:
    """Render scenes from ``start_scene`` (default: after the newest file in the pool) on, for ``scenes``
    scenes (None = until interrupted), writing every pair with its sgbm result (``normals``: and the
    normal prior) → pairs written."""
    from tqdm import tqdm

    from omnivo.io.calib import Calib
    from omnivo.stereo import load

    pool = Path(pool)
    pool.mkdir(parents=True, exist_ok=True)
    matcher = load("sgbm")
    normal_model = _normal_model(normals)
    files = pool_files(pool)
    if start_scene is None:
        start_scene = (int(files[-1].stem.split("_")[1]) // cfg.pairs_per_scene + 1) if files else 0
    written = 0
    bar = tqdm(desc="refine pool", unit="pair", disable=not progress)
    scene = start_scene
    while scenes is None or scene < start_scene + scenes:
        pcfg = _pairs_config(cfg, scene, (scene + 1) * cfg.pairs_per_scene)
        for i, s in render_scene_pairs(pcfg, scene):
            calib = Calib(baseline=float(s.meta["baseline"]), fov_deg=None)
            rec = pool_record(matcher, s.top, s.bottom, np.where(s.valid, s.disparity, 0.0), calib, normal_model)
            write_record(pool / f"{cfg.seed}_{i:0{INDEX_DIGITS}d}.npz", rec)
            written += 1
            bar.update(1)
        files = pool_files(pool)
        for old in files[:max(0, len(files) - cfg.keep)] if cfg.keep else []:
            old.unlink(missing_ok=True)
        scene += 1
    bar.close()
    return written


def pool_from_pairs(pairs_dir: str | Path, out: str | Path, max_pairs: int | None = None,
                    progress: bool = True, normals: bool = False) -> int:
    """Write the pool files of an existing pairs folder (held-out evaluation data; ``normals``: with the
    normal prior) → pairs written."""
    from tqdm import tqdm

    from omnivo.io.calib import Calib
    from omnivo.io.pairs import open_pairs
    from omnivo.stereo import load

    folder = open_pairs(pairs_dir)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    matcher = load("sgbm")
    normal_model = _normal_model(normals)
    n = len(folder) if max_pairs is None else min(max_pairs, len(folder))
    fov = None if folder.fov_deg is None else tuple(folder.fov_deg)
    for i in tqdm(range(n), desc="refine pool (held-out)", disable=not progress):
        s = folder.read(i, ("top", "bottom", "disparity", "mask", "meta"))
        calib = Calib(baseline=float(s.meta["baseline"]), fov_deg=fov)
        rec = pool_record(matcher, s.top, s.bottom, np.where(s.valid, s.disparity, 0.0), calib, normal_model)
        write_record(out / f"heldout_{i:0{INDEX_DIGITS}d}.npz", rec)
    return n


def load_record(path: Path) -> dict[str, np.ndarray]:
    """A pool file's arrays (InputError naming the file when unreadable)."""
    try:
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as e:
        raise InputError(f"{path}: unreadable refine pool file ({e})") from None


def record_tensors(rec: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    """Pool arrays → the sample tensors of the stage (images (3, H, W) in [0, 1], maps (1, H, W),
    ``theta`` (1, H, 1); ``normals`` (3, H, W) when the record has them)."""
    img = lambda a: torch.from_numpy(np.ascontiguousarray(a)).permute(2, 0, 1).float() / UINT8_MAX  # noqa: E731
    m = lambda a, t=torch.float32: torch.from_numpy(np.ascontiguousarray(a)).to(t)[None]  # noqa: E731
    sigma = rec["sigma"].astype(np.float32)
    out = {"top": img(rec["top"]), "bottom": img(rec["bottom"]), "gt_disparity": m(rec["gt_disparity"]),
            "disparity": m(rec["disparity"]), "valid": m(rec["valid"], torch.bool),
            "sigma": m(np.where(np.isfinite(sigma), sigma, 0.0)),
            "evidence": torch.from_numpy(rec["evidence"].astype(np.float32)),
            "theta": torch.from_numpy(rec["theta"]).view(1, -1, 1)}
    if "normals" in rec:
        out["normals"] = torch.from_numpy(np.ascontiguousarray(rec["normals"]).astype(np.float32))
    return out


def augment_record(rec: dict[str, np.ndarray], rng: np.random.Generator, crop_width: int | None) -> dict:
    """Random longitude roll and mirror (exact for a 360° pair: epipolar lines are columns) and a
    full-height column crop of ``crop_width`` (None = whole width).

    The heading-aligned normals are unchanged by a roll (that is what heading-aligned means) and
    mirrored with their x component negated (λ → −λ mirrors the heading (sin λ, 0, cos λ) in x); the
    network's own prediction on a mirrored image would be only about that."""
    out = dict(rec)
    w = rec["bottom"].shape[1]
    maps = ("top", "bottom", "gt_disparity", "disparity", "valid", "sigma")
    stacks = tuple(k for k in ("evidence", "normals") if k in rec)  # (C, H, W)
    if bool(rec["full_sphere"]):
        shift = int(rng.integers(w))
        flip = bool(rng.random() < 0.5)
        for k in maps:
            a = np.roll(rec[k], shift, axis=1)
            out[k] = a[:, ::-1] if flip else a
        for k in stacks:
            e = np.roll(rec[k], shift, axis=2)
            out[k] = e[:, :, ::-1] if flip else e
        if flip and "normals" in rec:
            out["normals"] = out["normals"] * np.array([-1, 1, 1], out["normals"].dtype)[:, None, None]
    if crop_width is not None and crop_width < w:
        left = int(rng.integers(w - crop_width + 1))
        for k in maps:
            out[k] = out[k][:, left:left + crop_width]
        for k in stacks:
            out[k] = out[k][:, :, left:left + crop_width]
    return out


class RefinePool(Dataset):
    """``samples`` random augmented crops per epoch from the pool files present at the epoch's start.

    Draws come from ``numpy.random.default_rng((seed, epoch, index))``; which files exist depends on
    the producer's progress, so a run is reproducible only over a fixed pool."""

    def __init__(self, pool: str | Path, samples: int, crop_width: int | None, seed: int = 0):
        self.pool, self.samples, self.crop_width, self.seed = Path(pool), samples, crop_width, seed
        self.epoch = 0
        self.files = self._list()

    def _list(self) -> list[Path]:
        files = pool_files(self.pool)
        if not files:
            raise InputError(f"{self.pool}: the refine pool holds no pair yet (run tools/refine_pool.py)")
        return files

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch
        self.files = self._list()

    def __len__(self) -> int:
        return self.samples

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        rng = np.random.default_rng((self.seed, self.epoch, index))
        for _ in range(len(self.files)):
            path = self.files[int(rng.integers(len(self.files)))]
            if path.exists():  # the producer may have rotated it out since the listing
                return record_tensors(augment_record(load_record(path), rng, self.crop_width))
        raise InputError(f"{self.pool}: every listed pool file has been deleted; list again")


class HeldOut(Dataset):
    """Whole pool records (no augmentation) of held-out folders, in order."""

    def __init__(self, folders: Iterable[str | Path], max_pairs: int | None = None):
        self.files = [f for d in folders for f in pool_files(d)][:max_pairs]
        if not self.files:
            raise InputError(f"held-out refine pools {list(folders)} hold no pair")

    def __len__(self) -> int:
        return len(self.files)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        return record_tensors(load_record(self.files[index]))


def iter_records(folder: str | Path) -> Iterator[dict[str, np.ndarray]]:
    """The records of a pool folder, in order."""
    for f in pool_files(folder):
        yield load_record(f)

