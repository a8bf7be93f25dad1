"""Sizing the identification excitation from what the regression needs, within the space.

Pure module (numpy).  ``twomr identify`` uses a wheel's data only where the
wheel keeps above ``--min-wheel-speed`` (0.04 m/s) for at least 0.1 s, and
separates the damping ``beta v`` from the friction (nearly ``f_s pi/2``
once the wheel moves) only through how the force changes with speed: the
wider the speed range, the better (identification.md).  So the excitation
is sized by its peak rim speed, not by a twist amplitude a user would have
to guess: the channels are weighted so that translation and rotation move
the wheels alike (yaw amplitude = linear amplitude / mean wheel distance),
then scaled so that the fastest wheel peaks at the speed asked for.  The
space the robot needs is the reference path's largest distance from its
start, which :func:`path_extent` gives.
"""

from __future__ import annotations

import numpy as np

from twomr_control.reference.trajectory import Excitation

#: The grid the sizing evaluates the profile on [s] (the control period of the examples).
GRID = 0.005


def _twists(profile, duration: float) -> np.ndarray:
    t = np.arange(0.0, duration, GRID)
    return np.array([profile(x) for x in t])


def size_excitation(wheel_speed: float, J, band, tones: int, duration: float) -> tuple:
    """``excitation_amplitude`` [m/s, m/s, rad/s] whose fastest wheel peaks at ``wheel_speed``.

    ``J`` the base's ``J_b`` (its third column holds the wheel distances);
    ``band`` [Hz], ``tones`` and ``duration`` [s] as the trajectory node's
    ``excitation_*`` parameters.
    """
    J = np.asarray(J, float)
    r = float(np.mean(np.abs(J[:, 2])))
    shape = (1.0, 1.0, 1.0 / r)
    v = _twists(Excitation(shape, band, tones, duration), duration) @ J.T
    peak = float(np.max(np.abs(v)))
    return tuple(float(f"{wheel_speed / peak * s:.4g}") for s in shape)


def size_for(scenario, wheel_speed: float, duration: float) -> tuple:
    """:func:`size_excitation` for a loaded scenario: its controller's layout, its band.

    The layout is ``controller_node``'s ``nominal_wheel_*`` (what a real base
    has: the driver replaces ``plant_node``); band and tones are
    ``trajectory_node``'s.
    """
    from twomr_control.robot.kinematics import layout_jacobian
    tr = scenario.trajectory
    return size_excitation(wheel_speed, layout_jacobian(scenario.controller, "nominal_"),
                           tr["excitation_band"], tr["excitation_tones"], duration)


def path_extent(profile, duration: float) -> float:
    """Largest distance [m] of the reference path from its start (body twist integrated)."""
    z = _twists(profile, duration)
    theta = np.concatenate([[0.0], np.cumsum(z[:-1, 2]) * GRID])
    c, s = np.cos(theta), np.sin(theta)
    x = np.cumsum(c * z[:, 0] - s * z[:, 1]) * GRID
    y = np.cumsum(s * z[:, 0] + c * z[:, 1]) * GRID
    return float(np.max(np.hypot(x, y)))


def peak_wheel_speed(profile, duration: float, J) -> float:
    """Return the fastest rim speed [m/s] the reference asks of any wheel."""
    return float(np.max(np.abs(_twists(profile, duration) @ np.asarray(J, float).T)))


__all__ = ["GRID", "path_extent", "peak_wheel_speed", "size_excitation", "size_for"]
