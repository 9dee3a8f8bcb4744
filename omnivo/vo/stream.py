"""The read-ahead that feeds the tracking loop: a generator of read frames with their stereo.

``for item in read_ahead(seq, n, vo.stereo_of): vo.track(item.frame, item.stereo)`` (DPVO's
``stream.py`` feeding its main loop is the model).  With ``prefetch`` a reader thread reads ahead
and, with ``overlap``, stereo threads compute the next frames' stereo while the consumer tracks the
current one (three stages in a pipeline; image decoding and OpenCV release the GIL, so both cores
work).  Given several stereo functions (``vo.stereo_functions(k)``: each with its own backend
instance), k stereo threads compute the next k frames at once, frame i with function i mod k, and
the frames still come in order: at 1024×512 a frame's stereo costs about twice its tracking, so
one stereo thread alone left a core half idle.  Each stereo thread may run up to :data:`STEREO_AHEAD`
frames ahead of the consumer, so that it keeps working through the tracker's long frames (a new
keyframe's extra alignments) instead of waiting beside an idle core; the reader stays
:data:`READ_AHEAD` frames ahead of the stereo threads, so at most k · :data:`STEREO_AHEAD` + 1 +
:data:`READ_AHEAD` frames are alive.  Without ``overlap``
(a backend that keeps every core busy itself) the stereo is computed in the consumer's thread,
between the reads.  Close the generator (``contextlib.closing``) so that its threads finish when
the consumer stops early.

While the stereo threads overlap the tracker, OpenCV's own parallel loops run single-threaded
(:data:`PIPELINE_OPENCV_THREADS`; restored when the generator finishes): the pipeline's threads
already keep the cores busy, and a parallel loop waits for its slowest worker, so on a busy machine
they only stretched the frame (512×256 on 2 loaded cores: the same CPU time per frame, 175–217
against 312–328 ms wall; the outputs are identical).

:class:`BackgroundWorker` is the thread beside the tracking loop for loop closure (DESIGN-NOTES:
the worker goes where the read-ahead lives, not inside ``Odometry``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Iterator

import cv2

from omnivo.stereo import StereoResult

READ_AHEAD = 1
"""Frames read by the reader thread beyond those whose stereo is being computed (so that a stereo
thread's next frame is ready when it is free)."""

STEREO_AHEAD = 4
"""Frames each stereo thread may compute ahead of the consumer (its queue; 1 = only the next).  A
new keyframe's tracking takes several frames' time, during which a thread with a queue of one
waits beside an idle core."""

READER_THREAD_NAME = "omnivo-read"
STEREO_THREAD_NAME = "omnivo-stereo"
"""Name prefixes of the read-ahead's threads (to tell them apart, e.g. in a profiler)."""

PIPELINE_OPENCV_THREADS = 1
"""OpenCV's thread count while the stereo threads overlap the tracker (see the module docstring)."""


@contextmanager
def _opencv_threads(n: int):
    """OpenCV's (process-wide) thread count set to ``n`` inside, the previous one restored after."""
    previous = cv2.getNumThreads()
    cv2.setNumThreads(n)
    try:
        yield
    finally:
        cv2.setNumThreads(previous)


@dataclass
class StreamedFrame:
    """One frame of the stream: its images read and its stereo computed."""

    frame: Any
    """The sequence's frame (``top`` and ``bottom`` already read)."""
    stereo: StereoResult
    read_s: float
    """Seconds spent reading (and checking) the two images."""
    stereo_s: float
    """Seconds spent computing the stereo."""


def _read(frame) -> tuple:
    """Read (and check) a frame's two images → (frame, read_s)."""
    t = time.perf_counter()
    frame.top, frame.bottom
    return frame, time.perf_counter() - t


def _stereo(stereo_of: Callable, frame, read_s: float) -> StreamedFrame:
    """Compute a read frame's stereo."""
    t = time.perf_counter()
    stereo = stereo_of(frame)
    return StreamedFrame(frame, stereo, read_s, time.perf_counter() - t)


def _stereo_of_read(stereo_of: Callable, read_future: Future) -> StreamedFrame:
    return _stereo(stereo_of, *read_future.result())


def read_ahead(seq, n: int, stereo_of: Callable[[Any], StereoResult] | Sequence[Callable[[Any], StereoResult]], *,
               prefetch: bool = True, overlap: bool = True,
               while_filling: Callable[[], Any] | None = None) -> Iterator[StreamedFrame]:
    """Frames 0 … n−1 of ``seq`` in order, read and with their stereo computed.

    stereo_of: a function ``stereo_of(frame) → StereoResult``, or k of them, not safe to call at the
    same time (one backend instance each): with ``overlap`` each gets its own stereo thread (frame i
    goes to function i mod k), else only the first is used; prefetch: read ahead in a worker thread
    (else everything happens in the consumer's thread); overlap: with prefetch, also compute the next
    frames' stereo in worker threads; while_filling: called once in the consumer's thread after the
    first reads and stereo are submitted, before the first frame is waited for (work that needs no
    stereo, done while the worker threads fill the pipeline: the tracker's lookup tables).
    """
    functions = list(stereo_of) if isinstance(stereo_of, Sequence) else [stereo_of]
    if not prefetch:
        if while_filling is not None:
            while_filling()
        for i in range(n):
            yield _stereo(functions[0], *_read(seq[i]))
        return
    workers = len(functions) if overlap else 0
    queued = workers * STEREO_AHEAD  # frames whose stereo is computed (or queued) ahead of the consumer
    ahead = max(queued, 1) + READ_AHEAD  # frames read (or being read) beyond the consumer's (who computes
    # the stereo itself without overlap)
    reads: dict[int, Future] = {}
    stereo: dict[int, Future] = {}

    def start_stereo(j: int) -> None:
        if j < n:  # function j mod k runs in its own thread: one call at a time, in frame order
            stereo[j] = pools[j % workers].submit(_stereo_of_read, functions[j % workers], reads.pop(j))

    with ExitStack() as stack:
        readers = stack.enter_context(ThreadPoolExecutor(1, READER_THREAD_NAME))
        pools = [stack.enter_context(ThreadPoolExecutor(1, f"{STEREO_THREAD_NAME}-{k}")) for k in range(workers)]
        stack.enter_context(_opencv_threads(PIPELINE_OPENCV_THREADS if overlap else cv2.getNumThreads()))
        try:
            reads.update((j, readers.submit(_read, seq[j])) for j in range(min(ahead, n)))
            for j in range(queued):
                start_stereo(j)
            if while_filling is not None:
                while_filling()
            for i in range(n):
                if i + ahead < n:
                    reads[i + ahead] = readers.submit(_read, seq[i + ahead])
                if overlap:
                    item = stereo.pop(i).result()
                    start_stereo(i + queued)  # its function (i + queued) mod k was frame i's
                else:
                    item = _stereo(functions[0], *reads.pop(i).result())
                yield item
        finally:  # closed early, or an error: drop the work not started (the running jobs finish)
            for future in (*reads.values(), *stereo.values()):
                future.cancel()


class BackgroundWorker:
    """One worker thread for work that must not hold up tracking (loop detection and verification).

    ``submit(due, fn, *args)`` queues a job whose result is wanted at step ``due`` (e.g. a frame
    index); ``due(now)`` returns, in submission order, the results of the jobs due by ``now``, waiting
    for them only when they are not finished yet.  Results thus arrive at fixed steps, whatever the
    threads' timing (runs are reproducible); ``close()`` waits for the rest and returns their results.
    A job's exception is re-raised by ``due`` / ``close``.
    """

    def __init__(self):
        self._pool = ThreadPoolExecutor(max_workers=1)
        self._jobs: list[tuple[int, Future]] = []
        self.waited_s = 0.0
        """Seconds ``due`` waited for unfinished jobs (the work the worker did not hide)."""

    def submit(self, due: int, fn: Callable, *args) -> None:
        self._jobs.append((due, self._pool.submit(fn, *args)))

    def due(self, now: int) -> list:
        results = []
        while self._jobs and self._jobs[0][0] <= now:
            t = time.perf_counter()
            results.append(self._jobs.pop(0)[1].result())
            self.waited_s += time.perf_counter() - t
        return results

    def close(self) -> list:
        results = [job.result() for _, job in self._jobs]
        self._jobs = []
        self._pool.shutdown(wait=True)
        return results

    def cancel(self) -> None:
        """Drop the jobs not started yet and let the running one finish (after a failed run)."""
        self._jobs = []
        self._pool.shutdown(wait=True, cancel_futures=True)
