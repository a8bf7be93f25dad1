"""controller_node's inputs that never arrive: say why, and subscribe them again.

A controller that has received nothing on its measurement or on ``cmd_vel``
:attr:`SilentInputs.SILENT_START_WARN` after start says so once, naming the
topic and whether anybody publishes it.  A publisher that is matched and
delivers nothing is a QoS mismatch or a DDS transport fault: Fast DDS can
leave a restarted node's reader matched to a running writer that never sends
to it (``twomr_msgs_docs/reliability.md``), so such an input is subscribed
again, a new reader matched from the start.  :class:`SilentInputs` is the part
of :class:`~twomr_control.ros.controller_node.ControllerNode` that does this;
the node fills ``inputs`` (name -> type, topic, callback, QoS) and calls
:meth:`SilentInputs._check_silent_start` from its timers.
"""

from __future__ import annotations

import time

from rclpy.subscription import Subscription

__all__ = ["SilentInputs"]


class SilentInputs:
    """Subscriptions of the node's inputs, watched for a silent start."""

    #: Warn once when no measurement has arrived this long after start [s] (steady clock).
    SILENT_START_WARN = 5.0
    #: A silent input with a publisher is subscribed again this many times at most,
    #: one SILENT_START_WARN apart [-].
    RESUBSCRIBE_MAX = 3

    def _check_silent_start(self) -> None:
        """Say once per input why the robot does not move when that input never arrives.

        Both inputs are watched: the measurement and ``cmd_vel``.  A matched
        publisher that delivers nothing is a QoS mismatch or a transport fault,
        e.g. Fast DDS after a crashed process was restarted
        (``twomr_msgs_docs/reliability.md``): the input is then subscribed again
        (:meth:`_resubscribe`) every SILENT_START_WARN, RESUBSCRIBE_MAX times at
        most.  No publisher is a wiring or naming fault.
        """
        waited = time.monotonic() - self.started
        for name, arrived in ((self.source, self.last_odom_rx_ns is not None),
                              ("cmd_vel", bool(self.refs))):
            if arrived or waited < self.silent_next[name]:
                continue
            self.silent_next[name] = waited + self.SILENT_START_WARN
            tries = self.resubscribed[name]
            topic = self.watch.topics[name]
            n = self.count_publishers(topic)
            if name not in self.silent_warned:
                self.silent_warned.add(name)
                self.get_logger().warning(
                    f"no {name} message {waited:.0f} s after start, holding 0 V: " + (
                        f"{n} publisher(s) on {topic} but nothing arrived (a QoS mismatch, "
                        "or a DDS transport fault: see twomr_msgs_docs/reliability.md); "
                        f"subscribing again, up to {self.RESUBSCRIBE_MAX} times" if n else
                        f"nobody publishes {topic} (check the topic name and namespace)"))
            if n and tries < self.RESUBSCRIBE_MAX:
                self._resubscribe(name)
                self.get_logger().info(
                    f"{name}: subscribed to {topic} again ({tries + 1} of "
                    f"{self.RESUBSCRIBE_MAX}), {waited:.0f} s after start with nothing "
                    "received")
            elif n and tries == self.RESUBSCRIBE_MAX:
                self.resubscribed[name] += 1          # said once
                self.get_logger().error(
                    f"{name}: still nothing on {topic} after subscribing "
                    f"{self.RESUBSCRIBE_MAX} times again; holding 0 V (check the "
                    "publisher's QoS against topics.md)")

    def _subscribe(self, name: str) -> Subscription:
        """Create the subscription of input ``name`` (its callback gets the message info)."""
        msg_type, topic, callback, qos = self.inputs[name]
        return self.create_subscription(msg_type, topic,
                                        lambda msg, info: callback(msg, info), qos)

    def _resubscribe(self, name: str) -> None:
        """Make the subscription of ``name`` again: a new reader, discovered afresh.

        Fast DDS can leave a reader matched to a writer that never delivers to it
        (seen after a crashed controller was restarted beside running publishers,
        about one restart in ten on a busy machine, on UDP as on shared memory); a new
        reader is matched again from the start.  The managed node's entity list
        follows, so cleanup destroys the new one.
        """
        old = self.subs[name]
        self.subs[name] = self._subscribe(name)
        self.destroy_subscription(old)
        self.resubscribed[name] += 1
        entities = getattr(self, "_entities", None)
        if entities is not None:
            entities[:] = [("sub", self.subs[name]) if e == ("sub", old) else e
                           for e in entities]
