"""Loop closure figures: each rendered sequence tracked with and without loop closure, in the same run.

    python tools/loop_figures.py [--root /tmp/omnivo_loops] [--frames 400] [--size 256x128] [--sequences NAME ...]
                                 [--merge] [--no-relocalisation] [--no-fps] [--stereo NAME] [--set KEY=VALUE ...]
                                 [--out FILE]

Renders the sequences when missing (``omnivo synth sequence ROOT/NAME --frames N --size SIZE
--no-extras`` plus each one's layout and seed, below; ROOT holds one size only), then runs ``omnivo.vo.run.run_sequence`` on
each with ``loops.enabled`` on and off (alternately, map on) and reports ATE / RTE, end-to-end fps,
the loops accepted and how many of them are imprecise or false against the ground truth (measured
relative pose off by more than ``IMPRECISE_LOOP_*`` / ``FALSE_LOOP_*``), the scale figures (ATE after a
Sim(3) alignment and its scale, the path length ratio, the loops' translation ratio), the map accuracy and
completeness, the keyframe database's size per 1000 keyframes, and relocalisation after
``BLACK_FRAMES`` black frames (a copy of the indoor sequence with those frames' images black).
``--set`` changes the config of the sequence runs (e.g. ``alignment.residuals=disparity``; their
entries go to ``sequences_set_…``).  Writes results/loop_figures.json, or ``--out`` (``--merge``: updates
only the entries measured, keeping the others).  Timings on a loaded machine: only the ratio on / off means much.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from omnivo.cli.main import set_process_defaults
from omnivo.config import settings_overrides
from omnivo.geometry.poses import invert, rotation_angle
from omnivo.io.sequence import open_sequence
from omnivo.vo.config import OdometryConfig, load_config
from omnivo.vo.loops import tangent, translation_sigma
from omnivo.vo.run import run_sequence

SIZE = "256x128"
"""The default image size of the renders (``--size``)."""
SEQUENCES = {
    "indoor_revisit": ["--layout", "indoor", "--seed", "3"],
    "outdoor_revisit": ["--layout", "outdoor", "--seed", "3"],
    "outdoor_no_revisit": ["--layout", "outdoor", "--seed", "1"],
    "indoor_laps": ["--layout", "indoor", "--seed", "3", "--trajectory", "laps", "--laps", "2"],
    "outdoor_laps": ["--layout", "outdoor", "--seed", "3", "--trajectory", "laps", "--laps", "2"],
    "indoor_laps_seed7": ["--layout", "indoor", "--seed", "7", "--trajectory", "laps", "--laps", "2"],
    "outdoor_laps_seed7": ["--layout", "outdoor", "--seed", "7", "--trajectory", "laps", "--laps", "2"],
    "outdoor_arc_no_revisit": ["--layout", "outdoor", "--seed", "1", "--trajectory", "laps", "--laps", "0.8"],
    "twins_aliasing": ["--layout", "twins", "--seed", "0", "--trajectory", "route"],
}
"""Name → ``omnivo synth sequence`` options (with ``--frames N --size 256x128 --no-extras``).  The
first three are random walks; ``*_laps`` go twice round one loop, ``outdoor_arc_no_revisit`` 0.8 of
one (never back), ``twins_aliasing`` through two identical rooms (never back: every loop is false)."""
REVISITING = ("indoor_revisit", "outdoor_revisit", "indoor_laps", "outdoor_laps", "indoor_laps_seed7",
              "outdoor_laps_seed7")
REVISIT_RADIUS_M = 0.5
"""A frame revisits when it passes within this distance of a frame ``REVISIT_GAP`` or more earlier."""
REVISIT_GAP = 60
IMPRECISE_LOOP_M = 0.1
IMPRECISE_LOOP_DEG = 2.0
"""A loop whose measured relative pose is farther than this from the ground truth is imprecise …"""
FALSE_LOOP_M = 0.5
FALSE_LOOP_DEG = 10.0
"""… and farther than this, false (another place, or the right place with a wrong pose)."""
BLACK_FRAMES = 30
BLACK_START = 200
"""Relocalisation: frames BLACK_START … BLACK_START + BLACK_FRAMES − 1 of the indoor sequence are black."""
FPS_FRAMES = 200
"""The fps comparison: the first frames of the indoor sequence, loop closure on and off alternately,
map off, ``--fps-repeats`` times each (the machine is shared: single runs vary by ±50 %)."""
OUT = Path("results/loop_figures.json")
STEREO = OdometryConfig().stereo
"""The stereo backend of the figures; another one (``--stereo gt``: the rendered depth, to tell the
stereo's errors from the rest) fills ``sequences_stereo_NAME`` in the JSON instead of ``sequences``."""
PLOTS = Path("results/loop_figures")
"""Top views of the revisiting sequences' loops-on trajectories, SE(3)- and Sim(3)-aligned."""


def render(root: Path, name: str, frames: int, size: str = SIZE) -> Path:
    path = root / name
    if not (path / "groundtruth.tum").exists():
        cmd = [sys.executable, "-m", "omnivo.cli.main", "synth", "sequence", str(path), "--frames", str(frames),
               "--size", size, "--no-extras", "--overwrite", *SEQUENCES[name]]
        subprocess.run(cmd, check=True)
    return path


def revisits(gt: np.ndarray) -> dict:
    """How much a ground-truth path (N, 4, 4) comes back: the frames that revisit, the path length."""
    p = gt[:, :3, 3]
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    i = np.arange(len(p))
    back = ((d < REVISIT_RADIUS_M) & (i[:, None] - i[None] >= REVISIT_GAP)).any(axis=1)
    return {"frames": len(p), "revisiting_frames": int(back.sum()),
            "path_m": round(float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()), 2)}


