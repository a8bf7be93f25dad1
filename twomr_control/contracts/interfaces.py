"""Every topic of the twomr system, in the one table the docs, recorder and tests read.

Pure module (standard library only).

Names are relative (resolved in the node's namespace) unless they start with
``/``; ``~/`` names are private to the controller node
(``controller_node/<name>``).
"""

from __future__ import annotations

from typing import NamedTuple

from .modes import ENDPOINT_WHEN, EVERY_MODE, STALL_WATCH, holds


class Topic(NamedTuple):
    name: str           # as the node creates it
    type: str           # ROS type, pkg/msg/Type
    publisher: str      # node(s) that publish it, comma-separated; "" for a user's tool
    subscribers: tuple  # nodes that subscribe to it
    units: str
    rate: str
    qos: str
    description: str
    when: str = ""      # a condition of the graph (see CONDITIONS); "" always


class Service(NamedTuple):
    name: str           # as the node creates it
    type: str           # ROS type, pkg/srv/Type
    server: str         # node that offers it
    description: str
    when: str = ""


#: What a topic's or service's ``when`` names: the graph has it only then.
CONDITIONS = {"lockstep": "twomr bringup --lockstep (plant_node.lockstep)",
              "description": "plant_node.publish_robot_description",
              "joint_states": "controller_node.measurement joint_states"}


RELIABLE = "reliable, volatile, keep last 10"

