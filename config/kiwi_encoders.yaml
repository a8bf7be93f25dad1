# The paper's U-turn on a small kiwi base with wheel encoders (issue: real base).
# The plant block is paper_uturn.yaml's robot with the sensor a real driver has:
# odometry twist from encoder count differences every 5 ms, quantized (typical
# values and their sources: twomr_msgs_docs/real_base.md). The controller block is
# the noise-robust AISMC of twomr_msgs_docs/control_design.md: an observer on the
# twist, a boundary layer wide enough that the noise left does not set the
# voltages, and room above the gains the U-turn needs.
# Run:  twomr sim --params config/kiwi_encoders.yaml --controllers aismc,ismc,pid
#       twomr bringup --params config/kiwi_encoders.yaml --lockstep --record out/kiwi

plant_node:
  ros__parameters:
    # Paper Sect. 4.
    mass: 9.5                 # m [kg]
    inertia: 0.17             # I [kg m^2]
    r_o: 0.17                 # centre-to-wheel distance [m]
    mu_max: 0.26              # [-]
    gravity: 9.8              # [m/s^2]
    # Not in the paper: published values (model.md section 5).
    alpha: 1.0                # [N/V]  Kalmar-Nagy et al. 2004
    beta: 1.0                 # [kg/s] Kalmar-Nagy et al. 2004
    k_friction: 1000.0        # [s/m]  Williams et al. 2002
    # n = 5 cos(t) N on every wheel for 15 s <= t < 25 s (a pure yaw torque).
    disturbance_amplitude: 5.0
    disturbance_omega: 1.0
    disturbance_phase: 0.0
    disturbance_t_start: 15.0
    disturbance_t_end: 25.0
    disturbance_direction: [1.0, 1.0, 1.0]
    initial_pose: [0.0, 0.0, 0.0]
    initial_twist: [0.0, 0.0, 0.0]
    # 200 Hz control; RK4 at 1 ms resolves the stiff friction near v = 0
    # (slope k (2/3pi) m g mu = 5.1e3 N s/m per wheel, fastest mode ~2.6e3 1/s).
    step_period: 0.005
    integration_step: 0.001
    voltage_limit: 24.0
    input_timeout: 0.1
    # Encoders: a 64 CPR quadrature encoder on the motor of a 50:1 gearmotor
    # (3200 counts per wheel revolution) and a 100 mm omni wheel: one count is
    # 0.098 mm of rim travel, so at 200 Hz the rim speed comes in steps of
    # 19.6 mm/s (twist std about [0.0065, 0.0065, 0.027], see real_base.md).
    encoder_counts_per_rev: 64
    gear_ratio: 50.0
    wheel_radius: 0.05
    # Off here; real_base.md says what a typical driver adds:
    odom_delay_steps: 0       # e.g. 1-2 periods of USB / CAN transport
    voltage_slew_rate: 0.0    # [V/s]
    voltage_dead_band: 0.0    # [V]

trajectory_node:
  ros__parameters:
    profile: paper_uturn      # v_d = 0.05 m/s; w_d = 0.2 rad/s on [10,25) and [35,50) s
    duration: 50.0
    accel_limit: [0.0, 0.0, 0.0]   # the paper's steps
    publish_period: 0.005

controller_node:
  ros__parameters:
    controller: aismc
    # Nominal model = the plant's constants (the controller neglects friction, eq. 17).
    nominal_mass: 9.5
    nominal_inertia: 0.17
    nominal_r_o: 0.17
    nominal_alpha: 1.0
    nominal_beta: 1.0
    # Sliding surface sigma = e + rho int(e) (eq. 15), channels [vx, vy, w].
    rho: [4.0, 4.0, 8.0]
    # Noise-robust settings (control_design.md, section 5): inside the layer the
    # law is a gain a_hat / delta on the twist's noise, so the layer is 5x (vx,
    # vy) and 2.7x (w) the paper config's, the dead zone stays delta / 2 (above
    # 3x the noise left on sigma), and a_max_w leaves room over the ~57 rad/s^2
    # the disturbance needs (goal: a_hat < 0.8 a_max).
    twist_filter: observer
    twist_filter_bandwidth: [10.0, 10.0, 10.0]
    delta: [0.25, 0.25, 1.6]
    switching: sat
    # ISMC gain G: covers the friction of the U-turn (yaw ~8.6 rad/s^2 while
    # turning, ~1.5 m/s^2 in translation) but not friction plus the
    # disturbance (yaw 8.6 + 15 rad/s^2): the paper's "lack of knowledge of G".
    ismc_gain: [1.5, 1.5, 12.0]
    # AISMC: a_hat rises while |sigma| > eps (dead zone eps = delta / 2), so it
    # settles near twice the uncertainty it meets; clamped to [a_min, a_max].
    adaptation_law: abs
    adaptation_rate: [100.0, 100.0, 1500.0]
    adaptation_dead_zone: [0.125, 0.125, 0.8]
    a_hat_initial: [1.0, 1.0, 8.0]
    a_min: [0.1, 0.1, 1.0]
    a_max: [5.0, 5.0, 80.0]
    # PI baseline on the body twist through B_hat^-1.
    pid_kp: [20.0, 20.0, 40.0]
    pid_ki: [100.0, 100.0, 400.0]
    pid_kd: [0.0, 0.0, 0.0]
    voltage_limit: 24.0
    max_reference_accel: [1.0, 1.0, 4.0]
