"""Tools for a real base: test its driver, excite it and identify its constants.

The pure halves of ``twomr check-driver`` (``driver_check``) and ``twomr
identify`` (``identify``: the regression; ``identified_params``: the params
file it writes).  What talks to the robot lives in ``twomr_sim.ros``.
"""
