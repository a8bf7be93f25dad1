"""``twomr bringup``: start the three nodes as ``ros2 run`` would, without ``ros2 launch``.

Each node is its own process running the installed executable with
``--ros-args --params-file FILE`` (plus the overrides that ``--lockstep``
needs), so what runs is exactly what ``ros2 run twomr <exe>`` starts.
Ctrl-C and SIGTERM are forwarded; every child is stopped (SIGINT, then
SIGTERM, then SIGKILL); the exit status is non-zero if a node died.
With ``--record`` the topics of the system are written to a bag from this
process; the bag is finalized on every way out but SIGKILL.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from twomr_control.config import load_scenario
from twomr_control.interfaces import expected_graph
from twomr_control.params import NODES

STOP_GRACE = 5.0      # [s] from SIGINT to SIGTERM, and again to SIGKILL
MATCH_SETTLE = 1.0    # [s] after the recorder has matched every publisher


def default_ros_env(env=None) -> dict:
    """Environment for the nodes: DDS on this machine unless the caller chose otherwise."""
    env = dict(os.environ if env is None else env)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return env


def executable(name: str) -> str:
    """Path of a twomr executable: next to this Python (venv), on PATH, or lib/twomr."""
    here = Path(sys.executable).parent / name
    if here.exists():
        return str(here)
    found = shutil.which(name)
    if found:
        return found
    try:
        from ament_index_python.packages import get_package_prefix
        cand = Path(get_package_prefix("twomr")) / "lib" / "twomr" / name
        if cand.exists():
            return str(cand)
    except Exception:
        pass
    raise FileNotFoundError(f"executable {name!r} not found: install the package "
                            "(make venv, or colcon build and source install/setup.bash)")


def lockstep_overrides(scenario) -> dict:
    """Parameter overrides per node that turn a params file into a lockstep simulation."""
    return {
        "plant_node": {"lockstep": True},
        "trajectory_node": {"use_sim_time": True, "publish_on_clock": True, "stamped": True},
        "controller_node": {"use_sim_time": True, "cmd_vel_stamped": True,
                            "reference_sync_period":
                                float(scenario.trajectory["publish_period"])},
    }


def node_overrides(scenario, lockstep: bool, extra: dict | None = None,
                   duration: float | None = None) -> dict:
    """``{node: {name: value}}``: what bring-up sets on top of the params file."""
    over = lockstep_overrides(scenario) if lockstep else {n: {} for n in NODES}
    if lockstep and duration:
        over["plant_node"]["stop_time"] = float(duration)
    for node, kv in (extra or {}).items():
        over[node].update(kv)
    return over


def ros_arg_text(value) -> str:
    """A parameter value as ``-p name:=TEXT`` needs it (ROS reads TEXT as YAML)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def node_commands(params: str, overrides: dict, namespace: str = "") -> dict:
    """``{node: argv}`` for the three nodes: the params file, then the overrides."""
    cmds = {}
    for node in NODES:
        argv = [executable(node), "--ros-args", "--params-file", str(params)]
        if namespace:
            argv += ["-r", f"__ns:={namespace}"]
        for k, v in overrides[node].items():
            argv += ["-p", f"{k}:={ros_arg_text(v)}"]
        cmds[node] = argv
    return cmds


def bag_custom_data(params, overrides: dict) -> dict:
    """What a bag stores about itself: params file, overrides, package version."""
    from . import __version__
    return {"twomr.version": __version__, "twomr.params_file": str(params),
            "twomr.params": Path(params).read_text(),
            "twomr.overrides": json.dumps(overrides, sort_keys=True)}


