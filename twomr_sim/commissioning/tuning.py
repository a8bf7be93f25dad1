"""Controller settings derived from an identified model, the measured noise and a bound.

Pure module (numpy).  ``twomr tune`` reads what ``twomr identify`` wrote (its
JSON: estimates, 95 % intervals, the twist's noise and lag) and derives every
setting of ``controller_node`` from it, each with the reason it is written
with (control_design.md section 8 states the rules):

* the nominal model is the identified one, and the friction it identified is
  compensated on the reference's wheel speeds (eq. 11);
* the observer (bandwidth 10 rad/s, section 3) predicts across the measured
  transport delay, and the observer's ``d_hat`` is fed forward (section 7);
* the integral is the pose error (section 10) when a rest phase shows that the
  odometry pose does not random-walk and that its noise, times ``rho``, takes
  less than half the dead zone; otherwise it sums the measured twist's error
  (section 7) (:func:`integral_choice`);
* the switching term must cover ``D``, the acceleration the model does not
  know: the friction within its interval and the disturbance bound given,
  each through ``M^-1 J_b^T`` into the three channels;
* ``delta`` keeps the law's gain on the estimate's noise inside the layer,
  ``a_max / delta + rho``, at most the PI baseline's ``Kp`` (so AISMC chatters no
  more than PI), and its dead zone ``delta / 2`` above six standard deviations
  of the noise the observer leaves; the adaptation reaches ``D`` within
  ``T_ADAPT`` at the dead zone; ``a_max`` leaves room over ``D``;
* the layer's gain ``a_hat / delta`` never falls below ``rho`` (``a_min =
  rho delta``): inside the layer the integral's error then has the poles
  ``-rho`` and ``-a_hat / delta``, together at the floor, as PI's pair;
* ISMC's ``G`` is the friction's uncertainty;
* PI keeps its ``Kp`` (the noise it accepts) with ``Ki = Kp^2 / 4``, the
  critically damped pair on the nominal model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twomr_control.laws.estimators import TwistObserver
from twomr_control.robot.kinematics import layout_jacobian

from .identified_params import ORDER, WRITTEN_DIGITS
from .rest_noise import FOLLOWS

#: Observer bandwidth [rad/s]: below it the disturbance gets through too slowly, above
#: it the noise on the voltages grows (control_design.md sections 3 and 7).
BANDWIDTH = 10.0
#: ``rho`` as a multiple of the observer bandwidth, translation and yaw [-].
RHO_RATIO = (0.4, 0.4, 1.2)
#: Time in which ``a_hat`` climbs to the bound ``D`` while ``|sigma|`` sits at the
#: dead zone [s] (ten control periods at 200 Hz).
T_ADAPT = 0.05
#: ``a_max`` over the bound ``D`` [-] (the goal a_hat < 0.8 a_max, with room).
A_MAX_RATIO = 1.5
#: The layer's gain floor ``a_min / delta`` as a multiple of ``rho`` [-]: 1 puts the
#: integral's two poles together (control_design.md section 8, "Layer gain").
LAYER_GAIN_RATIO = 1.0
#: Dead zone at least this many standard deviations of the estimate's noise [-].
NOISE_SIGMAS = 6.0
#: The constants twomr identify estimates, with the controller's nominal name.
NOMINAL = {"inertia": "nominal_inertia", "alpha": "nominal_alpha", "beta": "nominal_beta",
           "mu_max": "nominal_mu_max", "k_friction": "nominal_k_friction"}
#: Estimates every identify JSON holds (identified or not): a file without one is not one.
REQUIRED = ("alpha", "beta")


@dataclass(frozen=True)
class Choice:
    """One setting: ``controller_node`` parameter ``name`` = ``value``, and why."""

    name: str
    value: object
    reason: str


@dataclass(frozen=True)
class Identified:
    """What ``twomr identify``'s JSON says, in the units of the parameter table.

    ``values`` and ``intervals`` hold the identified constants (and the
    given mass); ``noise`` the twist's noise [m/s, m/s, rad/s], ``lag`` its
    measured lag [s] (None when identify could not fix it), ``period`` the
    data's sample period [s].
    """

    values: dict
    intervals: dict
    noise: tuple
    lag: float
    period: float

    @classmethod
    def from_json(cls, doc: dict) -> "Identified":
        """Read the JSON ``twomr identify`` writes; KeyError/ValueError if it is not one."""
        values = {"mass": float(doc["fixed"]["mass"])}
        if "inertia" in doc["fixed"]:
            values["inertia"] = float(doc["fixed"]["inertia"])
        intervals = {}
        lag = 0.0
        for name, e in doc["estimates"].items():
            if name == "twist_lag":      # at the edge of identify's scan: not identified
                lag = float(e["value"] or 0.0) if e.get("identified", True) else None
                continue
            if e.get("identified") and e.get("value") is not None:
                values[name] = float(e["value"])
                lo, hi = (float(x) for x in e["ci95"])
                if not (math.isfinite(lo) and math.isfinite(hi) and lo <= values[name] <= hi):
                    raise ValueError(f"estimates.{name}: the interval [{lo:g}, {hi:g}] must be "
                                     f"finite and hold the value {values[name]:g}")
                intervals[name] = (lo, hi)
        for name in REQUIRED:      # identified or not, identify always writes them
            if name not in doc["estimates"]:
                raise ValueError(f"estimates.{name} is missing: twomr identify writes every "
                                 "one of " + ", ".join(REQUIRED) + " (identified or not)")
        noise = tuple(float(s) for s in doc["data"]["twist_noise_std"])
        if len(noise) != 3 or not all(math.isfinite(s) and s >= 0.0 for s in noise):
            raise ValueError(f"data.twist_noise_std must be 3 values >= 0, got {noise}")
        return cls(values, intervals, noise, lag, float(doc["data"]["period"]))

    def with_edits(self, written: dict) -> tuple:
        """Honour what the user changed in the identified params file: ``(Identified, notes)``.

        ``written``: the file's ``plant_node`` values.  A constant whose value
        differs from what identify wrote (:data:`WRITTEN_DIGITS` significant
        digits) is used as edited, its interval moved with it (the same width:
        the edit says where the constant is, not how well it is known); one the
        data did not fix but the user wrote in is used as given, with no
        interval.  Each change is one line of ``notes``.
        """
        values, intervals, notes = dict(self.values), dict(self.intervals), []
        for name, raw in written.items():
            if not isinstance(raw, (int, float)) or isinstance(raw, bool):
                continue
            new = float(raw)
            if name in values:
                old = values[name]
                if name in intervals:
                    if new == float(f"{old:.{WRITTEN_DIGITS}g}"):
                        continue
                    lo, hi = intervals[name]
                    intervals[name] = (lo + new - old, hi + new - old)
                    notes.append(f"{name} {new:g}: edited in the file (identify: {old:.6g} in "
                                 f"[{lo:.4g}, {hi:.4g}]); verified in "
                                 f"[{intervals[name][0]:.4g}, {intervals[name][1]:.4g}]")
                elif new != old:
                    notes.append(f"{name} {new:g}: edited in the file (identify was given "
                                 f"{old:g})")
                else:
                    continue
                values[name] = new
            elif name in ORDER:
                values[name] = new
                notes.append(f"{name} {new:g}: written in by hand (identify did not fix it); "
                             "used as given, not varied in the verification")
        return Identified(values, intervals, self.noise, self.lag, self.period), notes


def observer_noise_gain(A_hat, B_hat, bandwidth, dt: float, n: int = 4000,
                        seed: int = 0) -> np.ndarray:
    """Return the observer estimate's standard deviation per unit of white noise.

    Measured on the observer itself (:class:`~twomr_control.laws.estimators.TwistObserver`)
    fed ``n`` samples of unit white noise at rest: about 0.25 at 10 rad/s and 200 Hz.
    """
    obs = TwistObserver(A_hat, B_hat, bandwidth)
    rng = np.random.default_rng(seed)
    out = np.array([obs.update(tuple(z), (0.0, 0.0, 0.0), dt)
                    for z in rng.standard_normal((n, 3))])
    return np.std(out[n // 10:], axis=0)


def wheel_to_body(mass: float, inertia: float, J) -> np.ndarray:
    """``M^-1 J_b^T``: body accelerations [m/s^2, m/s^2, rad/s^2] per wheel force [N]."""
    return np.diag([1.0 / mass, 1.0 / mass, 1.0 / inertia]) @ np.asarray(J, float).T


def uncertainty(ident: Identified, controller: dict, direction,
                disturbance_force: float) -> tuple:
    """Return ``(D_friction, D_disturbance)``, per channel [m/s^2, m/s^2, rad/s^2].

    ``D_friction``: what the friction can differ from the compensated one, every
    wheel at the edge of ``mu_max``'s interval (all of it when mu_max was not
    identified: nothing is compensated then).  ``D_disturbance``: the matched
    disturbance ``disturbance_force`` [N] per wheel along ``direction``.  The
    layout, gravity and (unless identified) inertia are ``controller``'s nominal
    ones: on a real base there is no plant_node.
    """
    m = ident.values["mass"]
    inertia = ident.values.get("inertia", controller["nominal_inertia"])
    g = controller["nominal_gravity"]
    W = wheel_to_body(m, inertia, layout_jacobian(controller, "nominal_"))
    if "mu_max" in ident.intervals:
        lo, hi = ident.intervals["mu_max"]
        d_mu = 0.5 * (hi - lo)
    else:
        d_mu = controller["nominal_mu_max"]
    d_force = m * g * d_mu / 3.0          # (2 / (3 pi)) m g d_mu * (pi / 2), saturated atan
    d_fric = np.abs(W) @ np.full(3, d_force)      # each wheel's error of either sign
    d_dist = np.abs(W @ (abs(disturbance_force) * np.asarray(direction, float)))
    return d_fric, d_dist


def _vec(x) -> list:
    return [float(f"{v:.4g}") for v in x]


#: ``--integral`` values: auto chooses by :func:`integral_choice`.
INTEGRALS = ("auto", "pose", "measurement")


def integral_choice(integral: str, pose_rest, rho, eps) -> tuple:
    """Return ``(integral_error, reason)`` for ``--integral`` ``integral``.

    ``pose_rest``: a :class:`~twomr_sim.commissioning.rest_noise.PoseAtRest`
    of the base's odometry, or None (no rest phase measured); ``rho`` and
    ``eps`` (the dead zone) the derived ones, per channel.  ``auto`` takes the
    pose when the pose does not walk and ``NOISE_SIGMAS`` standard deviations
    of its noise times ``rho`` fit in half the dead zone.
    """
    twist = "the measured twist's error (section 7)"
    if integral == "measurement":
        return "measurement", f"{twist}, as --integral measurement asks"
    if integral == "pose":
        return "pose", "the pose error against the reference path (section 10), as " \
            "--integral pose asks"
    if pose_rest is None:
        return "measurement", f"{twist}: no rest phase measured to tell whether the " \
            "odometry pose random-walks (--noise-from a bag with one)"
    if pose_rest.walks:
        return "measurement", f"{twist}: the odometry pose random-walks at rest (it " \
            "integrates the twist, whose noise is white): a pose integral would follow it"
    sp = pose_rest.std
    in_sigma = [NOISE_SIGMAS * r * n for r, n in zip(rho, (max(sp[0], sp[1]),) * 2 + (sp[2],))]
    if any(x > 0.5 * e for x, e in zip(in_sigma, eps)):
        return "measurement", f"{twist}: the odometry pose's noise {_vec(sp)} x rho would " \
            f"take more than half the dead zone ({NOISE_SIGMAS:g} sigma {_vec(in_sigma)} " \
            f"against {_vec(eps)}; section 10: pose noise is not filtered)"
    why = "it does not follow the twist's noise" if pose_rest.follows >= FOLLOWS else \
        "the twist it integrates has noise that telescopes"
    return "pose", "the pose error against the reference path (section 10): the odometry " \
        f"pose does not random-walk at rest ({why}) and its noise {_vec(sp)} fits the " \
        "dead zone"


def derive(ident: Identified, controller: dict, plant: dict, disturbance_force: float,
           bandwidth: float = BANDWIDTH, rho_scale: float = 1.0, pose_rest=None,
           integral: str = "auto", layer_ratio: float = LAYER_GAIN_RATIO) -> list:
    """Every ``controller_node`` setting of the tuned file, as :class:`Choice` objects.

    ``controller`` and ``plant`` are the base params' validated blocks (the
    controller's nominal layout, limits and PI baseline's ``Kp``; the plant's
    ``disturbance_direction``);
    ``disturbance_force`` [N per wheel] is the largest disturbance the base must
    reject; ``bandwidth`` [rad/s] is the observer's and ``rho_scale`` [-] multiplies
    :data:`RHO_RATIO` in translation and ``layer_ratio`` [-] is the translation's
    layer gain floor ``a_min / delta`` over ``rho`` (:data:`LAYER_GAIN_RATIO`; both
    searched by the verification, :mod:`.tuner`);
    ``pose_rest`` and ``integral`` choose the integral (:func:`integral_choice`).
    """
    out = []
    v = ident.values

    def add(name, value, reason):
        out.append(Choice(name, value, reason))

    add("nominal_mass", v["mass"], "the mass given to twomr identify (weighed)")
    for key, name in NOMINAL.items():
        if key in v:
            lo, hi = ident.intervals.get(key, (v[key], v[key]))
            add(name, float(f"{v[key]:.6g}"), f"identified, 95 % interval [{lo:.4g}, {hi:.4g}]")
    mu_known = "mu_max" in v
    add("friction_compensation", "reference" if mu_known else "none",
        "the identified friction, on the reference's wheel speeds (eq. 11; noise-free)"
        if mu_known else "mu_max was not identified: nothing to compensate")
    J = layout_jacobian(controller, "nominal_")
    W = wheel_to_body(v["mass"], v.get("inertia", controller["nominal_inertia"]), J)
    A_hat = -v.get("beta", controller["nominal_beta"]) * W @ J
    B_hat = v.get("alpha", controller["nominal_alpha"]) * W
    T = ident.period
    if ident.lag is None:                 # never a constant identify did not fix
        delay = int(controller["twist_delay_steps"])
        delay_why = (f"the twist lag was not identified (its scan's edge): the base's own "
                     f"{delay} kept")
    else:
        delay = max(0, int(round(ident.lag / T - 0.5)))   # encoder odometry: half a period
        delay_why = (f"measured twist lag {1e3 * ident.lag:.3g} ms = {ident.lag / T:.2f} "
                     "periods; half a period is the encoders' own")
    omega = float(bandwidth)
    if delay:
        omega = min(omega, 1.0 / (4.0 * delay * T))
    add("twist_filter", "observer", "extended-state observer on the identified model "
        "(control_design.md section 3)")
    add("twist_filter_bandwidth", [omega] * 3, f"{bandwidth:g} rad/s (section 3"
        + ("" if bandwidth == BANDWIDTH else f"; {BANDWIDTH:g} derived, {bandwidth:g} chosen "
           "by the verification") + ")"
        + (f", at most 1 / (4 x the {delay}-period delay)" if delay else ""))
    add("twist_delay_steps", delay, delay_why)
    add("disturbance_compensation", "observer", "the observer's d_hat fed forward; the "
        "switching term covers only its lag (section 7)")
    ratio = (RHO_RATIO[0] * rho_scale, RHO_RATIO[1] * rho_scale, RHO_RATIO[2])
    rho = [omega * r for r in ratio]
    add("rho", _vec(rho), f"{ratio[0]:g} x the observer bandwidth in translation, "
        f"{ratio[2]:g} x in yaw, where the disturbance acts (section 7)"
        + (f"; translation x {rho_scale:g} chosen by the verification"
           if rho_scale != 1.0 else ""))
    d_fric, d_dist = uncertainty(ident, controller, plant["disturbance_direction"],
                                 disturbance_force)
    D = d_fric + d_dist
    gain = observer_noise_gain(A_hat.tolist(), B_hat.tolist(), [omega] * 3, T)
    noise_hat = gain * np.asarray(ident.noise)
    kp = np.asarray(controller["pid_kp"], float)
    a_fric = np.maximum(d_fric, 0.05 * D)
    a_max = np.maximum(A_MAX_RATIO * D, 2.0 * a_fric)
    room = np.maximum(kp - np.asarray(rho), np.asarray(rho))
    delta = np.maximum(a_max / room, 2.0 * NOISE_SIGMAS * noise_hat)
    # the layer's gain a_hat / delta at least rho (at most room): inside the layer the
    # integral's error has the poles -rho and -a_hat / delta (section 8, "Layer gain")
    layer = np.array([layer_ratio, layer_ratio, LAYER_GAIN_RATIO])   # searched in translation
    a_min = np.minimum(layer * np.asarray(rho), room) * delta
    a0 = np.maximum(a_fric, a_min)
    a_max = np.maximum(a_max, np.minimum(2.0 * a0, room * delta))
    add("delta", _vec(delta), f"a_max / (Kp_PI - rho): at its largest gain the law's gain "
        f"on the estimate's noise is no more than PI's; at least {2 * NOISE_SIGMAS:g} x the "
        f"estimate's noise {_vec(noise_hat)}")
    eps = delta / 2.0
    add("adaptation_dead_zone", _vec(eps), "delta / 2 (section 4)")
    add("integral_error", *integral_choice(integral, pose_rest, rho, eps))
    add("adaptation_law", "abs", "the law of eq. 21's Lyapunov function")
    add("a_hat_initial", _vec(a0), "the friction's uncertainty (at least 5 % of D): what "
        "the switching term meets from the start; at least a_min")
    add("a_min", _vec(a_min), f"{LAYER_GAIN_RATIO:g} x rho x delta: inside the layer the "
        "gain a_hat / delta is at least rho, so the integral's error has the poles -rho and "
        "-a_hat / delta (critically damped at the floor, as PI's Ki = Kp^2 / 4)"
        + (f"; {layer_ratio:g} x in translation, chosen by the verification (a slower "
           "second pole, less of the twist noise in the pose)"
           if layer_ratio != LAYER_GAIN_RATIO else ""))
    add("a_max", _vec(a_max), f"{A_MAX_RATIO:g} x D, D = {_vec(D)} the acceleration the "
        f"model does not know (friction {_vec(d_fric)} + disturbance {_vec(d_dist)}), at "
        "least 2 a_hat(0) while a_max / delta + rho stays at most Kp_PI; room: "
        "a_hat < 0.8 a_max")
    add("adaptation_rate", _vec(D / (eps * T_ADAPT)), f"a_hat climbs to D within {T_ADAPT:g} s "
        "while |sigma| sits at the dead zone")
    add("adaptation_leakage", [0.0, 0.0, 0.0], "none: the paper's law")
    add("ismc_gain", _vec(a_fric), "the friction's uncertainty, not the disturbance: ISMC "
        "without the knowledge of G that AISMC adapts (the paper's comparison)")
    add("pid_kp", _vec(kp), "the base's Kp: the noise-to-volts gain it accepts")
    add("pid_ki", _vec(kp ** 2 / 4.0), "Kp^2 / 4: critically damped on the nominal model")
    return out


def with_value(choices: list, name: str, value, reason: str) -> list:
    """``choices`` with ``name`` set to ``value`` (reason appended), order kept."""
    return [Choice(c.name, value, f"{c.reason}; {reason}") if c.name == name else c
            for c in choices]


def as_overrides(choices: list) -> dict:
    """``{name: value}`` of the choices, as ``controller_node`` overrides."""
    return {c.name: c.value for c in choices}


def tuned_yaml(blocks: dict, choices: list, header: list) -> str:
    """Write a complete params file: ``blocks`` with the tuned choices, each with its reason.

    ``blocks``: ``{node: {name: value}}`` (a validated scenario's
    ``by_node()``); the ``controller_node`` block lists the choices first,
    each under its reason, then the rest as ``blocks`` has them.  ``header``:
    comment lines (without ``#``).
    """
    lines = [f"# {h}" for h in header]
    tuned = {c.name for c in choices}
    for node, values in blocks.items():
        lines += ["", f"{node}:", "  ros__parameters:"]
        if node == "controller_node":
            for c in choices:
                lines += [f"    # {c.reason}", f"    {c.name}: {_yaml_value(c.value)}"]
            lines.append("    # the rest as in the base params")
        for name, value in values.items():
            if node != "controller_node" or name not in tuned:
                lines.append(f"    {name}: {_yaml_value(value)}")
    return "\n".join(lines) + "\n"


def _float_text(x: float) -> str:
    """Format a float so that YAML reads it back as one: always with a decimal point."""
    t = repr(float(x))
    if "e" in t and "." not in t.split("e")[0]:
        m, e = t.split("e")
        t = f"{m}.0e{e}"
    return t


def _yaml_value(v) -> str:
    if isinstance(v, str):
        return "'" + v.replace("'", "''") + "'"          # never read back as a bool
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return _float_text(v)
    items = list(v)
    if items and all(isinstance(x, str) for x in items):
        return "[" + ", ".join(_yaml_value(x) for x in items) + "]"
    return "[" + ", ".join(_float_text(x) for x in items) + "]"


__all__ = ["A_MAX_RATIO", "BANDWIDTH", "Choice", "INTEGRALS", "Identified", "LAYER_GAIN_RATIO",
           "NOISE_SIGMAS", "RHO_RATIO", "T_ADAPT", "as_overrides", "derive", "integral_choice",
           "observer_noise_gain", "tuned_yaml", "uncertainty", "wheel_to_body", "with_value"]
