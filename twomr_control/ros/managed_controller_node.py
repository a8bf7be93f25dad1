"""``managed_controller_node``: ``controller_node`` as a managed (lifecycle) node.

Hardware bring-up in ROS 2 is sequenced through lifecycle transitions
(``ros2 lifecycle set /controller_node configure``, then ``activate``).  Same
node name, parameters, topics and law as :mod:`.controller_node`; only the
states differ:

* **unconfigured**: parameters are declared (and can be set); no topic
  exists, nothing is published;
* **inactive** (after ``configure``): the law is built and the topics exist;
  every odometry message is answered with 0 V (so a lockstep plant keeps
  stepping and a real driver gets explicit zeros), ``~/status`` says
  "inactive";
* **active** (after ``activate``): the integral of the error, the adaptive
  gains and the twist estimate are reset, and control starts with the next
  odometry;
* ``deactivate`` publishes 0 V at once and answers with 0 V again;
  ``cleanup`` removes the topics (back to unconfigured); ``shutdown``
  publishes 0 V and removes them.
"""

from __future__ import annotations

from rclpy.lifecycle import LifecycleNode, State, TransitionCallbackReturn

from .controller_node import ControllerNode
from .node_common import help_and_exit_if_asked
from .node_process import note_sigint, spin


class ManagedControllerNode(ControllerNode, LifecycleNode):
    """:class:`ControllerNode` driven by lifecycle transitions."""

    def __init__(self, argv=None, **node_options):
        LifecycleNode.__init__(self, "controller_node", **node_options)
        self.active = False
        self.ctrl = None
        self._entities = None             # what configure created, for cleanup
        self._declare(argv)
        self.get_logger().info("managed controller_node: unconfigured (configure, then "
                               "activate, to start control)")

    # ----------------------------------------------------------- transitions
    def on_configure(self, state: State) -> TransitionCallbackReturn:
        before = self._snapshot()
        try:
            self._setup()
        except ValueError as exc:         # a law the parameters cannot build
            self.get_logger().error(f"configure failed: {exc}")
            self._destroy(self._new_since(before))
            return TransitionCallbackReturn.FAILURE
        self._entities = self._new_since(before)
        self.holding = "inactive (lifecycle state)"
        self.get_logger().info("configured: inactive, answering odometry with 0 V")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: State) -> TransitionCallbackReturn:
        self.ctrl.reset()                 # integral, a_hat, estimator: a fresh start
        self.last_stamp_ns = None         # dt of the first step is control_period
        self.active = True
        self.get_logger().info("activated: integral and gains reset, controlling")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        self.active = False
        self._zero()
        self.get_logger().info("deactivated: holding 0 V")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: State) -> TransitionCallbackReturn:
        self._teardown()
        self.get_logger().info("cleaned up: unconfigured")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: State) -> TransitionCallbackReturn:
        self.active = False
        if self._entities is not None:
            self._zero()
            self._teardown()
        return TransitionCallbackReturn.SUCCESS

    # --------------------------------------------------------------- helpers
    def _zero(self) -> None:
        self.holding = "inactive (lifecycle state)"
        self.ctrl.hold()
        self._publish_voltages(self.zero_volts)

    def _teardown(self) -> None:
        self._destroy(self._entities or ())
        self._entities = None
        self.ctrl = None

    def _snapshot(self) -> tuple:
        return (set(self.publishers), set(self.subscriptions), set(self.timers),
                set(self.services))

    def _new_since(self, before) -> list:
        now = self._snapshot()
        kinds = ("pub", "sub", "timer", "service")
        return [(kind, e) for kind, (b, n) in zip(kinds, zip(before, now)) for e in n - b]

    def _destroy(self, entities) -> None:
        for kind, e in entities:
            {"pub": self.destroy_publisher, "sub": self.destroy_subscription,
             "timer": self.destroy_timer, "service": self.destroy_service}[kind](e)


DESCRIPTION = ("controller_node as a managed (lifecycle) node: the same parameters, topics "
               "and laws; unconfigured publishes nothing, inactive answers odometry with 0 V, "
               "activate resets the integral and gains and starts control, deactivate holds "
               "0 V at once. Drive it with ros2 lifecycle set /controller_node "
               "configure|activate|deactivate|cleanup|shutdown.")


def main(args=None):
    """Entry point of ``managed_controller_node``."""
    import sys

    import rclpy
    argv = sys.argv if args is None else args
    help_and_exit_if_asked(argv, "managed_controller_node", DESCRIPTION, "controller_node")
    note_sigint()
    rclpy.init(args=argv)
    spin(ManagedControllerNode(argv))


if __name__ == "__main__":
    main()
