"""The analysis behind ``twomr check-driver``: does a driver keep the driver contract.

Pure module (numpy): samples in, :class:`Check` results out.  The ROS side
(:mod:`twomr_sim.ros.check_driver`) sends the test voltages and collects the
odometry; everything judged here is tested on synthetic data as well.

Why single-wheel pushes identify the wiring
-------------------------------------------
In steady state at low speed the body forces balance,
``J_b^T (alpha u - beta v - f(v)) = 0`` (the transport term is second order in
the small speeds), and ``J_b^T`` is invertible, so every wheel balances on
its own: ``v_i = g_i(u_i)`` with ``g_i`` odd and increasing (motor damping
plus friction, whatever their law).  Pushing wheel ``i`` alone with ``V``
therefore moves wheel ``i`` alone, and the measured twist is
``nu = J_b^-1 e_i g_i(V)``.  With ``R`` the twist per volt of the three pushes
(one column each):

* ``J_cfg R`` must be diagonal and positive if the driver matches the
  configured layout ``J_cfg``; a permutation or a negative entry names
  swapped or inverted wheels;
* ``R^-1 = diag(V / g_i(V)) J_true``: row ``i`` of ``R^-1`` is row ``i`` of the
  true ``J_b`` scaled by a positive number, which gives the wheel's angle,
  distance and drive sign whatever the friction, mass or inertia;
* superposition holds exactly (the wheels decouple), so a push on several
  wheels at once must give ``R u``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from twomr_control.robot.kinematics import layout_jacobian

from .checks import Check, format_table
from .dead_man import dead_man_check
from .motion import outside_force, pushed_twists, steady_twist, unbidden_motion
from .wiring import AXES, ODOM_AXES, body_pushes, diagnose_wiring_wheels, odometry_fix

#: A full turn [rad].
TWO_PI = 2.0 * math.pi


class NothingAnswers(RuntimeError):
    """No driver within the discovery timeout, or the bus is not free; exit 2."""


# ------------------------------------------------------------------- stream

def stamp_check(samples) -> Check:
    """Check that every stamp is later than the one before."""
    d = np.diff(np.array([s["stamp"] for s in samples], dtype=np.int64))
    bad = int(np.sum(d <= 0))
    return Check("stamps increase", bad == 0,
                 "every stamp later than the one before" if bad == 0 else
                 f"{bad} of {len(d)} stamps not later than the one before (stale or "
                 "repeated stamps: the controller drops them)")


#: ``Options.measurement`` of a ros2_control base (and the "frame" of its samples).
JOINT_STATES = "joint_states"


def joint_key(names) -> str:
    """Return how a joint_states sample's names are compared: sorted, comma-separated."""
    return ",".join(sorted(names))


def stream_checks(samples, period: float, frames=("odom", "base_link"),
                  max_interval_periods: float = 5.0, min_rate_fraction: float = 0.8,
                  stamps_of=None) -> list:
    """Check the odometry stream itself.

    ``samples``: dicts with ``rx`` (receive time, monotonic [s]), ``stamp``
    [ns], ``frame``, ``child``, ``twist`` and ``pose`` (3 floats each).
    ``period``: the control period the contract asks for [s].  The stamps
    are judged over ``stamps_of`` (default ``samples``): ``check-driver`` gives
    the whole run, since a driver may freeze only once it is commanded.
    """
    out = []
    n = len(samples)
    if n < 3:
        return [Check("odometry rate", False, f"only {n} odometry messages arrived")]
    rx = np.array([s["rx"] for s in samples])
    span = rx[-1] - rx[0]
    rate = (n - 1) / span if span > 0 else float("inf")
    want = 1.0 / period
    out.append(Check("odometry rate", rate >= min_rate_fraction * want,
                     f"{rate:.1f} Hz (contract: one per control period, {want:.0f} Hz; "
                     f"at least {min_rate_fraction * want:.0f} Hz)"))
    out.append(stamp_check(samples if stamps_of is None else stamps_of))
    d = np.diff(np.array([s["stamp"] for s in samples], dtype=np.int64))
    if np.any(d > 0):
        iv = d[d > 0] / 1e9
        p50, p99 = float(np.percentile(iv, 50)), float(np.percentile(iv, 99))
        limit = max_interval_periods * period
        out.append(Check("stamp jitter", p99 <= limit,
                         f"interval p50 {p50 * 1e3:.2f} ms, p99 {p99 * 1e3:.2f} ms "
                         f"(limit p99 <= {limit * 1e3:.0f} ms)"))
    seen = sorted({(s["frame"], s["child"]) for s in samples})
    ok = seen == [tuple(frames)]
    if frames[0] == JOINT_STATES:         # a ros2_control base: its joints, not frames
        out.append(Check("wheel joints", ok, f"joint_states has {frames[1]}" if ok else
                         "got joints " + " / ".join(repr(b) for _, b in seen)
                         + f" (wheel_joint_names: {frames[1]}, each with a velocity)"))
    else:
        out.append(Check("frame ids", ok, f"frame_id {frames[0]!r}, child_frame_id "
                         f"{frames[1]!r}" if ok else "got " + ", ".join(
                             f"frame_id {a!r} / child_frame_id {b!r}" for a, b in seen)
                         + f" (contract: {frames[0]!r} / {frames[1]!r}, REP 105)"))
    nonfinite = sum(1 for s in samples
                    if not all(math.isfinite(v) for v in (*s["twist"], *s["pose"])))
    out.append(Check("finite values", nonfinite == 0, "all finite" if not nonfinite else
                     f"{nonfinite} messages with NaN or Inf"))
    return out


