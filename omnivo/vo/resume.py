"""The saved state of a run (``OUT/resume/``), and reading it back (``omnivo run --resume OUT``).

A run keeps, beside its outputs:

- ``resume/setup.json`` (written once): the sequence folder, the config, the frames to track;
- ``resume/graph.jsonl``: every pose-graph call (:mod:`omnivo.vo.graph_log`), appended;
- ``resume/chain.jsonl``: the odometry chain's link of every keyframe (what the loop gate compounds),
  appended at each save;
- with loop closure on, its database, results and random states (:mod:`omnivo.vo.loop_state`);
- ``resume/state.json``, replaced atomically every :data:`SAVE_EVERY_FRAMES` frames: the frame just
  finished, the sizes of ``frames.jsonl`` and of the graph log at that moment, the tracker's
  :class:`~omnivo.vo.tracker_state.TrackerState` and the stage totals (a few kB, whatever the
  run's length);
- ``map_keyframes/``: the map's keyframes (:class:`~omnivo.mapping.keyframe_store.KeyframeStore`).

A resumed run cuts frames.jsonl and the graph log back to the saved sizes (the frames after the
saved one are tracked again), drops the map keyframes after the saved frame, replays the graph, recomputes the views of the tracker's keyframes and
previous frame from the sequence, rewrites trajectory.tum with the graph's estimates of the finished
frames and tracks on from the next frame.  A run that finishes removes ``resume/`` and
``map_keyframes/``; one that fails or is interrupted keeps them.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

from omnivo.errors import InputError
from omnivo.io.files import read_cut_log, write_text_atomic

from .loop_state import LoopState, LoopStateSaver
from .run_outputs import FRAMES_FILE
from .tracker_state import FrameHistory, TrackerState, fields_dict

RESUME_DIR = "resume"
SETUP_FILE = "setup.json"
STATE_FILE = "state.json"
GRAPH_LOG = "graph.jsonl"
CHAIN_LOG = "chain.jsonl"
MAP_KEYFRAMES_DIR = "map_keyframes"
SAVE_EVERY_FRAMES = 10
"""The state is saved after frames 0, 10, 20, …: creating and renaming a file costs about a
millisecond (measured 1.8–4 ms on the loaded 2-core machine), 1–4 % of a frame if done every frame;
a resumed run tracks at most this many frames again."""


@dataclass
class RunSetup:
    """What a run was started with (all a resumed run needs to start the same way)."""

    sequence: str
    config: dict
    """``OdometryConfig.to_dict()``."""
    frames: int
    """Frames to track (0 … frames − 1)."""


@dataclass
class SavedState:
    """``state.json``: the run after its last finished frame."""

    frame: int
    frames_size: int
    """Bytes of frames.jsonl up to and including that frame's line."""
    graph_size: int
    """Bytes of the pose-graph log up to that frame's last call."""
    tracker: dict
    """``TrackerState.to_json()``."""
    stage_totals: dict
    chain_size: int = 0
    """Bytes of the chain log up to that frame."""
    loops: dict | None = None
    """``LoopState`` as a dict (None with loop closure off)."""


@dataclass
class ResumePoint:
    """A saved run read back: its setup, state and the frames.jsonl history up to the state."""

    setup: RunSetup
    state: SavedState
    history: FrameHistory

    chain: list
    """The odometry chain's links saved (``Odometry.chain_after``)."""

    @property
    def tracker(self) -> TrackerState:
        return TrackerState.from_json(self.state.tracker)

    @property
    def loops(self) -> LoopState | None:
        return None if self.state.loops is None else LoopState(**self.state.loops)


def resume_dir(out: Path) -> Path:
    return Path(out) / RESUME_DIR


def graph_log_path(out: Path) -> Path:
    return Path(out) / RESUME_DIR / GRAPH_LOG


def map_keyframes_dir(out: Path) -> Path:
    return Path(out) / MAP_KEYFRAMES_DIR


