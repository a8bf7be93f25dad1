"""The paper's closed loop written with two peer tools, for bench_sim's comparison.

What a user of those tools would write for this sampled-data loop: the plant
as a continuous-time right-hand side in numpy (:func:`model.body_dynamics`,
the model's reference form) integrated by an adaptive solver across each
control period under the held voltage; twomr's own control law and
reference (the law is not what is compared, the simulation around it is).

* :func:`run_scipy`: ``scipy.integrate.solve_ivp`` once per control period.
* :func:`run_control`: the plant as a python-control ``nlsys``, advanced by
  ``control.input_output_response`` once per control period (a continuous
  system cannot be interconnected with a discrete-time law in python-control,
  so the period loop is the user's).

Both return the final ``(x, y)`` [m].
"""

from __future__ import annotations

import math

import numpy as np

from twomr_control.robot import model
from twomr_control.laws.controllers import make_controller
from twomr_sim.engine.plant import disturbance, robot_params
from twomr_sim.engine.simulator import n_steps, reference_sampler


def _closed_loop_parts(scenario, controller):
    p = robot_params(scenario.plant)
    dist = disturbance(scenario.plant)
    direction = np.asarray(dist.direction, dtype=float)

    def f(t, x, u):
        n = (dist.amplitude * math.cos(dist.omega * t + dist.phase) * direction
             if dist.amplitude and dist.t_start <= t < dist.t_end else np.zeros(3))
        return model.body_dynamics(t, x, u, p, n)

    ctrl = make_controller(dict(scenario.controller, controller=controller))
    x0 = np.array([*scenario.plant["initial_pose"], *scenario.plant["initial_twist"]], float)
    period = scenario.plant["step_period"]
    steps = n_steps(scenario.trajectory["duration"], period)
    return f, ctrl, reference_sampler(scenario), x0, period, steps


def run_scipy(scenario, controller="aismc", method="LSODA", rtol=1e-5, atol=1e-8):
    """Closed loop with ``solve_ivp(method, rtol, atol)`` per period; final ``(x, y)`` [m]."""
    from scipy.integrate import solve_ivp
    f, ctrl, z_d, x, T, steps = _closed_loop_parts(scenario, controller)
    for k in range(steps):
        t = k * T
        u = ctrl.update(tuple(x[3:]), z_d(t), T).u
        x = solve_ivp(f, (t, t + T), x, method=method, rtol=rtol, atol=atol, args=(u,)).y[:, -1]
    return float(x[0]), float(x[1])


def run_control(scenario, controller="aismc", method="LSODA", rtol=1e-5, atol=1e-8):
    """Closed loop with a python-control ``nlsys`` per period; final ``(x, y)`` [m]."""
    import control as ct
    f, ctrl, z_d, x, T, steps = _closed_loop_parts(scenario, controller)
    plant = ct.nlsys(lambda t, x, u, params: f(t, x, u), None, inputs=3, states=6,
                     outputs=6, name="twomr")
    for k in range(steps):
        t = k * T
        u = np.asarray(ctrl.update(tuple(x[3:]), z_d(t), T).u)
        resp = ct.input_output_response(plant, [t, t + T], U=np.column_stack([u, u]), X0=x,
                                        solve_ivp_method=method,
                                        solve_ivp_kwargs=dict(rtol=rtol, atol=atol))
        x = resp.states[:, -1]
    return float(x[0]), float(x[1])
