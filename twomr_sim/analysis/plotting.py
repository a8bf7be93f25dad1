"""matplotlib's pyplot on the Agg backend: every twomr figure is a PNG file, none is shown.

Every module that draws takes pyplot from :func:`pyplot`, which selects the
Agg backend before the first import (no display is needed, on a robot or in CI).
A study's figures are jobs ``(function, args)`` that each write one file:
:func:`draw` runs them in this process, or in :class:`FigureWorkers`, processes
started before the study that import pyplot while it runs and then draw the
figures side by side.
"""

from __future__ import annotations

__all__ = ["FigureWorkers", "WorkerDied", "draw", "pyplot"]


def pyplot():
    """Return ``matplotlib.pyplot`` with the Agg backend selected."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


class WorkerDied(RuntimeError):
    """A figure worker ended before it answered (killed, or out of memory)."""


def _first_figure(plt) -> None:
    """Draw a small figure into memory: the fonts, mathtext and PNG writer load now.

    A process's first figure costs 0.1-0.2 s more than the next (fonts,
    mathtext's parser for a log axis' 10^n labels); a worker pays it while the
    study runs.
    """
    import io
    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot([1.0, 10.0], [1.0, 10.0], ".")
    ax.set_yscale("log")
    ax.set_title("t")
    fig.savefig(io.BytesIO(), format="png", dpi=20)
    plt.close(fig)


def _serve(conn, parent_ends=()) -> None:
    """Serve as a figure worker: pyplot first, then each job ``conn`` sends, answered.

    ``parent_ends``: the parent's ends of the pipes, inherited by the fork; closed
    here, so that the parent closing its own is an end of file for its worker.
    """
    import traceback
    for end in parent_ends:
        end.close()
    try:
        _first_figure(pyplot())
    except Exception:            # noqa: BLE001 - the first job raises it where it is seen
        pass
    while True:
        try:
            fn, args = conn.recv()
        except (EOFError, OSError):          # the parent closed its end, or died
            return
        try:
            fn(*args)
            answer = None
        except Exception as exc:            # noqa: BLE001 - it is re-raised in the parent
            answer = (exc, traceback.format_exc())
        try:
            conn.send(answer)
        except Exception:                   # noqa: BLE001 - an error that cannot be pickled
            conn.send((RuntimeError(f"{type(answer[0]).__name__}: {answer[0]}"), answer[1]))


class FigureWorkers:
    """``n`` processes that import pyplot at once and draw the jobs given to :meth:`draw`.

    Start them before the work that makes the figures' data: their import of
    pyplot (0.3-0.5 s here) then overlaps that work, and the figures are drawn
    in parallel.  They are forked: create them before starting threads of your
    own.  They ignore Ctrl-C (the caller's ``with`` block stops them) and end
    with the block: at once on an error, or when their parent dies (their pipe
    closes).
    A worker that dies under a job raises :class:`WorkerDied`.
    """

    def __init__(self, n: int = 2):
        import multiprocessing as mp
        import signal
        ctx = mp.get_context("fork")
        self._workers = []
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)     # inherited by the workers
        try:
            for _ in range(max(1, n)):
                here, there = ctx.Pipe()
                ends = (*[c for _, c in self._workers], here)
                proc = ctx.Process(target=_serve, args=(there, ends), daemon=True,
                                   name="twomr-figures")
                proc.start()
                there.close()
                self._workers.append((proc, here))
        except BaseException:
            self._stop(at_once=True)
            raise
        finally:
            signal.signal(signal.SIGINT, old)

    def __enter__(self) -> "FigureWorkers":
        return self

    def __exit__(self, kind, value, tb) -> None:
        self._stop(at_once=kind is not None)

    def _stop(self, at_once: bool) -> None:
        for proc, conn in self._workers:
            conn.close()                     # an idle worker then returns
            if at_once:
                proc.terminate()
        for proc, _ in self._workers:
            proc.join(5.0)
            if proc.is_alive():
                proc.kill()
                proc.join()
        self._workers = []

    def draw(self, jobs: list) -> None:
        """Run every ``(function, args)`` job, one at a time per worker.

        Re-raises the first job's error (with the worker's traceback as a note)
        once the others are done.
        """
        from multiprocessing.connection import wait
        todo, idle, busy, error = list(jobs), list(self._workers), {}, None
        while todo or busy:
            if todo and not idle and not busy:
                raise WorkerDied("every figure worker has ended")
            while todo and idle:
                proc, conn = idle.pop()
                conn.send(todo.pop(0))
                busy[conn] = proc
            sentinels = {proc.sentinel: conn for conn, proc in busy.items()}
            for ready in wait([*busy, *sentinels]):
                conn = sentinels.get(ready, ready)
                if conn not in busy:                 # its answer was read this round
                    continue
                proc = busy.pop(conn)
                try:
                    if ready is not conn and not conn.poll():
                        raise EOFError
                    answer = conn.recv()
                except (EOFError, OSError):
                    proc.join(1.0)
                    raise WorkerDied(f"a figure worker ended with exit code {proc.exitcode} "
                                     "while drawing") from None
                if proc.is_alive():
                    idle.append((proc, conn))
                if answer is not None and error is None:
                    error = answer
        if error is not None:
            exc, where = error
            exc.add_note("in a figure worker:\n" + where.rstrip())
            raise exc


def draw(jobs: list, workers: FigureWorkers | None = None) -> None:
    """Run the figure jobs ``[(function, args)]`` in ``workers``, or here when None."""
    if workers is not None:
        workers.draw(jobs)
        return
    for fn, args in jobs:
        fn(*args)
