"""The odometry figure matrix: RTE / RRE / ATE with the default stereo and with ``gt`` depth, the
uncertainty-filter ablation, map accuracy / completeness and frames per second, per sequence.

    .venv/bin/python tools/vo_figures.py SEQ [SEQ ...] [--work DIR] [--out results/vo_figures]

Each sequence is run ten times through ``omnivo.vo.run.run_sequence`` (what ``omnivo run`` does):

    sgbm+map      omnivo run SEQ --out W/sgbm_map                       (map accuracy, fps with the map)
    sgbm          omnivo run SEQ --out W/sgbm --no-map                  (RTE/RRE/ATE, fps without the map)
    sgbm-nofilter omnivo run SEQ --out W/nofilter --no-map --config F   (lifting.filter: false)
    sgbm-uniform[-nofilter|-strict]      (alignment.weighting: uniform; no filter; σ_r/r ≤ 0.1)
    gt            omnivo run SEQ --out W/gt --no-map --stereo gt        (ground-truth depth)
    refine        omnivo run SEQ --out W/refine --no-map --stereo refine (the learned refinement of sgbm)
    sgbm-nophoto, gt-nophoto                  (photometric.enabled: false: the 3D–3D alignment alone)

and the figures are written to ``<out>.json`` and ``<out>.md`` (with the commands and the load
average, since the machine may be shared).  Benchmarks are tools, not tests.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

RUNS = {
    "sgbm+map": {"stereo": None, "map": True, "overrides": {}},
    "sgbm": {"stereo": None, "map": False, "overrides": {}},
    "sgbm-nofilter": {"stereo": None, "map": False, "overrides": {"lifting": {"filter": False}}},
    "sgbm-uniform": {"stereo": None, "map": False, "overrides": {"alignment": {"weighting": "uniform"}}},
    "sgbm-uniform-nofilter": {"stereo": None, "map": False,
                              "overrides": {"alignment": {"weighting": "uniform"}, "lifting": {"filter": False}}},
    "sgbm-uniform-strict": {"stereo": None, "map": False,
                            "overrides": {"alignment": {"weighting": "uniform"},
                                          "lifting": {"max_relative_depth_sigma": 0.1}}},
    "gt": {"stereo": "gt", "map": False, "overrides": {}},
    "refine": {"stereo": "refine", "map": False, "overrides": {}},
    "sgbm-nophoto": {"stereo": None, "map": False, "overrides": {"photometric": {"enabled": False}}},
    "gt-nophoto": {"stereo": "gt", "map": False, "overrides": {"photometric": {"enabled": False}}},
}


def _config_file(work: Path, name: str, spec: dict) -> Path | None:
    """The YAML file with the run's config overrides (None when it has none)."""
    import yaml

    if not spec["overrides"]:
        return None
    path = work / f"{name}.yaml"
    path.write_text(yaml.safe_dump(spec["overrides"]))
    return path


def _command(seq: Path, out: Path, spec: dict, config_file: Path | None) -> str:
    cmd = f"omnivo run {seq} --out {out}"
    if not spec["map"]:
        cmd += " --no-map"
    if spec["stereo"]:
        cmd += f" --stereo {spec['stereo']}"
    if config_file is not None:
        cmd += f" --config {config_file}"
    return cmd


def _figures(summary) -> dict:
    m = summary.metrics or {}
    out = {"frames": summary.frames, "lost": summary.lost, "keyframes": summary.keyframes,
           "tracking_fps": round(summary.tracking_fps, 2), "end_to_end_fps": round(summary.end_to_end_fps, 2)}
    if m and "error" not in m:
        out.update(rte_m=m["rte_m"]["rmse"], rre_deg=m["rre_deg"]["rmse"], ate_m=m["ate_m"]["rmse"])
    elif m:
        out["metrics_error"] = m["error"]
    if summary.map_metrics:
        mm = summary.map_metrics
        out.update(map_accuracy_m=mm["accuracy_mean_m"], map_accuracy_median_m=mm["accuracy_median_m"],
                   map_completeness=mm["completeness"], map_completeness_visible=mm["completeness_visible"])
    return out


