# A heavier kiwi base than the controller was set up for: read after kiwi_encoders.yaml.
# The mismatch study's combined case (twomr_msgs_docs/mismatch_study.md): mass +30 %,
# inertia -30 %, motor alpha +30 %, twice the friction, with twist noise on top of the
# encoders. kiwi_encoders.yaml's controller block (the paper's constants) is the stock
# setting; commissioning finds this robot's constants and tunes for them.
# Run:  twomr commission --simulate --params config/kiwi_encoders.yaml \
#           --params config/kiwi_heavy.yaml --out out/commission

plant_node:
  ros__parameters:
    mass: 12.35               # [kg]
    inertia: 0.119            # [kg m^2]
    alpha: 1.3                # [N/V]
    mu_max: 0.52              # [-]
    odom_twist_noise_std: [0.003, 0.003, 0.03]   # [m/s, m/s, rad/s], on the encoders' twist
