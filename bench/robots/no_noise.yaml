# Read last: the same robot with a noise-free twist (the encoders' counts stay).
plant_node:
  ros__parameters:
    odom_twist_noise_std: [0.0, 0.0, 0.0]
