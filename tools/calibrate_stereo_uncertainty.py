"""Fit the ``sgbm`` uncertainty model (``omnivo.stereo.matching``) on pairs with ground truth.

    python tools/calibrate_stereo_uncertainty.py PAIRS_DIR [PAIRS_DIR ...] [--max-pairs N] [--set KEY=VALUE ...]

Runs ``sgbm`` (its other settings from ``--set`` or the defaults) on the pairs, samples
``--samples`` pixels with GT and an estimate per pair, and fits σ = exp(bias + w · features) by least
squares on log(|error| + CALIBRATION_OFFSET_PX); the bias is then shifted so that median
|error| / σ = GAUSSIAN_MEDIAN_ABS. The pairs are split in two by index parity: the fit uses the
even ones and the report gives the sparsification figures on the odd ones. Prints the
``uncertainty_weights`` / ``uncertainty_bias`` config values and writes
results/stereo_uncertainty_calibration.json. Use tuning seeds, never the evaluation seeds.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from omnivo.cli.eval_stereo import iter_eval_pairs  # noqa: E402
from omnivo.config import parse_settings  # noqa: E402
from omnivo.eval import stereo_metrics as sm  # noqa: E402
from omnivo.io.pairs import open_pairs  # noqa: E402
from omnivo.stereo import check_pair, load  # noqa: E402
from omnivo.stereo.matching import CALIBRATION_OFFSET_PX, EVIDENCE_FEATURES, GAUSSIAN_MEDIAN_ABS  # noqa: E402

RESULTS = Path("results/stereo_uncertainty_calibration.json")
DEFAULT_SAMPLES = 4000
"""Pixels sampled per pair for the fit."""


def _all_pairs(pairs_dirs: list[str], max_pairs: int | None):
    for path in pairs_dirs:
        folder = open_pairs(path)
        yield from iter_eval_pairs(folder, len(folder) if max_pairs is None else min(max_pairs, len(folder)))


def collect(pairs_dirs: list[str], max_pairs: int | None, config: dict, samples: int, seed: int = 0):
    """Features (N, F), |errors| (N,), pair index (N,) and the per-pair (errors, features) of all pairs."""
    from tqdm import tqdm

    matcher = load("sgbm", **config)
    rng = np.random.default_rng(seed)
    feats, errs, group, pairs = [], [], [], []
    for i, pair in enumerate(tqdm(_all_pairs(pairs_dirs, max_pairs), desc="calibrate")):
        rig = check_pair(pair.top, pair.bottom, pair.calib)
        result, maps = matcher.match_with_features(pair.top, pair.bottom, rig, matcher.tables(rig))
        f = np.stack(maps, axis=-1)
        ok = sm.gt_valid_mask(pair.gt_disparity) & result.valid
        e = np.abs(result.disparity - pair.gt_disparity)
        idx = np.flatnonzero(ok)
        pairs.append((e[ok], f.reshape(-1, f.shape[-1])[idx]))
        pick = rng.choice(idx, min(samples, idx.size), replace=False)
        feats.append(f.reshape(-1, f.shape[-1])[pick])
        errs.append(e.ravel()[pick])
        group.append(np.full(pick.size, i))
    return np.concatenate(feats), np.concatenate(errs), np.concatenate(group), pairs


def fit(features: np.ndarray, errors: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares weights and the bias that makes median |e| / σ = GAUSSIAN_MEDIAN_ABS."""
    design = np.c_[features, np.ones(len(features))]
    coef, *_ = np.linalg.lstsq(design, np.log(errors + CALIBRATION_OFFSET_PX), rcond=None)
    w, b = coef[:-1], float(coef[-1])
    sigma = np.exp(features @ w + b)
    b += float(np.log(np.median(errors / sigma) / GAUSSIAN_MEDIAN_ABS))
    return w, b


def sparsification(pairs, w, b) -> dict[str, float]:
    """Mean per-pair AUSE and S(50 %)/S(0) of σ = exp(b + f · w) on ``pairs``."""
    ause, half = [], []
    for e, f in pairs:
        s, o = sm.sparsification_curves(e, f @ w + b)
        ause.append(float(np.mean(s - o)))
        half.append(float(s[sm.SPARSIFICATION_STEPS // 2]))
    return {"ause": float(np.mean(ause)), "sparsification_half": float(np.mean(half)), "pairs": len(pairs)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("pairs", nargs="+", metavar="PAIRS_DIR")
    ap.add_argument("--max-pairs", type=int, help="at most this many pairs per folder")
    ap.add_argument("--samples", type=int, default=DEFAULT_SAMPLES)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    config = parse_settings(args.set)
    X, y, g, pairs = collect(args.pairs, args.max_pairs, config, args.samples)
    train = g % 2 == 0
    w, b = fit(X[train], y[train])
    held_out = sparsification(pairs[1::2], w, b)
    w_all, b_all = fit(X, y)
    out = {"pairs_dir": args.pairs, "config": config, "features": list(EVIDENCE_FEATURES),
           "weights_even_pairs": w.tolist(), "bias_even_pairs": b, "held_out_odd_pairs": held_out,
           "uncertainty_weights": w_all.tolist(), "uncertainty_bias": b_all}
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=2) + "\n")
    print(f"held-out (odd pairs, fit on even): AUSE {held_out['ause']:.3f}, "
          f"S(50%)/S(0) {held_out['sparsification_half']:.3f} over {held_out['pairs']} pairs")
    print("fit on all pairs:")
    print(f"    uncertainty_weights: tuple[float, ...] = ({', '.join(f'{x:.4f}' for x in w_all)})")
    print(f"    uncertainty_bias: float = {b_all:.4f}")
    print(f"wrote {RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