def whitened(T_a: np.ndarray, T_b: np.ndarray, covariance: np.ndarray) -> float:
    """√(δᵀ Σ⁻¹ δ) of δ = Log(T_a⁻¹ T_b) under a covariance (6, 6) in (ω, v) order."""
    d = tangent(T_a, T_b)
    return float(np.sqrt(d @ np.linalg.solve(covariance, d)))


def loop_errors(loops, gt: np.ndarray) -> list[dict]:
    """Each accepted loop's measured T_match_query against the ground truth, its own translation σ and
    how many of its σ the error is (√(NEES / 6): 1 for a consistent covariance)."""
    out = []
    for lp in loops:
        T_true = invert(gt[lp.match]) @ gt[lp.query]
        E = invert(T_true) @ lp.T_match_query
        out.append({**lp.to_json(), "error_m": round(float(np.linalg.norm(E[:3, 3])), 4),
                    "error_deg": round(math.degrees(float(rotation_angle(E[:3, :3]))), 3),
                    "sigma_trans_m": round(translation_sigma(lp.covariance), 5),
                    "error_in_sigmas": round(whitened(T_true, lp.T_match_query, lp.covariance) / math.sqrt(6), 2)})
    return out


def loop_residuals(s, loops, robust_scale: float) -> dict:
    """How the optimised graph treats its loop edges: each one's whitened residual √(δᵀ Σ⁻¹ δ) between
    its measurement and the optimised relative pose (median, and the share beyond the robust kernel's
    width, where the kernel down-weights it)."""
    if not loops:
        return {}
    at = {int(i): k for k, i in enumerate(s.run.indices)}
    r = np.array([whitened(invert(s.poses[at[lp.match]]) @ s.poses[at[lp.query]], lp.T_match_query, lp.covariance)
                  for lp in loops])
    return {"loop_residual_whitened_median": round(float(np.median(r)), 2),
            "loop_residual_beyond_kernel_share": round(float(np.mean(r > robust_scale)), 3)}


def scale_figures(s, gt: np.ndarray, loops) -> dict:
    """What a scale bias does (loop closure in SE(3) cannot remove it): the ATE after a Sim(3)
    alignment and its scale (evo's ``-as``), the ground truth's path length over the estimate's, and the
    accepted loops' measured translations against the ground truth's (least-squares ratio, 1 = unbiased)."""
    from evo.core.trajectory import PoseTrajectory3D

    from omnivo.eval.trajectory import evaluate

    g = gt[s.run.indices]
    ref = PoseTrajectory3D(poses_se3=list(g), timestamps=s.timestamps.copy())
    est = PoseTrajectory3D(poses_se3=list(s.poses), timestamps=s.timestamps.copy())
    sim3 = evaluate(ref, est, align="sim3")
    path = [float(np.linalg.norm(np.diff(p[:, :3, 3], axis=0), axis=1).sum()) for p in (g, s.poses)]
    measured = np.array([lp.T_match_query[:3, 3] for lp in loops]).reshape(-1, 3)
    true = np.array([(invert(gt[lp.match]) @ gt[lp.query])[:3, 3] for lp in loops]).reshape(-1, 3)
    ratio = float(np.sum(measured * true) / np.sum(true * true)) if len(loops) else None
    return {"ate_sim3_m": sim3.ate.stats.rmse, "sim3_scale": round(sim3.scale, 4),
            "_xyz": {"ground truth": sim3.ref_xyz, "se3": s.evaluation.est_xyz, "sim3": sim3.est_xyz},
            "path_ratio_gt_over_estimate": round(path[0] / path[1], 4),
            "loop_translation_ratio_measured_over_gt": None if ratio is None else round(ratio, 4)}


