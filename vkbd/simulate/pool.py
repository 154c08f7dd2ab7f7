"""Worker processes for simulation that end with their parent and leave Ctrl-C to it.

A process pool's workers otherwise outlive a killed parent (each holds both ends of the task pipe, so
none ever reads end-of-file) and catch Ctrl-C themselves (a traceback each, and a shutdown that waits
for the chunks in flight). Here the workers start with SIGINT ignored, ask the kernel to kill them when
their parent dies (Linux; elsewhere a thread watches the parent), and report progress through a queue
while a chunk runs; the parent kills them at once when it is interrupted.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from queue import Empty
from typing import Callable

_progress_queue = None  # in a worker: where `report` sends progress


def _die_with_parent(parent_pid: int, queue) -> None:
    """Pool initializer: end when the parent ends, however it ends."""
    global _progress_queue
    _progress_queue = queue
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes

        PR_SET_PDEATHSIG = 1
        if ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL) != 0:
            raise OSError
    except (OSError, AttributeError):
        def watch() -> None:
            while os.getppid() == parent_pid:
                time.sleep(0.5)
            os._exit(1)

        threading.Thread(target=watch, daemon=True).start()
    if os.getppid() != parent_pid:  # the parent died before the kernel was asked
        os._exit(1)


def report(n: int) -> None:
    """Called in a worker: n more units of work done (a no-op outside a pool)."""
    if _progress_queue is not None:
        _progress_queue.put(n)


def run_in_pool(fn: Callable, tasks: list, workers: int, progress: Callable[[int], None] | None = None) -> list:
    """fn(task) for every task on `workers` spawned processes, results in task order. `progress(n)` is
    called in this process for everything the workers `report`. On KeyboardInterrupt the workers are
    killed before it propagates."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    queue = ctx.SimpleQueue()
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None  # children start ignoring it
    try:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_die_with_parent,
                                   initargs=(os.getpid(), queue))
        futures = [pool.submit(fn, t) for t in tasks]  # spawns the workers
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    try:
        pending = set(futures)
        while pending:
            _, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            _drain(queue, progress)
        _drain(queue, progress)
        results = [f.result() for f in futures]
    except BaseException:
        for p in list(getattr(pool, "_processes", {}).values()):  # the executor keeps no public handle
            p.kill()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    return results


def _drain(queue, progress) -> None:
    try:
        while not queue.empty():
            n = queue.get()
            if progress:
                progress(n)
    except (Empty, OSError, EOFError):
        pass