# ---------------------------------------------------------------- responses

def response_matrix(responses, volts: float) -> np.ndarray:
    """``R``: twist per volt [(m/s)/V ...], column i from the push of wheel i alone."""
    return np.column_stack([np.asarray(r, float) / volts for r in responses])


def fit_layout(R: np.ndarray, r_scale: float | None = None) -> dict:
    """Wheel angles [rad, in [0, 2 pi)], distances [m] and signs that explain ``R``.

    (The module docstring derives it.)

    Row i of ``R^-1`` is ``c_i s_i [-sin phi_i, cos phi_i, r_i]`` with ``c_i > 0``;
    the distance is taken as positive, which fixes the sign ``s_i``.
    """
    rows = np.linalg.inv(R)
    angles, dists, signs = [], [], []
    for a, b, c in rows:
        s = 1.0 if c >= 0 else -1.0
        a, b, c = s * a, s * b, s * c
        phi = math.atan2(-a, b) % TWO_PI
        angles.append(0.0 if phi > TWO_PI - 1e-8 else phi)
        dists.append(float(c / math.hypot(a, b)))
        signs.append(s)
    return {"wheel_angles": angles, "wheel_distances": dists, "wheel_signs": signs}


def _signed_permutation(M: np.ndarray, tolerance: float):
    """Fit ``M`` as a signed permutation with positive gains.

    Returns ``(perm, signs, misfit)`` if the share of the energy off the
    permutation is at most ``tolerance``, else None.  ``perm[i]``: the
    configured wheel that command channel ``i`` moves.
    """
    best = None
    energy = float(np.sum(M * M))
    if energy == 0.0:
        return None
    for perm in itertools.permutations(range(3)):
        on = sum(M[perm[i], i] ** 2 for i in range(3))
        misfit = 1.0 - on / energy
        if best is None or misfit < best[2]:
            best = (perm, tuple(float(np.sign(M[perm[i], i])) for i in range(3)), misfit)
    return best if best[2] <= tolerance else None


def _explain(name, perm, signs, layout) -> tuple:
    """``(cost, faults, fixes)`` of one explanation: each fault counts one."""
    faults, fixes = [], []
    if name:
        faults.append(name)
        fixes.append(odometry_fix(name))
    if any(perm[i] != i for i in range(3)):
        for cyc in _cycles(perm):
            if len(cyc) == 2:
                faults.append(f"wheels {cyc[0] + 1} and {cyc[1] + 1} swapped")
            else:
                faults.append("wheel order rotated: " + ", ".join(
                    f"command {i + 1} drives wheel {perm[i] + 1}" for i in cyc))
        fixes.append("swap the motor channels in the driver, or describe the base: "
                     "nominal_wheel_angles " + _fmt_list(layout["wheel_angles"], 4))
    for i in range(3):
        if signs[i] < 0:
            faults.append(f"wheel {perm[i] + 1} inverted (command {i + 1} drives it "
                          "backwards)")
            fixes.append(f"reverse motor {i + 1}'s wires or its sign in the driver, or set "
                         f"nominal_wheel_signs[{i}] = -1.0")
    return len(faults), faults, fixes


