"""Real-rig figures: odometry on rendered non-ideal rigs, the self-calibration, rig-body masks and
camera exposure differences.

    .venv/bin/python tools/rig_figures.py [--work out/rig_figures] [--out results/rig_figures] [--frames 60]

For each scene of ``SCENES`` (indoor, outdoor, chaotic; a turned and offset top camera) it renders
the non-ideal rig and the ideal rig of the same scene and walk (same seed: same scene, trajectory
and bottom images) with ``omnivo synth sequence``, and runs the odometry (``omnivo run --no-map``,
default stereo) with:

    a  baseline only       calib.yaml without its rig: block
    b  true extrinsics     calib.yaml as rendered (the true rig: block)
    c  omnivo calibrate    calib.yaml with the estimate of ``omnivo calibrate --write`` (30 frames)
    d  ideal rig           the ideal rig's render of the same scene

On the first scene it also runs a 25° rig-body cap (``--body-cap 25``) with its masks and with the
masks deleted, and per-frame exposure / white-balance differences (``--exposure-jitter 0.15
--white-balance-spread 0.15``).  It times the rectification of one 512×256 pair.  Figures go to
``<out>.json`` and ``<out>.md`` with the load average (the machine may be shared).  A tool, not a test.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np

from omnivo.calib.sequence import CalibrateConfig, calibrate_sequence, write_rig_block
from omnivo.geometry.poses import rotation_angle
from omnivo.geometry.rig_calibration import direction_error_deg
from omnivo.io.calib import load_calib, save_calib
from omnivo.io.sequence import MASK_FILES, open_sequence
from omnivo.synth.sequence import SequenceConfig, generate_sequence
from omnivo.synth.trajectory import TrajectoryConfig
from omnivo.vo.run import run_sequence

SCENES = {
    "indoor": dict(layout="indoor", seed=41, top_rotation_deg=(0.4, -0.3, 0.2), top_offset_m=(0.004, 0.0)),
    "outdoor": dict(layout="outdoor", seed=43, top_rotation_deg=(1.0, -1.5, 2.0), top_offset_m=(0.012, -0.01)),
    "chaotic": dict(layout="chaotic", seed=44, top_rotation_deg=(-2.0, 1.5, 1.2), top_offset_m=(-0.015, 0.013)),
}
"""Rendered rigs: rotations 0.5–3°, offsets up to 2 cm (the issue's range)."""

BODY_CAP_DEG = 25.0
EXPOSURE = dict(exposure_jitter=0.15, white_balance_spread=0.15)
CALIBRATION_FRAMES = 30
RECTIFY_REPEATS = 50


def _render(root: Path, frames: int, **settings) -> Path:
    if (root / "calib.yaml").is_file():
        return root
    wb = settings.pop("white_balance_spread", None)
    cfg = SequenceConfig(frames=frames, trajectory=TrajectoryConfig(), **settings)
    if wb is not None:
        effects = dataclasses.replace(cfg.render.effects, white_balance_spread=wb)
        cfg = dataclasses.replace(cfg, render=dataclasses.replace(cfg.render, effects=effects))
    generate_sequence(root, cfg, workers=1, command=f"tools/rig_figures.py {root.name}")
    return root


def _copy(src: Path, dst: Path) -> Path:
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst)
    return dst


def _without_rig_block(src: Path, dst: Path) -> Path:
    _copy(src, dst)
    save_calib(dst / "calib.yaml", dataclasses.replace(load_calib(dst), rig=None))
    return dst


def _odometry(seq: Path, out: Path) -> dict:
    s = run_sequence(seq, out, build_map=False, progress=False)
    m = s.metrics or {}
    return {"rte_m": m.get("rte_m", {}).get("rmse"), "rre_deg": m.get("rre_deg", {}).get("rmse"),
            "ate_m": m.get("ate_m", {}).get("rmse"), "lost": s.lost, "fps": round(s.end_to_end_fps, 2)}


def _calibration(seq: Path, truth: Path) -> dict:
    """omnivo calibrate --write on ``seq`` (no rig block yet) → its figures against the truth."""
    sequence = open_sequence(seq)
    result = calibrate_sequence(sequence, CalibrateConfig(frames=CALIBRATION_FRAMES))
    write_rig_block(seq, sequence.calib, result.extrinsics)
    R, t = load_calib(truth).extrinsics()
    est = result.estimate
    return {"rotation_error_deg": float(np.degrees(rotation_angle(est.R_bottom_top.T @ R))),
            "direction_error_deg": direction_error_deg(est.t_direction, t),
            "rotation_std_deg": est.rotation_std_deg, "direction_std_deg": est.direction_std_deg,
            "true_rotation_deg": float(np.degrees(rotation_angle(R))),
            "misalignment_before_px": result.misalignment_before_px,
            "misalignment_after_px": result.misalignment_after_px,
            "matches": result.matches, "frames": len(result.frames), "seconds": round(result.seconds, 2)}


