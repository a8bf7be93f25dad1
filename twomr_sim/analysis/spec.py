"""The ``--spec`` grammar: requirements on a study's figures, one parser for every command.

Pure module (the standard library).  A spec is comma-separated items::

    claims                      every paper claim judged on a run holds
    FIGURE<=NUMBER              the figure of each run is at most NUMBER
    FIGURE_pNN<=NUMBER          the NN-th percentile over the runs is at most NUMBER

in the figure's SI unit.  ``twomr montecarlo --margin`` judges each run
(``claims`` and per-run bounds); ``twomr tune`` and ``twomr commission``
judge the verification's percentiles (50 and 95).  :func:`parse` takes what
the command accepts and refuses anything else with a :class:`SpecError`
that names the item and says what is accepted.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

__all__ = ["Bound", "Spec", "SpecError", "parse"]

_ITEM = re.compile(r"^\s*([a-z_0-9]+)\s*<=\s*(\S+)\s*$")
_PERCENTILE = re.compile(r"^(.+)_p([0-9]{1,3})$")


class SpecError(ValueError):
    """A requirement that cannot be parsed; ``str()`` names the item and what is accepted."""


@dataclass(frozen=True)
class Bound:
    """``figure`` (its ``percentile`` over the runs, or each run's when None) <= ``limit``."""

    figure: str
    percentile: int | None
    limit: float

    def text(self) -> str:
        """Return the item as written in a spec: ``final_distance_p95<=0.02``."""
        pct = "" if self.percentile is None else f"_p{self.percentile}"
        return f"{self.figure}{pct}<={self.limit:g}"


@dataclass(frozen=True)
class Spec:
    """The parsed spec: its ``bounds`` in the order written, and whether ``claims`` is asked."""

    bounds: tuple
    claims: bool = False

    def text(self) -> str:
        """Return the spec as one canonical text."""
        return ",".join((["claims"] if self.claims else []) + [b.text() for b in self.bounds])


def parse(text: str, figures, percentiles=(), claims: bool = False) -> Spec:
    """Parse ``text``; SpecError naming the first item the command does not accept.

    ``figures``: the figure names the command has; ``percentiles``: the
    percentiles it computes (empty: bounds are per run, ``FIGURE<=NUMBER``;
    else only ``FIGURE_pNN<=NUMBER`` with NN one of them); ``claims``: whether
    the ``claims`` item is accepted.  A bound must be finite and >= 0.
    """
    figures = tuple(figures)
    percentiles = tuple(int(p) for p in percentiles)
    form = (" or ".join(f"FIGURE_p{p}<=NUMBER" for p in percentiles) if percentiles
            else "FIGURE<=NUMBER")
    accepted = ("'claims' or " if claims else "") + form + " with FIGURE one of " \
        + ", ".join(figures)
    items = [i for i in str(text).split(",") if i.strip()]
    if not items:
        raise SpecError(f"--spec {text!r}: empty; accepted items {accepted}")
    bounds, asked = [], False
    for item in items:
        word = item.strip()
        if word == "claims":
            if not claims:
                raise SpecError(f"--spec item 'claims': not judged here; accepted {accepted}")
            asked = True
            continue
        m = _ITEM.match(item)
        if not m:
            raise SpecError(f"--spec item {word!r}: accepted {accepted}")
        name, pct = m.group(1), None
        split = _PERCENTILE.match(name)
        if name not in figures and split:
            name, pct = split.group(1), int(split.group(2))
        if name not in figures or (pct is None) != (not percentiles) \
                or (pct is not None and pct not in percentiles):
            raise SpecError(f"--spec item {word!r}: accepted {accepted}")
        try:
            limit = float(m.group(2))
        except ValueError:
            raise SpecError(f"--spec item {word!r}: {m.group(2)!r} is not a number") from None
        if not (math.isfinite(limit) and limit >= 0.0):
            raise SpecError(f"--spec item {word!r}: the bound must be finite and >= 0 "
                            "(every figure is)")
        bounds.append(Bound(name, pct, limit))
    return Spec(tuple(bounds), asked)