def diagnose_wiring(R: np.ndarray, J_cfg: np.ndarray, tolerance: float = 0.05) -> dict:
    """Say what the single-wheel pushes tell about the wiring.

    Returns ``{"ok", "faults": [str], "fixes": [str], "alternatives": [str],
    "layout"}``.  ``ok`` when ``J_cfg R`` is diagonal and positive.  Otherwise
    the explanation with the fewest faults among swapped wheels, inverted
    wheels and odometry axis faults (ties are listed as alternatives: some
    faults look alike to this test, e.g. a wrong vx sign and wheels 2 and 3
    swapped on the paper's layout).  With no single-fault explanation the
    layout that fits the response best (:func:`fit_layout`) is the finding.
    """
    layout = fit_layout(R)
    found = []
    for name, A in ODOM_AXES:
        fit = _signed_permutation(J_cfg @ np.linalg.solve(A, R), tolerance)
        if fit is not None:
            found.append(_explain(name, fit[0], fit[1], layout))
    found.sort(key=lambda f: f[0])
    if found and found[0][0] == 0:
        return {"ok": True, "faults": [], "fixes": [], "alternatives": [], "layout": layout}
    if found and found[0][0] == 1:
        best = found[0]
        alts = ["; ".join(f[1]) for f in found[1:] if f[0] == 1]
        return {"ok": False, "faults": best[1], "fixes": best[2], "alternatives": alts,
                "layout": layout}
    return {"ok": False,
            "faults": ["the base responds as wheels at " + _fmt_angles(layout["wheel_angles"])
                       + " would, not as the configured layout"],
            "fixes": ["describe the base as it responds: nominal_wheel_angles "
                      + _fmt_list(layout["wheel_angles"], 4) + ", nominal_wheel_distances "
                      + _fmt_list(layout["wheel_distances"], 3) + ", nominal_wheel_signs "
                      + _fmt_list(layout["wheel_signs"])
                      + " (and the same in plant_node's wheel_* if you simulate it)"],
            "alternatives": ["; ".join(f[1]) for f in found[:1]], "layout": layout}


def layout_check(layout: dict, angles, distances, signs,
                 angle_tol: float = math.radians(5.0), distance_tol: float = 0.1) -> Check:
    """Compare the fitted layout with the configured one (angles [rad], distances [m]).

    ``angle_tol`` [rad] (5 deg), ``distance_tol`` relative.
    """
    da = [abs(math.remainder(a - b, TWO_PI)) for a, b in zip(layout["wheel_angles"], angles)]
    dd = [abs(a - b) / b for a, b in zip(layout["wheel_distances"], distances)]
    ok = max(da) <= angle_tol and max(dd) <= distance_tol and \
        list(layout["wheel_signs"]) == [float(x) for x in signs]
    return Check("layout fit", ok, "response fits wheel_angles "
                 + _fmt_angles(layout["wheel_angles"]) + ", distances "
                 + _fmt_list(layout["wheel_distances"], 3) + " m, signs "
                 + _fmt_list(layout["wheel_signs"], 0) + " (configured "
                 + _fmt_angles(angles) + ", " + _fmt_list(distances, 3) + ", "
                 + _fmt_list(signs, 0) + f"; tolerance {angle_tol:.4f} rad, "
                 f"{100 * distance_tol:.0f} %)")


def _cycles(perm) -> list:
    seen, out = set(), []
    for i in range(len(perm)):
        if i in seen or perm[i] == i:
            continue
        cyc, j = [], i
        while j not in seen:
            seen.add(j)
            cyc.append(j)
            j = perm[j]
        out.append(cyc)
    return out


def _fmt_list(v, digits: int = 1) -> str:
    return "[" + ", ".join(f"{x:.{digits}f}" for x in v) + "]"


def _fmt_angles(v) -> str:
    """Angles as the parameters take them [rad], with degrees to read them by."""
    return _fmt_list(v, 4) + " rad (" + _fmt_list([math.degrees(x) for x in v]) + " deg)"


