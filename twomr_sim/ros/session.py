"""An rclpy context of a tool's own (bring-up, replay), and Ctrl-C / SIGTERM as a flag.

Tools that start or feed nodes must not let rclpy install its own signal
handlers: a Ctrl-C has to reach the tool's own loop, which then stops its
children and finalizes its bag.  Both :mod:`.bringup` and :mod:`.replay`
use these two context managers.
"""

from __future__ import annotations

import signal
from contextlib import contextmanager

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: [s] after one side of a DDS match sees the other, for the other side to see it too
#: (a volatile reader drops what a writer sent before the reader matched it).
MATCH_SETTLE = 1.0


@contextmanager
def stop_signals(on_signal):
    """Call ``on_signal(name)`` on SIGINT or SIGTERM while inside; restore after."""
    def handler(signum, frame):
        on_signal(signal.Signals(signum).name)
    old = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextmanager
def private_node(name: str, security=None, enclave: str = ""):
    """``(context, node)``: a node in an rclpy context of its own, no signal handlers.

    A tool's node: no parameter services and no type-description service
    (interfaces.PRINCIPALS), so it owns no service.  With ``security`` (a
    :class:`twomr_sim.system.keystore.Security`), the context is made in the
    principal ``enclave``'s identity of that keystore.  The context is shut
    down on the way out, whatever happened inside.
    """
    import os

    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions
    ctx = rclpy.Context()
    args = None
    if security is not None:
        args = ["--ros-args", "--enclave", security.enclave(enclave)]
        saved = dict(os.environ)
        os.environ.update(security.env({}))     # rcl reads ROS_SECURITY_* at init
    try:
        rclpy.init(args=args, context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    finally:
        if security is not None:
            os.environ.clear()
            os.environ.update(saved)
    node = None
    try:
        node = rclpy.create_node(
            name, context=ctx, start_parameter_services=False,
            parameter_overrides=[Parameter("start_type_description_service", value=False)])
        yield ctx, node
    finally:
        if node is not None:
            node.destroy_node()
        ctx.try_shutdown()
