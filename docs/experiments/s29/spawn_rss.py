"""Why the pipeline bench's peak RSS read its parent's: a parent holding 800 MiB spawns a
child (fork + exec, as the bench's `multiprocessing` "spawn" pool does); the child reports
`getrusage`'s ru_maxrss and /proc/self/status's VmHWM (Linux).

usage: python spawn_rss.py
"""

import multiprocessing as mp
import resource

import numpy as np


def child(_: int) -> tuple[int, int]:
    with open("/proc/self/status") as f:
        hwm = next(line for line in f if line.startswith("VmHWM")).split()[1]  # kB
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024, int(hwm) // 1024


if __name__ == "__main__":
    big = np.ones(800 * 2**20 // 8)
    with mp.get_context("spawn").Pool(1) as p:
        print("ru_maxrss MiB, VmHWM MiB in a spawned child:", p.map(child, [0]))