def settings_tag(items: list[str]) -> str:
    """The part of the run folders' and plots' names that ``--set`` items add (one per set of settings:
    ``["alignment.residuals=auto"]`` → ``_set_alignment-residuals-auto``)."""
    return "_set_" + "_".join(re.sub(r"[^A-Za-z0-9]+", "-", item).strip("-") for item in items)


def plot_alignments(name: str, r: dict) -> list[str]:
    """Top views of a loops-on trajectory against the ground truth, SE(3)- and Sim(3)-aligned
    (PNG under ``PLOTS``): where a scale bias, not drift, is what remains."""
    from omnivo.viz.plots import plot_trajectory_view

    xyz, out = r["_xyz"], []
    for align, label in (("se3", "SE(3)"), ("sim3", f"Sim(3), scale {r['sim3_scale']}")):
        ate = r["ate_m"] if align == "se3" else r["ate_sim3_m"]
        path = plot_trajectory_view(xyz["ground truth"], xyz[align], PLOTS / f"{name}_loops_on_{align}.png",
                                    title=f"{name}, loop closure on: {label} alignment, ATE {100 * ate:.1f} cm",
                                    est_label=f"estimate ({label})")
        out.append(str(path))
    return out


def config(loops: bool, stereo: str = STEREO, overrides: dict | None = None) -> OdometryConfig:
    """The default config (with ``overrides``: nested keys of :class:`OdometryConfig`), this stereo and loops."""
    cfg = dataclasses.replace(load_config(None, overrides or {}), stereo=stereo)
    return dataclasses.replace(cfg, loops=dataclasses.replace(cfg.loops, enabled=loops))


def run(seq: Path, out: Path, loops: bool, stereo: str = STEREO, overrides: dict | None = None) -> dict:
    s = run_sequence(seq, out, config=config(loops, stereo, overrides), progress=False)
    doc = json.loads((out / "run.json").read_text())
    gt = open_sequence(seq).gt_poses
    errors = loop_errors(s.loops, gt)
    lost = doc["lost_frames"]
    return {"ate_m": s.metrics["ate_m"]["rmse"], "rte_m": s.metrics["rte_m"]["rmse"],
            "end_to_end_fps": s.end_to_end_fps, "tracking_fps": s.tracking_fps, "keyframes": s.keyframes,
            "lost": len(lost), "loops_accepted": len(s.loops),
            "false_loops": sum(e["error_m"] > FALSE_LOOP_M or e["error_deg"] > FALSE_LOOP_DEG for e in errors),
            "imprecise_loops": sum(e["error_m"] > IMPRECISE_LOOP_M or e["error_deg"] > IMPRECISE_LOOP_DEG for e in errors),
            "max_loop_error_m": max((e["error_m"] for e in errors), default=None),
            "loop_error_in_sigmas_median": float(np.median([e["error_in_sigmas"] for e in errors])) if errors else None,
            **loop_residuals(s, s.loops, OdometryConfig().pose_graph.robust_scale),
            "loop_errors": errors, **scale_figures(s, gt, s.loops), "map": s.map_metrics,
            "loop_closure": doc["loop_closure"], "_summary": s}


def black_copy(seq: Path, dst: Path) -> Path:
    """A copy of ``seq`` (links) with frames BLACK_START … + BLACK_FRAMES − 1 black in both cameras."""
    dst.mkdir(parents=True, exist_ok=True)
    for item in seq.iterdir():
        if item.name not in ("top", "bottom") and not (dst / item.name).exists():
            (dst / item.name).symlink_to(item.resolve())
    for cam in ("top", "bottom"):
        (dst / cam).mkdir(exist_ok=True)
        for i, img in enumerate(sorted((seq / cam).iterdir())):
            target = dst / cam / img.name
            if target.exists() or target.is_symlink():
                target.unlink()
            if BLACK_START <= i < BLACK_START + BLACK_FRAMES:
                cv2.imwrite(str(target), np.zeros_like(cv2.imread(str(img))))
            else:
                target.symlink_to(img.resolve())
    return dst


