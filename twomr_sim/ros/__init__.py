"""ROS 2 glue of the simulator side: every module here imports rclpy or messages.

``plant_node`` (the simulated base), ``bringup`` (the three nodes as
processes), ``recorder`` (bags from live topics) and ``replay`` (bags back onto
topics).  The plant's math and the offline tools live one folder up.
"""
