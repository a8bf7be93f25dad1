"""A benchmark section printed as its script prints it when run on its own.

Every ``bench/bench_*.py`` returns a section (a dict: ``title``, ``table``,
``goals``, ``notes``); ``run_all.py`` gathers them into ``results.md``.
"""

from __future__ import annotations


def print_section(sec: dict) -> None:
    """Print one section's table and goals to stdout."""
    print(f"\n## {sec['title']}")
    for row in sec["table"]:
        print("  " + " | ".join(row))
    for g in sec["goals"]:
        print(f"  goal: {g['goal']}: {g['value']} ({'met' if g['met'] else 'NOT met'})")
    for n in sec.get("notes", []):
        print(f"  note: {n}")
