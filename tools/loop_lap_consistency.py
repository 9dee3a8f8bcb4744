"""What loop closure can and cannot correct: the error a revisit shares with the earlier visit.

    python tools/loop_lap_consistency.py [--root /tmp/omnivo_loops] [--runs NAME_on NAME_off ...]

Reads the runs that ``tools/loop_figures.py`` left under ``ROOT/runs/RUN`` (``trajectory.tum``) and the
sequences' ground truth (``ROOT/NAME/groundtruth.tum``; RUN is NAME, an optional ``_STEREO`` tag, and
``_on`` / ``_off``).  After the SE(3) alignment of the ATE, every frame that revisits a place (within
``REVISIT_RADIUS_M`` of a frame ``REVISIT_GAP`` or more older, as in loop_figures) is paired with the
nearest such older frame; a loop can only make the two agree, so the rms of their error *difference*
is what loops see, and the rms error of the revisiting frames what remains when they agree: an error
both visits share (the path's shape and scale where it passes twice), which no loop observes.
Writes results/loop_lap_consistency.json.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import tempfile
from pathlib import Path

import numpy as np

OUT = Path("results/loop_lap_consistency.json")
FIGURES_TOOL = Path(__file__).with_name("loop_figures.py")


def figures_tool():
    """tools/loop_figures.py (its sequence names and revisit definition)."""
    spec = importlib.util.spec_from_file_location("loop_figures", FIGURES_TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def sequence_of(run: str, names) -> str:
    """The sequence a run directory name belongs to (the longest name it starts with)."""
    return max((n for n in names if run.startswith(n + "_")), key=len)


def consistency(gt_path: Path, est_path: Path, radius_m: float, gap: int) -> dict:
    """ATE, the revisiting frames' rms error and the rms difference of their error to the earlier visit's."""
    from evo.tools import file_interface

    from omnivo.eval.trajectory import evaluate

    m = evaluate(file_interface.read_tum_trajectory_file(str(gt_path)),
                 file_interface.read_tum_trajectory_file(str(est_path)), align="se3")
    e, g = m.est_xyz - m.ref_xyz, m.ref_xyz
    k = np.arange(len(g))
    d = np.linalg.norm(g[:, None] - g[None], axis=-1)
    d[(k[:, None] - k[None]) < gap] = np.inf        # only frames at least ``gap`` older
    earlier = np.argmin(d, axis=1)
    revisit = d[k, earlier] < radius_m

    def rms(x):
        return float(np.sqrt(np.mean(np.sum(x ** 2, axis=1)))) if len(x) else None

    return {"ate_m": rms(e), "revisiting_frames": int(revisit.sum()), "revisit_error_m": rms(e[revisit]),
            "difference_to_earlier_visit_m": rms(e[revisit] - e[earlier[revisit]])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=Path(tempfile.gettempdir()) / "omnivo_loops")
    ap.add_argument("--runs", nargs="+", help="run directories under ROOT/runs (default: every one there)")
    args = ap.parse_args()
    tool = figures_tool()
    runs = args.runs or sorted(p.name for p in (args.root / "runs").iterdir() if (p / "trajectory.tum").exists())
    results = {}
    for run in runs:
        name = sequence_of(run, tool.SEQUENCES)
        r = consistency(args.root / name / "groundtruth.tum", args.root / "runs" / run / "trajectory.tum",
                        tool.REVISIT_RADIUS_M, tool.REVISIT_GAP)
        results[run] = r
        if r["revisiting_frames"]:
            print(f"{run}: ATE {100 * r['ate_m']:.2f} cm; {r['revisiting_frames']} revisiting frames, their error "
                  f"{100 * r['revisit_error_m']:.2f} cm, differing from the earlier visit's by "
                  f"{100 * r['difference_to_earlier_visit_m']:.2f} cm rms", flush=True)
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps(results, indent=2))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
