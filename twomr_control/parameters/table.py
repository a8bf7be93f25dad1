"""The one source of truth for every parameter of every twomr node: the table.

Each :class:`~twomr_control.parameters.spec.ParamSpec` holds a parameter's name, default,
unit, accepted range and description.  The ROS nodes declare their parameters from these
specs (with ``ParameterDescriptor`` ranges), the offline simulator validates
the same YAML file against them, and ``twomr_msgs_docs/parameters.md`` is
generated from them.  The controller's rows are in :mod:`.controller_rows`;
the rules that involve more than one parameter are in :mod:`.rules`.
Pure module: standard library.
"""

from __future__ import annotations

import math

# the table's shorthands (rows.py builds the rows)
from .rows import (covariance_row as _covariance_diagonal, geometry_rows as _geometry,
                   joint_names_row as _joint_names, row_bool as _b, row_double as _d,
                   row_string as _s, row_vec3 as _v3, row_wheels as _w,
                   tf_prefix_rows as _tf_prefix)
from .controller_rows import CONTROLLER, CONTROLLERS
from .rows import PHYSICAL as _PHYSICAL
from .rules import check_consistency
from .spec import DOUBLE_ARRAY, FIXED, INTEGER, ParamError, ParamSpec

__all__ = ["CONTROLLER", "CONTROLLERS", "NODES", "PLANT", "PROFILES", "ParamError",
           "TRAJECTORY", "defaults", "spec_map", "validate_node"]


#: The plant's odometry covariances: its noise model adds to these (as the peer's names).
_PLANT_COVARIANCE = "odometry the plant publishes, before its noise model's variance is added"


# ------------------------------------------------------------------- plant

