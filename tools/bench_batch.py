"""Benchmark the task engines: ``omnivo batch`` wall time (local 1 and 2 workers, Ray) and ``synth pairs`` rate.

    python tools/bench_batch.py SEQ [SEQ ...] [--work out/bench_batch] [--out results/batch_bench.json]
                                [--ray-cpus 2] [--repeat 2] [--pairs 40] [--synth-repeat 2] [--noop-tasks 20]
                                [-- RUN OPTIONS]

1. The batch of SEQ (``omnivo batch``, ``--force``, with RUN OPTIONS as ``omnivo run``'s), three times
   back to back, ``--repeat`` rounds: ``local`` with 1 and with 2 workers, and Ray with ``--ray-cpus``
   CPUs (a local Ray started here; each task reserves 2 CPUs, as ``omnivo batch`` does).  Wall time of the batch and
   the seconds inside each task; the Ray start is timed apart.  The trajectories of the three are
   compared byte for byte.
2. Ray's overhead per task: ``--noop-tasks`` tasks that do nothing, one at a time (each reserving
   2 CPUs), and, from the batch, (wall time − the seconds inside the tasks) / tasks for Ray against
   the same for the in-process ``local`` run.
3. ``omnivo synth pairs`` (``--pairs`` pairs at 512×256, seed 0): local with 2 workers against Ray with
   ``--ray-cpus`` CPUs (one per task), alternately ``--synth-repeat`` times; the two folders are
   compared file for file.

The machine may be shared: the load average is recorded before and after each part, and only the
figures of one run should be compared.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from omnivo import __version__  # noqa: E402
from omnivo.cli.batch import CPUS_PER_TASK, parse_run_options  # noqa: E402
from omnivo.cli.main import split_passthrough  # noqa: E402
from omnivo.scale.engines import LocalEngine, RayEngine  # noqa: E402
from omnivo.synth.pairs import PairsConfig, generate_pairs  # noqa: E402
from omnivo.synth.render import RenderConfig  # noqa: E402
from omnivo.vo.batch import find_sequences, run_batch  # noqa: E402
from omnivo.vo.run import TRAJECTORY_TUM  # noqa: E402

DEFAULT_WORK = Path("out/bench_batch")
DEFAULT_OUT = Path("results/batch_bench.json")


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _digest(root: Path) -> dict[str, str]:
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def _fresh_start(engine, out: Path) -> tuple[list[float], float, float]:
    """Empty ``out`` and start the engine (Ray) → (load average before, start time, seconds to start)."""
    if out.exists():
        shutil.rmtree(out)
    load_before = _load()
    t0 = time.perf_counter()
    if isinstance(engine, RayEngine):
        engine.start()
    return load_before, t0, time.perf_counter() - t0


def bench_batch(label: str, engine, seqs: list[Path], out: Path, options) -> dict:
    """One batch with ``engine`` (started first when it is Ray) → its figures."""
    load_before, t0, start_s = _fresh_start(engine, out)
    result = run_batch(seqs, out, engine, options, force=True, progress=False)
    total_s = time.perf_counter() - t0
    failed = [s.name for s in result.statuses if s.status != "done"]
    if failed:
        raise SystemExit(f"bench_batch: {label}: sequences failed: {failed}")
    tasks = {s.name: s.task_s for s in result.statuses}
    inside = sum(tasks.values())
    figures = {"label": label, **engine.describe(), "start_s": round(start_s, 3),
               "batch_wall_s": round(result.wall_s, 3), "total_wall_s": round(total_s, 3),
               "sum_task_s": round(inside, 3),
               "outside_tasks_per_task_s": round((result.wall_s - inside / engine.slots) / len(tasks), 3),
               "task_s": tasks, "load_before": load_before, "load_after": _load()}
    print(f"{label}: batch {result.wall_s:.1f} s (start {start_s:.1f} s), {inside:.1f} s inside the tasks, "
          f"load {load_before[0]} → {figures['load_after'][0]}", flush=True)
    return figures


def noop_overhead(engine: RayEngine, tasks: int) -> dict:
    """Seconds per task of Ray tasks that do nothing, run one at a time (each reserves 2 CPUs)."""
    list(engine.imap(abs, [0] * 2, desc="warm-up", progress=False))  # the worker process starts here
    t0 = time.perf_counter()
    outcomes = list(engine.imap(abs, [0] * tasks, desc="noop", ordered=True, progress=False))
    wall = time.perf_counter() - t0
    assert all(o.ok for o in outcomes)
    return {"tasks": tasks, "cpus_per_task": engine.cpus_per_task, "slots": engine.slots,
            "per_task_ms": round(1000 * wall / tasks, 2)}


def bench_pairs(label: str, engine, count: int, out: Path) -> dict:
    load_before, t0, start_s = _fresh_start(engine, out)
    cfg = PairsConfig(count=count, seed=0, render=RenderConfig(width=512, height=256))
    res = generate_pairs(out, cfg, engine=engine)
    figures = {"label": label, **engine.describe(), "start_s": round(start_s, 3), "pairs": count,
               "seconds": round(res.seconds, 3), "pairs_per_second": round(res.pairs_per_second, 3),
               "steady_pairs_per_second": round(res.steady_pairs_per_second, 3),
               "cpu_seconds_per_pair": round(res.cpu_seconds_per_pair, 4),
               "load_before": load_before, "load_after": _load()}
    print(f"{label}: {res.pairs_per_second:.2f} pairs/s ({count} pairs in {res.seconds:.1f} s, start "
          f"{start_s:.1f} s), load {load_before[0]} → {figures['load_after'][0]}", flush=True)
    return figures


def main(argv: list[str] | None = None) -> int:
    given = list(sys.argv[1:] if argv is None else argv)
    argv, run_tokens = split_passthrough(["batch", *given])
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sequences", nargs="+")
    p.add_argument("--work", type=Path, default=DEFAULT_WORK, help=f"scratch folder (default {DEFAULT_WORK})")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"results file (default {DEFAULT_OUT})")
    p.add_argument("--ray-cpus", type=int, default=2, help="CPUs of the local Ray (default 2)")
    p.add_argument("--repeat", type=int, default=2, help="rounds of the three batch runs (default 2)")
    p.add_argument("--pairs", type=int, default=40, help="pairs rendered by each engine (default 40; 0: none)")
    p.add_argument("--synth-repeat", type=int, default=2, help="local/Ray pairs runs, alternately (default 2)")
    p.add_argument("--noop-tasks", type=int, default=20, help="no-op Ray tasks for the overhead (default 20)")
    args = p.parse_args(argv[1:])
    options = parse_run_options(run_tokens or [])
    seqs = find_sequences(args.sequences)
    doc = {"command": "python tools/bench_batch.py " + " ".join(given),
           "cpu_count": os.cpu_count(), "python": platform.python_version(), "omnivo": __version__,
           "sequences": [str(s) for s in seqs], "run_options": options.as_args(), "cpus_per_task": CPUS_PER_TASK,
           "note": "2-core machine shared with other jobs: timings are noisy; the three batch runs of a round "
                   "were made back to back, and the rounds one after the other"}
    rounds, noop, same = [], [], True
    for k in range(args.repeat):
        runs = []
        with LocalEngine(1) as engine:
            runs.append(bench_batch("local, 1 worker", engine, seqs, args.work / "local1", options))
        with LocalEngine(2) as engine:
            runs.append(bench_batch("local, 2 workers", engine, seqs, args.work / "local2", options))
        with RayEngine(workers=args.ray_cpus, cpus_per_task=CPUS_PER_TASK) as engine:
            runs.append(bench_batch(f"ray, {args.ray_cpus} CPUs", engine, seqs, args.work / "ray", options))
            noop.append(noop_overhead(engine, args.noop_tasks))
        local1, ray = runs[0], runs[2]
        rounds.append({"round": k + 1, "runs": runs, "ray_overhead_per_task_s":
                       round(ray["outside_tasks_per_task_s"] - local1["outside_tasks_per_task_s"], 3)})
        same = same and all(
            len({(args.work / d / s.name / TRAJECTORY_TUM).read_bytes() for d in ("local1", "local2", "ray")}) == 1
            for s in seqs)
    doc["batch"] = rounds
    doc["ray_noop"] = noop
    doc["identical_trajectories"] = same
    if args.pairs > 0:
        synth = []
        for _ in range(args.synth_repeat):  # alternately, so that both see the same drift in load
            with LocalEngine(2) as engine:
                synth.append(bench_pairs("local, 2 workers", engine, args.pairs, args.work / "pairs_local"))
            with RayEngine(workers=args.ray_cpus, cpus_per_task=1) as engine:
                synth.append(bench_pairs(f"ray, {args.ray_cpus} CPUs", engine, args.pairs, args.work / "pairs_ray"))
        doc["synth_pairs"] = synth
        doc["identical_pairs"] = _digest(args.work / "pairs_local") == _digest(args.work / "pairs_ray")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1) + "\n")
    overhead = ", ".join(f"{r['ray_overhead_per_task_s']} s" for r in rounds)
    noop_ms = ", ".join(f"{n['per_task_ms']} ms" for n in noop)
    print(f"identical trajectories: {same}; identical pairs: {doc.get('identical_pairs')}; Ray overhead per task "
          f"{overhead} (no-op task {noop_ms}); written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
