# Robot B (no issue names it), read after config/kiwi_encoders.yaml: heavier, weaker
# motors, sharper friction, 2 periods of odometry delay, a wider dead band, a slower slew.
plant_node:
  ros__parameters:
    mass: 11.5               # [kg]
    inertia: 0.15            # [kg m^2]
    alpha: 1.15              # [N/V]
    beta: 0.8                # [kg/s]
    mu_max: 0.22             # [-]
    k_friction: 1500.0        # [s/m]
    odom_delay_steps: 2        # [periods]
    voltage_dead_band: 0.4     # [V]
    voltage_slew_rate: 150.0     # [V/s]
    odom_twist_noise_std: [0.004, 0.004, 0.04]   # [m/s, m/s, rad/s]