TOPICS = (
    Topic("wheel_voltages", "std_msgs/msg/Float64MultiArray", "controller_node",
          ("plant_node",), "V",
          "one per odometry message (event mode) or per control_period (timer mode)",
          RELIABLE,
          "Exactly 3 values u1, u2, u3 in the wheel order of model.md (wheel 1 on the body's "
          "+x axis, drive direction +y; wheels 2, 3 at 2 pi/3, 4 pi/3 rad); "
          "layout.dim[0] = {label: wheel, size: 3, stride: 3}. A base of N wheels "
          "(model.md section 8): N values in the order of wheel_angles, size and stride N."),
    Topic("wheel_voltages_stamped", "geometry_msgs/msg/Vector3Stamped", "controller_node",
          ("plant_node",), "V",
          "one per odometry message answered, while subscribed (a lockstep plant, a "
          "recording)", RELIABLE,
          "The same voltages as wheel_voltages, x, y, z = u1, u2, u3 (N != 3 wheels: "
          "sensor_msgs/msg/JointState, name = wheel_joint_names, effort = u1 .. uN), "
          "with header.stamp = "
          "the stamp of the odometry (or joint_states) they answer and frame_id wheels; "
          "the topic is <commands_topic>_stamped. A lockstep plant steps only on the answer "
          "stamped with the step it waits for (plant_node.lockstep_answers), so resends "
          "and late answers cannot shift the pairing; bags pair voltages with steps by it. "
          "The watchdog's 0 V (no odometry) answers no odometry and goes on wheel_voltages "
          "only."),
    Topic("applied_voltages", "geometry_msgs/msg/Vector3Stamped", "plant_node", (), "V",
          "one per step while subscribed (a recording)", RELIABLE,
          "What the plant held over the step that starts at header.stamp (the stamp of "
          "the odometry published at its start): the accepted command, or 0 V under the "
          "dead-man or a second publisher, before the driver's dead band and slew. "
          "x, y, z = wheels 1, 2, 3 (N != 3: JointState effort, as wheel_voltages_stamped). "
          "Bags check and use it: twomr rerun, identify and "
          "report refuse a lockstep bag whose applied voltages differ from the answers "
          "stamped with the same step."),
    Topic("odom", "nav_msgs/msg/Odometry", "plant_node, controller_node", ("controller_node",),
          "m, rad, m/s, rad/s", "1 / step_period (200 Hz in the paper config)",
          RELIABLE + " (controller side: parameter odom_qos)",
          "header.stamp = time of the state; frame_id odom, child_frame_id base_link; "
          "pose in odom, twist in base_link (REP 105): linear.x = vx, linear.y = vy, "
          "angular.z = w. Covariances: see topics.md. controller_node publishes its wheel "
          "odometry here with measurement joint_states (it then does not read it)."),
    Topic("cmd_vel", "geometry_msgs/msg/Twist", "trajectory_node", ("controller_node",),
          "m/s, rad/s", "1 / publish_period; every sim tick in lockstep", RELIABLE,
          "Desired body twist: linear.x = vx_d, linear.y = vy_d, angular.z = w_d. "
          "geometry_msgs/msg/TwistStamped instead when trajectory_node.stamped and "
          "controller_node.cmd_vel_stamped are true (lockstep always uses it); a "
          "TwistStamped stamped 0 is read as stamped now (as ros2_controllers reads it), "
          "except with reference_sync_period, where 0 is the profile's start."),
    Topic("joint_states", "sensor_msgs/msg/JointState", "plant_node", ("controller_node",),
          "rad, rad/s",
          "with every odom message while subscribed (plant_node.publish_joint_states)",
          RELIABLE,
          "One joint per wheel as ros2_control's joint_state_broadcaster publishes them: name "
          "= wheel_joint_names (wheels 1, 2, 3), position [rad] (the encoder counts with "
          "encoders, else the true travel), velocity [rad/s] (J_b of odom's twist / "
          "wheel_radius, positive along the wheel's drive direction), effort empty. "
          "controller_node subscribes to it instead of odom with measurement joint_states."),
    Topic("/tf", "tf2_msgs/msg/TFMessage", "plant_node, controller_node", (),
          "m, rad", "with every odom message while subscribed (plant_node.publish_tf)",
          "reliable, volatile, keep last 100",
          "odom -> base_link (REP 105) from the same pose as odom, same stamp. With "
          "measurement joint_states and publish_tf, controller_node publishes the transform "
          "of its wheel odometry instead (switch the plant's off)."),
    Topic("ground_truth/odom", "nav_msgs/msg/Odometry", "plant_node", (),
          "m, rad, m/s, rad/s",
          "with every odom message while subscribed (plant_node.publish_ground_truth)",
          RELIABLE,
          "The simulated robot's true pose and body twist (no noise, encoders or delay), "
          "stamped as the odom message it goes with; twomr report compares the two paths."),
    Topic("robot_description", "std_msgs/msg/String", "plant_node", (), "-",
          "once at start (plant_node.publish_robot_description)",
          "reliable, transient local, keep last 1 (as robot_state_publisher)",
          "The base's URDF (twomr urdf): a massless root link (base_frame), the body's "
          "mass and inertia on a fixed child (base_link when base_frame is base_footprint, "
          "REP 120), three continuous wheel joints whose links have inertia and collision "
          "cylinders; urdfdom and MuJoCo load it. Only plant_node publishes it: one per robot.",
          "description"),
    Topic("/clock", "rosgraph_msgs/msg/Clock", "plant_node",
          ("controller_node", "trajectory_node"), "s", "one per step in lockstep only",
          "reliable, transient local, keep last 10 (a late reader gets the latest time; "
          "subscribers: the rclpy clock QoS)",
          "Simulation time; published by the plant in lockstep mode only.", "lockstep"),
    Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "plant_node, controller_node",
          (), "-", "every diagnostics_period (1 s) per node", RELIABLE,
          "Where rqt_robot_monitor and diagnostic_aggregator look. One DiagnosticStatus per "
          "message, name '<node>: plant' or '<node>: controller'. Plant keys: mode, "
          "sim_time, deadline_misses, caught_up_steps (real time: steps integrated by late "
          "ticks), realtime_resets (stalls beyond realtime_max_catch_up), resends "
          "(lockstep), dropped_answers (lockstep answers not applied) with its parts "
          "dropped_stale, dropped_early, dropped_unsolicited, dead_man, ignored_inputs, "
          "extra_publishers, paused; "
          "level ERROR while applying 0 V (dead-man, or a second wheel_voltages publisher "
          "with extra_publisher_action hold), WARN on deadline misses, stalls or a second "
          "publisher. Controller keys: controller, holding (the reason, or empty), "
          "saturated, dropped, extra_publishers (on odom / cmd_vel), and since start: steps "
          "(control steps), gain_min / gain_max (a_hat or G per channel) and integral_term_max "
          "(largest |sigma - e| = rho |int e|); ERROR while holding "
          "0 V, WARN while limited or with a second publisher."),
    Topic("~/reference", "geometry_msgs/msg/TwistStamped", "controller_node", (),
          "m/s, rad/s", "one per control step while subscribed", RELIABLE,
          "The reference z_d the step used; header.stamp = stamp of the odometry it used."),
    Topic("~/error", "geometry_msgs/msg/TwistStamped", "controller_node", (),
          "m/s, rad/s", "one per control step while subscribed", RELIABLE,
          "e = z_d - z (eq. 14) as a twist; same stamp as ~/reference."),
    Topic("~/sigma", "geometry_msgs/msg/TwistStamped", "controller_node", (),
          "m/s, rad/s", "one per control step while subscribed", RELIABLE,
          "Sliding variable sigma = e + rho int(e) (eq. 15); zeros for pid."),
    Topic("~/gain", "geometry_msgs/msg/AccelStamped", "controller_node", (),
          "m/s^2, rad/s^2", "one per control step while subscribed", RELIABLE,
          "Switching gain in use: a_hat (aismc, eq. 19) or G (ismc); zeros for pid."),
    Topic("~/u_eq", "geometry_msgs/msg/Vector3Stamped", "controller_node", (), "V",
          "one per control step while subscribed", RELIABLE,
          "Equivalent control (eq. 17) before limiting; x, y, z = wheels 1, 2, 3 (N != 3 "
          "wheels: JointState effort)."),
    Topic("~/u_sw", "geometry_msgs/msg/Vector3Stamped", "controller_node", (), "V",
          "one per control step while subscribed", RELIABLE,
          "Switching part (eqs. 18, 20; pid: the PI part) before limiting; x, y, z = wheels."),
    Topic("~/u", "geometry_msgs/msg/Vector3Stamped", "controller_node", (), "V",
          "one per control step while subscribed", RELIABLE,
          "The voltages published on wheel_voltages, stamped with the odometry they answer "
          "(N != 3 wheels: JointState effort)."),
    Topic("~/set_pose", "geometry_msgs/msg/PoseWithCovarianceStamped", "",
          ("controller_node",), "m, rad", "when a user sets the pose", RELIABLE,
          "Puts the wheel odometry at this pose (rviz's 2D Pose Estimate can be remapped "
          "here), as the peer's set-pose offers; with measurement joint_states.",
          "joint_states"),
    Topic("~/status", "diagnostic_msgs/msg/DiagnosticArray", "controller_node", (), "-",
          "one per control step while subscribed", RELIABLE,
          "One DiagnosticStatus: level OK / WARN (limited) / ERROR (holding zero), message, "
          "and key-values saturated, scale, holding, odom_stamp_ns, controller."),
)


