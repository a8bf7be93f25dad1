"""What the base did in each phase of ``twomr check-driver``, and what moved it unbidden.

Pure module (numpy).  A push is judged by what it adds: a base that moves with
no command (still coasting, on a slope, pushed by a person or a scripted
disturbance) moves so under the push too.  :mod:`.driver_check` judges the
wiring from :func:`pushed_twists`, and when the rests moved at all
(:func:`outside_force`) a motion check that fails is not judged
(driver_contract.md).
"""

from __future__ import annotations

import numpy as np

__all__ = ["UNBIDDEN_SHARE", "outside_force", "pushed_twists", "steady_twist",
           "unbidden_motion", "unbidden_twist"]

#: Motion with no command in the rests above this share of a single push [-] makes a
#: failed motion check unjudgeable: an outside force (or coasting) acts.
UNBIDDEN_SHARE = 0.05


def steady_twist(samples, t0: float, t1: float, settle: float = 0.5) -> np.ndarray | None:
    """Mean twist of the samples received in the last ``1 - settle`` of ``[t0, t1)``."""
    a = t0 + settle * (t1 - t0)
    tw = [s["twist"] for s in samples if a <= s["rx"] < t1]
    return np.mean(tw, axis=0) if tw else None


def unbidden_twist(samples, phases: dict, name: str) -> np.ndarray:
    """Return the twist the base would have had in push ``name`` with no command.

    [m/s, m/s, rad/s].

    A push is judged by what it adds: a base that moves with no command (still
    coasting, on a slope, pushed by a person or a scripted disturbance) moves so
    under the push too.  That motion is the steady twist of the 0-V phases
    before and after the push (``phases`` in the order they ran), taken at the
    push's steady window by a straight line between the two, so a force that
    changes slowly is followed; zero when no 0-V phase has odometry.
    """
    names = list(phases)
    i = names.index(name)
    points = []
    for j in (i - 1, i + 1):
        if 0 <= j < len(names) and (names[j] == "stream" or names[j].endswith(" rest")):
            t0, t1 = phases[names[j]]
            tw = steady_twist(samples, t0, t1)
            if tw is not None:
                points.append((t0 + 0.75 * (t1 - t0), tw))
    if not points:
        return np.zeros(3)
    if len(points) == 1:
        return points[0][1]
    (ta, a), (tb, b) = points
    t0, t1 = phases[name]
    t = t0 + 0.75 * (t1 - t0)                   # the middle of steady_twist's window
    return a + (b - a) * (t - ta) / (tb - ta)


def pushed_twists(samples, phases: dict, pushes) -> dict:
    """Return ``{push: its steady twist less the motion with no command}`` (None: no odometry)."""
    out = {}
    for name in pushes:
        tw = steady_twist(samples, *phases[name])
        out[name] = None if tw is None else tw - unbidden_twist(samples, phases, name)
    return out


def outside_force(unbidden: float, floor: float, singles) -> tuple:
    """Return ``(forced, why)``: did the base move unbidden enough to spoil the motion checks.

    ``unbidden``: :func:`unbidden_motion` of the rests; ``floor``: the odometry's
    noise floor [norm of a twist]; ``singles``: the single pushes' twists (None:
    no odometry).  Motion with no command beside the pushes is an outside force
    (a slope, a person, a scripted disturbance) or a base still coasting when a
    rest ends; friction that holds the base at 0 V lets such a force act in
    full once the wheels turn, so the pushes' motion then says nothing sure
    about the wiring.  ``why`` says so, for a check that is not judged.
    """
    sizes = [float(np.linalg.norm(t)) for t in singles if t is not None]
    typical = float(np.median(sizes)) if sizes else 0.0
    forced = unbidden > max(floor, UNBIDDEN_SHARE * typical)
    why = (f"the base moved with no command in the rests (|twist| up to {unbidden:.2e}"
           + (f", {100 * unbidden / typical:.0f} % of a single push" if typical else "")
           + "): an outside force, or a base still coasting (a longer --pulse gives longer "
           "rests), would do the same, so the motion cannot judge this")
    return forced, why


def unbidden_motion(rests) -> float:
    """Return the largest twist norm in the second half of each rest phase.

    ``rests``: each rest phase's samples.  By its second half the base has
    settled, so whatever still moves it is no push.
    """
    return max((float(np.linalg.norm(s["twist"])) for phase in rests
                for s in phase[len(phase) // 2:]), default=0.0)
