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

import os
import signal
import subprocess
import struct
import sys
import threading
import time

from twomr_control.interfaces import expected_graph, resolved
from twomr_control.params import NODES
from twomr_control.ros.node_common import OBSERVER_NODES, endpoint_node

from ..system import bag_custom_data, default_ros_env, node_commands, plan
from .recorder import message_class
from .session import MATCH_SETTLE, private_node, stop_signals

STOP_GRACE = 5.0      # [s] from SIGINT to SIGTERM, and again to SIGKILL
#: [s] of discovery before the nodes start, to see another system on our topics
FOREIGN_CHECK = 2.0
#: [s] wall of a quiet /clock after which bring-up starts timing the other topics
QUIET = 1.0
#: lockstep without recording: how often bring-up looks at /clock [s]
POLL = 0.05
#: [s] wall: lockstep must publish its first /clock within this after the nodes start
START_TIMEOUT = 60.0
#: Topics several systems share by design: never a sign of a foreign system.
SHARED = ("/diagnostics",)


class ForeignSystemError(RuntimeError):
    """Another system publishes on this system's topics (or drives wheel_voltages)."""


def process_state(pid: int) -> str:
    """``R``, ``S``, ``T`` (stopped), ``Z``... from /proc, or ``?``."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return "?"


class Bringup:
    """Runs the nodes (and optionally a recorder) until the duration, a signal or a death.

    Raises :class:`twomr_control.config.ConfigError` for a bad params file or
    override and :class:`twomr_sim.ros.recorder.RecordError` for a bag target
    that cannot be written, both before anything starts.
    """

    def __init__(self, params, lockstep=False, duration=None, record=None, storage="mcap",
                 namespace="", extra=None, quiet=False, stall_timeout=5.0, nodes=None):
        self.plan = plan(params, lockstep, duration, extra)
        #: the nodes to start: all three, or (twomr excite) all but the plant, whose
        #: place a running driver takes
        self.nodes = tuple(NODES) if nodes is None else tuple(nodes)
        if lockstep and "plant_node" not in self.nodes:
            raise ValueError("lockstep needs the simulated plant (it publishes /clock)")
        self.stall_timeout = stall_timeout
        self.scenario = self.plan.scenario
        self.overrides = self.plan.overrides
        self.lockstep, self.duration = lockstep, duration
        self.namespace = namespace.rstrip("/") if namespace not in ("", "/") else ""
        self.cmds = {n: argv for n, argv in node_commands(self.plan, self.namespace).items()
                     if n in self.nodes}
        self.record, self.storage = record, storage
        self.quiet = quiet
        self.procs = {}
        self.stop_reason = None
        self.sim_time = 0.0
        self.profile_start = None        # real time: monotonic time of the first cmd_vel
        self.recorder = None
        self.spin_error = None
        self.arrivals = {}               # lockstep: topic -> monotonic time of the last one
        self.clock_seen = None           # lockstep: monotonic time sim time last changed
        self.first_step = None           # lockstep: (sim time, monotonic) of the first step
        self.node_name = f"twomr_bringup_{os.getpid()}"
        self.topics = expected_graph(self.namespace or "/",
                                     stamped_cmd_vel=self.scenario.trajectory["stamped"],
                                     lockstep=lockstep)
        if record is not None:
            from .recorder import check_target
            check_target(record)                         # refuse before anything runs

    # ---------------------------------------------------------------- ROS side
    def _start_ros(self, ctx, node):
        from rclpy.executors import SingleThreadedExecutor
        self.ctx = ctx                   # (self.node is set by run, before the look)
        self._poll = None
        if self.lockstep and self.record is None:
            # sim time for the stall watch and the step rate, not for every step: the
            # latest /clock only (depth 1), taken 20 times a second (_spin), so this
            # process does not wake for each of the plant's steps
            from rclpy.qos import DurabilityPolicy, QoSProfile
            from rosgraph_msgs.msg import Clock
            # transient local, as the plant offers it: a late match (discovery on a
            # busy machine can outlast a short run) still brings the final time
            node.create_subscription(Clock, "/clock", self._on_clock, QoSProfile(
                depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
            self._poll = POLL
        if self.lockstep:
            # (recording: the recorder's own /clock subscription tells the time, _spin)
            # the subscriptions that tell a stall's cause are made only once /clock has
            # been quiet for a while (_watch_arrivals): on every step they would cost
            # this process three callbacks, a fifth of the lockstep rate on two cores
            self._arrival_subs = None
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
                taps = {"/clock": self._on_clock_cdr} if self.lockstep else None
                self.recorder = BagRecorder(self.node, self.record, sorted(self.topics.items()),
                                            self.storage,
                                            bag_custom_data(self.plan, self.namespace), taps)
        except Exception as exc:
            self.spin_error = exc
            return
        finally:
            self._ready.set()
        try:
            while self.ctx.ok() and not self._spin_stop:
                if self._poll is None:
                    self.executor.spin_once(timeout_sec=0.05)
                else:
                    for _ in range(10):    # what is there now, then sleep
                        self.executor.spin_once(timeout_sec=0.0)
                    time.sleep(self._poll)
                if self.lockstep:
                    quiet = self._quiet()
                    if self._arrival_subs is None and quiet > QUIET:
                        self._watch_arrivals()
                    elif self._arrival_subs and quiet < 0.1:    # stepping again
                        for sub in self._arrival_subs:
                            self.node.destroy_subscription(sub)
                        self._arrival_subs = None
        except Exception as exc:
            self.spin_error = exc
            self.stop_reason = self.stop_reason or f"recorder failed: {exc}"
        finally:
            if self.recorder is not None:
                self.recorder.close()

    def _quiet(self) -> float:
        """Wall seconds since /clock last moved (or since the nodes started) [s]."""
        since = self.clock_seen if self.clock_seen is not None else getattr(self, "t_nodes", None)
        return 0.0 if since is None else time.monotonic() - since

    def _watch_arrivals(self) -> None:
        """Subscribe to odom, wheel_voltages and cmd_vel to time their arrivals (spin thread).

        A stalled plant resends its odometry every ``lockstep_resend_period``, so
        what still arrives after the stall began says which node is silent.
        """
        self._arrival_subs = []
        for key in ("odom", "wheel_voltages", "cmd_vel"):
            name = resolved(key, self.namespace or "/")
            self._arrival_subs.append(self.node.create_subscription(
                message_class(self.topics[name]), name,
                lambda _raw, n=name: self.arrivals.__setitem__(n, time.monotonic()),
                10, raw=True))

    def _on_clock(self, msg):
        self._clock_at(msg.clock.sec, msg.clock.nanosec)

    def _on_clock_cdr(self, data: bytes) -> None:
        """Take sim time from the recorder's tap on /clock (``Time`` after the CDR header)."""
        self._clock_at(*struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4))

    def _clock_at(self, sec: int, nanosec: int) -> None:
        t = sec + nanosec * 1e-9
        if t != self.sim_time or self.clock_seen is None:
            self.clock_seen = time.monotonic()
            if self.first_step is None and t > 0.0:
                self.first_step = (t, self.clock_seen)
        self.sim_time = t

    def step_rate(self) -> float | None:
        """Lockstep: simulated steps per wall second from the first step to the last [1/s]."""
        if self.first_step is None or self.clock_seen is None:
            return None
        t0, w0 = self.first_step
        wall = self.clock_seen - w0
        period = self.scenario.plant["step_period"]
        return (self.sim_time - t0) / period / wall if wall > 0 else None

    # ------------------------------------------------------- other systems
    def _ours(self, info) -> bool:
        return info.node_name == self.node_name

    def foreign_endpoints(self, started: bool) -> list:
        """``[(topic, "publisher" | "subscriber", node)]`` of another system on our topics.

        Before the nodes start, any publisher on our topics is foreign, and so is a
        subscriber of wheel_voltages (our controller would drive someone's motors);
        listeners (rqt, ros2 topic echo, recorders) are not. Once they run, a
        second publisher of a topic that has one is.
        """
        found = []
        driver = "plant_node" not in self.nodes     # a driver's odom and its reader are expected
        for topic in self.topics:
            if topic in SHARED or (driver and topic.endswith("/odom")):
                continue
            pubs = [i for i in self.node.get_publishers_info_by_topic(topic)
                    if not self._ours(i)]
            if (started and len(pubs) > 1) or (not started and pubs):
                found += [(topic, "publisher", endpoint_node(i)) for i in pubs]
            if not started and not driver and topic.endswith("/wheel_voltages"):
                # a reader of wheel_voltages may be a driver (our controller would drive
                # its motors); a recorder is not (another run's bring-up, ros2 bag)
                found += [(topic, "subscriber", endpoint_node(i))
                          for i in self.node.get_subscriptions_info_by_topic(topic)
                          if not self._ours(i) and not i.node_name.startswith(OBSERVER_NODES)]
        return found

    def _refuse_foreign(self, started: bool, name_wait: float = 2.0) -> None:
        """Raise :class:`ForeignSystemError` naming another system's endpoint, if any.

        Discovery brings endpoints before their node names; when only unnamed
        ones are seen, the graph is read again for up to ``name_wait`` seconds so
        the message can name the other node.
        """
        found = self.foreign_endpoints(started)
        end = time.monotonic() + name_wait
        while found and all("_NODE_NAME_UNKNOWN_" in f[2] for f in found) and \
                time.monotonic() < end:
            time.sleep(0.1)
            found = self.foreign_endpoints(started) or found
        if found:
            # named ones first, publishers (the other system's nodes) before readers
            found.sort(key=lambda f: ("_NODE_NAME_UNKNOWN_" in f[2], f[1] != "publisher"))
            topic, kind, who = found[0]
            more = f" (and {len(found) - 1} more endpoint(s))" if len(found) > 1 else ""
            what = "another system is on this run's topics" if not started else \
                "a second publisher appeared on this run's topics"
            raise ForeignSystemError(
                f"{what}: {kind} {who} on {topic}{more}; on one ROS_DOMAIN_ID "
                "(now " + os.environ.get("ROS_DOMAIN_ID", "0") + ") give each system its "
                "own --namespace or domain, or stop the other one")

    # --------------------------------------------------------------- stalls
    def _stalled(self) -> str | None:
        """Lockstep: why simulated time stopped advancing, or None while it moves."""
        now = time.monotonic()
        if self.clock_seen is None:
            if now - self.t_nodes < START_TIMEOUT:
                return None
            since, what = self.t_nodes, "lockstep did not start"
        elif now - self.clock_seen < self.stall_timeout:
            return None
        else:
            since, what = self.clock_seen, f"sim time stuck at {self.sim_time:.3f} s"
        ages = {n.rsplit("/", 1)[1]: now - t for n, t in self.arrivals.items()}
        stopped = [f"{name} is stopped (state T: SIGSTOP?)" for name, p in self.procs.items()
                   if process_state(p.pid) == "T"]
        odom, volts = ages.get("odom"), ages.get("wheel_voltages")
        if odom is None:
            missing = "no odometry from plant_node yet"
        elif volts is None or volts > odom + 0.05:
            missing = (f"no wheel_voltages from controller_node answering the odometry at "
                       f"t = {self.sim_time:.3f} s")
        else:
            missing = "no odometry from plant_node after the last wheel_voltages"
        heard = ", ".join(f"last {k} {v:.1f} s ago" for k, v in sorted(ages.items()))
        return (f"stalled: {what} for {now - since:.1f} s wall: {missing}"
                + (f"; {'; '.join(stopped)}" if stopped else "")
                + (f" ({heard})" if heard else ""))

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
        names = ("plant_node",) if self.lockstep else ("plant_node", "trajectory_node")
        return tuple(n for n in names if n in self.nodes)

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
                p.send_signal(signal.SIGCONT)      # a stopped (SIGSTOP) node must see it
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
        self.failure = None
        env = default_ros_env()
        died = []
        t_start = time.monotonic()
        with stop_signals(self._on_signal), private_node(self.node_name) as (ctx, node):
            try:
                # discovery first, before this node has a single endpoint that another
                # run could see: is someone else on these topics?
                self.node = node
                end = time.monotonic() + FOREIGN_CHECK
                while time.monotonic() < end and self.stop_reason is None:
                    self._refuse_foreign(started=False)
                    time.sleep(0.1)
                if self.stop_reason is not None:     # Ctrl-C before anything started
                    raise KeyboardInterrupt
                self._start_ros(ctx, node)
                out = subprocess.DEVNULL if self.quiet else None
                for name, argv in self.cmds.items():
                    if name in self._paused_until_matched():
                        argv = argv + ["-p", "paused:=true"]   # until the recorder is matched
                    self.procs[name] = subprocess.Popen(argv, env=env, stdout=out, stderr=out,
                                                        stdin=subprocess.DEVNULL)
                self.t_nodes = time.monotonic()
                if self.recorder is not None:
                    self._unpause_when_matched()
                next_look = time.monotonic()
                while self.stop_reason is None:
                    time.sleep(0.02)
                    for name, p in self.procs.items():
                        if p.poll() is not None:
                            died.append(f"{name} exited with status {p.returncode}")
                    done = "a node died" if died else self._done()
                    if done is None and self.lockstep:
                        done = self._stalled()
                        if done is not None:
                            self.failure = done
                        if time.monotonic() >= next_look:   # a second system, mid-run
                            next_look = time.monotonic() + 0.5
                            self._refuse_foreign(started=True)
                    if done is not None:
                        self.stop_reason = self.stop_reason or done
                if self.recorder is not None and not died:
                    time.sleep(0.3)   # let the last messages of the final step arrive
            finally:
                self._stop_children()
                self._stop_ros()
        self.wall_time = time.monotonic() - t_start
        if self.failure is not None:
            print(f"twomr bringup: {self.failure}", file=sys.stderr)
            return 1
        if not self.quiet:
            rate = self.step_rate() if self.lockstep else None
            print(f"twomr bringup: stopped ({self.stop_reason}) after {self.wall_time:.1f} s"
                  + (f"; {rate:.0f} steps/s once stepping" if rate else ""),
                  file=sys.stderr)
        for d in died:
            print(f"twomr bringup: {d}", file=sys.stderr)
        if self.spin_error is not None:
            print(f"twomr bringup: recorder failed: {self.spin_error}", file=sys.stderr)
            return 1
        return 1 if died else 0
