"""Reference profiles: desired body twist ``z_d(t) = [vx_d, vy_d, w_d]``.

Pure module (numpy and the standard library).  A profile is a piecewise-constant list
of segments ``(t_start, vx, vy, w)``, optionally passed through a per-channel
acceleration limit that makes it continuous; after ``duration`` the
reference is a zero twist (the robot is told to stop).
"""

from __future__ import annotations

import bisect
import math

import numpy as np

#: The paper's U-turn (Sect. 4, model.md section 5): v_d = 0.05 m/s
#: throughout; w_d = 0.2 rad/s on [10, 25) and [35, 50) s, else 0.
PAPER_UTURN = ((0.0, 0.05, 0.0, 0.0), (10.0, 0.05, 0.0, 0.2), (25.0, 0.05, 0.0, 0.0),
               (35.0, 0.05, 0.0, 0.2))


class Profile:
    """Piecewise-constant twist, optionally acceleration-limited.

    Parameters
    ----------
    segments : sequence of ``(t_start, vx, vy, w)`` [s, m/s, m/s, rad/s],
        ``t_start`` strictly increasing; before the first ``t_start`` the
        reference is zero.
    duration : float
        End of the profile [s]; from then on the target is a zero twist.
    accel_limit : 3 floats [m/s^2, m/s^2, rad/s^2]
        0 in a channel keeps its steps; > 0 ramps each change at that rate,
        starting from rest at t = 0 (so a robot at rest is not asked for a step).
    loop : bool
        Repeat the profile with period ``duration`` instead of stopping.

    """

    def __init__(self, segments, duration: float, accel_limit=(0.0, 0.0, 0.0),
                 loop: bool = False):
        segs = [tuple(float(x) for x in s) for s in segments]
        if not segs:
            raise ValueError("a profile needs at least one segment")
        starts = [s[0] for s in segs]
        if any(b <= a for a, b in zip(starts, starts[1:])):
            raise ValueError(f"segment start times must increase strictly: {starts}")
        if not duration > 0.0:
            raise ValueError(f"duration must be > 0 s, got {duration}")
        if starts[0] > 0.0:
            segs.insert(0, (0.0, 0.0, 0.0, 0.0))
        # breakpoints and targets, with the final stop at `duration`
        self._t = [s[0] for s in segs if s[0] < duration] + [duration]
        self._targets = [s[1:] for s in segs if s[0] < duration] + [(0.0, 0.0, 0.0)]
        self.duration = float(duration)
        self.accel_limit = tuple(float(a) for a in accel_limit)
        self._limited = any(a > 0.0 for a in self.accel_limit)
        self.loop = bool(loop)
        # value of the rate-limited reference at each breakpoint, per channel
        self._at_break = []
        y = [0.0, 0.0, 0.0]
        for j, tj in enumerate(self._t):
            self._at_break.append(tuple(y))
            t_next = self._t[j + 1] if j + 1 < len(self._t) else math.inf
            y = [self._move(y[c], self._targets[j][c], self.accel_limit[c], t_next - tj)
                 for c in range(3)]

    @staticmethod
    def _move(y0: float, target: float, a: float, dt: float) -> float:
        if a <= 0.0:
            return target
        step = a * dt
        if abs(target - y0) <= step:
            return target
        return y0 + math.copysign(step, target - y0)

    def __call__(self, t: float) -> tuple:
        """Desired twist at time ``t`` [s]."""
        if self.loop and t >= self.duration:
            t = math.fmod(t, self.duration)
        if t < 0.0:
            t = 0.0
        j = bisect.bisect_right(self._t, t) - 1
        if j < 0:
            return (0.0, 0.0, 0.0)
        tgt = self._targets[j]
        if not self._limited:
            return tgt
        tj, y0, a = self._t[j], self._at_break[j], self.accel_limit
        return (self._move(y0[0], tgt[0], a[0], t - tj), self._move(y0[1], tgt[1], a[1], t - tj),
                self._move(y0[2], tgt[2], a[2], t - tj))

    @property
    def steady_between_breakpoints(self) -> bool:
        """Return True when the twist is one value from a breakpoint to the next.

        So when its steps are kept (no acceleration limit) and it does not loop
        (a loop repeats the breakpoints beyond :attr:`breakpoints`).
        """
        return not self._limited and not self.loop

    @property
    def breakpoints(self) -> tuple:
        """Return the times where the target changes [s], the stop at ``duration`` included."""
        return tuple(self._t)

    def derivative(self, t: float) -> tuple:
        """Right derivative of the reference [m/s^2, m/s^2, rad/s^2]; 0 at and between steps."""
        now = self(t)
        if self.loop and t >= self.duration:
            t = math.fmod(t, self.duration)
        j = max(0, bisect.bisect_right(self._t, t) - 1)
        out = []
        for c in range(3):
            a, tgt = self.accel_limit[c], self._targets[j][c]
            out.append(0.0 if a <= 0.0 or now[c] == tgt else math.copysign(a, tgt - now[c]))
        return tuple(out)


