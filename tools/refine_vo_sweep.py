"""Odometry with ``refine``'s disparity and σ variants, from cached stereo (issue 19 diagnosis).

    python tools/refine_vo_sweep.py SEQ [SEQ ...] [--cache DIR] [--work DIR] [--variants NAME ...]
                                    [--out results/refine_vo_sweep.json]

The stereo of every frame is computed once per sequence with ``sgbm`` and ``refine`` (the bundled
checkpoint, the network's result everywhere: ``keep_sgbm_px=0``;
:func:`omnivo.stereo.rig_stereo.frame_stereo` as ``omnivo run`` calls it) and cached in
``--cache``; then ``omnivo.vo.run.run_sequence`` (what ``omnivo run SEQ --no-map`` does) tracks the
sequence once per variant through the frame backend ``cached`` below, which reads the cache:

    sgbm              sgbm's disparity and σ (must reproduce ``omnivo run SEQ --no-map``)
    refine            refine's disparity and σ (``omnivo run SEQ --no-map --stereo refine``)
    refine+sgbm_sigma refine's disparity, sgbm's σ (refine's where sgbm has none)
    refine_sigmaxS    refine's disparity, its σ times S (the names in VARIANTS)
    refine_keepN      sgbm's disparity and σ where refine moved it by less than N/10 px, refine's elsewhere
    refine_keepN_sigmaxS  both, the σ map (kept pixels too) times S
    refine_keep3_disparity  sgbm's disparity (not its σ) where refine moved it by less than 0.3 px

RTE / RRE / ATE as ``tools/vo_figures.py`` reports them. Prints a line per run, writes the JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from omnivo.stereo import StereoMatcher, StereoResult, register  # noqa: E402

DEFAULT_OUT = Path("results/refine_vo_sweep.json")
VARIANTS = {
    "sgbm": {"source": "sgbm"},
    "refine": {"source": "refine"},
    "refine+sgbm_sigma": {"source": "refine", "sigma_from": "sgbm"},
    "refine_sigmax1.41": {"source": "refine", "sigma_scale": 1.41},
    "refine_sigmax2": {"source": "refine", "sigma_scale": 2.0},
    "refine_sigmax0.71": {"source": "refine", "sigma_scale": 0.71},
    "refine_keep1.5": {"source": "refine", "keep_sgbm_px": 0.15},
    "refine_keep3": {"source": "refine", "keep_sgbm_px": 0.3},
    "refine_keep5": {"source": "refine", "keep_sgbm_px": 0.5},
    "refine_keep10": {"source": "refine", "keep_sgbm_px": 1.0},
    "refine_keep3_disparity": {"source": "refine", "keep_sgbm_px": 0.3, "keep_sigma": False},
    "refine_keep3_sigmax1.41": {"source": "refine", "keep_sgbm_px": 0.3, "sigma_scale": 1.41},
    "refine_keep3_sigmax2": {"source": "refine", "keep_sgbm_px": 0.3, "sigma_scale": 2.0},
}


@dataclass
class CachedConfig:
    cache: str = ""
    """Folder of the sequence's cached stereo (<frame name>.npz)."""
    source: str = "refine"
    """Disparity from ``sgbm`` or ``refine``."""
    sigma_from: str = "own"
    """σ of the source (``own``) or of ``sgbm``."""
    sigma_scale: float = 1.0
    """σ multiplied by this."""
    keep_sgbm_px: float = 0.0
    """Where refine moved sgbm's disparity by less than this (px), keep sgbm's disparity and σ."""
    keep_sigma: bool = True
    """Keep sgbm's σ there too (False: only its disparity)."""


