"""Pair-generation benchmark (``omnivo synth bench``): pairs per second, written to a JSON file."""

from __future__ import annotations

import json
import os
import platform
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

from .pairs import PairsConfig, generate_pairs
from .render import RenderConfig

DEFAULT_RESULTS = Path("results") / "synth_bench.json"


@dataclass(frozen=True)
class BenchResult:
    """Measured rate and the conditions it was measured under."""

    pairs: int
    workers: int
    width: int
    height: int
    layout: str
    seconds: float
    pairs_per_second: float
    """Measured: pairs / wall time of the whole run (worker start-up included)."""
    steady_pairs_per_second: float
    """Measured: the rate once every worker delivered its first scene (start-up excluded)."""
    cpu_seconds_per_pair: float
    """CPU time one pair took in a worker (scene share, rendering, writing)."""
    idle_pairs_per_second: float
    """workers / cpu_seconds_per_pair: the rate on that many otherwise idle cores."""
    cpu_count: int
    load_average_before: tuple[float, float, float]
    load_average_after: tuple[float, float, float]
    python: str


def run_benchmark(count: int = 24, workers: int = 2, width: int = 512, height: int = 256, layout: str = "mixed",
                  seed: int = 0, results: str | Path | None = DEFAULT_RESULTS) -> BenchResult:
    """Generate ``count`` pairs into a temporary folder and time it; write ``results`` (JSON) if given."""
    before = os.getloadavg()
    cfg = PairsConfig(count=count, layout=layout, seed=seed, render=RenderConfig(width=width, height=height))
    with tempfile.TemporaryDirectory(prefix="omnivo-synth-bench-") as tmp:
        res = generate_pairs(Path(tmp) / "pairs", cfg, workers=workers)
    out = BenchResult(pairs=count, workers=workers, width=width, height=height, layout=layout,
                      seconds=round(res.seconds, 3), pairs_per_second=round(res.pairs_per_second, 3),
                      steady_pairs_per_second=round(res.steady_pairs_per_second, 3),
                      cpu_seconds_per_pair=round(res.cpu_seconds_per_pair, 4),
                      idle_pairs_per_second=round(workers / res.cpu_seconds_per_pair, 3),
                      cpu_count=os.cpu_count() or 1, load_average_before=before, load_average_after=os.getloadavg(),
                      python=platform.python_version())
    if results is not None:
        path = Path(results)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(asdict(out), indent=1) + "\n", encoding="utf-8")
    return out
