"""The reference: the desired body-twist profiles the trajectory node publishes.

``trajectory`` (the paper's U-turn, constant twists, segment lists, the
excitation multisine, with optional acceleration limits).

May import :mod:`twomr_control.robot` and :mod:`twomr_control.parameters`
(the trajectory node's typed struct); pure, time enters as ``t``.
"""
