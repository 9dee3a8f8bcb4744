"""End-to-end odometry speed at a given resolution, per stage, against one plain SGBM call.

    .venv/bin/python tools/bench_vo.py [--size 512x256 1024x512] [--frames 40] [--seed 12] [--layout indoor]
                                       [--config FILE] [--baseline DIR] [--repeats 1] [--profile N]
                                       [--work out/bench_vo] [--out results/bench_vo.json]

For each size it renders a sequence (``omnivo synth sequence``; kept in ``--work`` and reused), runs
``omnivo run --no-map`` on it (the default stereo backend; the default config or ``--config``) and
prints per-stage milliseconds per frame, frames per second and the ratio of the frame time to ONE
plain OpenCV ``StereoSGBM`` call (3-way, 32 disparities at 512×256, scaled with the width) on the
same pair rotated so that the image columns (the epipolar lines) become rows: the reference measured
in the same run, since on a shared machine absolute times move with the load.  Every run is a fresh
process, so its peak resident memory (``peak_rss_mb``) is its own.

``frame_ms`` is the end-to-end frame time: the run's wall time (its first frame's stereo, not overlapped,
and the writing of the outputs included) over its frames; ``steady_frame_ms`` the time between frames
once the first is out (the mean interval over frames 1 … N − 1, ``steady_over_plain_sgbm`` its
ratio), which a long recording approaches.  ``cpu_model`` names the machine's processor: the
ratio to the plain call moves with it.

The CPU time of the whole process per frame over the CPU time of the plain call (``cpu_over_plain_sgbm``)
is printed too: on a loaded machine the wall-clock ratio also depends on how many threads each side
keeps runnable (the plain call has two, the pipeline three), the CPU ratio much less.

``--baseline DIR``: also measure the code checked out in DIR (e.g. ``git worktree add DIR main``,
its default config) in the same run, alternating with this code, so that a speed-up is claimed against
a baseline measured under the same load; ``--repeats`` runs each variant that many times (the row with
the median frame time is kept).  ``--profile N`` adds, per size, the N functions of this code with the
most CPU time per frame (``cProfile`` over a run with everything in one thread; profiling slows it).
The figures go to stdout and to ``--out``.  A tool, not a test (issue "Performance").
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _code_root(argv: list[str]) -> Path:
    """The checkout whose ``omnivo`` is measured (``--code DIR``, internal; else this one)."""
    return Path(argv[argv.index("--code") + 1]).resolve() if "--code" in argv else REPO


sys.path.insert(0, str(_code_root(sys.argv)))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

REFERENCE_WIDTH = 512
REFERENCE_DISPARITIES = 32
"""The plain SGBM call: 32 disparities at 512 columns of ERP width (64 at 1024, …)."""
SGBM_BLOCK = 5
SGBM_REPEATS = 20
KIB = 1024
"""``ru_maxrss`` is in KiB on Linux."""


def plain_sgbm_ms(top: np.ndarray, bottom: np.ndarray) -> tuple[float, float]:
    """(wall, CPU) milliseconds of one 3-way ``cv2.StereoSGBM`` call on the pair turned 90° (medians of repeats)."""
    a = cv2.rotate(cv2.cvtColor(bottom, cv2.COLOR_RGB2GRAY), cv2.ROTATE_90_CLOCKWISE)
    b = cv2.rotate(cv2.cvtColor(top, cv2.COLOR_RGB2GRAY), cv2.ROTATE_90_CLOCKWISE)
    disparities = REFERENCE_DISPARITIES * max(1, top.shape[1] // REFERENCE_WIDTH)
    sgbm = cv2.StereoSGBM_create(0, disparities, SGBM_BLOCK, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    wall, cpu = [], []
    for _ in range(SGBM_REPEATS):
        t, c = time.perf_counter(), time.process_time()
        sgbm.compute(a, b)
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return 1000 * float(np.median(wall)), 1000 * float(np.median(cpu))


def sequence_dir(width: int, height: int, args) -> Path:
    """The rendered sequence of a size (rendered on first use)."""
    from omnivo.synth.render import RenderConfig
    from omnivo.synth.sequence import SequenceConfig, generate_sequence

    seq_dir = Path(args.work) / f"seq_{width}x{height}_{args.layout}_s{args.seed}_f{args.frames}"
    if not (seq_dir / "calib.yaml").is_file():
        cfg = SequenceConfig(frames=args.frames, layout=args.layout, seed=args.seed, extras=False,
                             render=RenderConfig(width=width, height=height))
        generate_sequence(seq_dir, cfg)
    return seq_dir


class _FrameClock:
    """A run observer noting when each frame's result comes out."""

    def __init__(self):
        self.times: list[float] = []

    def on_start(self, sequence) -> None:
        pass

    def on_frame(self, result) -> None:
        self.times.append(time.perf_counter())

    def on_finish(self, summary) -> None:
        pass

    def steady_ms(self) -> float | None:
        """Mean interval between the frames after the first (ms; keyframes' longer ones included);
        None with fewer than 3 frames."""
        t = self.times
        return 1000 * (t[-1] - t[0]) / (len(t) - 1) if len(t) >= 3 else None


