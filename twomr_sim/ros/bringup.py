"""``twomr bringup``: start the three nodes as ``ros2 run`` would, without ``ros2 launch``.

Each node is its own process running the installed executable with
``--ros-args --params-file FILE`` (plus the overrides of
:func:`twomr_sim.system.plan`, validated before anything starts), so what
runs is exactly what ``ros2 run twomr <exe>`` starts.  Ctrl-C and SIGTERM
are forwarded; every child is stopped (SIGINT, then SIGTERM, then SIGKILL);
the exit status is non-zero if a node died.  With ``--record`` the topics of
the system are written to a bag from this process; the bag is finalized on
every way out but SIGKILL.

``duration`` is trajectory time in both modes: in lockstep the plant stops at
that simulated time; in real time the run ends ``duration`` seconds after the
first ``cmd_vel`` message (the profile's t = 0), so node start-up is not
counted.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time

from twomr_control.interfaces import expected_graph, resolved

from ..system import bag_custom_data, default_ros_env, node_commands, plan
from .session import private_node, stop_signals

STOP_GRACE = 5.0      # [s] from SIGINT to SIGTERM, and again to SIGKILL
MATCH_SETTLE = 1.0    # [s] after the recorder has matched every publisher


class Bringup:
    """Runs the nodes (and optionally a recorder) until the duration, a signal or a death.

    Raises :class:`twomr_control.config.ConfigError` for a bad params file or
    override and :class:`twomr_sim.ros.recorder.RecordError` for a bag target
    that cannot be written, both before anything starts.
    """

    def __init__(self, params, lockstep=False, duration=None, record=None, storage="mcap",
                 namespace="", extra=None, quiet=False):
        self.plan = plan(params, lockstep, duration, extra)
        self.scenario = self.plan.scenario
        self.overrides = self.plan.overrides
        self.lockstep, self.duration = lockstep, duration
        self.namespace = namespace.rstrip("/") if namespace not in ("", "/") else ""
        self.cmds = node_commands(self.plan, self.namespace)
        self.record, self.storage = record, storage
        self.quiet = quiet
        self.procs = {}
        self.stop_reason = None
        self.sim_time = 0.0
        self.profile_start = None        # real time: monotonic time of the first cmd_vel
        self.recorder = None
        self.spin_error = None
        if record is not None:
            from .recorder import check_target
            check_target(record)                         # refuse before anything runs

    # ---------------------------------------------------------------- ROS side
    def _start_ros(self, ctx, node):
        from rclpy.executors import SingleThreadedExecutor
        self.ctx, self.node = ctx, node
        if self.lockstep:
            from rosgraph_msgs.msg import Clock
            node.create_subscription(Clock, "/clock", self._on_clock, 10)
        elif self.duration is not None:
            from geometry_msgs.msg import Twist, TwistStamped
            stamped = self.scenario.trajectory["stamped"]
            node.create_subscription(TwistStamped if stamped else Twist,
                                     resolved("cmd_vel", self.namespace or "/"),
                                     self._on_cmd_vel, 10)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(node)
        self._ready = threading.Event()
        self.spin_error = None
        self.spin_thread = threading.Thread(target=self._spin, daemon=True)
        self.spin_thread.start()
        self._ready.wait()
        if self.spin_error is not None:
            raise self.spin_error

    def _spin(self):
        """Spin the ROS thread, which owns the recorder (sqlite3 objects stay in one thread)."""
        try:
            if self.record is not None:
                from .recorder import BagRecorder
                ns = self.namespace or "/"
                stamped = self.scenario.trajectory["stamped"]
                topics = sorted(expected_graph(ns, stamped_cmd_vel=stamped,
                                               lockstep=self.lockstep).items())
                self.recorder = BagRecorder(self.node, self.record, topics, self.storage,
                                            bag_custom_data(self.plan))
        except Exception as exc:
            self.spin_error = exc
            return
        finally:
            self._ready.set()
        try:
            while self.ctx.ok() and not self._spin_stop:
                self.executor.spin_once(timeout_sec=0.05)
        except Exception as exc:
            self.spin_error = exc
            self.stop_reason = self.stop_reason or f"recorder failed: {exc}"
        finally:
            if self.recorder is not None:
                self.recorder.close()

    def _on_clock(self, msg):
        self.sim_time = msg.clock.sec + msg.clock.nanosec * 1e-9

    def _on_cmd_vel(self, msg):
        if self.profile_start is None:
            self.profile_start = time.monotonic()

    def _stop_ros(self):
        """Stop the ROS thread, then the executor (before the node and context go)."""
        self._spin_stop = True
        if getattr(self, "spin_thread", None) is not None:
            self.spin_thread.join(timeout=30.0)
        if getattr(self, "executor", None) is not None and not self.spin_thread.is_alive():
            self.executor.shutdown(timeout_sec=1.0)

    def _paused_until_matched(self) -> tuple:
        """Nodes started paused while the recorder waits for their publishers.

        The plant, so no step is lost; in real time the trajectory too, so the
        profile does not run ahead of a plant that is not stepping yet (in
        lockstep it follows /clock, which the paused plant does not advance).
        """
        if self.recorder is None:
            return ()
        return ("plant_node",) if self.lockstep else ("plant_node", "trajectory_node")

    def _unpause_when_matched(self, timeout=30.0):
        """Wait until every recorded topic has its publisher, then unpause.

        DDS discovery between processes can take seconds; starting the
        simulation before the recorder sees every publisher would lose the
        first messages.
        """
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient
        deadline = time.monotonic() + timeout
        while self.stop_reason is None and not self.recorder.all_matched():
            if time.monotonic() > deadline:
                missing = ", ".join(self.recorder.unmatched())
                raise RuntimeError(f"recorder: no publisher for {missing} after {timeout:g} s")
            if any(p.poll() is not None for p in self.procs.values()):
                return
            time.sleep(0.05)
        # The recorder has seen every writer; the writers learn of the recorder's
        # readers in the same endpoint exchange, a moment later: give it that moment.
        time.sleep(MATCH_SETTLE)
        for name in self._paused_until_matched():     # the plant first: it must step
            client = AsyncParameterClient(self.node, f"{self.namespace}/{name}")
            while self.stop_reason is None and not client.wait_for_services(timeout_sec=0.5):
                if time.monotonic() > deadline:
                    raise RuntimeError(f"{name}'s parameter service did not appear")
            future = client.set_parameters([Parameter("paused", value=False)])
            while self.stop_reason is None and not future.done():
                time.sleep(0.01)

    # ------------------------------------------------------------ processes
    def _on_signal(self, name: str):
        self.stop_reason = self.stop_reason or name

    def _stop_children(self):
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            alive = [p for p in self.procs.values() if p.poll() is None]
            if not alive:
                return
            for p in alive:
                p.send_signal(sig)
            deadline = time.monotonic() + STOP_GRACE
            while time.monotonic() < deadline and any(p.poll() is None for p in alive):
                time.sleep(0.02)

    def _done(self) -> str | None:
        """Why the run is over by its duration, or None."""
        if self.duration is None:
            return None
        if self.lockstep:
            if self.sim_time >= self.duration:
                return f"sim time {self.sim_time:g} s reached"
        elif self.profile_start is not None and \
                time.monotonic() - self.profile_start >= self.duration:
            return f"{self.duration:g} s of the profile elapsed"
        return None

    def run(self) -> int:
        """Start, wait, stop; returns 0, or 1 if a node died (its name is printed)."""
        self._spin_stop = False
        env = default_ros_env()
        died = []
        t_start = time.monotonic()
        with stop_signals(self._on_signal), private_node("twomr_bringup") as (ctx, node):
            try:
                self._start_ros(ctx, node)
                out = subprocess.DEVNULL if self.quiet else None
                for name, argv in self.cmds.items():
                    if name in self._paused_until_matched():
                        argv = argv + ["-p", "paused:=true"]   # until the recorder is matched
                    self.procs[name] = subprocess.Popen(argv, env=env, stdout=out, stderr=out,
                                                        stdin=subprocess.DEVNULL)
                if self.recorder is not None:
                    self._unpause_when_matched()
                while self.stop_reason is None:
                    time.sleep(0.02)
                    for name, p in self.procs.items():
                        if p.poll() is not None:
                            died.append(f"{name} exited with status {p.returncode}")
                    done = "a node died" if died else self._done()
                    if done is not None:
                        self.stop_reason = self.stop_reason or done
                if self.recorder is not None and not died:
                    time.sleep(0.3)   # let the last messages of the final step arrive
            finally:
                self._stop_children()
                self._stop_ros()
        self.wall_time = time.monotonic() - t_start
        if not self.quiet:
            print(f"twomr bringup: stopped ({self.stop_reason}) after {self.wall_time:.1f} s",
                  file=sys.stderr)
        for d in died:
            print(f"twomr bringup: {d}", file=sys.stderr)
        if self.spin_error is not None:
            print(f"twomr bringup: recorder failed: {self.spin_error}", file=sys.stderr)
            return 1
        return 1 if died else 0
