"""What a bring-up starts and how it is watched, without rclpy.

``plan`` (the validated nodes, overrides and command lines, shared with the
launch file), ``processes`` (start and stop the node processes), ``clock``
(lockstep's simulated time as bring-up sees it, and a stall's diagnosis)
and ``foreign`` (is another system on this run's topics?).  The rclpy side
is :mod:`twomr_sim.ros.bringup`.
"""
