"""The control law written once (twomr_control/laws/law.py): its twins; nobody copies it."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from twomr_control.laws import law

ROOT = Path(__file__).resolve().parents[1]


def _inputs(seed: int, n: int = 400):
    rng = np.random.default_rng(seed)
    s = rng.normal(0.0, 2.0, n)
    s[:6] = (0.0, 1.0, -1.0, 1e-300, -0.0, 40.0)      # the edges of sat and sign
    return s


@pytest.mark.parametrize("kind", sorted(law.SWITCHING.values()))
def test_the_switching_twin_equals_the_switching_function(kind):
    s = _inputs(kind)
    twin, one = law.switching_array(kind, s), np.array([law.switching(kind, float(v)) for v in s])
    if kind == law.SWITCHING["tanh"]:      # numpy's tanh and the C library's: a few ulp apart
        np.testing.assert_array_max_ulp(twin, one, maxulp=2)
    else:
        assert np.array_equal(twin, one)


def test_the_limit_twin_equals_the_limit():
    rng = np.random.default_rng(3)
    u = [rng.normal(0.0, 20.0, 300) for _ in range(3)]
    u[0][:3] = (24.0, -24.0, 24.000000000000004)       # at the limit, just over it
    twin, sat = law.limit_array(tuple(u), 24.0)
    for r in range(300):
        one, s1, scale = law.limit((u[0][r], u[1][r], u[2][r]), 24.0)
        assert (twin[0][r], twin[1][r], twin[2][r]) == one and sat[r] == s1
        assert max(map(abs, one)) <= 24.0 and (scale < 1.0) == s1


@pytest.mark.parametrize("decay", [False, True])
@pytest.mark.parametrize("leak", [(0.0, 0.0, 0.0), (0.5, 0.0, 2.0)])
def test_the_adaptive_twin_equals_the_adaptive_step(decay, leak):
    rng = np.random.default_rng(7)
    n = 300
    a = [rng.uniform(0.0, 3.0, n) for _ in range(3)]
    sigma = [rng.normal(0.0, 0.05, n) for _ in range(3)]
    sigma[0][:2] = (0.01, -0.01)                     # on the dead zone's edge
    args = (0.005, (4.0, 4.0, 2.0), (0.01, 0.01, 0.02), decay, leak, (0.5, 0.5, 0.5),
            (2.5, 2.5, 2.5))
    twin = law.adapt_array(a, sigma, *args)
    for r in range(n):
        one = law.adapt((a[0][r], a[1][r], a[2][r]), (sigma[0][r], sigma[1][r], sigma[2][r]),
                        *args)
        assert (twin[0][r], twin[1][r], twin[2][r]) == one


def test_the_adaptive_law_grows_outside_the_dead_zone_and_leaks_to_a_min():
    up = law.adapt((1.0, 1.0, 1.0), (0.1, -0.1, 0.0), 0.01, (2.0, 2.0, 2.0),
                   (0.01, 0.01, 0.01), False, (0.0, 0.0, 0.0), (0.5,) * 3, (3.0,) * 3)
    assert up == (1.0 + 2.0 * 0.1 * 0.01, 1.0 + 2.0 * 0.1 * 0.01, 1.0)
    leaked = law.adapt((1.0,) * 3, (0.0,) * 3, 0.01, (2.0,) * 3, (0.01,) * 3, False,
                       (10.0,) * 3, (0.5,) * 3, (3.0,) * 3)
    assert leaked == (1.0 - 10.0 * 0.5 * 0.01,) * 3
    clamped = law.adapt((2.99,) * 3, (5.0,) * 3, 1.0, (2.0,) * 3, (0.01,) * 3, False,
                        (0.0,) * 3, (0.5,) * 3, (3.0,) * 3)
    assert clamped == (3.0,) * 3


# An expression of the law that only law.py may write: the sliding variable and
# the equivalent control's rho e (eqs. 15, 17), the adaptive step (eq. 19), the
# common voltage limit and the switching function's saturation.
_THE_LAW = [r"rho\[[0-2i]\]\s*\*\s*(e|ie|ctl|self\.integral_e)\b",
            r"rate\[[0-2i]\]\s*\*\s*s\s*\*",
            r"/\s*peak\)\s*\*",
            r"1\.0 if s > 1\.0"]


def test_the_law_is_written_in_law_py_only():
    """The controllers, the numpy batch and the compiled kernel call law.py; none copies it."""
    found = []
    for path in sorted((ROOT / "twomr_control").rglob("*.py")) + \
            sorted((ROOT / "twomr_sim").rglob("*.py")):
        if path.name == "law.py":
            continue
        text = path.read_text()
        found += [f"{path.relative_to(ROOT)}: {p}" for p in _THE_LAW if re.search(p, text)]
    assert not found, found
    text = (ROOT / "twomr_control" / "laws" / "law.py").read_text()
    assert all(re.search(p, text) for p in _THE_LAW)          # the patterns find the law


def test_the_kernel_compiles_law_py_and_its_cache_sees_law_py_change():
    kernel = (ROOT / "twomr_sim" / "engine" / "batch_kernel.py").read_text()
    assert "_jit(law.sliding_variable)" in kernel and "law.adapt" in kernel
    assert re.search(r"sources_digest\([^)]*\blaw\b", kernel)   # in SOURCES_DIGEST