class Excitation:
    """A multisine twist for system identification, bounded in speed.

    Channel ``c`` (vx, vy, w) is a sum of ``tones`` sines at frequencies
    spread log-uniformly over ``band`` [Hz], the three channels on
    interleaved frequencies (so their inputs are uncorrelated) with
    Schroeder phases ``-pi k (k - 1) / N`` (a low crest factor, Schroeder
    1970).  Each channel is scaled so that its peak over the profile is
    exactly ``amplitude[c]`` [m/s, m/s, rad/s], and faded in and out over
    ``ramp`` seconds so it starts and ends at rest.  Before ``rest`` [s] and
    after ``duration`` the reference is zero: the multisine runs over
    ``[rest, duration)`` (``Excitation(..., D + R, rest=R)`` at ``t + R`` is
    ``Excitation(..., D)`` at ``t``), and the rest phase is where the sensor
    noise is measured at standstill.  Frequencies spread over a band and a
    mean of zero make the robot accelerate at every rate and cross zero speed on every
    wheel: what separates inertia, damping and friction
    (``twomr_msgs_docs/identification.md``).
    """

    def __init__(self, amplitude, band, tones: int, duration: float, ramp: float = 2.0,
                 rest: float = 0.0):
        f_lo, f_hi = (float(b) for b in band)
        if not 0.0 < f_lo < f_hi:
            raise ValueError(f"band must be 0 < f_min < f_max [Hz], got {band}")
        if not rest >= 0.0:
            raise ValueError(f"rest {rest} s must be >= 0")
        if not duration - rest > 2.0 * ramp:
            raise ValueError(f"duration {duration} s must exceed the {rest} s rest and twice "
                             f"the {ramp} s ramp")
        self.rest = float(rest)
        self.duration = float(duration)                   # the profile's length [s]
        self.span = self.duration - self.rest             # the multisine's [s]
        n = 3 * int(tones)
        freqs = [f_lo * (f_hi / f_lo) ** (j / (n - 1)) for j in range(n)] if n > 1 else [f_lo]
        self.ramp = float(ramp)
        self.breakpoints = (self.rest, self.duration) if self.rest else (self.duration,)
        self.loop = False
        self.tones = []
        for c in range(3):
            fs = freqs[c::3]
            N = len(fs)
            self.tones.append([(2.0 * math.pi * f, -math.pi * k * (k - 1) / N)
                               for k, f in enumerate(fs, start=1)])
        # scale each channel to its peak on a 5-ms grid (the control period), refined
        self.scale = [0.0, 0.0, 0.0]
        for c in range(3):
            peak = max(abs(self._raw(c, 0.005 * i)) * self._fade(0.005 * i)
                       for i in range(int(self.span / 0.005) + 1))
            self.scale[c] = float(amplitude[c]) / peak if peak > 0.0 else 0.0

    def _raw(self, c: int, t: float) -> float:
        return sum(math.sin(om * t + ph) for om, ph in self.tones[c])

    def _fade(self, t: float) -> float:
        return max(0.0, min(1.0, t / self.ramp, (self.span - t) / self.ramp))

    def __call__(self, t: float) -> tuple:
        """Desired twist at time ``t`` [s]."""
        if self.rest:
            t = t - self.rest                 # the multisine's own time
        if t < 0.0 or t >= self.span:
            return (0.0, 0.0, 0.0)
        g = self._fade(t)
        return tuple(self.scale[c] * g * self._raw(c, t) for c in range(3))