def cpu_model() -> str:
    """The processor's name (Linux: /proc/cpuinfo's ``model name``; else ``platform.processor()``)."""
    import platform

    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def bench_run(seq_dir: Path, out_dir: Path, config: str | None) -> dict:
    """One ``omnivo run --no-map`` of ``seq_dir`` in this process, with the plain SGBM call before and after."""
    from omnivo.io.sequence import open_sequence
    from omnivo.vo.run import run_sequence

    frame = open_sequence(seq_dir)[0]
    wall_before, cpu_before = plain_sgbm_ms(frame.top, frame.bottom)
    load = [round(x, 2) for x in os.getloadavg()]
    cpu0 = time.process_time()
    clock = _FrameClock()
    summary = run_sequence(seq_dir, out_dir, build_map=False, progress=False, config_path=config, observer=clock)
    cpu_ms = 1000 * (time.process_time() - cpu0) / summary.frames
    wall_after, cpu_after = plain_sgbm_ms(frame.top, frame.bottom)
    reference, reference_cpu = 0.5 * (wall_before + wall_after), 0.5 * (cpu_before + cpu_after)
    frames = summary.frames
    frame_ms = 1000 / summary.end_to_end_fps
    steady_ms = clock.steady_ms()
    metrics = summary.metrics or {}
    return {"size": f"{frame.bottom.shape[1]}x{frame.bottom.shape[0]}", "frames": frames,
            "end_to_end_fps": round(summary.end_to_end_fps, 2), "frame_ms": round(frame_ms, 1),
            "stage_ms_per_frame": {k: round(1000 * v / frames, 2) for k, v in summary.run.timings.items()},
            "plain_sgbm_ms": round(reference, 2), "frame_over_plain_sgbm": round(frame_ms / reference, 2),
            "steady_frame_ms": None if steady_ms is None else round(steady_ms, 1),
            "steady_over_plain_sgbm": None if steady_ms is None else round(steady_ms / reference, 2),
            "cpu_ms_per_frame": round(cpu_ms, 1), "plain_sgbm_cpu_ms": round(reference_cpu, 2),
            "cpu_over_plain_sgbm": round(cpu_ms / reference_cpu, 2),
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / KIB, 1),
            "load_average_before": load, "config": config,
            **{k: metrics.get(k, {}).get("rmse") for k in ("rte_m", "rre_deg", "ate_m")}}


def profile_run(seq_dir: Path, out_dir: Path, config: str | None, top: int) -> list[dict]:
    """The ``top`` functions by own CPU time (``cProfile`` with ``process_time``) of one run with
    everything in this thread (``prefetch=False``), ms per frame each."""
    import cProfile
    import pstats

    from omnivo.vo.run import run_sequence

    profiler = cProfile.Profile(time.process_time)
    profiler.enable()
    summary = run_sequence(seq_dir, out_dir, build_map=False, progress=False, config_path=config, prefetch=False)
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    rows = sorted(((v[2], k) for k, v in stats.items()), reverse=True)[:top]
    return [{"function": f"{Path(file).name}:{line}({name})", "cpu_ms_per_frame": round(1000 * t / summary.frames, 2)}
            for t, (file, line, name) in rows]


def bench_subprocess(seq_dir: Path, out_dir: Path, code: Path, config: str | None) -> dict:
    """:func:`bench_run` in a fresh process on the checkout ``code`` (its own peak memory)."""
    with tempfile.TemporaryDirectory() as tmp:
        row_file = Path(tmp) / "row.json"
        cmd = [sys.executable, str(Path(__file__).resolve()), "--single", str(seq_dir), "--code", str(code),
               "--run-out", str(out_dir), "--row", str(row_file)] + (["--config", config] if config else [])
        subprocess.run(cmd, check=True, env={**os.environ, "PYTHONPATH": str(code)})
        return json.loads(row_file.read_text())


RATIOS = ("frame_over_plain_sgbm", "steady_over_plain_sgbm", "cpu_over_plain_sgbm")
"""Per-run ratios whose spread over the repeats is reported: the plain call itself moves by up to 60 %
between and within processes on a shared 2-core machine (5.3–8.6 ms at 512 × 256), so one run's ratio
says little; the median over repeats is the figure."""