SERVICES = (
    Service("~/reset_odometry", "std_srvs/srv/Trigger", "controller_node",
            "The wheel odometry's pose back to 0, 0, 0 (the peer's reset_odometry).",
            "joint_states"),
)

#: Every rclpy node's own services (parameters, type descriptions): name -> type.
PARAMETER_SERVICES = {
    "~/describe_parameters": "rcl_interfaces/srv/DescribeParameters",
    "~/get_parameter_types": "rcl_interfaces/srv/GetParameterTypes",
    "~/get_parameters": "rcl_interfaces/srv/GetParameters",
    "~/get_type_description": "type_description_interfaces/srv/GetTypeDescription",
    "~/list_parameters": "rcl_interfaces/srv/ListParameters",
    "~/set_parameters": "rcl_interfaces/srv/SetParameters",
    "~/set_parameters_atomically": "rcl_interfaces/srv/SetParametersAtomically"}

#: The three nodes of a twomr system.
NODES = ("plant_node", "trajectory_node", "controller_node")
#: The nodes a recording bring-up starts paused and un-pauses through their
#: ``set_parameters`` service once its recorder is matched (twomr_sim/ros/unpause.py).
UNPAUSED = ("plant_node", "trajectory_node")

#: What rclpy's lifecycle state machine gives a managed node (managed_controller_node).
LIFECYCLE_SERVICES = {
    "~/change_state": "lifecycle_msgs/srv/ChangeState",
    "~/get_state": "lifecycle_msgs/srv/GetState",
    "~/get_available_states": "lifecycle_msgs/srv/GetAvailableStates",
    "~/get_available_transitions": "lifecycle_msgs/srv/GetAvailableTransitions",
    "~/get_transition_graph": "lifecycle_msgs/srv/GetAvailableTransitions"}
#: The lifecycle state machine's topic: one message per transition.
LIFECYCLE_TOPICS = {"~/transition_event": "lifecycle_msgs/msg/TransitionEvent"}


class Principal(NamedTuple):
    """Something that joins the graph with an identity (an SROS2 enclave) of its own."""

    enclave: str      # last part of its enclave path, /twomr[/ns]/<enclave>
    node: str         # its ROS node name (bring-up's own: this plus _<pid>)
    runs: str         # what runs in it


#: Every process of the package that joins a robot's graph, each in an enclave of its own.
#: The tools' nodes (bring-up's supervisor and recorder, check-driver) are made by
#: twomr_sim.ros.session.private_node without parameter or type-description services,
#: so they own no service and their names may carry a process id.
PRINCIPALS = (
    Principal("plant_node", "plant_node", "the simulated base (ros2 run twomr plant_node)"),
    Principal("trajectory_node", "trajectory_node", "the reference (trajectory_node)"),
    Principal("controller_node", "controller_node", "the controller (controller_node)"),
    Principal("managed_controller_node", "controller_node",
              "the controller as a lifecycle node (managed_controller_node)"),
    Principal("twomr_bringup", "twomr_bringup",
              "twomr bringup's supervisor and recorder (node twomr_bringup_<pid>)"),
    Principal("twomr_check_driver", "twomr_check_driver", "twomr check-driver"))


