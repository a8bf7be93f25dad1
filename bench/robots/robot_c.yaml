# Robot C (no issue names it), read after config/kiwi_encoders.yaml: more friction and a
# noisier twist ([0.008, 0.008, 0.07]), no delay.
plant_node:
  ros__parameters:
    mass: 9.9               # [kg]
    inertia: 0.18            # [kg m^2]
    alpha: 1.05              # [N/V]
    beta: 1.0                # [kg/s]
    mu_max: 0.4             # [-]
    k_friction: 1000.0        # [s/m]
    voltage_dead_band: 0.1     # [V]
    odom_twist_noise_std: [0.008, 0.008, 0.07]   # [m/s, m/s, rad/s]
