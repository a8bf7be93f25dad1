"""matplotlib's pyplot on the Agg backend: every twomr figure is a PNG file, none is shown.

Every module that draws takes pyplot from :func:`pyplot`, which selects the
Agg backend before the first import (no display is needed, on a robot or in CI).
A study's figures are jobs ``(function, args)`` that each write one file:
:func:`draw` runs them in this process, or in :class:`FigureWorkers`, processes
started before the study that import pyplot while it runs and then draw the
figures side by side.
"""

from __future__ import annotations

__all__ = ["FigureWorkers", "draw", "pyplot"]


def pyplot():
    """Return ``matplotlib.pyplot`` with the Agg backend selected."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


class FigureWorkers:
    """``n`` processes that import pyplot at once and draw the jobs given to :meth:`draw`.

    Start them before the work that makes the figures' data: their import of
    pyplot (0.3-0.5 s here) then overlaps that work, and the figures are drawn
    in parallel.  They are forked (before the caller starts any thread of its
    own), ignore Ctrl-C (the caller's ``with`` block stops them) and are
    stopped on leaving the block, on an error at once.
    """

    def __init__(self, n: int = 2):
        import multiprocessing as mp
        import signal
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            self._pool = mp.get_context("fork").Pool(max(1, n), initializer=pyplot)
        finally:
            signal.signal(signal.SIGINT, old)

    def __enter__(self) -> "FigureWorkers":
        return self

    def __exit__(self, kind, value, tb) -> None:
        if kind is None:
            self._pool.close()
        else:
            self._pool.terminate()
        self._pool.join()

    def draw(self, jobs: list) -> None:
        """Run every ``(function, args)`` job; re-raise the first one's error, if any."""
        pending = [self._pool.apply_async(fn, args) for fn, args in jobs]
        for p in pending:
            p.get()


def draw(jobs: list, workers: FigureWorkers | None = None) -> None:
    """Run the figure jobs ``[(function, args)]`` in ``workers``, or here when None."""
    if workers is not None:
        workers.draw(jobs)
        return
    for fn, args in jobs:
        fn(*args)
