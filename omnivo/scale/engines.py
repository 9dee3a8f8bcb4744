"""Task engines: one function over many tasks, on this machine or on a Ray cluster.

Two engines behind one interface (:class:`Engine`); neither schedules anything itself:

- :class:`LocalEngine` (``local``, the default): ``workers`` spawned processes on this machine
  (``concurrent.futures.ProcessPoolExecutor``); ``workers=1`` runs the tasks in this process.
  No Ray needed.
- :class:`RayEngine` (``ray``): one Ray task per task, each reserving ``cpus_per_task`` CPUs of the
  cluster, so Ray runs as many at once as the cluster's CPUs allow.  It connects to a running
  cluster (``address``, e.g. ``ray start --head`` on one machine and ``ray start --address …`` on the
  others) or starts a local Ray with ``workers`` CPUs.  Ray is the optional extra
  ``pip install 'omnivo[cluster]'``; without it the engine stops with a one-line error.

A task function must be a module-level function of an installed package (it is sent to other
processes, on Ray to other machines, by reference) and the tasks must pickle.  On a cluster every
node needs the same omnivo installed and the same paths to the input and output files (a shared
file system).

``imap`` yields an :class:`Outcome` per task as each finishes (or in task order with
``ordered=True``): its value, or the error as one line, the seconds spent inside the task and the
host that ran it; a failed task does not stop the others.  ``map`` yields the values (in task
order unless ``ordered=False``) and raises the first task's error, like the built-in ``map``.
Both show a tqdm bar over the tasks and keep at most :data:`IN_FLIGHT_PER_SLOT` tasks per slot
submitted (bounded memory for big runs).
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import socket
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor
from concurrent.futures import wait as wait_futures
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

from tqdm import tqdm

from omnivo.errors import InputError

ENGINES = ("local", "ray")
IN_FLIGHT_PER_SLOT = 2
"""Tasks submitted ahead per task slot (the rest wait on this side, not in the pool or Ray)."""
RAY_USAGE_STATS = "RAY_USAGE_STATS_ENABLED"
RAY_MISSING = "the ray engine needs Ray, which is not installed: pip install 'omnivo[cluster]'"


@dataclass
class Outcome:
    """What became of one task."""

    index: int
    """Position of the task in the list given to ``imap``."""
    value: Any = None
    error: str | None = None
    """``"Type: message"`` on one line when the task raised (or its worker died); else None."""
    exception: BaseException | None = None
    task_s: float | None = None
    """Seconds inside the task function (None when it did not return)."""
    host: str | None = None
    pid: int | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def one_line(exc: BaseException) -> str:
    """``"Type: message"`` with all whitespace folded."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _call(fn: Callable, task) -> tuple[Any, float, str, int]:
    """Run ``fn(task)`` where the engine put it → (value, seconds inside, host, pid)."""
    t = time.perf_counter()
    value = fn(task)
    return value, time.perf_counter() - t, socket.gethostname(), os.getpid()


class Engine:
    """Runs ``fn`` over tasks; see the module docstring.  Use as a context manager (or ``close()``)."""

    name = "engine"
    slots = 1
    """How many tasks run at once (the pool's processes; cluster CPUs // cpus_per_task)."""
    parallel = False
    """True when tasks run in other processes (single-threaded renderers are then chosen)."""

    def imap(self, fn: Callable, tasks: Sequence, *, desc: str, ordered: bool = False, progress: bool = True,
             unit: str = "task", total: int | None = None,
             weight: Callable[[Any], int] | None = None) -> Iterator[Outcome]:
        """An :class:`Outcome` per task, as they finish (``ordered``: in task order).

        The progress bar advances by ``weight(value)`` per finished task (default 1) up to ``total``
        (default: the number of tasks).
        """
        tasks = list(tasks)
        bar = tqdm(total=len(tasks) if total is None else total, desc=desc, unit=unit, disable=not progress,
                   dynamic_ncols=True)
        outcomes = self._outcomes(fn, tasks, ordered)
        try:
            for outcome in outcomes:
                bar.update(weight(outcome.value) if weight is not None and outcome.ok else 1)
                yield outcome
        finally:
            outcomes.close()  # an early stop (an error, Ctrl-C) cancels what was submitted
            bar.close()

    def map(self, fn: Callable, tasks: Sequence, *, desc: str, ordered: bool = True, progress: bool = True,
            unit: str = "it", total: int | None = None, weight: Callable[[Any], int] | None = None) -> Iterator[Any]:
        """``fn(task)`` for each task, in task order (``ordered=False``: as they finish); the first
        failed task's exception is raised (the tasks not yet finished are cancelled)."""
        for outcome in self.imap(fn, tasks, desc=desc, ordered=ordered, progress=progress, unit=unit, total=total,
                                 weight=weight):
            if not outcome.ok:
                if outcome.exception is not None:
                    raise outcome.exception
                raise RuntimeError(f"{desc}: task {outcome.index} failed: {outcome.error}")
            yield outcome.value

    def describe(self) -> dict:
        """The engine's settings, for results files."""
        return {"engine": self.name, "slots": self.slots}

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # The windowed submit / wait loop shared by the two engines -------------------------------------

    def _submit(self, fn: Callable, task):
        raise NotImplementedError

    def _wait(self, handles: list) -> list:
        """Some finished handles among ``handles`` (blocks until there is one)."""
        raise NotImplementedError

    def _collect(self, handle, index: int) -> Outcome:
        raise NotImplementedError

    def _cancel(self, handles: list) -> None:
        pass

    def _outcomes(self, fn: Callable, tasks: list, ordered: bool) -> Iterator[Outcome]:
        window = max(1, IN_FLIGHT_PER_SLOT * self.slots)
        pending: dict = {}
        ready: dict[int, Outcome] = {}
        submitted = yielded = 0
        try:
            while yielded < len(tasks):
                in_flight = submitted - yielded if ordered else len(pending)
                while submitted < len(tasks) and in_flight < window:
                    pending[self._submit(fn, tasks[submitted])] = submitted
                    submitted += 1
                    in_flight += 1
                for handle in self._wait(list(pending)):
                    outcome = self._collect(handle, pending.pop(handle))
                    if ordered:
                        ready[outcome.index] = outcome
                    else:
                        yielded += 1
                        yield outcome
                while ordered and yielded in ready:
                    yielded += 1
                    yield ready.pop(yielded - 1)
        finally:
            if pending:
                self._cancel(list(pending))


