"""The node processes of a bring-up: start them, notice a death, stop them all.

Pure module (standard library): each node is its own process running the
installed executable, as ``ros2 run`` starts it.  Stopping sends SIGINT,
then SIGTERM, then SIGKILL, each after :data:`STOP_GRACE` seconds, and
SIGCONT with each so that a stopped (SIGSTOP) node sees the signal.
"""

from __future__ import annotations

import signal
import subprocess
import time

STOP_GRACE = 5.0      # [s] from SIGINT to SIGTERM, and again to SIGKILL
#: The return code of a node its own shutdown deadline ended (its DDS teardown hung):
#: killed by twomr_control.ros.node_process.SHUTDOWN_OVERRAN (a test holds them equal).
OVERRAN = -signal.SIGALRM
#: The return code of a node that the stop's SIGINT reached while it was still being
#: built (before it spins): twomr_control.ros.node_process ends it so, 128 + SIGINT.
INTERRUPTED = 128 + signal.SIGINT
#: The return code of a node the stop's SIGINT reached before Python ran any of its
#: code (still importing): SIGINT's own action ended it, as asked.
KILLED_BY_STOP = -signal.SIGINT
#: The return codes of a node that stopped as the stop asked (after :meth:`NodeProcesses.stop`).
STOPPED_AS_ASKED = (0, INTERRUPTED, KILLED_BY_STOP, OVERRAN)


def process_state(pid: int) -> str:
    """``R``, ``S``, ``T`` (stopped), ``Z``... from /proc, or ``?``."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return "?"


def death_lines(dead: dict) -> list:
    """``"<name> exited with status N"`` per entry of ``{name: return code}``."""
    return [f"{name} exited with status {status}" for name, status in dead.items()]


class NodeProcesses:
    """The running nodes, by name."""

    def __init__(self, env: dict, quiet: bool):
        self.env, self.quiet = env, quiet
        self.procs = {}            #: node name -> subprocess.Popen
        self.started_at = None     #: monotonic time the last node was started [s]

    def start(self, commands: dict) -> None:
        """Start ``{name: argv}``, output to this terminal unless quiet."""
        out = subprocess.DEVNULL if self.quiet else None
        for name, argv in commands.items():
            self.procs[name] = subprocess.Popen(argv, env=self.env, stdout=out, stderr=out,
                                                stdin=subprocess.DEVNULL)
        self.started_at = time.monotonic()

    def any_exited(self) -> bool:
        """Tell whether a node has exited."""
        return any(p.poll() is not None for p in self.procs.values())

    def deaths(self, failed_only: bool = False) -> list:
        """``"<name> exited with status N"`` for each node that has exited.

        ``failed_only``: only those that failed (after :meth:`stop`: a node
        stopped cleanly exits 0, or :data:`INTERRUPTED` when the SIGINT came while
        it was starting, on a busy machine, or :data:`KILLED_BY_STOP` when it came
        while the interpreter was still importing; one that crashed, or needed SIGTERM or
        SIGKILL, does not; one whose teardown overran its own deadline,
        :meth:`overran`, did stop as asked and is not counted).
        """
        return death_lines(self.dead(failed_only))

    def dead(self, failed_only: bool = False) -> dict:
        """``{name: return code}`` of the nodes :meth:`deaths` names (the same filter)."""
        return {name: p.returncode for name, p in self.procs.items()
                if p.poll() is not None
                and not (failed_only and p.returncode in STOPPED_AS_ASKED)}

    def overran(self) -> list:
        """Return the nodes their own shutdown deadline ended (return code :data:`OVERRAN`)."""
        return [name for name, p in self.procs.items() if p.poll() == OVERRAN]

    def held(self) -> list:
        """Return the nodes the kernel holds stopped (state T: SIGSTOP)."""
        return [name for name, p in self.procs.items() if process_state(p.pid) == "T"]

    def stop(self) -> None:
        """Stop every node still running: SIGINT, then SIGTERM, then SIGKILL."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            alive = [p for p in self.procs.values() if p.poll() is None]
            if not alive:
                return
            for p in alive:
                p.send_signal(sig)
                p.send_signal(signal.SIGCONT)      # a stopped (SIGSTOP) node must see it
            deadline = time.monotonic() + STOP_GRACE
            while time.monotonic() < deadline and any(p.poll() is None for p in alive):
                time.sleep(0.02)


__all__ = ["INTERRUPTED", "KILLED_BY_STOP", "NodeProcesses", "OVERRAN", "STOPPED_AS_ASKED",
           "STOP_GRACE", "death_lines", "process_state"]
