"""Evaluate a stereo backend on pairs with ground truth: per-pair figures, summary, Markdown + JSON.

The figures are those of :mod:`omnivo.eval.stereo_metrics` (each image weighted equally), over all
GT pixels, over the low-texture pixels of the bottom image (:func:`stereo_metrics.low_texture_mask`)
and over the others (``textured``),
plus the matcher's run time per pair (wall clock of ``matcher(top, bottom, calib)``; the first call,
which builds the lookup tables, is timed too but reported separately).
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np

from omnivo.eval import stereo_metrics as sm

SUBSETS = ("all", "low_texture", "textured")
"""Pixel subsets reported: every GT pixel, the low-texture ones, and the rest."""

TABLE_COLUMNS = (
    ("MAE px", "mae", 1.0, "{:.3f}"), ("RMSE px", "rmse", 1.0, "{:.3f}"),
    ("BP-1 %", "bp1", 100.0, "{:.2f}"), ("BP-2 %", "bp2", 100.0, "{:.2f}"), ("D1 %", "d1", 100.0, "{:.2f}"),
    ("depth MAE m", "depth_mae", 1.0, "{:.3f}"), ("depth RMSE m", "depth_rmse", 1.0, "{:.3f}"),
    ("AbsRel", "depth_absrel", 1.0, "{:.4f}"), ("coverage %", "coverage", 100.0, "{:.1f}"),
    ("AUSE", "ause", 1.0, "{:.3f}"), ("S(50%)/S(0)", "sparsification_half", 1.0, "{:.3f}"),
)
"""(header, metric key, factor, format) of the Markdown table columns."""

RESULTS_JSON = "stereo_eval.json"
RESULTS_MD = "stereo_eval.md"


@dataclass
class EvalPair:
    """One stereo pair with ground truth: images (H, W, 3) uint8, calibration, GT maps (H, W)."""

    name: str
    top: np.ndarray
    bottom: np.ndarray
    calib: object
    gt_disparity: np.ndarray
    gt_depth: np.ndarray | None = None


@dataclass
class StereoEvaluation:
    """Result of :func:`evaluate_stereo`."""

    backend: str
    config: dict
    summary: dict[str, dict[str, float]]  # subset → aggregated figures
    per_pair: list[dict] = field(default_factory=list)  # name, ms, and figures per subset
    timing_ms: dict[str, float] = field(default_factory=dict)
    source: str = ""

    def to_dict(self) -> dict:
        return {"backend": self.backend, "config": self.config, "source": self.source,
                "summary": self.summary, "timing_ms": self.timing_ms, "per_pair": self.per_pair,
                "host": {"machine": platform.machine(), "python": platform.python_version()}}

    def markdown(self) -> str:
        """A Markdown table: one row per subset."""
        head = "| subset | " + " | ".join(c[0] for c in TABLE_COLUMNS) + " |"
        sep = "|---" * (len(TABLE_COLUMNS) + 1) + "|"
        rows = []
        for subset in SUBSETS:
            s = self.summary.get(subset, {})
            cells = [fmt.format(s[k] * f) if k in s and np.isfinite(s[k]) else "–"
                     for _, k, f, fmt in TABLE_COLUMNS]
            rows.append(f"| {subset} | " + " | ".join(cells) + " |")
        t = self.timing_ms
        timing = (f"{int(self.summary.get('all', {}).get('images', 0))} pairs from `{self.source}`; "
                  f"`{self.backend}` median {t.get('median', float('nan')):.1f} ms per pair "
                  f"(mean {t.get('mean', float('nan')):.1f}, first call {t.get('first', float('nan')):.1f} ms).")
        return "\n".join([head, sep, *rows, "", timing]) + "\n"


def evaluate_pair(result, pair: EvalPair) -> dict[str, dict[str, float]]:
    """Figures of one pair for every subset of :data:`SUBSETS`."""
    low = sm.low_texture_mask(pair.bottom)
    masks = {"all": None, "low_texture": low, "textured": ~low}
    return {name: sm.pair_metrics(result.disparity, result.valid, pair.gt_disparity, depth=result.depth,
                                  gt_depth=pair.gt_depth, uncertainty=result.uncertainty, subset=mask)
            for name, mask in masks.items()}


def evaluate_stereo(matcher, pairs: Iterable[EvalPair], *, backend: str = "", source: str = "",
                    progress: bool = True, total: int | None = None) -> StereoEvaluation:
    """Run ``matcher`` on every pair and gather the figures (see the module docstring)."""
    from tqdm import tqdm

    per_pair, times = [], []
    for pair in tqdm(pairs, desc=f"eval-stereo {backend}", unit="pair", total=total, disable=not progress):
        t0 = time.perf_counter()
        result = matcher(pair.top, pair.bottom, pair.calib)
        times.append(1000.0 * (time.perf_counter() - t0))
        per_pair.append({"name": pair.name, "ms": times[-1], **evaluate_pair(result, pair)})
    summary = {s: sm.aggregate([p[s] for p in per_pair]) for s in SUBSETS}
    steady = times[1:] if len(times) > 1 else times
    timing = {"median": float(np.median(steady)), "mean": float(np.mean(steady)),
              "first": times[0]} if times else {}
    config = {k: v for k, v in vars(matcher.config).items()} if hasattr(matcher, "config") else {}
    return StereoEvaluation(backend=backend, config=config, summary=summary, per_pair=per_pair,
                            timing_ms=timing, source=source)


def write_evaluation(evaluation: StereoEvaluation, out: str | Path) -> tuple[Path, Path]:
    """Write ``stereo_eval.json`` and ``stereo_eval.md`` into ``out``; returns their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    js, md = out / RESULTS_JSON, out / RESULTS_MD
    js.write_text(json.dumps(evaluation.to_dict(), indent=2, default=float) + "\n")
    md.write_text(f"# eval-stereo: `{evaluation.backend}`\n\n" + evaluation.markdown())
    return js, md
