"""Peak memory of ``omnivo run`` against the number of frames: is an hour-long run bounded?

    .venv/bin/python tools/bench_memory.py [--size 256x128] [--source-frames 30] [--frames 5000]
        [--checkpoints 250 500 1000 2000 3000 4000 5000] [--stereo sgbm] [--seed 12]
        [--parts no-map map loops graph] [--min-frames-between-loops N] [--work out/bench_memory]
        [--out results/bench_memory.json]

Renders a short sequence once (``omnivo synth sequence``, kept in ``--work``), plays it forwards
and backwards (:class:`omnivo.io.ping_pong.PingPongSequence`, consistent indices and timestamps) to
``--frames`` frames and runs the whole ``omnivo run`` on it (outputs, saved state), once with the
map and once without, each in a fresh process.  At every checkpoint it records the process's peak
RSS (``resource.getrusage``), its current RSS (``/proc/self/statm``), the fps of the frames since
the previous checkpoint, and the disk used by the outputs (the spilled map keyframes, the pose-graph
log); at the end the peak including the map build.  The slope of the current RSS between the
checkpoints (kB per frame) is what would grow over 36,000 frames.  The part ``graph`` measures
the pose graph alone the same way (a chain of ``--frames`` poses with the tracker's two edges per
frame, a keyframe every 10 frames with two more, the frames between keyframes and the old keyframes
retired, an ISAM2 update each): the share of that slope that is GTSAM's.  Each part runs in a fresh
process; the figures go to stdout and into ``--out`` (the parts run replace theirs, the others are
kept).  A tool, not a test (issue "Hours and crashes").
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from omnivo.cli.synth import parse_size  # noqa: E402

KIB = 1024
MIB = 1024 * 1024
HOUR_FRAMES = 36_000
"""An hour at 10 fps: what the slope is extrapolated to."""
PARTS = ("no-map", "map", "loops", "graph")
"""``no-map`` / ``map``: the run with the defaults (loop closure off) without / with the map; ``loops``:
without the map, with ``loops.enabled`` (the playback passes the same places again and again: every
keyframe is a query, the loop database and the graph's loop keyframes fill up); ``graph``: below."""
KEYFRAME_EVERY = 10
"""Frames per keyframe in the part ``graph`` (the 5000-frame render: 518 keyframes, one per 9.7 frames)."""
EXTRA_EDGES = 2
"""Edges of a new keyframe from the keyframes before the current one (``keyframes.extra_edges``)."""


def peak_rss_mb() -> float:
    """The process's peak resident set so far (Linux reports ru_maxrss in kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / KIB


def current_rss_mb() -> float:
    """The process's resident set now (``/proc/self/statm``: pages)."""
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / MIB


def disk_mb(folder: Path) -> float:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file()) / MIB if folder.is_dir() else 0.0


class Checkpoints:
    """A run observer that records memory, speed and disk at the given frame counts."""

    def __init__(self, counts: list[int], out: Path):
        self.counts, self.out, self.rows = set(counts), out, []
        self._t = self._frames = None
        self.loops = 0

    def on_start(self, sequence) -> None:
        self._t, self._frames = time.perf_counter(), 0

    def on_frame(self, result) -> None:
        self.loops += len(result.loops)
        done = result.index + 1
        if done not in self.counts:
            return
        now = time.perf_counter()
        self.rows.append({"frames": done, "peak_rss_mb": round(peak_rss_mb(), 1),
                          "rss_mb": round(current_rss_mb(), 1),
                          "fps_since_previous": round((done - self._frames) / (now - self._t), 2),
                          "map_keyframes_disk_mb": round(disk_mb(self.out / "map_keyframes"), 1),
                          "saved_state_disk_mb": round(disk_mb(self.out / "resume"), 1),
                          "loops_so_far": self.loops})
        print(json.dumps(self.rows[-1]), flush=True)
        self._t, self._frames = now, done

    def on_finish(self, summary) -> None:
        pass