def superposition_check(R: np.ndarray, u, measured, tolerance: float = 0.25) -> Check:
    """Check that a push on several wheels at once gives ``R u`` (the wheels decouple)."""
    pred = R @ np.asarray(u, float)
    err = float(np.linalg.norm(np.asarray(measured) - pred) / max(np.linalg.norm(pred), 1e-12))
    return Check(f"combination {_fmt_list(u)} V", err <= tolerance,
                 f"twist {_fmt_list(measured, 5)}, predicted from the single pushes "
                 f"{_fmt_list(pred, 5)} (error {100 * err:.0f} %, limit "
                 f"{100 * tolerance:.0f} %)")


def push_voltages(volts: float, J: np.ndarray | None = None) -> dict:
    """Return the test's pushes in the order they run: ``{name: wheel voltages [V]}``.

    Three wheels (``J`` None or 3 x 3): each wheel alone, then ``[V, V, V]``
    and ``[V, -V, 0]`` (superposition).  N != 3 wheels (``J`` the configured
    ``J_b``): one push along each body axis (:func:`~.wiring.body_pushes`).
    The sequence (:mod:`twomr_sim.ros.check_driver`) rests at 0 V after each.
    """
    v = float(volts)
    if J is not None and len(J) != 3:
        return body_pushes(v, J)
    return {"wheel 1": (v, 0.0, 0.0), "wheel 2": (0.0, v, 0.0), "wheel 3": (0.0, 0.0, v),
            "combination a": (v, v, v), "combination b": (v, -v, 0.0)}


def single_pushes(n_wheels: int) -> tuple:
    """Return the names of the pushes whose twists make the response (one column each)."""
    return ("wheel 1", "wheel 2", "wheel 3") if n_wheels == 3 else AXES


def dead_man_push(volts: float, J: np.ndarray) -> tuple:
    """Return the voltages [V] of the push the dead-man phase cuts off.

    ``[V, V, V]`` on three wheels; on N, the push along the yaw axis (every
    wheel at ``V`` on a base whose wheels all drive counter-clockwise).
    """
    return (float(volts),) * 3 if len(J) == 3 else body_pushes(volts, J)[AXES[2]]


@dataclass
class Options:
    """What to test and how hard (``twomr check-driver --help`` has the units)."""

    odom_topic: str
    voltage_topic: str
    volts: float
    pulse: float
    rest: float
    stream: float
    discovery_timeout: float
    dead_man_limit: float
    period: float
    frames: tuple
    layout: dict
    best_effort: bool = False
    #: "odom", or "joint_states" for a ros2_control base (odom_topic is then its joint_states)
    measurement: str = "odom"
    joint_names: tuple = ()
    wheel_radius: float = 0.05
    #: runs of the whole sequence at most, the next one only while an outside force left
    #: checks not judged (``--attempts``)
    attempts: int = 3


def options_from(controller: dict, odom_topic: str, voltage_topic: str, volts: float,
                 pulse: float, discovery_timeout: float, dead_man_limit: float,
                 frames: tuple) -> "Options":
    """Make the test protocol for a base configured by ``controller`` (its node values).

    Rests are half a push (at least 0.3 s), the odometry stream is watched
    for 2 s at rest; the layout is the controller's nominal one.
    """
    joints = controller["measurement"] == JOINT_STATES
    if joints:                 # the "frames" a joint_states sample is judged by
        frames = (JOINT_STATES, joint_key(controller["wheel_joint_names"]))
    return Options(odom_topic=odom_topic, voltage_topic=voltage_topic, volts=volts,
                   pulse=pulse, rest=max(0.3, pulse / 2), stream=2.0,
                   discovery_timeout=discovery_timeout, dead_man_limit=dead_man_limit,
                   period=controller["control_period"], frames=tuple(frames),
                   measurement=controller["measurement"],
                   joint_names=tuple(controller["wheel_joint_names"]),
                   wheel_radius=controller["nominal_wheel_radius"],
                   layout={k: controller["nominal_" + k] for k in
                           ("r_o", "wheel_angles", "wheel_distances", "wheel_signs")},
                   best_effort=controller["odom_qos"] == "best_effort")


def _wiring_detail(d: dict, unbidden: float, floor: float) -> str:
    """Return the wiring row's words for a diagnosis ``d`` (three wheels or N)."""
    detail = "the base moves as the configured layout predicts" if d["ok"] else \
        "; ".join(d["faults"]) + ". Likely fix: " + "; ".join(d["fixes"]) + (
            " (the test cannot tell it from: " + " / ".join(d["alternatives"]) + ")"
            if d["alternatives"] else "")
    if unbidden > floor:
        detail += (f"; each push judged against the motion with no command around it "
                   f"(|twist| up to {unbidden:.2e} at 0 V)")
    return detail