class LocalEngine(Engine):
    """``workers`` spawned processes on this machine; 1 = in this process (no pool)."""

    name = "local"

    def __init__(self, workers: int = 1):
        if workers < 1:
            raise InputError(f"--workers must be ≥ 1, got {workers}")
        self.workers = self.slots = int(workers)
        self.parallel = self.workers > 1
        self._pool: ProcessPoolExecutor | None = None

    def describe(self) -> dict:
        return {"engine": self.name, "workers": self.workers, "slots": self.slots}

    def _outcomes(self, fn: Callable, tasks: list, ordered: bool) -> Iterator[Outcome]:
        if self.workers > 1:
            yield from super()._outcomes(fn, tasks, ordered)
            return
        for index, task in enumerate(tasks):
            try:
                value, seconds, host, pid = _call(fn, task)
            except Exception as exc:  # noqa: BLE001 - the task's error is its outcome
                yield Outcome(index, error=one_line(exc), exception=exc)
            else:
                yield Outcome(index, value=value, task_s=seconds, host=host, pid=pid)

    def _submit(self, fn: Callable, task):
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=mp.get_context("spawn"))
        return self._pool.submit(_call, fn, task)

    def _wait(self, handles: list) -> list:
        return list(wait_futures(handles, return_when=FIRST_COMPLETED).done)

    def _collect(self, handle, index: int) -> Outcome:
        try:
            value, seconds, host, pid = handle.result()
        except BrokenProcessPool as exc:
            self._discard_pool()
            err = RuntimeError(
                f"a worker process died ({exc}); a script that starts workers must guard its top level with "
                "`if __name__ == \"__main__\":`")
            return Outcome(index, error=one_line(err), exception=err)
        except Exception as exc:  # noqa: BLE001
            return Outcome(index, error=one_line(exc), exception=exc)
        return Outcome(index, value=value, task_s=seconds, host=host, pid=pid)

    def _cancel(self, handles: list) -> None:
        for handle in handles:
            handle.cancel()

    def _discard_pool(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def import_ray():
    """The ``ray`` module, or InputError with :data:`RAY_MISSING`."""
    try:
        import ray
    except ImportError:
        raise InputError(RAY_MISSING) from None
    return ray


class RayEngine(Engine):
    """Ray tasks reserving ``cpus_per_task`` CPUs each, on the cluster at ``address`` or on a local Ray
    with ``workers`` CPUs (default: this machine's).  Ray starts (or is reached) at the first ``imap``
    or ``start()``, not before: settings are checked first, and a batch with nothing to do starts
    nothing.  A Ray already initialised in this process is used as it is and left running; one this
    engine started is shut down by ``close()``."""

    name = "ray"
    parallel = True

    def __init__(self, address: str | None = None, workers: int | None = None, cpus_per_task: float = 1):
        ray = import_ray()
        if cpus_per_task <= 0:
            raise InputError(f"--cpus-per-task must be > 0, got {cpus_per_task}")
        if workers is not None and workers < 1:
            raise InputError(f"--workers must be ≥ 1, got {workers}")
        self._ray = ray
        self.address = address
        self.workers = workers
        self.cpus_per_task = cpus_per_task
        self._started = self._connected = False
        self.start_s = 0.0
        """Seconds ``ray.init`` took (0 for a Ray that was already running)."""
        self.nodes, self.cpus = 0, 0.0

    def start(self) -> None:
        """Connect to (or start) Ray and check the cluster; done by the first ``imap`` if not before."""
        if self._connected:
            return
        ray = self._ray
        t0 = time.perf_counter()
        if not ray.is_initialized():
            quiet = {"logging_level": logging.WARNING, "log_to_driver": True}
            try:
                if self.address:
                    ray.init(address=self.address, **quiet)
                else:
                    os.environ.setdefault(RAY_USAGE_STATS, "0")  # a local Ray reports nothing home (unless asked)
                    ray.init(address="local", num_cpus=self.workers or os.cpu_count() or 1, include_dashboard=False,
                             **quiet)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                where = f"the Ray cluster at {self.address}" if self.address else "a local Ray"
                raise InputError(f"cannot start or reach {where}: {' '.join(str(exc).split())}") from exc
            self._started = True
        self.start_s = time.perf_counter() - t0
        nodes = [n for n in ray.nodes() if n.get("Alive")]
        node_cpus = [n.get("Resources", {}).get("CPU", 0.0) for n in nodes]
        self.nodes, self.cpus = len(nodes), sum(node_cpus)
        if max(node_cpus, default=0.0) < self.cpus_per_task:
            self.close()
            raise InputError(f"each task reserves {self.cpus_per_task:g} CPUs (--cpus-per-task), but no node of the "
                             f"Ray cluster has that many (CPUs per node: {', '.join(f'{c:g}' for c in node_cpus)})")
        self.slots = max(1, int(sum(c // self.cpus_per_task for c in node_cpus)))
        self._remote = ray.remote(_call).options(num_cpus=self.cpus_per_task)
        self._connected = True

    def _outcomes(self, fn: Callable, tasks: list, ordered: bool) -> Iterator[Outcome]:
        if tasks:
            self.start()
        yield from super()._outcomes(fn, tasks, ordered)

    def describe(self) -> dict:
        return {"engine": self.name, "address": self.address or "local", "nodes": self.nodes, "cpus": self.cpus,
                "cpus_per_task": self.cpus_per_task, "slots": self.slots, "ray": self._ray.__version__,
                "start_s": round(self.start_s, 3)}

    def _submit(self, fn: Callable, task):
        return self._remote.remote(fn, task)

    def _wait(self, handles: list) -> list:
        done, _ = self._ray.wait(handles, num_returns=1)
        return done

    def _collect(self, handle, index: int) -> Outcome:
        from ray.exceptions import RayTaskError

        try:
            value, seconds, host, pid = self._ray.get(handle)
        except RayTaskError as exc:  # the task raised: report the task's own exception
            cause = getattr(exc, "cause", None) or exc
            return Outcome(index, error=one_line(cause), exception=cause)
        except Exception as exc:  # noqa: BLE001 - a worker or node died, the task was cancelled, …
            return Outcome(index, error=one_line(exc), exception=exc)
        return Outcome(index, value=value, task_s=seconds, host=host, pid=pid)

    def _cancel(self, handles: list) -> None:
        for handle in handles:
            try:
                self._ray.cancel(handle)
            except Exception:  # noqa: BLE001 - already finished or gone
                pass

    def close(self) -> None:
        if self._started:
            self._ray.shutdown()
        self._started = self._connected = False


def make_engine(name: str = "local", *, workers: int | None = None, address: str | None = None,
                cpus_per_task: float = 1) -> Engine:
    """The engine ``name`` (:data:`ENGINES`).

    ``local``: ``workers`` processes (default: this machine's CPUs // ``cpus_per_task``, at least 1);
    ``address`` is refused.  ``ray``: the cluster at ``address`` (default ``$RAY_ADDRESS``; ``workers``
    is then unused), or a new local Ray with ``workers`` CPUs (default: this machine's); each task
    reserves ``cpus_per_task`` CPUs.
    """
    if name == "local":
        if address:
            raise InputError("--address is for --engine ray (the local engine runs on this machine)")
        if workers is None:
            workers = max(1, int((os.cpu_count() or 1) // cpus_per_task))
        return LocalEngine(workers)
    if name == "ray":
        return RayEngine(address=address or os.environ.get("RAY_ADDRESS") or None, workers=workers,
                         cpus_per_task=cpus_per_task)
    raise InputError(f"--engine {name!r} is not one of {', '.join(ENGINES)}")
