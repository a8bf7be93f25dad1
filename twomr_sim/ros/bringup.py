"""``twomr bringup``: start the three nodes as ``ros2 run`` would, without ``ros2 launch``.

Each node is its own process running the installed executable with
``--ros-args --params-file FILE`` (plus the overrides of
:func:`twomr_sim.system.plan.plan`, validated before anything starts), so what
runs is exactly what ``ros2 run twomr <exe>`` starts.  Ctrl-C and SIGTERM
are forwarded; every child is stopped (SIGINT, then SIGTERM, then SIGKILL);
the outcome says whether a node died.  With ``record`` the topics of the
system are written to a bag from this process; the bag is finalized on
every way out but SIGKILL.

This module is the rclpy side: the look for another system, the ROS thread
(recorder, /clock, the stall watch's subscriptions) and the unpause.  The
parts without ROS are in :mod:`twomr_sim.system` (processes, clock and
stall diagnosis, the foreign-system judgement).  Nothing here prints: the
command line prints the :class:`Outcome`.

``duration`` is trajectory time in both modes: in lockstep the plant stops at
that simulated time; in real time the run ends ``duration`` seconds after the
first ``cmd_vel`` message (the profile's t = 0), so node start-up is not
counted.
"""

from __future__ import annotations

import os
import shutil
import threading
import time
from dataclasses import dataclass

from twomr_control.parameters.config import ConfigError
from twomr_control.contracts.interfaces import expected_graph, resolved
from twomr_control.parameters.table import NODES
from twomr_control.ros.node_common import OBSERVER_NODES, endpoint_node
from twomr_control.ros.node_process import SHUTDOWN_GRACE

from ..system.clock import SimClock, clock_from_cdr, diagnose_stall
from ..system.foreign import (FOREIGN_CHECK, Endpoint, ForeignSystemError, NoDriverError,
                              all_unnamed, foreign_endpoints, refusal)
from ..system.plan import bag_custom_data, default_ros_env, node_commands, plan
from ..system.processes import NodeProcesses, death_lines
from .recorder import message_class
from .session import private_node, stop_signals
from .unpause import unpause_when_matched

#: [s] wall of a quiet /clock after which bring-up starts timing the other topics
QUIET = 1.0
#: lockstep without recording: how often bring-up looks at /clock [s]
POLL = 0.05
#: [s] a run against a real base waits this long for the driver's odometry publisher
DRIVER_WAIT = 5.0

__all__ = ["Bringup", "ForeignSystemError", "NoDriverError", "Outcome"]


def endpoints(infos, own_name: str) -> list:
    """Graph endpoints as :class:`~twomr_sim.system.foreign.Endpoint` (ours, listeners)."""
    return [Endpoint(endpoint_node(i), i.node_name == own_name,
                     i.node_name.startswith(OBSERVER_NODES)) for i in infos]


def refuse_foreign(node, topics, started: bool, driver: bool, name_wait: float = 2.0) -> None:
    """Raise :class:`ForeignSystemError` naming another system's endpoint on ``topics``.

    Discovery brings endpoints before their node names; when only unnamed
    ones are seen, the graph is read again for up to ``name_wait`` seconds so
    the message can name the other node.  ``driver``: a real driver takes the
    plant's place (its odometry and its reading of wheel_voltages are expected).
    """
    own = node.get_name()

    def look():
        return foreign_endpoints(
            topics, lambda t: endpoints(node.get_publishers_info_by_topic(t), own),
            lambda t: endpoints(node.get_subscriptions_info_by_topic(t), own),
            started, driver)
    found = look()
    end = time.monotonic() + name_wait
    while all_unnamed(found) and time.monotonic() < end:
        time.sleep(0.1)
        found = look() or found
    if found:
        raise refusal(found, started)


def wait_for_driver(node, namespace: str, stopping) -> None:
    """Raise :class:`NoDriverError` unless a driver publishes odom within DRIVER_WAIT.

    ``stopping()`` True (Ctrl-C) ends the wait with KeyboardInterrupt.
    """
    odom = resolved("odom", namespace or "/")
    end = time.monotonic() + DRIVER_WAIT
    while not node.get_publishers_info_by_topic(odom):
        if stopping():
            raise KeyboardInterrupt
        if time.monotonic() > end:
            raise NoDriverError(
                f"no driver: nothing publishes {odom} within {DRIVER_WAIT:g} s (ROS_DOMAIN_ID "
                + os.environ.get("ROS_DOMAIN_ID", "0") + "); start the base's driver first "
                "(twomr check-driver tests it), or use --simulate / --lockstep")
        time.sleep(0.1)


