"""The rules that involve more than one parameter of a node (the table is :mod:`.table`).

Pure module (standard library; :mod:`twomr_control.robot.kinematics` for the layout's rows and
:mod:`twomr_control.robot.description` for the body's inertia, imported where a rule needs them).
Each rule raises :class:`~twomr_control.parameters.spec.ParamError` saying what was
given and what is expected.
"""

from __future__ import annotations

from .spec import ParamError

__all__ = ["check_consistency"]


def _check_layout(node: str, values: dict, prefix: str) -> None:
    """N >= 3 wheels with one entry each, signs +-1, and a layout of rank 3.

    Every per-wheel array (:data:`~.rows.WHEEL_ROWS`) has as many entries as
    ``wheel_angles``.  Rank 3: ``det(J_b^T J_b)`` (the sum of the squares of
    the 3x3 minors of ``J_b``, Cauchy-Binet) is not 0, so some voltages
    produce every body twist; for three wheels its root is ``|det J_b|``.
    """
    from .rows import WHEEL_ROWS
    angles = values[prefix + "wheel_angles"]
    n = len(angles)
    for name in WHEEL_ROWS[prefix]:
        if len(values[name]) != n:
            raise ParamError(name, list(values[name]),
                             f"{n} entries, one per wheel of {prefix}wheel_angles ({n} "
                             "wheels); every per-wheel array of the node has the same length",
                             node)
    signs = values[prefix + "wheel_signs"]
    if any(s not in (1.0, -1.0) for s in signs):
        raise ParamError(prefix + "wheel_signs", list(signs), "each entry 1.0 or -1.0", node)
    from ..robot.kinematics import wheel_rows  # the one statement of J_b's rows
    r_o = values[prefix + "r_o"]
    rows = wheel_rows(r_o, angles, values[prefix + "wheel_distances"], signs)
    size = _rank3_size(rows)
    # the paper's layout has |det| = 3 sqrt(3)/2 r_o; far below that the wheels
    # (nearly) share drive directions and some twist needs unbounded voltages
    if size < 1e-3 * r_o:
        raise ParamError(prefix + "wheel_angles", list(angles),
                         f"a layout whose {n} drive directions can produce every body "
                         f"twist (rank 3: sqrt det(J_b^T J_b) = {size:.3g} m here: are the "
                         "wheels at the same or opposite angles?)", node)


def _rank3_size(rows) -> float:
    """Return ``sqrt(det(J_b^T J_b))`` [m] of J_b's rows: ``|det J_b|`` for three wheels."""
    from itertools import combinations
    if len(rows) == 3:
        (a, b, c), (d, e, f), (g, h, i) = rows
        return abs(a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g))
    total = 0.0
    for (a, b, c), (d, e, f), (g, h, i) in combinations(rows, 3):
        total += (a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)) ** 2
    return total ** 0.5


def check_consistency(node: str, values: dict) -> None:
    """Check the rules that involve more than one parameter; raise :class:`ParamError`."""
    if node in ("plant_node", "controller_node"):
        _check_layout(node, values, "" if node == "plant_node" else "nominal_")
    {"plant_node": _plant, "controller_node": _controller,
     "trajectory_node": _trajectory}[node](values)


def _commands_topic(node: str, values: dict) -> None:
    if not values["commands_topic"] or values["commands_topic"].endswith("/"):
        raise ParamError("commands_topic", values["commands_topic"],
                         "a topic name (e.g. wheel_voltages)", node)


def _plant(values: dict, node: str = "plant_node") -> None:
    """plant_node: a body that weighs something, a disturbance window, an output."""
    from ..robot.description import body_inertia
    m_body, i_body = body_inertia(values)
    if not (m_body > 0.0 and i_body > 0.0):
        raise ParamError("wheel_mass", values["wheel_mass"],
                         f"{len(values['wheel_angles'])} wheels lighter than mass "
                         f"({values['mass']:g} kg) and "
                         f"with less yaw inertia than inertia ({values['inertia']:g} kg "
                         "m^2)", node)
    if values["disturbance_t_end"] < values["disturbance_t_start"]:
        raise ParamError("disturbance_t_end", values["disturbance_t_end"],
                         f">= disturbance_t_start ({values['disturbance_t_start']:g})", node)
    if not values["publish_odom"] and not values["publish_joint_states"]:
        raise ParamError("publish_odom", False, "true unless publish_joint_states is "
                         "true (a base must report its motion somewhere)", node)
    _commands_topic(node, values)
    if values["integration_step"] > values["step_period"]:
        raise ParamError("integration_step", values["integration_step"],
                         f"<= step_period ({values['step_period']:g})", node)


def _controller(values: dict, node: str = "controller_node") -> None:
    """controller_node: the gain's bounds, what each option needs of the others."""
    for i in range(3):
        lo, hi, a0 = values["a_min"][i], values["a_max"][i], values["a_hat_initial"][i]
        if lo > hi:
            raise ParamError("a_max", values["a_max"], f"a_max >= a_min elementwise "
                             f"(a_min = {list(values['a_min'])})", node)
        if not lo <= a0 <= hi:
            raise ParamError("a_hat_initial", values["a_hat_initial"],
                             "a_min <= a_hat_initial <= a_max elementwise", node)
    if values["disturbance_compensation"] != "none" and values["twist_filter"] != "observer":
        raise ParamError("disturbance_compensation", values["disturbance_compensation"],
                         "none unless twist_filter is 'observer' (d_hat is the "
                         f"observer's; twist_filter is {values['twist_filter']!r})", node)
    if values["publish_tf"] and values["measurement"] != "joint_states":
        raise ParamError("publish_tf", True, "false unless measurement is "
                         "'joint_states' (only then has the controller a pose of its "
                         "own to publish)", node)
    _commands_topic(node, values)
    if values["integral_error"] == "pose" and values["controller"] != "pid" and \
            values["friction_compensation"] == "none" and \
            values["disturbance_compensation"] == "none":
        raise ParamError("integral_error", "pose", "estimate or measurement unless "
                         "friction_compensation or disturbance_compensation is on (the "
                         "sliding mode laws' pose integral turns uncompensated friction "
                         "into a pose error: control_design.md section 10)", node)
    if values["twist_delay_steps"] and values["twist_filter"] != "observer":
        raise ParamError("twist_delay_steps", values["twist_delay_steps"],
                         "0 unless twist_filter is 'observer' (only the observer can "
                         f"predict across a delay; twist_filter is "
                         f"{values['twist_filter']!r})", node)


def _trajectory(values: dict, node: str = "trajectory_node") -> None:
    """trajectory_node: a band, an excitation longer than its fades, ordered segments."""
    lo, hi = values["excitation_band"]
    if not lo < hi:
        raise ParamError("excitation_band", list(values["excitation_band"]),
                         "[f_min, f_max] with f_min < f_max", node)
    if values["profile"] == "excitation" and \
            values["duration"] - values["excitation_rest"] <= 4.0:
        raise ParamError("duration", values["duration"], "> excitation_rest + 4 s for "
                         "the 'excitation' profile (it fades in and out over 2 s each; "
                         f"excitation_rest is {values['excitation_rest']:g} s)", node)
    seg = values["segments"]
    if len(seg) < 4:
        raise ParamError("segments", list(seg), "at least one segment "
                         "[t_start, vx, vy, w]", node)
    starts = seg[0::4]
    if any(b <= a for a, b in zip(starts, starts[1:])) or starts[0] < 0.0:
        raise ParamError("segments", list(seg), "t_start values >= 0 and strictly "
                         "increasing (every 4th element)", node)