PLANT = (
    _d("mass", 9.5, "kg", "Robot mass m (paper Sect. 4).", 1e-3, 1e4, **_PHYSICAL),
    _d("inertia", 0.17, "kg m^2", "Yaw moment of inertia I (paper Sect. 4).",
       1e-6, 1e4, **_PHYSICAL),
    _d("wheel_mass", 0.2, "kg",
       "Mass of one wheel (hub and rollers), for the robot description (twomr urdf, "
       "robot_description) and the MuJoCo model (physics mujoco): part of mass, which the "
       "paper's model takes whole; their body gets the rest, and the wheels' share of the "
       "yaw inertia.", 1e-6, 100.0,
       change=FIXED),
    _d("r_o", 0.17, "m", "Distance from the geometric centre to each wheel (paper Sect. 4).",
       1e-3, 10.0, **_PHYSICAL),
    _d("mu_max", 0.26, "-", "Peak wheel friction coefficient (paper eq. 10).", 0.0, 5.0,
       **_PHYSICAL),
    _d("gravity", 9.8, "m/s^2", "Gravitational acceleration g.", 0.0, 100.0, **_PHYSICAL),
    _d("alpha", 1.0, "N/V", "Motor force per volt, F = alpha u - beta v (eq. 7).",
       1e-6, 1e4, **_PHYSICAL),
    _d("beta", 1.0, "kg/s", "Motor back-EMF damping (eq. 7).", 0.0, 1e4, **_PHYSICAL),
    _d("k_friction", 1000.0, "s/m", "Sharpness k of the atan friction law (eq. 10).",
       0.0, 1e7, **_PHYSICAL),
    *_geometry("", ""),
    _d("disturbance_amplitude", 5.0, "N",
       "Amplitude of the matched disturbance n = A dir cos(omega t + phase) (eq. 13).",
       0.0, 1e4),
    _d("disturbance_omega", 1.0, "rad/s", "Angular frequency of the disturbance.", 0.0, 1e4),
    _d("disturbance_phase", 0.0, "rad", "Phase of the disturbance.", -2 * math.pi, 2 * math.pi),
    _d("disturbance_t_start", 15.0, "s", "Disturbance is on for t_start <= t < t_end.",
       0.0, 1e7),
    _d("disturbance_t_end", 25.0, "s", "End of the disturbance window.", 0.0, 1e7),
    _w("disturbance_direction", (1.0, 1.0, 1.0), "-",
        "Per-wheel weights of the disturbance, one per wheel; equal weights on wheels of "
        "one circle make a pure yaw torque.",
        -10.0, 10.0),
    _v3("initial_pose", (0.0, 0.0, 0.0), "m, m, rad", "Initial pose [x, y, theta] in odom.",
        -1e6, 1e6, change=FIXED),
    _v3("initial_twist", (0.0, 0.0, 0.0), "m/s, m/s, rad/s",
        "Initial body twist [vx, vy, w].", -100.0, 100.0, change=FIXED),
    _d("step_period", 0.005, "s",
       "Control period: the plant holds each voltage command this long (zero-order hold) "
       "and publishes odometry once per period.", 1e-4, 1.0, change=FIXED),
    _s("physics", "paper",
       "What integrates the plant: paper (the paper's rim-force model, eq. 7-13, by RK4; the "
       "odometry pose is the true one) or mujoco (the MJCF of twomr mjcf in MuJoCo: a free "
       "body on wheels with passive rollers, contacts, wheel inertia and joint friction; "
       "the odometry is wheel odometry from the wheel joints' angles, the true pose on "
       "ground_truth/odom; twomr_msgs_docs/mujoco.md).", ("paper", "mujoco"), change=FIXED),
    ParamSpec("mujoco_rollers", INTEGER, 12, "-",
              "physics mujoco: passive rollers per wheel, in one plane.", 6, 64, change=FIXED),
    _d("mujoco_floor_friction", 1.0, "-",
       "physics mujoco: sliding friction coefficient of the roller-floor contact (traction).",
       0.05, 5.0, change=FIXED),
    _d("mujoco_rim_friction_fraction", 1.0, "-",
       "physics mujoco: Coulomb friction torque on each wheel's hinge, as a fraction of the "
       "paper's saturated rim friction mass gravity mu_max / 3 times wheel_radius (0: a "
       "frictionless hinge).", 0.0, 10.0, change=FIXED),
    _d("integration_step", 0.001, "s",
       "Largest RK4 sub-step inside one step_period; the plant shortens it where the "
       "friction at rest is too stiff for it (twomr_control.robot.model.stable_step: 1.03 ms for "
       "the paper's robot).", 1e-5, 0.1, change=FIXED),
    _d("voltage_limit", 24.0, "V", "Largest |voltage| the motor driver accepts per wheel.",
       0.1, 1000.0, change=FIXED),
    _d("input_timeout", 0.1, "s",
       "Dead-man: with no valid voltage message for this long the plant applies 0 V.",
       0.0, 60.0, low_open=True),
    _v3("odom_twist_noise_std", (0.0, 0.0, 0.0), "m/s, m/s, rad/s",
        "Standard deviation of Gaussian noise on the published body twist (0 = off).",
        0.0, 10.0),
    _v3("odom_pose_noise_std", (0.0, 0.0, 0.0), "m, m, rad",
        "Standard deviation of Gaussian noise on the published pose (0 = off).", 0.0, 10.0),
    _covariance_diagonal("pose_covariance_diagonal", (1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-2),
                         "pose", _PLANT_COVARIANCE),
    _covariance_diagonal("twist_covariance_diagonal", (1e-4, 1e-4, 1e6, 1e6, 1e6, 1e-3),
                         "twist", _PLANT_COVARIANCE),
    ParamSpec("noise_seed", INTEGER, 0, "-", "Seed of the sensor-noise generator.",
              0, 2**31 - 1, change=FIXED),
    ParamSpec("encoder_counts_per_rev", INTEGER, 0, "counts/rev",
              "Wheel encoders: counts per revolution of the encoder shaft after quadrature "
              "decoding (0 = no encoders: the twist is the true one plus "
              "odom_twist_noise_std). With encoders the published twist is J_b^-1 of the rim "
              "speeds 2 pi wheel_radius dN / (counts_per_rev gear_ratio step_period) from the "
              "count differences dN over each period, quantized as a real driver's.",
              0, 10**9, change=FIXED),
    _d("gear_ratio", 1.0, "-",
       "Encoder-shaft revolutions per wheel revolution (the gearbox ratio for an encoder "
       "on the motor shaft, 1 for one on the wheel).", 1e-3, 1e5, change=FIXED),
    _d("wheel_radius", 0.05, "m", "Wheel radius, used by the encoders, joint_states and the "
       "robot description (the dynamics work with rim speeds).", 1e-3, 1.0, change=FIXED),
    ParamSpec("odom_delay_steps", INTEGER, 0, "step_period",
              "Measurement delay: the odometry published at step k is the one measured at "
              "step k - this (stamped k, as a driver that stamps on publishing does). "
              "0 = none.", 0, 1000, change=FIXED),
    _d("voltage_slew_rate", 0.0, "V/s",
       "Motor driver slew limit: the applied voltage moves towards the command at most "
       "this fast (0 = unlimited).", 0.0, 1e7, change=FIXED),
    _d("voltage_dead_band", 0.0, "V",
       "Motor driver dead band: a command with |u_i| below this applies 0 V on that wheel "
       "(0 = none).", 0.0, 100.0, change=FIXED),
    _b("lockstep", False,
       "Lockstep simulation: publish /clock and advance one step_period only after the "
       "voltages computed from the latest odometry have arrived.", change=FIXED),
    _b("paused", False,
       "Hold the simulation: no steps while true (lockstep waits to start, real time "
       "skips ticks). twomr bringup --record starts paused until the recorder is matched."),
    _d("stop_time", 0.0, "s",
       "Lockstep: stop stepping once simulated time reaches this (0 = never).",
       0.0, 1e7, change=FIXED),
    _d("lockstep_resend_period", 0.5, "s",
       "Lockstep: wall time to wait for voltages before publishing the same odometry "
       "again (start-up, or a controller restart). A resend is harmless at any period: "
       "with lockstep_answers stamped only the answer stamped with the awaited step "
       "steps the plant.", 0.01, 60.0, change=FIXED),
    _s("lockstep_answers", "stamped",
       "Lockstep: which answer steps the plant. stamped: only a message on "
       "<commands_topic>_stamped (geometry_msgs/Vector3Stamped) whose stamp is the "
       "awaited odometry's; stale, duplicate and early answers are dropped and counted "
       "on /diagnostics (exact under any resend). unstamped: the first wheel_voltages "
       "message after each odometry (for a controller without the stamped topic; exact "
       "only while no resend happens, each resend is warned about).",
       ("stamped", "unstamped"), change=FIXED),
    _d("realtime_max_catch_up", 0.5, "s",
       "Real time: a tick that comes late integrates every step_period of wall time that "
       "elapsed, up to this much at once; a longer stall (a paused process) is no longer "
       "real time: the plant says so, counts it on /diagnostics and restarts its "
       "schedule, so its stamps jump ahead of its physics by the excess.",
       0.0, 60.0, low_open=True, change=FIXED),
    _s("extra_publisher_action", "hold",
       "What to do while wheel_voltages has more than one publisher (two controllers, or "
       "a second system on the domain): hold (apply 0 V while their messages interleave: "
       "they would fight over the motors) or warn (log it and go on). Said once per "
       "change, also on /diagnostics.",
       ("hold", "warn")),
    _d("diagnostics_period", 1.0, "s", "Period of the plant's status on /diagnostics.",
       0.05, 60.0, change=FIXED),
    _s("odom_frame", "odom", "frame_id of the published odometry.", change=FIXED),
    _s("base_frame", "base_link", "child_frame_id of the published odometry.",
       change=FIXED),
    *_tf_prefix(),
    _s("commands_topic", "wheel_voltages",
       "Topic the plant takes its voltages on (std_msgs/Float64MultiArray, 3 values [V]); "
       "/wheel_voltage_controller/commands makes it a stand-in for a ros2_control base "
       "with a forward_command_controller of that name.", change=FIXED),
    _b("publish_odom", True,
       "Publish odom; false makes the plant a stand-in for a ros2_control base, which "
       "reports joint_states only (the controller with measurement joint_states then "
       "publishes the wheel odometry on odom).", change=FIXED),
    _b("publish_tf", True,
       "Publish odom_frame -> base_frame on /tf (tf2_msgs/TFMessage, REP 105) with every "
       "odometry message, from the same pose; false where another node (a localization "
       "filter) publishes that transform.", change=FIXED),
    _b("publish_joint_states", True,
       "Publish joint_states (sensor_msgs/JointState) with every odometry message, as "
       "ros2_control's joint_state_broadcaster does: per wheel joint the position [rad] "
       "(the encoder counts with encoders, else the true rim travel / wheel_radius) and "
       "the velocity [rad/s] (J_b of the published twist / wheel_radius).",
       change=FIXED),
    _joint_names(""),
    _b("publish_ground_truth", True,
       "Publish the true state (no noise, delay or encoders) on ground_truth/odom "
       "(nav_msgs/Odometry) with every odometry message, to tell odometry error from "
       "control error.", change=FIXED),
    _b("publish_robot_description", False,
       "Publish the base's URDF (twomr urdf) on robot_description (std_msgs/String, "
       "transient local, as robot_state_publisher does) once at start.", change=FIXED),
)

