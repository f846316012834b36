"""Helpers for the process pools (``ledgepose batch --workers``, ``train pose-verifier
--workers``)."""

from __future__ import annotations

import os
import threading
import time

__all__ = ["exit_with_parent"]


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
