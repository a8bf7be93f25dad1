"""The controller's ``~/`` state topics: reference, error, sigma, gain, u_eq, u_sw, u, status.

One message on each per control step, stamped with the odometry it
answers (so a bag joins them on that stamp); ``~/status`` also when the
node holds 0 V.  No QoS-event handlers on these topics: each would be one
more entity in every executor round of every step.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped, TwistStamped
from rclpy.event_handler import PublisherEventCallbacks

from .voltage_messages import new_voltages, set_volts

ZERO3 = (0.0, 0.0, 0.0)


def _twist(msg, stamp, frame, v3):
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id = frame
    lin, ang = (msg.twist.linear, msg.twist.angular) if hasattr(msg, "twist") else \
        (msg.accel.linear, msg.accel.angular)
    lin.x, lin.y, ang.z = v3
    return msg


def _vec(stamp, u, n_wheels: int, joints):
    m = new_voltages(n_wheels, "wheels", joints)
    m.header.stamp.sec, m.header.stamp.nanosec = stamp
    set_volts(m, u)
    return m


class StateTopics:
    """The publishers of the ``~/`` topics of one controller node."""

    def __init__(self, node, controller: str, n_wheels: int = 3, joints=()):
        #: N and the wheel joints: the voltage topics' type and names (voltage_messages)
        self.n_wheels, self.joints = n_wheels, tuple(joints)
        volts = type(new_voltages(n_wheels, "wheels", joints))
        quiet = PublisherEventCallbacks(use_default_callbacks=False)

        def pub(kind, name):
            return node.create_publisher(kind, name, 10, event_callbacks=quiet)
        #: topic label -> publisher
        self.pubs = {
            "reference": pub(TwistStamped, "~/reference"),
            "error": pub(TwistStamped, "~/error"),
            "sigma": pub(TwistStamped, "~/sigma"),
            "gain": pub(AccelStamped, "~/gain"),
            "u_eq": pub(volts, "~/u_eq"),
            "u_sw": pub(volts, "~/u_sw"),
            "u": pub(volts, "~/u"),
            "status": pub(DiagnosticArray, "~/status"),
        }
        self.controller = controller    #: the law (read-only: fixed for the node's life)
        self.status = DiagnosticStatus(name="twomr controller_node", hardware_id=controller)

    def publish_step(self, t_ns: int, z_d, out, gain, dropped: int) -> None:
        """Publish one step's state: ``out`` (a ControlOutput) and the ``gain`` it used.

        A topic nobody subscribes to is skipped (its messages are not built):
        every step of a lockstep run waits for this node, and the eight
        messages cost it more than its law.
        """
        stamp = divmod(t_ns, 1_000_000_000)
        p = self.pubs
        if p["reference"].get_subscription_count():
            p["reference"].publish(_twist(TwistStamped(), stamp, "base_link", z_d))
        if p["error"].get_subscription_count():
            p["error"].publish(_twist(TwistStamped(), stamp, "base_link", out.e))
        if p["sigma"].get_subscription_count():
            p["sigma"].publish(_twist(TwistStamped(), stamp, "base_link",
                                      out.sigma if out.sigma is not None else ZERO3))
        if p["gain"].get_subscription_count():
            p["gain"].publish(_twist(AccelStamped(), stamp, "base_link", gain))
        for key in ("u_eq", "u_sw", "u"):
            if p[key].get_subscription_count():
                p[key].publish(_vec(stamp, getattr(out, key), self.n_wheels, self.joints))
        if p["status"].get_subscription_count():
            self.publish_status(t_ns, out, None, dropped)

    def publish_status(self, t_ns: int, out, holding, dropped: int) -> None:
        """Publish ``~/status``: saturation and scale of ``out``, or why the node holds."""
        st = self.status
        if holding is not None:
            st.level, st.message = DiagnosticStatus.ERROR, f"holding 0 V: {holding}"
            saturated, scale = False, 1.0
        else:
            saturated, scale = out.saturated, out.scale
            st.level = DiagnosticStatus.WARN if saturated else DiagnosticStatus.OK
            st.message = "voltage limited" if saturated else "ok"
        st.values = [KeyValue(key="saturated", value=str(saturated).lower()),
                     KeyValue(key="scale", value=repr(float(scale))),
                     KeyValue(key="holding", value="true" if holding else "false"),
                     KeyValue(key="odom_stamp_ns", value=str(t_ns)),
                     KeyValue(key="dropped", value=str(dropped)),
                     KeyValue(key="controller", value=self.controller)]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
        self.pubs["status"].publish(msg)
