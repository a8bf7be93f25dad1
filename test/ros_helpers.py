"""Helpers for tests over DDS: a private domain per test, node processes, waiting.

Every process started here gets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and
the test's own ROS_DOMAIN_ID, so tests neither leave the machine nor see
each other.
"""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def worker_domains() -> tuple:
    """Return ``(default, pool)``: this test process's default ROS_DOMAIN_ID and the
    domains its tests take one after another.

    Domains 1-101 are safe on Linux.  Under pytest-xdist (``make test`` runs two
    workers) each worker gets a pool of its own, so two tests running at once never
    share a domain, and a default of its own (57, 58, ...: what a process started
    without ``ros_env`` talks on) outside every pool.  A run without workers takes
    the whole range.
    """
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0")[2:])
    default = 57 + worker
    usable = [d for d in range(1, 102) if not 57 <= d < 57 + workers]
    return default, usable[worker::workers]


_pool = worker_domains()[1]
# spread by pid so that separate pytest sessions on one machine rarely meet
_domains = itertools.count((os.getpid() * 7) % len(_pool))


def next_domain() -> int:
    """A ROS_DOMAIN_ID no other test of this run uses at the same time."""
    return _pool[next(_domains) % len(_pool)]


def ros_env(domain: int) -> dict:
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain)
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "0"
    # every test has a domain of its own: bring-up's look for another system on its topics
    # (3 s by default, ~40 bring-ups in the suite) can be short; test_two_systems's
    # refusal test runs with the default
    env["TWOMR_FOREIGN_CHECK"] = "0.5"
    return env


def exe(name: str) -> str:
    path = BIN / name
    if not path.exists():
        raise RuntimeError(f"{path} missing: run `make venv` (pip install -e .) first")
    return str(path)


class Proc:
    """A node process whose output goes to a file the test can read."""

    def __init__(self, argv, domain, log_dir: Path, name: str, env=None):
        self.log_path = Path(log_dir) / f"{name}.log"
        self._fh = open(self.log_path, "w")
        self.p = subprocess.Popen(argv, env={**ros_env(domain), **(env or {})}, stdout=self._fh,
                                  stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def log(self) -> str:
        if not self._fh.closed:
            self._fh.flush()
        return self.log_path.read_text()

    def alive(self) -> bool:
        return self.p.poll() is None

    def stop(self, timeout=10.0) -> int:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)
            try:
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()
        self._fh.close()
        return self.p.returncode


def start_node(name, domain, log_dir, params=None, ros_args=(), extra_args=(), env=None):
    """Start a node executable; ``env`` adds variables to :func:`ros_env`'s."""
    argv = [exe(name), *extra_args, "--ros-args"]
    if params is not None:
        argv += ["--params-file", str(params)]
    argv += list(ros_args)
    return Proc(argv, domain, log_dir, name, env)


@contextmanager
def ros_node(domain: int, name: str = "test_peer"):
    """An rclpy node in its own context on ``domain``; yields ``(node, spin)``.

    ``spin(seconds, until=None)`` spins until the time is up or ``until()``.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node(name, context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)

    def spin(seconds: float, until=None) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
            if until is not None and until():
                return True
        return until() if until is not None else True

    try:
        yield node, spin
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _stat(pid) -> tuple:
    """``(state, ppid)`` of a process from /proc (OSError or IndexError when it is gone)."""
    with open(f"/proc/{pid}/stat") as fh:
        # comm, field 2, may hold spaces and ')': the state and ppid come after the last ')'
        state, ppid = fh.read().rsplit(")", 1)[1].split()[:2]
    return state, int(ppid)


def child_processes(pid: int) -> dict:
    """``{child pid: command line}`` of ``pid``'s live children, read from /proc.

    Not ``ps``: its output is cut at ``$COLUMNS`` when that is set, which hid the
    node names in long venv paths on CI.
    """
    kids = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            if _stat(entry)[1] != pid:
                continue
            with open(f"/proc/{entry}/cmdline", "rb") as fh:
                kids[int(entry)] = fh.read().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, IndexError, ValueError):
            continue                        # gone while we looked
    return kids


#: Set in every process the test session starts (inherited from os.environ).
SESSION_MARK = "TWOMR_TEST_SESSION"


def orphans_of_this_session() -> dict:
    """``{pid: command line}`` of processes this test session started that lost their parent.

    A process whose parent died is re-parented (to pid 1 or a subreaper) and
    nobody will stop it.  A node left so (its bring-up killed, and a Ctrl-C it
    never acted on) kept a core busy for the rest of a run once.  Every process
    the session starts carries :data:`SESSION_MARK` with the session's pid; an
    orphan is one whose parent is neither the session nor one of its processes.
    """
    session = os.environ.get(SESSION_MARK, "")
    mark = f"{SESSION_MARK}={session}".encode() + b"\0"
    ours = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/environ", "rb") as fh:
                if mark not in fh.read():
                    continue
            state, ppid = _stat(entry)
            if state == "Z":
                continue
            with open(f"/proc/{entry}/cmdline", "rb") as fh:
                args = fh.read().replace(b"\0", b" ").decode(errors="replace")
            ours[int(entry)] = (ppid, args)
        except (OSError, IndexError, ValueError):
            continue                        # gone, or not ours to read
    return {pid: args for pid, (ppid, args) in ours.items()
            if ppid not in ours and str(ppid) != session}


def stop_processes(pids, grace: float = 5.0) -> list:
    """SIGINT ``pids``, then SIGTERM, then SIGKILL what is still alive (as launch does).

    Waits up to ``grace`` [s] after each signal for the processes to go; returns
    the pids that needed SIGKILL.
    """
    def alive(p):
        try:
            return _stat(p)[0] != "Z"
        except (OSError, IndexError):
            return False
    left = [p for p in pids if alive(p)]
    for sig in (signal.SIGINT, signal.SIGTERM):
        for p in left:
            try:
                os.kill(p, sig)
            except ProcessLookupError:
                pass
        end = time.monotonic() + grace
        while left and time.monotonic() < end:
            time.sleep(0.05)
            left = [p for p in left if alive(p)]
        if not left:
            return []
    for p in left:
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass
    end = time.monotonic() + grace          # gone (or a zombie) once the kernel is done
    while time.monotonic() < end and any(alive(p) for p in left):
        time.sleep(0.05)
    return left


def node_children(pid: int):
    """``{node name: pid}`` of a bring-up's node processes (children of ``pid``)."""
    from twomr_control.parameters.table import NODES
    found = {}
    for kid, args in child_processes(pid).items():
        for n in NODES:
            if n in args:
                found[n] = kid
    return found