def render_source(args, work: Path) -> Path:
    from omnivo.synth.render import RenderConfig
    from omnivo.synth.sequence import SequenceConfig, generate_sequence

    width, height = parse_size(args.size)
    seq_dir = work / f"seq_{width}x{height}_indoor_s{args.seed}_{args.source_frames}"
    if not (seq_dir / "calib.yaml").is_file():
        generate_sequence(seq_dir, SequenceConfig(frames=args.source_frames, layout="indoor", seed=args.seed,
                                                  extras=False, render=RenderConfig(width=width, height=height)))
    return seq_dir


def one_run(args, seq_dir: Path, with_map: bool, loops: bool = False) -> dict:
    """The run itself (in the child process)."""
    from omnivo.io.ping_pong import PingPongSequence
    from omnivo.io.sequence import open_sequence
    from omnivo.vo.config import OdometryConfig
    from omnivo.vo.run import run_sequence

    seq = PingPongSequence(open_sequence(seq_dir), args.frames)
    out = Path(args.work) / ("run_loops" if loops else "run_map" if with_map else "run_no_map")
    watch = Checkpoints(args.checkpoints, out)
    cfg = OdometryConfig()
    cfg.loops.enabled = loops
    if args.min_frames_between_loops is not None:
        cfg.loops.min_frames_between_loops = args.min_frames_between_loops
    before = current_rss_mb()
    summary = run_sequence(seq, out, stereo=args.stereo, config=cfg, build_map=with_map, progress=False,
                           observer=watch, evaluate=False)
    rows = watch.rows
    first, last = rows[min(1, len(rows) - 1)], rows[-1]
    slope = (last["rss_mb"] - first["rss_mb"]) * KIB / max(last["frames"] - first["frames"], 1)
    run_json = json.loads((out / "run.json").read_text())
    return {"with_map": with_map, "loops_enabled": loops, "loop_closure": run_json.get("loop_closure"),
            "min_frames_between_loops": cfg.loops.min_frames_between_loops,
            "loops_accepted": watch.loops, "frames": summary.frames, "keyframes": summary.keyframes, "lost": summary.lost,
            "rss_before_run_mb": round(before, 1), "checkpoints": rows,
            "rss_slope_kb_per_frame": round(slope, 2), "slope_between_frames": [first["frames"], last["frames"]],
            "rss_growth_per_hour_mb": round(slope * HOUR_FRAMES / KIB, 1),
            "peak_rss_with_map_build_mb": round(peak_rss_mb(), 1), "tracking_fps": round(summary.tracking_fps, 2),
            "end_to_end_fps": round(summary.end_to_end_fps, 2),
            "map": run_json["map"]}


def graph_only(args) -> dict:
    """RSS of a pose graph alone at the checkpoints (in the child process): the tracker's graph of a
    chain, a keyframe every :data:`KEYFRAME_EVERY` frames (each frame an edge from its keyframe and
    one from the previous frame, a keyframe two more from the keyframes before; the frames between
    two keyframes retired at the later one (with it as their ``end``, as the tracker does), and the
    keyframe that leaves the last three: loop
    closure off), an ISAM2 update per frame."""
    import numpy as np

    from omnivo.geometry.poses import exp_so3, make_pose
    from omnivo.vo.config import PoseGraphConfig
    from omnivo.vo.pose_graph import PoseGraph

    step = make_pose(exp_so3(np.array([0.0, 0.01, 0.0])), np.array([0.0, 0.0, 0.03]))
    cov = np.diag([1e-6] * 3 + [1e-4] * 3)
    graph = PoseGraph(PoseGraphConfig())
    graph.add_pose(0, np.eye(4), prior=True)
    graph.update()
    rows, T, keyframes = [], np.eye(4), {0: np.eye(4)}  # the recent keyframes → their poses
    for k in range(1, args.frames):
        T = T @ step
        kf = max(keyframes)
        graph.add_pose(k, T)
        graph.add_edge(kf, k, np.linalg.inv(keyframes[kf]) @ T, cov)
        if k - 1 != kf:
            graph.add_edge(k - 1, k, step, cov)
        if k % KEYFRAME_EVERY == 0:
            for old in sorted(keyframes)[-EXTRA_EDGES - 1:-1]:
                graph.add_edge(old, k, np.linalg.inv(keyframes[old]) @ T, cov)
            graph.retire(range(kf + 1, k), kf, k)
            keyframes[k] = T
            if len(keyframes) > EXTRA_EDGES + 1:  # the keyframe no edge reaches any more (loops off)
                oldest = min(keyframes)
                graph.retire([oldest], None)
                del keyframes[oldest]
        graph.update()
        graph.pose(k)
        if k + 1 in args.checkpoints:
            rows.append({"frames": k + 1, "rss_mb": round(current_rss_mb(), 1), "graph_variables": graph.num_variables})
    first, last = rows[min(1, len(rows) - 1)], rows[-1]
    slope = (last["rss_mb"] - first["rss_mb"]) * KIB / max(last["frames"] - first["frames"], 1)
    return {"part": "graph", "frames": args.frames, "keyframe_every": KEYFRAME_EVERY, "checkpoints": rows,
            "rss_slope_kb_per_frame": round(slope, 2), "slope_between_frames": [first["frames"], last["frames"]],
            "rss_growth_per_hour_mb": round(slope * HOUR_FRAMES / KIB, 1)}


