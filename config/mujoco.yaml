# The base of the params files read before this one, simulated by MuJoCo instead of the
# paper's model: a free body on omni wheels with passive rollers, contacts, wheel inertia
# and joint friction (twomr_msgs_docs/mujoco.md). The odometry becomes what a driver gives:
# wheel odometry from the wheel joints' angles (counted by the encoders where the file
# before sets encoder_counts_per_rev), the true pose only on ground_truth/odom.
# Run:  twomr sim --params config/paper_uturn.yaml --params config/mujoco.yaml --out out/mj
#       twomr commission --simulate --params config/kiwi_encoders.yaml \
#           --params config/mujoco.yaml --out out/commission_mujoco

plant_node:
  ros__parameters:
    physics: mujoco
    mujoco_rollers: 12                  # [-] per wheel
    mujoco_floor_friction: 1.0          # [-] roller-floor sliding friction (traction)
    mujoco_rim_friction_fraction: 1.0   # [-] of the paper's m g mu_max / 3, on each hinge