def stop_bringup(p: subprocess.Popen, timeout: float = 30.0) -> None:
    """Stop a ``twomr bringup`` a test started, and its nodes, whatever state it is in.

    SIGINT lets bring-up stop its nodes itself; if it does not end in time, its
    node processes are killed before it is, so none is left running on the
    test's domain (a leaked node made later tests there see "another system").
    """
    if p.poll() is not None:
        return
    kids = list(child_processes(p.pid))
    for k in kids:
        if _alive(k):
            os.kill(k, signal.SIGCONT)
    p.send_signal(signal.SIGINT)
    try:
        p.wait(timeout)
    except subprocess.TimeoutExpired:
        for k in kids:
            if _alive(k):
                os.kill(k, signal.SIGKILL)
        p.kill()
        p.wait()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
        return True
    except OSError:
        return False


@contextmanager
def cpu_hog(n: int = 2, bound: float = 300.0):
    """Keep ``n`` processes spinning on the CPU inside the block (a busy machine).

    Each ends by itself after ``bound`` seconds, whatever happens to the test,
    and is killed on the way out.
    """
    code = f"import time\nend = time.monotonic() + {bound}\nwhile time.monotonic() < end: pass"
    hogs = [subprocess.Popen([sys.executable, "-c", code]) for _ in range(n)]
    try:
        yield hogs
    finally:
        for h in hogs:
            h.kill()
            h.wait()


class Pauser(threading.Thread):
    """SIGSTOP a process for ``pause`` seconds, ``count`` times, at seeded random gaps.

    ``done`` counts the pauses made; the process is always continued, even when
    the thread is stopped early.
    """

    def __init__(self, pid: int, count: int, pause: float, seed: int = 0,
                 gaps=(0.05, 0.3)):
        super().__init__(daemon=True)
        import random
        self.pid, self.count, self.pause = pid, count, pause
        self.gaps = [random.Random(seed).uniform(*gaps) for _ in range(count)]
        self.done, self.stop = 0, threading.Event()

    def run(self):
        for gap in self.gaps:
            if self.stop.wait(gap):
                return
            try:
                os.kill(self.pid, signal.SIGSTOP)
                time.sleep(self.pause)
            except OSError:
                return
            finally:
                try:
                    os.kill(self.pid, signal.SIGCONT)
                except OSError:
                    pass
            self.done += 1


def service_answer(spin, request, what: str, wait: float = 20.0, tries: int = 3):
    """Send ``request()`` (a call returning a future) until it is answered; its result.

    A service client that has just matched its server can lose the first
    response (the server's response writer may not yet see the client's reader,
    more often on a busy machine), and the future then never completes.  The
    calls used here are idempotent (a query, or a change the node refuses), so
    one that gets no answer within ``wait`` seconds is sent again; after
    ``tries`` the assertion names ``what`` did not answer.
    """
    for _ in range(tries):
        fut = request()
        if spin(wait, until=fut.done):
            return fut.result()
    raise AssertionError(f"{what}: no answer to {tries} requests of {wait:g} s each")


def wait_for(pred, timeout: float, step: float = 0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return pred()


def wait_until_controlling(log: Path, proc, timeout: float = 120.0) -> bool:
    """Wait until a bring-up's log (its nodes' output) says the loop runs, or it exited.

    For tests that act on a running loop: a fixed sleep is outlasted by a slow
    start-up on a busy machine (discovery, the recorder's match, the unpause).
    """
    return wait_for(lambda: "controlling" in Path(log).read_text() or proc.poll() is not None,
                    timeout)


def write_params(path: Path, blocks: dict) -> Path:
    """A params file from ``{node: {key: value}}`` (values already YAML text)."""
    lines = []
    for node, kv in blocks.items():
        lines += [f"{node}:", "  ros__parameters:"] + [f"    {k}: {v}" for k, v in kv.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def odom_msg(stamp_ns: int, vx: float = 0.0, vy: float = 0.0, w: float = 0.0):
    """nav_msgs/Odometry stamped ``stamp_ns`` with body twist (vx, vy, w)."""
    from nav_msgs.msg import Odometry
    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 10 ** 9)
    m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.angular.z = vx, vy, w
    return m


def controller_peer(node, spin, on_voltages, depth=10):
    """Publishers of odom and cmd_vel (Twist) for a controller under test, and a
    wheel_voltages subscription; returns ``(odom_pub, cmd_pub)`` once both are matched."""
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray
    odom_pub = node.create_publisher(Odometry, "odom", 10)
    cmd_pub = node.create_publisher(Twist, "cmd_vel", 10)
    node.create_subscription(Float64MultiArray, "wheel_voltages",
                             lambda m: on_voltages(list(m.data)), depth)
    assert spin(15.0, until=lambda: odom_pub.get_subscription_count() > 0
                and cmd_pub.get_subscription_count() > 0), "controller not matched"
    spin(0.5)
    return odom_pub, cmd_pub
