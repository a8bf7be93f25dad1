# The paper's U-turn on a four-wheel X-drive: omni wheels at 45, 135, 225 and 315 degrees,
# each driving along its counter-clockwise tangent (twomr_msgs_docs/model.md section 8). Read
# after paper_uturn.yaml, whose scenario, gains and motors it keeps; what changes is the
# base: four wheels, a slightly lighter body on a wider circle.
# Run:  twomr sim --params config/paper_uturn.yaml --params config/xdrive.yaml --out out/xdrive
#       twomr bringup --lockstep --params config/paper_uturn.yaml --params config/xdrive.yaml \
#           --record out/xdrive_bag
# ROS 2 parameter files are typed: write floats with a decimal point (10.0, not 10).

plant_node:
  ros__parameters:
    mass: 8.0                 # m [kg], a small X-drive with 100 mm omni wheels
    inertia: 0.16             # I [kg m^2], about m r_o^2 / 2
    r_o: 0.2                  # centre-to-wheel distance [m]
    wheel_mass: 0.25          # [kg] per wheel
    # Wheel i at angle phi_i, driving along [-sin phi_i, cos phi_i] (model.md section 8).
    wheel_angles: [0.7853981633974483, 2.356194490192345, 3.9269908169872414, 5.497787143782138]
    wheel_distances: [0.0, 0.0, 0.0, 0.0]         # 0 = r_o
    wheel_signs: [1.0, 1.0, 1.0, 1.0]
    wheel_joint_names: [wheel_1_joint, wheel_2_joint, wheel_3_joint, wheel_4_joint]
    # The paper's n = 5 cos(t) N, now on four wheels: a yaw torque 4 x 5 x 0.2 = 4 N m.
    disturbance_direction: [1.0, 1.0, 1.0, 1.0]

controller_node:
  ros__parameters:
    # Nominal model = the plant's constants (the controller neglects friction, eq. 17).
    nominal_mass: 8.0
    nominal_inertia: 0.16
    nominal_r_o: 0.2
    nominal_wheel_angles: [0.7853981633974483, 2.356194490192345, 3.9269908169872414,
                           5.497787143782138]
    nominal_wheel_distances: [0.0, 0.0, 0.0, 0.0]
    nominal_wheel_signs: [1.0, 1.0, 1.0, 1.0]
    wheel_joint_names: [wheel_1_joint, wheel_2_joint, wheel_3_joint, wheel_4_joint]
