"""Wiring faults a push test can name: the odometry's axes, and N != 3 wheels' pushes.

Pure module (numpy).  ``twomr check-driver`` on three wheels pushes one wheel
at a time (:mod:`.driver_check`): the other two then roll on their rollers and
the base moves with the pushed wheel alone.  On four or more wheels the other
wheels' rows of ``J_b`` already fix the twist, so one wheel cannot move the
base without turning the others against their friction (an X-drive stays at
rest at 3 to 6 V on one wheel).  Here the base is pushed along each body axis
instead, every wheel driven as the configured layout asks.

Why the pushes name a wiring fault
----------------------------------
Push ``k`` sends ``u_k = V J_cfg[:, k] / max |J_cfg[:, k]|`` [V]: the wheel
speeds a twist along body axis ``k`` needs, the largest at ``V``.  A driver
that routes command ``i`` to motor ``p(i)`` with sign ``s_i`` applies ``S u``
(``S`` a signed permutation).  In steady state at low speed the body forces
balance, ``J^T (alpha S u - g(J nu)) = 0``, and a base's odometry is the
least-squares twist of its wheel speeds; with a motor law ``g`` linear in the
wheel speed, or wheels that turn at one speed magnitude (friction then acts
as damping), both give ``nu_k = c J^+ S u_k`` with ``J^+ = (J^T J)^-1 J^T``
and ``c > 0``.  The measured twists of the three pushes, one column each,
are compared with that prediction for the configured wiring and for every
single fault (a wheel inverted, two wheels swapped, each alone or with one
of the odometry's axis faults of :data:`ODOM_AXES`): the
explanation with the fewest faults that fits is the finding.

The pushes see ``S`` only through ``J^+ S J_cfg``: two wirings with the
same such matrix look alike to any push along the body's axes.  On an
X-drive wheels 1 and 2 swapped look as wheels 3 and 4 swapped (so do 1-4
and 2-3); the finding then lists both, as the three-wheel test lists its
look-alikes.  The configured wiring itself is always told apart from every
single fault on such bases (tested).
"""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["AXES", "ODOM_AXES", "body_pushes", "diagnose_wiring_wheels", "odometry_fix",
           "predicted_twists", "unequal_push"]

#: Axis faults of the odometry a driver can have: (name, matrix A with z_published = A nu).
#: Both diagnoses (three wheels: :func:`~.driver_check.diagnose_wiring`) try each.
ODOM_AXES = (
    ("", np.eye(3)),
    ("odometry vx has the wrong sign", np.diag([-1.0, 1.0, 1.0])),
    ("odometry vy has the wrong sign", np.diag([1.0, -1.0, 1.0])),
    ("odometry w has the wrong sign", np.diag([1.0, 1.0, -1.0])),
    ("odometry vx and vy are swapped", np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0],
                                                 [0.0, 0.0, 1.0]])),
)


def odometry_fix(name: str) -> str:
    """Return the fix of the odometry axis fault ``name`` (one of :data:`ODOM_AXES`)."""
    return "fix the driver's odometry (" + name.split(" has")[0].split(" are")[0] + ")"


#: The pushes' names, one per body axis, in the order they run.
AXES = ("body vx", "body vy", "body w")

#: How far a push's own gain may stray from the common one before the fit fails [-]:
#: friction that is not damping-like scales each push's speed differently.
GAIN_SPREAD = 2.0
#: An explanation with more faults wins only by fitting this much better [share] than
#: one with fewer (the configured wiring, a single fault).
MARGIN = 0.05


def body_pushes(volts: float, J: np.ndarray) -> dict:
    """Return ``{push name: N wheel voltages [V]}``, one push per body axis.

    ``J``: the configured ``J_b`` (N x 3).  Push ``k`` drives the wheels as a
    twist along axis ``k`` needs them, the largest voltage ``volts``.
    """
    J = np.asarray(J, float)
    return {name: tuple(float(x) for x in volts * J[:, k] / np.max(np.abs(J[:, k])))
            for k, name in enumerate(AXES)}


def unequal_push(J: np.ndarray, spread: float = 0.01) -> str | None:
    """Return why the body-axis pushes of ``J`` cannot be judged, or None when they can.

    The prediction is exact when each push drives every wheel it moves at one
    speed magnitude (friction then acts as damping): true of X-drives and "+"
    bases, not of five wheels on a circle, where friction bends the response
    (tested: a correctly wired base then fits no explanation).  ``spread``:
    how far the nonzero magnitudes of a push may differ [share].
    """
    J = np.asarray(J, float)
    for k, name in enumerate(AXES):
        m = np.abs(J[:, k])
        m = m[m > 1e-9 * max(float(np.max(m)), 1e-300)]
        if len(m) and float(np.max(m) - np.min(m)) > spread * float(np.max(m)):
            return (f"its {name} push would drive the wheels at unequal speeds "
                    f"({_speeds(m)} of the largest), which friction bends beyond what "
                    "this test can judge; check-driver judges bases of N != 3 wheels whose "
                    "pushes drive every wheel at one speed (X-drives, + bases)")
    return None


def _speeds(m: np.ndarray) -> str:
    return ", ".join(f"{x:.2f}" for x in sorted(set(np.round(m / np.max(m), 2))))


