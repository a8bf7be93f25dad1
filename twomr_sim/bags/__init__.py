"""Bags read without rclpy (rosbags): reading, recovery, pairing, reports and reruns.

``reader`` turns a rosbag2 bag into a run, ``recovery`` reads a bag whose
recorder was killed, ``pairing`` says which voltage answers which odometry
(the one rule every reader uses), ``report`` writes a report from bags and
``rerun`` pushes a bag through the controller core again.
"""
