"""ISO 14253-1 decisions on one dimension, and a part's verdict from its dimensions."""

from __future__ import annotations

import pytest

from sheetgauge.core.decision import DecisionRule, decide_verdict, dimension_state
from sheetgauge.core.dimensions import Dimension

GB, SIMPLE = DecisionRule(), DecisionRule("simple")


@pytest.mark.parametrize("value,state,near", [
    (10.00, "pass", False),     # centre of 10 +- 0.1
    (10.079, "pass", False),    # 0.021 inside: more than U = 0.02
    (10.081, "indeterminate", True),   # 0.019 inside the limit: within U
    (10.1, "indeterminate", True),     # on the limit
    (10.119, "indeterminate", True),   # outside by less than U: not proven
    (10.121, "fail", False),    # outside by more than U
    (9.879, "fail", False),
    (9.899, "indeterminate", True),
])
def test_guard_banded_rule(value, state, near):
    assert dimension_state(value, 10.0, -0.1, 0.1, 0.02, GB) == (state, near)


def test_simple_acceptance_keeps_the_near_limit_flag():
    assert dimension_state(10.099, 10.0, -0.1, 0.1, 0.02, SIMPLE) == ("pass", True)
    assert dimension_state(10.101, 10.0, -0.1, 0.1, 0.02, SIMPLE) == ("fail", True)
    assert dimension_state(10.0, 10.0, -0.1, 0.1, 0.02, SIMPLE) == ("pass", False)


def test_one_sided_tolerance_has_no_lower_limit():
    # a position 0.01 (zone 0.2): its natural bound 0 is no limit
    assert dimension_state(0.01, 0.0, None, 0.2, 0.02, GB) == ("pass", False)
    assert dimension_state(0.19, 0.0, None, 0.2, 0.02, GB) == ("indeterminate", True)
    assert dimension_state(0.23, 0.0, None, 0.2, 0.02, GB) == ("fail", False)


def test_no_tolerance_or_no_value():
    assert dimension_state(1.0, None, None, None, 0.01, GB) == (None, None)
    assert dimension_state(None, 1.0, -0.1, 0.1, None, GB) == ("missing", None)
    assert dimension_state(1.0, 1.0, -0.1, 0.1, None, GB) == ("indeterminate", None)  # u unknown: nothing proven


def test_rule_from_dict_refuses_unknown_rules():
    assert DecisionRule.from_dict({"rule": "simple", "k": 3}) == DecisionRule("simple", 3.0)
    assert DecisionRule.from_dict(None) == DecisionRule("guard_banded", 2.0)
    with pytest.raises(ValueError, match="guard_banded"):
        DecisionRule.from_dict({"rule": "lenient"})


def _dims(*states):
    values = {"pass": 10.0, "fail": 10.5, "indeterminate": 10.095}
    out = []
    for i, s in enumerate(states):
        if s == "missing":
            out.append(Dimension(f"d{i}", None, "diameter", (), 10.0, -0.1, 0.1, status="missing"))
        else:
            out.append(Dimension(f"d{i}", values[s], "diameter", (f"C{i}",), 10.0, -0.1, 0.1, uncertainty=0.01))
    assert [d.state for d in out] == list(states)
    return out


@pytest.mark.parametrize("states,verdict", [
    (("pass", "pass"), "pass"),
    (("pass", "indeterminate"), "indeterminate"),
    (("pass", "missing"), "incomplete"),
    (("missing", "indeterminate"), "incomplete"),
    (("fail", "missing"), "fail"),  # proven nonconforming whatever is missing
])
def test_verdict_order(states, verdict):
    v = decide_verdict(_dims(*states), GB)
    assert v.state == verdict
    assert (v.reasons == ()) is (verdict == "pass")


def test_unknown_thickness_makes_any_verdict_indeterminate():
    v = decide_verdict(_dims("fail", "pass"), GB, thickness_known=False)
    assert v.state == "indeterminate" and v.reasons[0] == "thickness unknown" and "d0" in v.reasons[1]


def test_unaligned_measurement_is_incomplete():
    v = decide_verdict([], GB, aligned=False)
    assert v.state == "incomplete" and "aligned" in v.reasons[0]
    assert v.to_dict() == {"verdict": "incomplete", "verdict_reasons": list(v.reasons),
                           "decision_rule": {"rule": "guard_banded", "k": 2.0}}


def test_a_failed_dimension_is_named_with_its_value_to_the_micrometre_and_its_unit():
    """A hole 0.001 mm under 12 read "= 12" once: the reason must show how far out it is."""
    dims = [Dimension("H1.diameter", 11.9990, "diameter", ("C1",), 11.75, -0.1, 0.1, uncertainty=0.0005),
            Dimension("A1", 90.0421, "angle", ("E1", "E2"), 90.0, -0.01, 0.01, uncertainty=0.001, extra={"unit": "deg"})]
    v = decide_verdict(dims, GB)
    assert v.state == "fail"
    assert v.reasons == ("2 dimension(s) out of tolerance: H1.diameter = 11.9990 mm, A1 = 90.042 deg",)