def analyse(samples, phases, opts: Options, t_last_command: float, applied=()) -> list:
    """Judge the samples recorded over the test's ``phases``: the table's checks.

    ``applied``: what the driver said it applied (``applied_voltages``, ``{"rx", "u"}``),
    where it says so.
    """
    def during(name):
        t0, t1 = phases[name]
        return [s for s in samples if t0 <= s["rx"] < t1]

    # stamps over the whole run: a driver may freeze only once it is commanded
    checks = stream_checks(during("stream") or samples[:3], opts.period, opts.frames,
                           stamps_of=samples)
    rest = np.array([s["twist"] for s in during("stream")] or [[0.0, 0.0, 0.0]])
    floor = 10.0 * float(np.linalg.norm(rest.std(axis=0))) / np.sqrt(max(len(rest), 1)) + 1e-7
    J = layout_jacobian(opts.layout)
    pushes = push_voltages(opts.volts, J)
    singles = single_pushes(len(J))
    pushed = pushed_twists(samples, phases, pushes)
    unbidden = unbidden_motion([during(name) for name in phases if name.endswith(" rest")])
    forced, why = outside_force(unbidden, floor, [pushed[name] for name in singles])

    def judged(c: Check) -> Check:
        """Return ``c``, or not judged when it failed while the base moved unbidden."""
        return Check(c.name, None, f"not judged: {c.detail}; {why}") \
            if forced and c.ok is not None and not c.ok else c

    resp, moved = [], []
    how = "alone" if len(J) == 3 else "as the layout asks"
    for name in singles:
        tw = pushed[name]
        ok = tw is not None and float(np.linalg.norm(tw)) > floor
        moved.append(ok)
        resp.append(tw if tw is not None else np.zeros(3))
        checks.append(judged(Check(f"{name} moves", ok, (
            f"{opts.volts:g} V {how}: twist [{tw[0]:.2e}, {tw[1]:.2e}, {tw[2]:.2e}]" if ok
            else f"no measurable motion at {opts.volts:g} V (|twist| below {floor:.1e}): "
            "raise --volts, or check that the driver applies the voltages"))))
    if len(J) != 3 and any(moved):
        # N wheels: a push that does not move the base is itself a symptom (its forces
        # cancel), so the wiring is judged once any push moved
        U = np.column_stack([pushes[name] for name in singles])
        d = diagnose_wiring_wheels(np.column_stack(resp), J, U, opts.layout["r_o"])
        checks.append(judged(Check("wiring", d["ok"], _wiring_detail(d, unbidden, floor))))
    elif len(J) == 3 and all(moved):
        R = response_matrix(resp, opts.volts)
        L = opts.layout
        d = diagnose_wiring(R, J)
        checks.append(judged(Check("wiring", d["ok"], _wiring_detail(d, unbidden, floor))))
        dist = [x if x > 0 else L["r_o"] for x in L["wheel_distances"]]
        checks.append(judged(layout_check(d["layout"], L["wheel_angles"], dist,
                                          L["wheel_signs"])))
        for name in ("combination a", "combination b"):
            u, tw = pushes[name], pushed[name]
            checks.append(judged(superposition_check(R, u, tw)) if tw is not None else
                          Check(f"combination {list(u)} V", False, "no odometry"))
    else:
        checks.append(Check("wiring", None if forced else False,
                            f"not judged: {'a wheel' if len(J) == 3 else 'no push'} did not "
                            "move" + (f"; {why}" if forced else "")))
    t0, t1 = phases["dead-man push"]
    moving = steady_twist(samples, t0, t1)
    checks.append(dead_man_check(samples, t_last_command,
                                 moving if moving is not None else np.zeros(3),
                                 opts.dead_man_limit, applied, unbidden))
    return checks


__all__ = ["Check", "JOINT_STATES", "NothingAnswers", "Options", "TWO_PI",
           "analyse", "dead_man_check", "diagnose_wiring", "fit_layout", "format_table",
           "dead_man_push", "joint_key", "layout_check", "options_from", "push_voltages",
           "response_matrix", "single_pushes", "stamp_check",
           "stream_checks", "superposition_check"]
