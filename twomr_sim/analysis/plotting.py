"""matplotlib's pyplot on the Agg backend: every twomr figure is a PNG file, none is shown.

Every module that draws takes pyplot from :func:`pyplot`, which selects the
Agg backend before the first import (no display is needed, on a robot or in CI).
"""

from __future__ import annotations

__all__ = ["pyplot"]


def pyplot():
    """Return ``matplotlib.pyplot`` with the Agg backend selected."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt
