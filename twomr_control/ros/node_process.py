"""A node's process: its entry point, its spin, and a shutdown that always ends.

``main = node_main(NodeClass, name, description)`` gives a node executable
``--help`` (its parameters with units and ranges), one-line refusals of an
environment or ``--ros-args`` rclpy cannot use, Ctrl-C before the node
spins as exit 130 (wherever it lands: init, construction, the instant
before the spin), and :func:`spin`: Ctrl-C, SIGTERM or a shutdown end the node
cleanly within :data:`SHUTDOWN_GRACE`, whatever the callbacks were doing.
"""

from __future__ import annotations

import signal
import sys
import threading
import warnings

from ..contracts.environment import NO_SECURITY, no_security_advice
from .node_common import help_and_exit_if_asked

__all__ = ["SHUTDOWN_GRACE", "SHUTDOWN_OVERRAN", "SIGINT_RECEIVED", "node_main", "note_sigint",
           "spin"]


#: Time a node has to finish its shutdown once it has begun (Ctrl-C, SIGTERM,
#: shutdown) [s]; the same as ros2 launch's default ``sigterm_timeout``.
SHUTDOWN_GRACE = 5.0
#: How a node that its own shutdown deadline ended dies: by SIGALRM (a supervisor
#: sees the return code ``-SIGALRM``), so it is told apart from a crash (status 1).
SHUTDOWN_OVERRAN = signal.SIGALRM
#: [s] before the deadline, where every thread hangs is printed.
DUMP_LEAD = 0.5


class _ShutdownDeadline:
    """End the process if its shutdown hangs (a DDS teardown that never returns).

    Armed once the context stops (a thread watches it, so it is armed even when
    the executor never wakes) and again before the node is destroyed.  Neither
    part needs the GIL (a hung teardown may hold it):
    :func:`faulthandler.dump_traceback_later`, a C thread, prints where every
    thread hangs ``DUMP_LEAD`` before the deadline (headed ``Timeout
    (0:00:04.500000)!``; later, and headed with a shorter time, when the main
    thread reaches the teardown after that), and an interval timer's SIGALRM, at
    its default action, ends the process at ``grace`` seconds
    (:data:`SHUTDOWN_OVERRAN`).
    """

    def __init__(self, context, grace: float = SHUTDOWN_GRACE):
        self.context, self.grace = context, grace
        self.armed = threading.Event()
        if threading.current_thread() is threading.main_thread():
            signal.signal(SHUTDOWN_OVERRAN, signal.SIG_DFL)
        threading.Thread(target=self._watch, name="shutdown-deadline", daemon=True).start()

    def _watch(self) -> None:
        while not self.armed.is_set():
            if not self.context.ok():
                self.arm()
                return
            self.armed.wait(0.2)

    def arm(self) -> None:
        """Start the deadline (first call); a later call moves only the traceback's time.

        The deadline is fixed by the first call (the watcher, as the context
        stops).  The main thread calls again just before ``destroy_node``: on a
        busy machine it may get there after the traceback was due, which would
        then show it on its way rather than where it hangs, so the traceback is
        moved to between that call and the deadline.
        """
        import faulthandler
        import time
        if not self.armed.is_set():
            self.armed.set()
            self.ends = time.monotonic() + self.grace
            faulthandler.dump_traceback_later(max(self.grace - DUMP_LEAD, 0.5 * self.grace))
            signal.setitimer(signal.ITIMER_REAL, self.grace)
            return
        left = self.ends - time.monotonic()
        if 0 < left <= min(DUMP_LEAD, 0.5 * self.grace):  # the traceback was due already
            faulthandler.dump_traceback_later(0.5 * left)


#: Set once this process got SIGINT (Ctrl-C, or a supervisor stopping it): see
#: :func:`note_sigint`.
SIGINT_RECEIVED = threading.Event()


def _on_sigint(signum, frame) -> None:
    SIGINT_RECEIVED.set()
    raise KeyboardInterrupt


def note_sigint() -> None:
    """Remember a SIGINT before it becomes KeyboardInterrupt; call before ``rclpy.init``.

    rclpy's own handler (installed by ``rclpy.init``) wakes the executor and
    then calls the handler that was there before it, which raises
    KeyboardInterrupt in Python.  That exception can land inside a call into
    rclpy's C++ (taking a message, say), which then reports a pending error
    as its own ("Unable to convert call argument ... to Python object"):
    the Ctrl-C is lost and the node would end with a traceback and status 1
    while its context still looks fine.  With this flag :func:`spin` knows
    the stop was asked for.  Only Python's default handler is replaced.
    """
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _on_sigint)


