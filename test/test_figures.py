"""The rows a long run's figure draws (analysis/run_report.py ``shown_rows``).

Up to ``4 * bins`` rows every row is drawn; beyond, each bin keeps its first
and last row, every series' extremes and its first NaN, so the envelope and the
gaps of the line are those of the full line, and a figure drawn from the kept
rows looks like the one drawn from all of them.
"""

import numpy as np
import pytest

from twomr_sim.analysis.run_report import shown_rows


def test_a_short_run_keeps_every_row():
    t = np.arange(4000.0)
    assert np.array_equal(shown_rows((t, np.sin(t)), bins=1000), np.arange(4000))


def test_each_bin_keeps_its_ends_extremes_and_first_gap():
    rng = np.random.default_rng(5)
    n, bins = 100_003, 500
    t = np.arange(n) * 0.005
    y = np.cumsum(rng.normal(size=n))
    y[rng.integers(0, n, 40)] = np.nan
    rows = shown_rows((t, y), bins=bins)
    assert len(rows) <= 7 * bins and (np.diff(rows) > 0).all()
    edges = np.linspace(0, n, bins + 1).astype(int)
    kept = np.zeros(n, bool)
    kept[rows] = True
    for a, b in zip(edges[:-1], edges[1:]):
        seg, k = y[a:b], kept[a:b]
        assert k[0] and k[-1]
        assert np.nanmin(seg[k]) == np.nanmin(seg) and np.nanmax(seg[k]) == np.nanmax(seg)
        assert np.isnan(seg).any() == np.isnan(seg[k]).any()


def test_a_figure_from_the_kept_rows_looks_like_the_full_one():
    mpl = pytest.importorskip("matplotlib")
    mpl.use("Agg")
    import matplotlib.pyplot as plt
    rng = np.random.default_rng(2)
    n = 720_000                                  # an hour at 200 Hz
    t = np.arange(n) * 0.005
    y = 20.0 * np.sin(t / 200.0) + rng.normal(size=n)   # a slow path under chattering
    y[rng.integers(0, n, 300)] += 15.0                     # and spikes

    def draw(rows):
        fig, ax = plt.subplots(figsize=(8, 2.6))
        ax.plot(t[rows], y[rows], lw=1.0)
        ax.set_xlim(t[0], t[-1])
        ax.set_ylim(y.min() - 1.0, y.max() + 1.0)
        fig.canvas.draw()
        img = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)
        plt.close(fig)
        return img

    def differ(img):                             # share of pixels that differ visibly
        return (np.abs(full - img).max(axis=2) > 64).mean()

    rows = shown_rows((t, y))
    assert len(rows) < n / 25
    full = draw(np.arange(n))
    assert differ(draw(rows)) < 0.002
    # as many rows taken evenly lose the chattering's band and the spikes
    assert differ(draw(np.linspace(0, n - 1, len(rows)).astype(int))) > 0.02
