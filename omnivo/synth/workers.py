"""Process pool for the generators: spawn-safe, ordered results, a tqdm progress bar.

Tasks must be picklable and ``fn`` a module-level function.  Results come back in task order,
so the output never depends on the number of workers.  A pool whose workers die (for example
a script without an ``if __name__ == "__main__":`` guard, which spawned workers re-run) raises
``RuntimeError`` instead of hanging.
"""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Iterator, Sequence, TypeVar

from tqdm import tqdm

T = TypeVar("T")
R = TypeVar("R")


def run_ordered(fn: Callable[[T], R], tasks: Sequence[T], workers: int, desc: str,
                total: int | None = None, weight: Callable[[R], int] = lambda r: 1) -> Iterator[R]:
    """Yield ``fn(task)`` for each task in order, in ``workers`` spawned processes (1 = in-process).

    The progress bar advances by ``weight(result)`` per result up to ``total`` (default: the task count).
    """
    bar = tqdm(total=len(tasks) if total is None else total, desc=desc, unit="it", dynamic_ncols=True)
    try:
        if workers <= 1:
            for r in map(fn, tasks):
                bar.update(weight(r))
                yield r
            return
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
            try:
                for r in pool.map(fn, tasks):
                    bar.update(weight(r))
                    yield r
            except BrokenProcessPool as e:
                raise RuntimeError(
                    f"{desc}: a worker process died ({e}); a script that starts workers must guard its "
                    "top level with `if __name__ == \"__main__\":`") from e
    finally:
        bar.close()