@dataclass(frozen=True)
class Outcome:
    """How a bring-up ended; :meth:`lines` is what the command line says of it."""

    status: int                 #: 0, or 1 if a node died, lockstep stalled or recording failed
    stop_reason: str | None     #: what ended the run (duration, a signal, a death)
    failure: str | None         #: lockstep's stall diagnosis, if it stalled
    deaths: tuple               #: "<node> exited with status N" per dead node
    recorder_error: str | None  #: why the recorder failed, if it did
    wall_time: float            #: [s] from start to the last node stopped
    step_rate: float | None     #: lockstep steps per wall second once stepping [1/s]
    overran: tuple = ()         #: nodes that stopped as asked, but their own deadline ended

    @property
    def interrupted(self) -> bool:
        """Tell whether Ctrl-C or SIGTERM ended the run."""
        return self.stop_reason in ("SIGINT", "SIGTERM")

    def lines(self, verbose: bool = True) -> list:
        """Say what happened, one line each (the summary line only when ``verbose``)."""
        if self.failure is not None:
            return [self.failure]
        out = []
        if verbose:
            out.append(f"stopped ({self.stop_reason}) after {self.wall_time:.1f} s"
                       + (f"; {self.step_rate:.0f} steps/s once stepping" if self.step_rate
                          else ""))
        out += list(self.deaths)
        out += [f"warning: {name} stopped as asked, but its middleware teardown did not end "
                f"within {SHUTDOWN_GRACE:g} s and its shutdown deadline ended it (SIGALRM); "
                "the run is complete" for name in self.overran]
        if self.recorder_error is not None:
            out.append(f"recorder failed: {self.recorder_error}")
        return out


