"""exit_with_parent: a pool worker ends when its parent is killed alone (no process-group
signal), instead of waiting on the task queue for ever."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

_PARENT = textwrap.dedent("""
    import multiprocessing as mp, os, sys, time
    from concurrent.futures import ProcessPoolExecutor
    from ledgepose.workers import exit_with_parent

    if __name__ == "__main__":
        watch = sys.argv[1] == "watch"
        pool = ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"),
                                   initializer=exit_with_parent if watch else None,
                                   initargs=(0.2,) if watch else ())
        print(pool.submit(os.getpid).result(), flush=True)
        pool.submit(time.sleep, 60)  # the worker is busy, then waits for the next task
        time.sleep(60)
""")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (ended, not yet reaped by its new parent) counts as gone
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("watch", [True, False])
def test_worker_ends_with_its_killed_parent(tmp_path, watch):
    script = tmp_path / "parent.py"
    script.write_text(_PARENT)
    parent = subprocess.Popen([sys.executable, str(script), "watch" if watch else "plain"],
                              stdout=subprocess.PIPE, text=True)
    worker = int(parent.stdout.readline())
    try:
        os.kill(parent.pid, signal.SIGKILL)  # the parent alone, as `kill -9 PID` does
        parent.wait()
        deadline = time.time() + 3
        while _alive(worker) and time.time() < deadline:
            time.sleep(0.1)
        # with the watch the worker is gone in about its interval; without, it lingers
        assert _alive(worker) is (not watch)
    finally:
        if _alive(worker):
            os.kill(worker, signal.SIGKILL)
