"""The ROS contracts, as plain data: every topic and service, the policy, the environment.

``interfaces`` (every topic and service of every node: name, type, QoS,
frames, who publishes, who subscribes), ``modes`` (what of it a run's
settings create: its mode's flags, each endpoint's condition), ``security_policy`` (the SROS2
policy written from those interfaces), ``environment`` (what rclpy needs
from the process environment, checked before it starts) and ``gen_docs``
(``topics.md`` and ``parameters.md`` generated from the tables).

No rclpy here: the contracts are data that the nodes in ``ros/`` and the
tools read.  May import :mod:`twomr_control.robot` and
:mod:`twomr_control.parameters`.
"""
