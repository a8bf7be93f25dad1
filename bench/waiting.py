"""Waiting in the benchmarks: on conditions, with bounds sized for a loaded 2-core machine.

A benchmark's helper process may be slow to start, to match or to stop when the
machine does other things (a compile, a test suite).  These helpers wait on a
condition, not a fixed time, say which condition failed when one does, and
never leave a helper process running.
"""

from __future__ import annotations

import subprocess
import time

#: [s] to wait for DDS discovery (a subscriber matched, a publisher seen) under load.
MATCH_BOUND = 120.0
#: [s] a helper process gets to exit after SIGTERM before it is killed.
STOP_GRACE = 30.0


def wait_until(executor, conditions: dict, bound: float = MATCH_BOUND) -> None:
    """Spin ``executor`` until every ``{name: predicate}`` holds; RuntimeError names the rest."""
    end = time.monotonic() + bound
    while time.monotonic() < end:
        if all(pred() for pred in conditions.values()):
            return
        executor.spin_once(timeout_sec=0.05)
    missing = [name for name, pred in conditions.items() if not pred()]
    if missing:
        raise RuntimeError(f"after {bound:g} s still not: " + "; ".join(missing))


def stop(procs, grace: float = STOP_GRACE) -> None:
    """SIGTERM each helper, wait up to ``grace`` seconds for all, SIGKILL what is left."""
    for p in procs:
        if p.poll() is None:
            p.terminate()
    end = time.monotonic() + grace
    for p in procs:
        try:
            p.wait(timeout=max(0.0, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


__all__ = ["MATCH_BOUND", "STOP_GRACE", "stop", "wait_until"]
