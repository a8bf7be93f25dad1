"""The vectorizable atan, sin and cos of the compiled batch against the C library's.

twomr_sim.engine.vmath stands in for math.atan/sin/cos in the batch kernel's SIMD lanes;
a run there stays within 1e-9 m of `twomr sim` (test_batch_jit, test_montecarlo) only
if each call is within a few ulp of the C library.  Here: pure Python on arguments of
every scale the plant meets (friction slopes k v, headings, disturbance phases) and the
edges, and the compiled lanes on a million arguments.
"""

import math

import numpy as np
import pytest

from twomr_sim.engine import batch_jit, vmath

FUNCS = {"atan": (vmath.atan, math.atan), "sin": (vmath.sin, math.sin),
         "cos": (vmath.cos, math.cos)}
EDGES = [0.0, -0.0, 1e-300, 1e-8, -1e-8, 0.5, 1.0, -1.0, math.tan(math.pi / 16),
         math.tan(3 * math.pi / 16), math.pi / 4, math.pi / 2, math.pi, -math.pi,
         2 * math.pi, 1e3, -1e3, 12345.678, 1e300, -1e300]


def _ulps(got, want):
    return abs(got - want) / math.ulp(want) if want != 0.0 else abs(got) / 5e-324


@pytest.mark.parametrize("name", list(FUNCS))
@pytest.mark.parametrize("scale", [1e-3, 0.3, 1.0, 4.0, 3000.0])
def test_within_two_ulp_of_the_c_library(name, scale):
    ours, ref = FUNCS[name]
    xs = np.random.default_rng([list(FUNCS).index(name), int(scale * 1000)]).normal(
        0.0, scale, 4_000)
    worst = max(_ulps(ours(float(x)), ref(float(x))) for x in xs)
    assert worst <= 2.0, (name, scale, worst)


@pytest.mark.parametrize("name", list(FUNCS))
def test_the_edges(name):
    ours, ref = FUNCS[name]
    for x in EDGES:
        if name != "atan" and abs(x) > 1e6:
            continue                       # outside the reduction's range (not met here)
        got, want = ours(x), ref(x)
        if name == "sin" and x in (math.pi, -math.pi, 2 * math.pi):
            assert abs(got - want) < 1e-16, (x, got, want)   # absolute near a zero
        else:
            assert _ulps(got, want) <= 2.0, (x, got, want)
    if name == "atan":                     # sin and cos are for finite arguments
        assert math.isnan(ours(math.nan))
        assert ours(math.inf) == math.pi / 2 and ours(-math.inf) == -math.pi / 2


@pytest.mark.skipif(not batch_jit.available(), reason="numba is not installed")
def test_the_compiled_lanes_give_the_same_bits_as_the_pure_functions():
    from twomr_sim.engine import batch_lanes
    import numba

    @numba.njit(error_model="numpy")
    def lanes(x, out):
        for i in range(x.shape[0]):
            out[0, i] = batch_lanes._vmath.atan(x[i])
            out[1, i] = batch_lanes._vmath.sin(x[i])
            out[2, i] = batch_lanes._vmath.cos(x[i])

    x = np.random.default_rng(3).normal(0.0, 2.0, 1_000_000)
    out = np.empty((3, x.size))
    lanes(x, out)
    for row, name in enumerate(FUNCS):
        ref = getattr(np, {"atan": "arctan"}.get(name, name))(x)
        assert np.max(np.abs(out[row] - ref) / np.spacing(np.abs(ref))) <= 3.0, name
    for i in range(0, x.size, 50_000):     # and the very bits of the pure functions
        assert [out[r, i] for r in range(3)] == [f(float(x[i])) for f, _ in FUNCS.values()]