class Bringup:
    """Runs the nodes (and optionally a recorder) until the duration, a signal or a death."""

    def __init__(self, params, lockstep=False, duration=None, record=None, storage="mcap",
                 namespace="", extra=None, quiet=False):
        self.params = str(params)
        self.scenario = load_scenario(params)           # bad params: fail before starting
        self.lockstep, self.duration = lockstep, duration
        self.namespace = namespace.rstrip("/") if namespace not in ("", "/") else ""
        self.overrides = node_overrides(self.scenario, lockstep, extra, duration)
        self.cmds = node_commands(self.params, self.overrides, self.namespace)
        self.record, self.storage = record, storage
        self.custom_data = {} if record is None else bag_custom_data(params, self.overrides)
        self.quiet = quiet
        self.procs = {}
        self.stop_reason = None
        self.sim_time = 0.0
        self.recorder = None
        self.spin_error = None
        if record is not None:
            from .recorder import check_target
            check_target(record)                         # refuse before anything runs

    # ---------------------------------------------------------------- ROS side
    def _start_ros(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("twomr_bringup", context=self.ctx)
        if self.lockstep:
            self.node.create_subscription(Clock, "/clock", self._on_clock, 10)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self._ready = threading.Event()
        self.spin_error = None
        self.spin_thread = threading.Thread(target=self._spin, daemon=True)
        self.spin_thread.start()
        self._ready.wait()
        if self.spin_error is not None:
            raise self.spin_error

    def _spin(self):
        """The ROS thread: owns the recorder (sqlite3 objects stay in one thread)."""
        try:
            if self.record is not None:
                from .recorder import BagRecorder
                ns = self.namespace or "/"
                stamped = self.lockstep or self.scenario.trajectory["stamped"]
                topics = sorted(expected_graph(ns, stamped_cmd_vel=stamped,
                                               lockstep=self.lockstep).items())
                self.recorder = BagRecorder(self.node, self.record, topics, self.storage,
                                            self.custom_data)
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

    def _stop_ros(self):
        self._spin_stop = True
        if getattr(self, "spin_thread", None) is not None:
            self.spin_thread.join(timeout=30.0)
        if getattr(self, "node", None) is not None:
            self.node.destroy_node()
            self.ctx.try_shutdown()

    def _unpause_when_matched(self, died, timeout=30.0):
        """Wait until every recorded topic has its publisher, then unpause the plant.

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
        plant = f"{self.namespace}/plant_node" if self.namespace else "/plant_node"
        client = AsyncParameterClient(self.node, plant)
        while self.stop_reason is None and not client.wait_for_services(timeout_sec=0.5):
            if time.monotonic() > deadline:
                raise RuntimeError("plant_node's parameter service did not appear")
        future = client.set_parameters([Parameter("paused", value=False)])
        while self.stop_reason is None and not future.done():
            time.sleep(0.01)

    # ------------------------------------------------------------ processes
    def _signal(self, signum, frame):
        self.stop_reason = self.stop_reason or signal.Signals(signum).name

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

    def run(self) -> int:
        """Start, wait, stop; returns 0, or 1 if a node died (its name is printed)."""
        self._spin_stop = False
        old = {s: signal.signal(s, self._signal) for s in (signal.SIGINT, signal.SIGTERM)}
        env = default_ros_env()
        died = []
        t_start = time.monotonic()
        try:
            self._start_ros()
            out = subprocess.DEVNULL if self.quiet else None
            for node, argv in self.cmds.items():
                if self.recorder is not None and node == "plant_node":
                    argv = argv + ["-p", "paused:=true"]   # until the recorder is matched
                self.procs[node] = subprocess.Popen(argv, env=env, stdout=out, stderr=out,
                                                    stdin=subprocess.DEVNULL)
            if self.recorder is not None:
                self._unpause_when_matched(died)
            while self.stop_reason is None:
                time.sleep(0.02)
                for node, p in self.procs.items():
                    if p.poll() is not None:
                        died.append(f"{node} exited with status {p.returncode}")
                if died:
                    self.stop_reason = "a node died"
                elif self.duration is not None:
                    if self.lockstep and self.sim_time >= self.duration:
                        self.stop_reason = f"sim time {self.sim_time:g} s reached"
                    elif not self.lockstep and time.monotonic() - t_start >= self.duration:
                        self.stop_reason = f"{self.duration:g} s elapsed"
            if self.recorder is not None and not died:
                time.sleep(0.3)   # let the last messages of the final step arrive
        finally:
            self._stop_children()
            self._stop_ros()
            for s, h in old.items():
                signal.signal(s, h)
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