def _median_row(rows: list[dict]) -> dict:
    """The run of median frame time, with every repeat's frame time and the median, min and max of
    each ratio over the repeats."""
    row = sorted(rows, key=lambda r: r["frame_ms"])[len(rows) // 2]
    if len(rows) == 1:
        return row
    spread = {}
    for key in RATIOS:
        values = [r[key] for r in rows if r.get(key) is not None]
        if values:
            spread[key] = {"median": round(float(np.median(values)), 2), "min": min(values), "max": max(values),
                           "repeats": values}
    return {**row, "repeats_frame_ms": [r["frame_ms"] for r in rows], "ratios_over_repeats": spread}


def _line(label: str, row: dict) -> str:
    stages = ", ".join(f"{k} {v}" for k, v in row["stage_ms_per_frame"].items())
    return (f"{label}{row['size']}: {row['end_to_end_fps']} fps ({row['frame_ms']} ms per frame) = "
            f"{row['frame_over_plain_sgbm']}× one plain SGBM call ({row['plain_sgbm_ms']} ms); steady "
            f"{row.get('steady_frame_ms')} ms per frame = {row.get('steady_over_plain_sgbm')}×; CPU "
            f"{row['cpu_ms_per_frame']} ms per frame = {row['cpu_over_plain_sgbm']}× the call's "
            f"({row['plain_sgbm_cpu_ms']} ms); peak {row['peak_rss_mb']} MB; per frame: {stages}; "
            f"RTE {row['rte_m']:.5f} m, RRE {row['rre_deg']:.4f}°, ATE {row['ate_m']:.4f} m; "
            f"load {row['load_average_before']}")


def _process_defaults() -> None:
    """What ``omnivo run`` sets for its process before it starts (``omnivo.cli.main``), for the checkout
    measured (a baseline from before ``set_process_defaults`` sets only the thread defaults)."""
    import omnivo.cli.main as cli

    getattr(cli, "set_process_defaults", cli.set_thread_defaults)()


def _single(argv: list[str]) -> int:
    """Internal: one :func:`bench_run`, its row written to ``--row``."""
    p = argparse.ArgumentParser()
    p.add_argument("--single", type=Path)
    p.add_argument("--code")
    p.add_argument("--run-out", type=Path)
    p.add_argument("--row", type=Path)
    p.add_argument("--config")
    args = p.parse_args(argv)
    _process_defaults()
    args.row.write_text(json.dumps(bench_run(args.single, args.run_out, args.config)))
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--single" in argv:
        return _single(argv)
    from omnivo.cli.synth import parse_size

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--size", nargs="+", default=["512x256", "1024x512"])
    p.add_argument("--frames", type=int, default=40)
    p.add_argument("--seed", type=int, default=12)
    p.add_argument("--layout", default="indoor")
    p.add_argument("--config", help="odometry config YAML of this code's runs (default: the defaults)")
    p.add_argument("--baseline", type=Path, help="a checkout of the code to compare with, measured alternately")
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--profile", type=int, default=0, metavar="N",
                   help="also print the N functions of this code with the most CPU time per frame (cProfile)")
    p.add_argument("--work", default="out/bench_vo")
    p.add_argument("--out", default="results/bench_vo.json")
    args = p.parse_args(argv)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    config = str(Path(args.config).resolve()) if args.config else None
    variants = ([("baseline", args.baseline.resolve(), None)] if args.baseline else []) + [("this", REPO, config)]
    results = []
    for size in args.size:
        width, height = parse_size(size)
        seq_dir = sequence_dir(width, height, args)
        runs: dict[str, list[dict]] = {name: [] for name, _, _ in variants}
        for _ in range(args.repeats):
            for name, code, cfg in variants:
                runs[name].append(bench_subprocess(seq_dir, work / f"run_{size}_{name}", code, cfg))
        for name, _, _ in variants:
            row = {"code": name, **_median_row(runs[name])}
            results.append(row)
            print(_line(f"[{name}] " if args.baseline else "", row), flush=True)
            for key, v in row.get("ratios_over_repeats", {}).items():
                print(f"    {key} over {len(v['repeats'])} repeats: median {v['median']}, {v['min']}–{v['max']}")
        if args.profile:
            row["profile"] = profile_run(seq_dir, work / f"run_{size}_profile", config, args.profile)
            print("\n".join(f"  {p['cpu_ms_per_frame']:8.2f} ms  {p['function']}" for p in row["profile"]))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"command": " ".join(["tools/bench_vo.py", *argv]),
                                          "cpu_count": os.cpu_count(), "cpu_model": cpu_model(),
                                          "results": results}, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
