"""Jobs of an evaluation run by worker processes, with progress counted in frames."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
from collections.abc import Callable, Sequence
from typing import TypeVar

from parcelorient.config import Config

J = TypeVar("J")
R = TypeVar("R")


def run_jobs(work: Callable[[J, Config], R], jobs: Sequence[J], frames: Callable[[J], int], config: Config,
             workers: int | None = None, progress: Callable[[int, int], None] | None = None) -> list[R]:
    """`work(job, config)` for every job in `workers` processes (default: one per CPU), results in
    the order they finish; `progress(done, total)` is called in this process, in frames (`frames(job)`
    each). `work` must be a module-level function (the workers are spawned)."""
    total = sum(frames(j) for j in jobs)
    out: list[R] = []
    done = 0
    if progress:
        progress(0, total)
    if not jobs:
        return out
    workers = max(1, min(workers or os.cpu_count() or 1, len(jobs)))
    ctx = mp.get_context("spawn")
    with ctx.Pool(workers, initializer=_worker_init) as pool:  # leaving the block terminates the workers
        for n, result in pool.imap_unordered(_call, [(work, j, config, frames(j)) for j in jobs]):
            out.append(result)
            done += n
            if progress:
                progress(done, total)
    return out


def _worker_init() -> None:
    """Ctrl-C is the parent's to handle (it stops the pool); a worker just keeps quiet."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _call(args):
    work, job, config, n = args
    return n, work(job, config)
