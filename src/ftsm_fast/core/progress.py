"""Say so when a first use compiles: a block that runs longer than a moment announces itself.

Numba compiles a model's kernels and the closed loop on their first call, the C compiler builds
``py_call``'s extension on its first use; each is cached afterwards, and the first use of a
7-joint robot can take a minute. :func:`announced` prints one line on stderr when its block is
still running after ``after`` seconds (a cached call returns long before and prints nothing),
and how long it took when it ends.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def announced(what: str, after: float = 2.0, cached: bool = True) -> Iterator[None]:
    """Run the block; if it takes longer than ``after`` s, say on stderr that ``what`` is being
    compiled ("first use, cached afterwards" when ``cached``) and, at its end, in how many
    seconds."""
    start = time.perf_counter()
    said = threading.Event()

    def say() -> None:
        said.set()
        note = " (first use, cached afterwards)" if cached else ""
        print(f"compiling {what}{note}…", file=sys.stderr, flush=True)

    timer = threading.Timer(after, say)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        timer.join()  # an announcement already under way is printed before its end line
        if said.is_set():
            print(f"… {what}: {time.perf_counter() - start:.1f} s", file=sys.stderr, flush=True)
