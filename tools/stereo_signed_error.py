"""Is a stereo backend's disparity biased?  Its signed error against the rendered disparity, per sequence.

    .venv/bin/python tools/stereo_signed_error.py SEQ [SEQ ...] [--stereo sgbm] [--set KEY=VALUE ...] [--frames 8]
                                                   [--out results/stereo_signed_error.json]

On ``--frames`` evenly spaced frames of each rendered sequence (with depth/), the backend's disparity
minus the rendered one on its valid pixels (rendered depth ≤ 40 m, errors beyond ±3 px left out as
mismatches): median and mean over all pixels and the median per quarter of the image's rows (top to
bottom).  For ``sgbm`` also the raw OpenCV SGBM output of the full-resolution pass on its own valid
pixels, before hole filling, guided filter, fusion and sub-pixel refinement, which tells whether the
post-processing makes a bias.  MAE says how large errors are; this says which way they lean, which
is what turns into a scale error of the odometry.  A tool, not a test.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

MAX_DEPTH_M = 40.0
MAX_ERROR_PX = 3.0


def _figures(errors: list[np.ndarray], rows: list[np.ndarray]) -> dict:
    e, v = np.concatenate(errors), np.concatenate(rows)
    out = {"median_px": round(float(np.median(e)), 4), "mean_px": round(float(np.mean(e)), 4), "pixels": int(e.size)}
    out["median_px_by_row_quarter"] = [round(float(np.median(e[(v >= q / 4) & (v < (q + 1) / 4)])), 4)
                                       for q in range(4)]
    return out


def signed_errors(seq_path: Path, stereo: str, frames: int, options: dict | None = None) -> dict:
    import omnivo.stereo
    import omnivo.stereo.sgbm as sgbm
    from omnivo.geometry.spherical_stereo import depth_to_disparity_px
    from omnivo.io.sequence import open_sequence
    from omnivo.stereo.rig_stereo import frame_stereo

    seq = open_sequence(seq_path)
    matcher = omnivo.stereo.load(stereo, **(options or {}))
    raw_out = []
    compute = sgbm.SgbmLevel.compute

    def recording_compute(self, grey_t, grey_b):
        """Every SGBM pass's output, copied before the post-processing changes it in place."""
        disp, ok = compute(self, grey_t, grey_b)
        raw_out.append((disp.copy(), ok.copy()))
        return disp, ok

    sgbm.SgbmLevel.compute = recording_compute
    acc = {"final": ([], []), "raw_sgbm": ([], [])}
    try:
        for i in np.linspace(0, len(seq) - 1, min(frames, len(seq))).astype(int):
            frame = seq[int(i)]
            if frame.depth_gt is None:
                raise SystemExit(f"{seq_path}: no depth/ (a rendered sequence is needed)")
            gt = depth_to_disparity_px(frame.depth_gt, seq.rig.baseline, seq.rig.fov_deg)
            gt_ok = (gt > 0) & (frame.depth_gt <= MAX_DEPTH_M)
            raw_out.clear()
            result = frame_stereo(matcher, frame, seq.rig)
            maps = [("final", result.disparity, result.valid)]
            maps += [("raw_sgbm", *raw) for raw in raw_out if raw[0].shape == gt.shape][:1]  # the full-resolution pass
            for name, disp, ok in maps:
                m = ok & gt_ok
                e = (disp - gt)[m]
                keep = np.abs(e) < MAX_ERROR_PX
                acc[name][0].append(e[keep])
                acc[name][1].append((np.nonzero(m)[0] / gt.shape[0])[keep])
    finally:
        sgbm.SgbmLevel.compute = compute
    return {name: _figures(*a) for name, a in acc.items() if a[0]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequences", nargs="+", type=Path)
    ap.add_argument("--stereo", default="sgbm")
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="backend config value (as omnivo eval-stereo --set), repeatable")
    ap.add_argument("--out", type=Path, default=Path("results/stereo_signed_error.json"))
    args = ap.parse_args(argv)
    from omnivo.config import parse_settings

    options = parse_settings(args.set)
    rows = {}
    for seq in args.sequences:
        rows[seq.name] = r = signed_errors(seq, args.stereo, args.frames, options)
        print(f"{seq.name}: " + "; ".join(f"{k} median {v['median_px']:+.3f} px, mean {v['mean_px']:+.3f}, by row quarter "
                                          + " ".join(f"{x:+.3f}" for x in v["median_px_by_row_quarter"])
                                          for k, v in r.items()), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"command": "tools/stereo_signed_error.py", "stereo": args.stereo, "options": options,
                                    "frames": args.frames, "sequences": rows}, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