def from_params(values):
    """Build the profile ``trajectory_node``'s parameters describe (struct or validated dict)."""
    from ..parameters.typed import typed
    p = typed("trajectory_node", values)
    kind = p.profile
    if kind == "excitation":
        return Excitation(p.excitation_amplitude, p.excitation_band,
                          p.excitation_tones, p.duration, rest=p.excitation_rest)
    if kind == "paper_uturn":
        segments = PAPER_UTURN
    elif kind == "constant":
        segments = ((0.0, *p.constant_twist),)
    elif kind == "segments":
        flat = p.segments
        segments = [flat[i:i + 4] for i in range(0, len(flat), 4)]
    else:
        raise ValueError(f"unknown profile {kind!r}: use paper_uturn, constant or segments")
    return Profile(segments, p.duration, p.accel_limit, p.loop)


def _steady_steps(z, a: float, h: float, n: int, x: float, y: float, th: float) -> tuple:
    """``n`` RK4 steps of :func:`integrate_path` under the steady twist ``z``, over arrays.

    Returns the ``(t, x, y, theta)`` arrays after each step.  The stage-by-stage
    loop's operations in its order: theta grows by one constant increment (all
    four stages see ``w``), the stages' angles follow from it, and the sums are
    running sums (``numpy.cumsum`` adds in order): the loop's path bit for bit
    where numpy's sin and cos are the C library's (``test_trajectory``), at about a
    tenth of its time.
    """
    vx, vy, w = z
    inc = h / 6 * (w + 2 * w + 2 * w + w)
    th_k = np.cumsum(np.concatenate(([th], np.full(n, inc))))
    t1 = th_k[:-1]
    t2 = t1 + 0.5 * h * w               # stages 2 and 3 alike: k1 and k2 both turn at w
    t4 = t1 + h * w
    c1, s1, c2, s2, c4, s4 = (np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2), np.cos(t4),
                              np.sin(t4))
    kx1, kx2, kx4 = c1 * vx - s1 * vy, c2 * vx - s2 * vy, c4 * vx - s4 * vy
    ky1, ky2, ky4 = s1 * vx + c1 * vy, s2 * vx + c2 * vy, s4 * vx + c4 * vy
    xs = np.cumsum(np.concatenate(([x], h / 6 * (kx1 + 2 * kx2 + 2 * kx2 + kx4))))
    ys = np.cumsum(np.concatenate(([y], h / 6 * (ky1 + 2 * ky2 + 2 * ky2 + ky4))))
    return a + np.arange(n) * h + h, xs[1:], ys[1:], th_k[1:]


def integrate_path(profile: Profile, t_end: float, step: float, pose0=(0.0, 0.0, 0.0),
                   t_start: float = 0.0):
    """Pose reached by following the reference exactly: the ideal path.

    RK4 on ``q_dot = R3(theta) z_d(t)`` from ``pose0`` at profile time
    ``t_start`` to ``t_end`` [s], with steps of at most ``step`` [s], each step
    cut at the profile's breakpoints so steps in the reference are integrated
    exactly.  Returns ``(t, x, y, theta)`` lists.
    """
    cuts = sorted({t_start, t_end, *[b for b in profile.breakpoints if t_start < b < t_end]})
    ts, xs, ys, ths = [t_start], [pose0[0]], [pose0[1]], [pose0[2]]
    x, y, th = pose0
    # a twist steady from one cut to the next is read once per cut, not per stage
    steady = getattr(profile, "steady_between_breakpoints", False)

    def f(t, th_):
        vx, vy, w = profile(t)
        c, s = math.cos(th_), math.sin(th_)
        return c * vx - s * vy, s * vx + c * vy, w

    for a, b in zip(cuts, cuts[1:]):
        n = max(1, math.ceil((b - a) / step - 1e-9))
        h = (b - a) / n
        if steady:                    # every stage of [a, b) lies between two breakpoints
            seg = _steady_steps(profile(a), a, h, n, x, y, th)
            for out, col in zip((ts, xs, ys, ths), seg):
                out.extend(col.tolist())
            x, y, th = xs[-1], ys[-1], ths[-1]
            continue
        for i in range(n):
            t = a + i * h
            tm = t + 0.5 * h  # stages stay inside [a, b): b's new value is not sampled
            k1 = f(t, th)
            k2 = f(tm, th + 0.5 * h * k1[2])
            k3 = f(tm, th + 0.5 * h * k2[2])
            k4 = f(min(t + h, math.nextafter(b, a)), th + h * k3[2])
            x += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            y += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            th += h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
            ts.append(t + h)
            xs.append(x)
            ys.append(y)
            ths.append(th)
    return ts, xs, ys, ths