@register("cached")
class CachedStereo(StereoMatcher):
    """A frame backend replaying cached sgbm / refine results with a variant applied (module docstring)."""

    Config = CachedConfig

    def __call__(self, top, bottom, calib):
        raise RuntimeError("the cached backend reads frames (from_frame)")

    def from_frame(self, frame, rig) -> StereoResult:
        c = self.config
        z = np.load(Path(c.cache) / f"{frame.name}.npz")
        d, sigma = z[f"{c.source}_disparity"], z[f"{c.source}_sigma"].astype(np.float32)
        valid = z[f"{c.source}_valid"]
        if c.sigma_from == "sgbm":
            sigma = np.where(np.isfinite(z["sgbm_sigma"]), z["sgbm_sigma"].astype(np.float32), sigma)
        if c.keep_sgbm_px > 0:
            keep = z["sgbm_valid"] & (np.abs(z["refine_disparity"] - z["sgbm_disparity"]) < c.keep_sgbm_px)
            d = np.where(keep, z["sgbm_disparity"], d)
            if c.keep_sigma:
                sigma = np.where(keep, z["sgbm_sigma"].astype(np.float32), sigma)
        sigma = np.where(valid, sigma * np.float32(c.sigma_scale), np.inf).astype(np.float32)
        return StereoResult.from_disparity(np.where(valid, d, 0.0).astype(np.float32), sigma, valid,
                                           rig.baseline, rig.fov_deg)


def fill_cache(seq_path: Path, cache: Path) -> None:
    """sgbm and refine results of every frame of a sequence → cache/<frame>.npz (skipped when there)."""
    from tqdm import tqdm

    from omnivo.io.sequence import open_sequence
    from omnivo.stereo import load
    from omnivo.stereo.rig_stereo import frame_stereo
    from omnivo.vo.config import load_config

    seq = open_sequence(seq_path)
    max_width = load_config().resolution.stereo_max_width
    matchers = {"sgbm": load("sgbm"), "refine": load("refine", device="cpu", keep_sgbm_px=0.0)}
    cache.mkdir(parents=True, exist_ok=True)
    for i in tqdm(range(len(seq)), desc=f"stereo cache {seq_path.name}", unit="frame"):
        frame = seq[i]
        path = cache / f"{frame.name}.npz"
        if path.is_file():
            continue
        maps = {}
        for name, m in matchers.items():
            r = frame_stereo(m, frame, seq.rig, max_width)
            maps.update({f"{name}_disparity": r.disparity, f"{name}_sigma": r.uncertainty, f"{name}_valid": r.valid})
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, **maps)
        tmp.rename(path)


def main(argv=None) -> int:
    from omnivo.vo.config import load_config
    from omnivo.vo.run import run_sequence

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sequences", nargs="+", type=Path)
    ap.add_argument("--cache", type=Path, default=Path("out/refine_vo_sweep/cache"))
    ap.add_argument("--work", type=Path, default=Path("out/refine_vo_sweep/runs"))
    ap.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    out = {"cpu_count": os.cpu_count(), "sequences": {}}
    if args.out.is_file():  # runs of other sequences / variants are kept
        out = json.loads(args.out.read_text())
    for seq in args.sequences:
        cache = args.cache / seq.name
        fill_cache(seq, cache)
        runs = out["sequences"].setdefault(seq.name, {})
        for name in args.variants:
            cfg = load_config(overrides={"stereo": "cached", "stereo_options": {"cache": str(cache), **VARIANTS[name]}})
            s = run_sequence(seq, args.work / seq.name / name, config=cfg, build_map=False, progress=False)
            m = s.metrics or {}
            runs[name] = {"rte_m": m["rte_m"]["rmse"], "rre_deg": m["rre_deg"]["rmse"], "ate_m": m["ate_m"]["rmse"],
                          "lost": s.lost, "keyframes": s.keyframes}
            print(f"{seq.name:16s} {name:18s} RTE {1000 * runs[name]['rte_m']:.3f} mm  "
                  f"RRE {runs[name]['rre_deg']:.4f}°  "
                  f"ATE {1000 * runs[name]['ate_m']:.2f} mm  lost {s.lost}", flush=True)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
