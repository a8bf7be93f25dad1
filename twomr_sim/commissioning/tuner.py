"""The tuning step: derive the settings, verify them by Monte-Carlo, keep the best layer.

Pure module (numpy, the standard library).  :func:`tune` is what ``twomr tune``
and ``twomr commission`` run: :func:`~twomr_sim.commissioning.tuning.derive`
for a few observer bandwidths (:data:`BANDWIDTHS`), translation ``rho``
(:data:`RHO_SCALES`) and translation layer gain floors (:data:`LAYER_RATIOS`,
the lower from :data:`LOW_LAYER_FROM` on),
each verified on the same draw of plants
(:mod:`~twomr_sim.commissioning.verification`), PI and ISMC on the same draw
with each bandwidth's observer (the tuned file gives every law the one
observer).  A candidate whose ``a_min`` leaves ``a_hat`` no room below its
clamp (:func:`pinned_axes`) is not tried, unless it is a bandwidth's derived
one.  Of the rest it keeps the one with the largest share of runs on which the
paper's claims hold, then the smallest median of the final distance (then the
smallest 95th percentile), among those whose AISMC chatters no more than that
PI (its median); then, while ``a_hat`` on any axis ends above :data:`A_HAT_ROOM` of its
clamp, it raises ``a_max`` once and then slows the adaptation
(:data:`RATE_STEP`, at most :data:`RATE_STEPS` times), then, on an axis still at
its clamp, lets it leak back (:data:`LEAKAGES`): a gain that climbs to any
clamp is pumped by the noise and the observer's lag, not set by what the loop
needs.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import numpy as np

from twomr_control.parameters.config import load_scenario

from ..analysis import claims as paper_claims
from . import tuning, verification

#: The observer bandwidths tried [rad/s]: the derived one, and half of it (less noise
#: on ``d_hat`` and the voltages, a slower disturbance estimate).
BANDWIDTHS = (tuning.BANDWIDTH, 0.5 * tuning.BANDWIDTH)
#: The multiples of the translation ``rho`` tried [-]: a faster pose integral keeps
#: the noise-driven pose error smaller and costs chattering (at 2.5 ``rho`` reaches
#: the observer's bandwidth).  Up to 5, where ``rho`` is half of PI's ``Kp``: the
#: noise rule ``a_max / delta + rho <= Kp`` then leaves no room to adapt above
#: ``a_min = rho delta`` unless the layer floor is lowered (:data:`LAYER_RATIOS`).
RHO_SCALES = (1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0)
#: The translation's layer gain floors ``a_min / (rho delta)`` tried [-]: 1 puts the
#: integral's poles together at ``-rho``; 0.5 leaves the second at ``-rho / 2``, which
#: lets a faster ``rho`` into the search with less of the twist noise in the pose.
LAYER_RATIOS = (1.0, 0.5)
#: The lower floor is tried from this multiple of ``rho`` on [-]: above the observer's
#: bandwidth (2.5), where it keeps room to adapt; below, it made the end error larger
#: on every robot of ``bench/robots/`` (the second pole too slow).
LOW_LAYER_FROM = 3.0
#: ``a_hat / a_max`` above which the clamp is raised (the goal: below 0.8) [-].
A_HAT_ROOM = 0.8
#: The adaptation rate's divisor per step, and the most steps, when a raised clamp
#: is still reached [-].
RATE_STEP, RATE_STEPS = 4.0, 3
#: The leakages tried, in turn, on the axes whose gain still reaches its clamp after
#: that [1/s] (time constants 10 s down to 30 ms).
LEAKAGES = (0.1, 0.5, 2.0, 8.0, 32.0)


@dataclass(frozen=True)
class TuneResult:
    """What :func:`tune` found.

    ``choices`` the settings (:class:`~twomr_sim.commissioning.tuning.Choice`),
    ``notes`` the verification as lines of text, ``stats`` its per-law
    percentiles, ``misses`` the spec's bounds it breaks.
    """

    choices: list
    notes: list
    stats: dict
    misses: list


def checked(files, choices):
    """Load the base params with the choices, checked by the parameter table."""
    return load_scenario(files, overrides={"controller_node": tuning.as_overrides(choices)},
                         overrides_source="the tuned settings")


def tuned_blocks(files, ident, choices) -> dict:
    """Return the tuned file's blocks: the base, its plant with the identified constants."""
    sc = checked(files, choices)
    return dict(sc.by_node(), plant_node=sc.plant.replace(**{
        k: v for k, v in ident.values.items() if k in sc.plant}))


