"""Start the simulation once the recorder hears every publisher: the ``paused`` parameter.

DDS discovery between processes can take seconds; starting the simulation
before the recorder sees every publisher would lose the first messages, so
bring-up starts the plant (and in real time the trajectory) with
``paused:=true`` and sets it false through each node's parameter service
once the recorder is matched.  It calls that one service and nothing else (no
``AsyncParameterClient``, whose six clients the SROS2 policy would have to allow):
the supervisor's ``request`` permissions are exactly these
(:func:`twomr_control.contracts.interfaces.node_interfaces`).
"""

from __future__ import annotations

import time

from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

from .session import MATCH_SETTLE

#: [s] wall for the recorder to match every publisher and the services to appear.
MATCH_TIMEOUT = 30.0


def unpause_when_matched(node, recorder, processes, paused: tuple, namespace: str,
                         going, timeout: float = MATCH_TIMEOUT) -> None:
    """Wait until every recorded topic has its publisher, then unpause ``paused`` nodes.

    ``going()`` is False once the run is being stopped (Ctrl-C); a node that
    exits ends the wait (the caller sees the death).  RuntimeError when the
    recorder has not matched or a parameter service has not appeared within
    ``timeout`` seconds.
    """
    deadline = time.monotonic() + timeout
    while going() and not recorder.all_matched():
        if time.monotonic() > deadline:
            missing = ", ".join(recorder.unmatched())
            raise RuntimeError(f"recorder: no publisher for {missing} after {timeout:g} s")
        if processes.any_exited():
            return
        time.sleep(0.05)
    # The recorder has seen every writer; the writers learn of the recorder's
    # readers in the same endpoint exchange, a moment later: give it that moment.
    time.sleep(MATCH_SETTLE)
    for name in paused:     # the plant first: it must step
        client = node.create_client(SetParameters,
                                    f"{namespace.rstrip('/')}/{name}/set_parameters")
        while going() and not client.wait_for_service(timeout_sec=0.5):
            if processes.any_exited():
                return
            if time.monotonic() > deadline:
                raise RuntimeError(f"{name}'s parameter service did not appear")
        future = client.call_async(SetParameters.Request(
            parameters=[Parameter("paused", value=False).to_parameter_msg()]))
        while going() and not future.done():
            if processes.any_exited():   # a node died before answering: no answer comes
                return
            time.sleep(0.01)


__all__ = ["MATCH_TIMEOUT", "unpause_when_matched"]
