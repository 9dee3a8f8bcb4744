"""Generate a folder of training pairs (``omnivo synth pairs``; layout in ``omnivo.io.pairs``).

Pairs are grouped by scene: pair i belongs to scene ``i // pairs_per_scene``.  A scene is drawn
from ``SeedSequence([seed, SCENE_STREAM, scene, attempt])`` and pair i's rig and cameras from
``SeedSequence([seed, PAIR_STREAM, i, attempt])``; when a rig cannot be placed the scene is
redrawn with the next attempt.  So every file depends only on (seed, index, settings), never on
the number of worker processes or the engine that ran them.

One engine task renders one scene's pairs (the indices ``[k·pairs_per_scene, (k+1)·pairs_per_scene)``)
and writes them itself, so with ``--engine ray`` on several machines the output folder must be on a
file system that they share; ``pairs.json`` is written last, here.
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.pairs import pair_name, prepare_pairs_folder, write_pair, write_pairs_index
from ..scale.engines import Engine, LocalEngine
from .layouts import LAYOUTS, make_scene
from .render import RenderConfig, render_rig
from .rig import RigConfig, sample_rig
from .scenes import seeded_rng

SCENE_STREAM = 1
PAIR_STREAM = 2
MAX_SCENE_ATTEMPTS = 20
MIN_SIZE = 8
"""Smallest ERP height and width (px)."""


@dataclass(frozen=True)
class PairsConfig:
    """Settings of ``generate_pairs``."""

    count: int
    layout: str = "mixed"
    seed: int = 0
    pairs_per_scene: int = 4
    """Rigs placed in each random scene (scene building is amortised over them)."""
    render: RenderConfig = field(default_factory=RenderConfig)
    rig: RigConfig = field(default_factory=RigConfig)


@dataclass(frozen=True)
class PairsResult:
    """What ``generate_pairs`` made: folder, pair count, wall time and pairs per second, the CPU time
    a pair took in its (single-threaded) renderer, scene kinds."""

    root: Path
    count: int
    seconds: float
    pairs_per_second: float
    steady_pairs_per_second: float
    """Rate after every worker delivered its first scene (worker start-up excluded)."""
    cpu_seconds_per_pair: float
    kinds: dict[str, int]


def check_config(cfg: PairsConfig, workers: int) -> None:
    """InputError for settings that cannot work (named)."""
    if cfg.count < 1:
        raise InputError(f"--count must be ≥ 1, got {cfg.count}")
    if cfg.layout not in LAYOUTS:
        raise InputError(f"--layout {cfg.layout!r} is not one of {', '.join(LAYOUTS)}")
    if workers < 1:
        raise InputError(f"--workers must be ≥ 1, got {workers}")
    if cfg.pairs_per_scene < 1:
        raise InputError(f"pairs_per_scene must be ≥ 1, got {cfg.pairs_per_scene}")
    check_size(cfg.render.width, cfg.render.height, cfg.render.fov_deg)


def check_size(width: int, height: int, fov_deg=None) -> None:
    """InputError for an ERP size that is too small or not 2:1 for a full sphere."""
    if height < MIN_SIZE or width < MIN_SIZE:
        raise InputError(f"--size {width}x{height}: width and height must be ≥ {MIN_SIZE}")
    if fov_deg is None and width != 2 * height:
        raise InputError(f"--size {width}x{height}: a full-sphere ERP must be twice as wide as high")


def render_scene_pairs(cfg: PairsConfig, scene_index: int) -> list[tuple[int, object]]:
    """Render the pairs of one scene → [(pair index, PairSample)] (tries new scenes if rigs fail)."""
    first = scene_index * cfg.pairs_per_scene
    indices = range(first, min(first + cfg.pairs_per_scene, cfg.count))
    for attempt in range(MAX_SCENE_ATTEMPTS):
        scene = make_scene(cfg.layout, seeded_rng(cfg.seed, SCENE_STREAM, scene_index, attempt))
        out = []
        for i in indices:
            rng = seeded_rng(cfg.seed, PAIR_STREAM, i, attempt)
            rig = sample_rig(scene, rng, cfg.rig)
            if rig is None:
                break
            meta = {"index": i, "name": pair_name(i), "seed": cfg.seed, "layout": cfg.layout,
                    "scene_kind": scene.kind, "scene_index": scene_index, "scene_attempt": attempt,
                    "sky": scene.sky.style, "baseline": rig.baseline,
                    "T_world_cam": np.round(rig.T_world_cam, 12).tolist(),
                    "width": cfg.render.width, "height": cfg.render.height, "fov_deg": cfg.render.fov_deg}
            out.append((i, render_rig(scene, rig, cfg.render, rng, meta)))
        else:
            return out
    raise RuntimeError(f"scene {scene_index}: no collision-free rig after {MAX_SCENE_ATTEMPTS} scenes")


@dataclass(frozen=True)
class _Task:
    cfg: PairsConfig
    root: str
    scene_index: int


def _write_scene(task: _Task) -> tuple[list[str], float]:
    """Worker: render and write one scene's pairs → (their scene kinds, CPU seconds used)."""
    cpu = time.process_time()
    kinds = []
    for i, sample in render_scene_pairs(task.cfg, task.scene_index):
        write_pair(task.root, i, sample)
        kinds.append(sample.meta["scene_kind"])
    return kinds, time.process_time() - cpu


