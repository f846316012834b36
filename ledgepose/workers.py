"""Helpers for the process pools (``ledgepose batch --workers``, the trainers' ``--workers``)."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any

__all__ = ["exit_with_parent", "pin_to_cores", "spawn_map"]


def exit_with_parent(interval_s: float = 1.0) -> None:
    """In a pool worker: end this process once its parent is gone.

    A pool's workers wait on its task queue. When the parent alone is killed (a signal to
    its pid rather than to the process group, as Ctrl-C sends), nothing closes that queue
    and they would wait for ever, holding their memory (~0.5 GB each with the estimator).
    A daemon thread polls the parent's pid every ``interval_s`` seconds and ends the
    process (status 1) once it has changed, i.e. the worker was re-parented.
    """
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(interval_s)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def pin_to_cores(k: int, threads: int) -> None:
    """Pin this process to its own ``threads`` cores, the ``k``-th block of them (wrapping
    round), when the OS allows it and there are more cores than ``threads``; the benches'
    worker processes use it so that each of P processes has a core of its own."""
    if hasattr(os, "sched_setaffinity") and len(os.sched_getaffinity(0)) > threads:
        cores = sorted(os.sched_getaffinity(0))
        first = (k * threads) % len(cores)
        os.sched_setaffinity(0, (cores + cores)[first:first + threads])


def _one_thread_worker() -> None:
    """Initializer of :func:`spawn_map`'s workers: one torch and one OpenCV thread each, and
    the process ends with its parent."""
    import cv2
    import torch

    exit_with_parent()
    torch.set_num_threads(1)
    cv2.setNumThreads(1)


def _call(job: tuple[Callable[..., Any], tuple]) -> Any:
    fn, args = job
    return fn(*args)


def spawn_map(fn: Callable[..., Any], jobs: Iterable[tuple], workers: int) -> Iterator[Any]:
    """``fn(*job)`` for every job, in ``workers`` spawned processes of one thread each
    (spawned: forking after torch or onnxruntime have started threads can hang); the results
    come in job order, as each is ready, so the caller can report progress. ``fn`` must be
    a module-level function (it is pickled)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                             initializer=_one_thread_worker) as pool:
        yield from pool.map(_call, [(fn, tuple(job)) for job in jobs])
