"""Offline closed-loop simulation: plant, reference and controller in one process.

No DDS and no clocks: the loop below is what the three ROS nodes do in
lockstep, one control period at a time, so the two can be compared.
"""

from __future__ import annotations

import contextlib
import gc
import math

import numpy as np

from twomr_control.reference import trajectory
from twomr_control.laws.controllers import make_controller
from twomr_control.robot.kinematics import pose_as_published
from twomr_control.parameters.scenario import Scenario

from .physics import make_plant
from .timeseries import TRUTH_COLUMNS, columns

_NAN3 = (math.nan, math.nan, math.nan)


def reference_sampler(scenario: Scenario):
    """``t -> z_d``: the profile held on the trajectory node's publish grid.

    The controller sees the latest cmd_vel, which the trajectory node
    publishes every ``publish_period``; sampling the profile the same way
    here keeps the offline run equal to the run over DDS.
    """
    profile = trajectory.from_params(scenario.trajectory)
    tp = scenario.trajectory["publish_period"]
    if tp == scenario.plant["step_period"]:
        return profile        # published every control period: no hold to model

    def z_d(t: float) -> tuple:
        return profile(tp * math.floor(t / tp + 1e-9))

    return z_d


def ideal_path(scenario: Scenario, t_end: float | None = None, t_start: float = 0.0,
               pose0=None):
    """Integrate the reference exactly: ``(xs, ys, end_pose)``.

    Over profile time ``[t_start, t_end]`` [s] (default: the whole profile)
    from ``pose0`` (default: the plant's ``initial_pose``), with steps of at
    most the plant's ``integration_step``.  This is where a robot that
    tracked the reference perfectly over that time would be.
    """
    prof = trajectory.from_params(scenario.trajectory)
    _, xs, ys, ths = trajectory.integrate_path(
        prof, scenario.trajectory["duration"] if t_end is None else t_end,
        scenario.plant["integration_step"],
        scenario.plant["initial_pose"] if pose0 is None else pose0, t_start)
    return xs, ys, (xs[-1], ys[-1], ths[-1])


def n_steps(duration: float, period: float) -> int:
    """Whole control periods in ``duration`` [s] (at least one)."""
    return max(1, int(round(duration / period)))


@contextlib.contextmanager
def _no_gc():
    """Pause the cyclic garbage collector while inside.

    The loop makes no cycles, only short tuples, and collecting them while
    10^5 results are kept alive would cost a third of the run time.
    """
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _to_run(rows, n_wheels: int = 3) -> dict:
    arr = np.array(rows, dtype=float)
    return {c: arr[:, i] for i, c in enumerate(columns(n_wheels))}


def _with_truth(run: dict, truth) -> dict:
    """Add the plant's true pose and twist of every row (:data:`TRUTH_COLUMNS`) to ``run``."""
    arr = np.array(truth, dtype=float).reshape(-1, 6)
    for i, c in enumerate(TRUTH_COLUMNS):
        run[c] = arr[:, i]
    return run


def simulate(scenario: Scenario, controller: str | None = None,
             duration: float | None = None) -> dict:
    """Closed-loop run; returns a run dict (see :mod:`twomr_sim.engine.timeseries`).

    ``controller`` overrides ``controller_node.controller``; ``duration``
    [s] overrides ``trajectory_node.duration``.  Rows ``k = 0..N`` at
    ``t = k * step_period``; the last row is the state at the end.
    """
    if scenario.wheel_mismatch():
        raise ValueError(scenario.wheel_mismatch())
    cvals = scenario.controller
    if controller is not None:
        cvals = cvals.replace(controller=controller)
    plant = make_plant(scenario.plant)
    ctrl = make_controller(cvals)
    z_d_at = reference_sampler(scenario)
    T = plant.period
    N = n_steps(duration if duration is not None else scenario.trajectory["duration"], T)
    rows, truth = [], []
    append, true_state = rows.append, truth.append
    with _no_gc():
        for k in range(N + 1):
            pose, twist = plant.measure()
            true_state(plant.x[:6])
            t = plant.t
            z_d = z_d_at(t)
            out = ctrl.update(twist, z_d, T, pose_as_published(pose))
            append((t, *pose, *twist, *out.z_d, *out.e,
                    *(out.sigma if out.sigma is not None else _NAN3),
                    *(out.a_hat if out.a_hat is not None else _NAN3), *out.u))
            if k < N:
                plant.step(out.u)
    return _with_truth(_to_run(rows, plant.n_wheels), truth)


def simulate_open_loop(scenario: Scenario, t_u, u, duration: float | None = None) -> dict:
    """Drive the plant alone with voltages ``u[j]`` held from ``t_u[j]`` on.

    Before ``t_u[0]`` the voltages are 0.  ``duration`` defaults to the last
    time in ``t_u``.  Controller and reference columns are NaN.
    """
    plant = make_plant(scenario.plant)
    if np.shape(u)[1] != plant.n_wheels:
        raise ValueError(f"the voltage file has {np.shape(u)[1]} voltages per row for a base "
                         f"of {plant.n_wheels} wheels")
    T = plant.period
    N = n_steps(duration if duration is not None else float(t_u[-1]), T)
    rows, truth = [], []
    zero = (0.0,) * plant.n_wheels
    for k in range(N + 1):
        pose, twist = plant.measure()
        truth.append(plant.x[:6])
        t = plant.t
        j = int(np.searchsorted(t_u, t + 1e-9 * T, side="right")) - 1
        uk = tuple(float(v) for v in u[j]) if j >= 0 else zero
        rows.append((t, *pose, *twist, *_NAN3, *_NAN3, *_NAN3, *_NAN3, *uk))
        if k < N:
            plant.step(uk)
    return _with_truth(_to_run(rows, plant.n_wheels), truth)