def _summary_line(r: dict) -> str:
    if r.get("part") == "graph":
        return ("pose graph alone: RSS " + ", ".join(f"{c['rss_mb']} MB at {c['frames']}" for c in r["checkpoints"])
                + f"; slope {r['rss_slope_kb_per_frame']} kB/frame ({r['rss_growth_per_hour_mb']} MB per "
                f"{HOUR_FRAMES} frames)")
    return (f"{_part(r)}: {r['frames']} frames, peak RSS "
            + ", ".join(f"{c['peak_rss_mb']} MB at {c['frames']}" for c in r["checkpoints"])
            + f"; RSS slope {r['rss_slope_kb_per_frame']} kB/frame ({r['rss_growth_per_hour_mb']} MB per "
            f"{HOUR_FRAMES} frames); with the map build {r['peak_rss_with_map_build_mb']} MB; "
            f"{r['tracking_fps']} fps tracking, {r['end_to_end_fps']} fps end to end")


def _part(r: dict) -> str:
    return r.get("part") or ("loops" if r.get("loops_enabled") else "map" if r["with_map"] else "no-map")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--size", default="256x128")
    p.add_argument("--source-frames", type=int, default=30)
    p.add_argument("--frames", type=int, default=5000)
    p.add_argument("--checkpoints", type=int, nargs="+", default=[250, 500, 1000, 2000, 3000, 4000, 5000])
    p.add_argument("--stereo", default="sgbm")
    p.add_argument("--seed", type=int, default=12)
    p.add_argument("--work", default="out/bench_memory")
    p.add_argument("--out", default="results/bench_memory.json")
    p.add_argument("--parts", nargs="+", choices=PARTS, default=["no-map", "map", "graph"])
    p.add_argument("--min-frames-between-loops", type=int,
                   help="loops.min_frames_between_loops of the 'loops' part (default: the config's)")
    p.add_argument("--child", choices=PARTS, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    if args.child:
        from omnivo.cli.main import set_process_defaults

        set_process_defaults()  # what `omnivo run` sets first (the allocator's limits among them)
        result = graph_only(args) if args.child == "graph" else one_run(args, render_source(args, work),
                                                                          args.child == "map", args.child == "loops")
        print("RESULT " + json.dumps(result), flush=True)
        return 0
    if set(args.parts) - {"graph"}:
        render_source(args, work)
    command = " ".join(["tools/bench_memory.py", *(argv if argv is not None else sys.argv[1:])])
    out = Path(args.out)
    doc = json.loads(out.read_text()) if out.is_file() else {"results": []}
    results = {_part(r): r for r in doc["results"]}
    for child in args.parts:  # each in a fresh process: the peak RSS is the process's own
        load = [round(x, 2) for x in os.getloadavg()]
        cmd = [sys.executable, __file__, *(argv if argv is not None else sys.argv[1:]), "--child", child]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=True)
        print(proc.stdout, end="", flush=True)
        line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT "))
        r = json.loads(line[len("RESULT "):])
        r.update(command=command, load_average_before=load)
        results[child] = r
        print(_summary_line(r), flush=True)
    doc = {"cpu_count": os.cpu_count(), "size": args.size, "source_frames": args.source_frames,
           "stereo": args.stereo, "results": [results[k] for k in PARTS if k in results]}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
