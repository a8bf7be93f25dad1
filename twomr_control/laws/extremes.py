"""The extremes a control law's state reached: what /diagnostics reports of a long run.

Pure module (standard library).  A soak or a day on a real base is judged
by whether the adaptive gain stayed inside its clamp and the integral
term of ``sigma = e + rho int(e)`` (eq. 15) stayed bounded, at every step;
recording the 200-Hz state topics to learn that costs more than the run.
:class:`StateExtremes` keeps the running minimum and maximum of the
switching gain and the largest ``|sigma - e|`` (``rho |int e|``, the
integral term [m/s, m/s, rad/s]) over every step it is given.
"""

from __future__ import annotations

import math

_INF3 = (math.inf, math.inf, math.inf)


class StateExtremes:
    """Running extremes of the switching gain and of the integral term, per channel."""

    __slots__ = ("gain_min", "gain_max", "integral_term_max", "steps")

    def __init__(self):
        self.gain_min = _INF3              #: smallest a_hat (or G) so far, per channel
        self.gain_max = (-math.inf,) * 3   #: largest a_hat (or G) so far, per channel
        self.integral_term_max = (0.0, 0.0, 0.0)  #: largest |sigma - e| so far
        self.steps = 0                     #: control steps seen

    def add(self, gain, out) -> None:
        """Take one step: ``gain`` the switching gain it used, ``out`` its ControlOutput."""
        g0, g1, g2 = gain
        lo, hi = self.gain_min, self.gain_max
        self.gain_min = (min(lo[0], g0), min(lo[1], g1), min(lo[2], g2))
        self.gain_max = (max(hi[0], g0), max(hi[1], g1), max(hi[2], g2))
        s = out.sigma
        if s is not None:
            e, m = out.e, self.integral_term_max
            self.integral_term_max = (max(m[0], abs(s[0] - e[0])), max(m[1], abs(s[1] - e[1])),
                                      max(m[2], abs(s[2] - e[2])))
        self.steps += 1

    def as_values(self) -> dict:
        """Return the extremes as /diagnostics key-values (lists as text; empty before a step)."""
        if not self.steps:
            return {"steps": 0, "gain_min": "", "gain_max": "", "integral_term_max": ""}

        def text(v):
            return "[" + ", ".join(repr(float(x)) for x in v) + "]"
        return {"steps": self.steps, "gain_min": text(self.gain_min),
                "gain_max": text(self.gain_max),
                "integral_term_max": text(self.integral_term_max)}


__all__ = ["StateExtremes"]