def scene_figures(name: str, spec: dict, work: Path, frames: int) -> dict:
    base = {k: v for k, v in spec.items() if not k.startswith("top_")}
    real = _render(work / f"{name}_rig", frames, **spec)
    ideal = _render(work / f"{name}_ideal", frames, **base)
    runs = {"a_baseline_only": _without_rig_block(real, work / f"{name}_a"), "b_true_extrinsics": real}
    calibrated = _without_rig_block(real, work / f"{name}_c")
    out = {"rig": spec, "calibration": _calibration(calibrated, real)}
    runs.update({"c_calibrated": calibrated, "d_ideal": ideal})
    out.update({key: _odometry(seq, work / "runs" / f"{name}_{key}") for key, seq in runs.items()})
    return out


def body_and_exposure(spec: dict, work: Path, frames: int) -> dict:
    base = {k: v for k, v in spec.items() if not k.startswith("top_")}
    body = _render(work / "body", frames, body_cap_deg=BODY_CAP_DEG, **base)
    unmasked = _copy(body, work / "body_nomask")
    for name in MASK_FILES.values():
        (unmasked / name).unlink()
    exposure = _render(work / "exposure", frames, **EXPOSURE, **base)
    return {"body_masked": _odometry(body, work / "runs" / "body_masked"),
            "body_unmasked": _odometry(unmasked, work / "runs" / "body_unmasked"),
            "exposure": _odometry(exposure, work / "runs" / "exposure")}


def rectification_ms(seq: Path) -> float:
    sequence = open_sequence(seq)
    frame = sequence[0]
    rig = sequence.rig
    rig.rectify_pair(frame.top, frame.bottom)  # tables built once per sequence
    t = time.perf_counter()
    for _ in range(RECTIFY_REPEATS):
        rig.rectify_pair(frame.top, frame.bottom)
    return 1000 * (time.perf_counter() - t) / RECTIFY_REPEATS


def _markdown(res: dict) -> str:
    rows = ["| scene | rig | calib rot. err ° | calib dir. err ° | calib s | (a) RTE m / RRE ° | (b) | (c) | (d) ideal |",
            "|---|---|---|---|---|---|---|---|---|"]
    for name, s in res["scenes"].items():
        c = s["calibration"]
        cell = lambda k: f"{s[k]['rte_m']:.4f} / {s[k]['rre_deg']:.3f}"  # noqa: E731
        rows.append(f"| {name} | {c['true_rotation_deg']:.2f}°, {s['rig']['top_offset_m']} m | "
                    f"{c['rotation_error_deg']:.3f} | {c['direction_error_deg']:.2f} | {c['seconds']:.0f} | "
                    f"{cell('a_baseline_only')} | {cell('b_true_extrinsics')} | {cell('c_calibrated')} | "
                    f"{cell('d_ideal')} |")
    e = res["body_exposure"]
    rows += ["", "| run | RTE m | RRE ° | ATE m | lost |", "|---|---|---|---|---|"]
    for key in ("body_masked", "body_unmasked", "exposure"):
        r = e[key]
        rows.append(f"| {key} | {r['rte_m']:.4f} | {r['rre_deg']:.3f} | {r['ate_m']:.3f} | {r['lost']} |")
    rows += ["", f"rectification: {res['rectification_ms']:.2f} ms per 512×256 pair; load average before "
                 f"{res['load_average_before']}"]
    return "\n".join(rows) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--work", default="out/rig_figures")
    p.add_argument("--out", default="results/rig_figures")
    p.add_argument("--frames", type=int, default=60)
    args = p.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    res = {"load_average_before": [round(x, 2) for x in os.getloadavg()], "frames": args.frames, "scenes": {}}
    for name, spec in SCENES.items():
        res["scenes"][name] = scene_figures(name, spec, work, args.frames)
        print(name, json.dumps(res["scenes"][name]), flush=True)
    res["body_exposure"] = body_and_exposure(SCENES["indoor"], work, args.frames)
    res["rectification_ms"] = rectification_ms(work / "outdoor_rig")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(f"{args.out}.json").write_text(json.dumps(res, indent=1) + "\n")
    Path(f"{args.out}.md").write_text(_markdown(res))
    print(_markdown(res))


if __name__ == "__main__":
    main()
