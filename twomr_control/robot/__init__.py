"""The robot: the wheel layout's Jacobians, the dynamics, wheel odometry and the URDF.

``kinematics`` (``J_b``, ``J(theta)``, the layout of any wheel angles and
distances), ``model`` (the paper's body dynamics, its nominal model and the
friction law), ``wheel_odometry`` (the body twist and pose from joint speeds
or angles) and ``description`` (the base's URDF and rigid-body inertia).

Bottom room of ``twomr_control``: it imports numpy and the standard library
only, nothing else of the package.
"""