def publishers(t: Topic) -> tuple:
    """Return the nodes that publish ``t`` (its comma-separated ``publisher``)."""
    return tuple(p.strip() for p in t.publisher.split(",") if p.strip())


def resolved(name: str, namespace: str = "/", node: str = "controller_node") -> str:
    """Fully qualified topic name as it appears on the ROS graph."""
    ns = namespace.rstrip("/")
    if name.startswith("/"):
        return name
    if name.startswith("~/"):
        return f"{ns}/{node}/{name[2:]}"
    return f"{ns}/{name}"


#: The topics of stamped wheel voltages: Vector3Stamped for three wheels, JointState
#: (effort = the N voltages) for N != 3 (twomr_control.ros.voltage_messages).
STAMPED_VOLTAGES = ("wheel_voltages_stamped", "applied_voltages", "~/u_eq", "~/u_sw", "~/u")


def voltages_type(n_wheels: int) -> str:
    """Return the ROS type of the stamped voltages of ``n_wheels`` wheels."""
    return "geometry_msgs/msg/Vector3Stamped" if n_wheels == 3 else \
        "sensor_msgs/msg/JointState"


def expected_graph(namespace: str = "/", stamped_cmd_vel: bool = False,
                   lockstep: bool = False, description: bool = False,
                   commands_topic: str = "wheel_voltages", n_wheels: int = 3) -> dict:
    """Return ``{resolved name: type}`` of what the three nodes create (not /rosout etc.).

    The default system's: ``/clock`` with ``lockstep``, ``robot_description``
    with ``description`` (plant_node.publish_robot_description), the voltages
    on ``commands_topic`` (the nodes' parameter of that name), the stamped
    voltages (:data:`STAMPED_VOLTAGES`) of ``n_wheels`` wheels.
    """
    out = {}
    on = {"lockstep": lockstep, "description": description, "joint_states": False}
    for t in TOPICS:
        if t.when and not on[t.when]:
            continue
        typ = t.type
        if t.name == "cmd_vel" and stamped_cmd_vel:
            typ = "geometry_msgs/msg/TwistStamped"
        if t.name in STAMPED_VOLTAGES:
            typ = voltages_type(n_wheels)
        name = {"wheel_voltages": commands_topic,
                "wheel_voltages_stamped": stamped_commands_topic(commands_topic)}.get(
                    t.name, t.name)
        out[resolved(name, namespace)] = typ
    return out