def relocalisation(seq: Path, work: Path) -> dict:
    """Relocalisation after BLACK_FRAMES black frames: on and off, the first good frame's pose error."""
    black = black_copy(seq, work / "black")
    gt = open_sequence(seq).gt_poses
    first = BLACK_START + BLACK_FRAMES
    out = {"black_frames": [BLACK_START, first - 1]}
    for on in (True, False):
        r = run(black, work / f"black_{'on' if on else 'off'}", on)
        s = r.pop("_summary")
        frames = [json.loads(line) for line in open(work / f"black_{'on' if on else 'off'}" / "frames.jsonl")]
        reloc = next((f for f in frames if f["index"] >= first and "relocalised" in f.get("reason", "")), None)
        poses = s.poses
        # the first good frame's pose relative to the last frame before the black ones, against the GT
        a = BLACK_START - 1
        E = invert(invert(gt[a]) @ gt[first]) @ (invert(poses[a]) @ poses[first])
        out["on" if on else "off"] = {
            "ate_m": r["ate_m"], "lost": r["lost"], "relocalised_frame": reloc["index"] if reloc else None,
            "relocalised_against": reloc["loops"][0]["match"] if reloc and reloc.get("loops") else None,
            "first_good_frame_error_m": round(float(np.linalg.norm(E[:3, 3])), 4),
            "first_good_frame_error_deg": round(math.degrees(float(rotation_angle(E[:3, :3]))), 3),
            "status_of_first_good_frame": frames[first]["status"], "loops_accepted": r["loops_accepted"],
            "false_loops": r["false_loops"]}
    return out


