"""Property-based tests of the controller core (hypothesis), parameters drawn from the specs."""

import math
import os

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from twomr_control.laws.controllers import make_controller
from twomr_control.parameters.spec import BOOL, DOUBLE, DOUBLE_ARRAY, INTEGER, STRING, ParamError
from twomr_control.parameters.rules import check_consistency
from twomr_control.parameters.table import spec_map

SPECS = spec_map("controller_node")


def _number(spec):
    lo = spec.low if spec.low is not None else -1e6
    hi = spec.high if spec.high is not None else 1e6
    return st.floats(min_value=lo, max_value=hi, allow_nan=False, allow_infinity=False,
                     exclude_min=spec.low_open)


def value_strategy(spec):
    """Any value the spec accepts (what a params file or ros2 param set may give)."""
    if spec.type == DOUBLE:
        return _number(spec)
    if spec.type == DOUBLE_ARRAY:
        return st.tuples(*[_number(spec)] * (spec.length or 3))
    if spec.type == "string[]":
        return st.just(spec.default)
    if spec.type == STRING:
        return st.sampled_from(spec.choices) if spec.choices else st.just(spec.default)
    if spec.type == BOOL:
        return st.booleans()
    if spec.type == INTEGER:
        return st.integers(int(spec.low), int(spec.high))
    raise AssertionError(spec.type)


@st.composite
def controller_values(draw):
    v = {name: draw(value_strategy(s)) for name, s in SPECS.items()}
    # the cross-parameter rule a_min <= a_hat_initial <= a_max, per channel
    lo, hi, a0 = [], [], []
    for i in range(3):
        a, b, c = sorted((v["a_min"][i], v["a_max"][i], v["a_hat_initial"][i]))
        lo.append(a)
        a0.append(b)
        hi.append(c)
    v["a_min"], v["a_hat_initial"], v["a_max"] = tuple(lo), tuple(a0), tuple(hi)
    # the layout rules: drive signs +-1, and a layout that is not (nearly) singular
    v["nominal_wheel_signs"] = draw(st.tuples(*[st.sampled_from((1.0, -1.0))] * 3))
    if v["measurement"] != "joint_states":
        v["publish_tf"] = False
    if v["twist_filter"] != "observer":
        v["twist_delay_steps"] = 0
        v["disturbance_compensation"] = "none"
    try:
        check_consistency("controller_node", v)
    except ParamError:
        assume(False)
    return v


finite = st.floats(allow_nan=False, allow_infinity=False)
moderate = st.floats(min_value=-100.0, max_value=100.0, allow_nan=False)
vec = st.tuples(finite, finite, finite)
mvec = st.tuples(moderate, moderate, moderate)
dts = st.floats(min_value=1e-4, max_value=1.0)
# Reproducible by default (the same examples on every run and on CI); explore new
# ones with TWOMR_HYPOTHESIS_RANDOM=1 and more of them with TWOMR_HYPOTHESIS_EXAMPLES.
SETTINGS = settings(max_examples=int(os.environ.get("TWOMR_HYPOTHESIS_EXAMPLES", "150")),
                    derandomize=not os.environ.get("TWOMR_HYPOTHESIS_RANDOM"),
                    deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _state(c):
    return (list(c.integral_e), getattr(c, "a_hat", None), c.z_d_prev)


@SETTINGS
@given(controller_values(), st.lists(st.tuples(vec, vec, dts), min_size=1, max_size=25))
def test_any_finite_input_gives_bounded_output_or_a_clean_refusal(values, steps):
    c = make_controller(values)
    limit = values["voltage_limit"]
    for z, z_d, dt in steps:
        before = _state(c)
        try:
            out = c.update(z, z_d, dt)
        except ValueError:
            assert _state(c) == before          # refused: nothing changed
            continue
        assert all(math.isfinite(u) and abs(u) <= limit * (1 + 1e-12) for u in out.u)
        if out.a_hat is not None:
            for i, a in enumerate(c.a_hat):
                assert values["a_min"][i] <= a <= values["a_max"][i]


@SETTINGS
@given(st.sampled_from(["aismc", "ismc", "pid"]),
       st.lists(st.tuples(mvec, mvec), min_size=1, max_size=50))
def test_physical_inputs_with_paper_gains_are_never_refused(kind, steps):
    from twomr_control.parameters.table import defaults
    c = make_controller({**defaults("controller_node"), "controller": kind})
    for z, z_d in steps:
        out = c.update(z, z_d, 0.005)
        assert all(abs(u) <= 24.0 + 1e-9 for u in out.u)


@SETTINGS
@given(controller_values(), vec, vec,
       st.sampled_from([math.nan, math.inf, -math.inf]), st.integers(0, 6))
def test_non_finite_input_is_refused_without_changing_state(values, z, z_d, bad, where):
    c = make_controller(values)
    try:
        c.update((0.0, 0.0, 0.0), (0.01, 0.0, 0.0), 0.005)
    except ValueError:
        pass
    before = _state(c)
    z, z_d, dt = list(z), list(z_d), 0.005
    if where < 3:
        z[where] = bad
    elif where < 6:
        z_d[where - 3] = bad
    else:
        dt = bad
    with pytest.raises(ValueError, match="must be finite and dt > 0"):
        c.update(z, z_d, dt)
    assert _state(c) == before