# -------------------------------------------------------------- trajectory
PROFILES = ("paper_uturn", "constant", "segments", "excitation")

TRAJECTORY = (
    _s("profile", "paper_uturn",
       "Reference profile: the paper's U-turn, a constant twist, piecewise segments, or "
       "excitation (a multisine for twomr identify).",
       PROFILES, change=FIXED),
    _d("duration", 50.0, "s",
       "Length of the profile; after it the reference is a zero twist.", 0.0, 1e7,
       low_open=True, change=FIXED),
    _v3("constant_twist", (0.05, 0.0, 0.0), "m/s, m/s, rad/s",
        "Twist [vx, vy, w] of the 'constant' profile.", -100.0, 100.0, change=FIXED),
    ParamSpec("segments", DOUBLE_ARRAY, (0.0, 0.05, 0.0, 0.0), "s, m/s, m/s, rad/s",
              "Flat list of segments [t_start, vx, vy, w, t_start, ...] for the 'segments' "
              "profile; t_start strictly increasing, the twist held until the next one.",
              -1e7, 1e7, multiple_of=4, change=FIXED),
    _v3("excitation_amplitude", (0.1, 0.1, 0.6), "m/s, m/s, rad/s",
        "'excitation' profile: peak of each channel's multisine (the reference never "
        "exceeds it).", 0.0, 10.0, change=FIXED),
    ParamSpec("excitation_band", DOUBLE_ARRAY, (0.1, 1.5), "Hz",
              "'excitation' profile: lowest and highest frequency of the multisine.",
              1e-3, 100.0, length=2, change=FIXED),
    ParamSpec("excitation_tones", INTEGER, 4, "-",
              "'excitation' profile: sines per channel (interleaved over the band).",
              1, 50, change=FIXED),
    _d("excitation_rest", 0.0, "s",
       "'excitation' profile: the reference is zero for this long before the multisine "
       "starts (it then runs over the rest of 'duration'): a rest phase at the start, on which "
       "twomr tune --noise-from measures the sensor noise.", 0.0, 600.0, change=FIXED),
    _v3("accel_limit", (0.0, 0.0, 0.0), "m/s^2, m/s^2, rad/s^2",
        "Per-channel acceleration limit that makes the reference continuous (0 = steps).",
        0.0, 1e4, change=FIXED),
    _d("publish_period", 0.005, "s", "Period of cmd_vel messages.", 1e-4, 10.0,
       change=FIXED),
    _b("loop", False, "Restart the profile after 'duration' instead of stopping.",
       change=FIXED),
    _b("stamped", False, "Publish geometry_msgs/TwistStamped instead of Twist.",
       change=FIXED),
    _s("frame_id", "base_link", "header.frame_id of TwistStamped messages.", change=FIXED),
    _b("wait_for_subscriber", True,
       "Timer mode: start the profile (t = 0) only once cmd_vel has a subscriber that "
       "follows it (recorders such as twomr_bringup and rosbag2_recorder do not count), so "
       "a controller started later does not miss its beginning.", change=FIXED),
    _b("paused", False,
       "Publish nothing while true; the profile's t = 0 is the first tick after it turns "
       "false (with a follower on cmd_vel). twomr bringup --record in real time starts it "
       "paused until the recorder is matched."),
    _b("publish_on_clock", False,
       "Lockstep: publish on /clock messages (the sample for the publish_period boundary "
       "each one crosses), with the profile on absolute sim time, instead of on a timer.",
       change=FIXED),
)

NODES = {
    "plant_node": PLANT,
    "trajectory_node": TRAJECTORY,
    "controller_node": CONTROLLER,
}


def spec_map(node: str) -> dict:
    """``{name: ParamSpec}`` for one node."""
    return {s.name: s for s in NODES[node]}


def defaults(node: str) -> dict:
    """``{name: default}`` for one node."""
    return {s.name: s.default for s in NODES[node]}


def validate_node(node: str, overrides: dict) -> dict:
    """Defaults of ``node`` updated with validated ``overrides``.

    Raises :class:`ParamError` for an unknown key, a bad value, or an
    inconsistent combination.
    """
    specs = spec_map(node)
    values = defaults(node)
    for key, value in overrides.items():
        if key not in specs:
            raise ParamError(key, value, "a parameter of " + node + " (known: "
                             + ", ".join(sorted(specs)) + ")", node)
        values[key] = specs[key].validate(value, node)
    check_consistency(node, values)
    return values