def judged_claims(aismc_rows, ismc_rows, variant: dict) -> list:
    """Return the paper's claims per run, AISMC against ISMC, judged for ``variant``."""
    return [paper_claims.evaluate(a["metrics"], i["metrics"], variant)
            for a, i in zip(aismc_rows, ismc_rows)]


def claims_held(aismc_rows, ismc_rows, variant: dict) -> float:
    """Return the share of runs on which every claim judged for ``variant`` holds [-]."""
    return float(np.mean([all(c.holds is not False for c in cs)
                          for cs in judged_claims(aismc_rows, ismc_rows, variant)]))


def pinned_axes(choices) -> list:
    """Return the axes whose ``a_min`` is above :data:`A_HAT_ROOM` of ``a_max``.

    There ``a_hat`` has no room to adapt: it starts at its clamp, the wind-up
    the headroom rule exists to prevent.
    """
    c = tuning.as_overrides(choices)
    return [axis for axis, lo, hi in zip(("vx", "vy", "w"), c["a_min"], c["a_max"])
            if lo > A_HAT_ROOM * hi]


def _ratios(st: dict) -> str:
    """Each axis' ``a_hat / a_max`` at the 95th percentile, as text."""
    return ", ".join(f"{a} {st[f'a_hat_ratio_{a}'][95]:.2f}" for a in verification.AXES)


