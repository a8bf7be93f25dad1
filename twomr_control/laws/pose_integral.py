"""The pose integral (``integral_error: pose``): the integral part of sigma from the pose.

Pure module (standard library only).  With ``integral_error: pose`` the laws'
``integral(e)`` (eq. 15's sigma, the PI baseline's integral) is replaced by
the body-frame pose error ``E`` of :func:`twomr_control.laws.law.pose_error`
between a reference pose, which this object integrates from the references
the law tracked, and the measured pose (the odometry's, or the wheel odometry
from encoder counts).  Integrating the measured *twist* sums its noise into a
random walk of the pose; an odometry pose built from counts does not walk
(its increments telescope), so the law drives the pose itself to the path.
control_design.md section 10 gives the derivation and the rules, which are:

* **Start.**  The reference pose starts at the first measured pose (``E = 0``).
* **Delay.**  With ``lag`` control periods of odometry delay (the observer's
  ``twist_delay_steps``) the measured pose is that old, so the reference pose
  advances with the reference of ``lag`` steps before (rest before the first).
* **Saturation** (anti-windup).  On a limited step the reference pose
  advances with the measured twist instead of the reference: it is shifted
  along with the robot rather than the pose error frozen (a pose error cannot
  be frozen: it is measured).
* **Hold** (the node held 0 V).  The pose error at the hold (the reference
  pose after the last step against the last measured pose) is kept, as the
  twist integral is: the next step puts the reference pose where it makes
  that error again, wherever the robot was pushed meanwhile.
"""

from __future__ import annotations

import math

from . import law

__all__ = ["PoseIntegral"]

_REST = (0.0, 0.0, 0.0)


class PoseIntegral:
    """The reference pose and its rules; :meth:`error` and :meth:`advance` once per step.

    Parameters
    ----------
    lag : int
        Control periods the measured pose lags the reference (>= 0) [-].

    """

    def __init__(self, lag: int = 0):
        if int(lag) != lag or lag < 0:
            raise ValueError(f"lag must be a whole number of periods >= 0, got {lag}")
        self.lag = int(lag)
        self.reset()

    def reset(self) -> None:
        """Forget the reference pose: the next :meth:`error` starts it at the measured pose."""
        #: the reference pose (x, y, theta) [m, m, rad] at the measured pose's time, or None
        self.pose_d = None
        #: the pose error E of the last step [m, m, rad], and the pose it was measured at
        self.last, self.last_pose = _REST, None
        self.history = []
        self.reanchor = False

    def hold(self) -> None:
        """Say the robot got 0 V: the next step re-anchors at the measured pose, E kept."""
        if self.pose_d is not None and not self.reanchor:
            self.last = law.pose_error(self.pose_d, self.last_pose)
            self.reanchor = True
        self.history = []

    def copy_state(self, old: "PoseIntegral") -> None:
        """Take over ``old``'s reference pose and history (a gain change)."""
        self.pose_d, self.last, self.last_pose = old.pose_d, old.last, old.last_pose
        self.history = list(old.history)[-self.lag:] if self.lag else []
        self.reanchor = old.reanchor

    @staticmethod
    def check(pose) -> tuple:
        """Return ``pose`` as 3 floats; ValueError if it is missing or not finite."""
        if pose is None or len(pose) != 3:
            raise ValueError("integral_error pose needs the measured pose (x, y, theta) "
                             f"with every step, got {pose!r}")
        p = (float(pose[0]), float(pose[1]), float(pose[2]))
        if not all(math.isfinite(v) for v in p):
            raise ValueError(f"the measured pose must be finite, got {p}")
        return p

    def error(self, pose) -> tuple:
        """Return ``E`` for the measured ``pose`` (checked by :meth:`check`); state untouched.

        The start and re-anchoring of the module's rules are applied here
        to the returned error, and committed by :meth:`advance`.
        """
        if self.pose_d is None:
            return _REST
        if self.reanchor:
            return self.last
        return law.pose_error(self.pose_d, pose)

    def advance(self, pose, E, z_d, z_measured, dt: float, saturated: bool) -> None:
        """Commit a step: the reference pose moves on by ``dt`` [s] (module rules)."""
        if self.pose_d is None or self.reanchor:
            c, s = math.cos(pose[2]), math.sin(pose[2])
            self.pose_d = (pose[0] + c * E[0] - s * E[1], pose[1] + s * E[0] + c * E[1],
                           pose[2] + E[2])
            self.reanchor = False
        self.last, self.last_pose = E, pose
        self.history.append(z_d)
        lagged = self.history.pop(0) if len(self.history) > self.lag else _REST
        self.pose_d = law.reference_pose_step(self.pose_d, z_measured if saturated else lagged,
                                              dt)
