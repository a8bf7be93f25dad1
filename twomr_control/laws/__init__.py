"""The control laws: AISMC, ISMC and PI, with their estimators and rules.

``law`` (the laws' arithmetic as plain functions, which every engine calls
or compiles), ``controller_base`` (what every law shares: reference
derivative, twist estimate, integral, voltage limit, friction compensation),
``sliding_mode`` (ISMC eq. 18 and AISMC eqs. 19-20), ``pid`` (the PI
baseline), ``estimators`` (twist low-pass and observer), ``pose_integral``
(the integral of the pose error against the reference path),
``reference_limits`` (velocity, acceleration and jerk limits on the incoming
reference), ``extremes`` (the extremes of a law's state a long run reports)
and ``controllers`` (one law built from ``controller_node``'s parameters).

May import :mod:`twomr_control.robot` (the nominal model) and
:mod:`twomr_control.parameters` (the typed structs ``controllers`` builds
from); pure: numpy and the standard library, time enters as ``dt``.
"""
