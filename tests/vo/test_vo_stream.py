"""The read-ahead (:func:`omnivo.vo.stream.read_ahead`): order, stereo threads, bounded reads, early close."""

import threading
from contextlib import closing

import pytest

from omnivo.vo.stream import READ_AHEAD, READER_THREAD_NAME, STEREO_AHEAD, STEREO_THREAD_NAME, read_ahead

WAIT_S = 30.0
"""Longest wait for another thread's event (a deadlock fails the test instead of hanging it)."""


class Frame:
    """A frame whose images are read on first access (it records the reads)."""

    def __init__(self, index, reads):
        self.index, self._reads = index, reads

    @property
    def top(self):
        self._reads.add(self.index)
        return self.index

    bottom = top


class Seq:
    def __init__(self, n):
        self.reads = set()
        self.frames = [Frame(i, self.reads) for i in range(n)]

    def __getitem__(self, i):
        return self.frames[i]


class Recorder:
    """A stereo function that records which frames it computed and how many calls overlapped."""

    def __init__(self):
        self.frames, self.busy, self.most_at_once = [], 0, 0
        self._lock = threading.Lock()

    def __call__(self, frame):
        with self._lock:
            self.busy += 1
            self.most_at_once = max(self.most_at_once, self.busy)
        self.frames.append(frame.index)
        with self._lock:
            self.busy -= 1
        return ("stereo", frame.index)


def pipeline_threads():
    return [t for t in threading.enumerate() if t.name.startswith((READER_THREAD_NAME, STEREO_THREAD_NAME))]


class TestReadAhead:
    @pytest.mark.parametrize("workers", [1, 2, 3])
    @pytest.mark.parametrize("n", [0, 1, 2, 7])  # fewer frames than the stereo threads, and more
    def test_every_frame_in_order_frame_i_by_function_i_mod_k(self, workers, n):
        functions = [Recorder() for _ in range(workers)]
        items = list(read_ahead(Seq(n), n, functions))
        assert [(item.frame.index, item.stereo) for item in items] == [(i, ("stereo", i)) for i in range(n)]
        for k, f in enumerate(functions):
            assert f.frames == list(range(k, n, workers)) and f.most_at_once <= 1

    def test_two_stereo_threads_compute_two_frames_at_once(self):
        """Frame 0's stereo waits for frame 1's: it only finishes when both run at the same time."""
        done_1 = threading.Event()

        def even(frame):
            if frame.index == 0:
                assert done_1.wait(WAIT_S), "frame 1 was not computed beside frame 0"
            return frame.index

        def odd(frame):
            done_1.set()
            return frame.index

        assert [item.stereo for item in read_ahead(Seq(6), 6, [even, odd])] == list(range(6))

    @pytest.mark.parametrize("workers", [1, 2])
    def test_stereo_runs_ahead_while_the_consumer_is_busy(self, workers):
        """While the consumer still holds frame 0 (a long keyframe), each stereo thread computes its
        next STEREO_AHEAD frames: frame workers · STEREO_AHEAD is computed before frame 1 is taken."""
        last = workers * STEREO_AHEAD
        done = threading.Event()

        def stereo(frame):
            if frame.index == last:
                done.set()
            return frame.index

        frames = read_ahead(Seq(3 * last), 3 * last, [stereo] * workers)
        with closing(frames):
            assert next(frames).stereo == 0
            assert done.wait(WAIT_S), f"frame {last} was not computed while the consumer held frame 0"
            assert [item.stereo for item in frames] == list(range(1, 3 * last))

    @pytest.mark.parametrize("prefetch", [True, False])
    def test_while_filling_runs_once_in_the_consumer_while_frame_0_is_computed(self, prefetch):
        """``while_filling`` runs in the consumer's thread before frame 0 comes out; with prefetch,
        while frame 0's stereo is already being computed in its thread (it waits here for the
        consumer's work to start, so that they overlap)."""
        started, calls = threading.Event(), []

        def stereo(frame):
            if frame.index == 0 and prefetch:
                assert started.wait(WAIT_S), "the consumer's work did not start beside frame 0's stereo"
            return frame.index

        def fill():
            calls.append(threading.current_thread() is threading.main_thread())
            started.set()

        frames = read_ahead(Seq(5), 5, stereo, prefetch=prefetch, while_filling=fill)
        assert calls == []  # nothing runs before the first frame is asked for
        with closing(frames):
            assert [item.stereo for item in frames] == [0, 1, 2, 3, 4]
        assert calls == [True]

    def test_a_single_function_and_no_overlap_use_it_alone(self):
        f = Recorder()
        assert [item.stereo[1] for item in read_ahead(Seq(4), 4, f)] == [0, 1, 2, 3]
        g, unused = Recorder(), Recorder()
        assert [item.stereo[1] for item in read_ahead(Seq(4), 4, [g, unused], overlap=False)] == [0, 1, 2, 3]
        assert f.frames == g.frames == [0, 1, 2, 3] and unused.frames == []

    @pytest.mark.parametrize("workers", [1, 2])
    def test_reads_stay_bounded_ahead_of_the_consumer(self, workers):
        seq = Seq(20)
        for item in read_ahead(seq, 20, [Recorder() for _ in range(workers)]):
            assert max(seq.reads) <= item.frame.index + workers * STEREO_AHEAD + READ_AHEAD

    @pytest.mark.parametrize("workers", [1, 2])
    def test_closing_early_stops_every_thread(self, workers):
        release = threading.Event()

        def slow(frame):  # the later frames' stereo is still running when the consumer stops
            if frame.index > 0:
                release.wait(WAIT_S)
            return frame.index

        seq = Seq(50)
        frames = read_ahead(seq, 50, [slow] * workers)
        with closing(frames):
            first = next(frames)
            assert len(pipeline_threads()) >= 2  # the reader and a stereo thread
            threading.Timer(0.05, release.set).start()
        assert first.frame.index == 0 and pipeline_threads() == []
        assert max(seq.reads) <= workers * STEREO_AHEAD + READ_AHEAD  # nothing read beyond the read-ahead

    def test_an_error_in_a_stereo_thread_reaches_the_consumer_and_stops_the_threads(self):
        def failing(frame):
            if frame.index == 3:
                raise ValueError("bad frame 3")
            return frame.index

        got = []
        with pytest.raises(ValueError, match="bad frame 3"):
            for item in read_ahead(Seq(10), 10, [failing, failing]):
                got.append(item.stereo)
        assert got == [0, 1, 2] and pipeline_threads() == []