def spin(node, grace: float = SHUTDOWN_GRACE) -> None:
    """Spin until Ctrl-C, SIGTERM or shutdown; then destroy the node cleanly.

    The shutdown is bounded: a node still not ended ``grace`` seconds after it
    began prints a traceback of where it hung and ends by SIGALRM
    (:class:`_ShutdownDeadline`, :data:`SHUTDOWN_OVERRAN`), so a supervisor never
    has to SIGKILL it and can tell it from a crash.
    For a process's entry point: the deadline stays armed until the process
    ends, interpreter exit included (where a DDS teardown can hang too).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    deadline = None
    try:
        # made inside the guard: a Ctrl-C that lands while its thread starts is a stop too
        deadline = _ShutdownDeadline(node.context, grace)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # A callback caught half-way by a shutdown (Ctrl-C, SIGTERM) fails to
        # publish on the closed context, or a Ctrl-C lands inside rclpy's C++ and
        # comes out as another error (note_sigint): that is the shutdown, not an error.
        if node.context.ok() and not SIGINT_RECEIVED.is_set():
            raise
    finally:
        if deadline is None:               # the Ctrl-C came before the deadline was made
            deadline = _ShutdownDeadline(node.context, grace)
        deadline.arm()
        node.destroy_node()
        rclpy.try_shutdown()


def node_refusal(error: str) -> str:
    """Say in one line why the middleware refused to create a node (rclpy's ``error``)."""
    said = " ".join(error.split()).replace("error creating node: ", "")
    if NO_SECURITY in said:
        return ("DDS security was asked for (ROS_SECURITY_ENABLE=true, or --enclave), but "
                + no_security_advice("the node did not start"))
    return f"the middleware refused to create the node: {said.split(', at ')[0]}"


def _refuse(line: str) -> None:
    """One line on stderr, exit 2: the node cannot start as it was asked to."""
    print(line, file=sys.stderr)
    sys.exit(2)


def node_main(node_cls, name: str, description: str):
    """Make the ``main(args=None)`` of a node executable: ``--help``, init, spin, shutdown.

    What the node cannot start with is one line on stderr and exit 2: an
    environment rclpy cannot use (:func:`~twomr_control.contracts.environment.ros_env_problem`),
    ROS arguments rcl cannot parse (a list mixing ints and floats, say).
    Ctrl-C while the node is being built ends it with 130, no traceback.
    """
    def main(args=None):
        import rclpy
        from rclpy._rclpy_pybind11 import RCLInvalidROSArgsError

        from ..contracts.environment import ros_env_problem
        argv = sys.argv if args is None else args
        problem = ros_env_problem()
        if problem is not None:
            _refuse(f"{name}: {problem}")
        try:
            help_and_exit_if_asked(argv, name, description, name)
            note_sigint()
            rclpy.init(args=argv)
        except KeyboardInterrupt:          # Ctrl-C before the node was begun
            rclpy.try_shutdown()
            sys.exit(130)
        except RCLInvalidROSArgsError as exc:
            text = " ".join(str(exc).split()).split(", at ")[0]
            _refuse(f"{name}: bad --ros-args: {text}" + (
                " (a list is all floats, e.g. [1.0, 2.0, 3.0], or all integers)"
                if "same type" in text else ""))
        try:
            with warnings.catch_warnings():  # rclpy's own, after a refused node: ours says it
                warnings.filterwarnings("ignore", "Failed to fini rosout publisher",
                                        RuntimeWarning)
                node = node_cls(argv)
        except KeyboardInterrupt:          # Ctrl-C while the node was being built
            rclpy.try_shutdown()
            sys.exit(130)
        except Exception as exc:           # a part the node needs says what to do
            if getattr(exc, "refuse_start", False):
                rclpy.try_shutdown()
                _refuse(f"{name}: {exc}")
            if type(exc).__name__ == "RCLError" and "error creating node" in str(exc):
                rclpy.try_shutdown()       # the middleware refused the node: say why
                _refuse(f"{name}: {node_refusal(str(exc))}")
            raise
        try:
            spin(node)
        except KeyboardInterrupt:          # Ctrl-C in the instant before spin guarded itself
            _ShutdownDeadline(node.context).arm()
            rclpy.try_shutdown()
            sys.exit(130)
    main.__doc__ = f"Entry point of ``{name}``."
    return main
