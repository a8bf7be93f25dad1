"""The params file ``twomr identify`` writes: the estimates as plant and nominal values.

Names come from the parameter table (:mod:`twomr_control.parameters.table`): each
estimate sets the ``plant_node`` parameter of its name and, where the
controller has one, the matching ``controller_node`` ``nominal_<name>``.
Constants the data did not fix are written as comments, so the user's own
values stay in force when the file is read after theirs.
"""

from __future__ import annotations

from twomr_control.parameters.table import spec_map

#: The estimates in the order the file lists them.
ORDER = ("inertia", "alpha", "beta", "mu_max", "k_friction")
#: Significant digits of the estimates the file holds [-] (tune compares with them).
WRITTEN_DIGITS = 6


def parameter_names(name: str) -> tuple:
    """``(plant_node name, controller_node name or None)`` of an estimate, from the table."""
    plant, ctrl = spec_map("plant_node"), spec_map("controller_node")
    if name not in plant:
        raise KeyError(f"{name!r} is not a plant_node parameter")
    nominal = "nominal_" + name
    return name, (nominal if nominal in ctrl else None)


def params_yaml(res, source: str) -> str:
    """Write a params file with a ``plant_node`` and a ``controller_node`` block of ``res``.

    ``res``: an :class:`~twomr_sim.commissioning.identify.Identification`;
    ``source``: what it was identified from (named in the header).
    """
    mass = res.fixed["mass"]
    inertia = res.fixed.get("inertia")
    head = [f"# twomr identify {source}: estimates with 95 % intervals, R^2 = {res.r2:.4f} "
            f"over {res.rows} rows.",
            f"# Fixed (given): mass {mass:g} kg"
            + (f", inertia {inertia:g} kg m^2" if inertia is not None else "")
            + ". Read it after your own params file: twomr ... --params robot.yaml --params "
            "this.yaml, or --ros-args --params-file robot.yaml --params-file this.yaml.",
            "# Constants the data could not fix are commented out: keep your values for them."]
    lag = res.estimates.get("twist_lag")
    if lag is not None:
        periods = lag.value / res.period
        head.append(f"# Measured twist lag: {1e3 * lag.value:.3g} ms ({periods:.2f} periods); "
                    "encoder odometry is half a period late, any more is transport delay.")
    plant, ctrl = [], []
    for name, value in (("mass", mass), ("inertia", inertia)):
        if value is not None:
            pname, cname = parameter_names(name)
            plant.append(f"    {pname}: {value!r}")
            if cname:
                ctrl.append(f"    {cname}: {value!r}")
    for key in ORDER:
        if key not in res.estimates:
            continue
        e = res.estimates[key]
        pname, cname = parameter_names(key)
        lo, hi = e.ci95
        note = f"95 % CI [{lo:.4g}, {hi:.4g}]"
        val = float(f"{e.value:.{WRITTEN_DIGITS}g}")
        if e.identifiable:
            plant.append(f"    {pname}: {val!r}    # {note}")
            if cname:
                ctrl.append(f"    {cname}: {val!r}")
        else:
            plant.append(f"    # {pname}: not identified from this data (estimate {val:.4g}, "
                         f"{note})")
            if cname:
                ctrl.append(f"    # {cname}: not identified (see plant_node)")
    return "\n".join(head + ["", "plant_node:", "  ros__parameters:", *plant, "",
                             "controller_node:", "  ros__parameters:", *ctrl]) + "\n"


__all__ = ["ORDER", "WRITTEN_DIGITS", "parameter_names", "params_yaml"]
