"""The paper's claims (Sect. 4, Figs. 2-8) as checks on an AISMC and an ISMC run.

Pure module (numpy only).  Each claim is a :class:`Claim` with the value
measured, the bound it is held to and whether it holds (or why it was not
judged: a short run does not cover the disturbance window); the report
prints them and ``test/test_paper_claims.py`` asserts them on
``config/paper_uturn.yaml``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ..engine.timeseries import CHANNELS
from .metrics import MIN_WINDOW_SAMPLES


class Claim(NamedTuple):
    """One claim checked: the value measured, its bound, and the verdict.

    ``holds`` is None when the claim was not judged: the run does not cover
    its window, or the window holds too few samples; ``note`` says which.
    """

    name: str
    statement: str
    value: float | None
    bound: float | None
    holds: bool | None
    note: str = ""

    @property
    def verdict(self) -> str:
        """Say ``holds``, ``fails`` or why the claim was not judged."""
        if self.holds is None:
            return self.note
        return "holds" if self.holds else "fails"


def _unjudged(windows: list) -> str | None:
    """Why a claim on these windows (metrics dicts) cannot be judged, or None."""
    for w in windows:
        if not w.get("covered", False):
            return f"not covered: the run does not span [{w['t_start']:g}, {w['t_end']:g}) s" \
                if "t_start" in w else "not covered by the run"
        if w.get("samples", 0) < MIN_WINDOW_SAMPLES:
            return f"too few samples: {w.get('samples', 0)} in the window (at least " \
                f"{MIN_WINDOW_SAMPLES} are needed)"
    return None


def _claim(name, statement, windows, measure) -> Claim:
    """Judge a claim by ``measure() -> (value, bound, holds)`` if its windows allow."""
    why = _unjudged(windows)
    if why is not None:
        return Claim(name, statement, None, None, None, why)
    value, bound, holds = measure()
    return Claim(name, statement, value, bound, holds)


#: Claims that compare how AISMC's adaptation and ISMC's fixed gain meet the
#: disturbance: they presume it reaches the sliding variables undiminished.
DISTURBANCE_FELT = ("2", "3", "5", "6b")


def not_applicable(controller) -> dict:
    """``{claim name: why}`` for the claims that cannot apply to a law variant.

    ``controller``: the ``controller_node`` values both runs used (None: the
    paper's laws).  With the disturbance observer's ``d_hat`` fed forward
    (``disturbance_compensation`` other than ``none``) both laws cancel most of
    the disturbance before the switching term meets it: ISMC's error stays
    small and AISMC's gain need not rise, so the claims of
    :data:`DISTURBANCE_FELT` say nothing about such a variant.
    """
    if controller is None or controller.get("disturbance_compensation", "none") == "none":
        return {}
    why = ("not applicable: disturbance_compensation "
           f"{controller['disturbance_compensation']!r} feeds d_hat forward in both laws, "
           "so the disturbance this claim compares them on is cancelled before the "
           "switching term meets it")
    return {name: why for name in DISTURBANCE_FELT}


def evaluate(aismc_m: dict, ismc_m: dict, controller=None) -> list:
    """Evaluate the paper's claims on two runs' metrics (:mod:`.metrics`).

    Only metrics: the batch engine (:mod:`twomr_sim.engine.batch`) computes the same
    keys without keeping time series, and is judged by this same function.  A
    claim on a window the runs do not cover, or cover with too few samples, is
    not judged (``holds`` None) instead of being held to a number it has not;
    nor is one that cannot apply to the law variant ``controller`` describes
    (:func:`not_applicable`).
    """
    skip = not_applicable(controller)
    out = _evaluate(aismc_m, ismc_m)
    return [Claim(c.name, c.statement, None, None, None, skip[c.name]) if c.name in skip
            else c for c in out]


def _evaluate(aismc_m: dict, ismc_m: dict) -> list:
    A, S = aismc_m["windows"], ismc_m["windows"]   # AISMC, (plain) ISMC
    out = []
    for ch in CHANNELS:
        def friction(ch=ch):
            a, i = A["friction"]["rms_e_" + ch], S["friction"]["rms_e_" + ch]
            return a, 1.5 * i + 1e-3, a <= 1.5 * i + 1e-3
        out.append(_claim(f"1.{ch}", f"friction only [2, 15) s: AISMC RMS e_{ch} <= "
                          f"1.5 x ISMC + 1e-3", [A["friction"], S["friction"]], friction))

    def disturbance():
        a, i = A["disturbance"]["rms_e_w"], S["disturbance"]["rms_e_w"]
        return (i / a if a > 0 else float("inf")), 5.0, i >= 5.0 * a
    out.append(_claim("2", "disturbance [15, 25) s: ISMC RMS e_w >= 5 x AISMC (ratio shown)",
                      [A["disturbance"], S["disturbance"]], disturbance))

    def late():
        a, i = A["late_disturbance"]["max_sigma_w"], S["late_disturbance"]["max_sigma_w"]
        return a, i / 5.0, a <= i / 5.0
    out.append(_claim("3", "[20, 25) s: AISMC max |sigma_w| <= ISMC / 5",
                      [A["late_disturbance"], S["late_disturbance"]], late))
    chat = max(aismc_m["chattering_index"])
    s4 = "AISMC chattering index <= 20 V/s on every wheel (max shown)"
    out.append(Claim("4", s4, chat, 20.0, chat <= 20.0) if math.isfinite(chat) else
               Claim("4", s4, None, None, None, "too few samples: no voltage change to measure"))

    def gain_rise():
        a15, peak = A["disturbance"]["a_hat_w_first"], A["disturbance"]["a_hat_w_max"]
        return peak / a15, 1.5, peak >= 1.5 * a15
    out.append(_claim("5", "AISMC max a_hat_w on [15, 25) >= 1.5 x a_hat_w(15 s) "
                      "(ratio shown)", [A["disturbance"]], gain_rise))
    da = aismc_m.get("final_distance_to_ideal_end")
    di = ismc_m.get("final_distance_to_ideal_end")
    s6a = "AISMC ends within 2 cm of the ideal path's end [m]"
    s6b = "ISMC ends >= 3 x farther from it than AISMC (ratio shown)"
    if da is None or di is None:
        why = "not covered: no ideal path (the params of the run are not known)"
        out += [Claim("6a", s6a, None, None, None, why), Claim("6b", s6b, None, None, None, why)]
    else:
        out.append(Claim("6a", s6a, da, 0.02, da <= 0.02))
        out.append(Claim("6b", s6b, di / da if da > 0 else float("inf"), 3.0, di >= 3.0 * da))
    return out