def predicted_twists(J: np.ndarray, S: np.ndarray, U: np.ndarray,
                     A: np.ndarray | None = None) -> np.ndarray:
    """Twists (3 x pushes, up to a positive gain) of a base wired ``S``, pushed with ``U``.

    ``U``: N x pushes wheel voltages; ``A``: the odometry's axis map (published
    twist = ``A nu``), identity by default.
    """
    P = np.linalg.pinv(np.asarray(J, float)) @ S @ U
    return P if A is None else A @ P


def _misfit(R: np.ndarray, P: np.ndarray, W: np.ndarray) -> float:
    """Share of the measured response ``R`` that the prediction ``P`` leaves unexplained.

    Columns are weighted by ``W`` (yaw in m/s at the wheel circle); each column
    gets its own gain within :data:`GAIN_SPREAD` of the common one, none
    negative.
    """
    Rw, Pw = W @ R, W @ P
    norm = float(np.linalg.norm(Rw))
    pp = float(np.sum(Pw * Pw))
    if norm == 0.0 or pp == 0.0:
        return 1.0
    common = max(float(np.sum(Rw * Pw)) / pp, 0.0)
    res = 0.0
    for k in range(Rw.shape[1]):
        pk = float(Pw[:, k] @ Pw[:, k])
        own = float(Rw[:, k] @ Pw[:, k]) / pk if pk > 0.0 else common
        gain = min(max(own, common / GAIN_SPREAD), common * GAIN_SPREAD)
        res += float(np.sum((Rw[:, k] - gain * Pw[:, k]) ** 2))
    return float(np.sqrt(res)) / norm


def _wirings(n: int):
    """``(faults, fixes, S)``: the configured wiring, then every single wiring fault."""
    eye = np.eye(n)
    yield [], [], eye
    for i in range(n):
        S = eye.copy()
        S[i, i] = -1.0
        yield ([f"wheel {i + 1} inverted (command {i + 1} drives it backwards)"],
               [f"reverse motor {i + 1}'s wires or its sign in the driver, or set "
                f"nominal_wheel_signs[{i}] to the opposite sign"], S)
    for i, j in itertools.combinations(range(n), 2):
        S = eye.copy()
        S[[i, j]] = S[[j, i]]
        yield ([f"wheels {i + 1} and {j + 1} swapped"],
               [f"swap motor channels {i + 1} and {j + 1} in the driver (or its "
                "wheel order)"], S)


def diagnose_wiring_wheels(R: np.ndarray, J_cfg: np.ndarray, U: np.ndarray, r_o: float,
                           tolerance: float = 0.25) -> dict:
    """Say what the body-axis pushes tell about the wiring of N wheels.

    ``R``: measured twists [m/s, m/s, rad/s], one column per push of ``U``
    (N x pushes voltages [V], :func:`body_pushes`); ``r_o``: the wheel circle
    [m], which weighs yaw against translation.  Returns ``{"ok", "faults",
    "fixes", "alternatives", "misfit"}`` as
    :func:`~.driver_check.diagnose_wiring` does: ``ok`` when the configured
    wiring fits within ``tolerance`` (a share of the response) and within
    :data:`MARGIN` of the best fit; otherwise the explanation with the fewest
    faults among those, the ones that predict the same response as
    alternatives, or, with none, the finding that no single fault explains
    the response.
    """
    R, J, U = (np.asarray(a, float) for a in (R, J_cfg, U))
    W = np.diag([1.0, 1.0, float(r_o)])
    found = []
    for axis_name, A in ODOM_AXES:
        for faults, fixes, S in _wirings(len(J)):
            P = predicted_twists(J, S, U, A)
            if axis_name:
                faults = faults + [axis_name]
                fixes = fixes + [odometry_fix(axis_name)]
            found.append((len(faults), _misfit(R, P, W), faults, fixes, P))
    best_misfit = min(f[1] for f in found)
    # of the explanations that fit about as well as the best one, the fewest faults
    fits = sorted((f for f in found if f[1] <= min(tolerance, best_misfit + MARGIN)),
                  key=lambda f: (f[0], f[1]))
    if fits and fits[0][0] == 0:
        return {"ok": True, "faults": [], "fixes": [], "alternatives": [],
                "misfit": fits[0][1]}
    if fits and fits[0][0] == 1:
        best = fits[0]
        alike = ["; ".join(f[2]) for f in fits[1:] if f[0] == 1 and _alike(f[4], best[4], W)]
        return {"ok": False, "faults": best[2], "fixes": best[3], "alternatives": alike,
                "misfit": best[1]}
    return {"ok": False,
            "faults": [f"the base responds as no single swapped or inverted wheel would "
                       f"(best fit leaves {100 * best_misfit:.0f} % unexplained)"],
            "fixes": ["check the layout (nominal_wheel_angles, nominal_wheel_distances, "
                      "nominal_wheel_signs) and each motor's channel and sign"],
            "alternatives": [], "misfit": best_misfit}


def _alike(P: np.ndarray, Q: np.ndarray, W: np.ndarray) -> bool:
    """Tell whether two predictions are the same response up to a positive gain."""
    a, b = W @ P, W @ Q
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    return na > 0.0 and nb > 0.0 and float(np.linalg.norm(a / na - b / nb)) < 1e-9
