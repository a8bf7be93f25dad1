"""ROS 2 glue of the controller side: every module here imports rclpy or messages.

``controller_node`` and ``trajectory_node`` convert messages and run timers;
``node_common`` declares parameters from :mod:`twomr_control.parameters.table`.
The top room of ``twomr_control``: it may import every room below it (the
laws, the reference, the contracts, the parameters, the robot), and nothing
below imports rclpy.
"""