def _steady_rate(arrivals: list[tuple[float, int]], workers: int) -> float | None:
    """Pairs per second after every worker delivered its first scene (start-up excluded), or None
    when there are too few scenes to tell."""
    if len(arrivals) <= workers:
        return None
    t_start = arrivals[workers - 1][0]
    span = arrivals[-1][0] - t_start
    return sum(n for _, n in arrivals[workers:]) / span if span > 0 else None


def generate_pairs(root: str | Path, cfg: PairsConfig, workers: int = 1, overwrite: bool = False,
                   engine: Engine | None = None) -> PairsResult:
    """Render ``cfg.count`` pairs into ``root`` → ``PairsResult``: one task per scene, run by ``engine``
    (``omnivo.scale.engines``; default: a local pool of ``workers`` processes)."""
    check_config(cfg, workers)
    root = prepare_pairs_folder(root, overwrite)
    own_engine = engine is None
    engine = LocalEngine(workers) if own_engine else engine
    if engine.parallel:
        cfg = dataclasses.replace(cfg, render=dataclasses.replace(cfg.render, nthreads=1))
    n_scenes = -(-cfg.count // cfg.pairs_per_scene)
    tasks = [_Task(cfg, str(root.resolve()), s) for s in range(n_scenes)]
    t0 = time.perf_counter()
    kinds: Counter = Counter()
    cpu, arrivals = 0.0, []
    try:
        for scene_kinds, scene_cpu in engine.map(_write_scene, tasks, desc="synth pairs", ordered=False,
                                                 total=cfg.count, weight=lambda r: len(r[0])):
            arrivals.append((time.perf_counter(), len(scene_kinds)))
            kinds.update(scene_kinds)
            cpu += scene_cpu
    finally:
        if own_engine:
            engine.close()
    seconds = time.perf_counter() - t0
    steady = _steady_rate(arrivals, engine.slots) or cfg.count / seconds
    settings = dataclasses.asdict(dataclasses.replace(cfg, render=dataclasses.replace(cfg.render, nthreads=0)))
    write_pairs_index(root, cfg.count, cfg.render.width, cfg.render.height, cfg.render.fov_deg,
                      {"tool": "omnivo synth pairs", "settings": settings})
    return PairsResult(root=root, count=cfg.count, seconds=seconds, pairs_per_second=cfg.count / seconds,
                       steady_pairs_per_second=steady, cpu_seconds_per_pair=cpu / cfg.count,
                       kinds=dict(sorted(kinds.items())))
