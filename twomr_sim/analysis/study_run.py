"""A Monte-Carlo study's runs: the drawn table simulated by every controller, in batches.

Pure module (numpy; multiprocessing, and Dask or tqdm when asked for and
installed).  The runs go to :func:`twomr_sim.engine.batch.simulate_batch`: the
compiled engine on threads in this process, or the numpy one in chunks in
worker processes, or chunks on a Dask cluster; each run is integrated with its
own RK4 step, so the results do not depend on the split.
"""

from __future__ import annotations

import math
import sys

from ..engine import batch_jit
from ..engine.batch import run_metrics, simulate_batch
from ..engine.simulator import ideal_path

__all__ = ["DASK_CONNECT_TIMEOUT", "chunks", "run_study"]


def _job(args):
    """Simulate one chunk: ``(controller, start, per-run results)`` (a worker's or Dask's)."""
    scenario, controller, table, start, n, ideal_end, engine = args
    b = simulate_batch(scenario, controller, table, n, ideal_end=ideal_end,
                       t_end=scenario.trajectory["duration"], engine=engine)
    rows = [run_metrics(b, r) for r in range(n)]
    for r, m in enumerate(rows):
        m["final_pose"] = (float(b["final_x"][r]), float(b["final_y"][r]),
                           float(b["final_theta"][r]))
        a = b["a_hat_w_max"]
        m["a_hat_w_max"] = None if a is None else float(a[r])
    return controller, start, rows


def chunks(table: dict, runs: int, size: int):
    """``(start, n, sub-table)`` slices of the run table."""
    for start in range(0, runs, size):
        n = min(size, runs - start)
        yield start, n, {k: v[start:start + n] for k, v in table.items()}


class _Progress:
    """A tqdm bar on a terminal, else one plain line per finished chunk."""

    def __init__(self, total: int, stream=None):
        self.stream = stream or sys.stderr
        self.total, self.done, self.bar = total, 0, None
        if getattr(self.stream, "isatty", lambda: False)():
            try:
                from tqdm import tqdm
                self.bar = tqdm(total=total, unit="run", file=self.stream)
            except ImportError:
                pass

    def update(self, n: int, what: str) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
        else:
            print(f"montecarlo: {self.done}/{self.total} runs done ({what})",
                  file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


#: How long to wait for a Dask scheduler before giving up [s].
DASK_CONNECT_TIMEOUT = 10


def _pool(n: int):
    """Start a spawn pool of ``n`` workers that leave Ctrl-C to this process.

    A terminal's Ctrl-C reaches the whole process group; a worker still
    importing numpy would print a KeyboardInterrupt traceback.  The workers
    are started with SIGINT ignored (inherited across exec, and Python keeps
    an ignored SIGINT ignored); the parent stops the pool on its own
    KeyboardInterrupt.
    """
    import multiprocessing as mp
    import signal
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        return mp.get_context("spawn").Pool(n)
    finally:
        signal.signal(signal.SIGINT, old)


def run_study(scenario, controllers, table: dict, runs: int, workers: int = 1,
              dask_address: str | None = None, progress_stream=None,
              engine: str | None = None, ideal_end=None) -> dict:
    """Simulate every run with every controller: ``{controller: [metrics per run]}``.

    ``engine``: ``numba`` or ``numpy`` (None: :func:`twomr_sim.engine.batch_jit.engine`).
    The compiled engine runs each controller's runs in this process on
    ``workers`` threads; the numpy one splits them into ``workers`` chunks in a
    process pool; Dask gets ``workers`` chunks either way.  Each run is
    integrated with its own RK4 step, so the results do not depend on the split.
    ``ideal_end``: the scenario's :func:`ideal_path` end, when the caller has it
    (``--margin`` runs one scenario at every level).
    """
    engine = engine or batch_jit.engine()
    end = ideal_path(scenario)[2] if ideal_end is None else ideal_end
    threaded = engine == "numba" and not dask_address
    if threaded:
        batch_jit.set_threads(workers)
    size = runs if threaded else max(1, math.ceil(runs / max(1, workers)))
    jobs = [(scenario, c, sub, start, n, end, engine) for c in controllers
            for start, n, sub in chunks(table, runs, size)]
    results = {c: [None] * runs for c in controllers}
    prog = _Progress(runs * len(controllers), progress_stream)

    def take(res):
        c, start, rows = res
        results[c][start:start + len(rows)] = rows
        prog.update(len(rows), c)

    try:
        if dask_address:
            from dask.distributed import Client, as_completed
            with Client(dask_address, timeout=DASK_CONNECT_TIMEOUT) as client:
                for fut in as_completed(client.map(_job, jobs, pure=False)):
                    take(fut.result())
        elif threaded or workers <= 1 or len(jobs) == 1:
            for j in jobs:
                take(_job(j))
        else:
            with _pool(min(workers, len(jobs))) as pool:
                for res in pool.imap_unordered(_job, jobs):
                    take(res)
    finally:
        prog.close()
    return results