class StateSaver:
    """Writes ``OUT/resume/`` as a run goes (see the module docstring); ``chain_last``: the last
    keyframe whose chain link is saved already (a resumed run's), ``loops``: the loop state's saver
    (with loop closure on)."""

    def __init__(self, out: Path, chain_last: int = -1, loops: LoopStateSaver | None = None):
        self.folder = Path(out) / RESUME_DIR
        self.chain_last = chain_last
        self.loops = loops

    def start(self, setup: RunSetup, with_loops: bool) -> None:
        """A new run: forget any older saved state, write the setup."""
        self.remove()
        self.folder.mkdir(parents=True)
        write_text_atomic(self.folder / SETUP_FILE, json.dumps(asdict(setup)))
        if with_loops:
            self.loops = LoopStateSaver(self.folder)

    def save(self, frame: int, vo, frames_size: int, stage_totals: dict, loops=None) -> None:
        """The state after ``frame`` (its lines written; ``vo.graph`` a LoggedPoseGraph, flushed
        here; ``loops`` the run's LoopClosure or None), when ``frame`` is a multiple of
        :data:`SAVE_EVERY_FRAMES`."""
        if frame % SAVE_EVERY_FRAMES:
            return
        links = vo.chain_after(self.chain_last)
        with open(self.folder / CHAIN_LOG, "a", encoding="utf-8") as log:
            log.writelines(json.dumps(link) + "\n" for link in links)
            chain_size = log.tell()
        if links:
            self.chain_last = links[-1][0]
        loop_state = None if loops is None else fields_dict(self.loops.save(loops))
        state = SavedState(frame=int(frame), frames_size=int(frames_size), graph_size=vo.graph.flush(),
                           tracker=vo.state().to_json(), stage_totals=dict(stage_totals), chain_size=chain_size,
                           loops=loop_state)
        write_text_atomic(self.folder / STATE_FILE, json.dumps(fields_dict(state)))
        if loops is not None:
            self.loops.prune(loops)

    def remove(self) -> None:
        """Delete the saved state and the spilled map keyframes (a finished run needs neither)."""
        shutil.rmtree(self.folder, ignore_errors=True)
        shutil.rmtree(map_keyframes_dir(self.folder.parent), ignore_errors=True)


def _read_json(path: Path, out: Path) -> dict:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"--resume {out}: no saved run state ({path} is missing; a finished run removes it)") \
            from None
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: cannot read the saved run state ({exc})") from None


def read_history(path: Path, size: int) -> FrameHistory:
    """The frames of the first ``size`` bytes of a frames.jsonl (InputError naming the file when
    it is shorter or a line is not a frame)."""
    history = FrameHistory()
    try:
        with open(path, "rb") as f:
            data = f.read(size)
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    if len(data) < size:
        raise InputError(f"{path}: shorter ({len(data)} bytes) than the saved state says ({size})")
    for number, line in enumerate(data.decode("utf-8").splitlines(), start=1):
        try:
            history.add(json.loads(line))
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError(f"{path}: line {number}: not a frame line ({exc})") from None
    return history


def load_resume_point(out: str | Path) -> ResumePoint:
    """The saved run in ``out`` (InputError, one line, when there is none or it is damaged)."""
    out = Path(out)
    if not out.is_dir():
        raise InputError(f"--resume {out}: not a folder")
    folder = out / RESUME_DIR
    try:
        setup = RunSetup(**_read_json(folder / SETUP_FILE, out))
        state = SavedState(**_read_json(folder / STATE_FILE, out))
    except TypeError as exc:
        raise InputError(f"{folder}: not a saved run state of this omnivo version ({exc})") from None
    history = read_history(out / FRAMES_FILE, state.frames_size)
    if not history.indices or history.indices[-1] != state.frame:
        raise InputError(f"{out / FRAMES_FILE}: does not end at the saved frame {state.frame}")
    return ResumePoint(setup, state, history, read_chain(folder / CHAIN_LOG, state.chain_size))


def read_chain(path: Path, size: int) -> list:
    """The chain links of the first ``size`` bytes of the chain log (cut there; InputError naming
    the file when it is shorter or a line is not a link)."""
    if size == 0:
        return []
    return read_cut_log(path, size, _chain_link, "chain", "chain link")


def _chain_link(record) -> list:
    key, parent, T, cov = record
    return [int(key), int(parent), list(T), list(cov)]
