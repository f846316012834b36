"""The merge before this session's change (OLD.py: `git show 7cb83b4:geometry/merge.py`)
against the installed one on captured segments (`capture_segments.py`): the same lines,
and the time for all of them, best of 5, interleaved.

usage: python merge_cost.py OLD.py SEGMENTS.npz
"""

from __future__ import annotations

import importlib.util
import sys
import time

import numpy as np
from ledgepose.geometry import merge as new


def main() -> None:
    spec = importlib.util.spec_from_file_location("old_merge", sys.argv[1])
    old = importlib.util.module_from_spec(spec)
    sys.modules["old_merge"] = old  # dataclasses look their module up
    spec.loader.exec_module(old)
    z = np.load(sys.argv[2])
    caps = [z[k] for k in z.files]
    for c in caps:
        np.testing.assert_array_equal(old.merge_segments(c), new.merge_segments(c))
    ms = {"old": [], "new": []}
    for _ in range(5):
        for name, mod in (("old", old), ("new", new)):
            t = time.perf_counter()
            for c in caps:
                mod.merge_segments(c)
            ms[name].append(1e3 * (time.perf_counter() - t))
    print(f"{len(caps)} crops, the same lines; all merges, best of 5: old "
          f"{min(ms['old']):.1f} ms, new {min(ms['new']):.1f} ms")


if __name__ == "__main__":
    main()
