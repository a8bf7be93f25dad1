"""The one source of truth for every parameter of every twomr node: the table.

Each :class:`~twomr_control.param_spec.ParamSpec` holds a parameter's name, default, unit, accepted
range and description.  The ROS nodes declare their parameters from these
specs (with ``ParameterDescriptor`` ranges), the offline simulator validates
the same YAML file against them, and ``twomr_msgs_docs/parameters.md`` is
generated from them.  The rules that involve more than one parameter are in
:mod:`.param_rules`.  Pure module: standard library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

# the table's shorthands (param_rows.py builds the rows)
from .param_rows import (covariance_row as _covariance_diagonal, geometry_rows as _geometry,
                         joint_names_row as _joint_names, row_bool as _b, row_double as _d,
                         row_string as _s, row_vec3 as _v3, tf_prefix_rows as _tf_prefix)
from .param_rules import check_consistency
from .param_spec import DOUBLE_ARRAY, FIXED, INTEGER, REBUILD, RESET, ParamError, ParamSpec


#: The plant's odometry covariances: its noise model adds to these (as the peer's names).
_PLANT_COVARIANCE = "odometry the plant publishes, before its noise model's variance is added"


# ------------------------------------------------------------------- plant
_PHYSICAL = dict(change=FIXED)

PLANT = (
    _d("mass", 9.5, "kg", "Robot mass m (paper Sect. 4).", 1e-3, 1e4, **_PHYSICAL),
    _d("inertia", 0.17, "kg m^2", "Yaw moment of inertia I (paper Sect. 4).",
       1e-6, 1e4, **_PHYSICAL),
    _d("wheel_mass", 0.2, "kg",
       "Mass of one wheel, for the robot description only (twomr urdf, "
       "robot_description): part of mass, which the model takes whole; the URDF's body "
       "gets the rest, and the wheels' share of the yaw inertia.", 1e-6, 100.0,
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
    _v3("disturbance_direction", (1.0, 1.0, 1.0), "-",
        "Per-wheel weights of the disturbance; equal weights make a pure yaw torque.",
        -10.0, 10.0),
    _v3("initial_pose", (0.0, 0.0, 0.0), "m, m, rad", "Initial pose [x, y, theta] in odom.",
        -1e6, 1e6, change=FIXED),
    _v3("initial_twist", (0.0, 0.0, 0.0), "m/s, m/s, rad/s",
        "Initial body twist [vx, vy, w].", -100.0, 100.0, change=FIXED),
    _d("step_period", 0.005, "s",
       "Control period: the plant holds each voltage command this long (zero-order hold) "
       "and publishes odometry once per period.", 1e-4, 1.0, change=FIXED),
    _d("integration_step", 0.001, "s",
       "Largest RK4 sub-step inside one step_period; the plant shortens it where the "
       "friction at rest is too stiff for it (twomr_control.model.stable_step: 1.03 ms for "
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

# -------------------------------------------------------------- controller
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


@dataclass
class Scenario:
    """Validated parameters of the three nodes, as one params file gives them."""

    plant: dict = field(default_factory=lambda: defaults("plant_node"))
    trajectory: dict = field(default_factory=lambda: defaults("trajectory_node"))
    controller: dict = field(default_factory=lambda: defaults("controller_node"))

    def by_node(self) -> dict:
        return {"plant_node": self.plant, "trajectory_node": self.trajectory,
                "controller_node": self.controller}