def tune(ident, files, force: float, runs: int, seed: int, spec, workers: int = 1,
         log=print, pose_rest=None, integral: str = "auto") -> TuneResult:
    """Derive and verify; ``runs`` 0 derives only (``force`` [N]: the disturbance bound).

    ``spec``: the bounds the result is held to (:func:`.verification.parse_spec`);
    ``pose_rest`` and ``integral`` choose the integral
    (:func:`~twomr_sim.commissioning.tuning.integral_choice`).
    """
    base = load_scenario(files)

    def derive(bandwidth=tuning.BANDWIDTH, rho_scale=1.0, layer=tuning.LAYER_GAIN_RATIO):
        return tuning.derive(ident, base.controller, base.plant, force, bandwidth, rho_scale,
                             pose_rest, integral, layer)

    choices = derive()
    sc = checked(files, choices)
    if not runs:
        return TuneResult(choices, ["verification skipped (--verify-runs 0)"], {}, [])
    ranges = verification.ranges(ident, base.plant)
    plants = verification.draw_plants(ranges, runs, seed)
    # the identified model is the paper's, whatever physics the robot itself runs on
    world = sc.with_values(plant={**{k: v for k, v in ident.values.items() if k in sc.plant},
                                  "physics": "paper"})

    def aismc(cand):
        rows = verification.run_laws(replace(world, controller=checked(files, cand).controller),
                                     ("aismc",), plants, workers)["aismc"]
        return rows, verification.percentiles(rows)

    def baselines(bandwidth):
        # PI and ISMC as the tuned file runs them: on the same observer (its bandwidth is
        # every law's), so AISMC's chattering is held to the PI it will be compared with
        return verification.run_laws(replace(world, controller=checked(
            files, derive(bandwidth)).controller), ("pid", "ismc"), plants, workers)

    best = None
    for bandwidth in BANDWIDTHS:
        others = baselines(bandwidth)
        pid = verification.percentiles(others["pid"])
        for rho_scale, layer in itertools.product(RHO_SCALES, LAYER_RATIOS):
            if layer != tuning.LAYER_GAIN_RATIO and rho_scale < LOW_LAYER_FROM:
                continue
            cand = derive(bandwidth, rho_scale, layer)
            what = f"  observer {bandwidth:g} rad/s, rho x {rho_scale:g}, layer {layer:g}"
            pinned = pinned_axes(cand)
            derived = rho_scale == 1.0 and layer == tuning.LAYER_GAIN_RATIO
            if pinned and not derived:   # the derived settings are always verified
                log(f"{what}: not tried, a_min "
                    f"above {A_HAT_ROOM:g} a_max on {', '.join(pinned)} (no room to adapt: "
                    "the gain on the noise, a_max / delta + rho, is held to PI's Kp)")
                continue
            rows, st = aismc(cand)
            calm = st["chattering"][95] <= pid["chattering"][50]
            held = claims_held(rows, others["ismc"], checked(files, cand).controller)
            log(f"{what}: AISMC final distance "
                f"p50/p95 {100 * st['final_distance'][50]:.3f} / "
                f"{100 * st['final_distance'][95]:.3f} cm, chattering p95 "
                f"{st['chattering'][95]:.1f} V/s (PI p50 {pid['chattering'][50]:.1f}, "
                f"final distance p50 {100 * pid['final_distance'][50]:.3f} cm), the paper's "
                f"claims hold in {100 * held:.0f} % of the runs")
            key = (not calm, -round(held, 6), round(st["final_distance"][50], 6),
                   st["final_distance"][95])
            if best is None or key < best[0]:
                best = (key, (bandwidth, rho_scale, layer), cand, rows, st, others, pid)
    _, (bandwidth, rho_scale, layer), choices, rows, st, others, pid = best
    high = [(i, a, st[f"a_hat_ratio_{a}"][95]) for i, a in enumerate(verification.AXES)
            if st[f"a_hat_ratio_{a}"][95] > A_HAT_ROOM]
    if high:                    # a gain at its clamp has no room to adapt: raise that clamp
        c = tuning.as_overrides(choices)
        a_max = list(c["a_max"])
        kp_all = checked(files, choices).controller["pid_kp"]
        said = []
        for i, axis, ratio in high:
            a_max[i] = round(a_max[i] * ratio / 0.7, 4)
            gain = a_max[i] / c["delta"][i] + c["rho"][i]
            kp = float(kp_all[i])
            said.append(f"{axis} raised x {ratio / 0.7:.3g}: a_hat_{axis} reached {ratio:.2f} "
                        f"a_max_{axis} in the verification"
                        + (f"; at the raised clamp its gain on the noise, a_max_{axis} / "
                           f"delta_{axis} + rho_{axis} = {gain:.3g}, is above PI's Kp_{axis} "
                           f"{kp:g} (the chattering is checked again with it)"
                           if gain > kp else ""))
        choices = tuning.with_value(choices, "a_max", a_max, "; ".join(said))
        rows, st = aismc(choices)
    for step in range(1, RATE_STEPS + 1):      # the raised clamp is reached too: slow down
        ratio = st["a_hat_ratio"][95]
        if ratio <= A_HAT_ROOM:
            break
        rate = [round(g / RATE_STEP, 4) for g in tuning.as_overrides(choices)["adaptation_rate"]]
        slower = tuning.with_value(choices, "adaptation_rate", rate, f"/ {RATE_STEP:g}: "
                                   f"a_hat reached {ratio:.2f} of its raised clamp "
                                   f"({_ratios(st)})")
        rows2, st2 = aismc(slower)
        log(f"  adaptation rate / {RATE_STEP ** step:g}: a_hat / a_max p95 "
            f"{_ratios(st2)}, final distance p95 "
            f"{100 * st2['final_distance'][95]:.2f} cm")
        if st2["final_distance"][95] > 1.1 * st["final_distance"][95] + 1e-4:
            break                  # slower costs tracking: keep the clamp, say NOT MET
        choices, rows, st = slower, rows2, st2
    for leak in LEAKAGES:          # still at the clamp: let the gains come back down
        high = [i for i, a in enumerate(verification.AXES)
                if st[f"a_hat_ratio_{a}"][95] > A_HAT_ROOM]
        if not high:
            break
        now = list(tuning.as_overrides(choices)["adaptation_leakage"])
        for i in high:
            now[i] = leak
        leaky = tuning.with_value(choices, "adaptation_leakage", now, (
            f"{leak:g} 1/s on {', '.join(verification.AXES[i] for i in high)}: the gain "
            f"still reached its clamp ({_ratios(st)}); the noise's |sigma| above the dead "
            "zone pumps the abs law, which never comes down without it"))
        rows2, st2 = aismc(leaky)
        log(f"  leakage {leak:g} 1/s on {', '.join(verification.AXES[i] for i in high)}: "
            f"a_hat / a_max p95 {_ratios(st2)}, final distance p95 "
            f"{100 * st2['final_distance'][95]:.2f} cm")
        if st2["final_distance"][95] > 1.1 * st["final_distance"][95] + 1e-4:
            break                  # leakier costs tracking: keep it, say NOT MET
        choices, rows, st = leaky, rows2, st2
    variant = checked(files, choices).controller
    judged = judged_claims(rows, others["ismc"], variant)
    held = [all(c.holds is not False for c in cs) for cs in judged]
    failing = {}
    for cs in judged:
        for c in cs:
            failing[c.name] = failing.get(c.name, 0) + (c.holds is False)
    failing = ", ".join(f"{name} in {k}" for name, k in failing.items() if k)
    skipped = sorted(paper_claims.not_applicable(variant))
    stats = {"aismc": st, "ismc": verification.percentiles(others["ismc"]), "pid": pid}
    wide = sorted(k for k in ranges if k not in ident.intervals)
    fixed = sorted(k for k, (lo, hi) in ranges.items() if lo == hi)
    notes = [f"Verified by {len(plants)} runs per law (seed {seed}; identified constants "
             "uniform in their 95 % intervals"
             + (f" ({', '.join(fixed)} fixed: an interval of zero width)" if fixed else "")
             + (f", {', '.join(wide)} (not identified) uniform in [1/"
                f"{verification.UNIDENTIFIED_FACTOR:g}, {verification.UNIDENTIFIED_FACTOR:g}] "
                "x the base's value" if wide else "")
             + "): final distance p50 / p95 [cm], chattering p50 / p95 [V/s]:"]
    for law, s in stats.items():
        notes.append(f"  {law}: {100 * s['final_distance'][50]:.2f} / "
                     f"{100 * s['final_distance'][95]:.2f} cm, {s['chattering'][50]:.1f} / "
                     f"{s['chattering'][95]:.1f} V/s")
    fails = f" (claim failing: {failing} of {len(judged)} runs)" if failing else ""
    moot = (f" (claims {', '.join(skipped)} do not apply: the disturbance observer's d_hat "
            "is fed forward)") if skipped else ""
    notes.append(f"AISMC a_hat / a_max p95 {_ratios(st)}; observer "
                 f"{bandwidth:g} rad/s, translation rho x {rho_scale:g}, layer gain floor "
                 f"{layer:g} rho; the paper's claims "
                 f"all hold in {100 * np.mean(held):.0f} % of the runs{fails}{moot}.")
    # tune's own constraints, checked on the settings it returns (after any raise of a_max)
    if st["chattering"][95] > pid["chattering"][50]:
        notes.append(f"NOT MET: AISMC chattering p95 {st['chattering'][95]:.1f} V/s is above "
                     f"PI's median {pid['chattering'][50]:.1f} V/s with the settings chosen")
    for axis in verification.AXES:
        if st[f"a_hat_ratio_{axis}"][95] > A_HAT_ROOM:
            notes.append(f"NOT MET: a_hat_{axis} reaches {st[f'a_hat_ratio_{axis}'][95]:.2f} "
                         f"a_max_{axis} (p95) after raising a_max; the goal is below "
                         f"{A_HAT_ROOM:g}")
    return TuneResult(choices, notes, stats, verification.misses(st, spec))


__all__ = ["A_HAT_ROOM", "BANDWIDTHS", "LAYER_RATIOS", "LEAKAGES", "LOW_LAYER_FROM", "RATE_STEP",
           "RATE_STEPS", "RHO_SCALES", "TuneResult", "checked", "claims_held", "judged_claims",
           "pinned_axes", "tune", "tuned_blocks"]
