"""The controller_node's rows of the parameter table (:mod:`.table` holds the whole).

The law and its gains (eqs. 18-20 and the PI baseline), the nominal model
the law is built on, the estimators, the reference limits, the measurement
(odometry or a ros2_control base's joint_states) and the node's timing.
Pure module: standard library.
"""

from __future__ import annotations

from .rows import PHYSICAL as _PHYSICAL
from .rows import (covariance_row as _covariance_diagonal, geometry_rows as _geometry,
                   joint_names_row as _joint_names, row_bool as _b, row_double as _d,
                   row_string as _s, row_vec3 as _v3, tf_prefix_rows as _tf_prefix)
from .spec import FIXED, INTEGER, REBUILD, RESET, ParamSpec

__all__ = ["CONTROLLER", "CONTROLLERS"]

CONTROLLERS = ("aismc", "ismc", "pid")

_SMC = dict(change=REBUILD, laws=("aismc", "ismc"))
_ADAPT = dict(change=REBUILD, laws=("aismc",))
_PID = dict(change=REBUILD, laws=("pid",))

CONTROLLER = (
    _s("controller", "aismc",
       "Control law: adaptive ISMC (eqs. 19-20), ISMC (eq. 18), or the PI(D) baseline.",
       CONTROLLERS, change=FIXED),
    _d("nominal_mass", 9.5, "kg", "Mass in the controller's nominal model.",
       1e-3, 1e4, **_PHYSICAL),
    _d("nominal_inertia", 0.17, "kg m^2", "Inertia in the nominal model.",
       1e-6, 1e4, **_PHYSICAL),
    _d("nominal_r_o", 0.17, "m", "Centre-to-wheel distance in the nominal model.",
       1e-3, 10.0, **_PHYSICAL),
    _d("nominal_alpha", 1.0, "N/V", "Motor force per volt in the nominal model.",
       1e-6, 1e4, **_PHYSICAL),
    _d("nominal_beta", 1.0, "kg/s", "Motor damping in the nominal model.", 0.0, 1e4,
       **_PHYSICAL),
    *_geometry("nominal_", " in the nominal model"),
    _s("friction_compensation", "none",
       "Add the nominal wheel friction in volts, u_f = f_hat(v) / alpha_hat (eq. 11), to "
       "the law's output: none (the paper's laws), reference (v = J_b z_d: the wheel "
       "speeds the reference asks for, free of measurement noise), or measured "
       "(v = J_b z_hat). See control_design.md.", ("none", "reference", "measured"),
       change=REBUILD),
    _d("nominal_mu_max", 0.26, "-", "Peak wheel friction coefficient in the nominal model "
       "(eq. 10); used by friction_compensation.", 0.0, 5.0, **_PHYSICAL),
    _d("nominal_k_friction", 1000.0, "s/m", "Sharpness k of the nominal atan friction law "
       "(eq. 10); used by friction_compensation.", 0.0, 1e7, **_PHYSICAL),
    _d("nominal_gravity", 9.8, "m/s^2", "Gravitational acceleration in the nominal "
       "friction (eq. 10); used by friction_compensation.", 0.0, 100.0, **_PHYSICAL),
    _v3("rho", (4.0, 4.0, 8.0), "1/s", "Integral gain of the sliding surface (eq. 15).",
        1e-9, 1e4, **_SMC),
    _v3("delta", (0.05, 0.05, 0.6), "m/s, m/s, rad/s",
        "Boundary-layer width of sat(sigma/delta) and tanh(sigma/delta) (eq. 18).",
        1e-9, 1e3, **_SMC),
    _s("switching", "sat", "Switching function: sat, tanh, or sign (chatters).",
       ("sat", "tanh", "sign"), **_SMC),
    _v3("ismc_gain", (1.5, 1.5, 12.0), "m/s^2, m/s^2, rad/s^2",
        "ISMC switching gain G (eq. 18).", 0.0, 1e5, change=REBUILD, laws=("ismc",)),
    _s("adaptation_law", "abs",
       "AISMC law: 'abs' a_hat_dot = g |sigma| (Lyapunov-consistent eq. 19), or 'plestan' "
       "a_hat_dot = g |sigma| sign(|sigma| - eps) (Plestan et al. 2010).", ("abs", "plestan"),
       **_ADAPT),
    _v3("adaptation_rate", (100.0, 100.0, 1500.0), "1/s^2",
        "Adaptation rate g of AISMC (a_hat_dot = g |sigma|).", 0.0, 1e7, **_ADAPT),
    _v3("adaptation_dead_zone", (0.025, 0.025, 0.3), "m/s, m/s, rad/s",
        "eps: no adaptation while |sigma| <= eps ('abs'); target |sigma| ('plestan').",
        0.0, 1e3, **_ADAPT),
    _v3("adaptation_leakage", (0.0, 0.0, 0.0), "1/s",
        "Leakage l (sigma-modification): a_hat_dot gets - l (a_hat - a_min), so gains that "
        "noise or a past disturbance raised come back down with time constant 1/l "
        "(0 = none, the paper's law).", 0.0, 1e4, **_ADAPT),
    _v3("a_hat_initial", (1.0, 1.0, 8.0), "m/s^2, m/s^2, rad/s^2",
        "Initial adaptive gain a_hat(0).", 0.0, 1e5, change=RESET, laws=("aismc",)),
    _v3("a_min", (0.1, 0.1, 1.0), "m/s^2, m/s^2, rad/s^2", "Lower clamp of a_hat.",
        0.0, 1e5, **_ADAPT),
    _v3("a_max", (5.0, 5.0, 60.0), "m/s^2, m/s^2, rad/s^2", "Upper clamp of a_hat.",
        0.0, 1e5, **_ADAPT),
    _v3("pid_kp", (20.0, 20.0, 40.0), "1/s", "PID baseline: proportional gain on e.",
        0.0, 1e5, **_PID),
    _v3("pid_ki", (100.0, 100.0, 400.0), "1/s^2", "PID baseline: integral gain on e.",
        0.0, 1e6, **_PID),
    _v3("pid_kd", (0.0, 0.0, 0.0), "-",
        "PID baseline: derivative gain on the measured twist (no kick on reference steps).",
        0.0, 1e3, **_PID),
    _s("twist_filter", "none",
       "Estimator between the measured twist and the law: none (the paper's), lowpass "
       "(first order), or observer (extended-state observer on the nominal model, fed with "
       "the applied voltages; no lag under a known input). See control_design.md.",
       ("none", "lowpass", "observer"), change=REBUILD),
    _v3("twist_filter_bandwidth", (40.0, 40.0, 40.0), "rad/s",
        "Bandwidth of twist_filter per channel: the low-pass corner, or the observer's "
        "double pole. Lower rejects more noise and adds more lag.", 0.1, 1e5,
        change=REBUILD),
    _s("integral_error", "estimate",
       "What the integral of the error in sigma (eq. 15; PI's integral) sums: the error of "
       "the twist estimate (estimate, the paper's; the same as measurement without a "
       "twist_filter) or of the measured twist (measurement: the sum of the odometry's "
       "twist, so the heading and travel it counted, without the estimator's lag; an "
       "observer's estimate trails a changing disturbance and that offset stays in its "
       "integral), or pose: the body-frame error of the measured pose against the "
       "reference path takes the integral's place, so counts-based odometry's pose, which "
       "does not random-walk, is driven to the path (needs friction_compensation or "
       "disturbance_compensation with the sliding mode laws). See control_design.md "
       "section 10.", ("estimate", "measurement", "pose"), change=REBUILD),
    _s("disturbance_compensation", "none",
       "Sliding mode laws: subtract the observer's estimate d_hat of the lumped unknown "
       "acceleration (friction and model errors left, the disturbance) in the equivalent "
       "control (observer), so the switching term covers only what the observer has not "
       "caught up with; none is the paper's law. Needs twist_filter observer.",
       ("none", "observer"), change=REBUILD),
    ParamSpec("twist_delay_steps", INTEGER, 0, "control_period",
              "How many control periods the odometry twist lags (known transport or driver "
              "delay); the observer predicts across them with the applied voltages. Needs "
              "twist_filter observer.", 0, 100, change=FIXED),
    _d("voltage_limit", 24.0, "V",
       "Per-wheel limit; larger commands are scaled down by one common factor.",
       0.1, 1000.0, change=REBUILD),
    _v3("max_reference_accel", (1.0, 1.0, 4.0), "m/s^2, m/s^2, rad/s^2",
        "Clip of the reference derivative estimate (z_d[k] - z_d[k-1]) / dt used as "
        "feed-forward; a step in the reference then adds at most this.", 0.0, 1e5, **_SMC),
    _v3("max_velocity", (0.0, 0.0, 0.0), "m/s, m/s, rad/s",
        "Reference limits: largest |z_d| per axis; a larger cmd_vel is scaled down as a "
        "whole (direction kept). 0 = no limit.", 0.0, 1e3, change=REBUILD),
    _v3("max_acceleration", (0.0, 0.0, 0.0), "m/s^2, m/s^2, rad/s^2",
        "Reference limits: largest rate of change of the reference while |z_d| grows, one "
        "scale on the whole twist; the law's feed-forward is the limited reference's "
        "derivative. 0 = no limit.", 0.0, 1e4, change=REBUILD),
    _v3("max_deceleration", (0.0, 0.0, 0.0), "m/s^2, m/s^2, rad/s^2",
        "Reference limits: the same while |z_d| shrinks (braking). 0 = no limit.",
        0.0, 1e4, change=REBUILD),
    _v3("max_jerk", (0.0, 0.0, 0.0), "m/s^3, m/s^3, rad/s^3",
        "Reference limits: largest change of the reference's acceleration per axis; the "
        "acceleration ramps down ahead of the target, max_velocity and zero crossings. "
        "0 = no limit.", 0.0, 1e6, change=REBUILD),
    _s("measurement", "odom",
       "Where the measured twist comes from: odom (nav_msgs/Odometry's body twist, the "
       "paper's) or joint_states (sensor_msgs/JointState of the three wheel joints, as a "
       "ros2_control base's joint_state_broadcaster publishes them: the twist by least "
       "squares from the wheel velocities over the nominal layout and "
       "nominal_wheel_radius; the controller then publishes that wheel odometry on odom).",
       ("odom", "joint_states"), change=FIXED),
    _joint_names(" (measurement joint_states); matched by name, in any order"),
    _d("nominal_wheel_radius", 0.05, "m",
       "Wheel radius of the wheel odometry (measurement joint_states).", 1e-3, 1.0,
       change=FIXED),
    _s("commands_topic", "wheel_voltages",
       "Topic of the voltages (std_msgs/Float64MultiArray, 3 values [V]); a ros2_control "
       "forward_command_controller named wheel_voltage_controller takes them on "
       "/wheel_voltage_controller/commands.", change=FIXED),
    _s("odom_frame", "odom", "frame_id of the wheel odometry (measurement joint_states).",
       change=FIXED),
    _s("base_frame", "base_link",
       "child_frame_id of the wheel odometry (measurement joint_states).", change=FIXED),
    *_tf_prefix(),
    _b("publish_tf", False,
       "Measurement joint_states: publish odom_frame -> base_frame of the wheel odometry "
       "on /tf (on where nothing else does: plant_node publishes its own).", change=FIXED),
    _covariance_diagonal("pose_covariance_diagonal", (1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-2),
                         "pose"),
    _covariance_diagonal("twist_covariance_diagonal", (1e-4, 1e-4, 1e6, 1e6, 1e6, 1e-3),
                         "twist"),
    _b("position_feedback", False,
       "Measurement joint_states: take the wheel speeds from the joint positions and "
       "their stamps (the mean speed over each interval, for a base that reports positions "
       "only, e.g. encoder counts) instead of the reported velocities. ros2_controllers' "
       "parameter of this name chooses the same (its default is true).", change=FIXED),
    _b("open_loop", False,
       "Measurement joint_states: the published wheel odometry integrates the reference "
       "the law tracks (the commands, as ros2_controllers' open_loop) instead of the "
       "measured wheel speeds; the law itself still closes its loop on the measured "
       "twist. While the controller holds 0 V the commanded twist is zero.", change=FIXED),
    _d("wheel_odometry_max_gap", 0.5, "s",
       "Measurement joint_states: a reading more than this after the previous one is not "
       "integrated over the gap (the speeds say nothing of it): the wheel odometry keeps "
       "its pose, restarts its time base and says so.", 0.0, 3600.0, low_open=True,
       change=FIXED),
    _s("mode", "event", "When to compute: on every odometry message (event) or on a "
       "timer of control_period with the latest odometry (timer).", ("event", "timer"),
       change=FIXED),
    _d("control_period", 0.005, "s",
       "Timer mode: control period; event mode: dt of the first step and watchdog period.",
       1e-4, 1.0, change=FIXED),
    _b("cmd_vel_stamped", False,
       "Subscribe to cmd_vel as geometry_msgs/TwistStamped instead of Twist.",
       change=FIXED),
    _d("reference_sync_period", 0.0, "s",
       "Lockstep: before computing for odometry stamped t, wait for a stamped reference "
       "with stamp > t - this (set to the trajectory's publish_period); 0 = no waiting.",
       0.0, 10.0, change=FIXED),
    _s("odom_qos", "reliable", "QoS of the odom subscription: reliable, or best_effort "
       "(sensor data) for drivers that publish best effort.", ("reliable", "best_effort"),
       change=FIXED),
    _d("odom_timeout", 0.05, "s",
       "Odometry older than this (by the node clock) makes the controller hold 0 V.",
       0.0, 60.0, low_open=True),
    _d("cmd_vel_timeout", 0.5, "s",
       "A reference older than this (stamp, or arrival for Twist) makes it hold 0 V; 0 "
       "disables the timeout (the last reference is held for ever: only for a source that "
       "repeats its reference, or a teleop you watch).",
       0.0, 600.0),
    _s("extra_publisher_action", "warn",
       "What to do while odom or cmd_vel has more than one publisher: warn (log it once "
       "and go on: a second reference source is often a teleop on purpose) or hold "
       "(0 V while the messages of several publishers interleave). Also reported on "
       "/diagnostics.", ("warn", "hold")),
    _d("diagnostics_period", 1.0, "s",
       "Period of the controller's status on /diagnostics (~/status has every step).",
       0.05, 60.0, change=FIXED),
    _b("publish_state", True, "Publish the ~/ state topics (reference, error, sigma, gain, "
       "u_eq, u_sw, u, status) every step.", change=FIXED),
)
