# Robot A (no issue names it), read after config/kiwi_encoders.yaml: lighter, smoother
# friction, wheel 1 at the front-left (60 deg), 1 period of odometry delay, a dead band and
# a slew limit in the driver; twist noise [0.005, 0.005, 0.035].
plant_node:
  ros__parameters:
    mass: 7.8               # [kg]
    inertia: 0.21            # [kg m^2]
    alpha: 0.85              # [N/V]
    beta: 1.3                # [kg/s]
    mu_max: 0.31             # [-]
    k_friction: 700.0        # [s/m]
    wheel_angles: [1.0471975511965976, 3.141592653589793, 5.235987755982989]  # [rad]
    odom_delay_steps: 1        # [periods]
    voltage_dead_band: 0.25     # [V]
    voltage_slew_rate: 300.0     # [V/s]
    odom_twist_noise_std: [0.005, 0.005, 0.035]   # [m/s, m/s, rad/s]
controller_node:
  ros__parameters:
    nominal_wheel_angles: [1.0471975511965976, 3.141592653589793, 5.235987755982989]  # [rad]