def node_interfaces(namespace: str = "/", commands_topic: str = "wheel_voltages",
                    mode=EVERY_MODE) -> dict:
    """Return what each principal may use: ``{enclave: {kind: {resolved name: type}}}``.

    Keys are the ``enclave`` names of :data:`PRINCIPALS` (the three nodes under
    their own names).  ``kind`` is ``publish``, ``subscribe`` (topics), ``reply``
    (services it offers) and ``request`` (services it calls).  ``mode``
    (:func:`graph_mode`; default: every mode at once) keeps what a run of that
    mode creates: for the nodes the topics and services of :data:`TOPICS` and
    :data:`SERVICES` that :data:`ENDPOINT_WHEN` keeps, the voltages on
    ``commands_topic``, and what every rclpy node creates by itself
    (``/rosout``, ``/parameter_events``, :data:`PARAMETER_SERVICES`); the
    managed controller adds the lifecycle's services and topic.  Bring-up's
    supervisor reads ``/clock`` in lockstep (and :data:`STALL_WATCH` during a
    stall), ``cmd_vel`` in real time; recording, its recorder reads every topic
    of the run's graph (:func:`expected_graph`, what it records) and it calls the
    ``set_parameters`` service of the nodes it starts paused (:data:`UNPAUSED`:
    the plant; in real time the trajectory too).  check-driver reads the
    measurement's topic and ``applied_voltages`` and commands the wheels.  The
    least-privilege policy (:mod:`twomr_control.contracts.security_policy`) is
    written from it, and tests compare it with the live graph in each mode.
    """
    out = {p.enclave: {"publish": {}, "subscribe": {}, "reply": {}, "request": {}}
           for p in PRINCIPALS}
    rename = {"wheel_voltages": commands_topic,
              "wheel_voltages_stamped": stamped_commands_topic(commands_topic)}
    types = {}
    for t in TOPICS:
        typ = " or ".join([t.type] + (["geometry_msgs/msg/TwistStamped"]
                                      if t.name == "cmd_vel" else []))
        types[t.name] = typ
        for kind, nodes in (("publish", publishers(t)), ("subscribe", t.subscribers)):
            for n in nodes:
                when = ENDPOINT_WHEN.get((n, kind, t.name), ())
                if kind == "publish" and n == "controller_node" and t.name.startswith("~/"):
                    when = ("publish_state",)
                if holds(when, mode):
                    out[n][kind].setdefault(resolved(rename.get(t.name, t.name), namespace, n),
                                            typ)
    for s in SERVICES:
        if holds(ENDPOINT_WHEN.get((s.server, "reply", s.name), ()), mode):
            out[s.server]["reply"][resolved(s.name, namespace, s.server)] = s.type
    for n in NODES:
        for name, typ in PARAMETER_SERVICES.items():
            out[n]["reply"][resolved(name, namespace, n)] = typ
    managed = out["managed_controller_node"]
    for kind, names in out["controller_node"].items():
        managed[kind].update(names)
    for name, typ in LIFECYCLE_SERVICES.items():
        managed["reply"][resolved(name, namespace)] = typ
    for name, typ in LIFECYCLE_TOPICS.items():
        managed["publish"][resolved(name, namespace)] = typ
    _supervisor(out["twomr_bringup"], namespace, commands_topic, mode, types, rename)
    driver = out["twomr_check_driver"]
    for name, flag in (("odom", "odom_measurement"), ("joint_states", "joint_states")):
        if flag in mode:
            driver["subscribe"][resolved(name, namespace)] = types[name]
    driver["publish"][resolved(commands_topic, namespace)] = "std_msgs/msg/Float64MultiArray"
    driver["subscribe"][resolved("applied_voltages", namespace)] = \
        "geometry_msgs/msg/Vector3Stamped"       # what the driver says it applied
    for d in out.values():
        d["publish"]["/rosout"] = "rcl_interfaces/msg/Log"
        d["publish"]["/parameter_events"] = "rcl_interfaces/msg/ParameterEvent"
    return out


def _supervisor(sup: dict, namespace: str, commands_topic: str, mode, types, rename) -> None:
    """Fill bring-up's supervisor's (and recorder's) entry of :func:`node_interfaces`."""
    if "lockstep" in mode:
        sup["subscribe"]["/clock"] = types["/clock"]
        for name in STALL_WATCH:
            sup["subscribe"][resolved(rename.get(name, name), namespace)] = types[name]
    if "real_time" in mode:
        sup["subscribe"][resolved("cmd_vel", namespace)] = types["cmd_vel"]
    if "record" not in mode:
        return
    by_name = {resolved(rename.get(t.name, t.name), namespace): types[t.name] for t in TOPICS}
    for lockstep in [v for v, flag in ((True, "lockstep"), (False, "real_time")) if flag in mode]:
        for name in expected_graph(namespace, lockstep=lockstep,
                                   description="description" in mode,
                                   commands_topic=commands_topic):
            sup["subscribe"].setdefault(name, by_name[name])
    for n in UNPAUSED:
        if n == "trajectory_node" and "real_time" not in mode:
            continue                      # in lockstep it follows /clock: never paused
        sup["request"][resolved("~/set_parameters", namespace, n)] = \
            PARAMETER_SERVICES["~/set_parameters"]


def frame_ids(values: dict, namespace: str) -> tuple:
    """``(odom frame, base frame)`` of a node's ``values``, prefixed as ros2_controllers does.

    The prefix is ``tf_frame_prefix``, or the node's ``namespace`` when that is
    empty; ``/`` (or the root namespace) is none; the result has no leading
    ``/`` and one ``/`` before the frame (``robot1/odom``).
    """
    odom, base = values["odom_frame"], values["base_frame"]
    if not values.get("tf_frame_prefix_enable", True):
        return odom, base
    prefix = (values.get("tf_frame_prefix") or namespace or "").strip("/")
    return (f"{prefix}/{odom}", f"{prefix}/{base}") if prefix else (odom, base)


def stamped_commands_topic(commands_topic: str) -> str:
    """Name the stamped companion of a voltage topic: ``<commands_topic>_stamped``.

    ``wheel_voltages`` -> ``wheel_voltages_stamped``;
    ``/wheel_voltage_controller/commands`` -> ``/wheel_voltage_controller/commands_stamped``.
    """
    return commands_topic + "_stamped"


#: Topics every rclpy node creates by itself; not part of the twomr interface.
ROS_INFRASTRUCTURE = ("/rosout", "/parameter_events")
