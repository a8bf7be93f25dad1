"""ROS 2 glue of the controller side: every module here imports rclpy or messages.

``controller_node`` and ``trajectory_node`` convert messages and run timers;
``node_common`` declares parameters from :mod:`twomr_control.params`.  The
math they call lives one folder up and never imports rclpy.
"""
