"""A bag as identification samples: ``(t, z, u)``, the twist and the voltage applied after it.

The bag-to-samples step of ``twomr identify``
(:mod:`twomr_sim.commissioning.identify` does the regression).  Which
voltage goes with which odometry is :mod:`twomr_sim.bags.pairing`'s rule.
"""

from __future__ import annotations

import numpy as np

from .pairing import voltage_rows
from .bag_source import BagError
from .reader import load_messages, vector3

#: Fewest odometry messages a bag must hold to be worth a regression [-].
MIN_SAMPLES = 10


def samples_from_bag(path, topics=None) -> tuple:
    """``(t, z, u)`` from a bag's odometry and the voltages applied after each sample.

    ``t`` (n,) [s] odometry stamps, ``z`` (n, 3) the measured body twist,
    ``u`` (n, N) [V] the voltage applied (N wheels) over ``[t_j, t_j+1)``: exact with
    the plant's ``applied_voltages`` or the controller's ``~/u`` (stamped with
    the odometry it answered; the same in lockstep), otherwise paired by
    record time.  Rows before the first and after the last voltage are cut
    off.  Raises :class:`BagError`, and
    :class:`~twomr_sim.bags.pairing.PairingError` for a lockstep bag whose
    voltages do not pair one-to-one with its steps.
    """
    b = load_messages(path, topics)
    odom = b["odom"]
    stamps = sorted(odom)
    if len(stamps) < MIN_SAMPLES:
        raise BagError(f"{path}: only {len(stamps)} odometry messages (at least "
                       f"{MIN_SAMPLES} are needed)")
    t = np.array(stamps, dtype=float) / 1e9
    z = np.array([(odom[s].twist.twist.linear.x, odom[s].twist.twist.linear.y,
                   odom[s].twist.twist.angular.z) for s in stamps])
    state_u, applied = b["state"]["u"], b["applied"]
    # N wheels: the width of the first stamped voltages (three without any)
    first_u = next(iter(applied.values()), None) if applied else \
        (vector3(next(iter(state_u.values()))) if state_u else None)
    gap = (np.nan,) * (len(first_u) if first_u is not None else 3)
    if applied:                 # what the plant held over [t_j, t_j+1), by stamp
        u = np.array([applied.get(s, gap) for s in stamps], dtype=float)
    elif state_u:
        u = np.array([vector3(state_u[s]) if s in state_u else gap for s in stamps])
    else:
        idx, _ = voltage_rows([b["odom_rec"][s] for s in stamps], [tr for tr, _ in b["volts"]])
        u = np.array([b["volts"][i][1] if i >= 0 else (np.nan,) * 3 for i in idx],
                     dtype=float).reshape(-1, 3)
    ok = np.all(np.isfinite(u), axis=1)
    if not ok.any():
        raise BagError(f"{path}: no wheel_voltages to pair with the odometry")
    first, last = int(np.argmax(ok)), len(ok) - int(np.argmax(ok[::-1]))
    t, z, u = t[first:last], z[first:last], u[first:last]
    u = np.where(np.isfinite(u), u, 0.0)
    return t, z, u


__all__ = ["MIN_SAMPLES", "samples_from_bag"]
