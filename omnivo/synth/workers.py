"""Process pool for the generators: spawn-safe, ordered results, a tqdm progress bar.

Tasks must be picklable and ``fn`` a module-level function.  Results come back in task order,
so the output never depends on the number of workers.
"""

from __future__ import annotations

import multiprocessing as mp
from typing import Callable, Iterable, Iterator, Sequence, TypeVar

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
            results: Iterable[R] = map(fn, tasks)
            for r in results:
                bar.update(weight(r))
                yield r
            return
        with mp.get_context("spawn").Pool(workers) as pool:
            for r in pool.imap(fn, tasks):
                bar.update(weight(r))
                yield r
    finally:
        bar.close()