class Bringup:
    """Runs the nodes (and optionally a recorder) until the duration, a signal or a death.

    Raises :class:`twomr_control.parameters.config.ConfigError` for a bad params file or
    override and :class:`twomr_sim.ros.recorder.RecordError` for a bag target
    that cannot be written, both before anything starts.  ``nodes``: the
    nodes to start, all three by default, or all but the plant when a running
    driver takes its place (``twomr bringup --driver``, ``twomr excite``).
    ``security`` (a :class:`twomr_sim.system.keystore.Security`): every node
    and this process's own node run in their enclaves of that keystore
    (``twomr bringup --secure``).
    """

    def __init__(self, params, lockstep=False, duration=None, record=None, storage="mcap",
                 namespace="", extra=None, quiet=False, stall_timeout=5.0, nodes=None,
                 foreign_check=FOREIGN_CHECK, security=None, compression=None):
        ns = namespace.rstrip("/") if namespace not in ("", "/") else ""
        self.plan = plan(params, lockstep, duration, extra, namespace=ns)
        self.nodes = tuple(NODES) if nodes is None else tuple(nodes)
        self._driver = "plant_node" not in self.nodes    # a real driver takes its place
        if lockstep and "plant_node" not in self.nodes:
            raise ValueError("lockstep needs the simulated plant (it publishes /clock)")
        self.scenario = self.plan.scenario
        self.lockstep, self.duration, self.stall_timeout = lockstep, duration, stall_timeout
        self.foreign_check = float(foreign_check)   # [s] of discovery before the nodes start
        self.namespace = namespace.rstrip("/") if namespace not in ("", "/") else ""
        self.cmds = {n: argv for n, argv in node_commands(self.plan, self.namespace).items()
                     if n in self.nodes}
        self.security = security
        if security is not None:           # argv ends inside its --ros-args section
            self.cmds = {n: argv + ["--enclave", security.enclave(n)]
                         for n, argv in self.cmds.items()}
        self.record, self.storage, self.compression = record, storage, compression
        self.node_name = f"twomr_bringup_{os.getpid()}"
        commands = self.scenario.controller["commands_topic"]
        if "plant_node" in self.nodes and self.scenario.plant["commands_topic"] != commands:
            raise ConfigError(" + ".join(self.plan.params), 0,
                              f"plant_node.commands_topic "
                              f"{self.scenario.plant['commands_topic']!r} and "
                              f"controller_node.commands_topic {commands!r} differ: the plant "
                              "would never hear the controller")
        if "plant_node" in self.nodes and self.scenario.wheel_mismatch():
            raise ConfigError(" + ".join(self.plan.params), 0, self.scenario.wheel_mismatch())
        #: the voltages' topic, resolved
        self.commands_name = resolved(commands, self.namespace or "/")
        self.topics = expected_graph(self.namespace or "/",
                                     stamped_cmd_vel=self.scenario.trajectory["stamped"],
                                     lockstep=lockstep,
                                     description=self.scenario.plant["publish_robot_description"],
                                     commands_topic=commands,
                                     n_wheels=len(self.scenario.controller[
                                         "nominal_wheel_angles"]))
        if record is not None:
            from .recorder import check_compression, check_target
            check_compression(storage, compression)
            check_target(record)                         # refuse before anything runs
        elif compression is not None:
            from .recorder import RecordError
            raise RecordError(f"--compression {compression}: needs --record DIR (it "
                              "compresses the bag's chunks)")
        env = default_ros_env()
        self.processes = NodeProcesses(env if security is None else security.env(env), quiet)
        self.clock = SimClock(self.scenario.plant["step_period"])
        self.stop_reason = None
        self.profile_start = None        # real time: monotonic time of the first cmd_vel
        self.recorder = None             # the BagRecorder, made in the ROS thread
        self.wall_time = None            # [s], once run() returned
        # the ROS side, made in run()
        self.ctx = self.node = self.executor = self.spin_thread = None
        self.spin_error = None
        self._spin_stop = False
        self._ready = threading.Event()
        self._poll = None                # lockstep, no recording: look at /clock this often
        self._arrival_subs = None        # lockstep: subscriptions that time a stall's cause

    # ---------------------------------------------------------------- ROS side
    def _start_ros(self):
        from rclpy.executors import SingleThreadedExecutor
        node = self.node
        if self.lockstep and self.record is None:
            # sim time for the stall watch and the step rate, not for every step: the
            # latest /clock only (depth 1), taken 20 times a second (_spin), so this
            # process does not wake for each of the plant's steps
            from rclpy.qos import DurabilityPolicy, QoSProfile
            from rosgraph_msgs.msg import Clock
            # transient local, as the plant offers it: a late match (discovery on a
            # busy machine can outlast a short run) still brings the final time
            node.create_subscription(
                Clock, "/clock", lambda m: self.clock.at(m.clock.sec, m.clock.nanosec),
                QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
            self._poll = POLL
        # (recording: the recorder's own /clock subscription tells the time, _spin)
        # in lockstep the subscriptions that tell a stall's cause are made only once
        # /clock has been quiet for a while (_watch_arrivals): on every step they would
        # cost this process three callbacks, a fifth of the lockstep rate on two cores
        if not self.lockstep:
            # the first cmd_vel starts a --duration; made without one too, so every
            # real-time bring-up has the same endpoints (the policy of its mode)
            from geometry_msgs.msg import Twist, TwistStamped
            stamped = self.scenario.trajectory["stamped"]
            node.create_subscription(TwistStamped if stamped else Twist,
                                     resolved("cmd_vel", self.namespace or "/"),
                                     self._on_cmd_vel, 10)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(node)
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
                taps = {"/clock": lambda data: self.clock.at(*clock_from_cdr(data))} \
                    if self.lockstep else None
                # every topic of the system, /tf and joint_states included (tools such as
                # rviz and robot_state_publisher replay them)
                self.recorder = BagRecorder(self.node, self.record,
                                            sorted(self.topics.items()),
                                            self.storage,
                                            bag_custom_data(self.plan, self.namespace), taps,
                                            self.compression)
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
                    self._stall_watch()
        except Exception as exc:
            self.spin_error = exc
            self.stop_reason = self.stop_reason or f"recorder failed: {exc}"
        finally:
            if self.recorder is not None:
                self.recorder.close()

    def _stall_watch(self) -> None:
        """Time odom, wheel_voltages and cmd_vel while /clock is quiet (spin thread).

        A stalled plant resends its odometry every ``lockstep_resend_period``, so
        what still arrives after the stall began says which node is silent.
        """
        quiet = self.clock.quiet(self.processes.started_at)
        if self._arrival_subs is None and quiet > QUIET:
            self._arrival_subs = []
            for key in ("odom", "wheel_voltages", "cmd_vel"):
                name = self.commands_name if key == "wheel_voltages" else \
                    resolved(key, self.namespace or "/")
                self._arrival_subs.append(self.node.create_subscription(
                    message_class(self.topics[name]), name,
                    lambda _raw, n=name: self.clock.arrived(n), 10, raw=True))
        elif self._arrival_subs and quiet < 0.1:    # stepping again
            for sub in self._arrival_subs:
                self.node.destroy_subscription(sub)
            self._arrival_subs = None

    def _on_cmd_vel(self, msg):
        if self.profile_start is None:
            self.profile_start = time.monotonic()

    def _stop_ros(self):
        """Stop the ROS thread, then the executor (before the node and context go)."""
        self._spin_stop = True
        if self.spin_thread is not None:
            self.spin_thread.join(timeout=30.0)
        if self.executor is not None and not self.spin_thread.is_alive():
            self.executor.shutdown(timeout_sec=1.0)

    # ------------------------------------------------------------ the run
    def _paused_until_matched(self) -> tuple:
        """Nodes started paused while the recorder waits for their publishers.

        The plant, so no step is lost; in real time the trajectory too, so the
        profile does not run ahead of a plant that is not stepping yet (in
        lockstep it follows /clock, which the paused plant does not advance).
        """
        if self.record is None:
            return ()
        names = ("plant_node",) if self.lockstep else ("plant_node", "trajectory_node")
        return tuple(n for n in names if n in self.nodes)

    def _on_signal(self, name: str):
        self.stop_reason = self.stop_reason or name

    def _done(self) -> str | None:
        """Why the run is over by its duration, or None."""
        if self.duration is None:
            return None
        if self.lockstep:
            if self.clock.sim_time >= self.duration:
                return f"sim time {self.clock.sim_time:g} s reached"
        elif self.profile_start is not None and \
                time.monotonic() - self.profile_start >= self.duration:
            return f"{self.duration:g} s of the profile elapsed"
        return None

    def _supervise(self) -> tuple:
        """Wait for the end: ``(dead, failure)``; looks for a second system in lockstep.

        ``dead``: ``{node: return code}`` of the nodes that exited during the run.
        """
        dead, failure = {}, None
        next_look = time.monotonic()
        while self.stop_reason is None:
            time.sleep(0.02)
            dead = self.processes.dead()
            done = "a node died" if dead else self._done()
            if done is None and self.lockstep:
                done = failure = diagnose_stall(self.clock, self.processes.started_at,
                                                self.stall_timeout, self.processes.held)
                if time.monotonic() >= next_look:   # a second system, mid-run
                    next_look = time.monotonic() + 0.5
                    refuse_foreign(self.node, self.topics, True, self._driver)
            if done is not None:
                self.stop_reason = self.stop_reason or done
        return dead, failure

    def run(self) -> Outcome:
        """Start, wait, stop; returns the :class:`Outcome` (prints nothing).

        Raises :class:`ForeignSystemError` when another system is on the
        topics, RuntimeError when the recorder never saw a publisher, and
        KeyboardInterrupt on Ctrl-C before any node started.
        """
        dead, failure = {}, None
        t_start = time.monotonic()
        discard_bag = False
        try:
            with stop_signals(self._on_signal), private_node(
                    self.node_name, self.security, "twomr_bringup") as (ctx, node):
                self.ctx, self.node = ctx, node
                try:
                    # discovery first, before this node has a single endpoint that another
                    # run could see: is someone else on these topics?
                    end = time.monotonic() + self.foreign_check
                    while time.monotonic() < end and self.stop_reason is None:
                        refuse_foreign(self.node, self.topics, False, self._driver)
                        time.sleep(0.1)
                    if self.stop_reason is not None:     # Ctrl-C before anything started
                        raise KeyboardInterrupt
                    if self._driver:
                        wait_for_driver(self.node, self.namespace,
                                        lambda: self.stop_reason is not None)
                    self._start_ros()
                    paused = self._paused_until_matched()
                    self.processes.start({n: argv + ["-p", "paused:=true"] if n in paused
                                          else argv for n, argv in self.cmds.items()})
                    if self.recorder is not None:
                        try:
                            unpause_when_matched(self.node, self.recorder, self.processes,
                                                 paused, self.namespace,
                                                 lambda: self.stop_reason is None)
                        except RuntimeError:
                            discard_bag = True    # nothing of the run was recorded
                            raise
                    dead, failure = self._supervise()
                    if self.recorder is not None and not dead:
                        time.sleep(0.3)   # let the last messages of the final step arrive
                finally:
                    self.processes.stop()
                    # a node that failed as the run ended (before or under the stop) fails it
                    # too: a clean stop exits 0
                    dead = dead or self.processes.dead(failed_only=True)
                    self._stop_ros()
        finally:
            if discard_bag:
                shutil.rmtree(self.record, ignore_errors=True)
        self.wall_time = time.monotonic() - t_start
        status = 1 if failure is not None or dead or self.spin_error is not None else 0
        return Outcome(status=status, stop_reason=self.stop_reason, failure=failure,
                       deaths=tuple(death_lines(dead)),
                       overran=tuple(n for n in self.processes.overran() if n not in dead),
                       wall_time=self.wall_time,
                       recorder_error=None if self.spin_error is None else str(self.spin_error),
                       step_rate=self.clock.step_rate() if self.lockstep else None)