def fps_ratio(seq: Path, work: Path, repeats: int) -> dict:
    """End-to-end fps and CPU seconds (all threads) with loop closure on and off, alternately: the
    median ratios of the pairs (CPU time is what a loaded machine disturbs least)."""
    on, off, cpu = [], [], {True: [], False: []}
    for i in range(repeats):
        for enabled, into in ((True, on), (False, off)):
            t = resource.getrusage(resource.RUSAGE_SELF)
            s = run_sequence(seq, work / f"fps_{i}_{enabled}", config=config(enabled), max_frames=FPS_FRAMES,
                             build_map=False, progress=False, evaluate=False)
            u = resource.getrusage(resource.RUSAGE_SELF)
            cpu[enabled].append(u.ru_utime + u.ru_stime - t.ru_utime - t.ru_stime)
            into.append(s.end_to_end_fps)
    ratios = [a / b for a, b in zip(on, off)]
    cpu_ratios = [a / b for a, b in zip(cpu[True], cpu[False])]
    loops = json.loads((work / "fps_0_True" / "run.json").read_text())["loop_closure"]
    return {"frames": FPS_FRAMES, "fps_on": on, "fps_off": off, "ratios": ratios,
            "median_ratio": round(float(np.median(ratios)), 3), "cpu_s_on": cpu[True], "cpu_s_off": cpu[False],
            "cpu_ratios": cpu_ratios, "median_cpu_ratio": round(float(np.median(cpu_ratios)), 3),
            "worker_verify_s": loops["verify_s"],
            "waited_for_worker_s": loops["waited_for_worker_s"],
            "database_mb_per_1000_keyframes": round(1000 * loops["database_mb"] / loops["keyframes_in_database"], 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=Path(tempfile.gettempdir()) / "omnivo_loops")
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--size", default=SIZE, help=f"image size of the renders, WxH (default {SIZE})")
    ap.add_argument("--out", type=Path, default=OUT, help=f"the JSON written (default {OUT})")
    ap.add_argument("--no-relocalisation", action="store_true")
    ap.add_argument("--fps-repeats", type=int, default=3)
    ap.add_argument("--fps-only", action="store_true", help="only the fps comparison, merged into the JSON")
    ap.add_argument("--sequences", nargs="+", choices=list(SEQUENCES), default=list(SEQUENCES),
                    help="only these sequences (default all); with --merge the others' results are kept")
    ap.add_argument("--merge", action="store_true",
                    help="update the existing JSON's entries (sequences, relocalisation, fps) instead of replacing it")
    ap.add_argument("--no-fps", action="store_true", help="skip the fps comparison")
    ap.add_argument("--stereo", default=STEREO,
                    help=f"stereo backend of the sequence runs (default {STEREO}; another one fills sequences_stereo_NAME)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config value of the sequence runs, e.g. alignment.residuals=disparity (repeatable; "
                         "fills sequences_set_KEY=VALUE…)")
    args = ap.parse_args()
    overrides = settings_overrides(args.set)
    set_process_defaults()  # what `omnivo run` sets first (the allocator's limits): the runs here are in-process
    if args.fps_only:
        results = json.loads(args.out.read_text()) if args.out.exists() else {}
        results["fps"] = fps_ratio(render(args.root, "indoor_revisit", args.frames, args.size), args.root / "fps", args.fps_repeats)
        print("fps:", results["fps"], flush=True)
        args.out.parent.mkdir(exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2))
        return
    results = json.loads(args.out.read_text()) if args.merge and args.out.exists() else {}
    results.update({"size": args.size, "frames": args.frames, "machine": "2 shared cores, loaded by other jobs"})
    key, tag = ("sequences", "") if args.stereo == STEREO else (f"sequences_stereo_{args.stereo}", f"_{args.stereo}")
    if args.set:
        key, tag = f"{key}_set_{'_'.join(args.set)}", tag + settings_tag(args.set)
    results.setdefault(key, {})
    for name in args.sequences:
        opts = SEQUENCES[name]
        seq = render(args.root, name, args.frames, args.size)
        entry = {"synth": f"omnivo synth sequence {name} --frames {args.frames} --size {args.size} --no-extras "
                          + " ".join(opts), "revisits": revisits(open_sequence(seq).gt_poses)}
        for on in (True, False):
            r = run(seq, args.root / "runs" / f"{name}{tag}_{'on' if on else 'off'}", on, args.stereo, overrides)
            r.pop("_summary")
            if on and name in REVISITING:
                entry["plots"] = plot_alignments(name + tag + ("" if args.size == SIZE else f"_{args.size}"), r)
            r.pop("_xyz")
            entry["loops_on" if on else "loops_off"] = r
        on, off = entry["loops_on"], entry["loops_off"]
        entry["ate_ratio"] = round(on["ate_m"] / off["ate_m"], 3)
        entry["rte_ratio"] = round(on["rte_m"] / off["rte_m"], 3)
        entry["ate_sim3_ratio"] = round(on["ate_sim3_m"] / off["ate_sim3_m"], 3)
        entry["fps_ratio"] = round(on["end_to_end_fps"] / off["end_to_end_fps"], 3)
        results[key][name] = entry
        print(f"{name}{tag}: ATE {off['ate_m'] * 100:.2f} -> {on['ate_m'] * 100:.2f} cm (x{entry['ate_ratio']}), "
              f"RTE x{entry['rte_ratio']}, fps x{entry['fps_ratio']}, Sim3 ATE {off['ate_sim3_m'] * 100:.2f} -> "
              f"{on['ate_sim3_m'] * 100:.2f} cm (scale {off['sim3_scale']} -> {on['sim3_scale']}, loops measured x"
              f"{on['loop_translation_ratio_measured_over_gt']} of the truth), loops {on['loops_accepted']} "
              f"({on['false_loops']} false, {on['imprecise_loops']} imprecise), map {off['map']} -> {on['map']}", flush=True)
    closures = [e["loops_on"]["loop_closure"] for e in results.get("sequences", results[key]).values()]
    results["database_mb_per_1000_keyframes"] = round(
        1000 * sum(c["database_mb"] for c in closures) / max(sum(c["keyframes_in_database"] for c in closures), 1), 2)
    if not args.no_relocalisation:
        results["relocalisation"] = relocalisation(render(args.root, "indoor_revisit", args.frames, args.size), args.root / "reloc")
        print("relocalisation:", results["relocalisation"], flush=True)
    if not args.no_fps:
        results["fps"] = fps_ratio(render(args.root, "indoor_revisit", args.frames, args.size), args.root / "fps",
                                   args.fps_repeats)
        print("fps:", results["fps"], flush=True)
    args.out.parent.mkdir(exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