def run_matrix(sequences: list[Path], work: Path, runs: list[str]) -> dict:
    from omnivo.io.sequence import open_sequence
    from omnivo.vo.config import load_config
    from omnivo.vo.run import run_sequence

    work.mkdir(parents=True, exist_ok=True)
    config_files = {name: _config_file(work, name, RUNS[name]) for name in runs}
    results = {"cpu_count": os.cpu_count(), "sequences": []}
    for seq in sequences:
        meta_path = seq / "meta.json"
        meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        entry = {"sequence": str(seq), "scene_kind": meta.get("scene_kind"), "mean_speed_mps": meta.get("mean_speed"),
                 "runs": {}}
        has_depth = open_sequence(seq).has_depth
        for name in runs:
            spec = RUNS[name]
            if spec["stereo"] == "gt" and not has_depth:
                print(f"{seq.name:24s} {name:14s} skipped: the sequence has no depth/", flush=True)
                continue
            out = work / seq.name / name.replace("+", "_")
            cfg = load_config(config_files[name])
            load_before = os.getloadavg()[0]
            t = time.perf_counter()
            summary = run_sequence(seq, out, stereo=spec["stereo"], config=cfg, build_map=spec["map"], progress=False)
            fig = _figures(summary)
            fig.update(command=_command(seq, out, spec, config_files[name]), wall_s=round(time.perf_counter() - t, 1),
                       load_1min=[round(load_before, 2), round(os.getloadavg()[0], 2)])
            entry["runs"][name] = fig
            print(f"{seq.name:24s} {name:14s} " + " ".join(f"{k}={v}" for k, v in fig.items() if k != "command"),
                  flush=True)
        results["sequences"].append(entry)
    return results


def _fmt(x, digits=4):
    return "–" if x is None else f"{x:.{digits}f}"


def to_markdown(results: dict, argv: list[str]) -> str:
    lines = ["# Odometry figures", "", f"Command: `.venv/bin/python tools/vo_figures.py {' '.join(argv)}`", "",
             f"CPU cores: {results['cpu_count']}; the 1-minute load average before/after each run is given "
             "(the machine was shared with other jobs: fps are lower bounds).", "",
             "RTE / RRE: RMSE of evo's RPE with delta 1 frame (m, degrees per frame); ATE: RMSE after SE(3) "
             "alignment (m).", "",
             "| sequence | kind | speed m/s | run | RTE m | RRE ° | ATE m | lost | fps tracking | fps end to end | load |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for e in results["sequences"]:
        for name, r in e["runs"].items():
            lines.append(f"| {Path(e['sequence']).name} | {e['scene_kind'] or '–'} | {_fmt(e['mean_speed_mps'], 2)} | "
                         f"{name} | {_fmt(r.get('rte_m'))} | {_fmt(r.get('rre_deg'))} | {_fmt(r.get('ate_m'))} | "
                         f"{r['lost']} | {r['tracking_fps']:.1f} | {r['end_to_end_fps']:.1f} | "
                         f"{r['load_1min'][0]:.1f}/{r['load_1min'][1]:.1f} |")
    lines += ["", "## Map (sgbm+map runs, `omnivo eval-map` figures)", "",
              "| sequence | accuracy mean m | accuracy median m | completeness (visible surface) | completeness (whole scene) |",
              "|---|---|---|---|---|"]
    for e in results["sequences"]:
        r = e["runs"].get("sgbm+map", {})
        if "map_accuracy_m" in r:
            lines.append(f"| {Path(e['sequence']).name} | {_fmt(r['map_accuracy_m'])} | {_fmt(r['map_accuracy_median_m'])} | "
                         f"{_fmt(r['map_completeness_visible'], 3)} | {_fmt(r['map_completeness'], 3)} |")
    lines += ["", "## Commands per run", ""]
    for e in results["sequences"]:
        for name, r in e["runs"].items():
            lines.append(f"- `{r['command']}`")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("sequences", nargs="+", type=Path)
    p.add_argument("--work", type=Path, default=Path("out/vo_figures"), help="run output folders")
    p.add_argument("--out", type=Path, default=Path("results/vo_figures"), help="writes OUT.json and OUT.md")
    p.add_argument("--runs", nargs="+", choices=list(RUNS), default=list(RUNS))
    args = p.parse_args(argv)
    results = run_matrix(args.sequences, args.work, args.runs)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".json").write_text(json.dumps(results, indent=2))
    args.out.with_suffix(".md").write_text(to_markdown(results, argv))
    print(f"wrote {args.out.with_suffix('.json')} and {args.out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
