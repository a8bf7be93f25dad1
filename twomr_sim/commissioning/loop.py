"""The commissioning loop on a simulated robot: excite, identify, tune, verify, final run.

Pure module (numpy).  What ``twomr commission --simulate`` runs, and what a
user does on a real base with the driver in place of the plant
(identification.md, "Commissioning a base"): the excitation of
``twomr excite`` (sized by :func:`~twomr_sim.commissioning.excitation.size_for`,
disturbance off), ``twomr identify`` on its first part and a validation on
the rest, ``twomr tune``, then the U-turn with the stock and the tuned
settings, both on the robot itself (:func:`robot_with`) over several noise
seeds.  Every step is the offline simulation the nodes equal in lockstep.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np

from twomr_control.parameters.config import load_scenario
from twomr_control.robot.kinematics import layout_jacobian

from ..analysis import claims as paper_claims
from .identification_report import report_json
from ..engine.plant import robot_params
from ..engine.simulator import simulate
from .excitation import size_for
from .identify import identify
from .tuning import Identified
from .validation import identified_model, validate
from .verification import run_laws

#: The excitation's fastest wheel [m/s], length [s] and rest phase before it [s]
#: (twomr excite's defaults).
WHEEL_SPEED, DURATION, REST = 0.7, 120.0, 3.0
#: Share of the excitation kept out of the fit to validate on (twomr identify's default).
HOLDOUT = 0.25


def excite(files, duration: float = DURATION, rest: float = REST):
    """Run the sized excitation on the robot of ``files``: ``(scenario, run)``.

    As ``twomr excite`` records it: ``rest`` [s] at rest first (where the
    odometry's noise and pose are judged), then ``duration`` [s] of multisine.
    """
    quiet = {"disturbance_amplitude": 0.0}
    amp = size_for(load_scenario(files, overrides={"plant_node": quiet}), WHEEL_SPEED,
                   duration)
    sc = load_scenario(files, overrides={"plant_node": quiet, "trajectory_node": {
        "profile": "excitation", "duration": duration + rest, "excitation_rest": rest,
        "excitation_amplitude": list(amp)}})
    return sc, simulate(sc)


def identify_run(sc, run, mass: float, holdout: float = HOLDOUT):
    """Identify on the run's first part, validate on the rest: ``(res, validation)``."""
    t = run["t"]
    z = np.column_stack([run["vx"], run["vy"], run["w"]])
    u = np.column_stack([run["u1"], run["u2"], run["u3"]])
    n = int((1.0 - holdout) * (len(t) - 1))
    res = identify(t[:n], z[:n], u[:n], layout_jacobian(sc.plant), mass,
                   sc.plant["gravity"])
    val = validate(identified_model(res, robot_params(sc.plant)), t[n:], z[n:], u[n:],
                   res.estimates["twist_lag"].value)
    return res, val


def as_identified(res, val, source: str) -> Identified:
    """Return what ``twomr tune`` reads from identify's JSON, for this identification."""
    return Identified.from_json(json.loads(report_json(res, val, source)))


def robot_with(files, controller_files=None):
    """Return the robot of ``files`` (its plant and trajectory) under another controller block.

    ``controller_files``: the params file(s) whose ``controller_node`` block
    to use (a tuned file); None: ``files``' own (the stock settings).  The
    plant stays the robot itself, never the identified model a tuned file
    also carries.
    """
    robot = load_scenario(files)
    if controller_files is None:
        return robot
    return replace(robot, controller=load_scenario(controller_files).controller)


def final_runs(scenario, seeds, workers: int = 1) -> dict:
    """Run the U-turn of ``scenario`` with AISMC, ISMC and PI once per noise seed.

    Returns ``{law: [metrics per seed]}`` and ``claims``: per seed, the paper's
    claims on that seed's AISMC and ISMC runs, judged for the variant the
    scenario's controller block describes.
    """
    laws = ("aismc", "ismc", "pid")
    rows = run_laws(scenario, laws, [{"noise_seed": int(s)} for s in seeds], workers)
    out = {law: [r["metrics"] for r in rows[law]] for law in laws}
    out["claims"] = [paper_claims.evaluate(a, i, scenario.controller)
                     for a, i in zip(out["aismc"], out["ismc"])]
    return out


__all__ = ["DURATION", "HOLDOUT", "REST", "WHEEL_SPEED", "as_identified", "excite", "final_runs",
           "identify_run", "robot_with"]
