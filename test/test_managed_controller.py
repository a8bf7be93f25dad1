"""``managed_controller_node`` over DDS, driven through the lifecycle services."""

import pytest

from twomr_control.laws.controllers import make_controller
from twomr_control.parameters.table import defaults

from conftest import PAPER_CONFIG
from ros_helpers import (controller_peer, next_domain, odom_msg, ros_node, service_answer,
                         start_node)

pytestmark = pytest.mark.dds
rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import Twist  # noqa: E402
from lifecycle_msgs.msg import Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402

ERR_Z = (0.01, 0.0, 0.05)            # a measured twist away from the reference
REF = (0.05, 0.0, 0.2)


#: The state each transition the test makes leads to.
TARGET = {Transition.TRANSITION_CONFIGURE: "inactive", Transition.TRANSITION_ACTIVATE: "active",
          Transition.TRANSITION_DEACTIVATE: "inactive",
          Transition.TRANSITION_CLEANUP: "unconfigured",
          Transition.TRANSITION_UNCONFIGURED_SHUTDOWN: "finalized"}


def _state(spin, get) -> str:
    """The node's lifecycle state (a query: sent again if its response is lost)."""
    assert get.wait_for_service(timeout_sec=10.0), "lifecycle service missing"
    return service_answer(spin, lambda: get.call_async(GetState.Request()),
                          "controller_node/get_state").current_state.label


def _change(spin, change, get, tid, log) -> str:
    """Make transition ``tid``; return the state it led to.

    A transition is not idempotent, so a lost response is not answered by
    sending it again: the state is asked instead, and must be the target.
    """
    assert change.wait_for_service(timeout_sec=10.0), "lifecycle service missing"
    fut = change.call_async(ChangeState.Request(transition=Transition(id=tid)))
    if spin(20.0, until=fut.done):
        assert fut.result().success, log()
    else:
        assert _state(spin, get) == TARGET[tid], log()
    return _state(spin, get)


def test_lifecycle_states_gate_the_voltages(tmp_path):
    d = next_domain()
    ctrl = start_node("managed_controller_node", d, tmp_path, PAPER_CONFIG,
                      ["-p", "odom_timeout:=30.0", "-p", "cmd_vel_timeout:=600.0"])
    answers = []
    try:
        with ros_node(d) as (node, spin):
            change = node.create_client(ChangeState, "controller_node/change_state")
            get = node.create_client(GetState, "controller_node/get_state")

            def transition(tid):
                return _change(spin, change, get, tid, ctrl.log)

            assert _state(spin, get) == "unconfigured"
            # unconfigured: no topic at all
            assert node.count_publishers("wheel_voltages") == 0
            assert node.count_subscribers("odom") == 0

            assert transition(Transition.TRANSITION_CONFIGURE) == "inactive"
            odom_pub, cmd_pub = controller_peer(node, spin, lambda u: answers.append(tuple(u)))
            cmd = Twist()
            cmd.linear.x, cmd.angular.z = REF[0], REF[2]
            cmd_pub.publish(cmd)
            spin(0.3)
            k = 0

            def step(z):
                nonlocal k
                k += 1
                n = len(answers)
                odom_pub.publish(odom_msg(k * 5_000_000, *z))
                assert spin(5.0, until=lambda: len(answers) > n), ctrl.log()
                return answers[-1]

            # inactive: odometry is answered, with 0 V
            assert step(ERR_Z) == (0.0, 0.0, 0.0)
            assert step(ERR_Z) == (0.0, 0.0, 0.0)

            assert transition(Transition.TRANSITION_ACTIVATE) == "active"
            active = [step(ERR_Z) for _ in range(5)]
            n = len(answers)
            assert transition(Transition.TRANSITION_DEACTIVATE) == "inactive"
            # deactivate publishes 0 V at once, before any new odometry
            assert spin(2.0, until=lambda: len(answers) > n)
            assert answers[n] == (0.0, 0.0, 0.0)
            assert step(ERR_Z) == (0.0, 0.0, 0.0)
            # activate again: the integral and gains start over
            assert transition(Transition.TRANSITION_ACTIVATE) == "active"
            again = [step(ERR_Z) for _ in range(5)]

            assert transition(Transition.TRANSITION_DEACTIVATE) == "inactive"
            assert transition(Transition.TRANSITION_CLEANUP) == "unconfigured"
            assert spin(5.0, until=lambda: node.count_publishers("wheel_voltages") == 0)
            assert transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN) == "finalized"
        assert ctrl.alive()
    finally:
        ctrl.stop()
    # the core, fresh, on the same inputs: dt of the first step is control_period,
    # then the 5-ms stamp differences
    core = make_controller(defaults("controller_node"))
    expected = [core.update(ERR_Z, REF, 0.005).u for _ in range(5)]
    assert active == expected
    assert again == expected          # reset on activate: the same first outputs
    assert any(abs(u) > 0.01 for u in active[0])
    log = ctrl.log()
    assert "activated: integral and gains reset" in log and "deactivated" in log
